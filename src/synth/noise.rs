//! Deterministic, counter-based randomness for the simulator: integer hashing,
//! per-pixel uniform and normal draws, and 2-D / 3-D value noise with fractal sums.
//!
//! Nothing here has state: a value depends only on its seed and coordinates, so pixels
//! can be computed in any order, on any number of threads, and a killed run resumes
//! with the same bytes.

pub use crate::seed::{hash, mix64, unit};

/// A standard normal draw from two hashes (Box–Muller).
#[inline]
pub fn normal(h1: u64, h2: u64) -> f64 {
    let u1 = unit(h1).max(1e-300);
    let u2 = unit(h2);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[inline]
fn smooth(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

#[inline]
fn lattice3(seed: u64, x: i64, y: i64, z: i64) -> f64 {
    unit(hash(seed, &[x as u64, y as u64, z as u64]))
}

/// 3-D value noise in [0, 1], smooth, period-free, features of size 1.
pub fn value3(seed: u64, x: f64, y: f64, z: f64) -> f64 {
    let (xf, yf, zf) = (x.floor(), y.floor(), z.floor());
    let (xi, yi, zi) = (xf as i64, yf as i64, zf as i64);
    let (tx, ty, tz) = (smooth(x - xf), smooth(y - yf), smooth(z - zf));
    let mut c = [0.0; 8];
    for (k, v) in c.iter_mut().enumerate() {
        *v = lattice3(
            seed,
            xi + (k & 1) as i64,
            yi + ((k >> 1) & 1) as i64,
            zi + ((k >> 2) & 1) as i64,
        );
    }
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let x00 = lerp(c[0], c[1], tx);
    let x10 = lerp(c[2], c[3], tx);
    let x01 = lerp(c[4], c[5], tx);
    let x11 = lerp(c[6], c[7], tx);
    lerp(lerp(x00, x10, ty), lerp(x01, x11, ty), tz)
}

/// Fractal (fBm) 3-D value noise in [0, 1]: `octaves` octaves, each twice the frequency
/// and `gain` times the amplitude of the last, normalised.
pub fn fbm3(seed: u64, x: f64, y: f64, z: f64, octaves: u32, gain: f64) -> f64 {
    let (mut sum, mut amp, mut norm, mut f) = (0.0, 1.0, 0.0, 1.0);
    for o in 0..octaves {
        sum += amp * value3(seed.wrapping_add(u64::from(o) * 7919), x * f, y * f, z * f);
        norm += amp;
        amp *= gain;
        f *= 2.0;
    }
    sum / norm
}

/// 2-D value noise in [0, 1], smooth, features of size 1 (4 lattice hashes).
pub fn value2(seed: u64, x: f64, y: f64) -> f64 {
    let (xf, yf) = (x.floor(), y.floor());
    let (xi, yi) = (xf as i64, yf as i64);
    let (tx, ty) = (smooth(x - xf), smooth(y - yf));
    let l = |dx: i64, dy: i64| unit(hash(seed, &[(xi + dx) as u64, (yi + dy) as u64]));
    let (c00, c10, c01, c11) = (l(0, 0), l(1, 0), l(0, 1), l(1, 1));
    let a = c00 + (c10 - c00) * tx;
    let b = c01 + (c11 - c01) * tx;
    a + (b - a) * ty
}

/// Fractal 2-D value noise in [0, 1].
pub fn fbm2(seed: u64, x: f64, y: f64, octaves: u32, gain: f64) -> f64 {
    let (mut sum, mut amp, mut norm, mut f) = (0.0, 1.0, 0.0, 1.0);
    for o in 0..octaves {
        sum += amp * value2(seed.wrapping_add(u64::from(o) * 7919), x * f, y * f);
        norm += amp;
        amp *= gain;
        f *= 2.0;
    }
    sum / norm
}

/// An approximately standard normal draw from one hash: the Irwin–Hall sum of four
/// 16-bit uniforms, rescaled to unit variance (bounded at ±3.46σ; cheap enough for
/// per-pixel sensor noise).
#[inline]
pub fn normal_fast(h: u64) -> f64 {
    let s = (h & 0xFFFF) + ((h >> 16) & 0xFFFF) + ((h >> 32) & 0xFFFF) + (h >> 48);
    // mean 4·32767.5, variance 4·(65536² − 1)/12
    (s as f64 - 131_070.0) / 37_837.23
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_deterministic_bounded_and_smooth() {
        for i in 0..500 {
            let x = i as f64 * 0.173;
            let v = fbm3(3, x, -x * 0.5, 2.0, 4, 0.5);
            assert!((0.0..=1.0).contains(&v));
            assert_eq!(v, fbm3(3, x, -x * 0.5, 2.0, 4, 0.5));
            let w = value3(9, x, 1.0, 1.0);
            let w2 = value3(9, x + 1e-4, 1.0, 1.0);
            assert!((w - w2).abs() < 1e-3);
        }
        assert_ne!(
            fbm3(1, 0.3, 0.2, 0.1, 3, 0.5),
            fbm3(2, 0.3, 0.2, 0.1, 3, 0.5)
        );
    }

    #[test]
    fn fast_normal_has_unit_moments() {
        let n = 50_000u64;
        let (mut s, mut s2) = (0.0, 0.0);
        for i in 0..n {
            let z = normal_fast(hash(8, &[i]));
            s += z;
            s2 += z * z;
        }
        assert!((s / n as f64).abs() < 0.02);
        assert!((s2 / n as f64 - 1.0).abs() < 0.03);
        assert!((0.0..=1.0).contains(&value2(1, 0.3, 7.7)));
    }

    #[test]
    fn draws_have_the_right_moments() {
        let n = 20_000;
        let (mut s, mut s2, mut u) = (0.0, 0.0, 0.0);
        for i in 0..n {
            let z = normal(hash(5, &[i, 0]), hash(5, &[i, 1]));
            s += z;
            s2 += z * z;
            u += unit(hash(6, &[i]));
        }
        let n = n as f64;
        assert!((s / n).abs() < 0.03);
        assert!((s2 / n - 1.0).abs() < 0.05);
        assert!((u / n - 0.5).abs() < 0.01);
    }
}
