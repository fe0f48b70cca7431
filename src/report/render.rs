//! Pose overlays: ground-truth and estimated poses drawn over a frame as the projected
//! 3-D bounding box of the model, the model's x/y/z axes and the outline of the
//! projected mesh, plus the side panel (attention heat map or coloured depth).
//!
//! Conventions are BOP's: a pose maps model points (mm) into the camera frame,
//! `x_cam = R·x + t`, projected with [`Intrinsics::project`]; pixel (u, v) has its centre
//! at integer coordinates (OpenCV), so a projected point lands on the pixel nearest to
//! it. Lines are Bresenham lines clipped to the image; anything with an end behind the
//! camera (z ≤ 0) is skipped.

use crate::camera::Intrinsics;
use crate::dataset::results::Estimate;
use crate::geometry::mesh::Aabb;
use crate::geometry::{Mesh, Pose};
use crate::image::{DepthMap, GrayImage, ImageSize, RgbImage};
use nalgebra::{Point3, Vector3};

/// Colour of ground-truth poses (green).
pub const GT_COLOR: [u8; 3] = [0, 255, 0];
/// Colour of estimated poses (magenta).
pub const ESTIMATE_COLOR: [u8; 3] = [255, 0, 255];
/// Colours of the model's x, y and z axes (red, green, blue; shades that differ from
/// [`GT_COLOR`] and [`ESTIMATE_COLOR`] so that the pose colours stay recognisable).
pub const AXIS_COLORS: [[u8; 3]; 3] = [[255, 40, 40], [40, 190, 40], [40, 110, 255]];

/// The 12 edges of a box, as index pairs into [`box_corners`] (corners that differ in
/// exactly one coordinate).
pub const BOX_EDGES: [(usize, usize); 12] = [
    (0, 1),
    (2, 3),
    (4, 5),
    (6, 7),
    (0, 2),
    (1, 3),
    (4, 6),
    (5, 7),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

/// How overlays are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Style {
    /// Line and outline width in pixels (at least 1).
    pub thickness: usize,
    /// Draw the projected 3-D bounding box.
    pub bbox: bool,
    /// Draw the model's x/y/z axes.
    pub axes: bool,
    /// Draw the outline of the projected mesh.
    pub silhouette: bool,
}

impl Default for Style {
    /// 2 px lines; box, axes and silhouette outline all on.
    fn default() -> Self {
        Style {
            thickness: 2,
            bbox: true,
            axes: true,
            silhouette: true,
        }
    }
}

/// One pose to draw: a model, where it is, and in which colour.
#[derive(Debug, Clone, Copy)]
pub struct PoseOverlay<'a> {
    /// The model (mm, model frame).
    pub mesh: &'a Mesh,
    /// Model → camera.
    pub pose: Pose,
    /// Colour of its box and outline (the axes use [`AXIS_COLORS`]).
    pub color: [u8; 3],
}

/// The 8 corners of a box; corner `i` takes the maximum x when bit 0 of `i` is set, the
/// maximum y for bit 1 and the maximum z for bit 2.
pub fn box_corners(bb: &Aabb) -> [Point3<f64>; 8] {
    std::array::from_fn(|i| {
        Point3::new(
            if i & 1 != 0 { bb.max.x } else { bb.min.x },
            if i & 2 != 0 { bb.max.y } else { bb.min.y },
            if i & 4 != 0 { bb.max.z } else { bb.min.z },
        )
    })
}

/// Projects a model point posed by `pose`; `None` when it lies behind the camera.
pub fn project_point(k: &Intrinsics, pose: &Pose, p: &Point3<f64>) -> Option<(f64, f64)> {
    k.project(&pose.transform(p))
}

/// The pixel nearest to image coordinates (u, v) (pixel centres at integers).
fn nearest_pixel(p: (f64, f64)) -> (i64, i64) {
    (p.0.round() as i64, p.1.round() as i64)
}

fn put(img: &mut RgbImage, x: i64, y: i64, color: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as usize) < img.width() && (y as usize) < img.height() {
        img.pixel_mut(x as usize, y as usize)
            .copy_from_slice(&color);
    }
}

/// A `thickness`×`thickness` square brush at (x, y): offsets −⌊(t−1)/2⌋ … ⌈(t−1)/2⌉,
/// so 1 px is the pixel itself and 2 px adds the pixels right of and below it.
fn stamp(img: &mut RgbImage, x: i64, y: i64, color: [u8; 3], thickness: usize) {
    let t = thickness.max(1) as i64;
    let lo = -((t - 1) / 2);
    for dy in lo..lo + t {
        for dx in lo..lo + t {
            put(img, x + dx, y + dy, color);
        }
    }
}

/// Clips the segment a–b to the rectangle [x0, x1] × [y0, y1] (Liang–Barsky); `None`
/// when no part of it is inside.
fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    (x0, y0, x1, y1): (f64, f64, f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, a.0 - x0),
        (dx, x1 - a.0),
        (-dy, a.1 - y0),
        (dy, y1 - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
            if t0 > t1 {
                return None;
            }
        }
    }
    Some((
        (a.0 + t0 * dx, a.1 + t0 * dy),
        (a.0 + t1 * dx, a.1 + t1 * dy),
    ))
}

/// Draws a Bresenham line between image coordinates `a` and `b` (from the pixel nearest
/// to `a` to the pixel nearest to `b`), `thickness` px wide, clipped to the image.
/// Non-finite coordinates draw nothing.
pub fn draw_line(
    img: &mut RgbImage,
    a: (f64, f64),
    b: (f64, f64),
    color: [u8; 3],
    thickness: usize,
) {
    if ![a.0, a.1, b.0, b.1].iter().all(|v| v.is_finite()) || img.width() == 0 {
        return;
    }
    // Clip with a margin of a few pixels so that the rounded ends of a clipped line are
    // those of the unclipped one inside the image, and coordinates stay small.
    let m = 2.0 + thickness as f64;
    let rect = (
        -m,
        -m,
        img.width() as f64 - 1.0 + m,
        img.height() as f64 - 1.0 + m,
    );
    let Some((a, b)) = clip_segment(a, b, rect) else {
        return;
    };
    let (mut x, mut y) = nearest_pixel(a);
    let (x1, y1) = nearest_pixel(b);
    let dx = (x1 - x).abs();
    let dy = -(y1 - y).abs();
    let sx = if x < x1 { 1 } else { -1 };
    let sy = if y < y1 { 1 } else { -1 };
    let mut err = dx + dy;
    loop {
        stamp(img, x, y, color, thickness);
        if x == x1 && y == y1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

/// Draws the segment between model points `a` and `b` posed by `pose`; skipped when
/// either end lies behind the camera.
pub fn draw_segment_3d(
    img: &mut RgbImage,
    k: &Intrinsics,
    pose: &Pose,
    (a, b): (&Point3<f64>, &Point3<f64>),
    color: [u8; 3],
    thickness: usize,
) {
    if let (Some(pa), Some(pb)) = (project_point(k, pose, a), project_point(k, pose, b)) {
        draw_line(img, pa, pb, color, thickness);
    }
}

/// Draws the 12 edges of the box `bb` (model frame) posed by `pose`.
pub fn draw_box(
    img: &mut RgbImage,
    k: &Intrinsics,
    pose: &Pose,
    bb: &Aabb,
    color: [u8; 3],
    thickness: usize,
) {
    let c = box_corners(bb);
    for (i, j) in BOX_EDGES {
        draw_segment_3d(img, k, pose, (&c[i], &c[j]), color, thickness);
    }
}

/// Draws the model's x, y and z axes from the model origin, `length` mm long, in
/// [`AXIS_COLORS`] (z last, so on top).
pub fn draw_axes(img: &mut RgbImage, k: &Intrinsics, pose: &Pose, length: f64, thickness: usize) {
    if !(length.is_finite() && length > 0.0) {
        return;
    }
    let o = Point3::origin();
    for (axis, color) in AXIS_COLORS.iter().enumerate() {
        let mut e = Vector3::zeros();
        e[axis] = length;
        draw_segment_3d(img, k, pose, (&o, &(o + e)), *color, thickness);
    }
}

/// The axis length drawn for a model: half the smallest side of its bounding box (half
/// the largest when the box is flat).
pub fn axis_length(bb: &Aabb) -> f64 {
    let s = bb.size();
    let min = s.min();
    if min > 0.0 {
        0.5 * min
    } else {
        0.5 * s.max()
    }
}

/// Rasterises the mesh posed by `pose` into a mask of `size` (255 inside): every
/// triangle is filled without depth test, a pixel is inside when its centre is inside
/// the projected triangle (edges included). Triangles with a vertex behind the camera
/// are skipped.
pub fn silhouette_mask(mesh: &Mesh, k: &Intrinsics, pose: &Pose, size: ImageSize) -> GrayImage {
    let mut mask = GrayImage::new(size);
    if size.area() == 0 {
        return mask;
    }
    let proj: Vec<Option<(f64, f64)>> = mesh
        .vertices
        .iter()
        .map(|p| project_point(k, pose, p))
        .collect();
    let (w, h) = (size.width as f64, size.height as f64);
    for f in &mesh.faces {
        let get = |i: u32| proj.get(i as usize).copied().flatten();
        let (Some(a), Some(b), Some(c)) = (get(f[0]), get(f[1]), get(f[2])) else {
            continue;
        };
        let area = (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0);
        if !area.is_finite() || area == 0.0 {
            continue;
        }
        let (umin, umax) = (a.0.min(b.0).min(c.0), a.0.max(b.0).max(c.0));
        let (vmin, vmax) = (a.1.min(b.1).min(c.1), a.1.max(b.1).max(c.1));
        if umax < 0.0 || vmax < 0.0 || umin > w - 1.0 || vmin > h - 1.0 {
            continue;
        }
        let u0 = umin.ceil().max(0.0) as usize;
        let u1 = umax.floor().min(w - 1.0) as usize;
        let v0 = vmin.ceil().max(0.0) as usize;
        let v1 = vmax.floor().min(h - 1.0) as usize;
        let s = area.signum();
        let edge = |p: (f64, f64), q: (f64, f64), x: f64, y: f64| {
            s * ((q.0 - p.0) * (y - p.1) - (q.1 - p.1) * (x - p.0))
        };
        for v in v0..=v1 {
            let y = v as f64;
            for u in u0..=u1 {
                let x = u as f64;
                if edge(a, b, x, y) >= 0.0 && edge(b, c, x, y) >= 0.0 && edge(c, a, x, y) >= 0.0 {
                    mask.set(u, v, 255);
                }
            }
        }
    }
    mask
}

/// The outline of a mask: the inside pixels within `thickness` px (Chebyshev distance)
/// of an outside pixel. Pixels beyond the image border count as inside, so a mask cut
/// by the border has no outline along it.
pub fn mask_outline(mask: &GrayImage, thickness: usize) -> GrayImage {
    let size = mask.size();
    let mut out = GrayImage::new(size);
    let r = thickness.max(1) as i64;
    let (w, h) = (size.width as i64, size.height as i64);
    let outside = |x: i64, y: i64| {
        x >= 0 && y >= 0 && x < w && y < h && mask.get(x as usize, y as usize) == 0
    };
    for v in 0..h {
        for u in 0..w {
            if mask.get(u as usize, v as usize) == 0 {
                continue;
            }
            let edge = (-r..=r).any(|dy| (-r..=r).any(|dx| outside(u + dx, v + dy)));
            if edge {
                out.set(u as usize, v as usize, 255);
            }
        }
    }
    out
}

/// Paints `color` where `mask` is non-zero (sizes must agree; extra pixels are ignored).
pub fn paint_mask(img: &mut RgbImage, mask: &GrayImage, color: [u8; 3]) {
    let w = img.width().min(mask.width());
    let h = img.height().min(mask.height());
    for v in 0..h {
        for u in 0..w {
            if mask.get(u, v) != 0 {
                img.pixel_mut(u, v).copy_from_slice(&color);
            }
        }
    }
}

/// Draws the outline of the mesh posed by `pose` (see [`silhouette_mask`] and
/// [`mask_outline`]).
pub fn draw_silhouette(
    img: &mut RgbImage,
    k: &Intrinsics,
    pose: &Pose,
    mesh: &Mesh,
    color: [u8; 3],
    thickness: usize,
) {
    let mask = silhouette_mask(mesh, k, pose, img.size());
    paint_mask(img, &mask_outline(&mask, thickness), color);
}

/// Draws one pose: outline, box and axes as `style` asks.
pub fn draw_pose(img: &mut RgbImage, k: &Intrinsics, overlay: &PoseOverlay<'_>, style: &Style) {
    draw_overlays(img, k, std::slice::from_ref(overlay), style);
}

/// Draws several poses in layers: every outline first, then every box, then every set
/// of axes, so that lines are not hidden under another pose's outline.
pub fn draw_overlays(
    img: &mut RgbImage,
    k: &Intrinsics,
    overlays: &[PoseOverlay<'_>],
    style: &Style,
) {
    let t = style.thickness.max(1);
    if style.silhouette {
        for o in overlays {
            draw_silhouette(img, k, &o.pose, o.mesh, o.color, t);
        }
    }
    let boxes: Vec<Option<Aabb>> = overlays.iter().map(|o| o.mesh.aabb()).collect();
    if style.bbox {
        for (o, bb) in overlays.iter().zip(&boxes) {
            if let Some(bb) = bb {
                draw_box(img, k, &o.pose, bb, o.color, t);
            }
        }
    }
    if style.axes {
        for (o, bb) in overlays.iter().zip(&boxes) {
            if let Some(bb) = bb {
                draw_axes(img, k, &o.pose, axis_length(bb), t);
            }
        }
    }
}

/// For each GT instance (by object id, in order), the estimate to draw: the
/// highest-scoring estimate of that object not taken by an earlier instance of the same
/// object. `estimates` are those of the frame.
pub fn best_estimates<'a>(
    gt_objects: &[u32],
    estimates: &[&'a Estimate],
) -> Vec<Option<&'a Estimate>> {
    let mut sorted: Vec<&'a Estimate> = estimates.to_vec();
    sorted.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut taken = vec![false; sorted.len()];
    gt_objects
        .iter()
        .map(|&obj| {
            let i = (0..sorted.len()).find(|&i| !taken[i] && sorted[i].obj_id == obj)?;
            taken[i] = true;
            Some(sorted[i])
        })
        .collect()
}

/// A depth map as colour (near = bright, no reading = black), ranged over the 2nd–98th
/// percentile of its valid values.
pub fn depth_panel(depth: &DepthMap) -> RgbImage {
    depth_panel_ranged(depth).0
}

/// [`depth_panel`] and the depth range of its colour map in mm (near, far), for its
/// colour bar; `None` when the map has no reading.
pub fn depth_panel_ranged(depth: &DepthMap) -> (RgbImage, Option<(f64, f64)>) {
    let mut valid: Vec<u16> = depth
        .raw
        .data()
        .iter()
        .copied()
        .filter(|&d| d > 0)
        .collect();
    if valid.is_empty() {
        return (RgbImage::new(depth.size()), None);
    }
    valid.sort_unstable();
    let at = |q: f64| f64::from(valid[((valid.len() - 1) as f64 * q).round() as usize]);
    let lo = at(0.02);
    let hi = at(0.98).max(lo + 1.0);
    (
        super::sheet::depth_to_rgb(&depth.raw, lo, hi),
        Some((lo * depth.depth_scale, hi * depth.depth_scale)),
    )
}

/// Text colour of a correct estimate (light green).
pub const CORRECT_COLOR: [u8; 3] = [140, 255, 140];
/// Text colour of a wrong estimate (light red).
pub const WRONG_COLOR: [u8; 3] = [255, 120, 120];
/// Text colour of a GT instance without an estimate (amber).
pub const MISSING_COLOR: [u8; 3] = [255, 200, 60];

/// How one drawn instance fared, for its label.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Scored against its GT pose: the metric's name (`ADD`, `ADD-S`), the error and the
    /// object's diameter (mm), and whether the error is below the threshold.
    Scored {
        /// `ADD` or `ADD-S`.
        metric: &'static str,
        /// The error (mm).
        error_mm: f64,
        /// The object's diameter (mm).
        diameter_mm: f64,
        /// Error below threshold × diameter.
        correct: bool,
    },
    /// A GT instance that got no estimate (it counts as wrong).
    NoEstimate,
    /// An estimate without ground truth: its score.
    Unscored {
        /// The estimate's score.
        score: f64,
    },
}

/// The label of one instance: its object's name, then the verdict (coloured).
pub fn verdict_lines(name: &str, verdict: &Verdict) -> super::annotate::Lines {
    let second = match verdict {
        Verdict::Scored {
            metric,
            error_mm,
            diameter_mm,
            correct,
        } => (
            format!(
                "{metric} {error_mm:.1} mm = {:.2} d, {}",
                error_mm / diameter_mm.max(1e-9),
                if *correct { "correct" } else { "wrong" }
            ),
            if *correct { CORRECT_COLOR } else { WRONG_COLOR },
        ),
        Verdict::NoEstimate => ("no estimate".to_string(), MISSING_COLOR),
        Verdict::Unscored { score } => (format!("score {score:.3}, no GT"), [255, 255, 255]),
    };
    vec![(name.to_string(), [255, 255, 255]), second]
}

/// Where an instance's label goes: the top-left corner of its posed model's projected
/// 3-D box (image coordinates), `None` when the box is behind the camera.
pub fn label_anchor(k: &Intrinsics, pose: &Pose, mesh: &Mesh) -> Option<(f64, f64)> {
    let bb = mesh.aabb()?;
    let pts: Vec<(f64, f64)> = box_corners(&bb)
        .iter()
        .filter_map(|c| project_point(k, pose, c))
        .collect();
    if pts.is_empty() {
        return None;
    }
    let u = pts.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let v = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    Some((u, v))
}

/// `left` and `right` side by side, no gap: width the sum of theirs, height the larger,
/// black where the shorter one leaves room.
pub fn side_by_side(left: &RgbImage, right: &RgbImage) -> RgbImage {
    super::annotate::beside_on(left, right, 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    fn cube(h: f64) -> Mesh {
        let vertices = box_corners(&Aabb {
            min: Point3::new(-h, -h, -h),
            max: Point3::new(h, h, h),
        })
        .to_vec();
        // two triangles per face
        let quads = [
            [0, 1, 3, 2],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 3, 7, 6],
            [0, 2, 6, 4],
            [1, 3, 7, 5],
        ];
        let faces = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        Mesh {
            vertices,
            faces,
            ..Mesh::default()
        }
    }

    fn count(img: &RgbImage, c: [u8; 3]) -> usize {
        img.data().chunks(3).filter(|p| *p == c).count()
    }

    #[test]
    fn clipped_line_keeps_inside_pixels() {
        let mut a = RgbImage::new(ImageSize::new(20, 10));
        draw_line(&mut a, (-1000.0, 5.0), (1000.0, 5.0), [9, 9, 9], 1);
        assert_eq!(count(&a, [9, 9, 9]), 20);
        for u in 0..20 {
            assert_eq!(a.pixel(u, 5), &[9, 9, 9]);
        }
        let mut b = RgbImage::new(ImageSize::new(20, 10));
        draw_line(&mut b, (-6.0, -5.0), (-3.0, 30.0), [9, 9, 9], 2);
        draw_line(&mut b, (f64::NAN, 0.0), (3.0, 3.0), [9, 9, 9], 2);
        assert_eq!(count(&b, [9, 9, 9]), 0);
        let mut c = RgbImage::new(ImageSize::new(20, 10));
        draw_line(&mut c, (2.0, 2.0), (2.0, 2.0), [9, 9, 9], 2);
        assert_eq!(count(&c, [9, 9, 9]), 4);
        assert_eq!(c.pixel(3, 3), &[9, 9, 9]);
    }

    #[test]
    fn behind_the_camera_draws_nothing() {
        let k = Intrinsics::new(100.0, 100.0, 50.0, 50.0);
        let mesh = cube(1.0);
        let mut img = RgbImage::new(ImageSize::new(100, 100));
        let pose = Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, -10.0));
        let o = PoseOverlay {
            mesh: &mesh,
            pose,
            color: GT_COLOR,
        };
        draw_pose(&mut img, &k, &o, &Style::default());
        assert_eq!(img, RgbImage::new(ImageSize::new(100, 100)));
    }

    #[test]
    fn silhouette_of_a_cube_is_its_front_face() {
        let k = Intrinsics::new(100.0, 100.0, 50.0, 50.0);
        let pose = Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 10.0));
        let m = silhouette_mask(&cube(1.0), &k, &pose, ImageSize::new(100, 100));
        // front face at z = 9 spans 50 ± 100/9 = [38.9, 61.1]: pixels 39..=61
        let inside = m.data().iter().filter(|v| **v != 0).count();
        assert_eq!(inside, 23 * 23);
        assert_eq!(m.get(39, 39), 255);
        assert_eq!(m.get(61, 61), 255);
        assert_eq!(m.get(38, 50), 0);
        assert_eq!(m.get(50, 62), 0);
        let o = mask_outline(&m, 2);
        assert_eq!(o.get(39, 50), 255);
        assert_eq!(o.get(40, 50), 255);
        assert_eq!(o.get(41, 50), 0);
        assert_eq!(o.get(50, 50), 0);
        assert_eq!(
            o.data().iter().filter(|v| **v != 0).count(),
            23 * 23 - 19 * 19
        );
    }

    #[test]
    fn best_estimates_one_per_instance() {
        let e = |obj: u32, score: f64| Estimate {
            scene_id: 1,
            im_id: 0,
            obj_id: obj,
            score,
            pose: Pose::identity(),
            time: -1.0,
        };
        let v = [e(1, 0.2), e(1, 0.9), e(2, 0.5), e(1, 0.5)];
        let refs: Vec<&Estimate> = v.iter().collect();
        let got = best_estimates(&[1, 3, 1], &refs);
        assert_eq!(got[0].map(|e| e.score), Some(0.9));
        assert!(got[1].is_none());
        assert_eq!(got[2].map(|e| e.score), Some(0.5));
    }

    #[test]
    fn side_by_side_and_depth_panel() {
        let a = RgbImage::filled(ImageSize::new(3, 2), 10);
        let b = RgbImage::filled(ImageSize::new(2, 1), 200);
        let s = side_by_side(&a, &b);
        assert_eq!(s.size(), ImageSize::new(5, 2));
        assert_eq!(s.pixel(2, 1), &[10, 10, 10]);
        assert_eq!(s.pixel(3, 0), &[200, 200, 200]);
        assert_eq!(s.pixel(4, 1), &[0, 0, 0]);
        let raw = crate::image::Image::<u16, 1>::from_vec(ImageSize::new(3, 1), vec![0, 500, 900])
            .unwrap();
        let d = depth_panel(&DepthMap::new(raw, 1.0));
        assert_eq!(d.pixel(0, 0), &[0, 0, 0]);
        assert_eq!(d.pixel(1, 0), &super::super::sheet::ramp(1.0));
        assert_eq!(d.pixel(2, 0), &super::super::sheet::ramp(0.0));
    }
}
