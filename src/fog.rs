//! `ra6d fog`: the `synth` aerosol model applied to the frames of a real (plain-layout)
//! BOP dataset, writing the paired layout with the same ground truth.
//!
//! Per frame: the real depth's holes are filled (push-pull) for the optical depth only; a
//! ground plane is fitted to the back-projected depth (RANSAC, then least squares) to
//! say which way is "up" (the camera's −y when no plane fits); the steam plumes of
//! [`crate::synth::aerosol::DensityField`] rise from that ground near the objects of the
//! frame's ground truth (or the depth's centre) and between them and the camera; the
//! optical depth is integrated along each pixel's ray through the filled depth; the RGB
//! is hazed in linear light (sRGB decoded, I = J·t + A·(1 − t) with forward-scatter blur,
//! encoded again); the real depth gets only the aerosol's degradations (τ-driven coherent
//! dropout, too-near medium returns, the aerosol's extra noise): it already carries its
//! sensor's noise, holes and shadows. The clean half is the real frame itself
//! (hard-linked where the file system allows, else copied), as are the masks; the scene
//! JSON files and `models/` are copied. Every frame is seeded from the seed and its ids only;
//! a frame whose files and record (`<scene>/.ra6d/fog_<im>.json`) exist is kept.

use crate::batch::Shard;
use crate::camera::Intrinsics;
use crate::dataset::{bop, Condition, Dataset, SceneLayout};
use crate::error::{Error, Result};
use crate::image::{DepthMap, FloatMap, Image, ImageSize, RgbImage};
use crate::io::{exr, png};
use crate::progress::Progress;
use crate::seed as noise;
use crate::synth::aerosol::{self, AerosolParams, DensityField, Region};
use crate::synth::scene::Draw;
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What to fog.
#[derive(Debug, Clone)]
pub struct FogConfig {
    /// The plain BOP dataset (read only).
    pub dataset: PathBuf,
    /// The paired dataset to write.
    pub out: PathBuf,
    /// Splits to fog (empty: every split of the dataset).
    pub splits: Vec<String>,
    /// Global seed.
    pub seed: u64,
    /// Aerosol parameters (`density` scales every frame's level).
    pub params: AerosolParams,
    /// Also write `aerosol/optical_depth/*.exr`.
    pub write_optical_depth: bool,
    /// The part of the frames to fog.
    pub shard: Shard,
}

/// What a run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FogReport {
    /// Frames fogged now.
    pub fogged: usize,
    /// Frames kept from an earlier run.
    pub kept: usize,
    /// Frames whose "up" came from a fitted ground plane.
    pub plane_fitted: usize,
    /// Files hard-linked (the rest of the clean half was copied).
    pub linked: usize,
}

/// The ground plane of a frame in the camera frame: `normal · p = offset` (mm), the
/// normal pointing up (towards the camera's side).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Ground {
    /// Unit normal, camera frame.
    pub normal: [f64; 3],
    /// Plane offset (mm).
    pub offset: f64,
    /// Share of the sampled depth points on the plane (0 for the fallback).
    pub inliers: f64,
    /// Whether the plane was fitted (else: the camera's −y through the lowest points).
    pub fitted: bool,
}

/// Per-frame record, written last: the frame is complete when it exists.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
struct FogRecord {
    level: f64,
    ground: Ground,
    mean_tau: f64,
}

/// Fills the holes (0) of a depth map by push-pull: a pyramid of 2×2 means of the valid
/// values, then each hole takes the value of the first coarser level that has one. Used
/// for the optical depth only; a map without any valid value stays empty.
pub fn fill_holes(depth: &[f32], size: ImageSize) -> Vec<f32> {
    let mut levels: Vec<(Vec<f32>, usize, usize)> = vec![(depth.to_vec(), size.width, size.height)];
    loop {
        let (cur, w, h) = levels.last().expect("a level");
        if !cur.iter().any(|d| *d <= 0.0) || (*w == 1 && *h == 1) {
            break;
        }
        let (nw, nh) = (w.div_ceil(2), h.div_ceil(2));
        let mut next = vec![0.0f32; nw * nh];
        for y in 0..nh {
            for x in 0..nw {
                let (mut s, mut n) = (0.0f32, 0u32);
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let (u, v) = (2 * x + dx, 2 * y + dy);
                    if u < *w && v < *h && cur[v * w + u] > 0.0 {
                        s += cur[v * w + u];
                        n += 1;
                    }
                }
                if n > 0 {
                    next[y * nw + x] = s / n as f32;
                }
            }
        }
        levels.push((next, nw, nh));
    }
    for l in (0..levels.len() - 1).rev() {
        let (coarse, cw, ch) = levels[l + 1].clone();
        let (fine, w, _) = &mut levels[l];
        for (i, d) in fine.iter_mut().enumerate() {
            if *d <= 0.0 {
                // bilinear between the coarse level's (filled) values, over those present
                let (u, v) = (i % *w, i / *w);
                let x = ((u as f32 + 0.5) / 2.0 - 0.5).clamp(0.0, (cw - 1) as f32);
                let y = ((v as f32 + 0.5) / 2.0 - 0.5).clamp(0.0, (ch - 1) as f32);
                let (x0, y0) = (x as usize, y as usize);
                let (x1, y1) = ((x0 + 1).min(cw - 1), (y0 + 1).min(ch - 1));
                let (fx, fy) = (x - x0 as f32, y - y0 as f32);
                let (mut s, mut n) = (0.0f32, 0.0f32);
                for (xx, yy, wt) in [
                    (x0, y0, (1.0 - fx) * (1.0 - fy)),
                    (x1, y0, fx * (1.0 - fy)),
                    (x0, y1, (1.0 - fx) * fy),
                    (x1, y1, fx * fy),
                ] {
                    let c = coarse[yy * cw + xx];
                    if c > 0.0 && wt > 0.0 {
                        s += c * wt;
                        n += wt;
                    }
                }
                if n > 0.0 {
                    *d = s / n;
                }
            }
        }
    }
    levels.swap_remove(0).0
}

/// Back-projected valid depth on a grid of at most ~`max_points` samples (mm, camera).
fn sample_points(
    depth: &[f32],
    k: &Intrinsics,
    size: ImageSize,
    max_points: usize,
) -> Vec<Vector3<f64>> {
    let stride = ((size.area() as f64 / max_points as f64).sqrt().ceil() as usize).max(1);
    let mut out = Vec::new();
    for v in (0..size.height).step_by(stride) {
        for u in (0..size.width).step_by(stride) {
            let z = depth[v * size.width + u];
            if z > 0.0 {
                let p = k.back_project(u as f64, v as f64, f64::from(z));
                out.push(Vector3::new(p.x, p.y, p.z));
            }
        }
    }
    out
}

/// Fits the ground plane to the sampled points: RANSAC over planes whose normal is within
/// 50° of the camera's −y (image up), inlier band 1.5 % of the median depth (≥ 8 mm),
/// accepted when ≥ 15 % of the points lie on it, then refined by least squares on its
/// inliers. Falls back to the camera's −y through the 98th percentile of the points' y.
pub fn fit_ground(points: &[Vector3<f64>], seed: u64) -> Ground {
    let up_cam = Vector3::new(0.0, -1.0, 0.0);
    let fallback = || {
        let mut ys: Vec<f64> = points.iter().map(|p| p.y).collect();
        ys.sort_by(f64::total_cmp);
        let y = ys
            .get(((ys.len() as f64 * 0.98) as usize).min(ys.len().saturating_sub(1)))
            .copied()
            .unwrap_or(500.0);
        // −y · p = −y_ground
        Ground {
            normal: [0.0, -1.0, 0.0],
            offset: -y,
            inliers: 0.0,
            fitted: false,
        }
    };
    if points.len() < 30 {
        return fallback();
    }
    let mut zs: Vec<f64> = points.iter().map(|p| p.z).collect();
    zs.sort_by(f64::total_cmp);
    let band = (0.015 * zs[zs.len() / 2]).max(8.0);
    let n = points.len();
    let mut best: Option<(usize, Vector3<f64>, f64)> = None;
    for it in 0..300u64 {
        let pick = |j: u64| (noise::hash(seed, &[it, j]) % n as u64) as usize;
        let (a, b, c) = (points[pick(0)], points[pick(1)], points[pick(2)]);
        let nrm = (b - a).cross(&(c - a));
        if nrm.norm() < 1e-9 {
            continue;
        }
        let mut nrm = nrm.normalize();
        if nrm.dot(&up_cam) < 0.0 {
            nrm = -nrm;
        }
        if nrm.dot(&up_cam) < 50f64.to_radians().cos() {
            continue;
        }
        let off = nrm.dot(&a);
        let count = points
            .iter()
            .filter(|p| (nrm.dot(p) - off).abs() < band)
            .count();
        if best.is_none_or(|(bc, _, _)| count > bc) {
            best = Some((count, nrm, off));
        }
    }
    let Some((count, nrm, off)) = best else {
        return fallback();
    };
    if (count as f64) < 0.15 * n as f64 {
        return fallback();
    }
    // least squares on the inliers: the normal is the smallest eigenvector of the scatter
    let inl: Vec<&Vector3<f64>> = points
        .iter()
        .filter(|p| (nrm.dot(p) - off).abs() < band)
        .collect();
    let mean = inl.iter().fold(Vector3::zeros(), |s, p| s + **p) / inl.len() as f64;
    let mut cov = Matrix3::zeros();
    for p in &inl {
        let d = **p - mean;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .fold(
            (0, f64::INFINITY),
            |b, (i, v)| if *v < b.1 { (i, *v) } else { b },
        );
    let mut normal: Vector3<f64> = eig.eigenvectors.column(imin).into();
    if normal.dot(&up_cam) < 0.0 {
        normal = -normal;
    }
    let offset = normal.dot(&mean);
    // the camera (origin) must be above the ground: normal · 0 − offset > 0
    if offset > 0.0 {
        return fallback();
    }
    Ground {
        normal: normal.into(),
        offset,
        inliers: count as f64 / n as f64,
        fitted: true,
    }
}

/// The world frame of a frame's field: origin on the ground below `focus_cam` (mm,
/// camera), z up. Returns (rotation camera → world, camera centre in world metres,
/// focus in world metres).
fn world_frame(
    ground: &Ground,
    focus_cam: Vector3<f64>,
) -> (Matrix3<f64>, Vector3<f64>, Vector3<f64>) {
    let ez = Vector3::from(ground.normal);
    let origin = focus_cam - ez * (ez.dot(&focus_cam) - ground.offset);
    let x_cam = Vector3::new(1.0, 0.0, 0.0);
    let ex = (x_cam - ez * ez.dot(&x_cam))
        .try_normalize(1e-9)
        .unwrap_or_else(|| {
            let z_cam = Vector3::new(0.0, 0.0, 1.0);
            (z_cam - ez * ez.dot(&z_cam)).normalize()
        });
    let ey = ez.cross(&ex);
    let rot = Matrix3::from_rows(&[ex.transpose(), ey.transpose(), ez.transpose()]);
    let cam = rot * (-origin) / 1000.0;
    let focus = rot * (focus_cam - origin) / 1000.0;
    (rot, cam, focus)
}

/// sRGB decoding of an 8-bit value to linear light.
fn srgb_to_linear(c: u8) -> f32 {
    let x = f32::from(c) / 255.0;
    if x <= 0.04045 {
        x / 12.92
    } else {
        ((x + 0.055) / 1.055).powf(2.4)
    }
}

/// sRGB encoding of linear light in [0, 1].
pub fn linear_to_srgb(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// One fogged frame, in memory.
#[derive(Debug, Clone)]
pub struct FoggedFrame {
    /// Aerosol RGB.
    pub rgb: RgbImage,
    /// Aerosol depth (mm, 0 = no reading).
    pub depth_mm: Vec<f32>,
    /// Optical depth per pixel.
    pub tau: Vec<f32>,
    /// The frame's aerosol level (after the density multiplier).
    pub level: f64,
    /// The ground plane used.
    pub ground: Ground,
}

/// A frame's medium in the world frame of its ground (`world_frame`): the density
/// field around the scene's `points` (camera frame, mm) and the camera, its level drawn
/// from `seed`, and the optical depth of every pixel through the `filled` depth. The
/// rays go from the camera to each pixel's surface in the world frame: `optical_depth`
/// takes the camera-to-world rotation, the one that puts the points in the field.
#[allow(clippy::too_many_arguments)]
fn medium(
    filled: &[f32],
    points: &[Vector3<f64>],
    k: &Intrinsics,
    size: ImageSize,
    ground: &Ground,
    focus_cam: Vector3<f64>,
    p: &AerosolParams,
    seed: u64,
) -> (DensityField, aerosol::OpticalDepth, f64) {
    let (rot, cam, focus) = world_frame(ground, focus_cam);
    // the field covers the scene's points and the camera, from the ground to the plumes'
    // rise; the voxel grows for very large scenes (≤ ~2 M voxels)
    let (mut lo, mut hi) = (cam, cam);
    for q in points.iter().map(|p| rot * p / 1000.0 + cam) {
        lo = lo.inf(&q);
        hi = hi.sup(&q);
    }
    let pad = 0.3;
    let region = Region {
        min: [lo.x - pad, lo.y - pad, 0.0],
        max: [hi.x + pad, hi.y + pad, hi.z.max(p.plume_rise) + pad],
    };
    let volume: f64 = (0..3).map(|a| region.max[a] - region.min[a]).product();
    let mut params = p.clone();
    params.voxel = p.voxel.max((volume / 2.0e6).cbrt());
    let mut draw = Draw::new(seed);
    let u = draw.uniform(0.0, 1.0);
    let level = p.density * (p.level_min.ln() + u * (p.level_max.ln() - p.level_min.ln())).exp();
    let field = DensityField::new(&params, level, noise::hash(seed, &[11]), region, focus, cam);
    let optical = aerosol::optical_depth(&field, &params, k, size, filled, &rot, &cam);
    (field, optical, level)
}

/// Fogs one real frame. `depth_mm` is the real depth (0 = hole), `focus_mm` where the
/// plumes gather (camera frame; `None`: the depth's centre).
pub fn fog_frame(
    rgb: &RgbImage,
    depth_mm: &[f32],
    k: &Intrinsics,
    focus_mm: Option<Vector3<f64>>,
    p: &AerosolParams,
    seed: u64,
) -> FoggedFrame {
    let size = rgb.size();
    let filled = fill_holes(depth_mm, size);
    let points = sample_points(&filled, k, size, 20_000);
    let ground = fit_ground(
        &sample_points(depth_mm, k, size, 20_000),
        noise::hash(seed, &[21]),
    );
    let focus_cam = focus_mm.unwrap_or_else(|| {
        // the median depth of the central quarter, on the optical axis through the centre
        let (w, h) = (size.width, size.height);
        let mut zs: Vec<f32> = (h / 4..3 * h / 4)
            .flat_map(|v| (w / 4..3 * w / 4).map(move |u| (u, v)))
            .map(|(u, v)| filled[v * w + u])
            .filter(|z| *z > 0.0)
            .collect();
        zs.sort_by(f32::total_cmp);
        let z = zs.get(zs.len() / 2).copied().map_or(1000.0, f64::from);
        let c = k.back_project(w as f64 / 2.0, h as f64 / 2.0, z);
        Vector3::new(c.x, c.y, c.z)
    });
    let (_, optical, level) = medium(&filled, &points, k, size, &ground, focus_cam, p, seed);
    let clean: Vec<[f32; 3]> = rgb
        .data()
        .chunks_exact(3)
        .map(|c| {
            [
                srgb_to_linear(c[0]),
                srgb_to_linear(c[1]),
                srgb_to_linear(c[2]),
            ]
        })
        .collect();
    let hazy = aerosol::hazy_rgb(&clean, &optical.tau, size, p, noise::hash(seed, &[12]));
    let bytes: Vec<u8> = hazy
        .iter()
        .flat_map(|px| px.map(|c| (linear_to_srgb(c) * 255.0).round() as u8))
        .collect();
    let rgb = Image::from_vec(size, bytes).unwrap_or_else(|_| RgbImage::new(size));
    let depth =
        aerosol::degrade_real_depth(depth_mm, &optical, k, size, p, noise::hash(seed, &[16]));
    FoggedFrame {
        rgb,
        depth_mm: depth,
        tau: optical.tau,
        level,
        ground,
    }
}

/// The seed of one frame: the global seed and the frame's ids only.
fn frame_seed(seed: u64, split: &str, scene: u32, im: u32) -> u64 {
    crate::synth::frame_seed(noise::hash(seed, &[0xF06]), split, scene, im)
}

/// Links `src` to `dst` (a hard link where the file system allows, else a copy); an
/// existing `dst` is kept. Returns whether it linked.
fn link_or_copy(src: &Path, dst: &Path) -> Result<bool> {
    if dst.exists() {
        return Ok(false);
    }
    if let Some(dir) = dst.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    if std::fs::hard_link(src, dst).is_ok() {
        return Ok(true);
    }
    let bytes = crate::io::read_bytes(src)?;
    crate::io::write_bytes_atomic(dst, &bytes)?;
    Ok(false)
}

/// Links (`link`) or copies every file of `src` (recursively) into `dst`; returns the
/// number linked. An existing file of `dst` is kept.
pub(crate) fn link_tree(src: &Path, dst: &Path, link: bool) -> Result<usize> {
    let mut linked = 0;
    let mut entries: Vec<PathBuf> = std::fs::read_dir(src)
        .map_err(|e| Error::io(src, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    entries.sort();
    for p in entries {
        let name = p.file_name().expect("a file name");
        let to = dst.join(name);
        if p.is_dir() {
            linked += link_tree(&p, &to, link)?;
        } else if link {
            linked += usize::from(link_or_copy(&p, &to)?);
        } else if !to.exists() {
            copy_file(&p, &to)?;
        }
    }
    Ok(linked)
}

/// Copies a file's bytes (JSON files and models: the output must not share them with
/// the input).
fn copy_file(src: &Path, dst: &Path) -> Result<()> {
    if let Some(dir) = dst.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let bytes = crate::io::read_bytes(src)?;
    crate::io::write_bytes_atomic(dst, &bytes)
}

/// Fogs the dataset (or completes an earlier run).
pub fn run(cfg: &FogConfig, progress: &dyn Progress) -> Result<FogReport> {
    cfg.params
        .check()
        .map_err(|m| Error::Usage(format!("aerosol parameter {m}")))?;
    let ds = Dataset::open(&cfg.dataset)?;
    // the path as it will resolve (the nearest existing ancestor, canonicalised)
    fn resolved(p: &Path) -> Option<PathBuf> {
        let abs = std::path::absolute(p).ok()?;
        match abs.canonicalize() {
            Ok(c) => Some(c),
            Err(_) => Some(resolved(abs.parent()?)?.join(abs.file_name()?)),
        }
    }
    let same = |a: &Path, b: &Path| match (resolved(a), resolved(b)) {
        (Some(a), Some(b)) => b.starts_with(&a) || a.starts_with(&b),
        _ => false,
    };
    if same(&cfg.dataset, &cfg.out) {
        return Err(Error::setting(
            "out",
            format!(
                "{}: must lie outside the input dataset {} (inputs are never modified)",
                cfg.out.display(),
                cfg.dataset.display()
            ),
        ));
    }
    let splits = if cfg.splits.is_empty() {
        ds.splits()?
    } else {
        cfg.splits.clone()
    };
    if splits.is_empty() {
        return Err(Error::invalid(
            &cfg.dataset,
            "splits",
            "no split folder with scenes",
        ));
    }
    struct Job {
        split: String,
        scene: crate::dataset::Scene,
        out_scene: PathBuf,
        im: u32,
        camera: bop::CameraEntry,
        k: Intrinsics,
        focus: Option<Vector3<f64>>,
    }
    let mut jobs = Vec::new();
    let mut report = FogReport::default();
    let mut k = 0usize;
    for split in &splits {
        for scene in ds.scenes(split)? {
            if scene.layout != SceneLayout::Plain {
                return Err(Error::invalid(
                    &scene.dir,
                    "layout",
                    "already paired (clean/ or aerosol/ halves): fog reads a plain BOP dataset",
                ));
            }
            let cams = bop::read_scene_camera(&scene.camera_path())?;
            let gt = if scene.gt_path().exists() {
                bop::read_scene_gt(&scene.gt_path())?
            } else {
                Default::default()
            };
            let out_scene = cfg.out.join(split).join(format!("{:06}", scene.id));
            for (im, camera) in cams {
                k += 1;
                if !cfg.shard.keeps(k - 1) {
                    continue;
                }
                let k = camera.intrinsics_of(&scene.camera_path(), im)?;
                let ts: Vec<Vector3<f64>> = gt
                    .get(&im)
                    .map(|l| l.iter().map(|e| e.pose().t).collect())
                    .unwrap_or_default();
                let focus = (!ts.is_empty())
                    .then(|| ts.iter().fold(Vector3::zeros(), |s, t| s + t) / ts.len() as f64);
                jobs.push(Job {
                    split: split.clone(),
                    scene: scene.clone(),
                    out_scene: out_scene.clone(),
                    im,
                    camera,
                    k,
                    focus,
                });
            }
        }
    }
    // models/ and the parameters first (shared by all shards; rewriting is harmless)
    link_tree(&ds.root.join("models"), &cfg.out.join("models"), false)?;
    let params_json = serde_json::to_string_pretty(&cfg.params).map_err(|source| Error::Json {
        path: cfg.out.join("aerosol_params.json"),
        source,
    })? + "\n";
    crate::io::write_bytes_atomic(&cfg.out.join("aerosol_params.json"), params_json.as_bytes())?;
    progress.start(jobs.len() as u64, "frames");
    let results: Vec<Result<(bool, bool, usize)>> = jobs
        .par_iter()
        .map(|j| {
            let f = format!("{:06}", j.im);
            let src_rgb = j.scene.rgb_path(Condition::Clean, j.im);
            let src_depth = j.scene.depth_path(Condition::Clean, j.im);
            let rgb_name = src_rgb.file_name().expect("a file name");
            let out_rgb = j
                .out_scene
                .join("aerosol")
                .join("rgb")
                .join(format!("{f}.png"));
            let out_depth = j
                .out_scene
                .join("aerosol")
                .join("depth")
                .join(format!("{f}.png"));
            let out_tau = j
                .out_scene
                .join("aerosol")
                .join("optical_depth")
                .join(format!("{f}.exr"));
            let record = j.out_scene.join(".ra6d").join(format!("fog_{f}.json"));
            let mut linked = 0;
            for (src, dst) in [
                (
                    &src_rgb,
                    j.out_scene.join("clean").join("rgb").join(rgb_name),
                ),
                (
                    &src_depth,
                    j.out_scene
                        .join("clean")
                        .join("depth")
                        .join(format!("{f}.png")),
                ),
            ] {
                if link_or_copy(src, &dst)? {
                    linked += 1;
                }
            }
            if record.exists()
                && out_rgb.exists()
                && out_depth.exists()
                && (!cfg.write_optical_depth || out_tau.exists())
            {
                progress.inc(1);
                return Ok((false, false, linked));
            }
            let rgb = png::read_rgb(&src_rgb)?;
            let depth = png::read_depth(&src_depth, j.camera.depth_scale)?;
            if depth.size() != rgb.size() {
                return Err(Error::invalid(
                    &src_depth,
                    "size",
                    format!("depth is {}, the RGB frame {}", depth.size(), rgb.size()),
                ));
            }
            let mm: Vec<f32> = depth
                .raw
                .data()
                .iter()
                .map(|r| (f64::from(*r) * j.camera.depth_scale) as f32)
                .collect();
            let seed = frame_seed(cfg.seed, &j.split, j.scene.id, j.im);
            let out = fog_frame(&rgb, &mm, &j.k, j.focus, &cfg.params, seed);
            png::write_rgb(&out_rgb, &out.rgb)?;
            let raw: Vec<u16> = out
                .depth_mm
                .iter()
                .map(|d| {
                    (f64::from(*d) / j.camera.depth_scale)
                        .round()
                        .clamp(0.0, 65535.0) as u16
                })
                .collect();
            let raw = Image::from_vec(rgb.size(), raw)
                .map_err(|e| Error::malformed(&out_depth, "pixels", e))?;
            png::write_depth(&out_depth, &DepthMap::new(raw, j.camera.depth_scale))?;
            if cfg.write_optical_depth {
                let map = FloatMap::from_vec(rgb.size(), out.tau.clone())
                    .map_err(|e| Error::malformed(&out_tau, "pixels", e))?;
                exr::write_float_map(&out_tau, &map)?;
            }
            let rec = FogRecord {
                level: out.level,
                ground: out.ground,
                mean_tau: out.tau.iter().map(|t| f64::from(*t)).sum::<f64>()
                    / out.tau.len().max(1) as f64,
            };
            let json = serde_json::to_vec(&rec).map_err(|source| Error::Json {
                path: record.clone(),
                source,
            })?;
            crate::io::write_bytes_atomic(&record, &json)?;
            progress.inc(1);
            Ok((true, out.ground.fitted, linked))
        })
        .collect();
    progress.finish();
    for r in results {
        let (done, fitted, linked) = r?;
        if done {
            report.fogged += 1;
        } else {
            report.kept += 1;
        }
        report.plane_fitted += usize::from(fitted);
        report.linked += linked;
    }
    // scene files and masks (every split, also from a shard: they are the input's)
    for split in &splits {
        for scene in ds.scenes(split)? {
            let out_scene = cfg.out.join(split).join(format!("{:06}", scene.id));
            for p in [scene.camera_path(), scene.gt_path(), scene.gt_info_path()] {
                if p.exists() {
                    copy_file(&p, &out_scene.join(p.file_name().expect("a file name")))?;
                }
            }
            for dir in ["mask", "mask_visib"] {
                let src = scene.dir.join(dir);
                if src.is_dir() {
                    report.linked += link_tree(&src, &out_scene.join(dir), true)?;
                }
            }
        }
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn push_pull_fills_every_hole_and_keeps_valid_values() {
        let size = ImageSize::new(7, 5);
        let mut d = vec![1000.0f32; size.area()];
        for v in 1..4 {
            for u in 2..5 {
                d[v * 7 + u] = 0.0;
            }
        }
        d[0] = 2000.0;
        let f = fill_holes(&d, size);
        assert!(f.iter().all(|z| *z > 0.0));
        for i in 0..size.area() {
            if d[i] > 0.0 {
                assert_eq!(f[i], d[i]);
            } else {
                // holes inside a 1000 mm region with one 2000 mm corner: values in between
                assert!((1000.0..=2000.0).contains(&f[i]), "{}", f[i]);
            }
        }
        assert!(fill_holes(&[0.0; 4], ImageSize::new(2, 2))
            .iter()
            .all(|z| *z == 0.0));
    }

    #[test]
    fn ground_plane_of_a_tilted_floor_is_found() {
        // a floor 600 mm below a camera pitched down by 30°, plus a wall of clutter
        let pitch = 30f64.to_radians();
        let normal = Vector3::new(0.0, -pitch.cos(), -pitch.sin());
        let mut pts = Vec::new();
        for i in 0..60 {
            for j in 0..60 {
                let (a, b) = (i as f64 * 20.0 - 600.0, j as f64 * 30.0);
                // two in-plane directions
                let e1 = Vector3::new(1.0, 0.0, 0.0);
                let e2 = normal.cross(&e1);
                let origin = -normal * 600.0;
                pts.push(origin + e1 * a + e2 * b);
            }
        }
        for i in 0..800 {
            pts.push(Vector3::new(
                f64::from(i % 40) * 10.0 - 200.0,
                -f64::from(i / 40) * 10.0,
                1500.0,
            ));
        }
        let g = fit_ground(&pts, 7);
        assert!(g.fitted);
        let n = Vector3::from(g.normal);
        assert!(n.dot(&normal) > 0.9999, "{n:?}");
        assert!((g.offset + 600.0).abs() < 1.0, "{}", g.offset);
        // no plane (a single wall facing the camera): the fallback is the camera's −y
        let wall: Vec<Vector3<f64>> = (0..900)
            .map(|i| Vector3::new(f64::from(i % 30) * 10.0, f64::from(i / 30) * 10.0, 1000.0))
            .collect();
        let g = fit_ground(&wall, 7);
        assert!(!g.fitted);
        assert_eq!(g.normal, [0.0, -1.0, 0.0]);
        assert!((g.offset + 290.0).abs() < 10.0 + 1e-9, "{}", g.offset);
    }

    #[test]
    fn every_pixel_integrates_the_medium_along_its_own_ray() {
        // a floor seen obliquely by a camera pitched down and rolled, so that the
        // camera-to-world rotation is far from its transpose
        let size = ImageSize::new(64, 48);
        let k = Intrinsics::new(60.0, 60.0, 31.5, 23.5);
        let normal = Vector3::new(0.35, -0.8, -0.5).normalize();
        let offset = -700.0;
        let mut depth = vec![0f32; size.area()];
        for v in 0..size.height {
            for u in 0..size.width {
                let ray = Vector3::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0);
                // normal · (z · ray) = offset
                let z = offset / normal.dot(&ray);
                depth[v * size.width + u] = if z > 0.0 {
                    z.min(3000.0) as f32
                } else {
                    3000.0
                };
            }
        }
        let ground = Ground {
            normal: normal.into(),
            offset,
            inliers: 1.0,
            fitted: true,
        };
        let points = sample_points(&depth, &k, size, 2000);
        let focus = k.back_project(32.0, 24.0, f64::from(depth[24 * 64 + 32]));
        let focus = Vector3::new(focus.x, focus.y, focus.z);
        let p = AerosolParams::default();
        let (field, optical, _) = medium(&depth, &points, &k, size, &ground, focus, &p, 5);
        let (rot, cam, _) = world_frame(&ground, focus);
        let mut checked = 0;
        for (u, v) in [(0, 0), (32, 24), (60, 8), (8, 44), (48, 40), (20, 12)] {
            let z = f64::from(depth[v * size.width + u]);
            let end = rot * (k.back_project(u as f64, v as f64, z).coords) / 1000.0 + cam;
            // midpoint rule, 4,000 steps from the camera to the surface
            let n = 4000;
            let step = (end - cam) / n as f64;
            let tau: f64 = (0..n)
                .map(|i| field.at(&(cam + step * (i as f64 + 0.5))) * step.norm())
                .sum();
            let got = f64::from(optical.tau[v * size.width + u]);
            assert!(
                (got - tau).abs() <= 0.03 * tau + 1e-3,
                "pixel ({u}, {v}): τ {got} against {tau} along its ray"
            );
            checked += usize::from(tau > 0.05);
        }
        assert!(checked >= 3, "too little medium on the rays to tell");
    }

    #[test]
    fn srgb_round_trip() {
        for c in 0..=255u8 {
            let back = (linear_to_srgb(srgb_to_linear(c)) * 255.0).round() as u8;
            assert_eq!(back, c);
        }
    }

    #[test]
    fn world_frame_puts_the_camera_above_the_ground() {
        let g = Ground {
            normal: [0.0, -1.0, 0.0],
            offset: -500.0,
            inliers: 0.5,
            fitted: true,
        };
        let (rot, cam, focus) = world_frame(&g, Vector3::new(0.0, 300.0, 1000.0));
        assert!((cam.z - 0.5).abs() < 1e-12, "{cam:?}");
        assert!((focus.z - 0.2).abs() < 1e-12, "{focus:?}");
        assert!((rot.determinant() - 1.0).abs() < 1e-12);
    }
}
