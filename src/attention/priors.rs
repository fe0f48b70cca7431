//! The classical haze priors: the dark channel prior (He, Sun, Tang 2009) and the colour
//! attenuation prior (Zhu, Mai, Shao 2015), with guided-filter refinement of the
//! transmission, restoration J = (I − A)/max(t, t0) + A, and attention = 1 − t.

use super::filters::{guided_filter, min_filter};
use super::{luminance, Dehazed};
use crate::image::{FloatMap, RgbImage};

/// Dark channel prior settings (REFERENCE.md defaults).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DcpParams {
    /// Side of the dark-channel patch (px, odd).
    pub patch: usize,
    /// Fraction of haze removed (ω).
    pub omega: f32,
    /// Lower bound of the transmission in the restoration.
    pub t0: f32,
    /// Fraction of the brightest dark-channel pixels searched for the airlight.
    pub top_fraction: f32,
    /// Guided-filter radius (px).
    pub guided_radius: usize,
    /// Guided-filter regularisation.
    pub guided_eps: f32,
}

impl Default for DcpParams {
    fn default() -> Self {
        DcpParams {
            patch: 15,
            omega: 0.95,
            t0: 0.1,
            top_fraction: 0.001,
            guided_radius: 60,
            guided_eps: 1e-3,
        }
    }
}

/// Colour attenuation prior settings (Zhu et al.'s learned θ, REFERENCE.md).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CapParams {
    /// θ0.
    pub theta0: f32,
    /// θ1 (weight of the HSV value).
    pub theta1: f32,
    /// θ2 (weight of the HSV saturation).
    pub theta2: f32,
    /// Scattering coefficient β in t = exp(−β·d).
    pub beta: f32,
    /// Side of the minimum-filter patch on the depth map (px).
    pub patch: usize,
    /// Lower bound of the transmission in the restoration.
    pub t0: f32,
    /// Fraction of the farthest pixels searched for the airlight.
    pub top_fraction: f32,
    /// Guided-filter radius (px).
    pub guided_radius: usize,
    /// Guided-filter regularisation.
    pub guided_eps: f32,
}

impl Default for CapParams {
    fn default() -> Self {
        CapParams {
            theta0: 0.121_779,
            theta1: 0.959_710,
            theta2: -0.780_245,
            beta: 1.0,
            patch: 15,
            t0: 0.1,
            top_fraction: 0.001,
            guided_radius: 60,
            guided_eps: 1e-3,
        }
    }
}

pub(crate) fn to_unit(img: &RgbImage) -> Vec<[f32; 3]> {
    img.data()
        .chunks_exact(3)
        .map(|p| [0, 1, 2].map(|c| f32::from(p[c]) / 255.0))
        .collect()
}

/// The airlight: among the `frac` of pixels with the highest `score`, the brightest
/// input pixel (largest R + G + B).
fn airlight(pixels: &[[f32; 3]], score: &[f32], frac: f32) -> [f32; 3] {
    let n = ((pixels.len() as f32 * frac).ceil() as usize).clamp(1, pixels.len().max(1));
    let mut idx: Vec<usize> = (0..pixels.len()).collect();
    // partial selection of the n highest scores (ties broken by index: deterministic)
    idx.select_nth_unstable_by(n - 1, |&a, &b| {
        score[b].total_cmp(&score[a]).then(a.cmp(&b))
    });
    idx[..n]
        .iter()
        .copied()
        .max_by(|&a, &b| {
            let (sa, sb) = (pixels[a].iter().sum::<f32>(), pixels[b].iter().sum::<f32>());
            sa.total_cmp(&sb).then(b.cmp(&a))
        })
        .map_or([1.0; 3], |i| pixels[i].map(|v| v.max(1e-3)))
}

fn restore(img: &RgbImage, pixels: &[[f32; 3]], t: &[f32], a: [f32; 3], t0: f32) -> Dehazed {
    let size = img.size();
    let restored: Vec<u8> = pixels
        .iter()
        .zip(t)
        .flat_map(|(p, &tt)| {
            let tt = tt.max(t0);
            [0, 1, 2].map(|c| (((p[c] - a[c]) / tt + a[c]).clamp(0.0, 1.0) * 255.0).round() as u8)
        })
        .collect();
    let attention: Vec<f32> = t.iter().map(|v| (1.0 - v).clamp(0.0, 1.0)).collect();
    Dehazed {
        restored: RgbImage::from_vec(size, restored).unwrap_or_else(|_| RgbImage::new(size)),
        attention: FloatMap::from_vec(size, attention).unwrap_or_else(|_| FloatMap::new(size)),
        airlight: a,
    }
}

/// The transmission estimated by the dark channel prior, refined by the guided filter
/// (guide: the image's luminance), clamped to [0, 1], and the airlight.
pub fn dcp_transmission(img: &RgbImage, p: &DcpParams) -> (Vec<f32>, [f32; 3]) {
    let (w, h) = (img.width(), img.height());
    let px = to_unit(img);
    let min_rgb: Vec<f32> = px.iter().map(|q| q[0].min(q[1]).min(q[2])).collect();
    let dark = min_filter(&min_rgb, w, h, p.patch / 2);
    let a = airlight(&px, &dark, p.top_fraction);
    (dcp_transmission_given(&px, w, h, a, p), a)
}

/// The dark channel prior's transmission of an image with values in [0, 1] (`px`,
/// row-major, `w`×`h`) under the airlight `a`: 1 − ω·dark(I/A), refined by the guided
/// filter (guide: luminance), clamped to [0, 1].
pub fn dcp_transmission_given(
    px: &[[f32; 3]],
    w: usize,
    h: usize,
    a: [f32; 3],
    p: &DcpParams,
) -> Vec<f32> {
    let a = a.map(|v| v.max(1e-3));
    let min_norm: Vec<f32> = px
        .iter()
        .map(|q| (q[0] / a[0]).min(q[1] / a[1]).min(q[2] / a[2]))
        .collect();
    let dark_n = min_filter(&min_norm, w, h, p.patch / 2);
    let t_raw: Vec<f32> = dark_n.iter().map(|d| 1.0 - p.omega * d).collect();
    let guide: Vec<f32> = px
        .iter()
        .map(|q| 0.299 * q[0] + 0.587 * q[1] + 0.114 * q[2])
        .collect();
    let t = guided_filter(&guide, &t_raw, w, h, p.guided_radius, p.guided_eps);
    t.into_iter().map(|v| v.clamp(0.0, 1.0)).collect()
}

/// The airlight by the dark channel prior's rule (He et al.): among the brightest 0.1 % of
/// the dark channel (15×15 patches), the brightest pixel; values in [0, 1].
pub fn dark_channel_airlight(img: &RgbImage) -> [f32; 3] {
    let p = DcpParams::default();
    let (w, h) = (img.width(), img.height());
    let px = to_unit(img);
    let min_rgb: Vec<f32> = px.iter().map(|q| q[0].min(q[1]).min(q[2])).collect();
    let dark = min_filter(&min_rgb, w, h, p.patch / 2);
    airlight(&px, &dark, p.top_fraction)
}

/// Dark channel prior dehazing: restored image and attention = 1 − t.
pub fn dcp(img: &RgbImage, p: &DcpParams) -> Dehazed {
    let (t, a) = dcp_transmission(img, p);
    restore(img, &to_unit(img), &t, a, p.t0)
}

/// Colour attenuation prior dehazing: scene depth d = θ0 + θ1·v + θ2·s (HSV value and
/// saturation in [0, 1]), minimum-filtered and guided-filtered, t = exp(−β·d); restored
/// image and attention = 1 − t (monotone in d).
pub fn cap(img: &RgbImage, p: &CapParams) -> Dehazed {
    let (w, h) = (img.width(), img.height());
    let px = to_unit(img);
    let d: Vec<f32> = px
        .iter()
        .map(|q| {
            let v = q[0].max(q[1]).max(q[2]);
            let mn = q[0].min(q[1]).min(q[2]);
            let s = if v > 0.0 { (v - mn) / v } else { 0.0 };
            p.theta0 + p.theta1 * v + p.theta2 * s
        })
        .collect();
    let d_min = min_filter(&d, w, h, p.patch / 2);
    let guide: Vec<f32> = luminance(img).iter().map(|y| y / 255.0).collect();
    let d_ref = guided_filter(&guide, &d_min, w, h, p.guided_radius, p.guided_eps);
    let a = airlight(&px, &d_ref, p.top_fraction);
    let t: Vec<f32> = d_ref
        .iter()
        .map(|v| (-p.beta * v.max(0.0)).exp().clamp(0.0, 1.0))
        .collect();
    restore(img, &px, &t, a, p.t0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::ImageSize;

    /// A hazy image from a known J (saturated colours: every pixel has a dark channel),
    /// a smooth t and a known A.
    fn hazy(size: ImageSize) -> (RgbImage, Vec<f32>, [f32; 3]) {
        let a = [0.9f32, 0.9, 0.95];
        let (w, h) = (size.width, size.height);
        let mut t = Vec::new();
        let mut data = Vec::new();
        for v in 0..h {
            for u in 0..w {
                // dense haze on the left (t = 0.03, where DCP finds A) to t ≈ 0.9
                let tt =
                    0.03 + 0.87 * u as f32 / (w - 1) as f32 * (0.8 + 0.2 * (v as f32 / h as f32));
                // J: blocky saturated colours, one channel 0 in each 4×4 block
                let k = (u / 4 + 3 * (v / 4)) % 3;
                let j = [0, 1, 2].map(|c| {
                    if c == k {
                        0.0
                    } else {
                        0.2 + 0.5 * (((u / 4 + v / 4 + c) % 4) as f32 / 3.0)
                    }
                });
                for c in 0..3 {
                    data.push(((j[c] * tt + a[c] * (1.0 - tt)) * 255.0).round() as u8);
                }
                t.push(tt);
            }
        }
        (RgbImage::from_vec(size, data).unwrap(), t, a)
    }

    #[test]
    fn dcp_recovers_a_known_transmission() {
        let size = ImageSize::new(160, 120);
        let (img, t_true, a_true) = hazy(size);
        let p = DcpParams {
            guided_radius: 20,
            ..DcpParams::default()
        };
        let (t, a) = dcp_transmission(&img, &p);
        for c in 0..3 {
            assert!(
                (a[c] - a_true[c]).abs() < 0.03,
                "airlight {a:?} vs {a_true:?}"
            );
        }
        // DCP keeps ω = 0.95 of the haze: t̂ ≈ t + 0.05·(1 − t); ignore the 15 px border
        let mut err = 0.0;
        let mut n = 0;
        for v in 8..size.height - 8 {
            for u in 8..size.width - 8 {
                let i = v * size.width + u;
                let expect = t_true[i] + 0.05 * (1.0 - t_true[i]);
                err += (t[i] - expect).abs();
                n += 1;
            }
        }
        let mae = err / n as f32;
        assert!(mae < 0.03, "mean |t̂ − t| = {mae}");
        let d = dcp(&img, &p);
        assert!(d.attention.data().iter().all(|v| (0.0..=1.0).contains(v)));
    }

    #[test]
    fn cap_attention_is_monotone_in_haze() {
        let size = ImageSize::new(64, 48);
        let (img, t_true, _) = hazy(size);
        let d = cap(
            &img,
            &CapParams {
                guided_radius: 8,
                ..CapParams::default()
            },
        );
        // columns further right have higher t (less haze): attention falls left → right
        let col_mean = |u: usize| (0..48).map(|v| d.attention.get(u, v)).sum::<f32>() / 48.0;
        assert!(
            col_mean(8) > col_mean(55),
            "{} {}",
            col_mean(8),
            col_mean(55)
        );
        assert!(t_true[8] < t_true[55]);
    }
}
