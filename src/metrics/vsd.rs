//! VSD, the Visible Surface Discrepancy, as bop_toolkit's `pose_error.vsd` with the
//! `step` cost and the BOP19 visibility (`visibility.py`): the model rendered alone at
//! the estimate and at the GT pose, depth turned into distance from the camera centre
//! (`misc.depth_im_to_dist_im_fast`), visibility masks against the test depth with
//! tolerance δ (a pixel without test depth counts as visible), and per τ the share of the
//! union of the masks that is either outside their intersection or off by τ or more
//! (distances divided by the diameter).
//!
//! The arithmetic follows numpy's: distances in f64 from f32 depth maps, the
//! visibility differences in f32 (bop_toolkit casts there), the test depth as
//! `f32(raw) · f32(depth_scale)` (`inout.load_depth` then `*=` on a float32 array).
//! Depth is rendered with ra6d's z-buffer rasteriser
//! ([`crate::synth::render::rasterize`]), which samples at integer pixel coordinates (K's
//! convention); bop_toolkit renders with OpenGL, so rendered depth can differ at the
//! silhouettes by a pixel.

use crate::camera::Intrinsics;
use crate::geometry::{Mesh, Pose};
use crate::image::ImageSize;

/// A depth map (mm, 0 = none), row-major `v · width + u`.
#[derive(Debug, Clone, PartialEq)]
pub struct Depth {
    /// Size.
    pub size: ImageSize,
    /// Depth per pixel (mm).
    pub data: Vec<f32>,
}

/// The depth of `mesh` alone at `pose` (mm, 0 where it is not seen).
pub fn render_depth(mesh: &Mesh, pose: &Pose, k: &Intrinsics, size: ImageSize) -> Depth {
    let inst = crate::synth::render::Instance {
        mesh,
        materials: &[],
        default_material: crate::synth::render::MaterialKind::Matte,
        pose: *pose,
        id: 1,
    };
    let g = crate::synth::render::rasterize(&[inst], k, size);
    Depth {
        size,
        data: g.depth,
    }
}

/// The test depth as bop_toolkit reads it: `f32(raw) · f32(depth_scale)` (mm).
pub fn test_depth(map: &crate::image::DepthMap) -> Depth {
    let s = map.depth_scale as f32;
    Depth {
        size: map.raw.size(),
        data: map.raw.data().iter().map(|&v| f32::from(v) * s).collect(),
    }
}

/// Per-pixel factors of `depth_im_to_dist_im_fast`: ((u − cx) / fx, (v − cy) / fy).
fn dist_factors(k: &Intrinsics, size: ImageSize) -> (Vec<f64>, Vec<f64>) {
    let xs = (0..size.width).map(|u| (u as f64 - k.cx) / k.fx).collect();
    let ys = (0..size.height).map(|v| (v as f64 - k.cy) / k.fy).collect();
    (xs, ys)
}

#[inline]
fn dist(px: f64, py: f64, d: f32) -> f64 {
    let d = f64::from(d);
    let (a, b) = (px * d, py * d);
    (a * a + b * b + d * d).sqrt()
}

/// VSD errors, one per τ, of the rendered `est` and `gt` depth against `test` (all the
/// same size, mm). `delta` in mm; with `normalized_by_diameter`, `taus` are fractions of
/// `diameter`. Every error is 1 when neither model is visible.
#[allow(clippy::too_many_arguments)]
pub fn vsd(
    est: &Depth,
    gt: &Depth,
    test: &Depth,
    k: &Intrinsics,
    delta: f64,
    taus: &[f64],
    normalized_by_diameter: bool,
    diameter: f64,
) -> Vec<f64> {
    assert!(
        est.size == gt.size && gt.size == test.size,
        "depth sizes differ"
    );
    let size = test.size;
    let (xs, ys) = dist_factors(k, size);
    let delta32 = delta as f32;
    let mut union = 0usize;
    let mut inter = 0usize;
    let mut dists: Vec<f64> = Vec::new();
    for (v, &py) in ys.iter().enumerate() {
        let row = v * size.width;
        for (u, &px) in xs.iter().enumerate() {
            let i = row + u;
            let (de, dg) = (est.data[i], gt.data[i]);
            if de == 0.0 && dg == 0.0 {
                continue; // d_model > 0 holds for neither mask
            }
            let dt = dist(px, py, test.data[i]);
            let dist_g = dist(px, py, dg);
            let dist_e = dist(px, py, de);
            let seen =
                |dm: f64| -> bool { dm > 0.0 && ((dm as f32 - dt as f32) <= delta32 || dt == 0.0) };
            let visib_gt = seen(dist_g);
            let visib_est = seen(dist_e) || (visib_gt && dist_e > 0.0);
            if visib_gt || visib_est {
                union += 1;
            }
            if visib_gt && visib_est {
                inter += 1;
                let mut d = (dist_g - dist_e).abs();
                if normalized_by_diameter {
                    d /= diameter;
                }
                dists.push(d);
            }
        }
    }
    if union == 0 {
        return vec![1.0; taus.len()];
    }
    let comp = union - inter;
    taus.iter()
        .map(|&tau| {
            let costs = dists.iter().filter(|&&d| d >= tau).count();
            (costs + comp) as f64 / union as f64
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{Matrix3, Point3, Vector3};

    /// A square plate of side `s` (mm) in the model's z = 0 plane, two triangles.
    pub fn plate(s: f64) -> Mesh {
        let h = s / 2.0;
        Mesh {
            vertices: vec![
                Point3::new(-h, -h, 0.0),
                Point3::new(h, -h, 0.0),
                Point3::new(h, h, 0.0),
                Point3::new(-h, h, 0.0),
            ],
            faces: vec![[0, 1, 2], [0, 2, 3]],
            colors: None,
            normals: None,
        }
    }

    fn at(x: f64, z: f64) -> Pose {
        Pose::new(Matrix3::identity(), Vector3::new(x, 0.0, z))
    }

    const K: Intrinsics = Intrinsics {
        fx: 100.0,
        fy: 100.0,
        cx: 32.0,
        cy: 32.0,
        skew: 0.0,
    };

    fn size() -> ImageSize {
        ImageSize::new(64, 64)
    }

    #[test]
    fn a_plane_facing_the_camera_renders_at_its_depth() {
        // a 100 mm plate at 1 m, f = 100 px: 10 px wide around the principal point
        let d = render_depth(&plate(100.0), &at(0.0, 1000.0), &K, size());
        let covered: Vec<usize> = (0..d.data.len()).filter(|&i| d.data[i] > 0.0).collect();
        assert!(covered.iter().all(|&i| d.data[i] == 1000.0));
        // pixels at u, v in [27, 37] (the edges at ±5 px are on pixel centres)
        let n = covered.len();
        assert!((100..=121).contains(&n), "{n} pixels");
        assert_eq!(d.data[32 * 64 + 32], 1000.0);
        assert_eq!(d.data[32 * 64 + 40], 0.0);
    }

    #[test]
    fn vsd_of_a_pure_depth_shift_by_hand() {
        // GT plate at 1000 mm, seen in the test depth; estimate 20 mm farther. Every
        // pixel of the plate: |Δdist| = 20·(dist/depth) ≥ 20 mm; tau·diameter with
        // diameter 100: taus 0.1 (10 mm) → all wrong, 0.5 (50 mm) → all right.
        let gt = render_depth(&plate(100.0), &at(0.0, 1000.0), &K, size());
        let est = render_depth(&plate(100.0), &at(0.0, 1020.0), &K, size());
        let test = gt.clone();
        let e = vsd(&est, &gt, &test, &K, 15.0, &[0.1, 0.5], true, 100.0);
        // the estimate's visibility: 1020 − 1000 = 20 > δ, but it is visible wherever
        // the GT is (visib_est ∪= visib_gt ∧ d_est > 0); its plate is smaller (fewer px):
        let ne = est.data.iter().filter(|d| **d > 0.0).count();
        let ng = gt.data.iter().filter(|d| **d > 0.0).count();
        assert!(ne <= ng);
        let expected_low = 1.0; // every intersection pixel costs, plus the complement
        assert_relative_eq!(e[0], expected_low, epsilon = 1e-12);
        assert_relative_eq!(e[1], (ng - ne) as f64 / ng as f64, epsilon = 1e-12);
        // the same pose: 0
        let e = vsd(&gt, &gt, &test, &K, 15.0, &[0.05], true, 100.0);
        assert_eq!(e, vec![0.0]);
        // nothing rendered: 1
        let empty = Depth {
            size: size(),
            data: vec![0.0; 64 * 64],
        };
        assert_eq!(
            vsd(&empty, &empty, &test, &K, 15.0, &[0.1], true, 100.0),
            vec![1.0]
        );
    }

    #[test]
    fn vsd_of_an_occluded_object_by_hand() {
        // the GT plate half hidden by an occluder 200 mm in front of it (test depth 800
        // over the left half, u < 32); an estimate shifted right by 2 px (20 mm at 1 m)
        // is judged only where the GT is visible or where it is visible itself.
        let gt = render_depth(&plate(100.0), &at(0.0, 1000.0), &K, size());
        let est = render_depth(&plate(100.0), &at(20.0, 1000.0), &K, size());
        let mut test = gt.clone();
        for v in 0..64 {
            for u in 0..32 {
                test.data[v * 64 + u] = 800.0;
            }
        }
        let e = vsd(&est, &gt, &test, &K, 15.0, &[0.05], true, 100.0);
        // by hand: masks per pixel
        let (mut union, mut inter) = (0usize, 0usize);
        for v in 0..64 {
            for u in 0..64 {
                let i = v * 64 + u;
                let g = gt.data[i] > 0.0 && u >= 32;
                // rendered, and either in front of the test depth or where the GT is seen
                let s = est.data[i] > 0.0 && (u >= 32 || g);
                union += usize::from(g || s);
                inter += usize::from(g && s);
            }
        }
        // same depth where both are seen: no cost inside the intersection
        assert!(inter > 0 && union > inter);
        assert_relative_eq!(e[0], (union - inter) as f64 / union as f64, epsilon = 1e-12);
        // the unoccluded VSD is larger: the hidden half no longer hides the mismatch
        let free = vsd(&est, &gt, &gt, &K, 15.0, &[0.05], true, 100.0)[0];
        assert!(free > 0.0);
    }
}
