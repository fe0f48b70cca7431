//! Seeding: counter-based hashes of a seed and integer coordinates, and the seeded
//! generators built on them, shared by the simulator, the training loader, compositing
//! and the statistics. A value depends only on its seed and coordinates, so work can be
//! split over threads and shards and resumed with the same bytes.

use rand::SeedableRng;

/// SplitMix64 finaliser: a well-mixed 64-bit hash of `x`.
#[inline]
pub fn mix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// Hash of a seed and a list of integers.
#[inline]
pub fn hash(seed: u64, parts: &[u64]) -> u64 {
    let mut h = mix64(seed);
    for &p in parts {
        h = mix64(h ^ p.wrapping_mul(0xD6E8_FEB8_6659_FD93));
    }
    h
}

/// A uniform draw in [0, 1) from a hash.
#[inline]
pub fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A ChaCha8 generator seeded by [`hash`] of `seed` and `parts`.
pub fn rng(seed: u64, parts: &[u64]) -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(hash(seed, parts))
}
