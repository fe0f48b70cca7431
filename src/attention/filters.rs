//! Image filters for the haze priors: separable min filter (O(1) per pixel, van Herk /
//! Gil–Werman), box mean via integral images, and He et al.'s guided filter.

use rayon::prelude::*;

/// Running minimum over windows of `2r + 1` along a line (edges clamp the window).
fn min_line(src: &[f32], out: &mut [f32], r: usize) {
    let n = src.len();
    // monotone deque of indices
    let mut dq: std::collections::VecDeque<usize> = std::collections::VecDeque::new();
    let mut next = 0;
    for (i, o) in out.iter_mut().enumerate() {
        let hi = (i + r).min(n - 1);
        while next <= hi {
            while dq.back().is_some_and(|&b| src[b] >= src[next]) {
                dq.pop_back();
            }
            dq.push_back(next);
            next += 1;
        }
        let lo = i.saturating_sub(r);
        while dq.front().is_some_and(|&f| f < lo) {
            dq.pop_front();
        }
        *o = dq.front().map_or(src[i], |&f| src[f]);
    }
}

fn transpose(src: &[f32], w: usize, h: usize) -> Vec<f32> {
    let mut out = vec![0.0; w * h];
    for v in 0..h {
        for u in 0..w {
            out[u * h + v] = src[v * w + u];
        }
    }
    out
}

/// Minimum over a `(2r + 1)²` square window (clamped at the borders).
pub fn min_filter(src: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    let mut rows = vec![0.0; w * h];
    rows.par_chunks_mut(w)
        .zip(src.par_chunks(w))
        .for_each(|(o, s)| min_line(s, o, r));
    let t = transpose(&rows, w, h);
    let mut cols = vec![0.0; w * h];
    cols.par_chunks_mut(h)
        .zip(t.par_chunks(h))
        .for_each(|(o, s)| min_line(s, o, r));
    transpose(&cols, h, w)
}

/// Mean over a `(2r + 1)²` window clamped to the image (integral image, f64 sums).
pub fn box_mean(src: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    let mut ii = vec![0.0f64; (w + 1) * (h + 1)];
    for v in 0..h {
        let mut row = 0.0;
        for u in 0..w {
            row += f64::from(src[v * w + u]);
            ii[(v + 1) * (w + 1) + u + 1] = ii[v * (w + 1) + u + 1] + row;
        }
    }
    (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (u, v) = (i % w, i / w);
            let (x0, x1) = (u.saturating_sub(r), (u + r + 1).min(w));
            let (y0, y1) = (v.saturating_sub(r), (v + r + 1).min(h));
            let s = ii[y1 * (w + 1) + x1] - ii[y0 * (w + 1) + x1] - ii[y1 * (w + 1) + x0]
                + ii[y0 * (w + 1) + x0];
            (s / ((x1 - x0) * (y1 - y0)) as f64) as f32
        })
        .collect()
}

/// He et al.'s guided filter of `p` with the gray guide `guide`: q = mean(a)·I + mean(b),
/// a = cov(I, p) / (var(I) + ε), b = mean(p) − a·mean(I), windows of radius `r`.
pub fn guided_filter(guide: &[f32], p: &[f32], w: usize, h: usize, r: usize, eps: f32) -> Vec<f32> {
    let mi = box_mean(guide, w, h, r);
    let mp = box_mean(p, w, h, r);
    let ip: Vec<f32> = guide.iter().zip(p).map(|(a, b)| a * b).collect();
    let ii: Vec<f32> = guide.iter().map(|a| a * a).collect();
    let mip = box_mean(&ip, w, h, r);
    let mii = box_mean(&ii, w, h, r);
    let a: Vec<f32> = (0..w * h)
        .map(|i| (mip[i] - mi[i] * mp[i]) / (mii[i] - mi[i] * mi[i] + eps))
        .collect();
    let b: Vec<f32> = (0..w * h).map(|i| mp[i] - a[i] * mi[i]).collect();
    let ma = box_mean(&a, w, h, r);
    let mb = box_mean(&b, w, h, r);
    (0..w * h).map(|i| ma[i] * guide[i] + mb[i]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_filter_matches_brute_force() {
        let (w, h) = (13, 9);
        let src: Vec<f32> = (0..w * h).map(|i| ((i * 7919) % 101) as f32).collect();
        let got = min_filter(&src, w, h, 2);
        for v in 0..h {
            for u in 0..w {
                let mut m = f32::INFINITY;
                for y in v.saturating_sub(2)..=(v + 2).min(h - 1) {
                    for x in u.saturating_sub(2)..=(u + 2).min(w - 1) {
                        m = m.min(src[y * w + x]);
                    }
                }
                assert_eq!(got[v * w + u], m, "{u},{v}");
            }
        }
    }

    #[test]
    fn box_mean_and_guided_filter_basics() {
        let (w, h) = (8, 6);
        let ones = vec![1.0f32; w * h];
        assert!(box_mean(&ones, w, h, 3)
            .iter()
            .all(|v| (v - 1.0).abs() < 1e-6));
        // a constant input passes through the guided filter unchanged
        let guide: Vec<f32> = (0..w * h).map(|i| (i % 5) as f32 / 5.0).collect();
        let q = guided_filter(&guide, &vec![0.4; w * h], w, h, 2, 1e-3);
        assert!(q.iter().all(|v| (v - 0.4).abs() < 1e-5));
        // p = guide is (almost) reproduced: edges kept
        let q = guided_filter(&guide, &guide, w, h, 2, 1e-6);
        for (a, b) in q.iter().zip(&guide) {
            assert!((a - b).abs() < 1e-3);
        }
    }
}
