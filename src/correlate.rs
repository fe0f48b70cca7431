//! Does attention predict depth error? (`ra6d correlate`, the paper's Fig. 2.)
//!
//! Depth error e = |D_aerosol − D_clean| over pixels with a valid clean depth (a missing
//! aerosol reading counts literally, e = D_clean, unless excluded), against the attention
//! at the pixel. Rows: scope `scene` (all valid pixels) and `object` (inside the target's
//! `mask_visib`), per object and pooled (`all`). Each row has the per-pixel Spearman ρ
//! (exact average ranks, [`crate::stats::rank`]), a frame-bootstrap 95 % interval, and the
//! binned ρ over attention levels ([`crate::stats::Binner`]).

use crate::dataset::{bop, Condition, Dataset, Scene};
use crate::error::{Error, Result};
use crate::image::{DepthMap, FloatMap, GrayImage};
use crate::io::{exr, png};
use crate::progress::Progress;
use crate::stats::rank::{self, Sample};
use crate::stats::{Bin, Binner};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Version of the JSON report.
pub const SCHEMA_VERSION: u32 = 1;

/// Where attention comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AttentionSource {
    /// `aerosol/attention/*.exr` (written by `ra6d dehaze`).
    Files,
    /// The pair-derived target, computed on the fly.
    Target,
}

/// What a missing aerosol reading counts as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Missing {
    /// Literally: the error is the clean depth.
    Literal,
    /// Left out.
    Exclude,
}

/// Options of [`correlate`].
#[derive(Debug, Clone)]
pub struct CorrelateConfig {
    /// Split.
    pub split: String,
    /// Objects (ids), in report order.
    pub objects: Vec<u32>,
    /// Attention source.
    pub source: AttentionSource,
    /// Missing aerosol readings.
    pub missing: Missing,
    /// Attention levels of the binned coefficient.
    pub bins: usize,
    /// Bootstrap replicates (0: no interval).
    pub bootstrap: usize,
    /// Bootstrap seed.
    pub seed: u64,
}

/// One row of the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// `scene` or `object`.
    pub scope: String,
    /// Object name, or `all` when pooled.
    pub object: String,
    /// Frames pooled.
    pub frames: usize,
    /// Pixels pooled.
    pub pixels: u64,
    /// Per-pixel Spearman ρ.
    pub spearman: Option<f64>,
    /// Frame-bootstrap 95 % interval of the per-pixel ρ.
    pub ci95: Option<[f64; 2]>,
    /// ρ between attention level and the level's mean error (non-empty levels).
    pub spearman_binned: Option<f64>,
    /// The levels.
    pub bins: Vec<Bin>,
}

/// A 2-D histogram of (attention, depth error) over all scene-scope pixels, for plots:
/// attention in equal bins over [0, 1], error on a log scale, log10(1 + e/mm) over
/// [0, [`Density::MAX_LOG_ERROR`]].
#[derive(Debug, Clone, PartialEq)]
pub struct Density {
    /// Attention bins.
    pub attention_bins: usize,
    /// Error bins.
    pub error_bins: usize,
    /// Counts, row-major by error bin then attention bin.
    pub counts: Vec<u64>,
}

impl Density {
    /// log10(1 + e/mm) at the top of the error axis (10 m).
    pub const MAX_LOG_ERROR: f64 = 4.0;

    fn new() -> Self {
        Density {
            attention_bins: 50,
            error_bins: 50,
            counts: vec![0; 2500],
        }
    }

    fn add(&mut self, attention: f64, error_mm: f64) {
        let a = ((attention * self.attention_bins as f64) as usize).min(self.attention_bins - 1);
        let l = (1.0 + error_mm.max(0.0)).log10() / Self::MAX_LOG_ERROR;
        let e = ((l * self.error_bins as f64) as usize).min(self.error_bins - 1);
        self.counts[e * self.attention_bins + a] += 1;
    }

    fn merge(&mut self, o: &Density) {
        for (a, b) in self.counts.iter_mut().zip(&o.counts) {
            *a += b;
        }
    }
}

/// The report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// What was measured, and how: split, attention source and whose maps, missing
    /// readings, levels, bootstrap replicates and seed.
    #[serde(default)]
    pub settings: serde_json::Value,
    /// Rows: per object then `all`, scene scope first.
    pub rows: Vec<Row>,
    /// The scene-scope density of all frames (not serialised).
    #[serde(skip)]
    pub density: Option<Density>,
}

/// The samples of one frame: scene scope and object scope.
#[derive(Debug, Clone)]
pub struct FrameSamples {
    /// Packed samples of all valid pixels.
    pub scene: Vec<u64>,
    /// Packed samples inside the mask.
    pub object: Vec<u64>,
    /// Binned sums, scene scope.
    pub scene_bins: Binner,
    /// Binned sums, object scope.
    pub object_bins: Binner,
    /// Scene-scope density.
    pub density: Density,
}

/// Samples of one frame from arrays (sizes must agree: checked by the caller).
pub fn frame_samples(
    clean: &DepthMap,
    aerosol: &DepthMap,
    attention: &FloatMap,
    mask: Option<&GrayImage>,
    missing: Missing,
    bins: usize,
    frame: u16,
) -> FrameSamples {
    let mut out = FrameSamples {
        scene: Vec::new(),
        object: Vec::new(),
        scene_bins: Binner::new(bins),
        object_bins: Binner::new(bins),
        density: Density::new(),
    };
    let (c, a, att) = (clean.raw.data(), aerosol.raw.data(), attention.data());
    for i in 0..c.len() {
        if c[i] == 0 {
            continue;
        }
        let err = if a[i] == 0 {
            if missing == Missing::Exclude {
                continue;
            }
            c[i]
        } else {
            c[i].abs_diff(a[i])
        };
        let at = att[i].clamp(0.0, 1.0);
        let s = rank::pack(&Sample {
            attention: at,
            error: err,
            frame,
        });
        let err_mm = f64::from(err) * clean.depth_scale;
        out.scene.push(s);
        out.scene_bins.add(f64::from(at), err_mm);
        out.density.add(f64::from(at), err_mm);
        if mask.is_some_and(|m| m.data()[i] > 0) {
            out.object.push(s);
            out.object_bins.add(f64::from(at), err_mm);
        }
    }
    out
}

fn load_frame(
    scene: &Scene,
    im: u32,
    depth_scale: f64,
    cfg: &CorrelateConfig,
    frame: u16,
) -> Result<FrameSamples> {
    let clean_path = scene.depth_path(Condition::Clean, im);
    if !clean_path.exists() {
        return Err(Error::invalid(
            &clean_path,
            "clean half",
            "correlate needs the clean depth of every pair (the error is |D_aerosol − D_clean|)",
        ));
    }
    let clean = png::read_depth(&clean_path, depth_scale)?;
    let aerosol = png::read_depth(&scene.depth_path(Condition::Aerosol, im), depth_scale)?;
    let size = clean.size();
    if aerosol.size() != size {
        return Err(Error::invalid(
            scene.depth_path(Condition::Aerosol, im),
            "size",
            format!("{} differs from the clean depth ({size})", aerosol.size()),
        ));
    }
    let attention = match cfg.source {
        AttentionSource::Target => {
            let c = png::read_rgb(&scene.rgb_path(Condition::Clean, im))?;
            let a = png::read_rgb(&scene.rgb_path(Condition::Aerosol, im))?;
            if c.size() != a.size() || c.size() != size {
                return Err(Error::invalid(
                    scene.rgb_path(Condition::Aerosol, im),
                    "size",
                    format!(
                        "RGB sizes {} / {} differ from the depth ({size})",
                        c.size(),
                        a.size()
                    ),
                ));
            }
            crate::attention::target(&c, &a)
        }
        AttentionSource::Files => {
            let p = scene.attention_path(im);
            if !p.exists() {
                return Err(Error::invalid(
                    &p,
                    "attention",
                    "missing: run `ra6d dehaze` first (or pass --attention target)",
                ));
            }
            let m = exr::read_float_map(&p)?;
            if m.size() != size {
                return Err(Error::invalid(
                    &p,
                    "size",
                    format!("{} differs from the depth ({size})", m.size()),
                ));
            }
            m
        }
    };
    let mask_path = scene.mask_visib_path(im, 0);
    let mask = if mask_path.exists() {
        let m = png::read_mask(&mask_path)?;
        if m.size() != size {
            return Err(Error::invalid(
                &mask_path,
                "size",
                format!("{} differs from the depth ({size})", m.size()),
            ));
        }
        Some(m)
    } else {
        None
    };
    Ok(frame_samples(
        &clean,
        &aerosol,
        &attention,
        mask.as_ref(),
        cfg.missing,
        cfg.bins,
        frame,
    ))
}

fn row(
    scope: &str,
    object: &str,
    frames: usize,
    samples: Vec<u64>,
    bins: Binner,
    cfg: &CorrelateConfig,
) -> Row {
    let pixels = samples.len() as u64;
    let (rho, per_frame) = rank::spearman_samples(samples, frames);
    Row {
        scope: scope.into(),
        object: object.into(),
        frames: per_frame.iter().filter(|f| f.n > 0.0).count(),
        pixels,
        spearman: rho,
        ci95: rank::bootstrap_ci(&per_frame, cfg.bootstrap, cfg.seed),
        spearman_binned: bins.spearman(),
        bins: bins.bins(),
    }
}

/// Runs the analysis over the split's scenes whose target is one of `cfg.objects`.
pub fn correlate(ds: &Dataset, cfg: &CorrelateConfig, progress: &dyn Progress) -> Result<Report> {
    if cfg.bins < 2 {
        return Err(Error::Usage(format!(
            "--bins: expected at least 2 levels, got {}",
            cfg.bins
        )));
    }
    ds.require_pairs(
        &cfg.split,
        "correlate compares each aerosol depth with its clean twin",
    )?;
    // frames per object: (scene, im, depth_scale)
    let mut jobs: Vec<(usize, Scene, u32, f64)> = Vec::new();
    let mut scale: Option<f64> = None;
    for scene in ds.scenes(&cfg.split)? {
        let gt = bop::read_scene_gt(&scene.gt_path())?;
        let cams = bop::read_scene_camera(&scene.camera_path())?;
        for (im, list) in &gt {
            let Some(first) = list.first() else { continue };
            let Some(oi) = cfg.objects.iter().position(|o| *o == first.obj_id) else {
                continue;
            };
            let cam = cams.get(im).ok_or_else(|| {
                Error::invalid(
                    scene.camera_path(),
                    format!("\"{im}\""),
                    "no entry for an image of scene_gt.json",
                )
            })?;
            if scale.is_some_and(|s| s != cam.depth_scale) {
                return Err(Error::invalid(
                    scene.camera_path(),
                    format!("\"{im}\".depth_scale"),
                    "frames have different depth scales; correlate ranks raw depth differences and needs one",
                ));
            }
            scale = Some(cam.depth_scale);
            jobs.push((oi, scene.clone(), *im, cam.depth_scale));
        }
    }
    if jobs.is_empty() {
        return Err(Error::Usage(format!(
            "split {}: no frames of the selected objects",
            cfg.split
        )));
    }
    // frame ids within each object (u16 in the packed samples)
    let mut counters = vec![0usize; cfg.objects.len()];
    let mut ids = Vec::with_capacity(jobs.len());
    for (oi, ..) in &jobs {
        ids.push(counters[*oi]);
        counters[*oi] += 1;
    }
    if counters.iter().sum::<usize>() > usize::from(u16::MAX) {
        return Err(Error::Usage("correlate pools at most 65,535 frames".into()));
    }
    progress.start(jobs.len() as u64, "frames");
    let loaded: Vec<Result<FrameSamples>> = jobs
        .par_iter()
        .zip(&ids)
        .map(|((_, scene, im, scale), &id)| {
            let r = load_frame(scene, *im, *scale, cfg, id as u16);
            progress.inc(1);
            r
        })
        .collect();
    progress.finish();
    let mut per_object: Vec<Vec<FrameSamples>> = vec![Vec::new(); cfg.objects.len()];
    for ((oi, ..), f) in jobs.iter().zip(loaded) {
        per_object[*oi].push(f?);
    }
    let mut scene_rows = Vec::new();
    let mut object_rows = Vec::new();
    let mut all_scene: Vec<u64> = Vec::new();
    let mut all_object: Vec<u64> = Vec::new();
    let (mut all_scene_bins, mut all_object_bins) = (Binner::new(cfg.bins), Binner::new(cfg.bins));
    let mut density = Density::new();
    let mut offset = 0u64;
    for (oi, frames) in per_object.into_iter().enumerate() {
        if frames.is_empty() {
            continue;
        }
        let name = ds.object_name(cfg.objects[oi]);
        let n = frames.len();
        let (mut sc, mut ob) = (Vec::new(), Vec::new());
        let (mut sb, mut obb) = (Binner::new(cfg.bins), Binner::new(cfg.bins));
        for f in frames {
            sc.extend_from_slice(&f.scene);
            ob.extend_from_slice(&f.object);
            sb.merge(&f.scene_bins);
            obb.merge(&f.object_bins);
            density.merge(&f.density);
        }
        all_scene_bins.merge(&sb);
        all_object_bins.merge(&obb);
        let renumber = |v: &[u64]| {
            v.iter()
                .map(move |x| (x & !0xFFFF) | ((x & 0xFFFF) + offset))
                .collect::<Vec<u64>>()
        };
        all_scene.extend(renumber(&sc));
        all_object.extend(renumber(&ob));
        offset += n as u64;
        scene_rows.push(row("scene", &name, n, sc, sb, cfg));
        object_rows.push(row("object", &name, n, ob, obb, cfg));
    }
    let total = offset as usize;
    scene_rows.push(row("scene", "all", total, all_scene, all_scene_bins, cfg));
    object_rows.push(row(
        "object",
        "all",
        total,
        all_object,
        all_object_bins,
        cfg,
    ));
    scene_rows.extend(object_rows);
    let attention_by = match cfg.source {
        AttentionSource::Files => {
            let scenes: Vec<&Scene> = {
                let mut v: Vec<&Scene> = Vec::new();
                for (_, sc, _, _) in &jobs {
                    if !v.iter().any(|s| s.id == sc.id) {
                        v.push(sc);
                    }
                }
                v
            };
            crate::dataset::provenance::summary(
                &scenes,
                crate::dataset::provenance::Derived::Attention,
            )?
            .1
        }
        AttentionSource::Target => serde_json::Value::Null,
    };
    Ok(Report {
        schema_version: SCHEMA_VERSION,
        settings: serde_json::json!({
            "split": cfg.split,
            "attention": match cfg.source {
                AttentionSource::Files => "files",
                AttentionSource::Target => "target",
            },
            "attention_by": attention_by,
            "missing": match cfg.missing {
                Missing::Literal => "literal",
                Missing::Exclude => "exclude",
            },
            "bins": cfg.bins,
            "bootstrap": cfg.bootstrap,
            "seed": cfg.seed,
        }),
        rows: scene_rows,
        density: Some(density),
    })
}
