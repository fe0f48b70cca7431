//! Near-uniform grids on SO(3) and rotations from network outputs.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// `n` rotations spread near-uniformly over SO(3): the super-Fibonacci spiral (Alexa,
/// CVPR 2022), deterministic in `n`.
pub fn super_fibonacci(n: usize) -> Vec<Matrix3<f64>> {
    const PHI: f64 = std::f64::consts::SQRT_2;
    const PSI: f64 = 1.533_751_168_755_204_3;
    (0..n)
        .map(|i| {
            let s = i as f64 + 0.5;
            let r = (s / n as f64).sqrt();
            let big_r = (1.0 - s / n as f64).sqrt();
            let alpha = std::f64::consts::TAU * s / PHI;
            let beta = std::f64::consts::TAU * s / PSI;
            let q = nalgebra::Quaternion::new(
                big_r * beta.cos(),
                r * alpha.sin(),
                r * alpha.cos(),
                big_r * beta.sin(),
            );
            UnitQuaternion::from_quaternion(q)
                .to_rotation_matrix()
                .into_inner()
        })
        .collect()
}

/// Geodesic angle (rad) between two rotations.
pub fn angle(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let c = ((a.transpose() * b).trace() - 1.0) / 2.0;
    c.clamp(-1.0, 1.0).acos()
}

/// Index of the grid rotation nearest to `r`, and its angle (rad).
pub fn nearest(grid: &[Matrix3<f64>], r: &Matrix3<f64>) -> (usize, f64) {
    let mut best = (0, f64::INFINITY);
    for (i, g) in grid.iter().enumerate() {
        let a = angle(g, r);
        if a < best.1 {
            best = (i, a);
        }
    }
    best
}

/// The rotation of a 6-D output (Zhou et al. 2019): Gram–Schmidt of its two columns.
pub fn from_6d(x: &[f64]) -> Option<Matrix3<f64>> {
    let a1 = Vector3::new(x[0], x[1], x[2]);
    let a2 = Vector3::new(x[3], x[4], x[5]);
    let b1 = a1.try_normalize(1e-12)?;
    let b2 = (a2 - b1 * b1.dot(&a2)).try_normalize(1e-12)?;
    let b3 = b1.cross(&b2);
    Some(Matrix3::from_columns(&[b1, b2, b3]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_is_orthonormal_and_covers_so3() {
        let g = super_fibonacci(512);
        for r in &g {
            assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-12);
            assert!((r.determinant() - 1.0).abs() < 1e-12);
        }
        // covering radius: the fraction of SO(3) within θ of a rotation is (θ − sin θ)/π,
        // so 512 equal cells have a radius of about 19°; a near-uniform grid stays within
        // 1.6× of it for random rotations
        let mut rng = crate::seed::rng(7, &[]);
        let mut worst: f64 = 0.0;
        for _ in 0..2000 {
            // uniform on S³: a point of the 4-cube inside the unit ball, normalised
            let q = loop {
                let v: [f64; 4] =
                    std::array::from_fn(|_| rand::Rng::random_range(&mut rng, -1.0..1.0));
                let n2: f64 = v.iter().map(|x| x * x).sum();
                if n2 > 1e-6 && n2 <= 1.0 {
                    break UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                        v[0], v[1], v[2], v[3],
                    ));
                }
            };
            let r = q.to_rotation_matrix().into_inner();
            worst = worst.max(nearest(&g, &r).1);
        }
        assert!(
            worst.to_degrees() < 30.0,
            "covering radius {}°",
            worst.to_degrees()
        );
        assert!(
            worst.to_degrees() > 12.0,
            "covering radius {}°",
            worst.to_degrees()
        );
    }

    #[test]
    fn six_d_round_trip() {
        let r = super_fibonacci(10)[3];
        let x = [
            r[(0, 0)],
            r[(1, 0)],
            r[(2, 0)],
            r[(0, 1)],
            r[(1, 1)],
            r[(2, 1)],
        ];
        assert!((from_6d(&x).unwrap() - r).norm() < 1e-12);
        // scaled, skewed columns give the same rotation
        let y = [
            2.0 * x[0],
            2.0 * x[1],
            2.0 * x[2],
            x[3] + 0.3 * x[0],
            x[4] + 0.3 * x[1],
            x[5] + 0.3 * x[2],
        ];
        assert!((from_6d(&y).unwrap() - r).norm() < 1e-9);
        assert!(from_6d(&[0.0; 6]).is_none());
    }
}
