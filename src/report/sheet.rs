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

/// A sheet with column headers above and a label left of each row. `rows[r][c]` is
/// the tile of row r, column c, or `None` where that file does not exist (a grey tile
/// marked "missing"), so that every column means the same thing in every row. Tiles
/// must share one size; `gap` px of white between them.
pub fn labelled_sheet(
    headers: &[String],
    row_labels: &[String],
    rows: &[Vec<Option<RgbImage>>],
    gap: usize,
    px: u32,
) -> RgbImage {
    use super::annotate;
    let (tw, th) = rows
        .iter()
        .flatten()
        .flatten()
        .next()
        .map_or((1, 1), |t| (t.width(), t.height()));
    let missing = {
        let mut m = RgbImage::filled(ImageSize::new(tw, th), 200);
        let (w, h) = annotate::text_size("missing", px);
        annotate::draw_text(
            &mut m,
            (tw as i32 - w as i32) / 2,
            (th as i32 - h as i32) / 2,
            "missing",
            px,
            [90, 90, 90],
        );
        m
    };
    let filled: Vec<Vec<RgbImage>> = rows
        .iter()
        .map(|r| {
            (0..headers.len())
                .map(|c| {
                    r.get(c)
                        .cloned()
                        .flatten()
                        .unwrap_or_else(|| missing.clone())
                })
                .collect()
        })
        .collect();
    let grid = tile(&filled, gap);
    let label_w = row_labels
        .iter()
        .flat_map(|l| l.lines())
        .map(|l| annotate::text_size(l, px).0 as usize)
        .max()
        .unwrap_or(0)
        + 2 * gap
        + 4;
    let header_h = px as usize * 2;
    let size = ImageSize::new(label_w + grid.width(), header_h + grid.height());
    let mut out = RgbImage::filled(size, 255);
    annotate::blit(&mut out, &grid, label_w, header_h);
    for (c, h) in headers.iter().enumerate() {
        let cap = annotate::caption(tw, header_h, h, px);
        annotate::blit(&mut out, &cap, label_w + gap + c * (tw + gap), 0);
    }
    for (r, l) in row_labels.iter().enumerate() {
        let y0 = header_h + gap + r * (th + gap) + th / 2;
        let lines: Vec<&str> = l.lines().collect();
        let line_h = px as usize + 2;
        let top = y0.saturating_sub(lines.len() * line_h / 2);
        for (i, line) in lines.iter().enumerate() {
            annotate::draw_text(
                &mut out,
                gap as i32,
                (top + i * line_h) as i32,
                line,
                px,
                annotate::INK,
            );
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

    #[test]
    fn labelled_sheet_keeps_its_columns_and_marks_missing_tiles() {
        let a = RgbImage::filled(ImageSize::new(60, 40), 10);
        let headers = vec!["clean RGB".to_string(), "attention".to_string()];
        let labels = vec![
            "scene 1\nimage 0".to_string(),
            "scene 2\nimage 0".to_string(),
        ];
        let rows = vec![vec![Some(a.clone()), Some(a.clone())], vec![Some(a), None]];
        let s = labelled_sheet(&headers, &labels, &rows, 4, 12);
        let header_h = 24;
        let label_w = s.width() - (2 * 60 + 3 * 4);
        assert!(label_w > 40, "room for the row labels: {label_w}");
        assert_eq!(s.height(), header_h + 2 * 40 + 3 * 4);
        // row 1, column 1 is the grey "missing" tile; row 0, column 1 the image
        let (x1, y0, y1) = (
            label_w + 4 + 64 + 2,
            header_h + 4 + 2,
            header_h + 4 + 44 + 2,
        );
        assert_eq!(s.pixel(x1, y0), &[10, 10, 10]);
        assert_eq!(s.pixel(x1, y1), &[200, 200, 200]);
        // the header has ink above each column, the label column ink beside each row
        let ink = |x0: usize, x1: usize, y0: usize, y1: usize| {
            (y0..y1)
                .flat_map(|v| (x0..x1).map(move |u| (u, v)))
                .filter(|&(u, v)| s.pixel(u, v)[0] < 128)
                .count()
        };
        assert!(ink(label_w, label_w + 64, 0, header_h) > 20);
        assert!(ink(label_w + 64, label_w + 128, 0, header_h) > 20);
        assert!(ink(0, label_w, header_h, header_h + 44) > 20);
        assert!(ink(0, label_w, header_h + 44, s.height()) > 20);
    }
}
