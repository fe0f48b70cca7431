//! Text, legends, labels and colour bars on raster pictures (`render`, `sheet`), drawn
//! with plotters and the bundled DejaVu Sans, so that a picture explains itself without
//! its command line.

use crate::image::{ImageSize, RgbImage};
use plotters::prelude::*;
use plotters::style::FontStyle;

static FONT: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");
/// The family name the bundled font is registered under.
pub(crate) const FONT_NAME: &str = "sans-serif";

/// Registers the bundled font with plotters (once per process).
pub(crate) fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(FONT_NAME, FontStyle::Normal, FONT);
    });
}

/// White.
pub const WHITE_RGB: [u8; 3] = [255, 255, 255];
/// Near-black, for text on white.
pub const INK: [u8; 3] = [20, 20, 20];

/// Width and height in pixels of `text` at `px` pixels.
pub fn text_size(text: &str, px: u32) -> (u32, u32) {
    register_font();
    if text.is_empty() {
        return (0, px);
    }
    let font = (FONT_NAME, f64::from(px)).into_font();
    font.box_size(text)
        .unwrap_or((text.len() as u32 * px / 2, px))
}

/// Draws `text` with its top-left corner at (x, y), anti-aliased over what is there.
pub fn draw_text(img: &mut RgbImage, x: i32, y: i32, text: &str, px: u32, color: [u8; 3]) {
    register_font();
    if text.is_empty() || img.width() == 0 || img.height() == 0 {
        return;
    }
    let (w, h) = (img.width() as u32, img.height() as u32);
    let root = BitMapBackend::with_buffer(img.data_mut(), (w, h)).into_drawing_area();
    let style = (FONT_NAME, f64::from(px))
        .into_font()
        .color(&RGBColor(color[0], color[1], color[2]));
    // Drawing errors (a glyph the font lacks) leave the picture without that text.
    let _ = root.draw(&Text::new(text.to_string(), (x, y), style));
    let _ = root.present();
}

/// Blends `color` with opacity `alpha` (0–1) over the rectangle [x0, x1) × [y0, y1),
/// clipped to the image.
pub fn fill_rect(
    img: &mut RgbImage,
    x0: i64,
    y0: i64,
    x1: i64,
    y1: i64,
    color: [u8; 3],
    alpha: f64,
) {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let a = alpha.clamp(0.0, 1.0);
    for v in y0.max(0)..y1.min(h) {
        for u in x0.max(0)..x1.min(w) {
            let p = img.pixel_mut(u as usize, v as usize);
            for c in 0..3 {
                p[c] = (f64::from(p[c]) * (1.0 - a) + f64::from(color[c]) * a).round() as u8;
            }
        }
    }
}

/// A rectangle (x0, y0, x1, y1), x1 and y1 exclusive.
pub type Rect = (i64, i64, i64, i64);

/// Lines of text, each with its colour.
pub type Lines = Vec<(String, [u8; 3])>;

/// Width and height of a [`label`] of `lines` at `px` pixels.
pub fn label_size(lines: &[(String, [u8; 3])], px: u32) -> (i64, i64) {
    let pad = i64::from(px / 3).max(2);
    let line_h = i64::from(px) + pad / 2;
    let width = lines
        .iter()
        .map(|(t, _)| i64::from(text_size(t, px).0))
        .max()
        .unwrap_or(0)
        + 2 * pad;
    (width, line_h * lines.len() as i64 + pad)
}

/// Lines of coloured text on a dark translucent box whose top-left corner is as close to
/// (x, y) as the image allows; returns the box.
pub fn label(img: &mut RgbImage, x: i64, y: i64, lines: &[(String, [u8; 3])], px: u32) -> Rect {
    let (width, height) = label_size(lines, px);
    let (w, h) = (img.width() as i64, img.height() as i64);
    let x0 = x.min(w - width).max(0);
    let y0 = y.min(h - height).max(0);
    draw_label_at(img, x0, y0, lines, px)
}

/// Several labels, each as close to its wanted top-left corner as the image allows
/// without covering an earlier one or a rectangle of `taken`: a label that would
/// overlap moves down below what it hits (or up when it would leave the image).
/// Returns the boxes, in order.
pub fn place_labels(
    img: &mut RgbImage,
    items: &[((i64, i64), Lines)],
    px: u32,
    taken: &[Rect],
) -> Vec<Rect> {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let mut taken: Vec<Rect> = taken.to_vec();
    let mut placed = Vec::new();
    let overlaps = |a: &Rect, b: &Rect| a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3;
    for ((x, y), lines) in items {
        let (width, height) = label_size(lines, px);
        let x0 = (*x).min(w - width).max(0);
        let mut y0 = (*y).min(h - height).max(0);
        // move down past every box it hits; if that leaves the image, search upwards
        for _ in 0..=taken.len() {
            let r = (x0, y0, x0 + width, y0 + height);
            match taken.iter().find(|t| overlaps(&r, t)) {
                Some(t) => y0 = t.3 + 1,
                None => break,
            }
        }
        if y0 + height > h {
            y0 = (*y).min(h - height).max(0);
            for _ in 0..=taken.len() {
                let r = (x0, y0, x0 + width, y0 + height);
                match taken.iter().find(|t| overlaps(&r, t)) {
                    Some(t) => y0 = t.1 - height - 1,
                    None => break,
                }
            }
            y0 = y0.max(0);
        }
        let r = draw_label_at(img, x0, y0, lines, px);
        taken.push(r);
        placed.push(r);
    }
    placed
}

fn draw_label_at(
    img: &mut RgbImage,
    x0: i64,
    y0: i64,
    lines: &[(String, [u8; 3])],
    px: u32,
) -> Rect {
    let pad = i64::from(px / 3).max(2);
    let line_h = i64::from(px) + pad / 2;
    let (width, height) = label_size(lines, px);
    fill_rect(img, x0, y0, x0 + width, y0 + height, [0, 0, 0], 0.6);
    for (i, (t, c)) in lines.iter().enumerate() {
        draw_text(
            img,
            (x0 + pad) as i32,
            (y0 + pad / 2 + line_h * i as i64) as i32,
            t,
            px,
            *c,
        );
    }
    (x0, y0, x0 + width, y0 + height)
}

/// A legend in the top-left corner: a colour swatch and its meaning per entry; returns
/// its box.
pub fn legend(img: &mut RgbImage, entries: &[(&str, [u8; 3])], px: u32) -> Rect {
    let pad = i64::from(px / 3).max(2);
    let line_h = i64::from(px) + pad;
    let swatch = i64::from(px);
    let width = entries
        .iter()
        .map(|(t, _)| i64::from(text_size(t, px).0))
        .max()
        .unwrap_or(0)
        + swatch
        + 3 * pad;
    let height = line_h * entries.len() as i64 + pad;
    fill_rect(img, 0, 0, width, height, [0, 0, 0], 0.6);
    for (i, (t, c)) in entries.iter().enumerate() {
        let y = pad + line_h * i as i64;
        fill_rect(img, pad, y + 1, pad + swatch, y + swatch - 1, *c, 1.0);
        draw_text(img, (2 * pad + swatch) as i32, y as i32, t, px, WHITE_RGB);
    }
    (0, 0, width, height)
}

/// A white strip `width` × `height` with `text` centred in it (a column header).
pub fn caption(width: usize, height: usize, text: &str, px: u32) -> RgbImage {
    let mut img = RgbImage::filled(ImageSize::new(width, height), 255);
    let (tw, th) = text_size(text, px);
    draw_text(
        &mut img,
        (width as i32 - tw as i32) / 2,
        (height as i32 - th as i32) / 2,
        text,
        px,
        INK,
    );
    img
}

/// A vertical colour bar `height` px tall on white: the ramp from `lo` (bottom) to `hi`
/// (top) — reversed when `descending`, as for depth drawn near = bright — with ticks at
/// both ends and the middle, and `title` above. About 90 px wide.
pub fn colour_bar(
    height: usize,
    ramp: fn(f64) -> [u8; 3],
    lo: f64,
    hi: f64,
    descending: bool,
    title: &str,
    px: u32,
) -> RgbImage {
    let tick_w = [lo, hi, 0.5 * (lo + hi)]
        .iter()
        .map(|v| text_size(&tick(*v, lo, hi), px).0)
        .max()
        .unwrap_or(0) as usize;
    let title_w = text_size(title, px).0 as usize;
    let bar_w = 14usize;
    let width = (8 + bar_w + 6 + tick_w + 8).max(title_w + 16);
    let mut img = RgbImage::filled(ImageSize::new(width, height), 255);
    let top = px as usize * 2;
    let bottom = height.saturating_sub(px as usize);
    if bottom <= top + 2 {
        return img;
    }
    draw_text(&mut img, 4, 2, title, px, INK);
    let span = (bottom - top - 1) as f64;
    for v in top..bottom {
        let s = (bottom - 1 - v) as f64 / span; // 0 at the bottom, 1 at the top
        let t = if descending { 1.0 - s } else { s };
        let c = ramp(t);
        for u in 8..8 + bar_w {
            img.pixel_mut(u, v).copy_from_slice(&c);
        }
    }
    for (s, value) in [(0.0, lo), (0.5, 0.5 * (lo + hi)), (1.0, hi)] {
        let v = bottom as f64 - 1.0 - s * span;
        fill_rect(
            &mut img,
            8 + bar_w as i64,
            v as i64,
            8 + bar_w as i64 + 4,
            v as i64 + 1,
            INK,
            1.0,
        );
        let text = tick(value, lo, hi);
        let y = (v - f64::from(px) / 2.0).round() as i32;
        draw_text(&mut img, (8 + bar_w + 6) as i32, y, &text, px, INK);
    }
    img
}

/// A tick label with as many decimals as the range needs.
fn tick(v: f64, lo: f64, hi: f64) -> String {
    let span = (hi - lo).abs();
    if span >= 10.0 {
        format!("{v:.0}")
    } else if span >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// `img` with `right` beside it on white (heights may differ; aligned to the top).
pub fn beside(img: &RgbImage, right: &RgbImage) -> RgbImage {
    beside_on(img, right, 255)
}

/// `img` with `right` beside it, on grey level `background` where the shorter one
/// leaves room (aligned to the top).
pub fn beside_on(img: &RgbImage, right: &RgbImage, background: u8) -> RgbImage {
    let size = ImageSize::new(
        img.width() + right.width(),
        img.height().max(right.height()),
    );
    let mut out = RgbImage::filled(size, background);
    blit(&mut out, img, 0, 0);
    blit(&mut out, right, img.width(), 0);
    out
}

/// `top` above `img` on white (widths may differ; aligned to the left).
pub fn above(top: &RgbImage, img: &RgbImage) -> RgbImage {
    let size = ImageSize::new(top.width().max(img.width()), top.height() + img.height());
    let mut out = RgbImage::filled(size, 255);
    blit(&mut out, top, 0, 0);
    blit(&mut out, img, 0, top.height());
    out
}

/// Copies `src` into `dst` with its top-left corner at (x0, y0), clipped.
pub fn blit(dst: &mut RgbImage, src: &RgbImage, x0: usize, y0: usize) {
    if x0 >= dst.width() || y0 >= dst.height() {
        return;
    }
    let w = src.width().min(dst.width() - x0);
    let dw = dst.width();
    for v in 0..src.height().min(dst.height() - y0) {
        let s = &src.data()[v * src.width() * 3..(v * src.width() + w) * 3];
        let start = ((y0 + v) * dw + x0) * 3;
        dst.data_mut()[start..start + w * 3].copy_from_slice(s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dark_pixels(img: &RgbImage, x0: usize, x1: usize, y0: usize, y1: usize) -> usize {
        let mut n = 0;
        for v in y0..y1 {
            for u in x0..x1 {
                if img.pixel(u, v).iter().all(|&c| c < 128) {
                    n += 1;
                }
            }
        }
        n
    }

    #[test]
    fn text_is_drawn_where_asked_and_nowhere_else() {
        let mut img = RgbImage::filled(ImageSize::new(200, 60), 255);
        let (tw, th) = text_size("ground truth", 14);
        assert!(tw > 40 && tw < 140, "width {tw}");
        assert!((10..=20).contains(&th), "height {th}");
        draw_text(&mut img, 20, 10, "ground truth", 14, INK);
        let inside = dark_pixels(&img, 20, 20 + tw as usize, 10, 10 + th as usize + 4);
        assert!(inside > 30, "{inside} dark pixels in the text box");
        assert_eq!(dark_pixels(&img, 0, 18, 0, 60), 0, "left of the text");
        assert_eq!(dark_pixels(&img, 0, 200, 40, 60), 0, "below the text");
    }

    #[test]
    fn labels_stay_inside_the_image() {
        let mut img = RgbImage::filled(ImageSize::new(120, 80), 255);
        let lines = vec![
            ("cat".to_string(), WHITE_RGB),
            ("no estimate".to_string(), WHITE_RGB),
        ];
        let (x0, y0, x1, y1) = label(&mut img, 110, 75, &lines, 12);
        assert!(
            x0 >= 0 && y0 >= 0 && x1 <= 120 && y1 <= 80,
            "{x0},{y0},{x1},{y1}"
        );
        // the box is darkened: 0.6 black over white
        assert_eq!(img.pixel(x0 as usize, y0 as usize), &[102, 102, 102]);
    }

    #[test]
    fn placed_labels_do_not_overlap() {
        let mut img = RgbImage::filled(ImageSize::new(300, 200), 255);
        let lines = || {
            vec![
                ("cat".to_string(), WHITE_RGB),
                ("ADD 3.0 mm".to_string(), WHITE_RGB),
            ]
        };
        let legend_box = legend(&mut img, &[("ground truth", [0, 255, 0])], 12);
        let items = vec![((0, 0), lines()), ((5, 3), lines()), ((290, 195), lines())];
        let boxes = place_labels(&mut img, &items, 12, &[legend_box]);
        let all: Vec<Rect> = std::iter::once(legend_box)
            .chain(boxes.iter().copied())
            .collect();
        for (i, a) in all.iter().enumerate() {
            assert!(
                a.0 >= 0 && a.1 >= 0 && a.2 <= 300 && a.3 <= 200,
                "{a:?} leaves the image"
            );
            for b in &all[i + 1..] {
                let overlap = a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3;
                assert!(!overlap, "{a:?} and {b:?} overlap");
            }
        }
    }

    #[test]
    fn colour_bar_runs_from_lo_at_the_bottom_to_hi_at_the_top() {
        let ramp = |t: f64| [(t * 255.0).round() as u8, 0, 0];
        let bar = colour_bar(200, ramp, 0.0, 1.0, false, "attention", 12);
        let column = 12; // inside the bar (x 8..22)
        let top_v = (0..200).find(|&v| bar.pixel(column, v)[1] == 0).unwrap();
        let bottom_v = (0..200)
            .rev()
            .find(|&v| bar.pixel(column, v)[1] == 0)
            .unwrap();
        assert_eq!(bar.pixel(column, top_v)[0], 255);
        assert_eq!(bar.pixel(column, bottom_v)[0], 0);
        let desc = colour_bar(200, ramp, 300.0, 1600.0, true, "depth (mm)", 12);
        assert_eq!(desc.pixel(column, top_v)[0], 0, "descending: hi is dark");
        assert_eq!(tick(300.0, 300.0, 1600.0), "300");
        assert_eq!(tick(0.5, 0.0, 1.0), "0.5");
        assert_eq!(tick(0.25, 0.0, 0.5), "0.25");
    }

    #[test]
    fn beside_and_above_keep_both_pictures() {
        let a = RgbImage::filled(ImageSize::new(3, 2), 10);
        let b = RgbImage::filled(ImageSize::new(2, 4), 20);
        assert_eq!(
            beside(&a, &b).pixel(0, 3),
            &[255, 255, 255],
            "white below a"
        );
        let t = above(&a, &b);
        assert_eq!(t.size(), ImageSize::new(3, 6));
        assert_eq!(t.pixel(1, 5), &[20, 20, 20]);
        assert_eq!(t.pixel(2, 5), &[255, 255, 255]);
    }
}
