//! `ra6d validate`: every check a dataset must pass before anything is trained or scored
//! on it. Each problem names the file, what is wrong and what was expected.

use super::bop::{self, CameraEntry, GtEntry, ModelInfo};
use super::{Dataset, Scene};
use crate::camera::Intrinsics;
use crate::error::{Error, Result};
use crate::image::ImageSize;
use crate::io::png::{self, PixelKind};
use crate::progress::Progress;
use rayon::prelude::*;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::path::{Path, PathBuf};

/// Largest relative disagreement between `diameter` in `models_info.json` and the mesh.
pub const DIAMETER_TOLERANCE: f64 = 0.01;

/// One problem found by [`validate`].
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Problem {
    /// The file (or folder) concerned.
    pub path: PathBuf,
    /// What is wrong and what was expected.
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.message)
    }
}

fn problem(path: impl AsRef<Path>, message: impl Into<String>) -> Problem {
    Problem {
        path: path.as_ref().to_path_buf(),
        message: message.into(),
    }
}

/// A problem from a library error: its text already names the file.
fn from_error(fallback: &Path, e: Error) -> Problem {
    let path = match &e {
        Error::Io { path, .. }
        | Error::Invalid { path, .. }
        | Error::Json { path, .. }
        | Error::Image { path, .. }
        | Error::Draw { path, .. }
        | Error::Malformed { path, .. } => path.clone(),
        Error::Usage(_) | Error::Setting { .. } | Error::Internal(_) => fallback.to_path_buf(),
    };
    let text = e.to_string();
    let prefix = format!("{}: ", path.display());
    let message = text.strip_prefix(&prefix).unwrap_or(&text).to_string();
    Problem { path, message }
}

/// Checks the dataset at `root`; returns the problems found, sorted by file. An error
/// means the check could not run at all (the folder does not exist).
pub fn validate(root: &Path, progress: &dyn Progress) -> Result<Vec<Problem>> {
    validate_counted(root, progress).map(|(p, _)| p)
}

/// What [`validate_counted`] looked at.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Checked {
    /// Scene folders.
    pub scenes: usize,
    /// Frames (images of `scene_camera.json`).
    pub frames: usize,
    /// Files read: JSON files, meshes, and every frame's images and masks.
    pub files: usize,
}

/// [`validate`], also counting the scenes, frames and files it checked.
pub fn validate_counted(root: &Path, progress: &dyn Progress) -> Result<(Vec<Problem>, Checked)> {
    if !root.is_dir() {
        return Err(Error::io(
            root,
            std::io::Error::new(std::io::ErrorKind::NotFound, "dataset folder not found"),
        ));
    }
    let mut problems = Vec::new();
    let info_path = root.join("models").join("models_info.json");
    let models: Option<BTreeMap<u32, ModelInfo>> = match bop::read_models_info(&info_path) {
        Ok(m) => Some(m),
        Err(e) => {
            problems.push(from_error(&info_path, e));
            None
        }
    };
    let ds = Dataset {
        root: root.to_path_buf(),
        models: models.clone().unwrap_or_default(),
    };
    problems.extend(check_models(&ds, progress));

    let splits = ds.splits()?;
    if splits.is_empty() {
        problems.push(problem(
            root,
            "no split folder with scenes (expected e.g. test/000001/)",
        ));
    }
    let mut frames = Vec::new();
    let mut checked = Checked {
        files: 1 + models.as_ref().map_or(0, BTreeMap::len),
        ..Checked::default()
    };
    for split in &splits {
        for scene in ds.scenes(split)? {
            checked.scenes += 1;
            checked.files += [scene.camera_path(), scene.gt_path(), scene.gt_info_path()]
                .iter()
                .filter(|p| p.exists())
                .count();
            problems.extend(check_scene(&scene, models.as_ref(), &mut frames));
        }
    }
    checked.frames = frames.len();
    checked.files += frames
        .iter()
        .map(|f| {
            2 * f.scene.conditions().len()
                + if f.scene.mask_visib_dir().is_dir() {
                    f.n_gt
                } else {
                    0
                }
        })
        .sum::<usize>();
    progress.start(frames.len() as u64, "frames");
    let frame_problems: Vec<Problem> = frames
        .par_iter()
        .flat_map_iter(|f| {
            let p = check_frame(f);
            progress.inc(1);
            p
        })
        .collect();
    progress.finish();
    problems.extend(frame_problems);
    problems.sort();
    problems.dedup();
    Ok((problems, checked))
}

fn check_models(ds: &Dataset, progress: &dyn Progress) -> Vec<Problem> {
    progress.start(ds.models.len() as u64, "meshes");
    let out: Vec<Problem> = ds
        .models
        .par_iter()
        .flat_map_iter(|(id, info)| {
            let path = ds.mesh_path(*id);
            let mut out = Vec::new();
            match crate::io::mesh::load_mesh(&path) {
                Err(e) => out.push(from_error(&path, e)),
                Ok(mesh) if mesh.vertices.is_empty() => out.push(problem(&path, "mesh has no vertices")),
                Ok(mesh) => {
                    let d = mesh.diameter();
                    let rel = (d - info.diameter).abs() / info.diameter;
                    if rel > DIAMETER_TOLERANCE {
                        out.push(problem(
                            ds.models_info_path(),
                            format!(
                                "\"{id}\".diameter: {} mm disagrees with the mesh {} ({d:.3} mm, {:.1} % off; expected within {} %)",
                                info.diameter,
                                path.display(),
                                rel * 100.0,
                                DIAMETER_TOLERANCE * 100.0
                            ),
                        ));
                    }
                }
            }
            progress.inc(1);
            out
        })
        .collect();
    progress.finish();
    out
}

/// What one frame's check needs.
struct FrameCheck {
    scene: Scene,
    im_id: u32,
    camera: Option<CameraEntry>,
    /// Whether `scene_camera.json` could be read at all (if not, its error is the one
    /// problem reported for it, not one "no entry" per frame).
    camera_read: bool,
    n_gt: usize,
}

fn check_scene(
    scene: &Scene,
    models: Option<&BTreeMap<u32, ModelInfo>>,
    frames: &mut Vec<FrameCheck>,
) -> Vec<Problem> {
    let mut out = Vec::new();
    let cam_path = scene.camera_path();
    let cameras = match bop::read_scene_camera(&cam_path) {
        Ok(c) => Some(c),
        Err(e) => {
            out.push(from_error(&cam_path, e));
            None
        }
    };
    let gt_path = scene.gt_path();
    let gts: Option<BTreeMap<u32, Vec<GtEntry>>> = if gt_path.exists() {
        match bop::read_scene_gt(&gt_path) {
            Ok(g) => Some(g),
            Err(e) => {
                out.push(from_error(&gt_path, e));
                None
            }
        }
    } else {
        None
    };
    let info_path = scene.gt_info_path();
    if info_path.exists() {
        match bop::read_scene_gt_info(&info_path) {
            Err(e) => out.push(from_error(&info_path, e)),
            Ok(info) => {
                if let Some(gts) = &gts {
                    for (id, list) in gts {
                        let got = info.get(id).map_or(0, Vec::len);
                        if got != list.len() {
                            out.push(problem(
                                &info_path,
                                format!("\"{id}\": {got} entries, expected {} (one per scene_gt.json instance)", list.len()),
                            ));
                        }
                    }
                }
            }
        }
    }
    if let Some(gts) = &gts {
        for (id, list) in gts {
            if let Some(c) = &cameras {
                if !c.contains_key(id) {
                    out.push(problem(
                        &cam_path,
                        format!("no entry for image {id}, which scene_gt.json lists"),
                    ));
                }
            }
            for (k, g) in list.iter().enumerate() {
                if let Some(m) = models {
                    if !m.contains_key(&g.obj_id) {
                        let known: Vec<String> = m.keys().map(u32::to_string).collect();
                        out.push(problem(
                            &gt_path,
                            format!(
                                "\"{id}\"[{k}].obj_id: unknown object {} (models_info.json has {})",
                                g.obj_id,
                                known.join(", ")
                            ),
                        ));
                    }
                }
                let pose = g.pose();
                if !pose.is_rotation() {
                    let (err, det) = pose.orthonormality_error();
                    out.push(problem(
                        &gt_path,
                        format!(
                            "\"{id}\"[{k}].cam_R_m2c: not a rotation (max |RᵀR − I| = {err:.2e}, det = {det:.4}; expected orthonormal within {:.0e}, det +1)",
                            crate::geometry::pose::ORTHONORMAL_TOLERANCE
                        ),
                    ));
                }
            }
        }
    }
    let mut ids: BTreeSet<u32> = BTreeSet::new();
    if let Some(c) = &cameras {
        ids.extend(c.keys());
    }
    if let Some(g) = &gts {
        ids.extend(g.keys());
    }
    if scene.conditions().is_empty() {
        out.push(problem(
            &scene.dir,
            "paired scene without clean/ or aerosol/ frames",
        ));
    }
    for id in ids {
        frames.push(FrameCheck {
            scene: scene.clone(),
            im_id: id,
            camera: cameras.as_ref().and_then(|c| c.get(&id).cloned()),
            camera_read: cameras.is_some(),
            n_gt: gts.as_ref().and_then(|g| g.get(&id)).map_or(0, Vec::len),
        });
    }
    out
}

fn check_image(
    path: &Path,
    want: &[PixelKind],
    what: &str,
    out: &mut Vec<Problem>,
) -> Option<ImageSize> {
    if !path.exists() {
        out.push(problem(
            path,
            format!("missing {what} (the image id is listed in the scene's JSON files)"),
        ));
        return None;
    }
    match png::read_any(path) {
        Err(e) => {
            out.push(from_error(path, e));
            None
        }
        Ok((size, kind)) => {
            if !want.contains(&kind) {
                let expected: Vec<&str> = want.iter().map(PixelKind::describe).collect();
                out.push(problem(
                    path,
                    format!(
                        "{what} is {}, expected {}",
                        kind.describe(),
                        expected.join(" or ")
                    ),
                ));
            }
            Some(size)
        }
    }
}

fn check_frame(f: &FrameCheck) -> Vec<Problem> {
    let mut out = Vec::new();
    let mut sizes: Vec<(PathBuf, ImageSize)> = Vec::new();
    for cond in f.scene.conditions() {
        let rgb = f.scene.rgb_path(cond, f.im_id);
        if let Some(s) = check_image(
            &rgb,
            &[PixelKind::Rgb8, PixelKind::Rgba8],
            &format!("{cond} RGB frame"),
            &mut out,
        ) {
            sizes.push((rgb, s));
        }
        let depth = f.scene.depth_path(cond, f.im_id);
        if let Some(s) = check_image(
            &depth,
            &[PixelKind::Gray16],
            &format!("{cond} depth frame"),
            &mut out,
        ) {
            sizes.push((depth, s));
        }
    }
    if f.scene.mask_visib_dir().is_dir() {
        for k in 0..f.n_gt {
            let m = f.scene.mask_visib_path(f.im_id, k);
            if let Some(s) = check_image(&m, &[PixelKind::Gray8], "visible mask", &mut out) {
                sizes.push((m, s));
            }
        }
    }
    if let Some((first, s0)) = sizes.first() {
        for (p, s) in &sizes[1..] {
            if s != s0 {
                out.push(problem(
                    p,
                    format!(
                        "size {s} differs from {} ({s0}) of the same frame",
                        first.display()
                    ),
                ));
            }
        }
    }
    let cam_path = f.scene.camera_path();
    match &f.camera {
        None if !f.camera_read => {}
        None => out.push(problem(
            &cam_path,
            format!("no entry for image {}", f.im_id),
        )),
        Some(c) => {
            let size = sizes.first().map(|s| s.1);
            if let Err(e) = Intrinsics::from_cam_k(&c.cam_k, size) {
                out.push(problem(&cam_path, format!("\"{}\".{e}", f.im_id)));
            }
        }
    }
    out
}
