//! The paired BOP-style dataset (DESIGN.md §4): where every file of a scene lives,
//! object names ↔ ids, and the JSON files.
//!
//! A paired scene holds `clean/` and `aerosol/` halves with the same image ids; a plain
//! BOP scene (`rgb/` and `depth/` directly in the scene folder) loads as condition
//! [`Condition::Clean`].

pub mod bop;
pub mod keypoints;
pub mod provenance;
pub mod results;
pub mod shards;
pub mod validate;

use crate::error::{Error, Result};
use bop::ModelInfo;
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// Capture condition of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Condition {
    /// Clear air (and every frame of a plain BOP dataset).
    Clean,
    /// With aerosol (steam, fog, smoke).
    Aerosol,
}

impl Condition {
    /// Both conditions, clean first.
    pub const ALL: [Condition; 2] = [Condition::Clean, Condition::Aerosol];

    /// The folder name (`clean` or `aerosol`).
    pub fn dir_name(&self) -> &'static str {
        match self {
            Condition::Clean => "clean",
            Condition::Aerosol => "aerosol",
        }
    }
}

impl fmt::Display for Condition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.dir_name())
    }
}

/// How a scene folder is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SceneLayout {
    /// `clean/` and/or `aerosol/` halves (ra6d's paired layout).
    Paired,
    /// `rgb/`, `depth/` directly in the scene (plain BOP), condition clean.
    Plain,
}

/// Image extensions tried in order for colour frames.
const RGB_EXTENSIONS: [&str; 3] = ["png", "jpg", "jpeg"];

/// One scene folder (`<dataset>/<split>/<scene_id:06>`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Scene {
    /// The scene folder.
    pub dir: PathBuf,
    /// The scene id (the folder name).
    pub id: u32,
    /// Paired or plain layout.
    pub layout: SceneLayout,
}

impl Scene {
    /// Opens a scene folder, detecting its layout. The folder name must be the scene id.
    pub fn open(dir: &Path) -> Result<Scene> {
        let id = dir
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.parse::<u32>().ok())
            .ok_or_else(|| {
                Error::invalid(
                    dir,
                    "scene folder",
                    "the folder name must be a numeric scene id",
                )
            })?;
        let layout = if dir.join("clean").is_dir() || dir.join("aerosol").is_dir() {
            SceneLayout::Paired
        } else {
            SceneLayout::Plain
        };
        Ok(Scene {
            dir: dir.to_path_buf(),
            id,
            layout,
        })
    }

    /// The conditions this scene has frames for.
    pub fn conditions(&self) -> Vec<Condition> {
        match self.layout {
            SceneLayout::Plain => vec![Condition::Clean],
            SceneLayout::Paired => Condition::ALL
                .into_iter()
                .filter(|c| self.dir.join(c.dir_name()).is_dir())
                .collect(),
        }
    }

    fn half(&self, cond: Condition) -> PathBuf {
        match self.layout {
            SceneLayout::Plain => self.dir.clone(),
            SceneLayout::Paired => self.dir.join(cond.dir_name()),
        }
    }

    /// `scene_camera.json`.
    pub fn camera_path(&self) -> PathBuf {
        self.dir.join("scene_camera.json")
    }

    /// `scene_gt.json`.
    pub fn gt_path(&self) -> PathBuf {
        self.dir.join("scene_gt.json")
    }

    /// `scene_gt_info.json`.
    pub fn gt_info_path(&self) -> PathBuf {
        self.dir.join("scene_gt_info.json")
    }

    /// The colour frame of `im_id` (`.png`, else an existing `.jpg`).
    pub fn rgb_path(&self, cond: Condition, im_id: u32) -> PathBuf {
        let dir = self.half(cond).join("rgb");
        let png = dir.join(format!("{im_id:06}.png"));
        if png.exists() {
            return png;
        }
        RGB_EXTENSIONS[1..]
            .iter()
            .map(|e| dir.join(format!("{im_id:06}.{e}")))
            .find(|p| p.exists())
            .unwrap_or(png)
    }

    /// The 16-bit depth frame of `im_id`.
    pub fn depth_path(&self, cond: Condition, im_id: u32) -> PathBuf {
        self.half(cond)
            .join("depth")
            .join(format!("{im_id:06}.png"))
    }

    /// The `mask_visib` folder.
    pub fn mask_visib_dir(&self) -> PathBuf {
        self.dir.join("mask_visib")
    }

    /// The visible mask of GT instance `k` of `im_id`.
    pub fn mask_visib_path(&self, im_id: u32, k: usize) -> PathBuf {
        self.mask_visib_dir().join(format!("{im_id:06}_{k:06}.png"))
    }

    /// The attention map of `im_id` (derived, aerosol half).
    pub fn attention_path(&self, im_id: u32) -> PathBuf {
        self.half(Condition::Aerosol)
            .join("attention")
            .join(format!("{im_id:06}.exr"))
    }

    /// The completed aerosol depth of `im_id` (derived, `ra6d complete-depth`).
    pub fn completed_path(&self, im_id: u32) -> PathBuf {
        self.half(Condition::Aerosol)
            .join("completed")
            .join(format!("{im_id:06}.png"))
    }

    /// The restored (dehazed) colour frame of `im_id` (derived, aerosol half).
    pub fn restored_path(&self, im_id: u32) -> PathBuf {
        self.half(Condition::Aerosol)
            .join("restored")
            .join(format!("{im_id:06}.png"))
    }

    /// The AGP of `im_id` (derived).
    pub fn agp_path(&self, im_id: u32) -> PathBuf {
        self.dir.join("agp").join(format!("{im_id:06}.ply"))
    }

    /// The clean 9-D cloud of `im_id` (derived).
    pub fn clean_cloud_path(&self, im_id: u32) -> PathBuf {
        self.half(Condition::Clean)
            .join("cloud")
            .join(format!("{im_id:06}.ply"))
    }
}

/// One frame of a split, with its camera entry and the objects of its GT.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRef {
    /// The scene.
    pub scene: Scene,
    /// The image id.
    pub im_id: u32,
    /// Its `scene_camera.json` entry.
    pub camera: bop::CameraEntry,
    /// Object ids of its `scene_gt.json` instances (empty without GT).
    pub objects: Vec<u32>,
}

/// A dataset root: `models/` plus split folders of scenes.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// The dataset folder.
    pub root: PathBuf,
    /// `models/models_info.json`, by object id.
    pub models: BTreeMap<u32, ModelInfo>,
}

impl Dataset {
    /// Opens a dataset: reads `models/models_info.json`.
    pub fn open(root: &Path) -> Result<Dataset> {
        if !root.is_dir() {
            return Err(Error::io(
                root,
                std::io::Error::new(std::io::ErrorKind::NotFound, "dataset folder not found"),
            ));
        }
        let models = bop::read_models_info(&Self::models_info_path_in(root))?;
        Ok(Dataset {
            root: root.to_path_buf(),
            models,
        })
    }

    fn models_info_path_in(root: &Path) -> PathBuf {
        root.join("models").join("models_info.json")
    }

    /// `models/models_info.json`.
    pub fn models_info_path(&self) -> PathBuf {
        Self::models_info_path_in(&self.root)
    }

    /// The mesh of `obj_id`: `models/obj_XXXXXX.ply`, else an existing `.obj`.
    pub fn mesh_path(&self, obj_id: u32) -> PathBuf {
        let dir = self.root.join("models");
        let ply = dir.join(format!("obj_{obj_id:06}.ply"));
        if ply.exists() {
            return ply;
        }
        let obj = dir.join(format!("obj_{obj_id:06}.obj"));
        if obj.exists() {
            obj
        } else {
            ply
        }
    }

    /// `models/keypoints.json`.
    pub fn keypoints_path(&self) -> PathBuf {
        self.root.join("models").join("keypoints.json")
    }

    /// The object's name: its `name` field, else `obj_XXXXXX`.
    pub fn object_name(&self, obj_id: u32) -> String {
        self.models
            .get(&obj_id)
            .and_then(|m| m.name.clone())
            .unwrap_or_else(|| format!("obj_{obj_id:06}"))
    }

    /// Resolves a comma-separated list of object names or ids (`cat,glue,16`) to ids, in
    /// the order given, without duplicates. Unknown names are an error listing the known,
    /// blaming the setting `what` it came from (e.g. `objects`).
    pub fn resolve_objects_in(&self, spec: &str, what: &str) -> Result<Vec<u32>> {
        let mut ids = Vec::new();
        for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let by_name = self
                .models
                .keys()
                .copied()
                .find(|id| self.object_name(*id) == item);
            let id = match by_name {
                Some(id) => id,
                None => match item.parse::<u32>() {
                    Ok(id) if self.models.contains_key(&id) => id,
                    _ => {
                        let known: Vec<String> = self
                            .models
                            .keys()
                            .map(|id| format!("{} ({id})", self.object_name(*id)))
                            .collect();
                        return Err(Error::setting(
                            what,
                            format!(
                                "unknown object \"{item}\"; known objects ({}): {}",
                                self.models_info_path().display(),
                                known.join(", ")
                            ),
                        ));
                    }
                },
            };
            if !ids.contains(&id) {
                ids.push(id);
            }
        }
        if ids.is_empty() {
            return Err(Error::setting(what, "no object given"));
        }
        Ok(ids)
    }

    /// [`Dataset::resolve_objects_in`] for the `objects` list.
    pub fn resolve_objects(&self, spec: &str) -> Result<Vec<u32>> {
        self.resolve_objects_in(spec, "objects")
    }

    /// The split folders: subfolders holding at least one numeric scene folder.
    pub fn splits(&self) -> Result<Vec<String>> {
        let mut out = Vec::new();
        for entry in read_dir_sorted(&self.root)? {
            if entry.is_dir() && !list_scene_dirs(&entry)?.is_empty() {
                if let Some(name) = entry.file_name().and_then(|n| n.to_str()) {
                    if name != "models" {
                        out.push(name.to_string());
                    }
                }
            }
        }
        Ok(out)
    }

    /// The frames of `split` (every image of `scene_camera.json`) showing one of
    /// `objects` (all frames when `objects` is empty), in scene and image order.
    pub fn frames(&self, split: &str, objects: &[u32]) -> Result<Vec<FrameRef>> {
        let mut out = Vec::new();
        for scene in self.scenes(split)? {
            let cams = bop::read_scene_camera(&scene.camera_path())?;
            let gt = if scene.gt_path().exists() {
                bop::read_scene_gt(&scene.gt_path())?
            } else {
                BTreeMap::new()
            };
            for (im_id, camera) in cams {
                let ids: Vec<u32> = gt
                    .get(&im_id)
                    .map_or(Vec::new(), |l| l.iter().map(|e| e.obj_id).collect());
                if objects.is_empty() || ids.iter().any(|o| objects.contains(o)) {
                    out.push(FrameRef {
                        scene: scene.clone(),
                        im_id,
                        camera,
                        objects: ids,
                    });
                }
            }
        }
        Ok(out)
    }

    /// Checks that every scene of `split` has both halves of a pair (`clean/` and
    /// `aerosol/`): what `purpose` needs (e.g. "quality compares each aerosol frame with
    /// its clean twin"). A plain BOP scene, or a paired one with one half, is an error
    /// naming the scene.
    pub fn require_pairs(&self, split: &str, purpose: &str) -> Result<()> {
        for scene in self.scenes(split)? {
            let what = match scene.layout {
                SceneLayout::Plain => {
                    Some("a plain BOP scene (rgb/ and depth/ in it): no clean/aerosol pairs")
                }
                SceneLayout::Paired if scene.conditions().len() < 2 => {
                    Some("has only one half of the paired layout")
                }
                SceneLayout::Paired => None,
            };
            if let Some(what) = what {
                return Err(Error::invalid(
                    &scene.dir,
                    "layout",
                    format!("{what}; {purpose}, which needs the paired layout (clean/ and aerosol/ in every scene)"),
                ));
            }
        }
        Ok(())
    }

    /// Whether `split` is in the plain BOP layout (its first scene is; frames of one
    /// condition, whatever they show).
    pub fn is_plain(&self, split: &str) -> Result<bool> {
        Ok(self
            .scenes(split)?
            .first()
            .is_some_and(|s| s.layout == SceneLayout::Plain))
    }

    /// The scenes of `split`, in id order. A missing split folder is an error.
    pub fn scenes(&self, split: &str) -> Result<Vec<Scene>> {
        let dir = self.root.join(split);
        if !dir.is_dir() {
            return Err(Error::invalid(
                &dir,
                "--split",
                format!("split folder \"{split}\" not found"),
            ));
        }
        list_scene_dirs(&dir)?
            .iter()
            .map(|d| Scene::open(d))
            .collect()
    }
}

fn read_dir_sorted(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    v.sort();
    Ok(v)
}

fn list_scene_dirs(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in read_dir_sorted(dir)? {
        let scene_name = p
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()));
        if !scene_name {
            continue;
        }
        // a scene's name that cannot be followed (a symlink loop, a dangling link) is a
        // broken dataset, not an absent scene
        match std::fs::metadata(&p) {
            Ok(m) if m.is_dir() => out.push(p),
            Ok(_) => {}
            Err(e) => return Err(Error::io(&p, e)),
        }
    }
    Ok(out)
}
