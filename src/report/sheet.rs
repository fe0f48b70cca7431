//! Contact sheets: frames side by side (clean vs aerosol RGB, depth, optical depth), and
//! the colour maps that turn depth and float maps into pictures.

use crate::image::{FloatMap, Image, ImageSize, RgbImage};

/// Colour of `t` ∈ [0, 1] on a perceptually ordered dark-blue → yellow ramp (a compact
/// approximation of viridis).
pub fn ramp(t: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 6] = [
        [0.267, 0.005, 0.329],
        [0.254, 0.265, 0.530],
        [0.164, 0.471, 0.558],
        [0.135, 0.659, 0.518],
        [0.478, 0.821, 0.3185],
        [0.993, 0.906, 0.144],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    [0, 1, 2].map(|c| ((STOPS[i][c] + (STOPS[i + 1][c] - STOPS[i][c]) * f) * 255.0).round() as u8)
}

/// A depth image (raw units) as colour between `lo` and `hi` (near = bright); holes black.
pub fn depth_to_rgb(depth: &Image<u16, 1>, lo: f64, hi: f64) -> RgbImage {
    let data = depth
        .data()
        .iter()
        .flat_map(|&d| {
            if d == 0 {
                [0, 0, 0]
            } else {
                ramp(1.0 - (f64::from(d) - lo) / (hi - lo).max(1e-9))
            }
        })
        .collect();
    RgbImage::from_vec(depth.size(), data).unwrap_or_else(|_| RgbImage::new(depth.size()))
}

/// A float map as colour between `lo` and `hi`.
pub fn map_to_rgb(map: &FloatMap, lo: f64, hi: f64) -> RgbImage {
    let data = map
        .data()
        .iter()
        .flat_map(|&v| ramp((f64::from(v) - lo) / (hi - lo).max(1e-9)))
        .collect();
    RgbImage::from_vec(map.size(), data).unwrap_or_else(|_| RgbImage::new(map.size()))
}

/// Tiles `rows` of equally sized images into one sheet with `gap` px of white between.
pub fn tile(rows: &[Vec<RgbImage>], gap: usize) -> RgbImage {
    let cols = rows.iter().map(Vec::len).max().unwrap_or(0);
    let (tw, th) = rows
        .iter()
        .flatten()
        .next()
        .map_or((1, 1), |t| (t.width(), t.height()));
    let size = ImageSize::new(
        cols * tw + (cols + 1) * gap,
        rows.len() * th + (rows.len() + 1) * gap,
    );
    let mut out = RgbImage::filled(size, 255);
    for (r, row) in rows.iter().enumerate() {
        for (c, t) in row.iter().enumerate() {
            let (x0, y0) = (gap + c * (tw + gap), gap + r * (th + gap));
            for v in 0..th.min(t.height()) {
                for u in 0..tw.min(t.width()) {
                    out.pixel_mut(x0 + u, y0 + v).copy_from_slice(t.pixel(u, v));
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_ends_and_tiling_geometry() {
        assert_eq!(ramp(0.0), [68, 1, 84]);
        assert_eq!(ramp(1.0), [253, 231, 37]);
        let a = RgbImage::filled(ImageSize::new(4, 2), 10);
        let s = tile(&[vec![a.clone(), a.clone()], vec![a]], 1);
        assert_eq!(s.size(), ImageSize::new(2 * 4 + 3, 2 * 2 + 3));
        assert_eq!(s.pixel(0, 0), &[255, 255, 255]);
        assert_eq!(s.pixel(1, 1), &[10, 10, 10]);
    }
}
