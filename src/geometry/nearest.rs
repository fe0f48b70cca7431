//! Exact nearest-neighbour distances to a fixed 3-D point set, for ADD-S.
//!
//! ADD-S asks, for each of thousands of query points, the distance to the nearest model
//! point; the queries of one estimate are the model points moved by a near-identity
//! transform, so they lie close to the surface. A KD-tree (kiddo) answers any query;
//! a lazily filled uniform grid answers the near-surface ones faster: each grid cell keeps
//! the model points that can be the nearest neighbour of *some* point in the cell, sorted
//! by distance from the cell centre c. With d₀ the distance from c to its nearest model
//! point and h the cell's half-diagonal, any nearest neighbour y of a query q in the cell
//! satisfies ‖y − q‖ ≤ d₀ + h, hence ‖y − c‖ ≤ d₀ + 2h: the list holds every point within
//! d₀ + 2h of c. A scan stops once ‖y − c‖ − ‖q − c‖ exceeds the best distance found (the
//! triangle inequality bounds every later candidate). The answer is exact, whatever the
//! cell. Cells far from the surface (d₀ > [`FAR_CELLS`] cells) and queries outside the grid
//! use the KD-tree instead, so no list grows large.

use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;
use nalgebra::Point3;
use std::sync::OnceLock;

/// Grid cells per model point (sets the cell size).
const CELLS_PER_POINT: f64 = 4.0;
/// Largest number of grid cells.
const MAX_CELLS: f64 = 4_194_304.0;
/// Cells whose centre is farther than this many cell sizes from the surface use the tree.
pub const FAR_CELLS: f64 = 2.0;

enum Cell {
    /// Too far from the surface: ask the tree.
    Far,
    /// Candidates `[x, y, z, ‖p − centre‖]`, sorted by the last value.
    Near(Box<[[f64; 4]]>),
}

/// An exact nearest-neighbour index over a fixed point set.
pub struct NearestIndex {
    points: Vec<[f64; 3]>,
    tree: ImmutableKdTree<f64, u32, 3, 16>,
    origin: [f64; 3],
    cell: f64,
    inv_cell: f64,
    dims: [usize; 3],
    cells: Vec<OnceLock<Cell>>,
}

impl std::fmt::Debug for NearestIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NearestIndex")
            .field("points", &self.points.len())
            .field("cell", &self.cell)
            .field("dims", &self.dims)
            .finish()
    }
}

impl NearestIndex {
    /// Builds the index (the grid's cells are filled on first use).
    pub fn new(points: &[Point3<f64>]) -> Self {
        let pts: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree = ImmutableKdTree::new_from_slice(&pts);
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in &pts {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let extent = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max).max(1e-9);
        // Queries of estimates within half an object size of the model fall in the grid.
        let margin = 0.5 * extent;
        for k in 0..3 {
            lo[k] -= margin;
            hi[k] += margin;
        }
        let volume: f64 = (0..3).map(|k| hi[k] - lo[k]).product();
        let target = (pts.len() as f64 * CELLS_PER_POINT).clamp(1.0, MAX_CELLS);
        let cell = (volume / target).cbrt();
        let dims = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / cell).ceil() as usize).max(1));
        let n = dims[0] * dims[1] * dims[2];
        let mut cells = Vec::with_capacity(n);
        cells.resize_with(n, OnceLock::new);
        NearestIndex {
            points: pts,
            tree,
            origin: lo,
            cell,
            inv_cell: 1.0 / cell,
            dims,
            cells,
        }
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the index is empty.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    fn centre(&self, ix: [usize; 3]) -> [f64; 3] {
        [0, 1, 2].map(|k| self.origin[k] + (ix[k] as f64 + 0.5) * self.cell)
    }

    fn build(&self, ix: [usize; 3]) -> Cell {
        let c = self.centre(ix);
        let half_diag = 0.5 * self.cell * 3f64.sqrt();
        let d0 = self
            .tree
            .nearest_one::<SquaredEuclidean>(&c)
            .distance
            .sqrt();
        if d0 > FAR_CELLS * self.cell {
            return Cell::Far;
        }
        // a hair of slack so that rounding never drops a candidate on the boundary
        let r = (d0 + 2.0 * half_diag) * (1.0 + 1e-9) + 1e-9;
        let mut v: Vec<[f64; 4]> = self
            .tree
            .within_unsorted::<SquaredEuclidean>(&c, r * r)
            .into_iter()
            .map(|n| {
                let p = self.points[n.item as usize];
                [p[0], p[1], p[2], n.distance.sqrt()]
            })
            .collect();
        v.sort_by(|a, b| a[3].total_cmp(&b[3]));
        Cell::Near(v.into_boxed_slice())
    }

    /// The squared distance from `q` to the nearest indexed point (exact).
    /// Infinite for an empty index.
    #[inline]
    pub fn nearest_distance_squared(&self, q: &[f64; 3]) -> f64 {
        if self.points.is_empty() {
            return f64::INFINITY;
        }
        let mut ix = [0usize; 3];
        for k in 0..3 {
            let f = (q[k] - self.origin[k]) * self.inv_cell;
            if !(f >= 0.0 && (f as usize) < self.dims[k]) {
                return self.tree.nearest_one::<SquaredEuclidean>(q).distance;
            }
            ix[k] = f as usize;
        }
        let id = (ix[2] * self.dims[1] + ix[1]) * self.dims[0] + ix[0];
        let list = match self.cells[id].get_or_init(|| self.build(ix)) {
            Cell::Far => return self.tree.nearest_one::<SquaredEuclidean>(q).distance,
            Cell::Near(list) => list,
        };
        let c = self.centre(ix);
        let qc = ((q[0] - c[0]).powi(2) + (q[1] - c[1]).powi(2) + (q[2] - c[2]).powi(2)).sqrt();
        let mut best = f64::INFINITY;
        let mut best_d = f64::INFINITY;
        for y in list.iter() {
            if y[3] - qc > best_d {
                break;
            }
            let d = (q[0] - y[0]).powi(2) + (q[1] - y[1]).powi(2) + (q[2] - y[2]).powi(2);
            if d < best {
                best = d;
                best_d = d.sqrt();
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute(points: &[Point3<f64>], q: &[f64; 3]) -> f64 {
        points
            .iter()
            .map(|p| (p.x - q[0]).powi(2) + (p.y - q[1]).powi(2) + (p.z - q[2]).powi(2))
            .fold(f64::INFINITY, f64::min)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn matches_brute_force(
            pts in prop::collection::vec((-50.0..50.0f64, -20.0..20.0f64, -5.0..5.0f64), 1..300),
            qs in prop::collection::vec((-150.0..150.0f64, -90.0..90.0f64, -60.0..60.0f64), 1..60),
        ) {
            let points: Vec<Point3<f64>> = pts.iter().map(|&(x, y, z)| Point3::new(x, y, z)).collect();
            let index = NearestIndex::new(&points);
            for &(x, y, z) in &qs {
                let q = [x, y, z];
                prop_assert_eq!(index.nearest_distance_squared(&q), brute(&points, &q));
            }
            // queries on and right next to the points themselves
            for p in points.iter().take(20) {
                let q = [p.x + 0.01, p.y - 0.02, p.z];
                prop_assert_eq!(index.nearest_distance_squared(&q), brute(&points, &q));
            }
        }
    }

    #[test]
    fn empty_set_answers_infinity() {
        let idx = NearestIndex::new(&[]);
        assert!(idx.is_empty());
        assert_eq!(
            idx.nearest_distance_squared(&[0.0, 0.0, 0.0]),
            f64::INFINITY
        );
    }

    #[test]
    fn single_and_coplanar_points() {
        let one = vec![Point3::new(1.0, 2.0, 3.0)];
        let idx = NearestIndex::new(&one);
        assert_eq!(idx.nearest_distance_squared(&[1.0, 2.0, 4.0]), 1.0);
        let flat: Vec<Point3<f64>> = (0..10).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        let idx = NearestIndex::new(&flat);
        assert_eq!(
            idx.nearest_distance_squared(&[3.2, 0.0, 0.0]),
            brute(&flat, &[3.2, 0.0, 0.0])
        );
        assert_eq!(
            idx.nearest_distance_squared(&[-100.0, 5.0, 0.0]),
            brute(&flat, &[-100.0, 5.0, 0.0])
        );
    }
}
