//! Aerosol physics: a non-uniform 3-D extinction field (steam plumes modulated by
//! fractal noise), optical depth by ray marching, the scattering model for RGB, and an
//! active-IR stereo depth sensor under scattering.
//!
//! Every parameter lives in [`AerosolParams`], recorded in `<dataset>/aerosol_params.json`
//! and settable from `ra6d synth --params FILE` or a flag. Lengths of the field are in
//! metres (extinction coefficients in 1/m); image-space lengths in pixels; depth in mm.

use super::noise;
use crate::camera::Intrinsics;
use crate::error::FieldError;
use crate::image::ImageSize;
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// All parameters of the aerosol simulation (see docs/synthetic-benchmark.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AerosolParams {
    /// Global density multiplier applied to every frame's level (`--density`).
    pub density: f64,
    /// Smallest per-frame level (drawn log-uniformly between min and max).
    pub level_min: f64,
    /// Largest per-frame level.
    pub level_max: f64,
    /// Fewest steam plumes per frame.
    pub plumes_min: u32,
    /// Most steam plumes per frame.
    pub plumes_max: u32,
    /// Extinction coefficient at a plume's core at level 1 (1/m).
    pub plume_extinction: f64,
    /// Plume radius at its source (m).
    pub plume_radius: f64,
    /// Radius growth per unit of rise (m per m).
    pub plume_spread: f64,
    /// Height a plume rises to (m).
    pub plume_rise: f64,
    /// Lateral drift of a plume per metre of rise (standard deviation).
    pub plume_drift: f64,
    /// Uniform haze extinction at level 1 (1/m), filling the room.
    pub background_extinction: f64,
    /// Feature size of the fractal modulation (m).
    pub noise_scale: f64,
    /// Octaves of the fractal modulation.
    pub noise_octaves: u32,
    /// Modulation depth in [0, 1] (0: smooth plumes, 1: fully broken up).
    pub noise_amount: f64,
    /// Voxel size of the precomputed field (m).
    pub voxel: f64,
    /// Ray-marching steps from the camera to the frame's far depth.
    pub march_steps: u32,
    /// Airlight colour in [0, 1] (bright: steam scatters the room light).
    pub airlight: [f64; 3],
    /// Relative spatial variation of the airlight.
    pub airlight_variation: f64,
    /// Forward-scatter blur radius (px) reached as transmission goes to 0.
    pub scatter_blur: f64,
    /// Sensor noise of the 8-bit RGB images (standard deviation, both conditions).
    pub rgb_noise: f64,
    /// Stereo baseline (mm), D435: 50.
    pub baseline_mm: f64,
    /// Subpixel disparity accuracy (px), D435: 0.08–0.1.
    pub subpixel: f64,
    /// Nearest valid depth (mm).
    pub min_range_mm: f64,
    /// Farthest valid depth (mm).
    pub max_range_mm: f64,
    /// Probability of a clean-air hole on specular metal (coherent patches).
    pub clean_metal_dropout: f64,
    /// Optical depth at which the aerosol dropout probability reaches 1 − 1/e.
    pub dropout_tau: f64,
    /// Size of the coherent dropout patches (px).
    pub dropout_patch: f64,
    /// Factor on dropout and extra noise for metal surfaces.
    pub metal_factor: f64,
    /// Extra depth noise per unit optical depth (mm).
    pub tau_noise_mm: f64,
    /// Accumulated optical depth at which the medium itself returns the pattern.
    pub return_tau: f64,
    /// Largest probability of a medium return (reached when τ ≫ `return_tau`).
    pub return_probability: f64,
}

impl Default for AerosolParams {
    fn default() -> Self {
        AerosolParams {
            density: 1.0,
            level_min: 0.1,
            level_max: 0.6,
            plumes_min: 2,
            plumes_max: 4,
            plume_extinction: 4.0,
            plume_radius: 0.07,
            plume_spread: 0.075,
            plume_rise: 1.0,
            plume_drift: 0.35,
            background_extinction: 0.6,
            noise_scale: 0.12,
            noise_octaves: 3,
            noise_amount: 0.6,
            voxel: 0.04,
            march_steps: 64,
            airlight: [0.93, 0.94, 0.96],
            airlight_variation: 0.05,
            scatter_blur: 5.0,
            rgb_noise: 1.2,
            baseline_mm: 50.0,
            subpixel: 0.08,
            min_range_mm: 200.0,
            max_range_mm: 10_000.0,
            clean_metal_dropout: 0.04,
            dropout_tau: 1.2,
            dropout_patch: 20.0,
            metal_factor: 2.0,
            tau_noise_mm: 6.0,
            return_tau: 0.7,
            return_probability: 0.35,
        }
    }
}

impl AerosolParams {
    /// Checks ranges; the error names the field.
    pub fn check(&self) -> Result<(), FieldError> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(FieldError::new(
                    name,
                    format!("expected a positive number, got {v}"),
                ))
            }
        };
        let nonneg = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(FieldError::new(
                    name,
                    format!("expected a number ≥ 0, got {v}"),
                ))
            }
        };
        nonneg("density", self.density)?;
        pos("level_min", self.level_min)?;
        pos("level_max", self.level_max)?;
        if self.level_max < self.level_min {
            return Err(FieldError::new("level_max", "must be ≥ level_min"));
        }
        if self.plumes_max < self.plumes_min {
            return Err(FieldError::new("plumes_max", "must be ≥ plumes_min"));
        }
        for (n, v) in [
            ("plume_extinction", self.plume_extinction),
            ("plume_spread", self.plume_spread),
            ("plume_drift", self.plume_drift),
            ("background_extinction", self.background_extinction),
            ("scatter_blur", self.scatter_blur),
            ("rgb_noise", self.rgb_noise),
            ("tau_noise_mm", self.tau_noise_mm),
            ("clean_metal_dropout", self.clean_metal_dropout),
            ("return_probability", self.return_probability),
            ("airlight_variation", self.airlight_variation),
        ] {
            nonneg(n, v)?;
        }
        for (n, v) in [
            ("plume_radius", self.plume_radius),
            ("plume_rise", self.plume_rise),
            ("noise_scale", self.noise_scale),
            ("voxel", self.voxel),
            ("baseline_mm", self.baseline_mm),
            ("subpixel", self.subpixel),
            ("min_range_mm", self.min_range_mm),
            ("max_range_mm", self.max_range_mm),
            ("dropout_tau", self.dropout_tau),
            ("dropout_patch", self.dropout_patch),
            ("metal_factor", self.metal_factor),
            ("return_tau", self.return_tau),
        ] {
            pos(n, v)?;
        }
        if !(0.0..=1.0).contains(&self.noise_amount) {
            return Err(FieldError::new(
                "noise_amount",
                format!("expected a value in [0, 1], got {}", self.noise_amount),
            ));
        }
        if self.march_steps == 0 || self.march_steps > 1024 {
            return Err(FieldError::new("march_steps", "expected 1..=1024"));
        }
        if self.airlight.iter().any(|a| !(0.0..=1.0).contains(a)) {
            return Err(FieldError::new(
                "airlight",
                "expected three values in [0, 1]",
            ));
        }
        Ok(())
    }
}

/// One steam plume: a chain of anisotropic Gaussian blobs rising from a source.
#[derive(Debug, Clone, PartialEq)]
struct Blob {
    centre: Vector3<f64>,
    axis: Vector3<f64>,
    sigma: f64,
    amplitude: f64,
}

/// The extinction field of one frame, precomputed on a voxel grid (world frame, m).
#[derive(Debug, Clone)]
pub struct DensityField {
    origin: Vector3<f64>,
    voxel: f64,
    dims: [usize; 3],
    values: Vec<f32>,
    /// Extinction outside the grid (1/m).
    outside: f64,
}

/// Axis-aligned region of the room the field covers (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Region {
    /// Lower corner.
    pub min: [f64; 3],
    /// Upper corner.
    pub max: [f64; 3],
}

impl DensityField {
    /// Builds the field for one frame: `level` scales it, `seed` draws the plumes and
    /// the noise, `focus` (m, world) is where plumes gather (the object), `camera` the
    /// camera centre (some plumes rise between camera and object).
    pub fn new(
        p: &AerosolParams,
        level: f64,
        seed: u64,
        region: Region,
        focus: Vector3<f64>,
        camera: Vector3<f64>,
    ) -> Self {
        let n_plumes = p.plumes_min
            + (noise::hash(seed, &[1]) % u64::from(p.plumes_max - p.plumes_min + 1)) as u32;
        // each plume's blobs and the box (m) outside which they add nothing
        let mut plumes: Vec<(Vec<Blob>, [f64; 3], [f64; 3])> = Vec::new();
        for k in 0..u64::from(n_plumes) {
            let mut blobs = Vec::new();
            let r = |j: u64| noise::unit(noise::hash(seed, &[2, k, j]));
            let g = |j: u64| {
                noise::normal(noise::hash(seed, &[3, k, j]), noise::hash(seed, &[4, k, j]))
            };
            // source on the floor: half of them on the line of sight, the rest around
            let along = r(0);
            let base = if r(1) < 0.5 {
                focus + (camera - focus) * (0.2 + 0.6 * along)
            } else {
                focus + Vector3::new(g(0), g(1), 0.0) * 0.35
            };
            let source = Vector3::new(base.x + 0.08 * g(2), base.y + 0.08 * g(3), 0.0);
            let dir = Vector3::new(p.plume_drift * g(4), p.plume_drift * g(5), 1.0).normalize();
            let strength = 0.5 + r(6);
            let m = 12;
            for j in 0..m {
                let s = p.plume_rise * (j as f64 + 0.5) / m as f64;
                let wobble = Vector3::new(g(10 + j), g(40 + j), 0.0) * 0.03;
                let sigma =
                    p.plume_radius * (1.0 + p.plume_spread * s / p.plume_radius.max(1e-6) * 0.15);
                blobs.push(Blob {
                    centre: source + dir * s + wobble,
                    axis: dir,
                    sigma,
                    amplitude: p.plume_extinction * strength * (p.plume_radius / sigma).powi(2),
                });
            }
            let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
            for b in &blobs {
                // exp(−e) < e^−12 beyond 5·1.5σ along the axis, 5σ across
                let r = 7.5 * b.sigma;
                for a in 0..3 {
                    lo[a] = lo[a].min(b.centre[a] - r);
                    hi[a] = hi[a].max(b.centre[a] + r);
                }
            }
            plumes.push((blobs, lo, hi));
        }
        let voxel = p.voxel;
        let origin = Vector3::from(region.min);
        let dims = [0, 1, 2]
            .map(|k| (((region.max[k] - region.min[k]) / voxel).ceil() as usize).max(1) + 1);
        let nsx = dims[0];
        let nsy = dims[1];
        let bg = p.background_extinction;
        let noise_seed = noise::hash(seed, &[9]);
        let values: Vec<f32> = (0..dims[0] * dims[1] * dims[2])
            .into_par_iter()
            .map(|i| {
                let (x, y, z) = (i % nsx, (i / nsx) % nsy, i / (nsx * nsy));
                let q = origin + Vector3::new(x as f64, y as f64, z as f64) * voxel;
                let mut plume = 0.0;
                let inside =
                    |lo: &[f64; 3], hi: &[f64; 3]| (0..3).all(|a| q[a] >= lo[a] && q[a] <= hi[a]);
                for b in plumes
                    .iter()
                    .filter(|pl| inside(&pl.1, &pl.2))
                    .flat_map(|pl| pl.0.iter())
                {
                    let d = q - b.centre;
                    let par = d.dot(&b.axis);
                    let perp2 = (d - b.axis * par).norm_squared();
                    let e = 0.5
                        * (perp2 / (b.sigma * b.sigma) + par * par / (2.25 * b.sigma * b.sigma));
                    if e < 12.0 {
                        plume += b.amplitude * (-e).exp();
                    }
                }
                let n = noise::fbm3(
                    noise_seed,
                    q.x / p.noise_scale,
                    q.y / p.noise_scale,
                    q.z / p.noise_scale,
                    p.noise_octaves,
                    0.5,
                );
                let modulation = (1.0 - p.noise_amount) + p.noise_amount * 2.0 * n;
                (level * (bg + plume) * modulation).max(0.0) as f32
            })
            .collect();
        DensityField {
            origin,
            voxel,
            dims,
            values,
            outside: level * bg,
        }
    }

    /// Extinction (1/m) at a world point (m), trilinear between voxels.
    pub fn at(&self, q: &Vector3<f64>) -> f64 {
        let f = (q - self.origin) / self.voxel;
        let mut i = [0usize; 3];
        let mut t = [0.0; 3];
        for k in 0..3 {
            if !(f[k] >= 0.0 && f[k] < (self.dims[k] - 1) as f64) {
                return self.outside;
            }
            i[k] = f[k] as usize;
            t[k] = f[k] - i[k] as f64;
        }
        let idx = |x: usize, y: usize, z: usize| (z * self.dims[1] + y) * self.dims[0] + x;
        let v = |dx: usize, dy: usize, dz: usize| {
            f64::from(self.values[idx(i[0] + dx, i[1] + dy, i[2] + dz)])
        };
        let l = |a: f64, b: f64, s: f64| a + (b - a) * s;
        let x00 = l(v(0, 0, 0), v(1, 0, 0), t[0]);
        let x10 = l(v(0, 1, 0), v(1, 1, 0), t[0]);
        let x01 = l(v(0, 0, 1), v(1, 0, 1), t[0]);
        let x11 = l(v(0, 1, 1), v(1, 1, 1), t[0]);
        l(l(x00, x10, t[1]), l(x01, x11, t[1]), t[2])
    }
}

/// Optical depth of each pixel and where the medium would return the IR pattern.
#[derive(Debug, Clone)]
pub struct OpticalDepth {
    /// τ from the camera to the surface (to the far plane where nothing was hit).
    pub tau: Vec<f32>,
    /// Camera-frame z (mm) where the accumulated τ first exceeds
    /// [`AerosolParams::return_tau`]; 0 if it never does before the surface.
    pub return_z: Vec<f32>,
}

/// Pixels between the coarse rays of [`optical_depth`].
pub const RAY_STRIDE: usize = 4;

/// Optical depth of every pixel. Rays are marched on a coarse grid (every
/// [`RAY_STRIDE`] pixels) from the camera to the frame's far depth, keeping the
/// cumulative τ at `march_steps` depths; a pixel's τ is that cumulative τ at its own
/// depth, interpolated between the four surrounding rays (the field varies over
/// centimetres, the rays 4 px apart are millimetres apart, and every pixel still
/// integrates exactly to its own surface). `depth` is camera z (mm, 0 = nothing hit:
/// integrated to the far depth); `cam_rot` maps camera axes to world axes and
/// `cam_centre_m` is the camera centre in world metres.
pub fn optical_depth(
    field: &DensityField,
    p: &AerosolParams,
    k: &Intrinsics,
    size: ImageSize,
    depth: &[f32],
    cam_rot: &nalgebra::Matrix3<f64>,
    cam_centre_m: &Vector3<f64>,
) -> OpticalDepth {
    let (w, h) = (size.width, size.height);
    let far = depth.iter().copied().fold(0.0f32, f32::max);
    let z_far = if far > 0.0 {
        f64::from(far)
    } else {
        p.max_range_mm.min(4000.0)
    };
    let z_far = z_far.max(1.0);
    let ns = p.march_steps as usize;
    let (gw, gh) = ((w - 1) / RAY_STRIDE + 2, (h - 1) / RAY_STRIDE + 2);
    let dz = z_far / ns as f64;
    let cum: Vec<f32> = (0..gw * gh)
        .into_par_iter()
        .flat_map_iter(|r| {
            let (u, v) = (
                ((r % gw) * RAY_STRIDE) as f64,
                ((r / gw) * RAY_STRIDE) as f64,
            );
            // world displacement (m) per mm of camera z along this ray
            let d = cam_rot * Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0) / 1000.0;
            let ds = d.norm() * dz;
            let mut acc = 0.0f64;
            let mut out = Vec::with_capacity(ns + 1);
            out.push(0.0f32);
            for s in 0..ns {
                let z = (s as f64 + 0.5) * dz;
                acc += field.at(&(cam_centre_m + d * z)) * ds;
                out.push(acc as f32);
            }
            out.into_iter()
        })
        .collect();
    let rt = p.return_tau as f32;
    let (tau, ret): (Vec<f32>, Vec<f32>) = (0..size.area())
        .into_par_iter()
        .map(|i| {
            let (u, v) = (i % w, i / w);
            let z = if depth[i] > 0.0 {
                f64::from(depth[i])
            } else {
                z_far
            };
            let (gu, gv) = (u / RAY_STRIDE, v / RAY_STRIDE);
            let (fu, fv) = (
                (u % RAY_STRIDE) as f32 / RAY_STRIDE as f32,
                (v % RAY_STRIDE) as f32 / RAY_STRIDE as f32,
            );
            let rays = [
                (gv * gw + gu, (1.0 - fu) * (1.0 - fv)),
                (gv * gw + gu + 1, fu * (1.0 - fv)),
                ((gv + 1) * gw + gu, (1.0 - fu) * fv),
                ((gv + 1) * gw + gu + 1, fu * fv),
            ];
            let blended = |kk: usize| -> f32 {
                rays.iter()
                    .map(|&(r, wt)| wt * cum[r * (ns + 1) + kk])
                    .sum()
            };
            let kf = (z / dz).min(ns as f64);
            let k0 = (kf.floor() as usize).min(ns - 1);
            let f = (kf - k0 as f64) as f32;
            let (a, b) = (blended(k0), blended(k0 + 1));
            let t = a + (b - a) * f;
            let mut rz = 0.0f32;
            if t >= rt {
                // first k with blended(k + 1) ≥ rt (blended is non-decreasing)
                let (mut lo, mut hi) = (0usize, k0);
                while lo < hi {
                    let mid = (lo + hi) / 2;
                    if blended(mid + 1) >= rt {
                        hi = mid;
                    } else {
                        lo = mid + 1;
                    }
                }
                let (c0, c1) = (blended(lo), blended(lo + 1));
                let frac = if c1 > c0 {
                    ((rt - c0) / (c1 - c0)).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                rz = ((lo as f64 + f64::from(frac)) * dz).min(z) as f32;
            }
            (t, rz)
        })
        .unzip();
    OpticalDepth { tau, return_z: ret }
}

/// Box filter of radius `r` along each row (running sums, clamped window at the edges).
fn box_rows(src: &[[f32; 3]], w: usize, r: usize) -> Vec<[f32; 3]> {
    let mut out = vec![[0.0f32; 3]; src.len()];
    out.par_chunks_mut(w)
        .zip(src.par_chunks(w))
        .for_each(|(row, line)| {
            let mut prefix = vec![[0.0f64; 3]; w + 1];
            for (u, px) in line.iter().enumerate() {
                for c in 0..3 {
                    prefix[u + 1][c] = prefix[u][c] + f64::from(px[c]);
                }
            }
            for (u, o) in row.iter_mut().enumerate() {
                let lo = u.saturating_sub(r);
                let hi = (u + r).min(w - 1);
                let n = (hi - lo + 1) as f64;
                *o = [0, 1, 2].map(|c| ((prefix[hi + 1][c] - prefix[lo][c]) / n) as f32);
            }
        });
    out
}

fn transpose(src: &[[f32; 3]], w: usize, h: usize) -> Vec<[f32; 3]> {
    let mut out = vec![[0.0; 3]; w * h];
    for v in 0..h {
        for u in 0..w {
            out[u * h + v] = src[v * w + u];
        }
    }
    out
}

/// Separable box blur of an RGB float image (radius in px), run twice (≈ Gaussian).
pub fn blur(img: &[[f32; 3]], size: ImageSize, radius: usize) -> Vec<[f32; 3]> {
    if radius == 0 {
        return img.to_vec();
    }
    let (w, h) = (size.width, size.height);
    let mut cur = img.to_vec();
    for _ in 0..2 {
        let rows = box_rows(&cur, w, radius);
        let cols = box_rows(&transpose(&rows, w, h), h, radius);
        cur = transpose(&cols, h, w);
    }
    cur
}

/// 8-bit image from linear [0, 1] values plus seeded Gaussian sensor noise.
pub fn quantize_rgb(img: &[[f32; 3]], noise_sigma: f64, seed: u64) -> Vec<u8> {
    img.par_iter()
        .enumerate()
        .flat_map_iter(|(i, px)| {
            let i = i as u64;
            (0..3u64).map(move |c| {
                let n = noise::normal_fast(noise::hash(seed, &[i, c]));
                (f64::from(px[c as usize]) * 255.0 + noise_sigma * n)
                    .round()
                    .clamp(0.0, 255.0) as u8
            })
        })
        .collect()
}

/// The aerosol RGB: forward-scatter blur growing with 1 − t, then I = J·t + A·(1 − t).
pub fn hazy_rgb(
    clean: &[[f32; 3]],
    tau: &[f32],
    size: ImageSize,
    p: &AerosolParams,
    seed: u64,
) -> Vec<[f32; 3]> {
    let radius = p.scatter_blur.round() as usize;
    let blurred = blur(clean, size, radius);
    let w = size.width;
    let aseed = noise::hash(seed, &[77]);
    (0..size.area())
        .into_par_iter()
        .map(|i| {
            let t = (-f64::from(tau[i])).exp();
            let (u, v) = ((i % w) as f64, (i / w) as f64);
            let var = 1.0
                + p.airlight_variation
                    * 2.0
                    * (noise::fbm2(aseed, u / 120.0, v / 120.0, 3, 0.5) - 0.5);
            let wgt = (1.0 - t).clamp(0.0, 1.0);
            [0, 1, 2].map(|c| {
                let j = f64::from(clean[i][c]) * (1.0 - wgt) + f64::from(blurred[i][c]) * wgt;
                let a = (p.airlight[c] * var).min(1.0);
                (j * t + a * (1.0 - t)) as f32
            })
        })
        .collect()
}

/// Pixels the second imager / projector (at +baseline along camera x) cannot see: the
/// segment from the surface point to the emitter stays on the pixel's row; walk it and
/// test it against the depth buffer.
pub fn projector_shadows(
    depth: &[f32],
    k: &Intrinsics,
    size: ImageSize,
    baseline_mm: f64,
) -> Vec<bool> {
    let w = size.width;
    let max_walk = 160usize;
    let row_near: Vec<f32> = depth
        .chunks(w)
        .map(|r| {
            r.iter()
                .copied()
                .filter(|d| *d > 0.0)
                .fold(f32::INFINITY, f32::min)
        })
        .collect();
    (0..size.area())
        .into_par_iter()
        .map(|i| {
            let z = f64::from(depth[i]);
            if z <= 0.0 {
                return false;
            }
            let (u, v) = (i % w, i / w);
            // an occluder nearer than the row's nearest depth cannot exist: the shadow
            // is at most f·B·(1/z_near − 1/z) px wide
            let z_near = f64::from(row_near[v]);
            let reach = (k.fx * baseline_mm * (1.0 / z_near - 1.0 / z))
                .ceil()
                .max(0.0) as usize
                + 2;
            let p = k.back_project(u as f64, v as f64, z);
            let row = &depth[v * w..(v + 1) * w];
            for du in 1..=max_walk.min(reach) {
                let uu = u + du;
                if uu >= w {
                    break;
                }
                let a = (uu as f64 - k.cx) / k.fx;
                let denom = baseline_mm - p.x + a * p.z;
                if denom.abs() < 1e-9 {
                    break;
                }
                let s = (a * p.z - p.x) / denom;
                if !(0.0..1.0).contains(&s) {
                    break;
                }
                let zr = p.z * (1.0 - s);
                let zb = f64::from(row[uu]);
                if zb > 0.0 && zb < zr - 2.0 - 0.005 * zr {
                    return true;
                }
            }
            false
        })
        .collect()
}

/// Standard deviation of clean active-stereo depth noise at depth `z_mm`:
/// σ = z²·subpixel / (f·B).
pub fn stereo_sigma_mm(z_mm: f64, fx: f64, p: &AerosolParams) -> f64 {
    z_mm * z_mm * p.subpixel / (fx * p.baseline_mm)
}

/// Everything the depth sensor model needs about one frame.
#[derive(Debug, Clone, Copy)]
pub struct SensorInput<'a> {
    /// True camera z (mm; 0 = nothing).
    pub depth: &'a [f32],
    /// Material code per pixel.
    pub material: &'a [u8],
    /// Projector shadow per pixel.
    pub shadow: &'a [bool],
    /// Optical depth per pixel (`None`: clean air).
    pub optical: Option<&'a OpticalDepth>,
}

/// Two-octave value noise is ≈ N(0.5, 0.159²): map it through a logistic CDF so that a
/// threshold p drops about a fraction p of the pixels, in coherent patches.
fn spread(n: f64) -> f64 {
    1.0 / (1.0 + (-1.702 * (n - 0.5) / 0.159).exp())
}

/// Seeds of the coherent noise fields of one frame's depth sensor.
#[derive(Debug, Clone, Copy)]
struct DepthSeeds {
    pixel: u64,
    patch: u64,
    ret: u64,
}

impl DepthSeeds {
    fn new(seed: u64) -> Self {
        DepthSeeds {
            pixel: seed,
            patch: noise::hash(seed, &[101]),
            ret: noise::hash(seed, &[102]),
        }
    }

    /// The dropout patch value in [0, 1] at a pixel (coherent over `dropout_patch` px).
    fn patch(&self, u: f64, v: f64, p: &AerosolParams) -> f64 {
        spread(noise::fbm2(
            self.patch,
            u / p.dropout_patch,
            v / p.dropout_patch,
            2,
            0.5,
        ))
    }

    fn gauss(&self, i: usize) -> f64 {
        noise::normal_fast(noise::hash(self.pixel, &[i as u64]))
    }
}

/// What the aerosol does to one depth reading of true depth `z` (mm) at pixel (u, v):
/// `None` = dropped (τ-driven coherent dropout), else the measured depth (mm, before
/// range checks): a return from the medium where τ has crossed `return_tau`, or the
/// surface with the aerosol's extra noise. `clean_sigma` is the sensor's own noise at
/// `z` (0 for a real depth that already carries it); `mf` the metal factor (1: none).
#[allow(clippy::too_many_arguments)]
fn aerosol_reading(
    z: f64,
    tau: f64,
    return_z: f64,
    mf: f64,
    drop_floor: f64,
    (u, v, i): (f64, f64, usize),
    seeds: &DepthSeeds,
    k: &Intrinsics,
    p: &AerosolParams,
    clean_sigma: f64,
) -> Option<f64> {
    let patch = seeds.patch(u, v, p);
    let gauss = seeds.gauss(i);
    let p_drop = 1.0 - (-(tau / p.dropout_tau).powf(1.5) * mf).exp();
    if patch < p_drop.max(drop_floor) {
        return None;
    }
    if return_z > 0.0 {
        let p_ret = p.return_probability * (1.0 - (-(tau - p.return_tau).max(0.0) * 1.5).exp());
        let r = spread(noise::fbm2(
            seeds.ret,
            u / (0.7 * p.dropout_patch),
            v / (0.7 * p.dropout_patch),
            2,
            0.5,
        ));
        if r < p_ret {
            let s_ret = stereo_sigma_mm(return_z, k.fx, p) * 3.0;
            return Some(return_z + s_ret * gauss);
        }
    }
    let sigma = stereo_sigma_mm(z, k.fx, p);
    Some(z + (clean_sigma + sigma * tau + p.tau_noise_mm * tau * mf) * gauss)
}

/// The 16-bit depth (1 mm units; 0 = no reading) a D435-like sensor returns.
pub fn sensor_depth(
    input: &SensorInput<'_>,
    k: &Intrinsics,
    size: ImageSize,
    p: &AerosolParams,
    seed: u64,
) -> Vec<u16> {
    let w = size.width;
    let metal = super::render::MaterialKind::Metal.code();
    let seeds = DepthSeeds::new(seed);
    (0..size.area())
        .into_par_iter()
        .map(|i| {
            let z = f64::from(input.depth[i]);
            if z <= 0.0 || input.shadow[i] {
                return 0;
            }
            let (u, v) = ((i % w) as f64, (i / w) as f64);
            let is_metal = input.material[i] == metal;
            let sigma = stereo_sigma_mm(z, k.fx, p);
            let zm = match input.optical {
                None => {
                    if is_metal && seeds.patch(u, v, p) < p.clean_metal_dropout {
                        return 0;
                    }
                    z + sigma * seeds.gauss(i)
                }
                Some(o) => {
                    let mf = if is_metal { p.metal_factor } else { 1.0 };
                    let floor = if is_metal { p.clean_metal_dropout } else { 0.0 };
                    match aerosol_reading(
                        z,
                        f64::from(o.tau[i]),
                        f64::from(o.return_z[i]),
                        mf,
                        floor,
                        (u, v, i),
                        &seeds,
                        k,
                        p,
                        sigma,
                    ) {
                        None => return 0,
                        Some(zm) => zm,
                    }
                }
            };
            let zm = zm.round();
            if zm < p.min_range_mm || zm > p.max_range_mm {
                0
            } else {
                zm.min(65535.0) as u16
            }
        })
        .collect()
}

/// The aerosol's degradation of a *real* depth map (mm, 0 = no reading): τ-driven
/// coherent dropout, too-near returns from the medium and the aerosol's extra noise —
/// and nothing else: the real depth already carries its sensor's own noise, holes and
/// shadows, so holes stay holes and no second dose of clean noise (nor a metal term) is
/// added. Returns mm, 0 = no reading.
pub fn degrade_real_depth(
    depth_mm: &[f32],
    optical: &OpticalDepth,
    k: &Intrinsics,
    size: ImageSize,
    p: &AerosolParams,
    seed: u64,
) -> Vec<f32> {
    let w = size.width;
    let seeds = DepthSeeds::new(seed);
    (0..size.area())
        .into_par_iter()
        .map(|i| {
            let z = f64::from(depth_mm[i]);
            if z <= 0.0 {
                return 0.0;
            }
            let (u, v) = ((i % w) as f64, (i / w) as f64);
            match aerosol_reading(
                z,
                f64::from(optical.tau[i]),
                f64::from(optical.return_z[i]),
                1.0,
                0.0,
                (u, v, i),
                &seeds,
                k,
                p,
                0.0,
            ) {
                Some(zm) if zm >= p.min_range_mm && zm <= p.max_range_mm => zm as f32,
                _ => 0.0,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_check_and_round_trip() {
        let p = AerosolParams::default();
        p.check().unwrap();
        let s = serde_json::to_string(&p).unwrap();
        assert_eq!(serde_json::from_str::<AerosolParams>(&s).unwrap(), p);
        let bad: Result<AerosolParams, _> = serde_json::from_str("{\"densty\": 1}");
        assert!(bad.is_err());
        let mut q = p.clone();
        q.noise_amount = 2.0;
        assert_eq!(q.check().unwrap_err().field, "noise_amount");
    }

    #[test]
    fn stereo_noise_matches_the_d435_formula() {
        let p = AerosolParams::default();
        // z = 1 m, f = 615 px, B = 50 mm, subpixel 0.08: 1e6·0.08 / (615·50) = 2.6016 mm
        assert!((stereo_sigma_mm(1000.0, 615.0, &p) - 2.601_626).abs() < 1e-5);
    }

    #[test]
    fn uniform_field_gives_beer_lambert_optical_depth() {
        let p = AerosolParams {
            plumes_min: 0,
            plumes_max: 0,
            noise_amount: 0.0,
            background_extinction: 2.0,
            ..AerosolParams::default()
        };
        let region = Region {
            min: [-1.0, -1.0, -1.0],
            max: [1.0, 1.0, 1.0],
        };
        let f = DensityField::new(
            &p,
            1.0,
            3,
            region,
            Vector3::zeros(),
            Vector3::new(0.0, -1.0, 0.5),
        );
        let k = Intrinsics::new(50.0, 50.0, 16.0, 12.0);
        let size = ImageSize::new(32, 24);
        let mut depth = vec![800.0f32; size.area()];
        depth[0] = 900.0;
        let od = optical_depth(
            &f,
            &p,
            &k,
            size,
            &depth,
            &nalgebra::Matrix3::identity(),
            &Vector3::zeros(),
        );
        // the ray through the principal point (a coarse ray): 0.8 m at 2 /m → τ = 1.6
        let c = 12 * 32 + 16;
        assert!((f64::from(od.tau[c]) - 1.6).abs() < 1e-3, "{}", od.tau[c]);
        // return where τ crosses 0.7: 0.35 m → z = 350 mm
        assert!(
            (f64::from(od.return_z[c]) - 350.0).abs() < 1.0,
            "{}",
            od.return_z[c]
        );
        // an off-grid pixel: its path is 0.8 m · √(1 + (Δu² + Δv²)/f²) long
        let (u, v) = (13usize, 9usize);
        let len = 0.8 * (1.0 + ((3.0f64).powi(2) + 9.0) / 2500.0).sqrt();
        assert!(
            (f64::from(od.tau[v * 32 + u]) - 2.0 * len).abs() < 2e-3,
            "{}",
            od.tau[v * 32 + u]
        );
    }

    #[test]
    fn shadow_appears_beside_a_step() {
        // a near box in front of a far wall: the wall just right of the box's right edge
        // is hidden from an emitter at +50 mm along x
        let k = Intrinsics::new(600.0, 600.0, 50.0, 5.0);
        let size = ImageSize::new(100, 10);
        let mut d = vec![1500.0f32; size.area()];
        for v in 0..10 {
            for u in 30..50 {
                d[v * 100 + u] = 500.0;
            }
        }
        let s = projector_shadows(&d, &k, size, 50.0);
        // shadow width ≈ f·B·(1/z_near − 1/z_far) = 600·50·(1/500 − 1/1500) = 40 px, left
        // of the box (the wall pixels whose path to the emitter crosses the box)
        let row: Vec<bool> = s[500..600].to_vec();
        let shadowed: Vec<usize> = (0..100).filter(|&u| row[u]).collect();
        assert!(!shadowed.is_empty());
        assert!(shadowed.iter().all(|&u| u < 30), "{shadowed:?}");
        assert!(
            (shadowed.len() as i64 - 20).abs() <= 22,
            "{}",
            shadowed.len()
        );
        assert!(!row[60] && !row[40]);
    }

    #[test]
    fn real_depth_gets_only_the_aerosols_degradations() {
        let p = AerosolParams::default();
        let k = Intrinsics::new(300.0, 300.0, 32.0, 24.0);
        let size = ImageSize::new(64, 48);
        let depth: Vec<f32> = (0..size.area())
            .map(|i| {
                if i % 7 == 0 {
                    0.0
                } else {
                    900.0 + (i % 64) as f32
                }
            })
            .collect();
        let clear = OpticalDepth {
            tau: vec![0.0; size.area()],
            return_z: vec![0.0; size.area()],
        };
        // clear air: the real depth exactly (no second dose of sensor noise), holes kept
        let d = degrade_real_depth(&depth, &clear, &k, size, &p, 5);
        assert_eq!(d, depth);
        // thick steam: most readings dropped, none created, the rest noisier
        let thick = OpticalDepth {
            tau: vec![3.0; size.area()],
            return_z: vec![0.0; size.area()],
        };
        let d = degrade_real_depth(&depth, &thick, &k, size, &p, 5);
        let kept = d.iter().filter(|z| **z > 0.0).count();
        assert!(kept < size.area() / 5, "{kept}");
        assert!(d.iter().zip(&depth).all(|(a, b)| *b > 0.0 || *a == 0.0));
        // medium returns: in front of the surface where the medium crossed return_tau
        let big = ImageSize::new(320, 240);
        let ret = OpticalDepth {
            tau: vec![1.0; big.area()],
            return_z: vec![400.0; big.area()],
        };
        let d = degrade_real_depth(&vec![1000.0; big.area()], &ret, &k, big, &p, 9);
        let near = d.iter().filter(|z| (350.0..450.0).contains(*z)).count();
        assert!(near > 0 && near < big.area() / 4, "{near}");
        assert!(d
            .iter()
            .all(|z| *z == 0.0 || *z < 450.0 || (*z - 1000.0).abs() < 80.0));
    }
}
