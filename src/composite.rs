//! `ra6d composite`: training objects pasted onto cluttered frames (FFB6D's fused
//! images), written as a plain BOP dataset.
//!
//! Each frame of the source split (plain turntable scenes) gives `copies` composites: the
//! pixels of each annotated instance's `mask_visib` — RGB and depth — are pasted, at the
//! same pixels (so the pose is unchanged), onto a background frame of the same camera,
//! z-tested against the background's depth: wherever the background has a reading in
//! front of the object (an occluder, a distractor), the background stays. The background
//! frames are cluttered scenes (`synth` renders any split whose name does not start with
//! `train` with clutter, distractors and occluders); a background showing a target the
//! pasted frame also shows is not used, and the background's own targets stay annotated
//! (their masks lose the pasted pixels), so that every visible target of a composite is
//! annotated. A composite whose pasted object keeps less than `min_visib` of its
//! silhouette tries another background. The output has one `rgb/` and `depth/`
//! (plain layout): `ra6d fog` gives it its aerosol half with the same aerosol model,
//! so that both halves of a student's composite agree. Deterministic for a seed.

use crate::dataset::bop::{self, CameraEntry, GtEntry, GtInfoEntry};
use crate::dataset::{Condition, Dataset, FrameRef};
use crate::error::{Error, Result};
use crate::image::GrayImage;
use crate::io::png;
use crate::progress::Progress;
use rand::Rng;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// What to composite.
#[derive(Debug, Clone)]
pub struct CompositeConfig {
    /// The dataset of the training frames (read only).
    pub dataset: PathBuf,
    /// Its split.
    pub split: String,
    /// The dataset of the background frames (read only; may be `dataset`).
    pub backgrounds: PathBuf,
    /// Its split.
    pub bg_split: String,
    /// The plain BOP dataset to write.
    pub out: PathBuf,
    /// Split name in `out`.
    pub out_split: String,
    /// Composites per training frame.
    pub copies: usize,
    /// Fewest visible share of a pasted instance (of its silhouette).
    pub min_visib: f64,
    /// Seed.
    pub seed: u64,
}

/// What a run did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct CompositeReport {
    /// Composites written.
    pub written: usize,
    /// Training frames for which no background left enough of the object visible.
    pub skipped: usize,
    /// Mean visible share of the pasted instances.
    pub mean_visib: f64,
}

/// A background frame: its data, read once.
struct Background {
    rgb: crate::image::RgbImage,
    depth: crate::image::DepthMap,
    k: Vec<f64>,
    gt: Vec<GtEntry>,
    info: Vec<GtInfoEntry>,
    masks: Vec<GrayImage>,
}

fn read_background(f: &FrameRef, gt: &[GtEntry], info: &[GtInfoEntry]) -> Result<Background> {
    let cond = f.scene.conditions()[0];
    let masks = (0..gt.len())
        .map(|k| png::read_mask(&f.scene.mask_visib_path(f.im_id, k)))
        .collect::<Result<Vec<_>>>()?;
    Ok(Background {
        rgb: png::read_rgb(&f.scene.rgb_path(cond, f.im_id))?,
        depth: png::read_depth(&f.scene.depth_path(cond, f.im_id), f.camera.depth_scale)?,
        k: f.camera.cam_k.clone(),
        gt: gt.to_vec(),
        info: info.to_vec(),
        masks,
    })
}

/// One composite: image, depth, GT, GT info and masks.
struct Composite {
    rgb: crate::image::RgbImage,
    depth: crate::image::DepthMap,
    gt: Vec<GtEntry>,
    info: Vec<GtInfoEntry>,
    masks: Vec<GrayImage>,
    visib: f64,
}

fn paste(
    fg_rgb: &crate::image::RgbImage,
    fg_depth: &crate::image::DepthMap,
    fg_gt: &[GtEntry],
    fg_info: &[GtInfoEntry],
    fg_masks: &[GrayImage],
    bg: &Background,
    min_visib: f64,
) -> Option<Composite> {
    let size = fg_depth.size();
    if bg.depth.size() != size || bg.rgb.size() != size {
        return None;
    }
    let mut rgb = bg.rgb.clone();
    let mut depth = bg.depth.clone();
    let mut taken = vec![false; size.area()];
    let mut masks = Vec::new();
    let mut visib_min = 1.0f64;
    for (j, m) in fg_masks.iter().enumerate() {
        let mut out = GrayImage::new(size);
        let mut n = 0u64;
        for (i, &mv) in m.data().iter().enumerate() {
            if mv == 0 {
                continue;
            }
            let (u, v) = (i % size.width, i / size.width);
            let df = fg_depth.mm(u, v);
            let db = bg.depth.mm(u, v);
            let front = match (df, db) {
                (Some(a), Some(b)) => a < b,
                _ => true,
            };
            if front {
                rgb.pixel_mut(u, v).copy_from_slice(fg_rgb.pixel(u, v));
                depth.raw.set(u, v, fg_depth.raw.get(u, v));
                out.set(u, v, 255);
                taken[i] = true;
                n += 1;
            }
        }
        let all = fg_info
            .get(j)
            .and_then(|e| e.px_count_all)
            .unwrap_or_else(|| m.data().iter().filter(|&&x| x > 0).count() as u64)
            .max(1);
        visib_min = visib_min.min(n as f64 / all as f64);
        masks.push((out, n, all));
    }
    if visib_min < min_visib {
        return None;
    }
    let mut gt = fg_gt.to_vec();
    let mut info: Vec<GtInfoEntry> = Vec::new();
    let mut out_masks = Vec::new();
    let mut vis_sum = 0.0;
    for (j, (m, n, all)) in masks.into_iter().enumerate() {
        let mut e = fg_info.get(j).cloned().unwrap_or_default();
        let vf = n as f64 / all as f64;
        vis_sum += vf;
        e.px_count_visib = Some(n);
        e.visib_fract = Some(vf);
        e.bbox_visib = crate::synth::bbox_of(&m);
        info.push(e);
        out_masks.push(m);
    }
    // the background's own targets, minus the pasted pixels
    for (j, g) in bg.gt.iter().enumerate() {
        let mut m = bg.masks[j].clone();
        let mut n = 0u64;
        for (x, &t) in m.data_mut().iter_mut().zip(&taken) {
            if t {
                *x = 0;
            }
            if *x > 0 {
                n += 1;
            }
        }
        let mut e = bg.info.get(j).cloned().unwrap_or_default();
        let all = e.px_count_all.unwrap_or(n).max(1);
        e.px_count_visib = Some(n);
        e.visib_fract = Some(n as f64 / all as f64);
        e.bbox_visib = crate::synth::bbox_of(&m);
        gt.push(g.clone());
        info.push(e);
        out_masks.push(m);
    }
    Some(Composite {
        rgb,
        depth,
        gt,
        info,
        masks: out_masks,
        visib: vis_sum / fg_masks.len().max(1) as f64,
    })
}

/// A scene's composites by image id: camera, GT and GT info.
type SceneOut = BTreeMap<u32, (CameraEntry, Vec<GtEntry>, Vec<GtInfoEntry>)>;
/// One training frame's output: scene id, its composites, how many, their summed
/// visible share, and whether a copy found no background.
type FrameOut = (u32, SceneOut, usize, f64, bool);

/// Writes the composites. The output must not exist yet or be a previous run's output.
pub fn run(cfg: &CompositeConfig, progress: &dyn Progress) -> Result<CompositeReport> {
    if cfg.copies == 0 {
        return Err(Error::setting("copies", "expected at least 1"));
    }
    let ds = Dataset::open(&cfg.dataset)?;
    let bg_ds = Dataset::open(&cfg.backgrounds)?;
    let frames = ds.frames(&cfg.split, &[])?;
    let bg_frames = bg_ds.frames(&cfg.bg_split, &[])?;
    if bg_frames.is_empty() {
        return Err(Error::Usage(format!(
            "{}: split {} has no frames",
            cfg.backgrounds.display(),
            cfg.bg_split
        )));
    }
    // ground truth of every scene involved
    let mut gts: BTreeMap<PathBuf, BTreeMap<u32, Vec<GtEntry>>> = BTreeMap::new();
    let mut infos: BTreeMap<PathBuf, BTreeMap<u32, Vec<GtInfoEntry>>> = BTreeMap::new();
    for f in frames.iter().chain(&bg_frames) {
        if !gts.contains_key(&f.scene.dir) {
            let gt = bop::read_scene_gt(&f.scene.gt_path())?;
            let info = if f.scene.gt_info_path().exists() {
                bop::read_scene_gt_info(&f.scene.gt_info_path())?
            } else {
                BTreeMap::new()
            };
            gts.insert(f.scene.dir.clone(), gt);
            infos.insert(f.scene.dir.clone(), info);
        }
    }
    let lookup = |f: &FrameRef| -> (Vec<GtEntry>, Vec<GtInfoEntry>) {
        (
            gts[&f.scene.dir].get(&f.im_id).cloned().unwrap_or_default(),
            infos[&f.scene.dir]
                .get(&f.im_id)
                .cloned()
                .unwrap_or_default(),
        )
    };
    progress.start(bg_frames.len() as u64, "backgrounds read");
    let bgs: Vec<Background> = bg_frames
        .par_iter()
        .map(|f| {
            let (g, i) = lookup(f);
            let b = read_background(f, &g, &i);
            progress.inc(1);
            b
        })
        .collect::<Result<_>>()?;
    progress.finish();
    // models/ as they are
    crate::fog::link_tree(&ds.root.join("models"), &cfg.out.join("models"), false)?;
    progress.start(frames.len() as u64, "composites");
    let results: Vec<Result<FrameOut>> = frames
        .par_iter()
        .map(|f| {
            let r = (|| {
                let (gt, info) = lookup(f);
                let cond = if f.scene.conditions().contains(&Condition::Clean) {
                    Condition::Clean
                } else {
                    f.scene.conditions()[0]
                };
                let rgb = png::read_rgb(&f.scene.rgb_path(cond, f.im_id))?;
                let depth =
                    png::read_depth(&f.scene.depth_path(cond, f.im_id), f.camera.depth_scale)?;
                let masks = (0..gt.len())
                    .map(|k| png::read_mask(&f.scene.mask_visib_path(f.im_id, k)))
                    .collect::<Result<Vec<_>>>()?;
                let ids: Vec<u32> = gt.iter().map(|e| e.obj_id).collect();
                let mut rng =
                    crate::seed::rng(cfg.seed, &[u64::from(f.scene.id), u64::from(f.im_id)]);
                let mut out = SceneOut::new();
                let (mut written, mut vis) = (0usize, 0.0);
                let mut skipped = false;
                let dir = cfg
                    .out
                    .join(&cfg.out_split)
                    .join(f.scene.dir.file_name().unwrap_or_default());
                for c in 0..cfg.copies {
                    let mut made = None;
                    for _ in 0..20 {
                        let b = &bgs[rng.random_range(0..bgs.len())];
                        if b.k != f.camera.cam_k || b.gt.iter().any(|e| ids.contains(&e.obj_id)) {
                            continue;
                        }
                        if let Some(x) = paste(&rgb, &depth, &gt, &info, &masks, b, cfg.min_visib) {
                            made = Some(x);
                            break;
                        }
                    }
                    let Some(x) = made else {
                        skipped = true;
                        continue;
                    };
                    let im = f.im_id * cfg.copies as u32 + c as u32;
                    png::write_rgb(&dir.join("rgb").join(format!("{im:06}.png")), &x.rgb)?;
                    png::write_depth(&dir.join("depth").join(format!("{im:06}.png")), &x.depth)?;
                    for (j, m) in x.masks.iter().enumerate() {
                        png::write_gray(
                            &dir.join("mask_visib").join(format!("{im:06}_{j:06}.png")),
                            m,
                        )?;
                    }
                    written += 1;
                    vis += x.visib;
                    out.insert(im, (f.camera.clone(), x.gt, x.info));
                }
                Ok((f.scene.id, out, written, vis, skipped))
            })();
            progress.inc(1);
            r
        })
        .collect();
    progress.finish();
    let mut scenes: BTreeMap<u32, SceneOut> = BTreeMap::new();
    let mut rep = CompositeReport::default();
    let mut vis = 0.0;
    for r in results {
        let (sid, out, w, v, skipped) = r?;
        rep.written += w;
        vis += v;
        rep.skipped += usize::from(skipped);
        if !out.is_empty() {
            scenes.entry(sid).or_default().extend(out);
        }
    }
    rep.mean_visib = vis / rep.written.max(1) as f64;
    for (sid, out) in scenes {
        let dir = cfg.out.join(&cfg.out_split).join(format!("{sid:06}"));
        let cams: BTreeMap<u32, CameraEntry> = out.iter().map(|(k, v)| (*k, v.0.clone())).collect();
        let gt: BTreeMap<u32, Vec<GtEntry>> = out.iter().map(|(k, v)| (*k, v.1.clone())).collect();
        let info: BTreeMap<u32, Vec<GtInfoEntry>> =
            out.iter().map(|(k, v)| (*k, v.2.clone())).collect();
        bop::write_id_map(&dir.join("scene_camera.json"), &cams)?;
        bop::write_id_map(&dir.join("scene_gt.json"), &gt)?;
        bop::write_id_map(&dir.join("scene_gt_info.json"), &info)?;
    }
    Ok(rep)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::{DepthMap, Image, ImageSize, RgbImage};

    #[test]
    fn the_object_is_pasted_where_it_is_in_front_only() {
        // 4×1 frame: the object covers pixels 0..3 at 500 mm; the background has an
        // occluder at 400 mm on pixel 1, a far wall at 900 mm on 0 and 2, no reading on 3
        let size = ImageSize::new(4, 1);
        let fg_rgb = RgbImage::filled(size, 200);
        let fg_depth = DepthMap::new(
            Image::from_vec(size, vec![500, 500, 500, 500]).unwrap(),
            1.0,
        );
        let mut mask = GrayImage::new(size);
        for u in 0..4 {
            mask.set(u, 0, 255);
        }
        let bg = Background {
            rgb: RgbImage::filled(size, 10),
            depth: DepthMap::new(Image::from_vec(size, vec![900, 400, 900, 0]).unwrap(), 1.0),
            k: vec![],
            gt: vec![],
            info: vec![],
            masks: vec![],
        };
        let info = vec![GtInfoEntry {
            px_count_all: Some(4),
            ..GtInfoEntry::default()
        }];
        let c = paste(&fg_rgb, &fg_depth, &[], &info, &[mask.clone()], &bg, 0.5).unwrap();
        assert_eq!(c.depth.raw.data(), &[500, 400, 500, 500]);
        assert_eq!(c.rgb.pixel(1, 0), &[10, 10, 10]);
        assert_eq!(c.rgb.pixel(3, 0), &[200, 200, 200]);
        assert_eq!(c.masks[0].data(), &[255, 0, 255, 255]);
        assert_eq!(c.info[0].visib_fract, Some(0.75));
        // below min_visib: no composite
        assert!(paste(&fg_rgb, &fg_depth, &[], &info, &[mask], &bg, 0.8).is_none());
    }
}
