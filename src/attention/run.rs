//! `ra6d dehaze` over a dataset: restored images and attention maps for the aerosol half
//! of every frame, in parallel, resumable (existing outputs are kept unless forced).

use super::{target, Restorer};
use crate::dataset::{Condition, Dataset, Scene};
use crate::error::{Error, Result};
use crate::io::{exr, png};
use crate::progress::{run_batch, BatchReport, Progress};

/// The attention source.
#[derive(Debug, Clone)]
pub enum Method {
    /// A restoration: the network or a prior.
    Restore(Restorer),
    /// The pair-derived target (attention only; needs the clean half).
    Target,
}

/// Options of [`dehaze_dataset`].
#[derive(Debug, Clone)]
pub struct DehazeConfig {
    /// Split.
    pub split: String,
    /// Objects whose scenes are processed (ids); empty: all.
    pub objects: Vec<u32>,
    /// Method.
    pub method: Method,
    /// Redo frames whose outputs exist.
    pub force: bool,
    /// The part of the frames to process.
    pub shard: crate::progress::Shard,
}

fn one(scene: &Scene, im: u32, method: &Method) -> Result<()> {
    let hazy = png::read_rgb(&scene.rgb_path(Condition::Aerosol, im))?;
    match method {
        Method::Target => {
            let clean_path = scene.rgb_path(Condition::Clean, im);
            let clean = png::read_rgb(&clean_path)?;
            if clean.size() != hazy.size() {
                return Err(Error::invalid(
                    &clean_path,
                    "size",
                    format!(
                        "{} differs from the aerosol RGB ({})",
                        clean.size(),
                        hazy.size()
                    ),
                ));
            }
            exr::write_float_map(&scene.attention_path(im), &target(&clean, &hazy))
        }
        Method::Restore(r) => {
            let d = r.run(&hazy);
            png::write_rgb(&scene.restored_path(im), &d.restored)?;
            exr::write_float_map(&scene.attention_path(im), &d.attention)
        }
    }
}

/// Dehazes every selected frame of the split. Bad frames are reported in the result and
/// the others go on.
pub fn dehaze_dataset(
    ds: &Dataset,
    cfg: &DehazeConfig,
    progress: &dyn Progress,
) -> Result<BatchReport> {
    let frames = ds.frames(&cfg.split, &cfg.objects)?;
    Ok(run_batch(&frames, cfg.shard, "frames", progress, |f| {
        let (scene, im) = (&f.scene, f.im_id);
        let done = scene.attention_path(im).exists()
            && (matches!(cfg.method, Method::Target) || scene.restored_path(im).exists());
        if done && !cfg.force {
            return Ok(false);
        }
        one(scene, im, &cfg.method).map(|_| true)
    }))
}
