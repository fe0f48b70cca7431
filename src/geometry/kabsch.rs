//! Rigid fits of point correspondences: Kabsch's least squares, and a trimmed variant
//! for dense correspondences with outliers.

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
