//! Rigid fits of point correspondences: Kabsch's least squares, a trimmed variant for
//! dense correspondences with outliers, and RANSAC for correspondences that mix two
//! consistent sets (two views that look alike, each point voting for one).

use nalgebra::{Matrix3, Vector3};

/// Least-squares rigid transform (rotation and translation, no scale) with
/// `b[i] ≈ R·a[i] + t`, by the Arun/Kabsch SVD method.
///
/// With centroids `c_A`, `c_B` and `H = Σ (a_i − c_A)(b_i − c_B)ᵀ = U·S·Vᵀ`, the
/// rotation is `R = V·Uᵀ`; if that has `det R < 0` (a reflection, e.g. for mirrored or
/// coplanar points), the row of `Vᵀ` belonging to the smallest singular value is negated
/// and `R` recomputed, so `R` is always a proper rotation. Then `t = c_B − R·c_A`.
///
/// Returns `None` when the slices differ in length, hold fewer than 3 points, contain
/// a non-finite coordinate, or the SVD does not converge.
pub fn kabsch(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    if a.len() != b.len() || a.len() < 3 {
        return None;
    }
    let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
    if !a.iter().all(finite) || !b.iter().all(finite) {
        return None;
    }
    let n = a.len() as f64;
    let ca = a.iter().sum::<Vector3<f64>>() / n;
    let cb = b.iter().sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::zeros();
    for (pa, pb) in a.iter().zip(b) {
        h += (pa - ca) * (pb - cb).transpose();
    }
    if !h.iter().all(|x| x.is_finite()) {
        return None;
    }
    let svd = h.try_svd(true, true, f64::EPSILON, 10_000)?;
    let u = svd.u?;
    let mut v_t = svd.v_t?;
    let mut r = v_t.transpose() * u.transpose();
    if r.determinant() < 0.0 {
        // `try_svd` sorts singular values in descending order, so this is the last row;
        // look it up anyway rather than rely on the ordering.
        let smallest = svd.singular_values.imin();
        v_t.row_mut(smallest).neg_mut();
        r = v_t.transpose() * u.transpose();
    }
    if !r.iter().all(|x| x.is_finite()) {
        return None;
    }
    let t = cb - r * ca;
    Some((r, t))
}

/// A robust [`kabsch`] of dense correspondences (model-frame points `a` predicted for
/// camera-frame points `b`): fit all, then refit up to 5 times on the pairs whose
/// residual |R·a + t − b| is at most max(2.5 × the median residual, `floor`), until the
/// kept set stops changing. Returns the pose and the share of pairs kept.
pub fn robust_kabsch(
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    floor: f64,
) -> Option<(Matrix3<f64>, Vector3<f64>, f64)> {
    let (mut r, mut t) = kabsch(a, b)?;
    let mut kept: Vec<usize> = (0..a.len()).collect();
    for _ in 0..5 {
        let res: Vec<f64> = a
            .iter()
            .zip(b)
            .map(|(p, q)| (r * p + t - q).norm())
            .collect();
        let mut sorted = res.clone();
        sorted.sort_by(f64::total_cmp);
        let thr = (2.5 * sorted[sorted.len() / 2]).max(floor);
        let next: Vec<usize> = (0..a.len()).filter(|&i| res[i] <= thr).collect();
        if next.len() < 3 || next == kept {
            break;
        }
        let (sa, sb): (Vec<_>, Vec<_>) = next.iter().map(|&i| (a[i], b[i])).unzip();
        (r, t) = kabsch(&sa, &sb)?;
        kept = next;
    }
    Some((r, t, kept.len() as f64 / a.len() as f64))
}

/// RANSAC over [`kabsch`]: `iters` hypotheses, each from 3 correspondences drawn with a
/// fixed-seed generator (deterministic for the same input), scored by the pairs within
/// `thr` of it; the best one's inliers are then fitted by [`robust_kabsch`] (floor
/// `thr` / 2). Where the dense correspondences split between two poses (a near-symmetric
/// object, each point's fragment from one or the other view), one fit of all of them
/// lands between the two; this picks the larger consistent set. Returns the pose and the
/// share of pairs within `thr` of the best hypothesis; `None` as [`kabsch`].
pub fn ransac_kabsch(
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    thr: f64,
    iters: usize,
) -> Option<(Matrix3<f64>, Vector3<f64>, f64)> {
    let n = a.len();
    if n != b.len() || n < 3 {
        return None;
    }
    // SplitMix64: a tiny seeded generator, so that the fit is a function of its input
    let mut state = 0x9E37_79B9_7F4A_7C15u64 ^ n as u64;
    let mut next = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) % n as u64) as usize
    };
    let mut best: Option<(usize, Vec<usize>)> = None;
    for _ in 0..iters.max(1) {
        let (i, j, k) = (next(), next(), next());
        if i == j || j == k || i == k {
            continue;
        }
        let Some((r, t)) = kabsch(&[a[i], a[j], a[k]], &[b[i], b[j], b[k]]) else {
            continue;
        };
        let inl: Vec<usize> = (0..n)
            .filter(|&m| (r * a[m] + t - b[m]).norm() <= thr)
            .collect();
        if best.as_ref().is_none_or(|(c, _)| inl.len() > *c) {
            best = Some((inl.len(), inl));
        }
    }
    let (count, inl) = best.filter(|(c, _)| *c >= 3)?;
    let (sa, sb): (Vec<_>, Vec<_>) = inl.iter().map(|&i| (a[i], b[i])).unzip();
    let (r, t, _) = robust_kabsch(&sa, &sb, 0.5 * thr)?;
    Some((r, t, count as f64 / n as f64))
}
