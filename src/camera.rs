//! Pinhole camera intrinsics, projection and back-projection.
//!
//! Conventions are BOP's and OpenCV's: `cam_K` is row-major `[fx, 0, cx, 0, fy, cy, 0, 0,
//! 1]`, pixel (u, v) has u along columns and v along rows, the camera looks along +z,
//! and a point X = ((u − cx)·z/fx, (v − cy)·z/fy, z).

use crate::error::FieldError;
use nalgebra::{Matrix3, Point3};

/// Relative tolerance for the zero and one entries of a plausible `cam_K`.
pub const CAM_K_TOLERANCE: f64 = 1e-6;

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Intrinsics {
    /// Focal length along u (pixels).
    pub fx: f64,
    /// Focal length along v (pixels).
    pub fy: f64,
    /// Principal point, u (pixels).
    pub cx: f64,
    /// Principal point, v (pixels).
    pub cy: f64,
    /// Skew (`K[0][1]`); 0 for every real camera in BOP.
    pub skew: f64,
}

impl Intrinsics {
    /// Intrinsics from focal lengths and principal point, no skew.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Intrinsics {
            fx,
            fy,
            cx,
            cy,
            skew: 0.0,
        }
    }

    /// Reads a row-major 3×3 `cam_K`, checking that it is a plausible pinhole matrix:
    /// finite, positive focal lengths, last row `[0, 0, 1]`, `K[1][0] = 0`, and (when a
    /// size is given) the principal point inside the image. The error says what is wrong.
    pub fn from_cam_k(
        k: &[f64],
        size: Option<crate::image::ImageSize>,
    ) -> Result<Self, FieldError> {
        if k.len() != 9 {
            return Err(FieldError::new(
                "cam_K",
                format!("expected 9 numbers (row-major 3x3), got {}", k.len()),
            ));
        }
        if k.iter().any(|v| !v.is_finite()) {
            return Err(FieldError::new("cam_K", "contains a non-finite value"));
        }
        let (fx, skew, cx, k10, fy, cy) = (k[0], k[1], k[2], k[3], k[4], k[5]);
        if fx <= 0.0 || fy <= 0.0 {
            return Err(FieldError::new(
                "cam_K",
                format!("focal lengths must be positive, got fx = {fx}, fy = {fy}"),
            ));
        }
        let scale = fx.abs().max(fy.abs());
        if k10.abs() > CAM_K_TOLERANCE * scale
            || k[6].abs() > CAM_K_TOLERANCE
            || k[7].abs() > CAM_K_TOLERANCE
            || (k[8] - 1.0).abs() > CAM_K_TOLERANCE
        {
            return Err(FieldError::new(
                "cam_K",
                format!(
                    "not a pinhole matrix: expected [fx, s, cx, 0, fy, cy, 0, 0, 1], got {k:?}"
                ),
            ));
        }
        let ratio = fx / fy;
        if !(0.2..=5.0).contains(&ratio) {
            return Err(FieldError::new(
                "cam_K",
                format!("implausible aspect: fx / fy = {ratio:.3}"),
            ));
        }
        if let Some(size) = size {
            let (w, h) = (size.width as f64, size.height as f64);
            if !(0.0..=w).contains(&cx) || !(0.0..=h).contains(&cy) {
                return Err(FieldError::new(
                    "cam_K",
                    format!("principal point ({cx}, {cy}) lies outside the {size} image"),
                ));
            }
        }
        Ok(Intrinsics {
            fx,
            fy,
            cx,
            cy,
            skew,
        })
    }

    /// The row-major `cam_K` of these intrinsics.
    pub fn to_cam_k(&self) -> [f64; 9] {
        [
            self.fx, self.skew, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0,
        ]
    }

    /// The 3×3 matrix K.
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::from_row_slice(&self.to_cam_k())
    }

    /// Projects a camera-frame point to pixel coordinates (u, v); `None` behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        if p.z <= 0.0 {
            return None;
        }
        let u = self.fx * p.x / p.z + self.skew * p.y / p.z + self.cx;
        let v = self.fy * p.y / p.z + self.cy;
        Some((u, v))
    }

    /// Back-projects pixel (u, v) at depth `z` to a camera-frame point in the unit of `z`.
    pub fn back_project(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        let y = (v - self.cy) * z / self.fy;
        let x = (u - self.cx - self.skew * y / z.max(f64::MIN_POSITIVE)) * z / self.fx;
        Point3::new(x, y, z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    const LM_K: [f64; 9] = [
        572.4114, 0.0, 325.2611, 0.0, 573.57043, 242.04899, 0.0, 0.0, 1.0,
    ];

    #[test]
    fn project_back_project_round_trip() {
        let k = Intrinsics::from_cam_k(&LM_K, None).unwrap();
        let p = Point3::new(0.05, -0.02, 0.7);
        let (u, v) = k.project(&p).unwrap();
        let q = k.back_project(u, v, p.z);
        assert_relative_eq!(p, q, epsilon = 1e-12);
        // FFB6D's formula: X = (u - cx) z / fx.
        assert_relative_eq!(q.x, (u - 325.2611) * 0.7 / 572.4114, epsilon = 1e-12);
    }

    #[test]
    fn rejects_implausible_matrices() {
        assert!(Intrinsics::from_cam_k(&LM_K[..8], None).is_err());
        let mut k = LM_K;
        k[0] = -1.0;
        assert!(Intrinsics::from_cam_k(&k, None).is_err());
        let mut k = LM_K;
        k[8] = 0.0;
        assert!(Intrinsics::from_cam_k(&k, None).is_err());
        let small = crate::image::ImageSize::new(100, 100);
        assert!(Intrinsics::from_cam_k(&LM_K, Some(small)).is_err());
        assert!(
            Intrinsics::from_cam_k(&LM_K, Some(crate::image::ImageSize::new(640, 480))).is_ok()
        );
    }
}
