//! `ra6d dehaze` over a dataset: restored images and attention maps for the aerosol half
//! of every frame, in parallel, resumable (existing outputs are kept unless forced).

use super::{target, Restorer};
use crate::batch::{run_batch, BatchReport};
use crate::dataset::provenance::{self, Derived, Provenance};
use crate::dataset::{Condition, Dataset, Scene};
use crate::error::{Error, Result};
use crate::io::{exr, png};
use crate::progress::Progress;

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
    pub shard: crate::batch::Shard,
    /// What the maps are recorded as made by ([`Method::provenance`] fills it in).
    pub provenance: Provenance,
}

impl Method {
    /// The record of this method's maps: `model_dir` for the network.
    pub fn provenance(&self, model_dir: Option<&std::path::Path>) -> Result<Provenance> {
        let p = |m: &str, s: serde_json::Value| Provenance::new("ra6d dehaze", m, s);
        Ok(match self {
            Method::Target => p("target", serde_json::Value::Null),
            Method::Restore(Restorer::Dcp(d)) => {
                p("dcp", serde_json::to_value(d).unwrap_or_default())
            }
            Method::Restore(Restorer::Cap(c)) => {
                p("cap", serde_json::to_value(c).unwrap_or_default())
            }
            Method::Restore(Restorer::Net(_)) => {
                let dir = model_dir.ok_or_else(|| {
                    Error::Internal("the network's provenance needs its model folder".into())
                })?;
                p("net", serde_json::Value::Null).with_model(dir, &dir.join("model.safetensors"))?
            }
        })
    }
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
    // claim the folders of every scene of this shard's frames before writing a frame
    let scenes = provenance::scenes_of(&frames, |i| cfg.shard.keeps(i));
    for scene in &scenes {
        if matches!(cfg.method, Method::Restore(_)) {
            provenance::claim(scene, Derived::Restored, &cfg.provenance, cfg.force)?;
        }
        provenance::claim(scene, Derived::Attention, &cfg.provenance, cfg.force)?;
    }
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
