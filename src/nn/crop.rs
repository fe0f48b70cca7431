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
    }
}

impl Crop {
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
}
