//! Index pyramids of one cloud (FFB6D's `cld_nei_idx`, `cld_sub_idx`, `cld_interp_idx`,
//! `r2p_*`, `p2r_*`), computed outside the network graph with kiddo.
//!
//! The cloud is in the shuffled order of its draw, so level `l + 1` is the first
//! `N_{l+1}` points of level `l` ("take the first quarter of the shuffled cloud"): every
//! level is a prefix of the cloud. All indices are local to one sample.

use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;
use std::num::NonZero;

type Tree = ImmutableKdTree<f32, u32, 3, 32>;
type Job = (usize, usize);
type Pair = (Vec<u32>, Vec<u32>);

/// The 3-D positions of the pixels of one feature map (row-major), metres; pixels without
/// depth sit at the origin.
#[derive(Debug, Clone)]
pub struct PixelGrid {
    /// Width (px).
    pub width: usize,
    /// Height (px).
    pub height: usize,
    /// Positions, `width · height`.
    pub xyz: Vec<[f32; 3]>,
}

/// Every index the network needs for one cloud.
#[derive(Debug, Clone, PartialEq)]
pub struct Pyramid {
    /// Points per level (5 levels).
    pub sizes: [usize; 5],
    /// Neighbours per kNN row.
    pub k: usize,
    /// `neigh[l]`: `[N_l, K]` self-kNN among the level-`l` points (row-major).
    pub neigh: Vec<Vec<u32>>,
    /// `interp[l]`: `[N_l]` nearest level-`l+1` point of each level-`l` point.
    pub interp: Vec<Vec<u32>>,
    /// `enc_r2p[i]`: `[N_{i+1}, K]` nearest pixels of encoder stage `i` for each
    /// level-`i+1` point.
    pub enc_r2p: Vec<Vec<u32>>,
    /// `enc_p2r[i]`: nearest level-`i+1` point of each pixel of encoder stage `i`.
    pub enc_p2r: Vec<Vec<u32>>,
    /// `dec_r2p[j]`: `[N_{3-j}, K]` nearest pixels of decoder stage `j` for each
    /// level-`3-j` point.
    pub dec_r2p: Vec<Vec<u32>>,
    /// `dec_p2r[j]`: nearest level-`3-j` point of each pixel of decoder stage `j`.
    pub dec_p2r: Vec<Vec<u32>>,
}

fn tree(points: &[[f32; 3]]) -> Tree {
    ImmutableKdTree::new_from_slice(points)
}

/// The `k` nearest of `data` (by its tree) for every query, row-major; rows are padded by
/// repeating their last neighbour when `data` has fewer than `k` points.
fn knn(tree: &Tree, n_data: usize, queries: &[[f32; 3]], k: usize) -> Vec<u32> {
    let take = NonZero::new(k.min(n_data).max(1)).expect("k ≥ 1");
    let mut out = Vec::with_capacity(queries.len() * k);
    for q in queries {
        let nn = tree.nearest_n::<SquaredEuclidean>(q, take);
        let mut last = 0u32;
        for n in nn.iter().take(k) {
            last = n.item;
            out.push(last);
        }
        for _ in nn.len()..k {
            out.push(last);
        }
    }
    out
}

fn nearest(tree: &Tree, queries: &[[f32; 3]]) -> Vec<u32> {
    queries
        .iter()
        .map(|q| tree.nearest_one::<SquaredEuclidean>(q).item)
        .collect()
}

impl Pyramid {
    /// Builds the pyramid of a cloud (`xyz`, shuffled order, at least `sizes[0]` points)
    /// against the pixel grids of the 4 encoder and 4 decoder stages.
    pub fn build(
        xyz: &[[f32; 3]],
        sizes: [usize; 5],
        k: usize,
        enc: [&PixelGrid; 4],
        dec: [&PixelGrid; 4],
    ) -> Pyramid {
        use rayon::prelude::*;
        let trees: Vec<Tree> = (0..5)
            .into_par_iter()
            .map(|l| tree(&xyz[..sizes[l]]))
            .collect();
        // 12 independent queries: self-kNN and interpolation per level, then r2p and
        // p2r for each encoder and decoder stage
        let jobs: Vec<(usize, usize)> = (0..4).flat_map(|i| [(0, i), (1, i), (2, i)]).collect();
        let mut out: Vec<(Job, Pair)> = jobs
            .par_iter()
            .map(|&(kind, i)| {
                let r = match kind {
                    0 => (
                        knn(&trees[i], sizes[i], &xyz[..sizes[i]], k),
                        nearest(&trees[i + 1], &xyz[..sizes[i]]),
                    ),
                    1 => {
                        let g = &enc[i];
                        let t = tree(&g.xyz);
                        (
                            knn(&t, g.xyz.len(), &xyz[..sizes[i + 1]], k),
                            nearest(&trees[i + 1], &g.xyz),
                        )
                    }
                    _ => {
                        let g = &dec[i];
                        let t = tree(&g.xyz);
                        (
                            knn(&t, g.xyz.len(), &xyz[..sizes[3 - i]], k),
                            nearest(&trees[3 - i], &g.xyz),
                        )
                    }
                };
                ((kind, i), r)
            })
            .collect();
        out.sort_by_key(|(key, _)| *key);
        let mut neigh = Vec::new();
        let mut interp = Vec::new();
        let mut enc_r2p = Vec::new();
        let mut enc_p2r = Vec::new();
        let mut dec_r2p = Vec::new();
        let mut dec_p2r = Vec::new();
        for ((kind, _), (a, b)) in out {
            match kind {
                0 => {
                    neigh.push(a);
                    interp.push(b);
                }
                1 => {
                    enc_r2p.push(a);
                    enc_p2r.push(b);
                }
                2 => {
                    dec_r2p.push(a);
                    dec_p2r.push(b);
                }
                _ => {}
            }
        }
        Pyramid {
            sizes,
            k,
            neigh,
            interp,
            enc_r2p,
            enc_p2r,
            dec_r2p,
            dec_p2r,
        }
    }

    /// No indices (the dense network needs none).
    pub fn empty(sizes: [usize; 5], k: usize) -> Pyramid {
        Pyramid {
            sizes,
            k,
            neigh: Vec::new(),
            interp: Vec::new(),
            enc_r2p: Vec::new(),
            enc_p2r: Vec::new(),
            dec_r2p: Vec::new(),
            dec_p2r: Vec::new(),
        }
    }

    /// Whether it holds no indices ([`Pyramid::empty`]).
    pub fn is_empty(&self) -> bool {
        self.neigh.is_empty()
    }

    /// `sub[l]`: the neighbour rows of the level-`l+1` points among level `l` (the first
    /// `N_{l+1}` rows of `neigh[l]`), over which the encoder max-pools to sub-sample.
    pub fn sub(&self, l: usize) -> &[u32] {
        &self.neigh[l][..self.sizes[l + 1] * self.k]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(w: usize, h: usize, z: f32) -> PixelGrid {
        PixelGrid {
            width: w,
            height: h,
            xyz: (0..w * h)
                .map(|i| [(i % w) as f32 * 0.1, (i / w) as f32 * 0.1, z])
                .collect(),
        }
    }

    #[test]
    fn hand_made_neighbours() {
        // 16 points on a line x = 0, 0.1, …; levels are prefixes 16, 4, 1, 1, 1.
        let order = [0usize, 5, 10, 15, 1, 2, 3, 4, 6, 7, 8, 9, 11, 12, 13, 14];
        let xyz: Vec<[f32; 3]> = order.iter().map(|&i| [i as f32 * 0.1, 0.0, 1.0]).collect();
        let g = grid(4, 1, 1.0); // pixels at x = 0, .1, .2, .3 (z = 1)
        let grids = [&g, &g, &g, &g];
        let p = Pyramid::build(&xyz, [16, 4, 1, 1, 1], 2, grids, grids);
        // self-kNN of point 0 (x = 0): itself, then x = 0.1 (index 4 in the cloud)
        assert_eq!(&p.neigh[0][0..2], &[0, 4]);
        // point index 1 (x = 0.5): itself and x = 0.4 or 0.6 (cloud 7 or 8) — equal
        // distance; kiddo returns one of them
        assert_eq!(p.neigh[0][2], 1);
        assert!([7, 8].contains(&p.neigh[0][3]));
        // sub rows are the first N_1 = 4 rows
        assert_eq!(p.sub(0).len(), 4 * 2);
        // interp: x = 0.7 (cloud index 9) → nearest of level 1 {0, .5, 1.0, 1.5} is .5 (1)
        assert_eq!(p.interp[0][9], 1);
        // x = 1.4 (cloud 15) → 1.5 (3)
        assert_eq!(p.interp[0][15], 3);
        // r2p of encoder stage 0: level-1 points; point 1 (x = .5) → pixels x = .3, .2
        assert_eq!(&p.enc_r2p[0][2..4], &[3, 2]);
        // p2r of encoder stage 0: pixel x = .2 → nearest level-1 point is x = 0 (index 0)
        assert_eq!(p.enc_p2r[0][2], 0);
        // pixel x = .3 → 0.5 (index 1) at distance .2 vs 0 at .3
        assert_eq!(p.enc_p2r[0][3], 1);
        // decoder stage 0 pairs with level 3 (1 point): every pixel → 0; rows padded
        assert_eq!(p.dec_p2r[0], vec![0; 4]);
        assert_eq!(p.dec_r2p[0].len(), 2);
        // decoder stage 3 pairs with level 0
        assert_eq!(p.dec_r2p[3].len(), 16 * 2);
    }

    #[test]
    fn padding_when_fewer_points_than_k() {
        let xyz: Vec<[f32; 3]> = (0..4).map(|i| [i as f32, 0.0, 1.0]).collect();
        let g = grid(2, 1, 1.0);
        let grids = [&g, &g, &g, &g];
        let p = Pyramid::build(&xyz, [4, 1, 1, 1, 1], 8, grids, grids);
        assert_eq!(p.neigh[0].len(), 4 * 8);
        assert_eq!(&p.neigh[0][..8], &[0, 1, 2, 3, 3, 3, 3, 3]);
        assert_eq!(p.enc_r2p[0].len(), 8);
    }
}
