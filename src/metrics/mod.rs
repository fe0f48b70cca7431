//! Pose errors and scores: ADD, ADD-S, accuracy at k·diameter, the AUC of accuracy
//! against threshold (YCB/FFB6D style), and BOP's VSD, MSSD, MSPD and average recall
//! ([`bop`], [`vsd`]).
//!
//! ADD-S needs, for every GT-posed model point, the nearest estimate-posed point.
//! bop_toolkit builds a KD-tree over the estimate-posed points for every estimate; here
//! one tree over the model points in the model frame serves every estimate, because
//! ‖R_g x + t_g − (R_e y + t_e)‖ = ‖R_eᵀ(R_g x + t_g − t_e) − y‖: the GT-posed points are
//! mapped into the estimate's model frame and queried
//! ([`crate::geometry::nearest::NearestIndex`]: a grid for near-surface queries in front of
//! a kiddo KD-tree, exact either way).

pub mod bop;
pub mod eval;
pub mod image;
pub mod vsd;

use crate::geometry::nearest::NearestIndex;
use crate::geometry::Pose;
use nalgebra::Point3;

/// Upper end of the AUC threshold range, mm (10 cm, as FFB6D and the YCB toolbox).
pub const AUC_MAX_MM: f64 = 100.0;

/// The error metric of an object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Metric {
    /// Mean distance between corresponding posed points (asymmetric objects).
    Add,
    /// Mean distance from each GT-posed point to the nearest estimate-posed point
    /// (symmetric objects; BOP's `adi`).
    Adds,
}

impl Metric {
    /// `add` or `adds`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Metric::Add => "add",
            Metric::Adds => "adds",
        }
    }
}

/// Model points with a nearest-neighbour index over them (model frame), ready to score
/// many poses.
pub struct ModelPoints {
    points: Vec<Point3<f64>>,
    index: NearestIndex,
}

impl std::fmt::Debug for ModelPoints {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ModelPoints")
            .field("points", &self.points.len())
            .finish()
    }
}

impl ModelPoints {
    /// Builds the index over `points` (model frame, mm).
    pub fn new(points: Vec<Point3<f64>>) -> Self {
        let index = NearestIndex::new(&points);
        ModelPoints { points, index }
    }

    /// The points.
    pub fn points(&self) -> &[Point3<f64>] {
        &self.points
    }

    /// ADD: mean over model points x of ‖(R_e x + t_e) − (R_g x + t_g)‖, in the unit of
    /// the points (mm).
    pub fn add(&self, est: &Pose, gt: &Pose) -> f64 {
        if self.points.is_empty() {
            return 0.0;
        }
        // (R_e − R_g) x + (t_e − t_g), one matrix-vector product per point.
        let dr = est.r - gt.r;
        let dt = est.t - gt.t;
        let sum: f64 = self
            .points
            .iter()
            .map(|p| (dr * p.coords + dt).norm())
            .sum();
        sum / self.points.len() as f64
    }

    /// ADD-S: mean over GT-posed points of the distance to the nearest estimate-posed
    /// point (mm).
    pub fn adds(&self, est: &Pose, gt: &Pose) -> f64 {
        if self.points.is_empty() {
            return 0.0;
        }
        // q = R_eᵀ (R_g x + t_g − t_e) = (R_eᵀ R_g) x + R_eᵀ (t_g − t_e)
        let r = est.r.transpose() * gt.r;
        let t = est.r.transpose() * (gt.t - est.t);
        let sum: f64 = self
            .points
            .iter()
            .map(|p| {
                let q = r * p.coords + t;
                self.index.nearest_distance_squared(&[q.x, q.y, q.z]).sqrt()
            })
            .sum();
        sum / self.points.len() as f64
    }

    /// The error of `metric`.
    pub fn error(&self, metric: Metric, est: &Pose, gt: &Pose) -> f64 {
        match metric {
            Metric::Add => self.add(est, gt),
            Metric::Adds => self.adds(est, gt),
        }
    }
}

/// ADD with bop_toolkit's signature (mm): mean distance between `points` posed by `est`
/// and by `gt`.
pub fn add(est: &Pose, gt: &Pose, points: &[Point3<f64>]) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let s: f64 = points
        .iter()
        .map(|p| (est.transform(p) - gt.transform(p)).norm())
        .sum();
    s / points.len() as f64
}

/// Area under the accuracy–threshold curve over 0–[`AUC_MAX_MM`], in [0, 1], exactly as
/// the YCB-Video toolbox's `VOCap` used by PoseCNN, PVN3D and FFB6D: errors above the
/// range (and missing estimates, `None`) count as never correct; the sorted errors are
/// the recall axis and the cumulative fraction the precision axis.
pub fn auc(errors_mm: &[Option<f64>], max_mm: f64) -> f64 {
    let n = errors_mm.len();
    if n == 0 {
        return 0.0;
    }
    let mut d: Vec<f64> = errors_mm
        .iter()
        .filter_map(|e| *e)
        .filter(|e| *e <= max_mm)
        .collect();
    d.sort_by(f64::total_cmp);
    if d.is_empty() {
        return 0.0;
    }
    // mrec = [0, d_1..d_m, max], mpre = [0, 1/n..m/n, m/n]
    let m = d.len();
    let mut mrec = Vec::with_capacity(m + 2);
    let mut mpre = Vec::with_capacity(m + 2);
    mrec.push(0.0);
    mpre.push(0.0);
    for (i, &e) in d.iter().enumerate() {
        mrec.push(e);
        mpre.push((i + 1) as f64 / n as f64);
    }
    mrec.push(max_mm);
    mpre.push(m as f64 / n as f64);
    let mut area = 0.0;
    for i in 1..mrec.len() {
        if mrec[i] != mrec[i - 1] {
            area += (mrec[i] - mrec[i - 1]) * mpre[i];
        }
    }
    area / max_mm
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{Matrix3, Rotation3, Vector3};

    /// The 8 corners of a 20 × 40 × 60 mm box (also the BOP metrics' tests').
    pub(crate) fn cube() -> Vec<Point3<f64>> {
        (0..8)
            .map(|i| {
                Point3::new(
                    if i & 1 == 0 { -10.0 } else { 10.0 },
                    if i & 2 == 0 { -20.0 } else { 20.0 },
                    if i & 4 == 0 { -30.0 } else { 30.0 },
                )
            })
            .collect()
    }

    #[test]
    fn add_of_a_translation_is_its_length() {
        let mp = ModelPoints::new(cube());
        let gt = Pose::identity();
        let est = Pose::new(Matrix3::identity(), Vector3::new(3.0, 4.0, 0.0));
        assert_relative_eq!(mp.add(&est, &gt), 5.0, epsilon = 1e-12);
        assert_relative_eq!(add(&est, &gt, mp.points()), 5.0, epsilon = 1e-12);
        assert_eq!(mp.add(&gt, &gt), 0.0);
        assert_eq!(mp.adds(&gt, &gt), 0.0);
    }

    #[test]
    fn add_of_a_half_turn_by_hand() {
        // 180° about z maps (x, y, z) to (−x, −y, z): distance 2·sqrt(x² + y²) per vertex.
        let mp = ModelPoints::new(cube());
        let rz = *Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI).matrix();
        let est = Pose::new(rz, Vector3::zeros());
        let expected = 2.0 * (10.0f64 * 10.0 + 20.0 * 20.0).sqrt();
        assert_relative_eq!(mp.add(&est, &Pose::identity()), expected, epsilon = 1e-9);
        // the box is symmetric under that turn: ADD-S is 0
        assert_relative_eq!(mp.adds(&est, &Pose::identity()), 0.0, epsilon = 1e-9);
    }

    fn pose_from(ax: (f64, f64, f64), angle: f64, t: (f64, f64, f64)) -> Pose {
        let axis = nalgebra::Unit::new_normalize(Vector3::new(ax.0, ax.1, ax.2 + 1e-6));
        Pose::new(
            *Rotation3::from_axis_angle(&axis, angle).matrix(),
            Vector3::new(t.0, t.1, t.2),
        )
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
        #[test]
        fn add_invariants(
            a in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64), ang_a in -3.1..3.1f64,
            ta in (-50.0..50.0f64, -50.0..50.0f64, 300.0..900.0f64),
            b in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64), ang_b in -3.1..3.1f64,
            tb in (-50.0..50.0f64, -50.0..50.0f64, 300.0..900.0f64),
        ) {
            let pts: Vec<Point3<f64>> = (0..200)
                .map(|i| {
                    let f = i as f64;
                    Point3::new(30.0 * (0.37 * f).sin(), 20.0 * (0.11 * f).cos(), 0.2 * f - 20.0)
                })
                .collect();
            let mp = ModelPoints::new(pts);
            let gt = pose_from(a, ang_a, ta);
            let est = pose_from(b, ang_b, tb);
            // ADD(p, p) = 0 and ADD-S(p, p) = 0
            proptest::prop_assert!(mp.add(&gt, &gt).abs() < 1e-9);
            proptest::prop_assert!(mp.adds(&gt, &gt).abs() < 1e-9);
            // ADD-S ≤ ADD (the corresponding point is one candidate of the nearest search)
            proptest::prop_assert!(mp.adds(&est, &gt) <= mp.add(&est, &gt) + 1e-9);
            // the single-tree trick equals bop_toolkit's per-estimate computation
            let posed_est: Vec<Point3<f64>> = mp.points().iter().map(|p| est.transform(p)).collect();
            let direct: f64 = mp
                .points()
                .iter()
                .map(|p| {
                    let g = gt.transform(p);
                    posed_est.iter().map(|e| (e - g).norm()).fold(f64::INFINITY, f64::min)
                })
                .sum::<f64>()
                / mp.points().len() as f64;
            proptest::prop_assert!((mp.adds(&est, &gt) - direct).abs() < 1e-9);
            proptest::prop_assert!((mp.add(&est, &gt) - add(&est, &gt, mp.points())).abs() < 1e-9);
        }
    }

    #[test]
    fn adds_is_invariant_under_a_symmetry_of_the_mesh() {
        // the box is symmetric under a half turn S about z: est ∘ S poses the same surface
        let mp = ModelPoints::new(cube());
        let s = Pose::new(
            *Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI).matrix(),
            Vector3::zeros(),
        );
        let gt = pose_from((0.2, 0.5, 0.1), 0.7, (10.0, -4.0, 600.0));
        let est = pose_from((0.3, 0.4, 0.2), 0.75, (12.0, -1.0, 604.0));
        let a = mp.adds(&est, &gt);
        let b = mp.adds(&est.compose(&s), &gt);
        assert_relative_eq!(a, b, epsilon = 1e-9);
        // while ADD sees the turn
        assert!(mp.add(&est.compose(&s), &gt) > mp.add(&est, &gt) + 10.0);
    }

    #[test]
    fn adds_by_hand_on_two_points() {
        // points a = (0,0,0), b = (10,0,0); estimate shifted by (4,0,0):
        // posed est = {4, 14}; GT {0, 10}: nearest distances 4 and 4 → 4.
        let mp = ModelPoints::new(vec![Point3::origin(), Point3::new(10.0, 0.0, 0.0)]);
        let est = Pose::new(Matrix3::identity(), Vector3::new(4.0, 0.0, 0.0));
        assert_relative_eq!(mp.adds(&est, &Pose::identity()), 4.0, epsilon = 1e-12);
        // shifted by 7: est = {7, 17}; GT 0 → 7, GT 10 → 3 → mean 5 (ADD is 7)
        let est = Pose::new(Matrix3::identity(), Vector3::new(7.0, 0.0, 0.0));
        assert_relative_eq!(mp.adds(&est, &Pose::identity()), 5.0, epsilon = 1e-12);
        assert_relative_eq!(mp.add(&est, &Pose::identity()), 7.0, epsilon = 1e-12);
    }

    #[test]
    fn auc_matches_ffb6d_vocap_golden_values() {
        // tests/data/make_vocap_golden.py: FFB6D's cal_auc, whose accuracy axis is
        // float32, hence the tolerance of 1e-5 percent points.
        let golden: serde_json::Value =
            serde_json::from_str(include_str!("../../tests/data/vocap_golden.json")).unwrap();
        for case in golden["cases"].as_array().unwrap() {
            let errors: Vec<Option<f64>> = case["errors_mm"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64())
                .collect();
            let want = case["auc_percent"].as_f64().unwrap();
            assert_relative_eq!(auc(&errors, AUC_MAX_MM) * 100.0, want, epsilon = 1e-5);
        }
    }

    #[test]
    fn auc_by_hand() {
        // n = 4, errors 10, 20, none, 150 (> max): curve 0 until 10, 1/4 until 20, then 2/4.
        // VOCap: (10−0)·1/4 + (20−10)·2/4 + (100−20)·2/4 = 2.5 + 5 + 40 = 47.5 → 0.475
        let e = [Some(10.0), Some(20.0), None, Some(150.0)];
        assert_relative_eq!(auc(&e, 100.0), 0.475, epsilon = 1e-12);
        assert_eq!(auc(&[], 100.0), 0.0);
        assert_eq!(auc(&[None], 100.0), 0.0);
        assert_relative_eq!(auc(&[Some(0.0)], 100.0), 1.0, epsilon = 1e-12);
    }
}
