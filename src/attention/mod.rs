//! Where depth cannot be trusted: attention maps and restored (dehazed) images.
//!
//! - [`target`]: the supervision signal of SCANet, from a clean/aerosol pair:
//!   Y_aerosol − Y_clean (Y = 0.299R + 0.587G + 0.114B), min-max normalised per image.
//! - [`dcp`]: He et al.'s dark channel prior, with guided-filter refinement.
//! - [`cap`]: Zhu et al.'s colour attenuation prior.
//!
//! Both priors restore J = (I − A)/max(t, t0) + A and give attention = 1 − t (high =
//! more aerosol = less reliable depth). Arrays in, structs out: no files.

pub mod cache;
pub mod filters;
pub mod net;
pub mod priors;
pub mod run;

pub use priors::{cap, dcp, CapParams, DcpParams};

use crate::image::{FloatMap, RgbImage};

/// A restored image and its attention map.
#[derive(Debug, Clone, PartialEq)]
pub struct Dehazed {
    /// Restored RGB.
    pub restored: RgbImage,
    /// Attention in [0, 1] (1 − transmission).
    pub attention: FloatMap,
    /// Estimated airlight (RGB, [0, 1]).
    pub airlight: [f32; 3],
}

/// A restoration method ready to run — the learned network or a prior — the one dispatch
/// that `ra6d dehaze`, `train` and `infer` share.
#[derive(Debug, Clone)]
pub enum Restorer {
    /// The learned SCANet-style network.
    Net(std::sync::Arc<net::Dehazer>),
    /// Dark channel prior.
    Dcp(DcpParams),
    /// Colour attenuation prior.
    Cap(CapParams),
}

impl Restorer {
    /// Restored image and attention map.
    pub fn run(&self, img: &RgbImage) -> Dehazed {
        match self {
            Restorer::Net(n) => n.run(img),
            Restorer::Dcp(p) => dcp(img, p),
            Restorer::Cap(p) => cap(img, p),
        }
    }

    /// What the restorations are a function of: the learned model's weights and
    /// architecture, or the prior and its parameters (FNV-1a 64).
    pub fn fingerprint(&self) -> u64 {
        let text = match self {
            Restorer::Net(n) => format!("net {:016x}", n.fingerprint),
            Restorer::Dcp(p) => format!("dcp {}", serde_json::to_string(p).unwrap_or_default()),
            Restorer::Cap(p) => format!("cap {}", serde_json::to_string(p).unwrap_or_default()),
        };
        crate::io::fnv1a64(text.as_bytes())
    }
}

/// Luminance Y = 0.299R + 0.587G + 0.114B of an 8-bit RGB image, in [0, 255].
pub fn luminance(img: &RgbImage) -> Vec<f32> {
    img.data()
        .chunks_exact(3)
        .map(|p| 0.299 * f32::from(p[0]) + 0.587 * f32::from(p[1]) + 0.114 * f32::from(p[2]))
        .collect()
}

/// The attention target of a pair: Y_aerosol − Y_clean, min-max normalised to [0, 1]
/// (all zeros when the difference is constant). Sizes must match (checked by callers).
pub fn target(clean: &RgbImage, aerosol: &RgbImage) -> FloatMap {
    let (yc, ya) = (luminance(clean), luminance(aerosol));
    let d: Vec<f32> = ya.iter().zip(&yc).map(|(a, c)| a - c).collect();
    let (lo, hi) = d
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), v| {
            (l.min(*v), h.max(*v))
        });
    let span = hi - lo;
    let v = if span > 0.0 {
        d.iter().map(|x| (x - lo) / span).collect()
    } else {
        vec![0.0; d.len()]
    };
    FloatMap::from_vec(clean.size(), v).unwrap_or_else(|_| FloatMap::new(clean.size()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::ImageSize;

    #[test]
    fn target_by_hand() {
        let s = ImageSize::new(3, 1);
        let clean = RgbImage::from_vec(s, vec![10, 10, 10, 100, 100, 100, 50, 50, 50]).unwrap();
        let hazy = RgbImage::from_vec(s, vec![110, 110, 110, 120, 120, 120, 50, 50, 50]).unwrap();
        // differences 100, 20, 0 → (d − 0) / 100
        let t = target(&clean, &hazy);
        let want = [1.0, 0.2, 0.0];
        for (a, b) in t.data().iter().zip(want) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        assert!(target(&clean, &clean).data().iter().all(|v| *v == 0.0));
    }
}
