//! Inference-time keypoint voting and the least-squares pose fit (FFB6D §3.4).
//!
//! At inference the pose network predicts, for every sampled scene point and every
//! model keypoint, an offset from the point to the keypoint; point + offset is one
//! *vote* for where that keypoint lies in the camera frame. The votes of one keypoint
//! are clustered with [`mean_shift`] (Gaussian kernel, FFB6D's `MeanShiftTorch`
//! semantics) and the densest mode is taken as the keypoint's position. The pose is
//! then the rigid transform that best maps the model keypoints onto these positions,
//! found in closed form by [`kabsch`] (Arun et al. 1987 / Kabsch 1976, SVD based,
//! reflection-corrected). [`fit_pose`] chains both steps.
//!
//! All arithmetic is `f64`. The functions are unit-agnostic: the default bandwidth of
//! [`MeanShiftConfig`] is 0.04, i.e. 4 cm when the votes are in metres (FFB6D's
//! setting); scale it (e.g. 40.0) when the votes are in millimetres.

pub use crate::geometry::kabsch::{kabsch, ransac_kabsch, robust_kabsch};
use nalgebra::{Matrix3, Vector3};

/// Largest number of seeds [`mean_shift`] moves. With more input points than this, an
/// evenly strided, deterministic subset of the points is used as seeds (all points are
/// still the data the kernel averages). 64 since session 7 (300 before): on 120 frames at
/// GT centres the poses moved by at most 0.003 mm and every accuracy figure stayed the
/// same to the digit, while voting took 19 instead of 48 ms a frame.
pub const MAX_SEEDS: usize = 64;

/// Parameters of the Gaussian-kernel mean shift in [`mean_shift`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanShiftConfig {
    /// Kernel bandwidth `bw` (same unit as the points): the kernel weight of a point at
    /// distance `d` is `exp(-d² / (2·bw²))`, and a point is an inlier of a mode when it
    /// lies strictly closer than `bw`. Default 0.04 (4 cm for votes in metres).
    pub bandwidth: f64,
    /// Maximum number of mean-shift iterations. Default 300.
    pub max_iter: usize,
    /// Convergence tolerance on a seed's shift per iteration (same unit as the points).
    /// Default `bandwidth · 1e-3`.
    pub tol: f64,
}

impl Default for MeanShiftConfig {
    fn default() -> Self {
        let bandwidth = 0.04;
        Self {
            bandwidth,
            max_iter: 300,
            tol: bandwidth * 1e-3,
        }
    }
}

/// The densest mode found by [`mean_shift`].
#[derive(Debug, Clone, PartialEq)]
pub struct MeanShiftResult {
    /// Position of the mode: the converged seed with the most input points within
    /// the bandwidth.
    pub centre: Vector3<f64>,
    /// Indices (into the input slice, ascending) of the input points strictly within
    /// the bandwidth of [`MeanShiftResult::centre`].
    pub inliers: Vec<usize>,
}

/// Indices of the seeds for `n` points: all of them when `n ≤ MAX_SEEDS`, otherwise
/// `MAX_SEEDS` evenly strided indices `⌊i·n / MAX_SEEDS⌋`.
fn seed_indices(n: usize) -> Vec<usize> {
    if n <= MAX_SEEDS {
        (0..n).collect()
    } else {
        (0..MAX_SEEDS).map(|i| i * n / MAX_SEEDS).collect()
    }
}

/// Number of points strictly closer than `bw` to `c`.
fn count_within(points: &[Vector3<f64>], c: &Vector3<f64>, bw2: f64) -> usize {
    points
        .iter()
        .filter(|p| (*p - c).norm_squared() < bw2)
        .count()
}

/// Gaussian-kernel mean shift returning the densest mode of `points` (FFB6D's
/// `MeanShiftTorch` semantics).
///
/// Every seed is moved simultaneously; in each iteration a seed moves to the
/// kernel-weighted mean of **all** input points, with weight `exp(-d²/(2·bw²))`.
/// Iteration stops when the largest shift of any still-moving seed is below
/// `cfg.tol`, or after `cfg.max_iter` iterations. The mode is the converged seed with
/// the most input points strictly within `bw` of it (ties go to the earlier seed); its
/// position is the centre, and the inliers are the input points strictly within `bw`
/// of the centre.
///
/// Two deviations from the reference, for speed on a CPU (up to ~1000 votes per
/// keypoint per frame):
/// * with more than [`MAX_SEEDS`] points, only a deterministic subset of
///   [`MAX_SEEDS`] evenly strided points (indices `⌊i·n/MAX_SEEDS⌋`) are used as
///   seeds, while all points remain the data the kernel averages;
/// * a seed whose shift fell below `cfg.tol` is considered converged and stops moving
///   (its updates are skipped in later iterations).
///
/// Returns `None` for empty input, any non-finite coordinate, or a bandwidth that is
/// not finite and positive. A seed whose kernel weights all underflow to zero stays
/// where it is.
pub fn mean_shift(points: &[Vector3<f64>], cfg: &MeanShiftConfig) -> Option<MeanShiftResult> {
    if points.is_empty()
        || !(cfg.bandwidth.is_finite() && cfg.bandwidth > 0.0)
        || points.iter().any(|p| !p.iter().all(|v| v.is_finite()))
    {
        return None;
    }
    let bw2 = cfg.bandwidth * cfg.bandwidth;
    let inv_two_bw2 = 1.0 / (2.0 * bw2);
    if !inv_two_bw2.is_finite() {
        // Bandwidth so small that bw² underflows.
        return None;
    }
    let tol2 = cfg.tol * cfg.tol;

    let mut seeds: Vec<Vector3<f64>> = seed_indices(points.len())
        .into_iter()
        .map(|i| points[i])
        .collect();
    let mut active: Vec<usize> = (0..seeds.len()).collect();

    for _ in 0..cfg.max_iter {
        if active.is_empty() {
            break;
        }
        // Every active seed is updated from the positions of the previous iteration
        // (seeds never enter the kernel sum, so in-place updates are simultaneous).
        active.retain(|&s| {
            let x = seeds[s];
            let mut acc = Vector3::zeros();
            let mut wsum = 0.0;
            for p in points {
                let w = (-(p - x).norm_squared() * inv_two_bw2).exp();
                acc += p * w;
                wsum += w;
            }
            // Weights are finite and non-negative, so `wsum` is never NaN.
            if wsum <= 0.0 {
                return false;
            }
            let next = acc / wsum;
            let shift2 = (next - x).norm_squared();
            seeds[s] = next;
            // Keep moving while the shift is at least `tol` (a NaN shift stops).
            shift2 >= tol2
        });
    }

    let mut best = 0usize;
    let mut best_count = 0usize;
    for (s, seed) in seeds.iter().enumerate() {
        let c = count_within(points, seed, bw2);
        if c > best_count {
            best = s;
            best_count = c;
        }
    }
    let centre = seeds[best];
    let inliers = points
        .iter()
        .enumerate()
        .filter(|(_, p)| (*p - centre).norm_squared() < bw2)
        .map(|(i, _)| i)
        .collect();
    Some(MeanShiftResult { centre, inliers })
}

/// Pose from keypoint votes: [`mean_shift`] on each keypoint's votes, then [`kabsch`]
/// from the model keypoints to the resulting centres.
///
/// `votes[k]` holds the candidate camera-frame positions of `model_kps[k]`. Returns
/// `(R, t)` with `centre_k ≈ R·model_kps[k] + t`, or `None` when the counts differ,
/// any keypoint's mean shift returns `None` (e.g. no votes), or the fit fails (e.g.
/// fewer than 3 keypoints).
pub fn fit_pose(
    model_kps: &[Vector3<f64>],
    votes: &[Vec<Vector3<f64>>],
    cfg: &MeanShiftConfig,
) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    if model_kps.len() != votes.len() {
        return None;
    }
    let centres = votes
        .iter()
        .map(|v| mean_shift(v, cfg).map(|r| r.centre))
        .collect::<Option<Vec<_>>>()?;
    kabsch(model_kps, &centres)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Quaternion, UnitQuaternion};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_rotation(rng: &mut ChaCha8Rng) -> Matrix3<f64> {
        loop {
            let q = Quaternion::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            let n = q.norm();
            if n > 0.1 && n <= 1.0 {
                return UnitQuaternion::from_quaternion(q)
                    .to_rotation_matrix()
                    .into_inner();
            }
        }
    }

    fn uniform_vec(rng: &mut ChaCha8Rng, half: f64) -> Vector3<f64> {
        Vector3::new(
            rng.random_range(-half..half),
            rng.random_range(-half..half),
            rng.random_range(-half..half),
        )
    }

    /// Standard normal by Box–Muller.
    fn normal(rng: &mut ChaCha8Rng) -> f64 {
        let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
        let u2: f64 = rng.random();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    fn gaussian_cluster(
        rng: &mut ChaCha8Rng,
        centre: Vector3<f64>,
        sigma: f64,
        n: usize,
    ) -> Vec<Vector3<f64>> {
        (0..n)
            .map(|_| centre + Vector3::new(normal(rng), normal(rng), normal(rng)) * sigma)
            .collect()
    }

    fn assert_proper_rotation(r: &Matrix3<f64>, tol: f64) {
        assert!(
            (r.determinant() - 1.0).abs() < tol,
            "det = {}",
            r.determinant()
        );
        let e = (r.transpose() * r - Matrix3::identity()).abs().max();
        assert!(e < tol, "|RᵀR − I|max = {e}");
    }

    #[test]
    fn default_config() {
        let c = MeanShiftConfig::default();
        assert_eq!(c.bandwidth, 0.04);
        assert_eq!(c.max_iter, 300);
        assert!((c.tol - 4e-5).abs() < 1e-18);
    }

    #[test]
    fn kabsch_recovers_random_poses_exactly() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..20 {
            let r_true = random_rotation(&mut rng);
            let t_true = uniform_vec(&mut rng, 1.0);
            let a: Vec<_> = (0..9).map(|_| uniform_vec(&mut rng, 0.2)).collect();
            let b: Vec<_> = a.iter().map(|p| r_true * p + t_true).collect();
            let (r, t) = kabsch(&a, &b).expect("fit");
            let er = (r - r_true).abs().max();
            let et = (t - t_true).abs().max();
            assert!(er < 1e-9, "rotation error {er}");
            assert!(et < 1e-9, "translation error {et}");
            assert_proper_rotation(&r, 1e-9);
        }
    }

    #[test]
    fn kabsch_mirrored_points_give_proper_rotation() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mirror = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
        for _ in 0..10 {
            let rot = random_rotation(&mut rng);
            let t_true = uniform_vec(&mut rng, 0.5);
            let a: Vec<_> = (0..12).map(|_| uniform_vec(&mut rng, 0.2)).collect();
            let b: Vec<_> = a
                .iter()
                .map(|p| rot * mirror * p + t_true + uniform_vec(&mut rng, 1e-3))
                .collect();

            // Check this really is the reflection case: the unconstrained V·Uᵀ has
            // det −1.
            let ca = a.iter().sum::<Vector3<f64>>() / a.len() as f64;
            let cb = b.iter().sum::<Vector3<f64>>() / b.len() as f64;
            let h = a.iter().zip(&b).fold(Matrix3::zeros(), |h, (pa, pb)| {
                h + (pa - ca) * (pb - cb).transpose()
            });
            let svd = h.svd(true, true);
            let r0 = svd.v_t.unwrap().transpose() * svd.u.unwrap().transpose();
            assert!((r0.determinant() + 1.0).abs() < 1e-9);

            let (r, t) = kabsch(&a, &b).expect("fit");
            assert_proper_rotation(&r, 1e-9);
            let et = (t - (cb - r * ca)).abs().max();
            assert!(et < 1e-12, "t inconsistent: {et}");
            // R must be the constrained optimum, not just any proper rotation: the
            // residual may not drop under small rotations about any axis (flipping
            // the wrong singular vector would give a saddle point instead).
            let residual = |r: &Matrix3<f64>| -> f64 {
                a.iter()
                    .zip(&b)
                    .map(|(pa, pb)| ((pb - cb) - r * (pa - ca)).norm_squared())
                    .sum()
            };
            let base = residual(&r);
            for axis in 0..3 {
                for sign in [-1.0, 1.0] {
                    let mut w = Vector3::zeros();
                    w[axis] = sign * 1e-2;
                    let dr = nalgebra::Rotation3::new(w).into_inner();
                    assert!(residual(&(dr * r)) >= base - 1e-12, "not a minimum");
                }
            }
        }
    }

    #[test]
    fn kabsch_coplanar_points_recover_rotation() {
        // Coplanar points: H has rank 2, so the SVD's third singular vector is
        // arbitrary in sign and V·Uᵀ may come out as a reflection; the correction must
        // still yield the true rotation.
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        for _ in 0..20 {
            let r_true = random_rotation(&mut rng);
            let t_true = uniform_vec(&mut rng, 1.0);
            let a: Vec<_> = (0..8)
                .map(|_| {
                    Vector3::new(
                        rng.random_range(-0.2..0.2),
                        rng.random_range(-0.2..0.2),
                        0.0,
                    )
                })
                .collect();
            let b: Vec<_> = a.iter().map(|p| r_true * p + t_true).collect();
            let (r, t) = kabsch(&a, &b).expect("fit");
            assert_proper_rotation(&r, 1e-9);
            let er = (r - r_true).abs().max();
            let et = (t - t_true).abs().max();
            assert!(er < 1e-9, "rotation error {er}");
            assert!(et < 1e-9, "translation error {et}");
        }
    }

    #[test]
    fn kabsch_rejects_bad_input() {
        let p = |x: f64| Vector3::new(x, 2.0 * x, -x);
        assert!(kabsch(&[], &[]).is_none());
        assert!(kabsch(&[p(1.0), p(2.0)], &[p(1.0), p(2.0)]).is_none());
        assert!(kabsch(&[p(1.0), p(2.0), p(3.0)], &[p(1.0), p(2.0)]).is_none());
        let a = [Vector3::x(), Vector3::y(), Vector3::z()];
        let bad = [Vector3::x(), Vector3::new(f64::NAN, 0.0, 0.0), Vector3::z()];
        assert!(kabsch(&a, &bad).is_none());
        assert!(kabsch(&a, &a).is_some());
    }

    #[test]
    fn mean_shift_picks_larger_cluster() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let ca = Vector3::new(0.0, 0.0, 0.0);
        let cb = Vector3::new(0.3, 0.0, 0.0);
        let cfg = MeanShiftConfig::default();

        // 60 around ca, then 30 around cb.
        let mut pts = gaussian_cluster(&mut rng, ca, 0.005, 60);
        pts.extend(gaussian_cluster(&mut rng, cb, 0.005, 30));
        let res = mean_shift(&pts, &cfg).expect("mode");
        assert!((res.centre - ca).norm() < 2e-3, "centre {:?}", res.centre);
        assert_eq!(res.inliers, (0..60).collect::<Vec<_>>());

        // Swapped sizes: 30 around ca, then 60 around cb.
        let mut pts = gaussian_cluster(&mut rng, ca, 0.005, 30);
        pts.extend(gaussian_cluster(&mut rng, cb, 0.005, 60));
        let res = mean_shift(&pts, &cfg).expect("mode");
        assert!((res.centre - cb).norm() < 2e-3, "centre {:?}", res.centre);
        assert_eq!(res.inliers, (30..90).collect::<Vec<_>>());
    }

    #[test]
    fn mean_shift_many_points_finds_mode() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let c = Vector3::new(0.1, -0.2, 0.7);
        // 400 noise points spread over a 1 m cube, interleaved with a 600-point cluster.
        let cluster = gaussian_cluster(&mut rng, c, 0.005, 600);
        let mut pts = Vec::new();
        for (i, p) in cluster.into_iter().enumerate() {
            pts.push(p);
            if i % 3 != 0 {
                pts.push(c + uniform_vec(&mut rng, 0.5));
            }
        }
        assert_eq!(pts.len(), 1000);
        let cfg = MeanShiftConfig::default();
        let res = mean_shift(&pts, &cfg).expect("mode");
        assert!((res.centre - c).norm() < 2e-3, "centre {:?}", res.centre);
        assert!(res.inliers.len() >= 600, "{} inliers", res.inliers.len());
        assert!(res
            .inliers
            .iter()
            .all(|&i| (pts[i] - res.centre).norm() < cfg.bandwidth));
        // Deterministic seeding: the same input gives the same answer.
        assert_eq!(mean_shift(&pts, &cfg), Some(res));
    }

    #[test]
    fn mean_shift_rejects_bad_input() {
        let cfg = MeanShiftConfig::default();
        assert!(mean_shift(&[], &cfg).is_none());
        let one = [Vector3::new(1.0, 2.0, 3.0)];
        let res = mean_shift(&one, &cfg).expect("single point");
        assert_eq!(res.centre, one[0]);
        assert_eq!(res.inliers, vec![0]);
        assert!(mean_shift(&[Vector3::new(f64::INFINITY, 0.0, 0.0)], &cfg).is_none());
        let zero_bw = MeanShiftConfig {
            bandwidth: 0.0,
            ..cfg
        };
        assert!(mean_shift(&one, &zero_bw).is_none());
    }

    #[test]
    fn seeds_are_strided_and_distinct() {
        assert_eq!(seed_indices(5), vec![0, 1, 2, 3, 4]);
        let s = seed_indices(1000);
        assert_eq!(s.len(), MAX_SEEDS);
        assert!(s.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(s[0], 0);
        assert!(*s.last().unwrap() < 1000);
    }

    #[test]
    fn robust_kabsch_ignores_a_third_of_wrong_correspondences() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let r = random_rotation(&mut rng);
        let t = Vector3::new(0.1, -0.05, 0.7);
        let a: Vec<Vector3<f64>> = (0..300).map(|_| uniform_vec(&mut rng, 0.08)).collect();
        let mut b: Vec<Vector3<f64>> = a.iter().map(|p| r * p + t).collect();
        for q in b.iter_mut().step_by(3) {
            *q += uniform_vec(&mut rng, 0.05) + Vector3::new(0.0, 0.0, 0.06);
        }
        let (re, te, share) = robust_kabsch(&a, &b, 1e-3).expect("fit");
        assert!((re - r).norm() < 1e-9, "rotation {}", (re - r).norm());
        assert!((te - t).norm() < 1e-9, "translation {}", (te - t).norm());
        assert!((share - 200.0 / 300.0).abs() < 1e-9, "kept {share}");
        // the plain fit is pulled off by the outliers
        let (rp, _) = kabsch(&a, &b).expect("fit");
        assert!((rp - r).norm() > 1e-3);
    }

    /// Correspondences split between two poses a half-turn apart (55 % and 45 % of the
    /// points, as a near-symmetric object's fragments split): RANSAC recovers the larger
    /// set's pose exactly and reports its share; a plain fit of all lands between.
    #[test]
    fn ransac_kabsch_picks_the_larger_of_two_consistent_sets() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let r = random_rotation(&mut rng);
        let t = Vector3::new(-0.02, 0.03, 0.6);
        let half = nalgebra::Matrix3::from_diagonal(&Vector3::new(-1.0, -1.0, 1.0));
        let b: Vec<Vector3<f64>> = (0..200)
            .map(|_| r * uniform_vec(&mut rng, 0.08) + t)
            .collect();
        // model positions: the true ones for 110 points, the half-turned ones for 90
        let a: Vec<Vector3<f64>> = b
            .iter()
            .enumerate()
            .map(|(i, q)| {
                let m = r.transpose() * (q - t);
                if i % 20 < 11 {
                    m
                } else {
                    half * m
                }
            })
            .collect();
        let (re, te, share) = ransac_kabsch(&a, &b, 0.005, 256).expect("fit");
        assert!((re - r).norm() < 1e-9, "rotation {}", (re - r).norm());
        assert!((te - t).norm() < 1e-9, "translation {}", (te - t).norm());
        assert!((share - 0.55).abs() < 1e-9, "share {share}");
        // deterministic: the same input gives the same fit
        let again = ransac_kabsch(&a, &b, 0.005, 256).expect("fit");
        assert_eq!(again.0, re);
        let (rp, _) = kabsch(&a, &b).expect("fit");
        assert!((rp - r).norm() > 0.1, "the plain fit {}", (rp - r).norm());
        assert!(ransac_kabsch(&a[..2], &b[..2], 0.005, 10).is_none());
    }

    #[test]
    fn fit_pose_with_outlier_votes() {
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        let cfg = MeanShiftConfig::default();
        for _ in 0..5 {
            let r_true = random_rotation(&mut rng);
            let t_true = Vector3::new(0.1, -0.05, 0.8) + uniform_vec(&mut rng, 0.1);
            let model_kps: Vec<_> = (0..9).map(|_| uniform_vec(&mut rng, 0.1)).collect();
            let votes: Vec<Vec<_>> = model_kps
                .iter()
                .map(|k| {
                    let truth = r_true * k + t_true;
                    let mut v = vec![truth; 50];
                    // Outliers 0.5–1 m away: their kernel weight at the true position
                    // is below exp(-78), so they do not bias the mode.
                    for j in 0..5 {
                        let dir = loop {
                            let d = uniform_vec(&mut rng, 1.0);
                            if d.norm() > 0.1 {
                                break d.normalize();
                            }
                        };
                        v.insert(j * 11, truth + dir * rng.random_range(0.5..1.0));
                    }
                    v
                })
                .collect();
            let (r, t) = fit_pose(&model_kps, &votes, &cfg).expect("pose");
            let er = (r - r_true).abs().max();
            let et = (t - t_true).abs().max();
            assert!(er < 1e-6, "rotation error {er}");
            assert!(et < 1e-6, "translation error {et}");
        }
        // A keypoint with no votes, or mismatched counts, gives None.
        let kps = vec![Vector3::x(), Vector3::y(), Vector3::z()];
        let votes = vec![vec![Vector3::x()], vec![Vector3::y()], vec![]];
        assert!(fit_pose(&kps, &votes, &cfg).is_none());
        assert!(fit_pose(&kps, &votes[..2], &cfg).is_none());
    }
}
