//! Frames → network inputs: the point draw, the 9-/10-D point features, pixel grids,
//! index pyramids, labels and offset targets, and batching into tensors.
//!
//! The network image is the frame box-downscaled by `1 / image_scale`; restored RGB and
//! attention come from the dehazing method run on that image, so that training and
//! inference see the same maps. Points are drawn among pixels with depth (in both
//! conditions when both are given, so that the AGP and the clean cloud share pixels) and
//! take their colour and attention from the network-resolution maps at their pixel.

use super::config::{PoseNetConfig, DECODER_STRIDES, ENCODER_STRIDES};
use super::net::{stride_size, NetInput};
use super::pyramid::{PixelGrid, Pyramid};
use crate::camera::Intrinsics;
use crate::geometry::Pose;
use crate::image::{DepthMap, FloatMap, ImageSize, RgbImage};
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::Rng;

/// ImageNet mean and standard deviation (RGB in [0, 1]).
const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
const STD: [f32; 3] = [0.229, 0.224, 0.225];

/// Fewer valid depth pixels than this: no cloud (FFB6D rejects such frames).
pub const MIN_VALID_PIXELS: usize = 400;

/// Objects a model knows: ids (class = index + 1; 0 is background), keypoints and
/// centres in metres (model frame).
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectSet {
    /// Object ids.
    pub ids: Vec<u32>,
    /// Keypoints of each object (m).
    pub keypoints: Vec<Vec<[f64; 3]>>,
    /// Bbox centre of each object (m).
    pub centres: Vec<[f64; 3]>,
    /// Diameter of each object (m), from `models_info.json` (twice the farthest keypoint
    /// from the centre where the dataset has none).
    pub diameters: Vec<f64>,
    /// Surface-fragment centres of each object (m, model frame): farthest-point samples
    /// of its mesh's vertices ([`ObjectSet::with_fragments`]); empty for a network
    /// without the fragment head.
    pub fragments: Vec<Vec<[f64; 3]>>,
    /// Each object's coloured surface (its mesh's vertices and their colours), loaded
    /// with the fragments where the mesh has colours: what [`ColouredSurface::agreement`]
    /// compares an image's colours with. Empty, or `None` for an object, otherwise.
    pub surfaces: Vec<Option<std::sync::Arc<ColouredSurface>>>,
}

/// A mesh's vertices (m, model frame) with their colours, smoothed over a twentieth of
/// the diameter (in [0, 1]), a KD-tree over them, and the half-turns about the model axes
/// that leave its shape alike (what only colour can tell apart).
pub struct ColouredSurface {
    vertices: Vec<[f32; 3]>,
    colours: Vec<[f32; 3]>,
    tree: kiddo::immutable::float::kdtree::ImmutableKdTree<f32, u32, 3, 32>,
    alike: Vec<nalgebra::Matrix3<f64>>,
}

impl std::fmt::Debug for ColouredSurface {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ColouredSurface")
            .field("vertices", &self.vertices.len())
            .field("alike", &self.alike.len())
            .finish()
    }
}

impl PartialEq for ColouredSurface {
    fn eq(&self, o: &Self) -> bool {
        self.vertices == o.vertices && self.colours == o.colours
    }
}

/// A half-turn about a model axis leaves a shape "alike" when its turned vertices lie
/// within this share of the diameter of the surface on average (the globe valve about
/// its stem: 0.004; the other built-in objects' turns: ≥ 0.05).
const ALIKE: f64 = 0.02;

type Tree3 = kiddo::immutable::float::kdtree::ImmutableKdTree<f32, u32, 3, 32>;

impl ColouredSurface {
    /// The surface of a mesh in mm with vertex colours, `diameter` in m; `None` without
    /// colours or vertices.
    pub fn of_mesh(mesh: &crate::geometry::Mesh, diameter: f64) -> Option<Self> {
        let cols = mesh.colors.as_ref()?;
        if mesh.vertices.is_empty() || cols.len() != mesh.vertices.len() {
            return None;
        }
        let vertices: Vec<[f32; 3]> = mesh
            .vertices
            .iter()
            .map(|p| [p.x, p.y, p.z].map(|v| (v / 1000.0) as f32))
            .collect();
        let tree = Tree3::new_from_slice(&vertices);
        let r2 = (0.05 * diameter).powi(2) as f32;
        let colours = vertices
            .iter()
            .map(|q| {
                let near = tree.within_unsorted::<kiddo::SquaredEuclidean>(q, r2);
                let mut m = [0.0f32; 3];
                for nb in &near {
                    let c = cols[nb.item as usize];
                    for k in 0..3 {
                        m[k] += f32::from(c[k]) / 255.0;
                    }
                }
                m.map(|x| x / near.len().max(1) as f32)
            })
            .collect();
        let alike = (0..3)
            .map(|k| {
                let mut d = nalgebra::Vector3::repeat(-1.0);
                d[k] = 1.0;
                nalgebra::Matrix3::from_diagonal(&d)
            })
            .filter(|h| {
                let mean: f64 = vertices
                    .iter()
                    .map(|v| {
                        let q = [0, 1, 2].map(|k| (h[(k, k)] as f32) * v[k]);
                        f64::from(tree.nearest_one::<kiddo::SquaredEuclidean>(&q).distance).sqrt()
                    })
                    .sum::<f64>()
                    / vertices.len() as f64;
                mean < ALIKE * diameter
            })
            .collect();
        Some(ColouredSurface {
            vertices,
            colours,
            tree,
            alike,
        })
    }

    /// The half-turns (model frame) that leave the shape alike.
    pub fn alike_turns(&self) -> &[nalgebra::Matrix3<f64>] {
        &self.alike
    }

    /// The nearest vertex's colour and distance (m) to the camera-frame point `p` (m) at
    /// pose (r, t).
    fn colour_at(
        &self,
        p: &nalgebra::Vector3<f64>,
        r: &nalgebra::Matrix3<f64>,
        t: &nalgebra::Vector3<f64>,
    ) -> ([f32; 3], f64) {
        let m = r.transpose() * (p - t);
        let q = [m.x as f32, m.y as f32, m.z as f32];
        let nn = self.tree.nearest_one::<kiddo::SquaredEuclidean>(&q);
        (
            self.colours[nn.item as usize],
            f64::from(nn.distance).sqrt(),
        )
    }

    /// Which of two poses `a` and `b` (R, t in m) explains observed colours better, judged
    /// where they disagree: of the points (m, camera frame) within `tol` (m) of the
    /// surface at both poses whose model colours differ by more than `threshold` (L1 over
    /// the channels, in [0, 1]), the correlation (pooled over centred channels) of the
    /// observed colours with `a`'s minus that with `b`'s; 0 with fewer than 8 such points.
    /// Invariant to a gain common to the channels and an offset per channel (lighting; a
    /// uniform medium's airlight and transmission).
    pub fn contrast(
        &self,
        pts: &[nalgebra::Vector3<f64>],
        observed: &[[f32; 3]],
        a: (&nalgebra::Matrix3<f64>, &nalgebra::Vector3<f64>),
        b: (&nalgebra::Matrix3<f64>, &nalgebra::Vector3<f64>),
        threshold: f64,
        tol: f64,
    ) -> f64 {
        let mut obs = Vec::new();
        let (mut ca, mut cb) = (Vec::new(), Vec::new());
        for (p, o) in pts.iter().zip(observed) {
            let (x, dx) = self.colour_at(p, a.0, a.1);
            if dx >= tol {
                continue;
            }
            let (y, dy) = self.colour_at(p, b.0, b.1);
            let l1: f64 = (0..3).map(|k| f64::from((x[k] - y[k]).abs())).sum();
            if dy < tol && l1 > threshold {
                obs.push(*o);
                ca.push(x);
                cb.push(y);
            }
        }
        if obs.len() < 8 {
            return 0.0;
        }
        correlation(&obs, &ca) - correlation(&obs, &cb)
    }
}

/// The correlation of two colour lists, each channel centred on its mean and the three
/// pooled (in [−1, 1]; 0 where either has no contrast).
fn correlation(observed: &[[f32; 3]], model: &[[f32; 3]]) -> f64 {
    let n = observed.len().min(model.len());
    if n == 0 {
        return 0.0;
    }
    let mean = |v: &[[f32; 3]]| {
        let mut m = [0.0f64; 3];
        for c in v {
            for k in 0..3 {
                m[k] += f64::from(c[k]);
            }
        }
        m.map(|x| x / v.len() as f64)
    };
    let (mo, mm) = (mean(&observed[..n]), mean(&model[..n]));
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (o, m) in observed[..n].iter().zip(&model[..n]) {
        for k in 0..3 {
            let (x, y) = (f64::from(o[k]) - mo[k], f64::from(m[k]) - mm[k]);
            sxy += x * y;
            sxx += x * x;
            syy += y * y;
        }
    }
    if sxx <= 1e-12 || syy <= 1e-12 {
        return 0.0;
    }
    sxy / (sxx * syy).sqrt()
}

impl ObjectSet {
    /// Reads `models/keypoints.json` for `ids` (each needs `n_kp` keypoints).
    pub fn load(ds: &crate::dataset::Dataset, ids: &[u32], n_kp: usize) -> crate::Result<Self> {
        let path = ds.keypoints_path();
        let all = crate::dataset::keypoints::read(ds)?;
        let mut keypoints: Vec<Vec<[f64; 3]>> = Vec::new();
        let mut centres = Vec::new();
        for id in ids {
            let k = all.get(id).ok_or_else(|| {
                crate::Error::invalid(&path, format!("\"{id}\""), "no keypoints for this object")
            })?;
            if k.keypoints.len() < n_kp {
                return Err(crate::Error::invalid(
                    &path,
                    format!("\"{id}\".keypoints"),
                    format!("expected {n_kp} keypoints, got {}", k.keypoints.len()),
                ));
            }
            keypoints.push(
                k.keypoints[..n_kp]
                    .iter()
                    .map(|p| p.map(|v| v / 1000.0))
                    .collect(),
            );
            centres.push(k.center.map(|v| v / 1000.0));
        }
        let info = ds.models_info_path();
        let info = if info.exists() {
            Some(crate::dataset::bop::read_models_info(&info)?)
        } else {
            None
        };
        let diameters = ids
            .iter()
            .zip(keypoints.iter().zip(&centres))
            .map(|(id, (kps, c))| {
                info.as_ref()
                    .and_then(|m| m.get(id))
                    .map(|m| m.diameter / 1000.0)
                    .unwrap_or_else(|| {
                        2.0 * kps
                            .iter()
                            .map(|p: &[f64; 3]| {
                                ((p[0] - c[0]).powi(2)
                                    + (p[1] - c[1]).powi(2)
                                    + (p[2] - c[2]).powi(2))
                                .sqrt()
                            })
                            .fold(0.0, f64::max)
                    })
            })
            .collect();
        Ok(ObjectSet {
            ids: ids.to_vec(),
            keypoints,
            centres,
            diameters,
            fragments: Vec::new(),
            surfaces: Vec::new(),
        })
    }

    /// The same set with `n` surface-fragment centres per object: farthest-point samples
    /// of `models/obj_XXXXXX.ply`'s vertices (deterministic, so training and inference
    /// on the same meshes get the same fragments). `n` = 0 leaves the set as it is; an
    /// object whose mesh the dataset lacks gets none.
    pub fn with_fragments(mut self, ds: &crate::dataset::Dataset, n: usize) -> crate::Result<Self> {
        if n == 0 {
            return Ok(self);
        }
        self.fragments = Vec::with_capacity(self.ids.len());
        self.surfaces = Vec::with_capacity(self.ids.len());
        for &id in &self.ids {
            let path = ds.mesh_path(id);
            if !path.exists() {
                // a dataset without this object's mesh: no fragments for it (its poses
                // fall back to the coordinate fit)
                self.fragments.push(Vec::new());
                self.surfaces.push(None);
                continue;
            }
            let mesh = crate::io::mesh::load_mesh(&path)?;
            let diameter = self.diameters[self.surfaces.len()];
            self.surfaces
                .push(ColouredSurface::of_mesh(&mesh, diameter).map(std::sync::Arc::new));
            let c: Vec<[f64; 3]> = mesh
                .farthest_point_keypoints(n)
                .iter()
                .map(|p| [p.x / 1000.0, p.y / 1000.0, p.z / 1000.0])
                .collect();
            if c.len() < n {
                return Err(crate::Error::invalid(
                    &path,
                    "element vertex",
                    format!(
                        "{} vertices: fewer than the network's {n} surface fragments",
                        mesh.vertices.len()
                    ),
                ));
            }
            self.fragments.push(c);
        }
        Ok(self)
    }

    /// The fragment of class `cls` (1-based) nearest to the model-frame position `m`
    /// (m); 0 when the set has no fragments.
    pub fn fragment_of(&self, cls: usize, m: [f64; 3]) -> usize {
        let Some(c) = self.fragments.get(cls - 1) else {
            return 0;
        };
        let d2 =
            |q: &[f64; 3]| (q[0] - m[0]).powi(2) + (q[1] - m[1]).powi(2) + (q[2] - m[2]).powi(2);
        c.iter()
            .enumerate()
            .fold((0, f64::INFINITY), |a, (i, q)| {
                let d = d2(q);
                if d < a.1 {
                    (i, d)
                } else {
                    a
                }
            })
            .0
    }

    /// The 3-D centre (m, camera frame) of class `cls` (1-based) at `pose` (t in mm).
    pub fn posed_centre(&self, cls: usize, pose: &Pose) -> nalgebra::Vector3<f64> {
        let c = self.centres[cls - 1];
        pose.r * nalgebra::Vector3::new(c[0], c[1], c[2]) + pose.t / 1000.0
    }

    /// Class of an object id (1-based), if the model knows it.
    pub fn class_of(&self, obj_id: u32) -> Option<usize> {
        self.ids.iter().position(|&o| o == obj_id).map(|i| i + 1)
    }
}

/// One condition of a frame at full resolution plus its network-resolution image.
#[derive(Debug, Clone)]
pub struct View {
    /// Depth (full resolution).
    pub depth: DepthMap,
    /// Network-resolution RGB (restored, raw aerosol or clean).
    pub image: RgbImage,
    /// Network-resolution attention (students).
    pub attention: Option<FloatMap>,
}

/// A frame ready to draw samples from.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Intrinsics (full resolution).
    pub k: Intrinsics,
    /// Class of every full-resolution pixel (0 background).
    pub labels: Vec<u8>,
    /// GT poses by class (m).
    pub poses: Vec<(usize, Pose)>,
}

/// Class map and GT poses by class of a frame.
pub type Labels = (Vec<u8>, Vec<(usize, Pose)>);

/// Reads the class map (from `mask_visib`) and the GT poses by class of a frame's
/// instances of `objects`.
pub fn read_labels(
    f: &crate::dataset::FrameRef,
    gt: &[crate::dataset::bop::GtEntry],
    objects: &ObjectSet,
    size: crate::image::ImageSize,
) -> crate::Result<Labels> {
    let mut labels = vec![0u8; size.area()];
    let mut poses = Vec::new();
    for (k, e) in gt.iter().enumerate() {
        let Some(cls) = objects.class_of(e.obj_id) else {
            continue;
        };
        let path = f.scene.mask_visib_path(f.im_id, k);
        let mask = crate::io::png::read_mask(&path)?;
        if mask.size() != size {
            return Err(crate::Error::invalid(
                &path,
                "size",
                format!("{} differs from the depth ({size})", mask.size()),
            ));
        }
        for (l, &m) in labels.iter_mut().zip(mask.data()) {
            if m > 0 {
                *l = cls as u8;
            }
        }
        poses.push((cls, e.pose()));
    }
    Ok((labels, poses))
}

/// A sample: what one frame gives the network.
#[derive(Debug, Clone)]
pub struct Sample {
    /// Network image, normalised, `[3, H, W]`.
    pub image: Vec<f32>,
    /// Image size.
    pub size: ImageSize,
    /// Point features `[N, in_dim]`.
    pub feats: Vec<f32>,
    /// Point positions (m).
    pub xyz: Vec<[f32; 3]>,
    /// Attention of every point (0 without).
    pub attention: Vec<f32>,
    /// Full-resolution pixel of every point.
    pub pixels: Vec<usize>,
    /// Network-resolution pixel of every point.
    pub choose: Vec<u32>,
    /// Index pyramid.
    pub pyramid: Pyramid,
    /// Class of every point.
    pub labels: Vec<u8>,
    /// What was subtracted from every position (m, camera frame): the crop's 3-D centre
    /// for a crop model, 0 for the whole frame.
    pub origin: [f32; 3],
    /// Dense heads (`pixel_heads`): every network pixel's position (relative to
    /// `origin`), whether it has depth, and its class (empty otherwise).
    pub pix_xyz: Vec<[f32; 3]>,
    /// See `pix_xyz`.
    pub pix_valid: Vec<bool>,
    /// See `pix_xyz`.
    pub pix_labels: Vec<u8>,
}

/// Targets of one sample.
#[derive(Debug, Clone)]
pub struct Targets {
    /// Offsets point → keypoint `[N, 3·n_kp]` (0 on background).
    pub kp: Vec<f32>,
    /// Offsets point → centre `[N, 3]`.
    pub ctr: Vec<f32>,
    /// Dense heads: offsets pixel → centre `[H·W, 3]` (0 off objects and without depth).
    pub pix_ctr: Vec<f32>,
    /// Model-frame position of every point `[N, 3]` (m; 0 on background).
    pub coord: Vec<f32>,
}

/// Box-downscales by `1 / scale` (an integer factor).
pub fn network_image(img: &RgbImage, scale: f64) -> RgbImage {
    let f = (1.0 / scale).round() as usize;
    if f <= 1 {
        img.clone()
    } else {
        crate::image::downscale(img, f)
    }
}

/// The network image size of a frame size.
pub fn network_size(size: ImageSize, scale: f64) -> ImageSize {
    let f = (1.0 / scale).round().max(1.0) as usize;
    ImageSize::new(size.width / f, size.height / f)
}

/// Colour jitter (per-channel gain, brightness, contrast) and an occasional 3×3 blur.
pub fn augment(img: &RgbImage, rng: &mut impl Rng) -> RgbImage {
    let gain: [f32; 3] = [0, 1, 2].map(|_| rng.random_range(0.85..1.15));
    let bright: f32 = rng.random_range(-20.0..20.0);
    let contrast: f32 = rng.random_range(0.8..1.2);
    let blur = rng.random_bool(0.3);
    let (w, h) = (img.width(), img.height());
    let mut out = img.clone();
    for v in 0..h {
        for u in 0..w {
            for (c, &g) in gain.iter().enumerate() {
                let x = if blur {
                    let mut s = 0.0;
                    let mut n = 0.0;
                    for dv in -1i64..=1 {
                        for du in -1i64..=1 {
                            let (uu, vv) = (u as i64 + du, v as i64 + dv);
                            if uu >= 0 && vv >= 0 && (uu as usize) < w && (vv as usize) < h {
                                s += f32::from(img.pixel(uu as usize, vv as usize)[c]);
                                n += 1.0;
                            }
                        }
                    }
                    s / n
                } else {
                    f32::from(img.pixel(u, v)[c])
                };
                let y = ((x * g - 128.0) * contrast + 128.0 + bright).clamp(0.0, 255.0);
                out.pixel_mut(u, v)[c] = y.round() as u8;
            }
        }
    }
    out
}

/// Positions of the pixels of a stride-`stride` feature map over a `net`-sized image:
/// each pixel takes the depth at the centre of its footprint in the full frame.
/// The full-resolution pixel (row-major index) at the centre of the footprint of each
/// pixel of a stride-`stride` feature map over a `net`-sized image of a `full` frame.
pub fn grid_pixels(full: ImageSize, net: ImageSize, stride: usize) -> Vec<usize> {
    let (gw, gh) = (
        stride_size(net.width, stride),
        stride_size(net.height, stride),
    );
    let fx = full.width as f64 / net.width as f64;
    let fy = full.height as f64 / net.height as f64;
    let mut out = Vec::with_capacity(gw * gh);
    for py in 0..gh {
        for px in 0..gw {
            let u = (((px as f64 + 0.5) * stride as f64) * fx - 0.5)
                .round()
                .clamp(0.0, (full.width - 1) as f64) as usize;
            let v = (((py as f64 + 0.5) * stride as f64) * fy - 0.5)
                .round()
                .clamp(0.0, (full.height - 1) as f64) as usize;
            out.push(v * full.width + u);
        }
    }
    out
}

/// Positions are relative to `origin` (pixels without depth sit at the camera).
pub fn pixel_grid(
    depth: &DepthMap,
    k: &Intrinsics,
    net: ImageSize,
    stride: usize,
    origin: [f32; 3],
) -> PixelGrid {
    let (gw, gh) = (
        stride_size(net.width, stride),
        stride_size(net.height, stride),
    );
    let full = depth.size();
    let xyz = grid_pixels(full, net, stride)
        .into_iter()
        .map(|i| {
            let (u, v) = (i % full.width, i / full.width);
            match depth.mm(u, v) {
                Some(z) if z > 0.0 => {
                    let p = k.back_project(u as f64, v as f64, z / 1000.0);
                    [
                        p.x as f32 - origin[0],
                        p.y as f32 - origin[1],
                        p.z as f32 - origin[2],
                    ]
                }
                _ => [-origin[0], -origin[1], -origin[2]],
            }
        })
        .collect();
    PixelGrid {
        width: gw,
        height: gh,
        xyz,
    }
}

/// The cloud of a network: [`choose_pixels`] of `cfg.points` pixels, or with
/// [`PoseNetConfig::fps_pool`] = k ≥ 1 the first `cfg.points` in farthest-point order of
/// k times as many (fewer when the crop has fewer: then wrap-padded).
pub fn choose_cloud(
    cfg: &PoseNetConfig,
    depth: &DepthMap,
    other: Option<&DepthMap>,
    rng: &mut impl Rng,
) -> Option<Vec<usize>> {
    let n = cfg.points;
    if cfg.fps_pool == 0 {
        return choose_pixels(depth, other, n, rng);
    }
    let mut pixels = choose_pixels(depth, other, n * cfg.fps_pool, rng)?;
    // a wrap-padded draw repeats pixels: keep each once (in the draw's order)
    let mut seen = std::collections::HashSet::new();
    pixels.retain(|p| seen.insert(*p));
    fps_order(&mut pixels, depth.size().width, n);
    let m = pixels.len().min(n);
    pixels.truncate(m);
    for i in m..n {
        pixels.push(pixels[i % m]);
    }
    Some(pixels)
}

/// Reorders pixel indices (row-major, `width` wide) by farthest-point sampling in the
/// image plane: the first stays first, each next one is the pixel farthest from all
/// before it (ties: the earliest), so that every prefix covers the set evenly. Repeated
/// pixels (a wrap-padded draw) go last. Only the first `take` places are chosen (the
/// rest keep no particular order): O(take · n); 1 M distance updates for 512 of 2,048.
pub fn fps_order(pixels: &mut [usize], width: usize, take: usize) {
    let n = pixels.len();
    if n < 3 {
        return;
    }
    let uv: Vec<(f32, f32)> = pixels
        .iter()
        .map(|&i| ((i % width) as f32, (i / width) as f32))
        .collect();
    let take = take.min(n);
    let mut order = Vec::with_capacity(n);
    let mut dist = vec![f32::INFINITY; n];
    let mut taken = vec![false; n];
    let mut cur = 0;
    for _ in 0..take {
        order.push(cur);
        taken[cur] = true;
        let (cu, cv) = uv[cur];
        let mut best = usize::MAX;
        let mut best_d = -1.0f32;
        for j in 0..n {
            if taken[j] {
                continue;
            }
            let (du, dv) = (uv[j].0 - cu, uv[j].1 - cv);
            let d = dist[j].min(du * du + dv * dv);
            dist[j] = d;
            if d > best_d {
                best_d = d;
                best = j;
            }
        }
        if best == usize::MAX {
            break;
        }
        cur = best;
    }
    order.extend((0..n).filter(|&j| !taken[j]));
    let reordered: Vec<usize> = order.iter().map(|&j| pixels[j]).collect();
    pixels.copy_from_slice(&reordered);
}

/// Draws `n` pixels among those with depth in `depth` (and in `other` when given):
/// a seeded choice without replacement in shuffled order, wrap-padded when fewer are
/// valid. `None` when fewer than [`MIN_VALID_PIXELS`] are.
pub fn choose_pixels(
    depth: &DepthMap,
    other: Option<&DepthMap>,
    n: usize,
    rng: &mut impl Rng,
) -> Option<Vec<usize>> {
    let valid: Vec<usize> = (0..depth.size().area())
        .filter(|&i| depth.raw.data()[i] > 0 && other.is_none_or(|o| o.raw.data()[i] > 0))
        .collect();
    if valid.len() < MIN_VALID_PIXELS.min(n) {
        return None;
    }
    let mut chosen: Vec<usize> = if valid.len() <= n {
        let mut all = valid.clone();
        rand::seq::SliceRandom::shuffle(all.as_mut_slice(), rng);
        all
    } else {
        rand::seq::index::sample(rng, valid.len(), n)
            .into_iter()
            .map(|j| valid[j])
            .collect()
    };
    let m = chosen.len();
    for i in m..n {
        chosen.push(chosen[i % m]);
    }
    Some(chosen)
}

/// Builds a sample of `view` on the given pixels. `labels` is the full-resolution class
/// map (empty at inference: all background); positions are taken relative to `origin`.
pub fn build_sample(
    cfg: &PoseNetConfig,
    view: &View,
    k: &Intrinsics,
    pixels: &[usize],
    labels: &[u8],
    with_attention: bool,
    origin: [f32; 3],
) -> Sample {
    let full = view.depth.size();
    let net = view.image.size();
    let normals = crate::agp::normals_at(&view.depth, k, pixels);
    let in_dim = if with_attention { 10 } else { 9 };
    let mut feats = Vec::with_capacity(pixels.len() * in_dim);
    let mut xyz = Vec::with_capacity(pixels.len());
    let mut attention = Vec::with_capacity(pixels.len());
    let mut choose = Vec::with_capacity(pixels.len());
    let mut point_labels = Vec::with_capacity(pixels.len());
    for (&i, nrm) in pixels.iter().zip(&normals) {
        let (u, v) = (i % full.width, i / full.width);
        let z = view.depth.mm(u, v).unwrap_or(0.0) / 1000.0;
        let p = k.back_project(u as f64, v as f64, z);
        let pu = (u * net.width / full.width).min(net.width - 1);
        let pv = (v * net.height / full.height).min(net.height - 1);
        let c = view.image.pixel(pu, pv);
        let a = view.attention.as_ref().map_or(0.0, |m| m.get(pu, pv));
        let q = [
            p.x as f32 - origin[0],
            p.y as f32 - origin[1],
            p.z as f32 - origin[2],
        ];
        feats.extend_from_slice(&q);
        feats.extend(c.iter().map(|&x| f32::from(x) / 255.0));
        feats.extend_from_slice(nrm);
        if with_attention {
            feats.push(a);
        }
        xyz.push(q);
        attention.push(a);
        choose.push((pv * net.width + pu) as u32);
        point_labels.push(labels.get(i).copied().unwrap_or(0));
    }
    let strides: &[usize] = if cfg.dense { &[1] } else { &[1, 2, 4, 8] };
    let grids: Vec<PixelGrid> = strides
        .iter()
        .map(|&s| pixel_grid(&view.depth, k, net, s, origin))
        .collect();
    let (pix_xyz, pix_valid, pix_labels) = if cfg.pixel_heads {
        let idx = grid_pixels(full, net, 1);
        (
            grids[0].xyz.clone(),
            idx.iter().map(|&i| view.depth.raw.data()[i] > 0).collect(),
            idx.iter()
                .map(|&i| labels.get(i).copied().unwrap_or(0))
                .collect(),
        )
    } else {
        (Vec::new(), Vec::new(), Vec::new())
    };
    let pyramid = if cfg.dense {
        Pyramid::empty(cfg.level_sizes(), cfg.knn)
    } else {
        let g = |s: usize| &grids[s.trailing_zeros() as usize];
        Pyramid::build(
            &xyz,
            cfg.level_sizes(),
            cfg.knn,
            ENCODER_STRIDES.map(g),
            DECODER_STRIDES.map(g),
        )
    };
    let a = net.area();
    let channels = if !cfg.dense {
        3
    } else if with_attention {
        8
    } else {
        7
    };
    let mut image = vec![0f32; channels * a];
    for (j, px) in view.image.data().chunks_exact(3).enumerate() {
        for c in 0..3 {
            image[c * a + j] = (f32::from(px[c]) / 255.0 - MEAN[c]) / STD[c];
        }
    }
    if cfg.dense {
        // the organised AGP: position (× 10, so that a crop spans about ±1), depth valid,
        // attention
        let idx = grid_pixels(full, net, 1);
        for (j, &i) in idx.iter().enumerate() {
            if view.depth.raw.data()[i] == 0 {
                continue;
            }
            for c in 0..3 {
                image[(3 + c) * a + j] = 10.0 * grids[0].xyz[j][c];
            }
            image[6 * a + j] = 1.0;
        }
        if with_attention {
            if let Some(m) = &view.attention {
                let (mw, mh) = (m.width(), m.height());
                for py in 0..net.height {
                    for px in 0..net.width {
                        image[7 * a + py * net.width + px] =
                            m.get(px * mw / net.width, py * mh / net.height);
                    }
                }
            }
        }
    }
    Sample {
        image,
        size: net,
        feats,
        xyz,
        attention,
        pixels: pixels.to_vec(),
        choose,
        pyramid,
        labels: point_labels,
        origin,
        pix_xyz,
        pix_valid,
        pix_labels,
    }
}

/// Marks the points of `sample` drawn on filled depth (`filled`, by pixel: a crop's
/// [`super::crop::Crop::filled`]) as unreliable: attention 1, in the AGP's tenth
/// channel too when the sample has it (`with_attention`).
pub fn mark_filled(sample: &mut Sample, filled: &[bool], with_attention: bool) {
    if filled.is_empty() {
        return;
    }
    let dim = sample.feats.len() / sample.xyz.len().max(1);
    for (i, &p) in sample.pixels.iter().enumerate() {
        if filled.get(p).copied().unwrap_or(false) {
            sample.attention[i] = 1.0;
            if with_attention {
                sample.feats[i * dim + dim - 1] = 1.0;
            }
        }
    }
}

/// Offset targets of a sample for the frame's GT poses.
pub fn targets(sample: &Sample, frame: &Frame, objects: &ObjectSet) -> Targets {
    let n_kp = objects.keypoints.first().map_or(0, |k| k.len());
    let n = sample.xyz.len();
    let mut kp = vec![0f32; n * 3 * n_kp];
    let mut ctr = vec![0f32; n * 3];
    let mut coord = vec![0f32; n * 3];
    let posed: Vec<(usize, Vec<[f64; 3]>, [f64; 3])> = frame
        .poses
        .iter()
        .map(|(cls, pose)| {
            let o = sample.origin.map(f64::from);
            let tr = |p: &[f64; 3]| {
                let q = pose.r * nalgebra::Vector3::new(p[0], p[1], p[2]) + pose.t / 1000.0;
                [q.x - o[0], q.y - o[1], q.z - o[2]]
            };
            (
                *cls,
                objects.keypoints[cls - 1].iter().map(tr).collect(),
                tr(&objects.centres[cls - 1]),
            )
        })
        .collect();
    for i in 0..n {
        let l = sample.labels[i] as usize;
        if l == 0 {
            continue;
        }
        let Some((_, kps, c)) = posed.iter().find(|(cls, _, _)| *cls == l) else {
            continue;
        };
        let p = sample.xyz[i];
        for (j, q) in kps.iter().enumerate() {
            for d in 0..3 {
                kp[i * 3 * n_kp + 3 * j + d] = (q[d] - f64::from(p[d])) as f32;
            }
        }
        for d in 0..3 {
            ctr[i * 3 + d] = (c[d] - f64::from(p[d])) as f32;
        }
        if let Some((_, pose)) = frame.poses.iter().find(|(cls, _)| *cls == l) {
            let o = sample.origin;
            let cam = nalgebra::Vector3::new(
                f64::from(p[0] + o[0]),
                f64::from(p[1] + o[1]),
                f64::from(p[2] + o[2]),
            );
            let m = pose.r.transpose() * (cam - pose.t / 1000.0);
            for d in 0..3 {
                coord[i * 3 + d] = m[d] as f32;
            }
        }
    }
    let mut pix_ctr = vec![0f32; sample.pix_xyz.len() * 3];
    for (i, (&l, p)) in sample.pix_labels.iter().zip(&sample.pix_xyz).enumerate() {
        if l == 0 || !sample.pix_valid[i] {
            continue;
        }
        if let Some((_, _, c)) = posed.iter().find(|(cls, _, _)| *cls == l as usize) {
            for d in 0..3 {
                pix_ctr[i * 3 + d] = (c[d] - f64::from(p[d])) as f32;
            }
        }
    }
    Targets {
        kp,
        ctr,
        pix_ctr,
        coord,
    }
}

fn relpos(xyz: &[[f32; 3]], neigh: &[u32], n: usize, k: usize, out: &mut Vec<f32>) {
    for i in 0..n {
        let c = xyz[i];
        for &j in &neigh[i * k..(i + 1) * k] {
            let q = xyz[j as usize];
            let r = [c[0] - q[0], c[1] - q[1], c[2] - q[2]];
            let d = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
            out.extend_from_slice(&[d, r[0], r[1], r[2], c[0], c[1], c[2], q[0], q[1], q[2]]);
        }
    }
}

fn ints(v: Vec<i64>, dev: &Device) -> Tensor<1, Int> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), dev)
}

/// Stacks samples (same config and image size) into a batch on `dev`.
pub fn batch(samples: &[&Sample], dev: &Device) -> NetInput {
    let b = samples.len();
    let s0 = samples[0];
    let sizes = s0.pyramid.sizes;
    let k = s0.pyramid.k;
    let size = s0.size;
    let in_dim = s0.feats.len() / s0.xyz.len();
    let mut image = Vec::with_capacity(b * s0.image.len());
    let mut feats = Vec::with_capacity(b * s0.feats.len());
    for s in samples {
        image.extend_from_slice(&s.image);
        feats.extend_from_slice(&s.feats);
    }
    let offset = |get: &dyn Fn(&Sample) -> &[u32], stride: usize| -> Tensor<1, Int> {
        let mut v = Vec::new();
        for (bi, s) in samples.iter().enumerate() {
            v.extend(get(s).iter().map(|&x| i64::from(x) + (bi * stride) as i64));
        }
        ints(v, dev)
    };
    let grid_len =
        |stride: usize| stride_size(size.width, stride) * stride_size(size.height, stride);
    let channels = s0.image.len() / size.area();
    let choose = offset(&|s| &s.choose, size.area());
    if s0.pyramid.is_empty() {
        // the dense network: each level's points (prefixes of the cloud) at their pixel of
        // the stride-4 and stride-8 maps, for the distillation features
        let level_px = (0..4)
            .map(|l| {
                let st = ENCODER_STRIDES[l];
                let (w, h) = (stride_size(size.width, st), stride_size(size.height, st));
                let mut v = Vec::with_capacity(b * sizes[l + 1]);
                for (bi, s) in samples.iter().enumerate() {
                    v.extend(s.choose[..sizes[l + 1]].iter().map(|&c| {
                        let (u, r) = (c as usize % size.width, c as usize / size.width);
                        (bi * w * h + (r / st).min(h - 1) * w + (u / st).min(w - 1)) as i64
                    }));
                }
                ints(v, dev)
            })
            .collect();
        return NetInput {
            rgb: Tensor::from_data(
                TensorData::new(image, [b, channels, size.height, size.width]),
                dev,
            ),
            feats: Tensor::from_data(TensorData::new(feats, [b * sizes[0], in_dim]), dev),
            relpos: Vec::new(),
            neigh: Vec::new(),
            sub: Vec::new(),
            interp: Vec::new(),
            enc_r2p: level_px,
            enc_p2r: Vec::new(),
            dec_r2p: Vec::new(),
            dec_p2r: Vec::new(),
            choose,
            batch: b,
        };
    }
    let mut relpos_t = Vec::new();
    let mut neigh = Vec::new();
    let mut sub = Vec::new();
    let mut interp = Vec::new();
    for l in 0..4 {
        let mut rp = Vec::with_capacity(b * sizes[l] * k * 10);
        for s in samples {
            relpos(&s.xyz, &s.pyramid.neigh[l], sizes[l], k, &mut rp);
        }
        relpos_t.push(Tensor::from_data(
            TensorData::new(rp, [b * sizes[l] * k, 10]),
            dev,
        ));
        neigh.push(offset(&|s| &s.pyramid.neigh[l], sizes[l]));
        sub.push(offset(&|s| s.pyramid.sub(l), sizes[l]));
        interp.push(offset(&|s| &s.pyramid.interp[l], sizes[l + 1]));
    }
    let mut enc_r2p = Vec::new();
    let mut enc_p2r = Vec::new();
    let mut dec_r2p = Vec::new();
    let mut dec_p2r = Vec::new();
    for i in 0..4 {
        enc_r2p.push(offset(
            &|s| &s.pyramid.enc_r2p[i],
            grid_len(ENCODER_STRIDES[i]),
        ));
        enc_p2r.push(offset(&|s| &s.pyramid.enc_p2r[i], sizes[i + 1]));
        dec_r2p.push(offset(
            &|s| &s.pyramid.dec_r2p[i],
            grid_len(DECODER_STRIDES[i]),
        ));
        dec_p2r.push(offset(&|s| &s.pyramid.dec_p2r[i], sizes[3 - i]));
    }
    NetInput {
        rgb: Tensor::from_data(
            TensorData::new(image, [b, channels, size.height, size.width]),
            dev,
        ),
        feats: Tensor::from_data(TensorData::new(feats, [b * sizes[0], in_dim]), dev),
        relpos: relpos_t,
        neigh,
        sub,
        interp,
        enc_r2p,
        enc_p2r,
        dec_r2p,
        dec_p2r,
        choose,
        batch: b,
    }
}

/// A seeded RNG for (seed, epoch, frame).
pub fn rng_for(seed: u64, epoch: u64, frame: u64) -> rand_chacha::ChaCha8Rng {
    crate::seed::rng(seed, &[epoch, frame])
}
