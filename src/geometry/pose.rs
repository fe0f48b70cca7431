//! Rigid object poses (model → camera), their checks and repair.

use nalgebra::{Matrix3, Point3, Vector3};

/// Tolerance on ‖RᵀR − I‖ (largest entry) for a rotation to count as orthonormal.
pub const ORTHONORMAL_TOLERANCE: f64 = 1e-3;

/// A rigid transform from the model frame to the camera frame: `x_cam = R·x + t`, with
/// `t` in millimetres (BOP's `cam_R_m2c`, `cam_t_m2c`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Rotation, model to camera.
    pub r: Matrix3<f64>,
    /// Translation in millimetres.
    pub t: Vector3<f64>,
}

impl Pose {
    /// A pose from a rotation and a translation (mm).
    pub fn new(r: Matrix3<f64>, t: Vector3<f64>) -> Self {
        Pose { r, t }
    }

    /// The identity pose.
    pub fn identity() -> Self {
        Pose::new(Matrix3::identity(), Vector3::zeros())
    }

    /// A pose from BOP's row-major `cam_R_m2c` (9 values) and `cam_t_m2c` (3 values, mm).
    /// Lengths must have been checked by the caller.
    pub fn from_bop(r: &[f64], t: &[f64]) -> Self {
        Pose::new(
            Matrix3::from_row_slice(&r[..9]),
            Vector3::new(t[0], t[1], t[2]),
        )
    }

    /// The rotation as 9 row-major values (BOP order).
    pub fn r_row_major(&self) -> [f64; 9] {
        let r = &self.r;
        [
            r[(0, 0)],
            r[(0, 1)],
            r[(0, 2)],
            r[(1, 0)],
            r[(1, 1)],
            r[(1, 2)],
            r[(2, 0)],
            r[(2, 1)],
            r[(2, 2)],
        ]
    }

    /// Applies the pose to a model point.
    pub fn transform(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.r * p.coords + self.t)
    }

    /// Applies the inverse pose to a camera-frame point.
    pub fn inverse_transform(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.r.transpose() * (p.coords - self.t))
    }

    /// The composition `self ∘ other` (apply `other` first).
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose::new(self.r * other.r, self.r * other.t + self.t)
    }

    /// The largest entry of |RᵀR − I| and the determinant: how far R is from a rotation.
    pub fn orthonormality_error(&self) -> (f64, f64) {
        let e = self.r.transpose() * self.r - Matrix3::identity();
        (e.abs().max(), self.r.determinant())
    }

    /// Whether R is a proper rotation within [`ORTHONORMAL_TOLERANCE`].
    pub fn is_rotation(&self) -> bool {
        let (err, det) = self.orthonormality_error();
        err.is_finite() && err <= ORTHONORMAL_TOLERANCE && det > 0.0
    }

    /// The same pose with R replaced by the nearest rotation (Frobenius norm, by SVD;
    /// a reflection is turned into a proper rotation by flipping the smallest axis).
    pub fn orthonormalized(&self) -> Pose {
        let svd = self.r.svd(true, true);
        let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
            return *self;
        };
        let mut d = Matrix3::identity();
        if (u * v_t).determinant() < 0.0 {
            d[(2, 2)] = -1.0;
        }
        Pose::new(u * d * v_t, self.t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Rotation3;

    #[test]
    fn inverse_and_compose() {
        let r = *Rotation3::from_euler_angles(0.3, -0.2, 1.1).matrix();
        let p = Pose::new(r, Vector3::new(10.0, -5.0, 700.0));
        let x = Point3::new(12.0, 30.0, -4.0);
        assert_relative_eq!(p.inverse_transform(&p.transform(&x)), x, epsilon = 1e-9);
        let id = p.compose(&Pose::new(r.transpose(), -(r.transpose() * p.t)));
        assert_relative_eq!(id.r, Matrix3::identity(), epsilon = 1e-12);
        assert!(p.is_rotation());
    }

    #[test]
    fn orthonormalization_repairs_a_perturbed_rotation() {
        let r = *Rotation3::from_euler_angles(0.1, 0.5, -0.7).matrix();
        let mut bad = r;
        bad[(0, 1)] += 0.01;
        let p = Pose::new(bad, Vector3::zeros());
        assert!(!p.is_rotation());
        let fixed = p.orthonormalized();
        assert!(fixed.is_rotation());
        assert!((fixed.r - r).abs().max() < 0.01);
        // a reflection becomes a proper rotation
        let refl = Pose::new(
            Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0)),
            Vector3::zeros(),
        );
        assert!(refl.orthonormalized().r.determinant() > 0.0);
    }
}
