//! Zoom-in: the metric crop of the second stage.
//!
//! A crop is a square window of the full-resolution frame around an object's (estimated
//! or ground-truth) 3-D centre, its side the object's projected diameter times
//! [`CropConfig::scale`]. Its depth is cut from the full-resolution map — never resized —
//! and back-projected with the frame's intrinsics shifted by the window's corner, so
//! every point is where the sensor measured it; only the RGB (and attention) is resampled
//! to the network image. During training the window is jittered as GDR-Net's dynamic
//! zoom-in does (side ×[1 − s, 1 + s], centre shifted by up to ± shift × the projected
//! diameter on each axis).

use super::config::CropConfig;
use super::data::View;
use crate::camera::Intrinsics;
use crate::image::{DepthMap, FloatMap, Image, ImageSize, RgbImage};
use rand::Rng;

/// A square window of a frame in full-resolution pixels (it may reach outside the frame;
/// what lies outside has no depth and black RGB).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// Left column.
    pub u0: i64,
    /// Top row.
    pub v0: i64,
    /// Side (px).
    pub side: usize,
}

impl Window {
    /// The window centred on the projection of `centre` (m, camera frame) whose side is
    /// `scale` × the projected `diameter` (m). `None` when the centre is not in front of
    /// the camera.
    pub fn around(k: &Intrinsics, centre: [f64; 3], diameter: f64, scale: f64) -> Option<Self> {
        let z = centre[2];
        if z.is_nan() || z <= 0.05 || !diameter.is_finite() || diameter <= 0.0 {
            return None;
        }
        let u = k.fx * centre[0] / z + k.skew * centre[1] / z + k.cx;
        let v = k.fy * centre[1] / z + k.cy;
        let side = (scale * diameter * k.fx / z).round().clamp(16.0, 4096.0);
        if !u.is_finite() || !v.is_finite() {
            return None;
        }
        Some(Window {
            u0: (u - side / 2.0).round() as i64,
            v0: (v - side / 2.0).round() as i64,
            side: side as usize,
        })
    }

    /// A training window: [`Window::around`] with the side scaled by ×[1 − s, 1 + s] and
    /// the centre shifted by up to ± `shift` × the projected diameter per axis.
    pub fn jittered(
        k: &Intrinsics,
        centre: [f64; 3],
        diameter: f64,
        cfg: &CropConfig,
        rng: &mut impl Rng,
    ) -> Option<Self> {
        let z = centre[2];
        if z.is_nan() || z <= 0.05 {
            return None;
        }
        let proj = diameter * k.fx / z;
        let s = if cfg.jitter_scale > 0.0 {
            rng.random_range(1.0 - cfg.jitter_scale..1.0 + cfg.jitter_scale)
        } else {
            1.0
        };
        let mut sh = [0.0f64; 2];
        if cfg.jitter_shift > 0.0 {
            for x in &mut sh {
                *x = rng.random_range(-cfg.jitter_shift..cfg.jitter_shift) * proj;
            }
        }
        let w = Self::around(k, centre, diameter, cfg.scale * s)?;
        Some(Window {
            u0: w.u0 + sh[0].round() as i64,
            v0: w.v0 + sh[1].round() as i64,
            side: w.side,
        })
    }

    /// The frame's intrinsics as seen by the window (principal point shifted).
    pub fn intrinsics(&self, k: &Intrinsics) -> Intrinsics {
        let mut c = *k;
        c.cx -= self.u0 as f64;
        c.cy -= self.v0 as f64;
        c
    }
}

/// A crop ready for [`super::data::build_sample`]: the view (depth at full resolution,
/// image and attention at the network size), its intrinsics and its class map.
#[derive(Debug, Clone)]
pub struct Crop {
    /// The cropped view.
    pub view: View,
    /// Intrinsics of the crop's depth.
    pub k: Intrinsics,
    /// Class of every crop pixel (empty when the frame had none).
    pub labels: Vec<u8>,
    /// The window.
    pub window: Window,
    /// Which crop pixels hold filled depth rather than a reading ([`Crop::fill_holes`];
    /// empty when nothing was filled).
    pub filled: Vec<bool>,
}

/// Cuts `w` out of `view` (full-resolution depth and image; attention at any resolution)
/// and resamples the image and attention to `net` × `net`.
pub fn crop(view: &View, k: &Intrinsics, labels: &[u8], w: &Window, net: usize) -> Crop {
    let full = view.depth.size();
    let side = w.side;
    let inside = |u: i64, v: i64| -> Option<(usize, usize)> {
        (u >= 0 && v >= 0 && (u as usize) < full.width && (v as usize) < full.height)
            .then_some((u as usize, v as usize))
    };
    let mut raw = Image::<u16, 1>::new(ImageSize::new(side, side));
    let mut lab = if labels.is_empty() {
        Vec::new()
    } else {
        vec![0u8; side * side]
    };
    for y in 0..side {
        for x in 0..side {
            if let Some((u, v)) = inside(w.u0 + x as i64, w.v0 + y as i64) {
                raw.set(x, y, view.depth.raw.get(u, v));
                if !lab.is_empty() {
                    lab[y * side + x] = labels[v * full.width + u];
                }
            }
        }
    }
    let depth = DepthMap::new(raw, view.depth.depth_scale);
    let image = resample_rgb(&view.image, full, w, net);
    let attention = view
        .attention
        .as_ref()
        .map(|a| resample_map(a, full, w, net));
    Crop {
        view: View {
            depth,
            image,
            attention,
        },
        k: w.intrinsics(k),
        labels: lab,
        window: *w,
        filled: Vec::new(),
    }
}

impl Crop {
    /// [`smooth_depth`] of the crop's depth.
    pub fn smooth_depth(&mut self, radius: usize, band: f64) {
        smooth_depth(&mut self.view.depth, radius, band);
    }

    /// Fills the holes of the crop's depth inside the frame (`full`: its size; what
    /// lies outside stays empty) by push-pull interpolation of the readings ([`crate::fog::fill_holes`])
    /// and marks the filled pixels in [`Crop::filled`]. Readings keep their value.
    pub fn fill_holes(&mut self, full: ImageSize) {
        let side = self.window.side;
        let inside = |x: usize, y: usize| {
            let (u, v) = (self.window.u0 + x as i64, self.window.v0 + y as i64);
            u >= 0 && v >= 0 && (u as usize) < full.width && (v as usize) < full.height
        };
        let z: Vec<f32> = self
            .view
            .depth
            .raw
            .data()
            .iter()
            .map(|&r| f32::from(r))
            .collect();
        let done = crate::fog::fill_holes(&z, ImageSize::new(side, side));
        let mut filled = vec![false; side * side];
        for y in 0..side {
            for x in 0..side {
                let i = y * side + x;
                if z[i] == 0.0 && done[i] > 0.0 && inside(x, y) {
                    let r = done[i].round().clamp(1.0, f32::from(u16::MAX)) as u16;
                    self.view.depth.raw.set(x, y, r);
                    filled[i] = true;
                }
            }
        }
        self.filled = filled;
    }

    /// Keeps only the depth within `radius` (m) of `centre` (m, camera frame): pixels
    /// farther away lose their depth, so that no point is drawn there.
    pub fn keep_ball(&mut self, centre: [f64; 3], radius: f64) {
        if radius <= 0.0 {
            return;
        }
        let c = nalgebra::Vector3::from(centre);
        let size = self.view.depth.size();
        let scale = self.view.depth.depth_scale;
        for v in 0..size.height {
            for u in 0..size.width {
                let raw = self.view.depth.raw.get(u, v);
                if raw == 0 {
                    continue;
                }
                let z = f64::from(raw) * scale / 1000.0;
                if (self.k.back_project(u as f64, v as f64, z).coords - c).norm() > radius {
                    self.view.depth.raw.set(u, v, 0);
                }
            }
        }
    }
}

/// What is done to a crop's depth before its points are drawn (a student's variant;
/// nothing for teachers and models made before it).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Prep {
    /// [`Crop::smooth_depth`] with [`SMOOTH_RADIUS`] and [`SMOOTH_BAND_MM`].
    pub smooth: bool,
    /// [`Crop::fill_holes`] (after the smoothing).
    pub fill: bool,
}

/// Radius (px) of the crop depth's smoothing.
pub const SMOOTH_RADIUS: usize = 2;
/// Depth band (mm) of the crop depth's smoothing: readings farther from a pixel's own
/// are other surfaces (edges are kept).
pub const SMOOTH_BAND_MM: f64 = 30.0;

/// The second stage's crop of `view` in window `w` ([`crop`]), its depth prepared as
/// `prep` says, then only the depth within `cc.radius` × `diameter` of `centre` kept
/// ([`Crop::keep_ball`]).
#[allow(clippy::too_many_arguments)]
pub fn metric_crop(
    view: &View,
    k: &Intrinsics,
    labels: &[u8],
    w: &Window,
    cc: &CropConfig,
    centre: [f64; 3],
    diameter: f64,
    prep: Prep,
) -> Crop {
    let mut c = crop(view, k, labels, w, cc.size);
    if prep.smooth {
        c.smooth_depth(SMOOTH_RADIUS, SMOOTH_BAND_MM);
    }
    if prep.fill {
        c.fill_holes(view.depth.size());
    }
    c.keep_ball(centre, cc.radius * diameter);
    c
}

/// A whole frame's depth smoothed as a crop's is ([`smooth_depth`] with [`SMOOTH_RADIUS`]
/// and [`SMOOTH_BAND_MM`]): a localiser's `frame_smooth`.
pub fn smooth_frame(depth: &mut DepthMap) {
    smooth_depth(depth, SMOOTH_RADIUS, SMOOTH_BAND_MM);
}

/// Edge-preserving smoothing of a depth map's readings: each becomes the mean of the
/// readings within `radius` px whose depth lies within `band` mm of its own (rounded to
/// the map's units); holes stay holes.
pub fn smooth_depth(depth: &mut DepthMap, radius: usize, band: f64) {
    let size = depth.size();
    let (w, h) = (size.width as i64, size.height as i64);
    let s = depth.depth_scale;
    let z: Vec<f64> = depth.raw.data().iter().map(|&r| f64::from(r) * s).collect();
    let r = radius as i64;
    let mut out = depth.raw.clone();
    for y in 0..h {
        for x in 0..w {
            let z0 = z[(y * w + x) as usize];
            if z0 <= 0.0 {
                continue;
            }
            let (mut sum, mut n) = (0.0, 0.0);
            for v in (y - r).max(0)..=(y + r).min(h - 1) {
                for u in (x - r).max(0)..=(x + r).min(w - 1) {
                    let zj = z[(v * w + u) as usize];
                    if zj > 0.0 && (zj - z0).abs() <= band {
                        sum += zj;
                        n += 1.0;
                    }
                }
            }
            out.set(
                x as usize,
                y as usize,
                ((sum / n) / s).round().max(1.0) as u16,
            );
        }
    }
    depth.raw = out;
}

/// The footprint in source pixels of network pixel `p` (of `net`) along one axis.
fn footprint(p: usize, net: usize, start: i64, side: usize, scale: f64) -> (f64, f64) {
    let a = (start as f64 + p as f64 * side as f64 / net as f64) * scale;
    let b = (start as f64 + (p + 1) as f64 * side as f64 / net as f64) * scale;
    (a, b)
}

/// Box-filtered resampling of the window of an image whose pixels cover the frame
/// (`full`) at `img.size() / full`: the mean of the source pixels whose centres fall in
/// each network pixel's footprint, the nearest one when none does; black outside.
fn resample<const C: usize>(
    img: &Image<u8, C>,
    full: ImageSize,
    w: &Window,
    net: usize,
) -> Image<u8, C> {
    let (sw, sh) = (img.width(), img.height());
    let (rx, ry) = (
        sw as f64 / full.width as f64,
        sh as f64 / full.height as f64,
    );
    let mut out = Image::<u8, C>::new(ImageSize::new(net, net));
    for py in 0..net {
        let (y0, y1) = footprint(py, net, w.v0, w.side, ry);
        for px in 0..net {
            let (x0, x1) = footprint(px, net, w.u0, w.side, rx);
            let (ua, ub) = ((x0 - 0.5).ceil() as i64, (x1 - 0.5).ceil() as i64);
            let (va, vb) = ((y0 - 0.5).ceil() as i64, (y1 - 0.5).ceil() as i64);
            let mut sum = [0u32; C];
            let mut n = 0u32;
            let mut add = |u: i64, v: i64| {
                if u >= 0 && v >= 0 && (u as usize) < sw && (v as usize) < sh {
                    for (s, &c) in sum.iter_mut().zip(img.pixel(u as usize, v as usize)) {
                        *s += u32::from(c);
                    }
                }
                n += 1;
            };
            if ub > ua && vb > va {
                for v in va..vb {
                    for u in ua..ub {
                        add(u, v);
                    }
                }
            } else {
                add(
                    ((x0 + x1) / 2.0).floor() as i64,
                    ((y0 + y1) / 2.0).floor() as i64,
                );
            }
            for (o, s) in out.pixel_mut(px, py).iter_mut().zip(sum) {
                *o = ((s + n / 2) / n.max(1)) as u8;
            }
        }
    }
    out
}

fn resample_rgb(img: &RgbImage, full: ImageSize, w: &Window, net: usize) -> RgbImage {
    resample(img, full, w, net)
}

/// Nearest-pixel resampling of a float map over the frame (0 outside).
fn resample_map(map: &FloatMap, full: ImageSize, w: &Window, net: usize) -> FloatMap {
    let (sw, sh) = (map.width(), map.height());
    let (rx, ry) = (
        sw as f64 / full.width as f64,
        sh as f64 / full.height as f64,
    );
    let mut out = FloatMap::new(ImageSize::new(net, net));
    for py in 0..net {
        let (y0, y1) = footprint(py, net, w.v0, w.side, ry);
        let v = ((y0 + y1) / 2.0).floor() as i64;
        for px in 0..net {
            let (x0, x1) = footprint(px, net, w.u0, w.side, rx);
            let u = ((x0 + x1) / 2.0).floor() as i64;
            if u >= 0 && v >= 0 && (u as usize) < sw && (v as usize) < sh {
                out.set(px, py, map.get(u as usize, v as usize));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k() -> Intrinsics {
        Intrinsics::new(500.0, 500.0, 320.0, 240.0)
    }

    #[test]
    fn the_ball_keeps_only_depth_near_the_centre() {
        // a wall at 1 m: the pixels within 0.1 m of (0, 0, 1) are a disc of radius
        // 0.1 m × fx / z = 50 px about the principal point
        let size = ImageSize::new(640, 480);
        let mut raw = Image::<u16, 1>::new(size);
        for v in 0..480 {
            for u in 0..640 {
                raw.set(u, v, 1000);
            }
        }
        let view = View {
            depth: DepthMap::new(raw, 1.0),
            image: RgbImage::filled(size, 100),
            attention: None,
        };
        let w = Window {
            u0: 220,
            v0: 140,
            side: 200,
        };
        let mut c = crop(&view, &k(), &[], &w, 16);
        c.keep_ball([0.0, 0.0, 1.0], 0.1);
        let kept = c.view.depth.raw.data().iter().filter(|&&d| d > 0).count();
        let disc = std::f64::consts::PI * 50.0 * 50.0;
        assert!(
            (kept as f64 - disc).abs() < 0.01 * disc,
            "{kept} vs {disc:.0}"
        );
        // the crop's centre keeps its depth, its corner does not
        assert_eq!(c.view.depth.mm(100, 100), Some(1000.0));
        assert_eq!(c.view.depth.mm(0, 0), None);
        // radius 0: the whole window
        let mut all = crop(&view, &k(), &[], &w, 16);
        all.keep_ball([0.0, 0.0, 1.0], 0.0);
        assert_eq!(
            all.view.depth.raw.data().iter().filter(|&&d| d > 0).count(),
            200 * 200
        );
    }

    #[test]
    fn a_crop_back_projects_to_the_same_points() {
        // depth = 800 mm + u; any crop pixel back-projects with the shifted intrinsics
        // to the point its full-frame pixel gives
        let size = ImageSize::new(64, 48);
        let mut raw = Image::<u16, 1>::new(size);
        for v in 0..48 {
            for u in 0..64 {
                raw.set(u, v, 800 + u as u16);
            }
        }
        let view = View {
            depth: DepthMap::new(raw, 1.0),
            image: RgbImage::filled(size, 100),
            attention: None,
        };
        let kk = Intrinsics::new(50.0, 50.0, 32.0, 24.0);
        let w = Window {
            u0: 10,
            v0: -5,
            side: 20,
        };
        let c = crop(&view, &kk, &[], &w, 8);
        // crop pixel (3, 9) is frame pixel (13, 4)
        let z = c.view.depth.mm(3, 9).unwrap();
        assert_eq!(z, 813.0);
        let a = c.k.back_project(3.0, 9.0, z / 1000.0);
        let b = kk.back_project(13.0, 4.0, z / 1000.0);
        assert!((a - b).norm() < 1e-12);
        // rows above the frame have no depth and black RGB
        assert_eq!(c.view.depth.mm(3, 2), None);
        assert_eq!(c.view.image.pixel(0, 0), &[0, 0, 0]);
        assert_eq!(c.view.image.pixel(4, 4), &[100, 100, 100]);
    }

    #[test]
    fn the_window_is_the_projected_diameter_times_the_scale() {
        // 0.1 m at 1 m with f = 500: 50 px; × 1.5 = 75 px around (320 + 50, 240)
        let w = Window::around(&k(), [0.1, 0.0, 1.0], 0.1, 1.5).unwrap();
        assert_eq!(w.side, 75);
        assert_eq!(w.u0, 333); // round(370 − 37.5)
        assert_eq!(w.v0, 203);
        assert!(Window::around(&k(), [0.0, 0.0, -1.0], 0.1, 1.5).is_none());
    }

    #[test]
    fn box_resampling_averages_the_footprint() {
        // a 4×4 checkerboard of 0 / 200 down to 2×2: every output is the mean, 100
        let size = ImageSize::new(4, 4);
        let mut img = RgbImage::new(size);
        for v in 0..4 {
            for u in 0..4 {
                let x = if (u + v) % 2 == 0 { 200 } else { 0 };
                img.pixel_mut(u, v).copy_from_slice(&[x, x, x]);
            }
        }
        let w = Window {
            u0: 0,
            v0: 0,
            side: 4,
        };
        let out = resample_rgb(&img, size, &w, 2);
        assert!(out.data().iter().all(|&x| x == 100));
    }

    #[test]
    fn push_pull_keeps_values_and_fills_holes_from_them() {
        let push_pull =
            |z: &[f32], w: usize, h: usize| crate::fog::fill_holes(z, ImageSize::new(w, h));
        // a constant with holes is filled with the constant; readings stay
        let (w, h) = (13, 9);
        let mut z = vec![1500f32; w * h];
        for i in [0, 5, 6, 7, 20, 21, 33, 34, 35, 36, 50, 116] {
            z[i] = 0.0;
        }
        let f = push_pull(&z, w, h);
        assert!(f.iter().all(|&x| (x - 1500.0).abs() < 1e-3), "{f:?}");
        // one reading: every pixel takes it
        let mut one = vec![0f32; w * h];
        one[40] = 800.0;
        assert!(push_pull(&one, w, h)
            .iter()
            .all(|&x| (x - 800.0).abs() < 1e-3));
        // no reading: nothing to fill from
        assert!(push_pull(&vec![0f32; w * h], w, h)
            .iter()
            .all(|&x| x == 0.0));
        // a hole between two halves lies between them; the halves stay
        let mut two: Vec<f32> = (0..w * h)
            .map(|i| if i % w < 6 { 1000.0 } else { 2000.0 })
            .collect();
        two[4 * w + 6] = 0.0;
        let f = push_pull(&two, w, h);
        assert!(
            f[4 * w + 6] > 1000.0 && f[4 * w + 6] < 2000.0,
            "{}",
            f[4 * w + 6]
        );
        for (a, b) in f.iter().zip(&two) {
            if *b > 0.0 {
                assert_eq!(a, b);
            }
        }
    }

    #[test]
    fn holes_are_filled_and_marked_only_inside_the_frame() {
        // a wall at 1 m with a square hole; the window reaches 10 px past the left edge
        let size = ImageSize::new(64, 48);
        let mut raw = Image::<u16, 1>::new(size);
        for v in 0..48 {
            for u in 0..64 {
                let hole = (20..26).contains(&u) && (20..26).contains(&v);
                raw.set(u, v, if hole { 0 } else { 1000 });
            }
        }
        let view = View {
            depth: DepthMap::new(raw, 1.0),
            image: RgbImage::filled(size, 100),
            attention: None,
        };
        let w = Window {
            u0: -10,
            v0: 10,
            side: 40,
        };
        let mut c = crop(&view, &k(), &[], &w, 8);
        c.fill_holes(size);
        let marked: Vec<(usize, usize)> = (0..40 * 40)
            .filter(|&i| c.filled[i])
            .map(|i| (i % 40, i / 40))
            .collect();
        // exactly the 36 hole pixels, at their crop coordinates, filled with 1 m
        assert_eq!(marked.len(), 36);
        assert!(marked
            .iter()
            .all(|&(x, y)| (30..36).contains(&x) && (10..16).contains(&y)));
        assert!(marked
            .iter()
            .all(|&(x, y)| c.view.depth.mm(x, y) == Some(1000.0)));
        // outside the frame stays empty
        assert!((0..40).all(|y| (0..10).all(|x| c.view.depth.mm(x, y).is_none())));
    }

    #[test]
    fn smoothing_averages_noise_and_keeps_edges_and_holes() {
        // left: a ±10 mm checkerboard about 1 m; right: a step to 1.1 m; one hole
        let size = ImageSize::new(20, 20);
        let mut raw = Image::<u16, 1>::new(size);
        for v in 0..20 {
            for u in 0..20 {
                let z = if u >= 10 {
                    1100
                } else if (u + v) % 2 == 0 {
                    990
                } else {
                    1010
                };
                raw.set(u, v, z);
            }
        }
        raw.set(4, 15, 0);
        let view = View {
            depth: DepthMap::new(raw, 1.0),
            image: RgbImage::filled(size, 100),
            attention: None,
        };
        let w = Window {
            u0: 0,
            v0: 0,
            side: 20,
        };
        let mut c = crop(&view, &k(), &[], &w, 4);
        c.smooth_depth(2, 30.0);
        // a 5 × 5 window of the checkerboard holds 13 of its centre's kind and 12 of the
        // other: (13 · 990 + 12 · 1010) / 25 = 999.6 and (13 · 1010 + 12 · 990) / 25 =
        // 1000.4, both 1000 mm once rounded; at a corner (3 × 3: 5 and 4) 998.9 → 999
        assert_eq!(c.view.depth.mm(4, 4), Some(1000.0));
        assert_eq!(c.view.depth.mm(5, 4), Some(1000.0));
        assert_eq!(c.view.depth.mm(0, 0), Some(999.0));
        // the step's far side is not pulled towards the near one, nor the near side
        // (beyond the band) towards the far one
        assert!((10..20).all(|u| (0..20).all(|v| c.view.depth.mm(u, v) == Some(1100.0))));
        assert!((0..20).all(|v| c.view.depth.mm(9, v).unwrap() < 1011.0));
        // the hole stays a hole
        assert_eq!(c.view.depth.mm(4, 15), None);
    }
}
