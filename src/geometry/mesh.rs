//! Triangle meshes in millimetres, and the measurements BOP takes on them: diameter
//! (largest vertex-pair distance), axis-aligned extent, and seeded vertex samples.

use nalgebra::{Point3, Vector3};
use rand::SeedableRng;

/// A triangle mesh. Coordinates are in the model frame, in millimetres for BOP models.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    /// Vertex positions.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as vertex indices (polygons are fan-triangulated on load).
    pub faces: Vec<[u32; 3]>,
    /// Per-vertex RGB colours, when the file has them.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Per-vertex normals, when the file has them.
    pub normals: Option<Vec<Vector3<f32>>>,
}

/// Axis-aligned bounding box of a point set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Smallest coordinates.
    pub min: Point3<f64>,
    /// Largest coordinates.
    pub max: Point3<f64>,
}

impl Aabb {
    /// The box's centre.
    pub fn center(&self) -> Point3<f64> {
        nalgebra::center(&self.min, &self.max)
    }

    /// The box's extent along x, y, z.
    pub fn size(&self) -> Vector3<f64> {
        self.max - self.min
    }
}

/// The bounding box of `points`, `None` when empty.
pub fn aabb(points: &[Point3<f64>]) -> Option<Aabb> {
    let first = points.first()?;
    let (mut min, mut max) = (*first, *first);
    for p in points {
        for k in 0..3 {
            min[k] = min[k].min(p[k]);
            max[k] = max[k].max(p[k]);
        }
    }
    Some(Aabb { min, max })
}

/// The exact diameter of a point set: the largest distance between two of its points
/// (BOP's `calc_pts_diameter`). Pairs are visited in order of decreasing distance from
/// the bounding-box centre and pruned with the triangle inequality
/// (‖pᵢ − pⱼ‖ ≤ rᵢ + rⱼ), which keeps it near-linear for ordinary meshes while staying exact.
pub fn diameter(points: &[Point3<f64>]) -> f64 {
    let Some(bb) = aabb(points) else {
        return 0.0;
    };
    let c = bb.center();
    let mut order: Vec<(f64, usize)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| ((p - c).norm(), i))
        .collect();
    order.sort_by(|a, b| b.0.total_cmp(&a.0));
    // Lower bound from two farthest-point sweeps.
    let far = |from: &Point3<f64>| {
        points
            .iter()
            .map(|p| (p - from).norm_squared())
            .enumerate()
            .fold((0, 0.0), |acc, (i, d)| if d > acc.1 { (i, d) } else { acc })
    };
    let (a, _) = far(&points[0]);
    let (b, d_ab) = far(&points[a]);
    let (_, d_b) = far(&points[b]);
    let mut best_sq = d_ab.max(d_b);
    let r0 = order[0].0;
    for (ii, &(ri, i)) in order.iter().enumerate() {
        let bound = ri + r0;
        if bound * bound <= best_sq {
            break;
        }
        let pi = points[i];
        for &(rj, j) in &order[ii + 1..] {
            let bound = ri + rj;
            if bound * bound <= best_sq {
                break;
            }
            let d = (pi - points[j]).norm_squared();
            if d > best_sq {
                best_sq = d;
            }
        }
    }
    best_sq.sqrt()
}

impl Mesh {
    /// The mesh's exact diameter (see [`diameter`]).
    pub fn diameter(&self) -> f64 {
        diameter(&self.vertices)
    }

    /// The bounding box of the vertices, `None` for an empty mesh.
    pub fn aabb(&self) -> Option<Aabb> {
        aabb(&self.vertices)
    }

    /// `n` vertices chosen uniformly without replacement with a seeded generator
    /// (ChaCha8), in index order; all vertices when `n` ≥ their count.
    pub fn sample_vertices(&self, n: usize, seed: u64) -> Vec<Point3<f64>> {
        if n >= self.vertices.len() {
            return self.vertices.clone();
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut idx = rand::seq::index::sample(&mut rng, self.vertices.len(), n).into_vec();
        idx.sort_unstable();
        idx.into_iter().map(|i| self.vertices[i]).collect()
    }

    /// `n` keypoints by farthest-point sampling over the vertices (FFB6D's scheme, with
    /// the mesh vertices as the surface samples): the first is the vertex farthest from
    /// the bounding-box centre, each next one the vertex farthest from those chosen.
    /// Deterministic; fewer when the mesh has fewer vertices.
    pub fn farthest_point_keypoints(&self, n: usize) -> Vec<Point3<f64>> {
        let Some(bb) = self.aabb() else {
            return Vec::new();
        };
        let c = bb.center();
        let mut dist: Vec<f64> = self
            .vertices
            .iter()
            .map(|p| (p - c).norm_squared())
            .collect();
        let mut out = Vec::with_capacity(n);
        for _ in 0..n.min(self.vertices.len()) {
            let (i, _) = dist
                .iter()
                .enumerate()
                .fold(
                    (0, f64::NEG_INFINITY),
                    |a, (i, &d)| if d > a.1 { (i, d) } else { a },
                );
            let k = self.vertices[i];
            out.push(k);
            if out.len() == 1 {
                dist.iter_mut().for_each(|d| *d = f64::INFINITY);
            }
            for (d, p) in dist.iter_mut().zip(&self.vertices) {
                *d = d.min((p - k).norm_squared());
            }
        }
        out
    }

    /// Multiplies every coordinate by `s` (for example 1000 to turn metres into mm).
    pub fn scale(&mut self, s: f64) {
        for v in &mut self.vertices {
            *v = Point3::from(v.coords * s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use rand::Rng;

    fn brute(points: &[Point3<f64>]) -> f64 {
        let mut best: f64 = 0.0;
        for (i, a) in points.iter().enumerate() {
            for b in &points[i + 1..] {
                best = best.max((a - b).norm());
            }
        }
        best
    }

    #[test]
    fn diameter_matches_brute_force() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for n in [1usize, 2, 5, 50, 400] {
            let pts: Vec<Point3<f64>> = (0..n)
                .map(|_| {
                    Point3::new(
                        rng.random_range(-50.0..80.0),
                        rng.random_range(-10.0..10.0),
                        rng.random_range(0.0..30.0),
                    )
                })
                .collect();
            assert_relative_eq!(diameter(&pts), brute(&pts), epsilon = 1e-12);
        }
        // a unit cube's diameter is its space diagonal
        let cube: Vec<Point3<f64>> = (0..8)
            .map(|i| Point3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
            .collect();
        assert_relative_eq!(diameter(&cube), 3f64.sqrt(), epsilon = 1e-12);
        assert_eq!(diameter(&[]), 0.0);
    }

    #[test]
    fn farthest_point_keypoints_on_a_grid() {
        // a 3×3×3 grid: first a corner (farthest from the centre), then the opposite
        // corner; every later pick is at least as close to the chosen set as the last
        let mesh = Mesh {
            vertices: (0..27)
                .map(|i| {
                    Point3::new(
                        (i % 3) as f64 - 1.0,
                        ((i / 3) % 3) as f64 - 1.0,
                        (i / 9) as f64 - 1.0,
                    )
                })
                .collect(),
            ..Mesh::default()
        };
        let k = mesh.farthest_point_keypoints(8);
        assert_eq!(k.len(), 8);
        assert!(k[0].coords.iter().all(|c| c.abs() == 1.0));
        assert_relative_eq!(k[1], -k[0], epsilon = 0.0);
        let mut last = f64::INFINITY;
        for i in 1..k.len() {
            let d = k[..i]
                .iter()
                .map(|p| (p - k[i]).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(d > 0.0 && d <= last + 1e-12, "{i}: {d} after {last}");
            last = d;
        }
    }

    #[test]
    fn sampling_is_seeded_and_without_replacement() {
        let mesh = Mesh {
            vertices: (0..100).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect(),
            ..Mesh::default()
        };
        let a = mesh.sample_vertices(10, 7);
        assert_eq!(a, mesh.sample_vertices(10, 7));
        assert_ne!(a, mesh.sample_vertices(10, 8));
        let mut xs: Vec<i64> = a.iter().map(|p| p.x as i64).collect();
        xs.dedup();
        assert_eq!(xs.len(), 10);
        assert_eq!(mesh.sample_vertices(1000, 0).len(), 100);
    }
}
