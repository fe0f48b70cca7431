//! `ra6d dehaze` over a dataset: restored images and attention maps for the aerosol half
//! of every frame, in parallel, resumable (existing outputs are kept unless forced).

use super::{cap, dcp, target, CapParams, DcpParams};
use crate::dataset::{bop, Condition, Dataset, Scene};
use crate::error::{Error, Result};
use crate::io::{exr, png};
use crate::progress::Progress;
use rayon::prelude::*;

/// The attention source.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// Dark channel prior.
    Dcp(DcpParams),
    /// Colour attenuation prior.
    Cap(CapParams),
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
}

/// What a run did.
#[derive(Debug, Default)]
pub struct DehazeReport {
    /// Frames processed now.
    pub done: usize,
    /// Frames kept from an earlier run.
    pub kept: usize,
    /// Frames that failed, with their errors (the run goes on).
    pub failed: Vec<Error>,
}

fn frames(ds: &Dataset, cfg: &DehazeConfig) -> Result<Vec<(Scene, u32)>> {
    let mut out = Vec::new();
    for scene in ds.scenes(&cfg.split)? {
        let cams = bop::read_scene_camera(&scene.camera_path())?;
        let gt = if scene.gt_path().exists() {
            Some(bop::read_scene_gt(&scene.gt_path())?)
        } else {
            None
        };
        for im in cams.keys() {
            let keep = cfg.objects.is_empty()
                || gt
                    .as_ref()
                    .and_then(|g| g.get(im))
                    .is_some_and(|l| l.iter().any(|e| cfg.objects.contains(&e.obj_id)));
            if keep {
                out.push((scene.clone(), *im));
            }
        }
    }
    Ok(out)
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
        Method::Dcp(p) => {
            let d = dcp(&hazy, p);
            png::write_rgb(&scene.restored_path(im), &d.restored)?;
            exr::write_float_map(&scene.attention_path(im), &d.attention)
        }
        Method::Cap(p) => {
            let d = cap(&hazy, p);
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
) -> Result<DehazeReport> {
    let list = frames(ds, cfg)?;
    progress.start(list.len() as u64, "frames");
    let results: Vec<Result<bool>> = list
        .par_iter()
        .map(|(scene, im)| {
            let done = scene.attention_path(*im).exists()
                && (cfg.method == Method::Target || scene.restored_path(*im).exists());
            let r = if done && !cfg.force {
                Ok(false)
            } else {
                one(scene, *im, &cfg.method).map(|_| true)
            };
            progress.inc(1);
            r
        })
        .collect();
    progress.finish();
    let mut rep = DehazeReport::default();
    for r in results {
        match r {
            Ok(true) => rep.done += 1,
            Ok(false) => rep.kept += 1,
            Err(e) => rep.failed.push(e),
        }
    }
    Ok(rep)
}
