//! Depth refinement of pose estimates: a robust point-to-plane ICP of the model's
//! camera-facing surface against the frame's depth, optionally weighted per scene point
//! by its reliability (1 − attention, the AGP's 10th channel).
//!
//! Per estimate, the depth readings around it (the model's projected box widened by half
//! its size, within a diameter of its depth range) are back-projected into a k-d tree;
//! then, coarse to fine over kernel widths c (fractions of the diameter):
//! 1. the model's surface samples (area-uniform on the mesh, with face normals) are
//!    posed; those facing the camera and nearest in a point z-buffer (the visible
//!    surface) whose pixel has a depth reading are kept (holes give no correspondence);
//! 2. each is paired with its nearest scene point; the residual is the signed distance
//!    along the model normal, r = n·(p_scene − p_model);
//! 3. weights: Tukey's biweight of r with width c (or, `one-sided`, c/4 for scene points
//!    in front of the model surface, where the medium's false returns and occluders
//!    lie), zero beyond a distance of 2c, times the scene point's reliability;
//! 4. one Gauss–Newton step of the linearised 6-DoF problem (J = [p×n, n]) in metres.
//!
//! The fit of a pose to the depth is (samples whose nearest scene point is within the
//! finest c, their mean distance). A refined pose replaces the estimate only when it
//! fits better: more inliers, or as many with a smaller mean distance — judged against
//! the depth, never the ground truth. Symmetric objects need nothing special: the
//! surface, not point identities, is fitted.

use crate::camera::Intrinsics;
use crate::error::FieldError;
use crate::geometry::{Mesh, Pose};
use crate::image::{DepthMap, FloatMap};
use nalgebra::{Matrix3, Matrix6, Point3, Rotation3, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// The robust kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kernel {
    /// Tukey's biweight, symmetric.
    Tukey,
    /// Tukey's biweight with a window of c/4 for scene points in front of the model
    /// surface (along the viewing ray), c behind it.
    OneSided,
}

/// Refinement settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RefineConfig {
    /// Kernel widths, coarse to fine, as fractions of the object diameter.
    pub levels: Vec<f64>,
    /// Smallest kernel width (mm).
    pub min_width_mm: f64,
    /// Gauss–Newton steps per level.
    pub iterations: usize,
    /// Surface samples per model.
    pub samples: usize,
    /// The kernel.
    pub kernel: Kernel,
    /// Fewest correspondences to take a step.
    pub min_points: usize,
    /// Global search: also start from the estimate's rotation composed with each
    /// rotation of a finite subgroup of SO(3) — 12 (tetrahedral), 24 (octahedral) or 60
    /// (icosahedral): every rotation lies within about 90°, 63° or 45° of one of them — at the estimate's
    /// translation; each gets the coarsest width's steps, the [`SEARCH_KEEP`] that then fit
    /// best at the finest width the whole schedule. 0: the estimate alone (a local
    /// refinement; the default in `ra6d refine` and `infer --refine` since session 25).
    #[serde(default)]
    pub hypotheses: usize,
    /// The trust region: a refined pose whose translation (the model origin) moved more
    /// than this fraction of the diameter from the estimate's is not taken, however well
    /// it fits (the estimate keeps its pose); 0: no limit. A local refinement that carries
    /// an object further has left its basin for another surface: on the development seeds
    /// the refinement broke 28 of the teacher's right glue-bottle estimates, moving them a
    /// median 0.59 d (up to 21 d), while every estimate it mended moved at most 0.17 d
    /// (docs/results.md, "Session 33"). Configurations recorded before it read as 0.
    #[serde(default)]
    pub max_shift: f64,
}

/// What one free-space violation costs in [`Fit::score`], in inliers. Chosen on the
/// development seed 4242 with the two-stage teacher and `--hypotheses 24` (docs/results.md,
/// "The global search"): 1 → 57.9 %, 2 → 60.5, 4 → 62.7, 8 → 63.4, 16 → 63.7 %; above 4
/// the glue's mean error grows (29, 52 mm against 6), as a pose that hides the model
/// behind other surfaces, seen by no pixel, has nothing to pay.
pub const FREE_SPACE_WEIGHT: i64 = 4;

/// How many of the global search's starts get the whole coarse-to-fine schedule.
pub const SEARCH_KEEP: usize = 3;

impl Default for RefineConfig {
    fn default() -> Self {
        RefineConfig {
            levels: vec![0.2, 0.1, 0.05],
            min_width_mm: 3.0,
            iterations: 6,
            samples: 1500,
            kernel: Kernel::Tukey,
            min_points: 30,
            hypotheses: 0,
            max_shift: 0.2,
        }
    }
}

/// A model ready for refinement: surface samples with unit normals (model frame, mm).
#[derive(Debug, Clone)]
pub struct RefineModel {
    /// Diameter (mm).
    pub diameter: f64,
    points: Vec<Point3<f64>>,
    normals: Vec<Vector3<f64>>,
}

impl RefineModel {
    /// `n` area-uniform samples of the mesh's faces (seeded), each with its face's
    /// normal; a mesh without faces gives its vertices and their normals (none: an error).
    pub fn new(mesh: &Mesh, diameter: f64, n: usize, seed: u64) -> Result<Self, FieldError> {
        let mut points = Vec::with_capacity(n);
        let mut normals = Vec::with_capacity(n);
        if mesh.faces.is_empty() {
            let Some(ns) = &mesh.normals else {
                return Err(FieldError::new(
                    "element face",
                    "the mesh has neither faces nor normals",
                ));
            };
            for (p, q) in mesh.vertices.iter().zip(ns) {
                let q = q.cast::<f64>();
                if q.norm() > 0.0 {
                    points.push(*p);
                    normals.push(q.normalize());
                }
            }
        } else {
            let v = &mesh.vertices;
            let mut cum = Vec::with_capacity(mesh.faces.len());
            let mut total = 0.0;
            for f in &mesh.faces {
                let (a, b, c) = (v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]);
                total += 0.5 * (b - a).cross(&(c - a)).norm();
                cum.push(total);
            }
            if total <= 0.0 {
                return Err(FieldError::new(
                    "element face",
                    "the mesh's faces have no area",
                ));
            }
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            for _ in 0..n {
                let x = rng.random::<f64>() * total;
                let i = cum.partition_point(|c| *c < x).min(mesh.faces.len() - 1);
                let f = mesh.faces[i];
                let (a, b, c) = (v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]);
                let (mut s, mut t) = (rng.random::<f64>(), rng.random::<f64>());
                if s + t > 1.0 {
                    (s, t) = (1.0 - s, 1.0 - t);
                }
                let nrm = (b - a).cross(&(c - a));
                if nrm.norm() == 0.0 {
                    continue;
                }
                points.push(a + (b - a) * s + (c - a) * t);
                normals.push(nrm.normalize());
            }
        }
        if points.is_empty() {
            return Err(FieldError::new("element face", "no surface samples"));
        }
        Ok(RefineModel {
            diameter,
            points,
            normals,
        })
    }

    /// The surface samples (model frame, mm) and their unit normals.
    pub fn samples(&self) -> (&[Point3<f64>], &[Vector3<f64>]) {
        (&self.points, &self.normals)
    }
}

/// The frame a refinement fits against.
#[derive(Debug, Clone, Copy)]
pub struct RefineFrame<'a> {
    /// Depth (mm).
    pub depth: &'a DepthMap,
    /// Intrinsics of the depth.
    pub k: &'a Intrinsics,
    /// Reliability per pixel in [0, 1] (1 − attention), when weighting.
    pub reliability: Option<&'a FloatMap>,
}

/// How well a pose fits the depth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    /// Visible model samples with a depth reading.
    pub observed: usize,
    /// Of those, within the finest kernel width.
    pub inliers: usize,
    /// Mean |r| of the inliers (mm).
    pub mean_residual_mm: f64,
    /// Of the observed, those whose pixel reads deeper than the sample by more than the
    /// finest width: the camera sees through where the pose puts the surface.
    #[serde(default)]
    pub violations: usize,
}

impl Fit {
    /// Inliers less [`FREE_SPACE_WEIGHT`] × free-space violations: a pose that lays the model where the camera
    /// sees past it loses what it gains by matching some other surface.
    pub fn score(&self) -> i64 {
        self.inliers as i64 - FREE_SPACE_WEIGHT * self.violations as i64
    }

    /// Best first: a higher [`Fit::score`], then a smaller mean residual.
    pub fn ranking(&self, other: &Fit) -> std::cmp::Ordering {
        other
            .score()
            .cmp(&self.score())
            .then(self.mean_residual_mm.total_cmp(&other.mean_residual_mm))
    }

    /// Whether `self` fits better than `other` (ranks before it).
    pub fn better_than(&self, other: &Fit) -> bool {
        self.ranking(other).is_lt()
    }
}

/// The outcome of refining one estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refined {
    /// The pose kept: refined when it fits better, else the estimate.
    pub pose: Pose,
    /// Whether the refined pose was kept.
    pub accepted: bool,
    /// Fit of the estimate.
    pub before: Fit,
    /// Fit of the refined pose.
    pub after: Fit,
}

/// One correspondence: model point and normal in the camera frame (mm), its nearest
/// scene point, the distance between them, the scene point's reliability.
struct Pair {
    p: Vector3<f64>,
    n: Vector3<f64>,
    s: Vector3<f64>,
    dist: f64,
    reliability: f64,
    /// The depth read at the sample's pixel (mm).
    z_obs: f64,
}

/// The depth readings around an estimate, back-projected (mm), with their reliability.
struct SceneCloud {
    points: Vec<[f64; 3]>,
    reliability: Vec<f64>,
    tree: kiddo::immutable::float::kdtree::ImmutableKdTree<f64, u32, 3, 32>,
}

impl SceneCloud {
    /// Readings inside the model's projected box under `pose`, widened by half its size
    /// on each side, and within a diameter of the model's depth range; every second
    /// pixel in each direction when the box is large.
    fn around(model: &RefineModel, pose: &Pose, f: &RefineFrame<'_>) -> Option<SceneCloud> {
        let size = f.depth.size();
        let (mut u0, mut v0, mut u1, mut v1) = (f64::INFINITY, f64::INFINITY, -1.0f64, -1.0f64);
        let (mut z0, mut z1) = (f64::INFINITY, f64::NEG_INFINITY);
        for m in &model.points {
            let p = pose.transform(m);
            if p.z <= 0.0 {
                continue;
            }
            if let Some((u, v)) = f.k.project(&p) {
                (u0, u1, v0, v1) = (u0.min(u), u1.max(u), v0.min(v), v1.max(v));
                (z0, z1) = (z0.min(p.z), z1.max(p.z));
            }
        }
        if u1 < u0 || v1 < v0 {
            return None;
        }
        let (mu, mv) = (0.5 * (u1 - u0) + 4.0, 0.5 * (v1 - v0) + 4.0);
        let clampu = |x: f64| x.clamp(0.0, size.width as f64 - 1.0) as usize;
        let clampv = |x: f64| x.clamp(0.0, size.height as f64 - 1.0) as usize;
        let (a0, a1, b0, b1) = (
            clampu(u0 - mu),
            clampu(u1 + mu),
            clampv(v0 - mv),
            clampv(v1 + mv),
        );
        let area = (a1 + 1 - a0) * (b1 + 1 - b0);
        let step = if area > 20_000 { 2 } else { 1 };
        let (zlo, zhi) = (z0 - model.diameter, z1 + model.diameter);
        let mut points = Vec::new();
        let mut reliability = Vec::new();
        for v in (b0..=b1).step_by(step) {
            for u in (a0..=a1).step_by(step) {
                let Some(z) = f.depth.mm(u, v) else {
                    continue;
                };
                if z < zlo || z > zhi {
                    continue;
                }
                let q = f.k.back_project(u as f64, v as f64, z);
                points.push([q.x, q.y, q.z]);
                reliability.push(
                    f.reliability
                        .map_or(1.0, |r| f64::from(r.get(u, v)).clamp(0.0, 1.0)),
                );
            }
        }
        if points.is_empty() {
            return None;
        }
        let tree = kiddo::immutable::float::kdtree::ImmutableKdTree::new_from_slice(&points);
        Some(SceneCloud {
            points,
            reliability,
            tree,
        })
    }
}

/// The depth readings (mm, camera frame) that [`refine`] fits an estimate at `pose`
/// against, as it back-projects them; `None` when the model projects outside the image.
/// For comparisons with other ICPs on the same points (benches/reference/refine.py).
pub fn scene_points(
    model: &RefineModel,
    pose: &Pose,
    f: &RefineFrame<'_>,
) -> Option<Vec<[f64; 3]>> {
    SceneCloud::around(model, pose, f).map(|s| s.points)
}

/// The visible model samples under `pose` that land on a depth reading, each with its
/// nearest scene point.
fn correspondences(
    model: &RefineModel,
    pose: &Pose,
    f: &RefineFrame<'_>,
    scene: &SceneCloud,
) -> Vec<Pair> {
    let size = f.depth.size();
    let (w, h) = (size.width, size.height);
    // posed samples facing the camera, with their pixel
    let mut cand: Vec<(usize, Vector3<f64>, Vector3<f64>)> = Vec::new();
    for (m, nm) in model.points.iter().zip(&model.normals) {
        let p = pose.transform(m).coords;
        let n = pose.r * nm;
        if p.z <= 0.0 || n.dot(&p) >= 0.0 {
            continue;
        }
        let Some((u, v)) = f.k.project(&Point3::from(p)) else {
            continue;
        };
        let (u, v) = (u.round(), v.round());
        if u < 0.0 || v < 0.0 || u >= w as f64 || v >= h as f64 {
            continue;
        }
        cand.push((v as usize * w + u as usize, p, n));
    }
    // point z-buffer on 2×2 px cells: the nearest surface per cell is the visible one
    let cells_w = w.div_ceil(2);
    let cell = |i: usize| (i / w / 2) * cells_w + (i % w) / 2;
    let mut zmin = std::collections::HashMap::<usize, f64>::new();
    for (i, p, _) in &cand {
        let e = zmin.entry(cell(*i)).or_insert(f64::INFINITY);
        *e = e.min(p.z);
    }
    let slack = (0.02 * model.diameter).max(2.0);
    cand.into_iter()
        .filter(|(i, p, _)| p.z <= zmin[&cell(*i)] + slack)
        // holes: the model's visible surface only where the depth has a reading
        .filter(|(i, _, _)| f.depth.raw.data()[*i] > 0)
        .map(|(i, p, n)| {
            let nn = scene
                .tree
                .nearest_one::<kiddo::SquaredEuclidean>(&[p.x, p.y, p.z]);
            let j = nn.item as usize;
            let q = scene.points[j];
            Pair {
                p,
                n,
                s: Vector3::new(q[0], q[1], q[2]),
                dist: nn.distance.sqrt(),
                reliability: scene.reliability[j],
                z_obs: f.depth.raw.data()[i] as f64 * f.depth.depth_scale,
            }
        })
        .collect()
}

/// Tukey's biweight of `r` with width `c`.
fn tukey(r: f64, c: f64) -> f64 {
    if r.abs() >= c {
        0.0
    } else {
        let q = 1.0 - (r / c).powi(2);
        q * q
    }
}

fn weight(pair: &Pair, c: f64, kernel: Kernel) -> f64 {
    if pair.dist >= 2.0 * c {
        return 0.0;
    }
    let r = pair.n.dot(&(pair.s - pair.p));
    let k = match kernel {
        Kernel::Tukey => tukey(r, c),
        Kernel::OneSided => {
            // in front of the surface along the ray: the scene point is nearer the camera
            if pair.s.z < pair.p.z {
                tukey(r, c / 4.0)
            } else {
                tukey(r, c)
            }
        }
    };
    k * pair.reliability
}

/// The fit of `pose` with inlier width `c` (mm): visible samples on a reading whose
/// nearest scene point is within `c`.
fn fit_in(
    model: &RefineModel,
    pose: &Pose,
    f: &RefineFrame<'_>,
    scene: &SceneCloud,
    c: f64,
) -> Fit {
    let pairs = correspondences(model, pose, f, scene);
    let (mut inliers, mut violations, mut sum) = (0usize, 0usize, 0.0);
    for q in &pairs {
        if q.dist < c {
            inliers += 1;
            sum += q.dist;
        } else if q.z_obs > q.p.z + c {
            violations += 1;
        }
    }
    Fit {
        observed: pairs.len(),
        inliers,
        mean_residual_mm: if inliers == 0 {
            f64::INFINITY
        } else {
            sum / inliers as f64
        },
        violations,
    }
}

/// The rotations of the chiral tetrahedral (12), octahedral (24) or icosahedral (60)
/// group, the identity first; another `n` gives the identity alone. From the unit
/// quaternions of the binary groups (q and −q are one rotation).
pub fn subgroup(n: usize) -> Vec<Matrix3<f64>> {
    let h = 0.5;
    let phi = 0.5 * (1.0 + 5f64.sqrt());
    let mut qs: Vec<[f64; 4]> = Vec::new();
    let mut push_signs = |q: [f64; 4]| {
        for m in 0..16u32 {
            let mut r = q;
            for (k, v) in r.iter_mut().enumerate() {
                if m & (1 << k) != 0 {
                    *v = -*v;
                }
            }
            qs.push(r);
        }
    };
    if matches!(n, 12 | 24 | 60) {
        // (±1, 0, 0, 0) and its permutations; (±½, ±½, ±½, ±½)
        for k in 0..4 {
            let mut q = [0.0; 4];
            q[k] = 1.0;
            push_signs(q);
        }
        push_signs([h; 4]);
    }
    if n == 24 {
        // (±1, ±1, 0, 0)/√2 and its permutations
        let r = std::f64::consts::FRAC_1_SQRT_2;
        for a in 0..4 {
            for b in a + 1..4 {
                let mut q = [0.0; 4];
                (q[a], q[b]) = (r, r);
                push_signs(q);
            }
        }
    }
    if n == 60 {
        // ½(±φ, ±1, ±1/φ, 0) under the even permutations of the four places
        let base = [h * phi, h, h / phi, 0.0];
        for p in [
            [0, 1, 2, 3],
            [0, 2, 3, 1],
            [0, 3, 1, 2],
            [1, 0, 3, 2],
            [1, 2, 0, 3],
            [1, 3, 2, 0],
            [2, 0, 1, 3],
            [2, 1, 3, 0],
            [2, 3, 0, 1],
            [3, 0, 2, 1],
            [3, 1, 0, 2],
            [3, 2, 1, 0],
        ] {
            let mut q = [0.0; 4];
            for (i, &j) in p.iter().enumerate() {
                q[j] = base[i];
            }
            push_signs(q);
        }
    }
    let mut out = vec![Matrix3::identity()];
    let mut seen: Vec<[f64; 4]> = vec![[1.0, 0.0, 0.0, 0.0]];
    for q in qs {
        let dup = seen.iter().any(|s| {
            let d: f64 = s.iter().zip(&q).map(|(a, b)| a * b).sum();
            d.abs() > 1.0 - 1e-9
        });
        if dup {
            continue;
        }
        seen.push(q);
        let uq = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            q[0], q[1], q[2], q[3],
        ));
        out.push(*uq.to_rotation_matrix().matrix());
    }
    out
}

/// Gauss–Newton steps from `start` over `widths`, coarse to fine.
fn icp(
    model: &RefineModel,
    start: &Pose,
    f: &RefineFrame<'_>,
    scene: &SceneCloud,
    widths: &[f64],
    cfg: &RefineConfig,
) -> Pose {
    let mut cur = *start;
    for &c in widths {
        for _ in 0..cfg.iterations {
            let pairs = correspondences(model, &cur, f, scene);
            let (mut a, mut b) = (Matrix6::<f64>::zeros(), Vector6::<f64>::zeros());
            let mut used = 0usize;
            for q in &pairs {
                let wgt = weight(q, c, cfg.kernel);
                if wgt <= 0.0 {
                    continue;
                }
                used += 1;
                // metres: rotation and translation columns of similar scale
                let (p, s) = (q.p / 1000.0, q.s / 1000.0);
                let j = Vector6::new(
                    p.cross(&q.n).x,
                    p.cross(&q.n).y,
                    p.cross(&q.n).z,
                    q.n.x,
                    q.n.y,
                    q.n.z,
                );
                let r = q.n.dot(&(s - p));
                a += j * j.transpose() * wgt;
                b += j * (r * wgt);
            }
            if used < cfg.min_points {
                break;
            }
            let Some(x) = (a + Matrix6::identity() * 1e-9)
                .cholesky()
                .map(|ch| ch.solve(&b))
            else {
                break;
            };
            let omega = Vector3::new(x[0], x[1], x[2]);
            let delta = Vector3::new(x[3], x[4], x[5]) * 1000.0;
            let rd = Rotation3::new(omega).into_inner();
            cur = Pose::new(rd * cur.r, rd * cur.t + delta);
            if omega.norm() < 1e-6 && delta.norm() < 1e-3 {
                break;
            }
        }
    }
    cur
}

/// Refines `pose` against the frame; keeps it when the refined pose does not fit better.
pub fn refine(
    model: &RefineModel,
    pose: &Pose,
    f: &RefineFrame<'_>,
    cfg: &RefineConfig,
) -> Refined {
    let widths: Vec<f64> = cfg
        .levels
        .iter()
        .map(|l| (l * model.diameter).max(cfg.min_width_mm))
        .collect();
    let finest = widths.last().copied().unwrap_or(cfg.min_width_mm);
    let unfit = Fit {
        observed: 0,
        inliers: 0,
        mean_residual_mm: f64::INFINITY,
        violations: 0,
    };
    let Some(scene) = SceneCloud::around(model, pose, f) else {
        return Refined {
            pose: *pose,
            accepted: false,
            before: unfit,
            after: unfit,
        };
    };
    let before = fit_in(model, pose, f, &scene, finest);
    let mut cur = icp(model, pose, f, &scene, &widths, cfg);
    let mut after = fit_in(model, &cur, f, &scene, finest);
    if cfg.hypotheses > 0 {
        // the coarsest width's steps from every start, then the best few to the end
        let coarse = &widths[..1.min(widths.len())];
        let mut starts: Vec<(Pose, Fit)> = subgroup(cfg.hypotheses)
            .iter()
            .skip(1) // the identity: the estimate, refined above
            .map(|q| {
                let p = icp(
                    model,
                    &Pose::new(pose.r * q, pose.t),
                    f,
                    &scene,
                    coarse,
                    cfg,
                );
                // ranked by the fit at the finest width: at the coarse one, many wrong
                // rotations count as many inliers as the right one
                (p, fit_in(model, &p, f, &scene, finest))
            })
            .collect();
        starts.sort_by(|a, b| a.1.ranking(&b.1));
        for (p, _) in starts.iter().take(SEARCH_KEEP) {
            let q = icp(model, p, f, &scene, &widths[1.min(widths.len())..], cfg);
            let fq = fit_in(model, &q, f, &scene, finest);
            if fq.better_than(&after) {
                (cur, after) = (q, fq);
            }
        }
    }
    let shift = (cur.t - pose.t).norm();
    let within = cfg.max_shift <= 0.0 || shift <= cfg.max_shift * model.diameter;
    let accepted = within && after.better_than(&before);
    Refined {
        pose: if accepted { cur } else { *pose },
        accepted,
        before,
        after,
    }
}

/// What [`refine_estimates`] did.
#[derive(Debug, Clone)]
pub struct RefineReport {
    /// The estimates, refined where that fitted better, in input order; `time` is the
    /// input's per-image time plus the image's refinement time (−1 stays −1).
    pub estimates: Vec<crate::dataset::results::Estimate>,
    /// Estimates whose refined pose was kept.
    pub accepted: usize,
    /// Estimates that kept their pose (the refinement did not fit better).
    pub kept: usize,
    /// Estimates of images not in the split (passed through unchanged).
    pub no_frame: usize,
    /// Mean fitting time per estimate (ms; reading the frame not included).
    pub ms_per_object: f64,
    /// The fit of each kept pose, in input order (`None`: no frame).
    pub fits: Vec<Option<Fit>>,
}

/// Refines every estimate against the depth of its frame (`cond`'s half of `split`),
/// weighting by 1 − attention (`aerosol/attention/*.exr`) when `weight`. Images run in
/// parallel; the result does not depend on the thread count.
pub fn refine_estimates(
    ds: &crate::dataset::Dataset,
    split: &str,
    cond: crate::dataset::Condition,
    weight: bool,
    estimates: &[crate::dataset::results::Estimate],
    cfg: &RefineConfig,
    progress: &dyn crate::progress::Progress,
) -> crate::Result<RefineReport> {
    use crate::error::Error;
    use rayon::prelude::*;
    use std::collections::BTreeMap;
    // the models of the objects estimated
    let info = crate::dataset::bop::read_models_info(&ds.models_info_path())?;
    let mut models: BTreeMap<u32, RefineModel> = BTreeMap::new();
    for e in estimates {
        if models.contains_key(&e.obj_id) {
            continue;
        }
        let Some(mi) = info.get(&e.obj_id) else {
            return Err(Error::invalid(
                ds.models_info_path(),
                format!("\"{}\"", e.obj_id),
                "no entry for an estimated object",
            ));
        };
        let path = ds.mesh_path(e.obj_id);
        let mesh = crate::io::mesh::load_mesh(&path)?;
        let m = RefineModel::new(&mesh, mi.diameter, cfg.samples, u64::from(e.obj_id))
            .map_err(|e| e.in_file(&path))?;
        models.insert(e.obj_id, m);
    }
    // the frames of the split, by (scene, image)
    let frames: BTreeMap<(u32, u32), crate::dataset::FrameRef> = ds
        .frames(split, &[])?
        .into_iter()
        .map(|f| ((f.scene.id, f.im_id), f))
        .collect();
    let mut by_image: BTreeMap<(u32, u32), Vec<usize>> = BTreeMap::new();
    for (i, e) in estimates.iter().enumerate() {
        by_image.entry((e.scene_id, e.im_id)).or_default().push(i);
    }
    progress.start(estimates.len() as u64, "estimates");
    let jobs: Vec<(&(u32, u32), &Vec<usize>)> = by_image.iter().collect();
    type Out = Vec<(
        usize,
        crate::dataset::results::Estimate,
        Option<(bool, Fit)>,
        f64,
    )>;
    let results: Vec<crate::Result<Out>> = jobs
        .par_iter()
        .map(|(key, idx)| {
            let mut out = Vec::with_capacity(idx.len());
            let Some(f) = frames.get(key) else {
                for &i in idx.iter() {
                    out.push((i, estimates[i].clone(), None, 0.0));
                }
                progress.inc(idx.len() as u64);
                return Ok(out);
            };
            let t0 = std::time::Instant::now();
            let depth_path = f.scene.depth_path(cond, f.im_id);
            let depth = crate::io::png::read_depth(&depth_path, f.camera.depth_scale)?;
            let k = f.camera.intrinsics_of(&f.scene.camera_path(), f.im_id)?;
            let reliability = if weight {
                let p = f.scene.attention_path(f.im_id);
                if !p.exists() {
                    return Err(Error::invalid(
                        &p,
                        "attention",
                        "missing: run `ra6d dehaze` first (or refine without weighting)",
                    ));
                }
                let a = crate::io::exr::read_float_map(&p)?;
                if a.size() != depth.size() {
                    return Err(Error::invalid(
                        &p,
                        "size",
                        format!("{} differs from the depth ({})", a.size(), depth.size()),
                    ));
                }
                let rel: Vec<f32> = a.data().iter().map(|v| 1.0 - v.clamp(0.0, 1.0)).collect();
                Some(
                    FloatMap::from_vec(a.size(), rel)
                        .map_err(|e| Error::malformed(&p, "pixels", e))?,
                )
            } else {
                None
            };
            let frame = RefineFrame {
                depth: &depth,
                k: &k,
                reliability: reliability.as_ref(),
            };
            let t_fit = std::time::Instant::now();
            let mut refined = Vec::with_capacity(idx.len());
            for &i in idx.iter() {
                let e = &estimates[i];
                let r = refine(&models[&e.obj_id], &e.pose, &frame, cfg);
                refined.push((i, r));
            }
            let fit_ms = t_fit.elapsed().as_secs_f64() * 1e3;
            // BOP's per-image time: reading the depth (and attention) and fitting
            let secs = t0.elapsed().as_secs_f64();
            for (i, r) in refined {
                let mut e = estimates[i].clone();
                e.pose = r.pose;
                if e.time >= 0.0 {
                    e.time += secs;
                }
                let fit = if r.accepted { r.after } else { r.before };
                out.push((i, e, Some((r.accepted, fit)), fit_ms / idx.len() as f64));
            }
            progress.inc(idx.len() as u64);
            Ok(out)
        })
        .collect();
    progress.finish();
    let mut slots: Vec<Option<crate::dataset::results::Estimate>> = vec![None; estimates.len()];
    let mut fits = vec![None; estimates.len()];
    let (mut accepted, mut kept, mut no_frame, mut ms, mut n_ms) = (0, 0, 0, 0.0, 0usize);
    for r in results {
        for (i, e, acc, t) in r? {
            match acc {
                Some((true, _)) => accepted += 1,
                Some((false, _)) => kept += 1,
                None => no_frame += 1,
            }
            fits[i] = acc.map(|a| a.1);
            if acc.is_some() {
                ms += t;
                n_ms += 1;
            }
            slots[i] = Some(e);
        }
    }
    Ok(RefineReport {
        estimates: slots.into_iter().flatten().collect(),
        accepted,
        kept,
        no_frame,
        ms_per_object: if n_ms == 0 { 0.0 } else { ms / n_ms as f64 },
        fits,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::{Image, ImageSize};
    use crate::metrics::ModelPoints as ModelPointsOf;

    /// A box rendered into a depth map, its ground-truth pose, and the refinement's model
    /// of it.
    struct Fixture {
        mesh: Mesh,
        gt: Pose,
        depth: DepthMap,
        k: Intrinsics,
        model: RefineModel,
    }

    impl Fixture {
        /// A 60 mm cube, its model `samples` surface points.
        fn cube(samples: usize) -> Self {
            Self::new([60.0, 60.0, 60.0], samples)
        }

        /// A box of `size` mm at 600 mm, rotated so that three faces show, on a plane at
        /// 700 mm; its model `samples` surface points.
        fn new(size: [f64; 3], samples: usize) -> Self {
            let mesh = crate::synth::meshes::box_mesh(size, [200, 200, 200]);
            let gt = Pose::new(
                *Rotation3::from_euler_angles(0.5, 0.6, 0.2).matrix(),
                Vector3::new(10.0, -5.0, 600.0),
            );
            let size = ImageSize::new(160, 120);
            let k = Intrinsics::new(200.0, 200.0, 80.0, 60.0);
            let inst = crate::synth::render::Instance {
                mesh: &mesh,
                materials: &[],
                default_material: crate::synth::meshes::MaterialKind::Matte,
                pose: gt,
                id: 1,
            };
            let g = crate::synth::render::rasterize(&[inst], &k, size);
            let raw: Vec<u16> = g
                .depth
                .iter()
                .map(|z| if *z > 0.0 { z.round() as u16 } else { 700 })
                .collect();
            let depth = DepthMap::new(Image::from_vec(size, raw).unwrap(), 1.0);
            let model = RefineModel::new(&mesh, mesh.diameter(), samples, 1).unwrap();
            Self {
                mesh,
                gt,
                depth,
                k,
                model,
            }
        }

        /// The depth map as a frame without reliability.
        fn frame(&self) -> RefineFrame<'_> {
            RefineFrame {
                depth: &self.depth,
                k: &self.k,
                reliability: None,
            }
        }
    }

    #[test]
    fn recovers_an_offset_pose_and_keeps_a_right_one() {
        let x = Fixture::cube(1500);
        let (mesh, gt, model, f) = (&x.mesh, x.gt, &x.model, x.frame());
        let off = Pose::new(
            *Rotation3::from_euler_angles(0.08, -0.05, 0.06).matrix() * gt.r,
            gt.t + Vector3::new(6.0, -4.0, 8.0),
        );
        let r = refine(model, &off, &f, &RefineConfig::default());
        assert!(r.accepted);
        // depth is rounded to 1 mm: the pose comes back to well under that
        let err = crate::metrics::add(&r.pose, &gt, &mesh.vertices);
        let err0 = crate::metrics::add(&off, &gt, &mesh.vertices);
        assert!(err < 1.0, "ADD {err0:.2} mm → {err:.3} mm");
        assert!(r.after.inliers > r.before.inliers);
        // the right pose stays right (refined or kept)
        let r = refine(model, &gt, &f, &RefineConfig::default());
        let err = crate::metrics::add(&r.pose, &gt, &mesh.vertices);
        assert!(err < 1.0, "ADD from the GT pose: {err:.3} mm");
    }

    #[test]
    fn a_refinement_that_moves_past_the_trust_region_keeps_the_estimate() {
        let x = Fixture::cube(1500);
        let (gt, model, f) = (x.gt, &x.model, x.frame());
        // 10.8 mm off: the refinement must move the centre about that far back
        let shift = Vector3::new(6.0, -4.0, 8.0);
        let off = Pose::new(gt.r, gt.t + shift);
        let free = refine(
            model,
            &off,
            &f,
            &RefineConfig {
                max_shift: 0.0,
                ..RefineConfig::default()
            },
        );
        assert!(free.accepted);
        assert!((free.pose.t - gt.t).norm() < 1.0);
        // a region of half that radius: the fit is better, but the move too far
        let tight = refine(
            model,
            &off,
            &f,
            &RefineConfig {
                max_shift: 0.5 * shift.norm() / model.diameter,
                ..RefineConfig::default()
            },
        );
        assert!(!tight.accepted);
        assert_eq!(tight.pose, off);
        assert!(tight.after.better_than(&tight.before));
        // the default region (0.2 d) holds this move
        assert!(0.2 * model.diameter > shift.norm());
        assert!(refine(model, &off, &f, &RefineConfig::default()).accepted);
    }

    #[test]
    fn reliability_zero_everywhere_changes_nothing() {
        let x = Fixture::cube(800);
        let zero = FloatMap::new(x.depth.size());
        let f = RefineFrame {
            reliability: Some(&zero),
            ..x.frame()
        };
        let (gt, model) = (x.gt, &x.model);
        let off = Pose::new(gt.r, gt.t + Vector3::new(5.0, 0.0, 0.0));
        let r = refine(model, &off, &f, &RefineConfig::default());
        assert_eq!(r.pose, off);
        assert!(!r.accepted);
    }

    #[test]
    fn surface_samples_lie_on_the_mesh_with_outward_normals() {
        let mesh = crate::synth::meshes::box_mesh([40.0, 20.0, 10.0], [1, 2, 3]);
        let m = RefineModel::new(&mesh, mesh.diameter(), 500, 3).unwrap();
        assert_eq!(m.points.len(), 500);
        let c = mesh.aabb().unwrap().center();
        for (p, n) in m.points.iter().zip(&m.normals) {
            let d = p - c;
            // on a face of the box: one coordinate at its half-extent
            let on = (d.x.abs() - 20.0).abs() < 1e-9
                || (d.y.abs() - 10.0).abs() < 1e-9
                || (d.z.abs() - 5.0).abs() < 1e-9;
            assert!(on, "{p}");
            assert!((n.norm() - 1.0).abs() < 1e-12 && n.dot(&d) > 0.0);
        }
    }

    #[test]
    fn the_subgroups_are_groups_of_12_24_and_60_rotations() {
        for n in [12, 24, 60] {
            let g = subgroup(n);
            assert_eq!(g.len(), n);
            assert_eq!(g[0], Matrix3::identity());
            let find = |m: &Matrix3<f64>| g.iter().position(|x| (x - m).abs().max() < 1e-9);
            for a in &g {
                assert!((a.transpose() * a - Matrix3::identity()).abs().max() < 1e-12);
                assert!((a.determinant() - 1.0).abs() < 1e-12);
                for b in &g {
                    assert!(find(&(a * b)).is_some(), "{n}: not closed");
                }
            }
        }
        assert_eq!(subgroup(0).len(), 1);
        // the icosahedral group leaves no rotation further than about 44.5° from one of its own (the deep holes of the 600-cell: 44.3° in 400,000 draws with numpy)
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let g = subgroup(60);
        let mut worst = 0f64;
        for _ in 0..2000 {
            let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
            ));
            let r = q.to_rotation_matrix();
            let best = g
                .iter()
                .map(|m| {
                    let c = ((r.matrix().transpose() * m).trace() - 1.0) / 2.0;
                    c.clamp(-1.0, 1.0).acos().to_degrees()
                })
                .fold(f64::INFINITY, f64::min);
            worst = worst.max(best);
        }
        assert!(worst < 44.6 && worst > 40.0, "{worst}");
    }

    #[test]
    fn a_pose_in_front_of_what_the_camera_sees_pays_for_each_sample_seen_through() {
        let x = Fixture::cube(1500);
        let (gt, model, f) = (x.gt, &x.model, x.frame());
        let c = 5.0;
        let at = |p: &Pose| {
            let scene = SceneCloud::around(model, p, &f).unwrap();
            fit_in(model, p, &f, &scene, c)
        };
        let right = at(&gt);
        assert!(right.observed > 100 && right.violations == 0, "{right:?}");
        assert_eq!(right.score(), right.inliers as i64);
        // 80 mm to the side: the cube floats 100 mm in front of the plane the camera sees
        let aside = Pose::new(gt.r, gt.t + Vector3::new(80.0, 0.0, 0.0));
        let off = at(&aside);
        assert!(off.observed > 100, "{off:?}");
        assert_eq!(off.inliers, 0);
        assert_eq!(off.violations, off.observed);
        assert_eq!(off.score(), -FREE_SPACE_WEIGHT * off.observed as i64);
        assert!(right.better_than(&off) && !off.better_than(&right));
    }

    #[test]
    fn the_global_search_recovers_a_rotation_far_from_the_estimate() {
        // a 70 × 40 × 20 mm box: only its 180° turns about its axes look the same
        let x = Fixture::new([70.0, 40.0, 20.0], 1500);
        let (mesh, gt, model, f) = (&x.mesh, x.gt, &x.model, x.frame());
        let pts = ModelPointsOf::new(mesh.vertices.clone());
        // 110° off about a tilted axis, the centre 5 mm off
        let axis = nalgebra::Unit::new_normalize(Vector3::new(0.3, 1.0, -0.4));
        let off = Pose::new(
            *Rotation3::from_axis_angle(&axis, 110f64.to_radians()).matrix() * gt.r,
            gt.t + Vector3::new(5.0, 3.0, -4.0),
        );
        let local = refine(model, &off, &f, &RefineConfig::default());
        let global = refine(
            model,
            &off,
            &f,
            &RefineConfig {
                hypotheses: 60,
                ..RefineConfig::default()
            },
        );
        let (el, eg) = (pts.adds(&local.pose, &gt), pts.adds(&global.pose, &gt));
        assert!(
            el > 5.0,
            "the local refinement alone recovers it ({el:.2} mm)"
        );
        assert!(
            eg < 1.0,
            "ADD-S after the global search {eg:.3} mm (local {el:.2})"
        );
        assert!(global.accepted && global.after.better_than(&local.after));
    }
}
