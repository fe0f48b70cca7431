//! `ra6d synth`: a paired clean/aerosol RGB-D benchmark with exact ground truth, to the
//! shape of the RA6D paper's (non-public) data: four objects on a turntable, D435-like
//! 640×480 RGB-D, plain train scenes and cluttered test scenes, each frame captured in
//! clear air and in steam (DESIGN.md §6).
//!
//! Layout written: `models/` (meshes, `models_info.json`, `keypoints.json`),
//! `aerosol_params.json`, and per split one scene per object (scene id = object id) with
//! `clean/` and `aerosol/` halves, `mask_visib/`, and the BOP JSON files. Every frame is
//! seeded from the global seed and its ids only, so the bytes do not depend on thread
//! count or on a run having been killed and resumed; a frame whose files and record
//! (`<scene>/.ra6d/<im>.json`) exist is kept.

pub mod aerosol;
pub mod appearance;
pub mod meshes;
pub mod noise;
pub mod render;
pub mod scene;

use crate::dataset::bop::{
    self, CameraEntry, ContinuousSymmetry, Extra, GtEntry, GtInfoEntry, ModelInfo,
};
use crate::error::{Error, Result};
use crate::image::{DepthMap, GrayImage, Image, ImageSize, RgbImage};
use crate::io::{exr, mesh as mesh_io, png};
use crate::progress::Progress;
use aerosol::AerosolParams;
use meshes::MaterialKind;
use nalgebra::Vector3;
use rayon::prelude::*;
use scene::{Asset, Frame, Source, SplitKind};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A user-supplied object (`--mesh PATH --name NAME`).
#[derive(Debug, Clone, PartialEq)]
pub struct UserMesh {
    /// OBJ or PLY file.
    pub path: PathBuf,
    /// Object name.
    pub name: String,
    /// Scored with ADD-S.
    pub symmetric: bool,
    /// Factor to millimetres (1000 for a mesh in metres).
    pub scale: f64,
}

/// What to generate.
#[derive(Debug, Clone)]
pub struct SynthConfig {
    /// Output dataset folder.
    pub out: PathBuf,
    /// Built-in objects by name (`cat`, `glue`, `ballvalve`, `globevalve`).
    pub objects: Vec<String>,
    /// User meshes.
    pub user_meshes: Vec<UserMesh>,
    /// Frames per object per split.
    pub frames: u32,
    /// Splits: `train` (plain) and/or `test` (cluttered).
    pub splits: Vec<String>,
    /// Global seed.
    pub seed: u64,
    /// Image size.
    pub size: ImageSize,
    /// Aerosol parameters.
    pub params: AerosolParams,
    /// Appearance variety (lighting, colour, albedo, camera response).
    pub appearance: appearance::AppearanceRanges,
    /// Also write `aerosol/optical_depth/*.exr`.
    pub write_optical_depth: bool,
    /// How `train*` splits look: plain (the paper's protocol) or cluttered like the test
    /// splits (their seeds stay disjoint: the split name enters every frame's seed).
    pub train_scenes: TrainScenes,
    /// The part of the frames to render (the scene JSON files cover every frame whose
    /// record exists, so a last unsharded run completes them once all shards are done).
    pub shard: crate::batch::Shard,
}

/// What a run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SynthReport {
    /// Frames rendered now.
    pub rendered: usize,
    /// Frames kept from an earlier run.
    pub kept: usize,
}

/// Per-frame record, written last: the frame is complete when it exists.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
struct FrameRecord {
    camera: CameraEntry,
    gt: Vec<GtEntry>,
    gt_info: Vec<GtInfoEntry>,
    level: f64,
}

/// How the `train*` splits look.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrainScenes {
    /// Plain backgrounds, no distractors (the paper's turntable captures).
    #[default]
    Plain,
    /// Cluttered like the test splits.
    Cluttered,
}

/// The scene protocol of a dataset, `<dataset>/scene_protocol.json`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SceneProtocol {
    /// How `train*` splits look; every other split is cluttered.
    pub train_scenes: TrainScenes,
}

fn split_kind(name: &str, train: TrainScenes) -> SplitKind {
    if name.starts_with("train") && train == TrainScenes::Plain {
        SplitKind::Train
    } else {
        SplitKind::Test
    }
}

/// A built-in object as an asset (`cat`, `glue`, `ballvalve`, `globevalve`).
pub fn builtin_asset(name: &str) -> Option<Asset> {
    meshes::by_name(name).map(|o| Asset {
        obj_id: o.obj_id,
        name: o.name.to_string(),
        mesh: o.mesh,
        materials: o.materials,
        default_material: MaterialKind::Plastic,
        symmetric: o.symmetric_180_z,
    })
}

/// Builds the assets: built-ins in the order given, then user meshes (ids after the
/// largest built-in id in use).
pub fn assets(cfg: &SynthConfig) -> Result<Vec<Asset>> {
    let mut out = Vec::new();
    for name in &cfg.objects {
        let a = builtin_asset(name).ok_or_else(|| {
            Error::setting(
                "objects",
                format!(
                    "unknown built-in object \"{name}\" (built-ins: {}; or a mesh of your own with its name)",
                    meshes::NAMES.join(", ")
                ),
            )
        })?;
        if out.iter().any(|b: &Asset| b.obj_id == a.obj_id) {
            return Err(Error::setting(
                "objects",
                format!("\"{name}\" is listed twice"),
            ));
        }
        out.push(a);
    }
    let first_id = out.iter().map(|a| a.obj_id).max().unwrap_or(0).max(17) + 1;
    for (next, u) in (first_id..).zip(&cfg.user_meshes) {
        if out.iter().any(|a| a.name == u.name) {
            return Err(Error::setting(
                "name",
                format!("object name \"{}\" is used twice", u.name),
            ));
        }
        let mut mesh = mesh_io::load_mesh(&u.path)?;
        if mesh.vertices.is_empty() || mesh.faces.is_empty() {
            return Err(Error::invalid(
                &u.path,
                "faces",
                "a --mesh needs vertices and triangles",
            ));
        }
        mesh.scale(u.scale);
        if mesh.colors.is_none() {
            mesh.colors = Some(vec![[170, 170, 175]; mesh.vertices.len()]);
        }
        out.push(Asset {
            obj_id: next,
            name: u.name.clone(),
            mesh,
            materials: Vec::new(),
            default_material: MaterialKind::Plastic,
            symmetric: u.symmetric,
        });
    }
    if out.is_empty() {
        return Err(Error::setting(
            "objects",
            "no objects to render: give built-in objects or a mesh",
        ));
    }
    Ok(out)
}

fn model_info(a: &Asset) -> ModelInfo {
    let bb = a.mesh.aabb();
    let (min, size) = bb.map_or(([0.0; 3], [0.0; 3]), |b| {
        (
            [b.min.x, b.min.y, b.min.z],
            [b.size().x, b.size().y, b.size().z],
        )
    });
    let (disc, cont) = if !a.symmetric {
        (Vec::new(), Vec::new())
    } else if meshes::by_name(&a.name).is_some() {
        // built-in symmetric objects are symmetric under a half turn about z
        (
            vec![vec![
                -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
            ]],
            Vec::new(),
        )
    } else {
        (
            Vec::new(),
            vec![ContinuousSymmetry {
                axis: [0.0, 0.0, 1.0],
                offset: [0.0, 0.0, 0.0],
            }],
        )
    };
    ModelInfo {
        diameter: a.mesh.diameter(),
        min_x: min[0],
        min_y: min[1],
        min_z: min[2],
        size_x: size[0],
        size_y: size[1],
        size_z: size[2],
        symmetries_discrete: disc,
        symmetries_continuous: cont,
        name: Some(a.name.clone()),
        extra: Extra::new(),
    }
}

pub use crate::dataset::keypoints::Keypoints;

fn write_models(out: &Path, assets: &[Asset]) -> Result<()> {
    let mut info = BTreeMap::new();
    let mut kps = BTreeMap::new();
    for a in assets {
        mesh_io::write_mesh_ply(
            &out.join("models").join(format!("obj_{:06}.ply", a.obj_id)),
            &a.mesh,
            vec![format!("ra6d synth object {}", a.name), "units mm".into()],
        )?;
        info.insert(a.obj_id, model_info(a));
        kps.insert(
            a.obj_id,
            Keypoints::of_mesh(&a.mesh, crate::dataset::keypoints::DEFAULT_COUNT),
        );
    }
    bop::write_id_map(&out.join("models").join("models_info.json"), &info)?;
    bop::write_id_map(&out.join("models").join("keypoints.json"), &kps)
}

/// The files of one frame.
struct FramePaths {
    rgb: [PathBuf; 2],
    depth: [PathBuf; 2],
    mask: PathBuf,
    tau: PathBuf,
    record: PathBuf,
}

impl FramePaths {
    /// The visible mask of the frame's `k`-th GT instance (0: the target).
    fn other_mask(&self, k: usize) -> PathBuf {
        let name = self
            .mask
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default()
            .replace("_000000.png", &format!("_{k:06}.png"));
        self.mask.with_file_name(name)
    }
}

fn frame_paths(scene: &Path, im: u32) -> FramePaths {
    let f = format!("{im:06}");
    FramePaths {
        rgb: ["clean", "aerosol"].map(|c| scene.join(c).join("rgb").join(format!("{f}.png"))),
        depth: ["clean", "aerosol"].map(|c| scene.join(c).join("depth").join(format!("{f}.png"))),
        mask: scene.join("mask_visib").join(format!("{f}_000000.png")),
        tau: scene
            .join("aerosol")
            .join("optical_depth")
            .join(format!("{f}.exr")),
        record: scene.join(".ra6d").join(format!("{f}.json")),
    }
}

fn frame_complete(p: &FramePaths, with_tau: bool) -> bool {
    p.record.exists()
        && p.rgb.iter().chain(p.depth.iter()).all(|x| x.exists())
        && p.mask.exists()
        && (!with_tau || p.tau.exists())
}

/// The seed of one frame: the global seed and the frame's ids only.
pub fn frame_seed(seed: u64, split: &str, obj_id: u32, im: u32) -> u64 {
    let split_code = split
        .bytes()
        .fold(0u64, |h, b| h.wrapping_mul(131).wrapping_add(u64::from(b)));
    noise::hash(seed, &[split_code, u64::from(obj_id), u64::from(im)])
}

/// Static scene planes (built once).
pub struct Planes {
    table: crate::geometry::Mesh,
    wall: crate::geometry::Mesh,
}

impl Planes {
    /// Table (5 m × 5 m in 50 mm cells) and wall (5 m × 2.5 m in 100 mm cells).
    pub fn new() -> Self {
        Planes {
            table: scene::plane_mesh(-2500.0, 2500.0, -2500.0, 2500.0, 100, 100),
            wall: scene::plane_mesh(-2500.0, 2500.0, 0.0, 2500.0, 50, 25),
        }
    }
}

impl Default for Planes {
    fn default() -> Self {
        Self::new()
    }
}

/// The rendered images of one frame, in memory.
pub struct RenderedFrame {
    /// The composed scene.
    pub frame: Frame,
    /// Clean RGB.
    pub clean_rgb: RgbImage,
    /// Aerosol RGB.
    pub aerosol_rgb: RgbImage,
    /// Clean depth (mm).
    pub clean_depth: Image<u16, 1>,
    /// Aerosol depth (mm).
    pub aerosol_depth: Image<u16, 1>,
    /// Visible mask of the target.
    pub mask_visib: GrayImage,
    /// Full (unoccluded) silhouette of the target.
    pub mask_full: GrayImage,
    /// The other target objects placed as distractors whose silhouette reaches the
    /// image, in placing order: annotated like the target (BOP annotates every instance
    /// of a dataset object).
    pub others: Vec<OtherInstance>,
    /// Optical depth per pixel.
    pub tau: Vec<f32>,
    /// True camera z per pixel (mm, 0 = nothing).
    pub true_depth: Vec<f32>,
    /// Aerosol level of the frame (after the global multiplier).
    pub level: f64,
}

/// Another target object in a frame, annotated like the scene's target.
pub struct OtherInstance {
    /// Object id.
    pub obj_id: u32,
    /// Model → camera.
    pub pose: crate::geometry::Pose,
    /// Visible mask.
    pub mask_visib: GrayImage,
    /// Full (unoccluded) silhouette.
    pub mask_full: GrayImage,
}

/// Renders one frame (clean and aerosol) in memory.
#[allow(clippy::too_many_arguments)]
pub fn render_frame(
    target: &Asset,
    others: &[&Asset],
    planes: &Planes,
    kind: SplitKind,
    size: ImageSize,
    params: &AerosolParams,
    looks: &appearance::AppearanceRanges,
    seed: u64,
) -> RenderedFrame {
    let frame = scene::compose(kind, target, others, size, seed);
    let look = looks.draw(seed);
    let k = frame.k;
    let mesh_of = |s: Source| -> (&crate::geometry::Mesh, &[MaterialKind]) {
        match s {
            Source::Target => (&target.mesh, &target.materials),
            Source::Other(i) => (&others[i].mesh, &others[i].materials),
            Source::Prim(i) => (&frame.primitives[i], &[]),
            Source::Table => (&planes.table, &[]),
            Source::Wall => (&planes.wall, &[]),
        }
    };
    let instances: Vec<render::Instance<'_>> = frame
        .placed
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let (mesh, mats) = mesh_of(p.source);
            render::Instance {
                mesh,
                materials: mats,
                default_material: p.material,
                pose: frame.world_to_cam.compose(&p.pose),
                id: i as u16 + 1,
            }
        })
        .collect();
    let g = render::rasterize(&instances, &k, size);
    let full = render::rasterize(&instances[..1], &k, size);
    let albedo: Vec<[f32; 3]> = (0..size.area())
        .into_par_iter()
        .map(|i| match g.instance[i] {
            0 => [0.0; 3],
            id => {
                let placed = &frame.placed[id as usize - 1];
                let a = scene::texture_albedo(&placed.texture, g.model_point[i], g.color[i]);
                if look.is_fixed() {
                    a
                } else {
                    look.albedo(
                        a,
                        match placed.source {
                            Source::Table => appearance::Surface::Table,
                            Source::Wall => appearance::Surface::Wall,
                            _ => appearance::Surface::Object,
                        },
                    )
                }
            }
        })
        .collect();
    let light = render::Light {
        position: frame.light,
        intensity: look.light_intensity,
        ambient: look.ambient,
        ..render::Light::default()
    };
    let mut clean = render::shade(&g, &albedo, &k, &light, [0.5; 3]);
    // the light's colour cast and the exposure (identities for the fixed look)
    let mut params = params.clone();
    if !look.is_fixed() {
        let lum = |px: &[f32; 3]| {
            0.299 * f64::from(px[0]) + 0.587 * f64::from(px[1]) + 0.114 * f64::from(px[2])
        };
        let mean = clean
            .iter()
            .map(|px| {
                lum(px) * (0.299 * look.cast[0] + 0.587 * look.cast[1] + 0.114 * look.cast[2])
            })
            .sum::<f64>()
            / clean.len().max(1) as f64;
        let e = look.exposure(mean);
        for px in &mut clean {
            *px = [0, 1, 2].map(|c| (f64::from(px[c]) * look.cast[c] * e) as f32);
        }
        // the steam is lit by the same light and seen through the same exposure
        let scale = look.illumination() * e;
        params.airlight = [0, 1, 2].map(|c| (params.airlight[c] * look.cast[c] * scale).min(1.0));
        params.rgb_noise *= look.gain;
    }
    let params = &params;
    // aerosol field in the world frame (metres)
    let level = params.density
        * (params.level_min.ln() + frame.level * (params.level_max.ln() - params.level_min.ln()))
            .exp();
    let cam_centre_mm = frame.world_to_cam.r.transpose() * (-frame.world_to_cam.t);
    let cam_centre = cam_centre_mm / 1000.0;
    let focus = Vector3::new(0.0, 0.0, 0.1);
    let region = aerosol::Region {
        min: [-1.6, -1.4, 0.0],
        max: [1.6, 1.4, 1.5],
    };
    let field = aerosol::DensityField::new(
        params,
        level,
        noise::hash(seed, &[11]),
        region,
        focus,
        cam_centre,
    );
    let optical = aerosol::optical_depth(
        &field,
        params,
        &k,
        size,
        &g.depth,
        &frame.world_to_cam.r.transpose(),
        &cam_centre,
    );
    let hazy = aerosol::hazy_rgb(&clean, &optical.tau, size, params, noise::hash(seed, &[12]));
    let respond = |img: Vec<[f32; 3]>| -> Vec<[f32; 3]> {
        if look.is_fixed() {
            img
        } else {
            img.into_par_iter()
                .map(|px| px.map(|c| look.respond(c)))
                .collect()
        }
    };
    let (clean, hazy) = (respond(clean), respond(hazy));
    let to_rgb = |img: &[[f32; 3]], s: u64| {
        RgbImage::from_vec(size, aerosol::quantize_rgb(img, params.rgb_noise, s))
            .unwrap_or_else(|_| RgbImage::new(size))
    };
    let clean_rgb = to_rgb(&clean, noise::hash(seed, &[13]));
    let aerosol_rgb = to_rgb(&hazy, noise::hash(seed, &[14]));
    let shadow = aerosol::projector_shadows(&g.depth, &k, size, params.baseline_mm);
    let sensor = |opt: Option<&aerosol::OpticalDepth>, s: u64| {
        let input = aerosol::SensorInput {
            depth: &g.depth,
            material: &g.material,
            shadow: &shadow,
            optical: opt,
        };
        Image::from_vec(size, aerosol::sensor_depth(&input, &k, size, params, s))
            .unwrap_or_else(|_| Image::new(size))
    };
    let clean_depth = sensor(None, noise::hash(seed, &[15]));
    let aerosol_depth = sensor(Some(&optical), noise::hash(seed, &[16]));
    let mask = |pred: &dyn Fn(usize) -> bool| {
        GrayImage::from_vec(
            size,
            (0..size.area())
                .map(|i| if pred(i) { 255 } else { 0 })
                .collect(),
        )
        .unwrap_or_else(|_| GrayImage::new(size))
    };
    let mask_visib = mask(&|i| g.instance[i] == 1);
    let mask_full = mask(&|i| full.instance[i] == 1);
    let others: Vec<OtherInstance> = frame
        .placed
        .iter()
        .enumerate()
        .filter_map(|(j, p)| match p.source {
            Source::Other(i) => Some((j, i)),
            _ => None,
        })
        .filter_map(|(j, i)| {
            let alone = render::rasterize(&instances[j..=j], &k, size);
            let id = instances[j].id;
            let mask_full = mask(&|q| alone.instance[q] == id);
            mask_full
                .data()
                .iter()
                .any(|v| *v > 0)
                .then(|| OtherInstance {
                    obj_id: others[i].obj_id,
                    pose: instances[j].pose,
                    mask_visib: mask(&|q| g.instance[q] == id),
                    mask_full,
                })
        })
        .collect();
    RenderedFrame {
        frame,
        clean_rgb,
        aerosol_rgb,
        clean_depth,
        aerosol_depth,
        mask_visib,
        mask_full,
        others,
        tau: optical.tau,
        true_depth: g.depth,
        level,
    }
}

/// BOP's `[x, y, w, h]` box of a mask's set pixels, `None` when it has none.
pub(crate) fn bbox_of(mask: &GrayImage) -> Option<[i64; 4]> {
    let (w, h) = (mask.width(), mask.height());
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for v in 0..h {
        for u in 0..w {
            if mask.get(u, v) > 0 {
                x0 = x0.min(u);
                y0 = y0.min(v);
                x1 = x1.max(u);
                y1 = y1.max(v);
            }
        }
    }
    (x0 != usize::MAX).then(|| {
        [
            x0 as i64,
            y0 as i64,
            (x1 - x0 + 1) as i64,
            (y1 - y0 + 1) as i64,
        ]
    })
}

/// The BOP GT-info entry of an instance from its visible and full masks.
fn gt_info(mask_visib: &GrayImage, mask_full: &GrayImage, depth: &Image<u16, 1>) -> GtInfoEntry {
    let count = |m: &GrayImage| m.data().iter().filter(|v| **v > 0).count() as u64;
    let px_all = count(mask_full);
    let px_visib = count(mask_visib);
    let px_valid = mask_visib
        .data()
        .iter()
        .zip(depth.data())
        .filter(|(m, d)| **m > 0 && **d > 0)
        .count() as u64;
    GtInfoEntry {
        bbox_obj: bbox_of(mask_full),
        bbox_visib: bbox_of(mask_visib),
        px_count_all: Some(px_all),
        px_count_valid: Some(px_valid),
        px_count_visib: Some(px_visib),
        visib_fract: Some(if px_all == 0 {
            0.0
        } else {
            px_visib as f64 / px_all as f64
        }),
        extra: Extra::new(),
    }
}

fn write_frame(r: &RenderedFrame, p: &FramePaths, target: &Asset, with_tau: bool) -> Result<()> {
    png::write_rgb(&p.rgb[0], &r.clean_rgb)?;
    png::write_rgb(&p.rgb[1], &r.aerosol_rgb)?;
    png::write_depth(&p.depth[0], &DepthMap::new(r.clean_depth.clone(), 1.0))?;
    png::write_depth(&p.depth[1], &DepthMap::new(r.aerosol_depth.clone(), 1.0))?;
    png::write_gray(&p.mask, &r.mask_visib)?;
    for (k, o) in r.others.iter().enumerate() {
        png::write_gray(&p.other_mask(k + 1), &o.mask_visib)?;
    }
    if with_tau {
        let map = crate::image::FloatMap::from_vec(r.mask_visib.size(), r.tau.clone())
            .map_err(|e| Error::malformed(&p.tau, "pixels", e))?;
        exr::write_float_map(&p.tau, &map)?;
    }
    let mut gt = vec![GtEntry::new(target.obj_id, &r.frame.target_pose)];
    let mut infos = vec![gt_info(&r.mask_visib, &r.mask_full, &r.clean_depth)];
    for o in &r.others {
        gt.push(GtEntry::new(o.obj_id, &o.pose));
        infos.push(gt_info(&o.mask_visib, &o.mask_full, &r.clean_depth));
    }
    let record = FrameRecord {
        camera: CameraEntry {
            cam_k: r.frame.k.to_cam_k().to_vec(),
            depth_scale: 1.0,
            extra: Extra::new(),
        },
        gt,
        gt_info: infos,
        level: r.level,
    };
    let json = serde_json::to_vec(&record).map_err(|source| Error::Json {
        path: p.record.clone(),
        source,
    })?;
    crate::io::write_bytes_atomic(&p.record, &json)
}

/// Generates (or completes) the dataset.
pub fn run(cfg: &SynthConfig, progress: &dyn Progress) -> Result<SynthReport> {
    cfg.params
        .check()
        .map_err(|m| Error::Usage(format!("aerosol parameter {m}")))?;
    cfg.appearance
        .check()
        .map_err(|m| Error::Usage(format!("appearance parameter {m}")))?;
    if cfg.size.width < 16 || cfg.size.height < 16 {
        return Err(Error::setting(
            "size",
            format!("{} is too small (at least 16x16)", cfg.size),
        ));
    }
    if cfg.frames == 0 {
        return Err(Error::setting(
            "frames",
            "expected at least 1 per object, got 0",
        ));
    }
    let assets = assets(cfg)?;
    // one protocol per dataset: resuming with the other one would mix the two looks
    let protocol_path = cfg.out.join("scene_protocol.json");
    let protocol = SceneProtocol {
        train_scenes: cfg.train_scenes,
    };
    if protocol_path.exists() {
        let old: SceneProtocol = bop::read_json(&protocol_path)?;
        if old != protocol {
            return Err(Error::invalid(
                &protocol_path,
                "train_scenes",
                format!(
                    "the dataset was made with {:?} train scenes, this run asks for {:?} (use another --out)",
                    old.train_scenes, protocol.train_scenes
                ),
            ));
        }
    }
    write_models(&cfg.out, &assets)?;
    let protocol_json = serde_json::to_string_pretty(&protocol).map_err(|source| Error::Json {
        path: protocol_path.clone(),
        source,
    })? + "\n";
    crate::io::write_bytes_atomic(&protocol_path, protocol_json.as_bytes())?;
    let params_json = serde_json::to_string_pretty(&cfg.params).map_err(|source| Error::Json {
        path: cfg.out.join("aerosol_params.json"),
        source,
    })? + "\n";
    crate::io::write_bytes_atomic(&cfg.out.join("aerosol_params.json"), params_json.as_bytes())?;
    let look_json =
        serde_json::to_string_pretty(&cfg.appearance).map_err(|source| Error::Json {
            path: cfg.out.join("appearance_params.json"),
            source,
        })? + "\n";
    crate::io::write_bytes_atomic(
        &cfg.out.join("appearance_params.json"),
        look_json.as_bytes(),
    )?;
    let planes = Planes::new();
    struct Job<'a> {
        split: &'a str,
        target: usize,
        im: u32,
        scene: PathBuf,
    }
    let mut jobs = Vec::new();
    let mut k = 0usize;
    for split in &cfg.splits {
        for (ti, a) in assets.iter().enumerate() {
            let scene = cfg.out.join(split).join(format!("{:06}", a.obj_id));
            for im in 0..cfg.frames {
                k += 1;
                if !cfg.shard.keeps(k - 1) {
                    continue;
                }
                jobs.push(Job {
                    split,
                    target: ti,
                    im,
                    scene: scene.clone(),
                });
            }
        }
    }
    progress.start(jobs.len() as u64, "frames");
    let results: Vec<Result<bool>> = jobs
        .par_iter()
        .map(|j| {
            let paths = frame_paths(&j.scene, j.im);
            if frame_complete(&paths, cfg.write_optical_depth) {
                progress.inc(1);
                return Ok(false);
            }
            let target = &assets[j.target];
            let others: Vec<&Asset> = assets
                .iter()
                .filter(|a| a.obj_id != target.obj_id)
                .collect();
            let seed = frame_seed(cfg.seed, j.split, target.obj_id, j.im);
            let r = render_frame(
                target,
                &others,
                &planes,
                split_kind(j.split, cfg.train_scenes),
                cfg.size,
                &cfg.params,
                &cfg.appearance,
                seed,
            );
            write_frame(&r, &paths, target, cfg.write_optical_depth)?;
            progress.inc(1);
            Ok(true)
        })
        .collect();
    progress.finish();
    let mut report = SynthReport::default();
    for r in results {
        if r? {
            report.rendered += 1;
        } else {
            report.kept += 1;
        }
    }
    // scene JSON files from the records of every frame on disk
    for split in &cfg.splits {
        for a in &assets {
            let scene = cfg.out.join(split).join(format!("{:06}", a.obj_id));
            write_scene_files(&scene)?;
        }
    }
    Ok(report)
}

fn write_scene_files(scene: &Path) -> Result<()> {
    let dir = scene.join(".ra6d");
    let mut cams = BTreeMap::new();
    let mut gts = BTreeMap::new();
    let mut infos = BTreeMap::new();
    let mut entries: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|e| Error::io(&dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    entries.sort();
    for p in entries {
        let Some(im) = p
            .file_stem()
            .and_then(|s| s.to_str())
            .and_then(|s| s.parse::<u32>().ok())
        else {
            continue;
        };
        let rec: FrameRecord = bop::read_json(&p)?;
        cams.insert(im, rec.camera);
        gts.insert(im, rec.gt);
        infos.insert(im, rec.gt_info);
    }
    bop::write_id_map(&scene.join("scene_camera.json"), &cams)?;
    bop::write_id_map(&scene.join("scene_gt.json"), &gts)?;
    bop::write_id_map(&scene.join("scene_gt_info.json"), &infos)
}
