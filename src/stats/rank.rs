//! Exact per-pixel Spearman correlation between attention (f32 in [0, 1]) and integer
//! depth errors without a comparison sort (DESIGN.md §7): error ranks come from a
//! counting sort over at most 65,536 values, attention ranks from a two-pass radix sort on
//! the floats' bits (order-preserving for non-negative floats), and ρ is the Pearson
//! correlation of the average ranks, accumulated in one scan. The scan also yields
//! per-frame rank sums, from which a frame bootstrap is computed in O(frames) per
//! replicate.

/// One sample: attention, integer error (raw depth units), frame index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Attention in [0, 1].
    pub attention: f32,
    /// |D_aerosol − D_clean| in raw depth units.
    pub error: u16,
    /// Index of the frame the pixel belongs to.
    pub frame: u16,
}

/// Packs a sample as `attention bits (32) | error (16) | frame (16)`.
#[inline]
pub fn pack(s: &Sample) -> u64 {
    (u64::from(s.attention.max(0.0).to_bits()) << 32)
        | (u64::from(s.error) << 16)
        | u64::from(s.frame)
}

/// Per-frame sums of average ranks (a = attention, e = error).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RankSums {
    /// Pixels.
    pub n: f64,
    /// Σ r_a.
    pub sa: f64,
    /// Σ r_e.
    pub se: f64,
    /// Σ r_a².
    pub saa: f64,
    /// Σ r_e².
    pub see: f64,
    /// Σ r_a·r_e.
    pub sae: f64,
}

impl RankSums {
    /// Adds another set of sums.
    pub fn add(&mut self, o: &RankSums) {
        self.n += o.n;
        self.sa += o.sa;
        self.se += o.se;
        self.saa += o.saa;
        self.see += o.see;
        self.sae += o.sae;
    }

    /// The Pearson correlation of the ranks these sums describe.
    pub fn correlation(&self) -> Option<f64> {
        if self.n < 2.0 {
            return None;
        }
        let cov = self.sae - self.sa * self.se / self.n;
        let va = self.saa - self.sa * self.sa / self.n;
        let ve = self.see - self.se * self.se / self.n;
        if va <= 0.0 || ve <= 0.0 {
            return None;
        }
        Some((cov / (va * ve).sqrt()).clamp(-1.0, 1.0))
    }
}

/// Sorts packed samples by attention (the high 32 bits), stably, in two 16-bit passes.
fn radix_sort_by_attention(v: &mut Vec<u64>) {
    let mut buf = vec![0u64; v.len()];
    for shift in [32u32, 48] {
        let mut count = vec![0usize; 1 << 16];
        for x in v.iter() {
            count[((x >> shift) & 0xFFFF) as usize] += 1;
        }
        let mut pos = 0;
        for c in count.iter_mut() {
            let n = *c;
            *c = pos;
            pos += n;
        }
        for &x in v.iter() {
            let k = ((x >> shift) & 0xFFFF) as usize;
            buf[count[k]] = x;
            count[k] += 1;
        }
        std::mem::swap(v, &mut buf);
    }
}

/// Spearman between attention and error over `samples` (consumed), with per-frame rank
/// sums (`frames` long). Exact average ranks for ties in both variables.
pub fn spearman_samples(mut samples: Vec<u64>, frames: usize) -> (Option<f64>, Vec<RankSums>) {
    let n = samples.len();
    let mut per_frame = vec![RankSums::default(); frames];
    if n == 0 {
        return (None, per_frame);
    }
    // error ranks by counting
    let mut count = vec![0u64; 1 << 16];
    for &x in &samples {
        count[((x >> 16) & 0xFFFF) as usize] += 1;
    }
    let mut rank_e = vec![0.0f64; 1 << 16];
    let mut below = 0u64;
    for (v, &c) in count.iter().enumerate() {
        if c > 0 {
            rank_e[v] = below as f64 + (c as f64 + 1.0) / 2.0;
        }
        below += c;
    }
    radix_sort_by_attention(&mut samples);
    let mut total = RankSums::default();
    let mut i = 0;
    while i < n {
        let key = samples[i] >> 32;
        let mut j = i + 1;
        while j < n && samples[j] >> 32 == key {
            j += 1;
        }
        let ra = (i + 1 + j) as f64 / 2.0;
        for &x in &samples[i..j] {
            let re = rank_e[((x >> 16) & 0xFFFF) as usize];
            let f = &mut per_frame[(x & 0xFFFF) as usize];
            f.n += 1.0;
            f.sa += ra;
            f.se += re;
            f.saa += ra * ra;
            f.see += re * re;
            f.sae += ra * re;
        }
        i = j;
    }
    for f in &per_frame {
        total.add(f);
    }
    (total.correlation(), per_frame)
}

/// A frame bootstrap of the rank correlation: `replicates` resamples of the frames with
/// replacement (seeded), each correlation computed from the per-frame rank sums of the
/// full sample (the ranks are not recomputed within a replicate); the 2.5 % and 97.5 %
/// percentiles.
pub fn bootstrap_ci(per_frame: &[RankSums], replicates: usize, seed: u64) -> Option<[f64; 2]> {
    use rand::{Rng, SeedableRng};
    let used: Vec<&RankSums> = per_frame.iter().filter(|f| f.n > 0.0).collect();
    if used.len() < 2 || replicates == 0 {
        return None;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut rhos = Vec::with_capacity(replicates);
    for _ in 0..replicates {
        let mut s = RankSums::default();
        for _ in 0..used.len() {
            s.add(used[rng.random_range(0..used.len())]);
        }
        if let Some(r) = s.correlation() {
            rhos.push(r);
        }
    }
    if rhos.is_empty() {
        return None;
    }
    rhos.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let x = p * (rhos.len() - 1) as f64;
        let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
        rhos[lo] + (rhos[hi] - rhos[lo]) * (x - lo as f64)
    };
    Some([q(0.025), q(0.975)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_sort_based_spearman_with_ties() {
        let mut samples = Vec::new();
        let (mut a, mut e) = (Vec::new(), Vec::new());
        for i in 0..5000u64 {
            let h = crate::seed::hash(3, &[i]);
            let att = ((h % 97) as f32) / 96.0; // many ties
            let err = ((h >> 20) % 40) as u16 + (att * 30.0) as u16;
            samples.push(pack(&Sample {
                attention: att,
                error: err,
                frame: (i % 7) as u16,
            }));
            a.push(f64::from(att));
            e.push(f64::from(err));
        }
        let (rho, frames) = spearman_samples(samples, 7);
        let want = crate::stats::spearman(&a, &e).unwrap();
        assert!((rho.unwrap() - want).abs() < 1e-12, "{rho:?} vs {want}");
        assert_eq!(frames.iter().map(|f| f.n).sum::<f64>(), 5000.0);
        let ci = bootstrap_ci(&frames, 200, 1).unwrap();
        assert!(ci[0] <= want && want <= ci[1], "{ci:?} around {want}");
    }
}
