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

/// One frame to analyse: object index, scene, image, depth scale.
type Job = (usize, Scene, u32, f64);

/// The frames of the analysis, in report order, and each one's id within its object.
fn plan(ds: &Dataset, cfg: &CorrelateConfig) -> Result<(Vec<Job>, Vec<usize>)> {
    if cfg.bins < 2 {
        return Err(Error::setting(
            "bins",
            format!("expected at least 2 levels, got {}", cfg.bins),
        ));
    }
    ds.require_pairs(
        &cfg.split,
        "correlate compares each aerosol depth with its clean twin",
    )?;
    // frames per object: (scene, im, depth_scale)
    let mut jobs: Vec<Job> = Vec::new();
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
    Ok((jobs, ids))
}

/// Loads the frames `keep` selects (by index in the plan).
fn load_jobs(
    jobs: &[Job],
    ids: &[usize],
    keep: &dyn Fn(usize) -> bool,
    cfg: &CorrelateConfig,
    progress: &dyn Progress,
) -> Result<Vec<(usize, FrameSamples)>> {
    let chosen: Vec<usize> = (0..jobs.len()).filter(|&i| keep(i)).collect();
    progress.start(chosen.len() as u64, "frames");
    let loaded: Vec<Result<(usize, FrameSamples)>> = chosen
        .par_iter()
        .map(|&i| {
            let (_, scene, im, scale) = &jobs[i];
            let r = load_frame(scene, *im, *scale, cfg, ids[i] as u16).map(|f| (i, f));
            progress.inc(1);
            r
        })
        .collect();
    progress.finish();
    loaded.into_iter().collect()
}

/// Fingerprint of a plan: its frames and their objects, in order.
fn plan_fingerprint(jobs: &[Job]) -> String {
    let parts: Vec<u64> = jobs
        .iter()
        .flat_map(|(oi, sc, im, _)| [*oi as u64, u64::from(sc.id), u64::from(*im)])
        .collect();
    format!("{:016x}", crate::seed::hash(0x636f_7272, &parts))
}

/// What a partial result was made for: the analysis settings that change the samples,
/// the plan (every frame, in order, by fingerprint) and the frames it holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartialHeader {
    /// [`PARTIAL_SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Split.
    pub split: String,
    /// Objects (ids), in report order.
    pub objects: Vec<u32>,
    /// `files` or `target`.
    pub attention: String,
    /// `literal` or `exclude`.
    pub missing: String,
    /// Attention levels.
    pub bins: usize,
    /// Frames of the whole plan.
    pub jobs: usize,
    /// Fingerprint of the whole plan.
    pub plan: String,
    /// The frames held (indices into the plan).
    pub frames: Vec<usize>,
}

/// Version of the partial-result file.
pub const PARTIAL_SCHEMA_VERSION: u32 = 1;

const PARTIAL_MAGIC: &[u8] = b"ra6d-correlate-partial\n";

impl PartialHeader {
    fn new(cfg: &CorrelateConfig, jobs: &[Job], frames: Vec<usize>) -> Self {
        PartialHeader {
            schema_version: PARTIAL_SCHEMA_VERSION,
            split: cfg.split.clone(),
            objects: cfg.objects.clone(),
            attention: match cfg.source {
                AttentionSource::Files => "files",
                AttentionSource::Target => "target",
            }
            .into(),
            missing: match cfg.missing {
                Missing::Literal => "literal",
                Missing::Exclude => "exclude",
            }
            .into(),
            bins: cfg.bins,
            jobs: jobs.len(),
            plan: plan_fingerprint(jobs),
            frames,
        }
    }
}

/// A shard's partial result: its frames' samples, exactly what one run would pool.
#[derive(Debug, Clone)]
pub struct Partial {
    /// What it was made for.
    pub header: PartialHeader,
    /// (index in the plan, samples) of each frame.
    pub frames: Vec<(usize, FrameSamples)>,
}

impl Partial {
    /// Writes the partial atomically: a magic line, the JSON header's length (u64 LE)
    /// and bytes, then per frame its samples, binned sums and density (little-endian).
    pub fn write(&self, path: &std::path::Path) -> Result<()> {
        let mut b: Vec<u8> = PARTIAL_MAGIC.to_vec();
        let h =
            serde_json::to_vec(&self.header).map_err(|e| Error::malformed(path, "header", e))?;
        b.extend((h.len() as u64).to_le_bytes());
        b.extend(h);
        let put = |b: &mut Vec<u8>, v: u64| b.extend(v.to_le_bytes());
        for (_, f) in &self.frames {
            for v in [&f.scene, &f.object] {
                put(&mut b, v.len() as u64);
                for &x in v.iter() {
                    put(&mut b, x);
                }
            }
            for bins in [&f.scene_bins, &f.object_bins] {
                put(&mut b, bins.raw().len() as u64);
                for &(n, sa, se) in bins.raw() {
                    put(&mut b, n);
                    put(&mut b, sa.to_bits());
                    put(&mut b, se.to_bits());
                }
            }
            put(&mut b, f.density.counts.len() as u64);
            for &c in &f.density.counts {
                put(&mut b, c);
            }
        }
        crate::io::write_bytes_atomic(path, &b)
    }

    /// Reads a partial written by [`Partial::write`]; anything else is an error naming
    /// the file.
    pub fn read(path: &std::path::Path) -> Result<Partial> {
        let bytes = crate::io::read_bytes(path)?;
        let bad = |what: &str| {
            Error::invalid(
                path,
                "partial",
                format!("{what} (not a `ra6d correlate --partial` file, or truncated)"),
            )
        };
        let rest = bytes
            .strip_prefix(PARTIAL_MAGIC)
            .ok_or_else(|| bad("no header"))?;
        let mut at = 0usize;
        let mut get = |n: usize| -> Result<&[u8]> {
            let s = rest.get(at..at + n).ok_or_else(|| bad("ends early"))?;
            at += n;
            Ok(s)
        };
        fn u64_of(s: &[u8]) -> u64 {
            u64::from_le_bytes(s.try_into().expect("8 bytes"))
        }
        let hl = u64_of(get(8)?) as usize;
        if hl > rest.len() {
            return Err(bad("header length beyond the file"));
        }
        let header: PartialHeader =
            serde_json::from_slice(get(hl)?).map_err(|e| Error::malformed(path, "header", e))?;
        if header.schema_version != PARTIAL_SCHEMA_VERSION {
            return Err(Error::invalid(
                path,
                "schema_version",
                format!(
                    "expected {PARTIAL_SCHEMA_VERSION}, got {}",
                    header.schema_version
                ),
            ));
        }
        let mut frames = Vec::with_capacity(header.frames.len());
        for &i in &header.frames {
            let mut vecs = Vec::with_capacity(2);
            for _ in 0..2 {
                let n = u64_of(get(8)?) as usize;
                let raw = get(n.checked_mul(8).ok_or_else(|| bad("huge count"))?)?;
                vecs.push(raw.chunks_exact(8).map(u64_of).collect::<Vec<u64>>());
            }
            let mut binners = Vec::with_capacity(2);
            for _ in 0..2 {
                let n = u64_of(get(8)?) as usize;
                if n != header.bins.max(2) {
                    return Err(bad("levels differ from the header"));
                }
                let raw = get(n * 24)?;
                binners.push(Binner::from_raw(
                    raw.chunks_exact(24)
                        .map(|c| {
                            (
                                u64_of(&c[..8]),
                                f64::from_bits(u64_of(&c[8..16])),
                                f64::from_bits(u64_of(&c[16..])),
                            )
                        })
                        .collect(),
                ));
            }
            let mut density = Density::new();
            let n = u64_of(get(8)?) as usize;
            if n != density.counts.len() {
                return Err(bad("density size differs"));
            }
            let raw = get(n * 8)?;
            density.counts = raw.chunks_exact(8).map(u64_of).collect();
            let object_bins = binners.pop().expect("two");
            let scene_bins = binners.pop().expect("two");
            let object = vecs.pop().expect("two");
            let scene = vecs.pop().expect("two");
            frames.push((
                i,
                FrameSamples {
                    scene,
                    object,
                    scene_bins,
                    object_bins,
                    density,
                },
            ));
        }
        if at != rest.len() {
            return Err(bad("bytes after the last frame"));
        }
        Ok(Partial { header, frames })
    }
}

/// Runs the analysis over the split's scenes whose target is one of `cfg.objects`.
pub fn correlate(ds: &Dataset, cfg: &CorrelateConfig, progress: &dyn Progress) -> Result<Report> {
    let (jobs, ids) = plan(ds, cfg)?;
    let frames = load_jobs(&jobs, &ids, &|_| true, cfg, progress)?;
    aggregate(ds, cfg, &jobs, frames)
}

/// One shard's part of the analysis (`correlate --shard I/N --partial FILE`): the
/// samples of its frames, which [`merge`] combines into exactly the one-run report.
pub fn correlate_partial(
    ds: &Dataset,
    cfg: &CorrelateConfig,
    shard: crate::batch::Shard,
    progress: &dyn Progress,
) -> Result<Partial> {
    let (jobs, ids) = plan(ds, cfg)?;
    let frames = load_jobs(&jobs, &ids, &|i| shard.keeps(i), cfg, progress)?;
    Ok(Partial {
        header: PartialHeader::new(cfg, &jobs, frames.iter().map(|f| f.0).collect()),
        frames,
    })
}

/// Combines the partial results of shards (any order) into the one-run report: the same
/// numbers bit for bit. The partials must be of this dataset's plan under the same
/// settings (bootstrap replicates and seed may be chosen here), and cover every frame
/// once.
pub fn merge(
    ds: &Dataset,
    cfg: &CorrelateConfig,
    parts: Vec<(std::path::PathBuf, Partial)>,
) -> Result<Report> {
    let (jobs, _) = plan(ds, cfg)?;
    let want = PartialHeader::new(cfg, &jobs, Vec::new());
    let mut slots: Vec<Option<FrameSamples>> = vec![None; jobs.len()];
    for (path, p) in parts {
        let mut h = p.header.clone();
        h.frames.clear();
        if h != want {
            return Err(Error::invalid(
                &path,
                "settings",
                format!(
                    "made for another analysis (split {}, objects {:?}, attention {}, missing {}, {} levels, {} frames, plan {}) than this one (split {}, objects {:?}, attention {}, missing {}, {} levels, {} frames, plan {})",
                    h.split, h.objects, h.attention, h.missing, h.bins, h.jobs, h.plan,
                    want.split, want.objects, want.attention, want.missing, want.bins, want.jobs, want.plan
                ),
            ));
        }
        for (i, f) in p.frames {
            if i >= slots.len() {
                return Err(Error::invalid(
                    &path,
                    "frames",
                    format!("frame {i} beyond the plan's {}", slots.len()),
                ));
            }
            if slots[i].is_some() {
                let (_, sc, im, _) = &jobs[i];
                return Err(Error::invalid(
                    &path,
                    "frames",
                    format!(
                        "scene {} image {im} is in another partial too (shards overlap)",
                        sc.id
                    ),
                ));
            }
            slots[i] = Some(f);
        }
    }
    let missing: Vec<String> = slots
        .iter()
        .enumerate()
        .filter(|(_, f)| f.is_none())
        .take(3)
        .map(|(i, _)| format!("scene {} image {}", jobs[i].1.id, jobs[i].2))
        .collect();
    if !missing.is_empty() {
        let n = slots.iter().filter(|f| f.is_none()).count();
        return Err(Error::setting(
            "merge",
            format!(
                "{n} frame(s) in no partial (e.g. {}): a shard is missing",
                missing.join(", ")
            ),
        ));
    }
    let frames = slots
        .into_iter()
        .enumerate()
        .map(|(i, f)| (i, f.expect("checked")))
        .collect();
    aggregate(ds, cfg, &jobs, frames)
}

/// The rows of the report from every frame of the plan (in plan order).
fn aggregate(
    ds: &Dataset,
    cfg: &CorrelateConfig,
    jobs: &[Job],
    loaded: Vec<(usize, FrameSamples)>,
) -> Result<Report> {
    let mut per_object: Vec<Vec<FrameSamples>> = vec![Vec::new(); cfg.objects.len()];
    for (i, f) in loaded {
        per_object[jobs[i].0].push(f);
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
            let scenes = crate::dataset::provenance::distinct(jobs.iter().map(|j| &j.1));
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
