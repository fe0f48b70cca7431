//! Depth completion for the restoration-first baseline (after Son et al.): the aerosol
//! depth's holes filled before a pose network sees it. The paper's foundation-model
//! completion cannot run offline, so two classical methods stand in:
//!
//! - [`ip_basic`]: IP-Basic's fast fill (Ku et al. 2018, `fill_in_fast` of
//!   `ip_basic/depth_map_utils.py`, the copy FFB6D's repository carries), step for step
//!   with OpenCV's semantics: invert (`max_depth − d` on pixels above 0.1 m), dilate with
//!   the 5×5 diamond, close with the full 5×5, fill the pixels still below 0.1 with the
//!   full 7×7 dilation, 5×5 median, bilateral (d 5, σ_colour 1.5, σ_space 2.0), invert
//!   back. Dilation and erosion ignore the border (OpenCV's default border value), the
//!   median replicates it, the bilateral filter reflects it (`BORDER_REFLECT_101`) and
//!   weighs colour differences through OpenCV's 4,096-bin interpolated table.
//!   `tests/data/ipbasic/` holds golden outputs of the original (OpenCV) on a fixture
//!   and the script that made them.
//! - [`guided`]: a joint-bilateral fill guided by the restored RGB: each hole takes the
//!   weighted mean of the measured depth around it, weights Gaussian in pixel distance
//!   and in RGB difference, so that depth does not bleed across colour edges; measured
//!   pixels keep their value; holes with no measured pixel in reach are filled on a
//!   later pass with twice the radius.
//!
//! `ra6d complete-depth` writes `aerosol/completed/*.png` (the depth PNG's format and
//! `depth_scale`) and records its method in `.ra6d/completed.json`.

use crate::batch::{run_batch, BatchReport, Shard};
use crate::dataset::provenance::{self, Derived, Provenance};
use crate::dataset::{Condition, Dataset};
use crate::error::{Error, Result};
use crate::image::{DepthMap, Image, RgbImage};
use crate::io::png;
use crate::progress::Progress;
use serde::{Deserialize, Serialize};

/// IP-Basic's settings (`fill_in_fast`'s defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IpBasicParams {
    /// The inversion's constant, metres (IP-Basic: 100; larger than any depth).
    pub max_depth: f32,
}

impl Default for IpBasicParams {
    fn default() -> Self {
        IpBasicParams { max_depth: 100.0 }
    }
}

/// The guided fill's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GuidedParams {
    /// Window radius of the first pass, pixels (doubled on each later pass).
    pub radius: usize,
    /// Spatial σ as a share of the radius.
    pub sigma_space: f32,
    /// Colour σ, in 8-bit RGB units (Euclidean over the three channels).
    pub sigma_colour: f32,
    /// Passes at most.
    pub passes: usize,
}

impl Default for GuidedParams {
    fn default() -> Self {
        GuidedParams {
            radius: 4,
            sigma_space: 0.5,
            sigma_colour: 12.0,
            passes: 5,
        }
    }
}

/// A completion method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// IP-Basic's fast fill.
    IpBasic(IpBasicParams),
    /// Joint-bilateral fill guided by the restored RGB.
    Guided(GuidedParams),
}

impl Method {
    /// The name `--method` and the provenance record use.
    pub fn name(&self) -> &'static str {
        match self {
            Method::IpBasic(_) => "ipbasic",
            Method::Guided(_) => "guided",
        }
    }

    /// What made the maps, for `.ra6d/completed.json`.
    pub fn provenance(&self) -> Provenance {
        let settings = match self {
            Method::IpBasic(p) => serde_json::to_value(p),
            Method::Guided(p) => serde_json::to_value(p),
        }
        .unwrap_or_default();
        Provenance::new("ra6d complete-depth", self.name(), settings)
    }
}

/// A single-channel float map, row-major.
struct Map<'a> {
    w: usize,
    h: usize,
    d: &'a [f32],
}

/// 5×5 diamond (IP-Basic's `DIAMOND_KERNEL_5`).
const DIAMOND_5: [[u8; 5]; 5] = [
    [0, 0, 1, 0, 0],
    [0, 1, 1, 1, 0],
    [1, 1, 1, 1, 1],
    [0, 1, 1, 1, 0],
    [0, 0, 1, 0, 0],
];

/// Offsets of a kernel's ones, about its centre.
fn offsets<const K: usize>(k: &[[u8; K]; K]) -> Vec<(isize, isize)> {
    let c = (K / 2) as isize;
    let mut o = Vec::new();
    for (y, row) in k.iter().enumerate() {
        for (x, &v) in row.iter().enumerate() {
            if v != 0 {
                o.push((x as isize - c, y as isize - c));
            }
        }
    }
    o
}

fn full(k: usize) -> Vec<(isize, isize)> {
    let c = (k / 2) as isize;
    let mut o = Vec::new();
    for y in 0..k as isize {
        for x in 0..k as isize {
            o.push((x - c, y - c));
        }
    }
    o
}

/// OpenCV's `dilate` (`max = true`) or `erode`: the max (min) over the kernel's pixels
/// that lie inside the image (the default border value never wins).
fn morph(m: &Map, kernel: &[(isize, isize)], max: bool) -> Vec<f32> {
    let (w, h) = (m.w as isize, m.h as isize);
    let mut out = vec![0f32; m.d.len()];
    for y in 0..h {
        for x in 0..w {
            let mut best = if max {
                f32::NEG_INFINITY
            } else {
                f32::INFINITY
            };
            for &(dx, dy) in kernel {
                let (u, v) = (x + dx, y + dy);
                if u < 0 || v < 0 || u >= w || v >= h {
                    continue;
                }
                let val = m.d[(v * w + u) as usize];
                if (max && val > best) || (!max && val < best) {
                    best = val;
                }
            }
            out[(y * w + x) as usize] = best;
        }
    }
    out
}

/// OpenCV's 5×5 `medianBlur` on floats: the median of the 25 values, the border
/// replicated.
fn median5(m: &Map) -> Vec<f32> {
    let (w, h) = (m.w as isize, m.h as isize);
    let mut out = vec![0f32; m.d.len()];
    let mut buf = [0f32; 25];
    for y in 0..h {
        for x in 0..w {
            let mut i = 0;
            for dy in -2..=2 {
                for dx in -2..=2 {
                    let u = (x + dx).clamp(0, w - 1);
                    let v = (y + dy).clamp(0, h - 1);
                    buf[i] = m.d[(v * w + u) as usize];
                    i += 1;
                }
            }
            buf.sort_unstable_by(f32::total_cmp);
            out[(y * w + x) as usize] = buf[12];
        }
    }
    out
}

/// `BORDER_REFLECT_101` index.
fn reflect101(i: isize, n: isize) -> isize {
    if n == 1 {
        return 0;
    }
    let mut i = i;
    while i < 0 || i >= n {
        if i < 0 {
            i = -i;
        }
        if i >= n {
            i = 2 * (n - 1) - i;
        }
    }
    i
}

/// OpenCV's `bilateralFilter` on a single-channel float image (`bilateralFilter_32f`):
/// radius d / 2, the disc of offsets within it but the centre, space weights
/// exp(−r² / 2σ_s²), colour weights from a 4,096-bin table over the image's value range,
/// linearly interpolated, summed in OpenCV's order with the centre (weight 1) added last.
fn bilateral(m: &Map, d: usize, sigma_colour: f64, sigma_space: f64) -> Vec<f32> {
    let (lo, hi) =
        m.d.iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
    if (f64::from(hi) - f64::from(lo)).abs() < f64::from(f32::EPSILON) {
        return m.d.to_vec();
    }
    let gc = -0.5 / (sigma_colour * sigma_colour);
    let gs = -0.5 / (sigma_space * sigma_space);
    let radius = (d / 2).max(1) as isize;
    const BINS: usize = 1 << 12;
    let len = hi - lo;
    let scale_index = BINS as f32 / len;
    let mut lut = vec![0f32; BINS + 2];
    let mut last = 1f32;
    for (i, e) in lut.iter_mut().enumerate() {
        if last > 0.0 {
            let val = f64::from(i as f32 / scale_index);
            *e = (val * val * gc).exp() as f32;
            last = *e;
        }
    }
    let mut kernel = Vec::new();
    for i in -radius..=radius {
        for j in -radius..=radius {
            let r = ((i * i + j * j) as f64).sqrt();
            if r > radius as f64 || (i == 0 && j == 0) {
                continue;
            }
            kernel.push((j, i, (r * r * gs).exp() as f32));
        }
    }
    let (w, h) = (m.w as isize, m.h as isize);
    let mut out = vec![0f32; m.d.len()];
    for y in 0..h {
        for x in 0..w {
            let v0 = m.d[(y * w + x) as usize];
            let (mut sum, mut wsum) = (0f32, 0f32);
            for &(dx, dy, sw) in &kernel {
                let u = reflect101(x + dx, w);
                let v = reflect101(y + dy, h);
                let val = m.d[(v * w + u) as usize];
                let mut alpha = (val - v0).abs() * scale_index;
                let idx = alpha.floor() as usize;
                alpha -= idx as f32;
                let wt = sw * (lut[idx] + alpha * (lut[idx + 1] - lut[idx]));
                sum += val * wt;
                wsum += wt;
            }
            // the centre weighs 1, added last (as OpenCV does)
            out[(y * w + x) as usize] = (sum + v0) / (wsum + 1.0);
        }
    }
    out
}

/// IP-Basic's `fill_in_fast` (without extrapolation, bilateral blur) on a depth map in
/// metres (0 = no measurement), `w` × `h`. Returns metres, 0 where nothing was filled.
pub fn ip_basic(depth: &[f32], w: usize, h: usize, p: &IpBasicParams) -> Vec<f32> {
    let md = p.max_depth;
    let mut d: Vec<f32> = depth
        .iter()
        .map(|&z| if z > 0.1 { md - z } else { z })
        .collect();
    let diamond = offsets(&DIAMOND_5);
    d = morph(&Map { w, h, d: &d }, &diamond, true);
    // closing: dilate, then erode, with the full 5×5
    let k5 = full(5);
    d = morph(&Map { w, h, d: &d }, &k5, true);
    d = morph(&Map { w, h, d: &d }, &k5, false);
    let dil = morph(&Map { w, h, d: &d }, &full(7), true);
    for (x, y) in d.iter_mut().zip(&dil) {
        if *x < 0.1 {
            *x = *y;
        }
    }
    d = median5(&Map { w, h, d: &d });
    d = bilateral(&Map { w, h, d: &d }, 5, 1.5, 2.0);
    for x in &mut d {
        if *x > 0.1 {
            *x = md - *x;
        }
    }
    d
}

/// The joint-bilateral fill guided by `rgb` (the same size as the depth): see the module
/// documentation.
pub fn guided(depth: &[f32], rgb: &RgbImage, p: &GuidedParams) -> Vec<f32> {
    let (w, h) = (rgb.width(), rgb.height());
    let mut d = depth.to_vec();
    let gc = -0.5 / (p.sigma_colour * p.sigma_colour);
    let mut radius = p.radius.max(1);
    for _ in 0..p.passes.max(1) {
        let holes: Vec<usize> = (0..w * h).filter(|&i| d[i] <= 0.0).collect();
        if holes.is_empty() {
            break;
        }
        let sigma_s = (p.sigma_space * radius as f32).max(0.5);
        let gs = -0.5 / (sigma_s * sigma_s);
        let r = radius as isize;
        let filled: Vec<(usize, f32)> = holes
            .iter()
            .filter_map(|&i| {
                let (x, y) = ((i % w) as isize, (i / w) as isize);
                let c0 = rgb.pixel(x as usize, y as usize);
                let (mut sum, mut wsum) = (0f32, 0f32);
                for dy in -r..=r {
                    for dx in -r..=r {
                        let (u, v) = (x + dx, y + dy);
                        if u < 0 || v < 0 || u >= w as isize || v >= h as isize {
                            continue;
                        }
                        let j = v as usize * w + u as usize;
                        if d[j] <= 0.0 {
                            continue;
                        }
                        let c = rgb.pixel(u as usize, v as usize);
                        let dc: f32 = (0..3)
                            .map(|k| (f32::from(c[k]) - f32::from(c0[k])).powi(2))
                            .sum();
                        let wt = ((dx * dx + dy * dy) as f32 * gs + dc * gc).exp();
                        sum += wt * d[j];
                        wsum += wt;
                    }
                }
                (wsum > 1e-12).then(|| (i, sum / wsum))
            })
            .collect();
        for (i, z) in filled {
            d[i] = z;
        }
        radius *= 2;
    }
    d
}

/// Metres from a depth map (0 where it has no value).
pub fn metres(depth: &DepthMap) -> Vec<f32> {
    let s = depth.depth_scale / 1000.0;
    depth
        .raw
        .data()
        .iter()
        .map(|&r| (f64::from(r) * s) as f32)
        .collect()
}

/// Back to the depth PNG's raw units (`depth_scale` mm each), rounded; 0 stays 0 and
/// values beyond the 16-bit range are clamped.
pub fn to_depth(m: &[f32], like: &DepthMap) -> DepthMap {
    let per = 1000.0 / like.depth_scale;
    let raw: Vec<u16> = m
        .iter()
        .map(|&z| {
            if z > 0.0 && z.is_finite() {
                (f64::from(z) * per).round().clamp(0.0, f64::from(u16::MAX)) as u16
            } else {
                0
            }
        })
        .collect();
    DepthMap::new(
        Image::from_vec(like.size(), raw).expect("same size"),
        like.depth_scale,
    )
}

/// Completes one depth map. The guided fill needs `guide`, the restored RGB, at any
/// resolution (sampled at the nearest pixel where it differs from the depth's); without
/// one it falls back to IP-Basic's defaults.
pub fn complete(depth: &DepthMap, method: &Method, guide: Option<&RgbImage>) -> DepthMap {
    let size = depth.size();
    let m = metres(depth);
    let done = match (method, guide) {
        (Method::Guided(p), Some(g)) if g.size() == size => guided(&m, g, p),
        (Method::Guided(p), Some(g)) => guided(&m, &nearest(g, size), p),
        (Method::IpBasic(p), _) => ip_basic(&m, size.width, size.height, p),
        (Method::Guided(_), None) => {
            ip_basic(&m, size.width, size.height, &IpBasicParams::default())
        }
    };
    to_depth(&done, depth)
}

/// `img` resampled to `size` at the nearest pixel.
fn nearest(img: &RgbImage, size: crate::image::ImageSize) -> RgbImage {
    let (sw, sh) = (img.width(), img.height());
    let mut data = Vec::with_capacity(size.width * size.height * 3);
    for y in 0..size.height {
        let v = ((y as f64 + 0.5) * sh as f64 / size.height as f64) as usize;
        for x in 0..size.width {
            let u = ((x as f64 + 0.5) * sw as f64 / size.width as f64) as usize;
            data.extend_from_slice(img.pixel(u.min(sw - 1), v.min(sh - 1)));
        }
    }
    Image::from_vec(size, data).expect("sized")
}

const GUIDED_NEEDS: &str = "missing: the guided completion needs the restored RGB (run `ra6d dehaze` first, or use --method ipbasic)";

/// `ra6d complete-depth`'s settings.
#[derive(Debug, Clone)]
pub struct CompleteConfig {
    /// The split.
    pub split: String,
    /// Objects to keep (empty: all).
    pub objects: Vec<u32>,
    /// The method.
    pub method: Method,
    /// Redo frames whose output exists (and replace another method's maps).
    pub force: bool,
    /// This run's share of the frames.
    pub shard: Shard,
}

/// Completes the aerosol depth of every frame of a split into `aerosol/completed/`.
/// The guided method reads `aerosol/restored/` (from `ra6d dehaze`).
pub fn complete_dataset(
    ds: &Dataset,
    cfg: &CompleteConfig,
    progress: &dyn Progress,
) -> Result<BatchReport> {
    let frames = ds.frames(&cfg.split, &cfg.objects)?;
    if matches!(cfg.method, Method::Guided(_)) {
        // every restored image first, so that a missing one writes nothing at all
        let missing = frames
            .iter()
            .enumerate()
            .filter(|(i, _)| cfg.shard.keeps(*i))
            .map(|(_, f)| f.scene.restored_path(f.im_id))
            .find(|p| !p.exists());
        if let Some(p) = missing {
            return Err(Error::invalid(&p, "file", GUIDED_NEEDS));
        }
    }
    let scenes = provenance::scenes_of(&frames, |i| cfg.shard.keeps(i));
    let record = cfg.method.provenance();
    for scene in &scenes {
        provenance::claim(scene, Derived::Completed, &record, cfg.force)?;
    }
    Ok(run_batch(&frames, cfg.shard, "frames", progress, |f| {
        let out = f.scene.completed_path(f.im_id);
        if out.exists() && !cfg.force {
            return Ok(false);
        }
        let dpath = f.scene.depth_path(Condition::Aerosol, f.im_id);
        let depth = png::read_depth(&dpath, f.camera.depth_scale)?;
        let rgb = match &cfg.method {
            Method::IpBasic(_) => None,
            Method::Guided(_) => {
                let rpath = f.scene.restored_path(f.im_id);
                if !rpath.exists() {
                    return Err(Error::invalid(&rpath, "file", GUIDED_NEEDS));
                }
                let rgb = png::read_rgb(&rpath)?;
                if rgb.size() != depth.size() {
                    return Err(Error::invalid(
                        &rpath,
                        "size",
                        format!("{} differs from the depth ({})", rgb.size(), depth.size()),
                    ));
                }
                Some(rgb)
            }
        };
        png::write_depth(&out, &complete(&depth, &cfg.method, rgb.as_ref()))?;
        Ok(true)
    }))
}

/// Error of one depth map against the clean one, over the clean map's valid pixels.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct DepthError {
    /// Pixels with clean depth.
    pub pixels: u64,
    /// Of those, pixels the scored map has a value at.
    pub covered: u64,
    /// Sum of |error| (mm) over the covered pixels.
    pub abs_sum: f64,
    /// Sum of squared error (mm²) over the covered pixels.
    pub sq_sum: f64,
    /// Covered pixels within 10 mm.
    pub within_10mm: u64,
}

impl DepthError {
    /// The error of `got` against `clean` (the same size).
    pub fn of(got: &DepthMap, clean: &DepthMap) -> Self {
        let mut e = DepthError::default();
        let (sg, sc) = (got.depth_scale, clean.depth_scale);
        for (&g, &c) in got.raw.data().iter().zip(clean.raw.data()) {
            if c == 0 {
                continue;
            }
            e.pixels += 1;
            if g == 0 {
                continue;
            }
            e.covered += 1;
            let d = f64::from(g) * sg - f64::from(c) * sc;
            e.abs_sum += d.abs();
            e.sq_sum += d * d;
            e.within_10mm += u64::from(d.abs() <= 10.0);
        }
        e
    }

    /// Adds another frame's sums.
    pub fn add(&mut self, o: &DepthError) {
        self.pixels += o.pixels;
        self.covered += o.covered;
        self.abs_sum += o.abs_sum;
        self.sq_sum += o.sq_sum;
        self.within_10mm += o.within_10mm;
    }

    /// Mean absolute error, mm, over the covered pixels.
    pub fn mae(&self) -> f64 {
        self.abs_sum / self.covered.max(1) as f64
    }

    /// Root-mean-square error, mm, over the covered pixels.
    pub fn rmse(&self) -> f64 {
        (self.sq_sum / self.covered.max(1) as f64).sqrt()
    }

    /// Share of the clean depth's pixels the map has within 10 mm (a hole counts as
    /// outside).
    pub fn within_10mm_share(&self) -> f64 {
        self.within_10mm as f64 / self.pixels.max(1) as f64
    }

    /// Share of the clean depth's pixels the map has a value at.
    pub fn coverage(&self) -> f64 {
        self.covered as f64 / self.pixels.max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morphology_ignores_the_border_and_median_replicates_it() {
        // 4×3, one bright pixel in the corner
        let d = [5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let m = Map { w: 4, h: 3, d: &d };
        let dil = morph(&m, &full(3), true);
        assert_eq!(
            dil,
            [5.0, 5.0, 0.0, 0.0, 5.0, 5.0, 1.0, 1.0, 0.0, 0.0, 1.0, 1.0]
        );
        let ero = morph(
            &Map {
                w: 4,
                h: 3,
                d: &dil,
            },
            &full(3),
            false,
        );
        // the closing keeps the two seeds' 2×2 blocks where a full window fits them
        assert_eq!(ero[0], 5.0);
        assert_eq!(ero[11], 1.0);
        assert_eq!(ero[5], 0.0);
        // 5×5 median with replicated border: a lone 9 in a field of 1s vanishes, a
        // corner block of 9s that fills most of the replicated window survives
        let mut f = vec![1.0f32; 36];
        f[14] = 9.0;
        assert!(median5(&Map { w: 6, h: 6, d: &f })
            .iter()
            .all(|&v| v == 1.0));
        let mut g = vec![1.0f32; 36];
        for i in [0, 1, 6, 7] {
            g[i] = 9.0;
        }
        // the window at (0, 0) replicates row and column 0 twice: 4 × 4 = 16 of its 25
        // values are 9, so the median is 9
        assert_eq!(median5(&Map { w: 6, h: 6, d: &g })[0], 9.0);
    }

    #[test]
    fn reflect_101_mirrors_without_repeating_the_edge() {
        assert_eq!(reflect101(-1, 5), 1);
        assert_eq!(reflect101(-2, 5), 2);
        assert_eq!(reflect101(5, 5), 3);
        assert_eq!(reflect101(6, 5), 2);
        assert_eq!(reflect101(0, 1), 0);
    }

    #[test]
    fn bilateral_leaves_a_constant_and_keeps_a_step_sharp() {
        let c = vec![2.5f32; 30];
        assert_eq!(bilateral(&Map { w: 6, h: 5, d: &c }, 5, 1.5, 2.0), c);
        // a 10-unit step: σ_colour 1.5 gives the far side weight ~e^−22, so each side
        // keeps its value to 1e-6
        let s: Vec<f32> = (0..30)
            .map(|i| if i % 6 < 3 { 0.0 } else { 10.0 })
            .collect();
        let out = bilateral(&Map { w: 6, h: 5, d: &s }, 5, 1.5, 2.0);
        for (a, b) in out.iter().zip(&s) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }

    #[test]
    fn ip_basic_fills_a_hole_in_a_plane_with_the_plane() {
        // a 0.8 m plane, 40×30, with a 6×6 hole: filled to 0.8 m, the plane unchanged
        let (w, h) = (40, 30);
        let mut d = vec![0.8f32; w * h];
        for y in 10..16 {
            for x in 15..21 {
                d[y * w + x] = 0.0;
            }
        }
        let out = ip_basic(&d, w, h, &IpBasicParams::default());
        for (i, &z) in out.iter().enumerate() {
            assert!((z - 0.8).abs() < 1e-4, "pixel {i}: {z}");
        }
        // the nearer surface wins at an edge (dilation of the inverted depth)
        let mut e = vec![1.2f32; w * h];
        for y in 0..h {
            for x in 0..20 {
                e[y * w + x] = 0.6;
            }
        }
        e[15 * w + 20] = 0.0; // a hole on the far side, beside the edge
        let out = ip_basic(&e, w, h, &IpBasicParams::default());
        // filled from both sides: the bilateral's σ_colour of 1.5 (m, as IP-Basic sets it
        // for KITTI) weighs a 0.6 m step at e^(−0.08), so the edge is blurred, not kept
        let z = out[15 * w + 20];
        assert!(z > 0.6 && z < 0.9, "{z}");
        assert!((out[15 * w + 35] - 1.2).abs() < 1e-4);
        assert!((out[15 * w + 5] - 0.6).abs() < 1e-4);
    }

    /// Against the original: `tests/data/ipbasic/make_golden.py` ran IP-Basic's OpenCV
    /// calls (OpenCV 4.14) on the fixture. The depth is inverted about 100 m, where one
    /// float32 step is 7.6e-6 m; OpenCV's vectorised bilateral sums in another order, so
    /// pixels agree to 4e-5 m (0.04 mm, 5 steps), and the rounded millimetres exactly
    /// wherever the original is not within that of a rounding boundary.
    #[test]
    fn ip_basic_matches_the_original_opencv_pipeline() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ipbasic");
        let input = png::read_depth(&dir.join("input.png"), 1.0).unwrap();
        let want: Vec<f32> = std::fs::read(dir.join("expected_m.f32"))
            .unwrap()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        let (w, h) = (input.size().width, input.size().height);
        assert_eq!(want.len(), w * h);
        let got = ip_basic(&metres(&input), w, h, &IpBasicParams::default());
        let tol = 4e-5f32;
        let mm = |v: &[f32]| -> Vec<u16> { to_depth(v, &input).raw.into_vec() };
        let (a, b) = (mm(&got), mm(&want));
        let mut ties = 0;
        for (i, (g, e)) in got.iter().zip(&want).enumerate() {
            assert!((g - e).abs() <= tol, "pixel {i}: {g} against {e}");
            let frac = (f64::from(*e) * 1000.0).fract();
            if (frac - 0.5).abs() * 1e-3 < f64::from(tol) {
                ties += 1;
            } else {
                assert_eq!(a[i], b[i], "pixel {i}: {g} against {e}");
            }
        }
        assert!(ties < w * h / 10, "{ties} values near a rounding boundary");
        assert!(
            want.iter().all(|&z| z > 0.0),
            "the fixture is filled everywhere"
        );
    }

    #[test]
    fn guided_fill_follows_the_colour_edge_and_keeps_measurements() {
        // left half red at 0.5 m, right half blue at 1.0 m; a hole column on each side
        // of the colour edge
        let (w, h) = (16, 8);
        let mut rgb = RgbImage::new(crate::image::ImageSize::new(w, h));
        let mut d = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let left = x < 8;
                rgb.pixel_mut(x, y).copy_from_slice(if left {
                    &[200, 20, 20]
                } else {
                    &[20, 20, 200]
                });
                d[y * w + x] = if x == 7 || x == 8 {
                    0.0
                } else if left {
                    0.5
                } else {
                    1.0
                };
            }
        }
        let out = guided(&d, &rgb, &GuidedParams::default());
        for y in 0..h {
            assert!((out[y * w + 7] - 0.5).abs() < 1e-3, "{}", out[y * w + 7]);
            assert!((out[y * w + 8] - 1.0).abs() < 1e-3, "{}", out[y * w + 8]);
            assert_eq!(out[y * w + 3], 0.5);
        }
    }

    #[test]
    fn a_depth_map_is_completed_with_a_guide_of_another_size() {
        // 16×8 depth, left half 500 mm, right half 1000 mm, holes on both sides of the
        // edge; the guide is the same two colours at half the resolution (8×4), as the
        // network's RGB is
        let (w, h) = (16, 8);
        let mut raw = Image::<u16, 1>::new(crate::image::ImageSize::new(w, h));
        for y in 0..h {
            for x in 0..w {
                let v = if x == 7 || x == 8 {
                    0
                } else if x < 8 {
                    500
                } else {
                    1000
                };
                raw.pixel_mut(x, y)[0] = v;
            }
        }
        let depth = DepthMap::new(raw, 1.0);
        let mut guide = RgbImage::new(crate::image::ImageSize::new(8, 4));
        for y in 0..4 {
            for x in 0..8 {
                guide.pixel_mut(x, y).copy_from_slice(if x < 4 {
                    &[200, 20, 20]
                } else {
                    &[20, 20, 200]
                });
            }
        }
        let g = complete(
            &depth,
            &Method::Guided(GuidedParams::default()),
            Some(&guide),
        );
        assert_eq!(g.size(), depth.size());
        for y in 0..h {
            assert_eq!(g.raw.pixel(7, y)[0], 500);
            assert_eq!(g.raw.pixel(8, y)[0], 1000);
            assert_eq!(g.raw.pixel(2, y)[0], 500);
        }
        // IP-Basic ignores the guide and fills every hole
        let ip = complete(
            &depth,
            &Method::IpBasic(IpBasicParams::default()),
            Some(&guide),
        );
        assert!((0..w * h).all(|i| ip.raw.data()[i] > 0));
        assert_eq!(ip.depth_scale, 1.0);
    }

    #[test]
    fn depth_error_counts_holes_against_the_share_within_10mm() {
        let size = crate::image::ImageSize::new(4, 1);
        let clean = DepthMap::new(
            Image::from_vec(size, vec![1000, 1000, 1000, 0]).unwrap(),
            1.0,
        );
        let got = DepthMap::new(
            Image::from_vec(size, vec![1005, 1030, 0, 500]).unwrap(),
            1.0,
        );
        let e = DepthError::of(&got, &clean);
        assert_eq!((e.pixels, e.covered, e.within_10mm), (3, 2, 1));
        assert!((e.mae() - 17.5).abs() < 1e-12);
        assert!((e.rmse() - ((25.0 + 900.0) / 2.0f64).sqrt()).abs() < 1e-12);
        assert!((e.within_10mm_share() - 1.0 / 3.0).abs() < 1e-12);
        assert!((e.coverage() - 2.0 / 3.0).abs() < 1e-12);
    }
}
