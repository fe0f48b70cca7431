//! The BOP Challenge 2019 pose errors and scores, as bop_toolkit computes them
//! (`bop_toolkit_lib/pose_error.py`, `misc.py`, `pose_matching.py`, `score.py` and
//! `scripts/eval_bop19_pose.py`, `eval_calc_errors.py`, `eval_calc_scores.py`):
//!
//! - **MSSD**: max over model points of the 3-D distance between the estimate-posed and
//!   the GT-posed point, minimised over the object's symmetry transformations
//!   ([`symmetry_transformations`]: `symmetries_discrete` and `symmetries_continuous`
//!   discretised with `max_sym_disc_step = 0.01`); ∞ when the centres are a diameter or
//!   more apart. Correct below 0.05…0.5 × diameter.
//! - **MSPD**: the same with 2-D projections (px), thresholds 5…50 × width / 640 px.
//! - **VSD** ([`super::vsd`]): δ = 15 mm, τ = 0.05…0.5 × diameter, `step` cost, BOP19
//!   visibility; thresholds 0.05…0.5.
//!
//! Matching ([`recall`]): per image and object, the `inst_count` highest-scoring estimates
//! (stable order for ties), greedily in score order each to the unmatched valid GT
//! instance with the lowest error below the threshold; recall = matched / valid GT
//! instances, over all objects together; AR of a metric = mean recall over its
//! thresholds (and τ for VSD); AR = mean(AR_VSD, AR_MSSD, AR_MSPD).

use crate::camera::Intrinsics;
use crate::dataset::bop::ModelInfo;
use crate::geometry::Pose;
use nalgebra::{Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// bop_toolkit's `max_sym_disc_step` (fraction of the diameter travelled by the vertex
/// farthest from a continuous-symmetry axis between two discretised rotations).
pub const MAX_SYM_DISC_STEP: f64 = 0.01;
/// VSD's visibility tolerance δ (mm) for every BOP dataset but ITODD.
pub const VSD_DELTA_MM: f64 = 15.0;
/// MSPD's thresholds are for a 640 px wide image.
pub const MSPD_REFERENCE_WIDTH: f64 = 640.0;

/// `np.arange(start, stop, step)` for floats, as numpy fills it: `start + i·delta` with
/// `delta = (start + step) − start`, `ceil((stop − start) / step)` values.
pub fn arange(start: f64, stop: f64, step: f64) -> Vec<f64> {
    let n = ((stop - start) / step).ceil().max(0.0) as usize;
    let delta = (start + step) - start;
    (0..n).map(|i| start + i as f64 * delta).collect()
}

/// VSD's τ and the VSD / MSSD correctness thresholds: `np.arange(0.05, 0.51, 0.05)`.
pub fn bop19_fractions() -> Vec<f64> {
    arange(0.05, 0.51, 0.05)
}

/// MSPD's correctness thresholds (px at 640 px width): 5, 10, …, 50.
pub fn bop19_mspd_thresholds() -> Vec<f64> {
    (1..=10).map(|i| 5.0 * i as f64).collect()
}

/// One of BOP's three pose errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BopMetric {
    /// Visible Surface Discrepancy.
    Vsd,
    /// Maximum Symmetry-aware Surface Distance.
    Mssd,
    /// Maximum Symmetry-aware Projection Distance.
    Mspd,
}

impl BopMetric {
    /// The three, in BOP's order.
    pub const ALL: [BopMetric; 3] = [BopMetric::Vsd, BopMetric::Mssd, BopMetric::Mspd];

    /// `vsd`, `mssd` or `mspd`.
    pub fn as_str(&self) -> &'static str {
        match self {
            BopMetric::Vsd => "vsd",
            BopMetric::Mssd => "mssd",
            BopMetric::Mspd => "mspd",
        }
    }
}

/// A symmetry transformation of an object model: x ↦ R x + t (model frame, mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Symmetry {
    /// Rotation.
    pub r: Matrix3<f64>,
    /// Translation (mm).
    pub t: Vector3<f64>,
}

/// bop_toolkit's `transform.rotation_matrix(angle, axis)[:3, :3]`, term by term.
pub fn rotation_matrix(angle: f64, axis: [f64; 3]) -> Matrix3<f64> {
    let (s, c) = (angle.sin(), angle.cos());
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let d = [axis[0] / n, axis[1] / n, axis[2] / n];
    let ds = [d[0] * s, d[1] * s, d[2] * s];
    let skew = [
        [0.0, -ds[2], ds[1]],
        [ds[2], 0.0, -ds[0]],
        [-ds[1], ds[0], 0.0],
    ];
    Matrix3::from_fn(|i, j| {
        let diag = if i == j { c } else { 0.0 };
        diag + d[i] * d[j] * (1.0 - c) + skew[i][j]
    })
}

/// bop_toolkit's `misc.get_symmetry_transformations(model_info, max_sym_disc_step)`: the
/// identity and the discrete symmetries, each combined with every discretised rotation
/// of the continuous symmetries (`ceil(π / step)` rotations per axis). Errors name the
/// offending entry (`symmetries_discrete[k]`).
pub fn symmetry_transformations(
    info: &ModelInfo,
    max_sym_disc_step: f64,
) -> std::result::Result<Vec<Symmetry>, (String, String)> {
    let mut disc = vec![Symmetry {
        r: Matrix3::identity(),
        t: Vector3::zeros(),
    }];
    for (k, s) in info.symmetries_discrete.iter().enumerate() {
        if s.len() != 16 || s.iter().any(|v| !v.is_finite()) {
            return Err((
                format!("symmetries_discrete[{k}]"),
                format!(
                    "expected 16 finite numbers (a row-major 4×4), got {}",
                    s.len()
                ),
            ));
        }
        disc.push(Symmetry {
            r: Matrix3::new(s[0], s[1], s[2], s[4], s[5], s[6], s[8], s[9], s[10]),
            t: Vector3::new(s[3], s[7], s[11]),
        });
    }
    let mut cont = Vec::new();
    for (k, s) in info.symmetries_continuous.iter().enumerate() {
        let n2: f64 = s.axis.iter().map(|a| a * a).sum();
        if !(n2.is_finite() && n2 > 0.0) || s.offset.iter().any(|v| !v.is_finite()) {
            return Err((
                format!("symmetries_continuous[{k}].axis"),
                "expected a non-zero finite axis and a finite offset".into(),
            ));
        }
        let count = (std::f64::consts::PI / max_sym_disc_step).ceil() as usize;
        let step = 2.0 * std::f64::consts::PI / count as f64;
        let offset = Vector3::new(s.offset[0], s.offset[1], s.offset[2]);
        for i in 0..count {
            let r = rotation_matrix(i as f64 * step, s.axis);
            cont.push(Symmetry {
                r,
                t: -(r * offset) + offset,
            });
        }
    }
    if cont.is_empty() {
        return Ok(disc);
    }
    let mut out = Vec::with_capacity(disc.len() * cont.len());
    for d in &disc {
        for c in &cont {
            out.push(Symmetry {
                r: c.r * d.r,
                t: c.r * d.t + c.t,
            });
        }
    }
    Ok(out)
}

/// The GT pose composed with a symmetry: (R_g S_R, R_g S_t + t_g).
fn gt_sym(gt: &Pose, s: &Symmetry) -> (Matrix3<f64>, Vector3<f64>) {
    (gt.r * s.r, gt.r * s.t + gt.t)
}

/// MSSD (mm): min over `syms` of max over `pts` of ‖(R_e x + t_e) − (R_g S x + t_g')‖.
/// A symmetry whose running maximum passes the best so far stops early (same result).
pub fn mssd(est: &Pose, gt: &Pose, pts: &[Point3<f64>], syms: &[Symmetry]) -> f64 {
    let posed: Vec<Vector3<f64>> = pts.iter().map(|p| est.r * p.coords + est.t).collect();
    let mut best = f64::INFINITY;
    for s in syms {
        let (r, t) = gt_sym(gt, s);
        let mut worst = 0.0f64;
        for (p, e) in pts.iter().zip(&posed) {
            let g = r * p.coords + t;
            let d = e - g;
            let d2 = d.x * d.x + d.y * d.y + d.z * d.z;
            if d2 > worst {
                worst = d2;
                if worst >= best {
                    break;
                }
            }
        }
        best = best.min(worst);
    }
    best.sqrt()
}

/// `misc.project_pts`: pixel coordinates of R x + t.
fn project(k: &Intrinsics, r: &Matrix3<f64>, t: &Vector3<f64>, p: &Point3<f64>) -> [f64; 2] {
    let q = r * p.coords + t;
    [
        (k.fx * q.x + k.skew * q.y + k.cx * q.z) / q.z,
        (k.fy * q.y + k.cy * q.z) / q.z,
    ]
}

/// MSPD (px): min over `syms` of max over `pts` of the distance between the projections.
pub fn mspd(est: &Pose, gt: &Pose, k: &Intrinsics, pts: &[Point3<f64>], syms: &[Symmetry]) -> f64 {
    let proj: Vec<[f64; 2]> = pts.iter().map(|p| project(k, &est.r, &est.t, p)).collect();
    let mut best = f64::INFINITY;
    for s in syms {
        let (r, t) = gt_sym(gt, s);
        let mut worst = 0.0f64;
        for (p, e) in pts.iter().zip(&proj) {
            let g = project(k, &r, &t, p);
            let (dx, dy) = (e[0] - g[0], e[1] - g[1]);
            let d2 = dx * dx + dy * dy;
            if d2 > worst || d2.is_nan() {
                worst = if d2.is_nan() { f64::INFINITY } else { d2 };
                if worst >= best {
                    break;
                }
            }
        }
        best = best.min(worst);
    }
    best.sqrt()
}

/// `misc.overlapping_sphere_projections`: whether the image projections of two spheres
/// of `radius` centred at `p1`, `p2` (camera frame) overlap (approximately).
pub fn overlapping_sphere_projections(radius: f64, p1: &Vector3<f64>, p2: &Vector3<f64>) -> bool {
    if p1.z == 0.0 || p2.z == 0.0 {
        return false;
    }
    let (a, b) = ((p1.x / p1.z, p1.y / p1.z), (p2.x / p2.z, p2.y / p2.z));
    let (dx, dy) = (a.0 - b.0, a.1 - b.1);
    let dist = (dx * dx + dy * dy).sqrt();
    dist < radius * (1.0 / p1.z + 1.0 / p2.z)
}

/// The errors of one estimate against the valid GT instances of its (image, object),
/// in GT order: `errors[g][j]`, one value per τ for VSD, one for MSSD and MSPD.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateErrors {
    /// Score of the estimate.
    pub score: f64,
    /// Per valid GT instance, per τ (VSD) or a single value.
    pub errors: Vec<Vec<f64>>,
}

/// One (image, object) target: its valid GT instances and its estimates, already sorted
/// by decreasing score and cut to `inst_count`.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetErrors {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// Valid GT instances (`gt_index` of each, in GT order).
    pub gt_indices: Vec<usize>,
    /// Estimates, best score first.
    pub estimates: Vec<EstimateErrors>,
}

/// `pose_matching.match_poses` for one target at `threshold` on error component `j`:
/// which valid GT instances are matched (true positives).
pub fn match_target(t: &TargetErrors, j: usize, threshold: f64) -> Vec<bool> {
    let mut matched = vec![false; t.gt_indices.len()];
    for e in &t.estimates {
        let mut best: Option<usize> = None;
        let mut best_err = threshold;
        for (g, errs) in e.errors.iter().enumerate() {
            if !matched[g] && errs[j] < best_err {
                best = Some(g);
                best_err = errs[j];
            }
        }
        if let Some(g) = best {
            matched[g] = true;
        }
    }
    matched
}

/// Recalls of `targets` at `threshold` on component `j`: the total (`score.py`'s
/// `recall`: matched / valid instances over every object) and per object id.
pub fn recall(
    targets: &[TargetErrors],
    j: usize,
    threshold: f64,
) -> (f64, std::collections::BTreeMap<u32, (usize, usize)>) {
    let mut per: std::collections::BTreeMap<u32, (usize, usize)> = Default::default();
    let (mut tp, mut n) = (0usize, 0usize);
    for t in targets {
        let m = match_target(t, j, threshold);
        let k = m.iter().filter(|x| **x).count();
        let e = per.entry(t.obj_id).or_default();
        e.0 += k;
        e.1 += m.len();
        tp += k;
        n += m.len();
    }
    let r = if n == 0 { 0.0 } else { tp as f64 / n as f64 };
    (r, per)
}

/// The recall of one object at one threshold: `tp / n` (0 without instances).
pub fn ratio(tp: usize, n: usize) -> f64 {
    if n == 0 {
        0.0
    } else {
        tp as f64 / n as f64
    }
}

/// Per-object average recall of one metric.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BopObjectScore {
    /// Object id.
    pub obj_id: u32,
    /// Object name.
    pub name: String,
    /// Valid GT instances (targets).
    pub targets: usize,
    /// Mean over thresholds (and τ) of the object's recall, in [0, 1].
    pub ar: f64,
}

/// The scores of one BOP metric.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BopMetricScore {
    /// `vsd`, `mssd` or `mspd`.
    pub metric: BopMetric,
    /// Correctness thresholds: fractions of the diameter (MSSD), plain VSD values, or px
    /// at 640 px width (MSPD).
    pub thresholds: Vec<f64>,
    /// Recall per threshold (VSD: the mean over τ), in [0, 1].
    pub recall: Vec<f64>,
    /// VSD: recall per τ (rows) and threshold (columns).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub recall_per_tau: Vec<Vec<f64>>,
    /// Average recall: the mean of every recall (τ × thresholds for VSD), in [0, 1].
    pub ar: f64,
    /// Per object, in report order.
    pub objects: Vec<BopObjectScore>,
}

/// The BOP scores of one predictions file, in the eval summary (`bop`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BopScores {
    /// The metrics asked for, in BOP's order.
    pub metrics: Vec<BopMetricScore>,
    /// mean(AR_VSD, AR_MSSD, AR_MSPD), when all three were computed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ar: Option<f64>,
    /// Valid GT instances (targets) over every object.
    pub targets: usize,
    /// Estimates scored (after keeping `inst_count` per image and object).
    pub estimates: usize,
    /// VSD's δ (mm) and τ (fractions of the diameter), when VSD was computed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vsd_delta_mm: Option<f64>,
    /// VSD's τ.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub vsd_taus: Vec<f64>,
    /// Mean time per image of the estimates (s), BOP's `average_time_per_image`; −1 when
    /// the CSV has none.
    #[serde(default)]
    pub time_per_image_s: f64,
}

impl BopScores {
    /// The score of `m`, when computed.
    pub fn metric(&self, m: BopMetric) -> Option<&BopMetricScore> {
        self.metrics.iter().find(|s| s.metric == m)
    }
}

/// numpy's `np.mean` closely enough (plain sum; the tolerance of the golden test is 1e-6).
fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Scores one metric from its errors: recall per threshold (and τ), AR, per-object AR
/// for the objects of `order` (id, name) with targets.
pub fn score_metric(
    metric: BopMetric,
    targets: &[TargetErrors],
    thresholds: &[f64],
    components: usize,
    order: &[(u32, String)],
) -> BopMetricScore {
    let mut grid = Vec::with_capacity(components);
    let mut all = Vec::new();
    let mut per_obj: std::collections::BTreeMap<u32, Vec<f64>> = Default::default();
    let mut counts: std::collections::BTreeMap<u32, usize> = Default::default();
    for j in 0..components {
        let mut row = Vec::with_capacity(thresholds.len());
        for &th in thresholds {
            let (r, per) = recall(targets, j, th);
            row.push(r);
            all.push(r);
            for (id, (tp, n)) in per {
                per_obj.entry(id).or_default().push(ratio(tp, n));
                counts.insert(id, n);
            }
        }
        grid.push(row);
    }
    let recall: Vec<f64> = (0..thresholds.len())
        .map(|i| mean(&grid.iter().map(|r| r[i]).collect::<Vec<_>>()))
        .collect();
    let objects = order
        .iter()
        .filter_map(|(id, name)| {
            let v = per_obj.get(id)?;
            Some(BopObjectScore {
                obj_id: *id,
                name: name.clone(),
                targets: counts[id],
                ar: mean(v),
            })
        })
        .collect();
    BopMetricScore {
        metric,
        thresholds: thresholds.to_vec(),
        recall,
        recall_per_tau: if metric == BopMetric::Vsd {
            grid
        } else {
            Vec::new()
        },
        ar: mean(&all),
        objects,
    }
}

/// An object to score with the BOP metrics.
#[derive(Debug, Clone)]
pub struct BopObject {
    /// Object id.
    pub obj_id: u32,
    /// Object name.
    pub name: String,
    /// Diameter (mm), `models_info.json`.
    pub diameter: f64,
    /// The model's vertices (mm), bop_toolkit's `models[obj_id]["pts"]`.
    pub points: Vec<Point3<f64>>,
    /// The mesh, for VSD's rendering.
    pub mesh: Option<crate::geometry::Mesh>,
    /// [`symmetry_transformations`] of the object.
    pub syms: Vec<Symmetry>,
}

/// What the metrics need of one test image.
#[derive(Debug, Clone)]
pub struct BopImage {
    /// Intrinsics.
    pub k: Intrinsics,
    /// Image size (MSPD's width, VSD's render size).
    pub size: crate::image::ImageSize,
    /// The test depth (mm), when VSD is computed.
    pub depth: Option<super::vsd::Depth>,
}

/// Where [`compute_errors`] gets its images.
pub trait ImageSource: Sync {
    /// Camera and size of an image, and its depth when `depth` is set.
    fn image(&self, scene_id: u32, im_id: u32, depth: bool) -> crate::Result<BopImage>;
}

/// Renders an object's depth for VSD.
pub trait DepthRenderer: Sync {
    /// The depth of `obj` alone at `pose` (mm, 0 where not seen); `None` without a mesh.
    fn render(
        &self,
        obj: &BopObject,
        pose: &Pose,
        k: &Intrinsics,
        size: crate::image::ImageSize,
    ) -> Option<super::vsd::Depth>;
}

/// ra6d's z-buffer rasteriser ([`super::vsd::render_depth`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct Rasteriser;

impl DepthRenderer for Rasteriser {
    fn render(
        &self,
        obj: &BopObject,
        pose: &Pose,
        k: &Intrinsics,
        size: crate::image::ImageSize,
    ) -> Option<super::vsd::Depth> {
        obj.mesh
            .as_ref()
            .map(|m| super::vsd::render_depth(m, pose, k, size))
    }
}

/// One (image, object) target: how many estimates count and its valid GT instances.
#[derive(Debug, Clone)]
pub struct BopTarget {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// The targets file's `inst_count` (else the number of valid instances): estimates
    /// kept per image and object.
    pub inst_count: usize,
    /// Valid GT instances: (index in `scene_gt.json`, pose), in GT order.
    pub gts: Vec<(usize, Pose)>,
}

type Key = (u32, u32, u32);

/// The targets of `targets.scored`, with the targets file's `inst_count` where the rule
/// is that file (read at `ds_root`), else the number of scored instances.
pub fn bop_targets(
    ds_root: &std::path::Path,
    targets: &super::eval::Targets,
) -> crate::Result<Vec<BopTarget>> {
    use std::collections::{BTreeMap, HashMap};
    let counts: Option<HashMap<Key, usize>> = if targets.rule == super::eval::TEST_TARGETS_FILE {
        let list: Vec<super::eval::TestTarget> =
            crate::dataset::bop::read_json(&ds_root.join(super::eval::TEST_TARGETS_FILE))?;
        Some(
            list.iter()
                .map(|t| ((t.scene_id, t.im_id, t.obj_id), t.inst_count))
                .collect(),
        )
    } else {
        None
    };
    let mut groups: BTreeMap<Key, Vec<(usize, Pose)>> = BTreeMap::new();
    for g in &targets.scored {
        groups
            .entry((g.scene_id, g.im_id, g.obj_id))
            .or_default()
            .push((g.gt_index, g.pose));
    }
    Ok(groups
        .into_iter()
        .map(|(k, mut gts)| {
            gts.sort_by_key(|g| g.0);
            BopTarget {
                scene_id: k.0,
                im_id: k.1,
                obj_id: k.2,
                inst_count: counts
                    .as_ref()
                    .and_then(|c| c.get(&k).copied())
                    .unwrap_or(gts.len()),
                gts,
            }
        })
        .collect())
}

/// The errors of every kept estimate against the valid instances of its target, per
/// metric, as bop_toolkit's `eval_calc_errors.py` then `eval_calc_scores.py` hold them:
/// MSSD divided by the diameter (∞ when the centres are a diameter or more apart), MSPD
/// times 640 / width, VSD per τ (1 when the sphere projections do not overlap).
/// Estimates without a target are ignored. Parallel over images, then estimates.
#[allow(clippy::too_many_arguments)]
pub fn compute_errors(
    objects: &std::collections::BTreeMap<u32, BopObject>,
    targets: &[BopTarget],
    estimates: &[crate::dataset::results::Estimate],
    metrics: &[BopMetric],
    taus: &[f64],
    images: &dyn ImageSource,
    renderer: &dyn DepthRenderer,
    progress: &dyn crate::progress::Progress,
) -> crate::Result<std::collections::BTreeMap<BopMetric, Vec<TargetErrors>>> {
    use rayon::prelude::*;
    use std::collections::{BTreeMap, HashMap};
    let mut by_key: HashMap<Key, Vec<&crate::dataset::results::Estimate>> = HashMap::new();
    for e in estimates {
        by_key
            .entry((e.scene_id, e.im_id, e.obj_id))
            .or_default()
            .push(e);
    }
    let mut by_image: BTreeMap<(u32, u32), Vec<&BopTarget>> = BTreeMap::new();
    for t in targets.iter().filter(|t| objects.contains_key(&t.obj_id)) {
        by_image.entry((t.scene_id, t.im_id)).or_default().push(t);
    }
    let by_image: Vec<((u32, u32), Vec<&BopTarget>)> = by_image.into_iter().collect();
    let want_vsd = metrics.contains(&BopMetric::Vsd);
    progress.start(by_image.len() as u64, "BOP errors");
    let per_image: Vec<crate::Result<Vec<(BopMetric, TargetErrors)>>> = by_image
        .par_iter()
        .map(|((scene, im), ts)| {
            let mut ests_of: Vec<Vec<&crate::dataset::results::Estimate>> = Vec::new();
            for t in ts {
                let mut v = by_key
                    .get(&(t.scene_id, t.im_id, t.obj_id))
                    .cloned()
                    .unwrap_or_default();
                // highest score first, ties in file order (Python's sorted is stable)
                v.sort_by(|a, b| b.score.total_cmp(&a.score));
                v.truncate(t.inst_count);
                ests_of.push(v);
            }
            let any = ests_of.iter().any(|v| !v.is_empty());
            let img = if any {
                Some(images.image(*scene, *im, want_vsd)?)
            } else {
                None
            };
            let mut out = Vec::new();
            for (t, ests) in ts.iter().zip(&ests_of) {
                let obj = &objects[&t.obj_id];
                let gt_depth: Vec<Option<super::vsd::Depth>> = match &img {
                    Some(img) if want_vsd && !ests.is_empty() => t
                        .gts
                        .par_iter()
                        .map(|(_, p)| renderer.render(obj, p, &img.k, img.size))
                        .collect(),
                    _ => vec![None; t.gts.len()],
                };
                let rows: Vec<BTreeMap<BopMetric, EstimateErrors>> = ests
                    .par_iter()
                    .map(|e| {
                        let img = img.as_ref().expect("loaded when there are estimates");
                        let mut m = BTreeMap::new();
                        for &metric in metrics {
                            let errors = match metric {
                                BopMetric::Mssd => t
                                    .gts
                                    .iter()
                                    .map(|(_, g)| {
                                        if (e.pose.t - g.t).norm() < obj.diameter {
                                            vec![
                                                mssd(&e.pose, g, &obj.points, &obj.syms)
                                                    / obj.diameter,
                                            ]
                                        } else {
                                            vec![f64::INFINITY]
                                        }
                                    })
                                    .collect(),
                                BopMetric::Mspd => {
                                    let factor = MSPD_REFERENCE_WIDTH / img.size.width as f64;
                                    t.gts
                                        .iter()
                                        .map(|(_, g)| {
                                            vec![
                                                factor
                                                    * mspd(
                                                        &e.pose,
                                                        g,
                                                        &img.k,
                                                        &obj.points,
                                                        &obj.syms,
                                                    ),
                                            ]
                                        })
                                        .collect()
                                }
                                BopMetric::Vsd => {
                                    let mut est_depth = None;
                                    t.gts
                                        .iter()
                                        .zip(&gt_depth)
                                        .map(|((_, g), gd)| {
                                            let radius = 0.5 * obj.diameter;
                                            if !overlapping_sphere_projections(
                                                radius, &e.pose.t, &g.t,
                                            ) {
                                                return vec![1.0; taus.len()];
                                            }
                                            let ed = est_depth.get_or_insert_with(|| {
                                                renderer.render(obj, &e.pose, &img.k, img.size)
                                            });
                                            let (Some(ed), Some(gd), Some(test)) =
                                                (ed, gd, &img.depth)
                                            else {
                                                return vec![1.0; taus.len()];
                                            };
                                            super::vsd::vsd(
                                                ed,
                                                gd,
                                                test,
                                                &img.k,
                                                VSD_DELTA_MM,
                                                taus,
                                                true,
                                                obj.diameter,
                                            )
                                        })
                                        .collect()
                                }
                            };
                            m.insert(
                                metric,
                                EstimateErrors {
                                    score: e.score,
                                    errors,
                                },
                            );
                        }
                        m
                    })
                    .collect();
                for &metric in metrics {
                    out.push((
                        metric,
                        TargetErrors {
                            scene_id: t.scene_id,
                            im_id: t.im_id,
                            obj_id: t.obj_id,
                            gt_indices: t.gts.iter().map(|g| g.0).collect(),
                            estimates: rows.iter().map(|r| r[&metric].clone()).collect(),
                        },
                    ));
                }
            }
            progress.inc(1);
            Ok(out)
        })
        .collect();
    progress.finish();
    let mut out: BTreeMap<BopMetric, Vec<TargetErrors>> = BTreeMap::new();
    for m in metrics {
        out.insert(*m, Vec::new());
    }
    for r in per_image {
        for (m, t) in r? {
            out.entry(m).or_default().push(t);
        }
    }
    Ok(out)
}

/// BOP's `average_time_per_image` (s, `inout.check_consistent_timings`): the mean over
/// images of the time of an image's first estimate, −1 when some estimate has none
/// (time < 0).
pub fn time_per_image(estimates: &[crate::dataset::results::Estimate]) -> f64 {
    let mut per: std::collections::BTreeMap<(u32, u32), f64> = Default::default();
    for e in estimates {
        if e.time.is_nan() || e.time < 0.0 {
            return -1.0;
        }
        per.entry((e.scene_id, e.im_id)).or_insert(e.time);
    }
    if per.is_empty() {
        return -1.0;
    }
    per.values().sum::<f64>() / per.len() as f64
}

/// Scores `errors` (from [`compute_errors`]): every metric's recalls and AR, and the
/// overall AR when VSD, MSSD and MSPD are all there. `order`: (id, name) of the objects
/// in report order.
pub fn score_all(
    errors: &std::collections::BTreeMap<BopMetric, Vec<TargetErrors>>,
    taus: &[f64],
    order: &[(u32, String)],
    time_per_image_s: f64,
) -> BopScores {
    let mut metrics = Vec::new();
    let mut targets = 0;
    let mut estimates = 0;
    for (m, ts) in errors {
        let (th, comps) = match m {
            BopMetric::Vsd => (bop19_fractions(), taus.len()),
            BopMetric::Mssd => (bop19_fractions(), 1),
            BopMetric::Mspd => (bop19_mspd_thresholds(), 1),
        };
        targets = ts.iter().map(|t| t.gt_indices.len()).sum();
        estimates = ts.iter().map(|t| t.estimates.len()).sum();
        metrics.push(score_metric(*m, ts, &th, comps, order));
    }
    let ar = (metrics.len() == 3).then(|| mean(&metrics.iter().map(|m| m.ar).collect::<Vec<_>>()));
    let vsd = errors.contains_key(&BopMetric::Vsd);
    BopScores {
        metrics,
        ar,
        targets,
        estimates,
        vsd_delta_mm: vsd.then_some(VSD_DELTA_MM),
        vsd_taus: if vsd { taus.to_vec() } else { Vec::new() },
        time_per_image_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::bop::ContinuousSymmetry;
    use approx::assert_relative_eq;
    use nalgebra::Rotation3;

    fn info(disc: Vec<Vec<f64>>, cont: Vec<ContinuousSymmetry>) -> ModelInfo {
        let mut v = serde_json::json!({"diameter": 100.0});
        v["symmetries_discrete"] = serde_json::to_value(disc).unwrap();
        v["symmetries_continuous"] = serde_json::to_value(cont).unwrap();
        serde_json::from_value(v).unwrap()
    }

    use crate::metrics::tests::cube;

    #[test]
    fn thresholds_are_numpys() {
        let f = bop19_fractions();
        assert_eq!(f.len(), 10);
        assert_eq!(f[0], 0.05);
        assert_eq!(f[2], 0.15000000000000002);
        assert_relative_eq!(f[9], 0.5, epsilon = 1e-15);
        assert_eq!(bop19_mspd_thresholds()[9], 50.0);
    }

    #[test]
    fn symmetries_identity_discrete_and_continuous() {
        let none = symmetry_transformations(&info(vec![], vec![]), 0.01).unwrap();
        assert_eq!(none.len(), 1);
        assert_eq!(none[0].r, Matrix3::identity());
        let half = vec![vec![
            -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ]];
        assert_eq!(
            symmetry_transformations(&info(half.clone(), vec![]), 0.01)
                .unwrap()
                .len(),
            2
        );
        let c = ContinuousSymmetry {
            axis: [0.0, 0.0, 1.0],
            offset: [5.0, 0.0, 0.0],
        };
        let s = symmetry_transformations(&info(half, vec![c]), 0.01).unwrap();
        // ceil(π / 0.01) = 315 rotations, times the identity and the half turn
        assert_eq!(s.len(), 630);
        // every continuous one keeps the axis point fixed: R o + t = o
        let o = Vector3::new(5.0, 0.0, 0.0);
        for t in &s[..315] {
            assert!((t.r * o + t.t - o).norm() < 1e-9);
        }
        let bad = info(vec![vec![1.0; 15]], vec![]);
        let e = symmetry_transformations(&bad, 0.01).unwrap_err();
        assert_eq!(e.0, "symmetries_discrete[0]");
    }

    #[test]
    fn mssd_and_mspd_of_a_pure_translation() {
        let syms = symmetry_transformations(&info(vec![], vec![]), 0.01).unwrap();
        let gt = Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 500.0));
        let est = Pose::new(Matrix3::identity(), Vector3::new(3.0, 4.0, 500.0));
        assert_relative_eq!(mssd(&est, &gt, &cube(), &syms), 5.0, epsilon = 1e-12);
        // projection of a lateral shift: fx·5/z at every point's own depth; the largest
        // shift is at the nearest points (z = 470): 500·5/470 px
        let k = Intrinsics::new(500.0, 500.0, 320.0, 240.0);
        assert_relative_eq!(
            mspd(&est, &gt, &k, &cube(), &syms),
            500.0 * 5.0 / 470.0,
            epsilon = 1e-9
        );
    }

    #[test]
    fn a_symmetric_object_turned_by_its_symmetry_has_no_error() {
        // the box is symmetric under the half turn about z
        let half = vec![vec![
            -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ]];
        let syms = symmetry_transformations(&info(half, vec![]), 0.01).unwrap();
        let rz = *Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI).matrix();
        let gt = Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 500.0));
        let est = Pose::new(rz, Vector3::new(0.0, 0.0, 500.0));
        assert!(mssd(&est, &gt, &cube(), &syms) < 1e-9);
        let k = Intrinsics::new(500.0, 500.0, 320.0, 240.0);
        assert!(mspd(&est, &gt, &k, &cube(), &syms) < 1e-9);
        // without the symmetry: the farthest vertex moves 2·sqrt(10² + 20²)
        let id = &syms[..1];
        assert_relative_eq!(
            mssd(&est, &gt, &cube(), id),
            2.0 * 500f64.sqrt(),
            epsilon = 1e-9
        );
        // continuous symmetry about z: any turn about z costs nothing beyond the
        // discretisation (the farthest point travels at most 0.01·π/π … ≈ r·2π/315)
        let c = ContinuousSymmetry {
            axis: [0.0, 0.0, 1.0],
            offset: [0.0, 0.0, 0.0],
        };
        let syms = symmetry_transformations(&info(vec![], vec![c]), 0.01).unwrap();
        let r = *Rotation3::from_axis_angle(&Vector3::z_axis(), 0.7).matrix();
        let est = Pose::new(r, Vector3::new(0.0, 0.0, 500.0));
        let e = mssd(&est, &gt, &cube(), &syms);
        let radius = 500f64.sqrt();
        assert!(e <= radius * std::f64::consts::PI / 315.0 + 1e-9, "{e}");
    }

    fn target(obj: u32, n_gt: usize, ests: Vec<(f64, Vec<f64>)>) -> TargetErrors {
        TargetErrors {
            scene_id: 1,
            im_id: 0,
            obj_id: obj,
            gt_indices: (0..n_gt).collect(),
            estimates: ests
                .into_iter()
                .map(|(score, e)| EstimateErrors {
                    score,
                    errors: e.into_iter().map(|x| vec![x]).collect(),
                })
                .collect(),
        }
    }

    #[test]
    fn greedy_matching_in_score_order() {
        // two GT instances; the best-scoring estimate fits GT 1 best (0.1) and takes it;
        // the second fits GT 1 (0.05) better than GT 0 (0.3) but GT 1 is taken.
        let t = target(1, 2, vec![(0.9, vec![0.2, 0.1]), (0.8, vec![0.3, 0.05])]);
        assert_eq!(match_target(&t, 0, 0.5), vec![true, true]);
        assert_eq!(match_target(&t, 0, 0.25), vec![false, true]);
        // at 0.15 the first matches GT 1; the second has nothing below 0.15 left
        assert_eq!(match_target(&t, 0, 0.15), vec![false, true]);
        let (r, per) = recall(&[t.clone(), target(2, 1, vec![])], 0, 0.5);
        assert_relative_eq!(r, 2.0 / 3.0);
        assert_eq!(per[&2], (0, 1));
        let s = score_metric(
            BopMetric::Mssd,
            &[t],
            &[0.15, 0.25, 0.5],
            1,
            &[(1, "a".into())],
        );
        assert_eq!(s.recall, vec![0.5, 0.5, 1.0]);
        assert_relative_eq!(s.ar, 2.0 / 3.0);
        assert_relative_eq!(s.objects[0].ar, 2.0 / 3.0);
    }

    #[test]
    fn sphere_projections() {
        let a = Vector3::new(0.0, 0.0, 500.0);
        assert!(overlapping_sphere_projections(50.0, &a, &a));
        // centres 200 mm apart laterally at 500 mm: 0.4 vs 50·(2/500) = 0.2
        assert!(!overlapping_sphere_projections(
            50.0,
            &a,
            &Vector3::new(200.0, 0.0, 500.0)
        ));
        assert!(!overlapping_sphere_projections(50.0, &a, &Vector3::zeros()));
    }
}
