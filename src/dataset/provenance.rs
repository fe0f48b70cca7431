//! Who made a scene's derived maps (`aerosol/restored/`, `aerosol/attention/`,
//! `aerosol/agp/`, `aerosol/completed/`): one record per folder in `<scene>/.ra6d/<folder>.json`, written
//! before the first frame, so that a later run with another method is refused (unless
//! forced) instead of silently keeping the other method's maps, and every consumer can
//! say whose maps it used.

use super::Scene;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Version of the record layout.
pub const SCHEMA_VERSION: u32 = 1;

/// A derived folder of a scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Derived {
    /// `aerosol/restored/` (restored RGB).
    Restored,
    /// `aerosol/attention/` (attention maps).
    Attention,
    /// `aerosol/agp/` (attention-guided point clouds).
    Agp,
    /// `aerosol/completed/` (completed depth, `ra6d complete-depth`).
    Completed,
}

impl Derived {
    /// The folder's name.
    pub fn name(self) -> &'static str {
        match self {
            Derived::Restored => "restored",
            Derived::Attention => "attention",
            Derived::Agp => "agp",
            Derived::Completed => "completed",
        }
    }

    /// The folder in `scene`.
    pub fn dir(self, scene: &Scene) -> PathBuf {
        match self {
            Derived::Restored => scene.restored_path(0),
            Derived::Attention => scene.attention_path(0),
            Derived::Agp => scene.agp_path(0),
            Derived::Completed => scene.completed_path(0),
        }
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
    }

    /// The record of the folder in `scene`.
    pub fn record_path(self, scene: &Scene) -> PathBuf {
        scene
            .dir
            .join(".ra6d")
            .join(format!("{}.json", self.name()))
    }
}

/// What made a derived folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// The command (`ra6d dehaze`, `ra6d agp`).
    pub command: String,
    /// The method (`dcp`, `cap`, `net`, `target`; for AGPs, the RGB source).
    pub method: String,
    /// The model directory, for learned methods, as given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// A fingerprint of the model's weights (FNV-1a of `model.safetensors`), so that a
    /// retrained model in the same folder counts as another method.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_fingerprint: Option<String>,
    /// The method's settings.
    #[serde(default)]
    pub settings: serde_json::Value,
    /// The inputs' own records (an AGP's restored images and attention maps).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub inputs: BTreeMap<String, Provenance>,
}

impl Provenance {
    /// A record of the current schema.
    pub fn new(command: &str, method: &str, settings: serde_json::Value) -> Self {
        Provenance {
            schema_version: SCHEMA_VERSION,
            command: command.into(),
            method: method.into(),
            model: None,
            model_fingerprint: None,
            settings,
            inputs: BTreeMap::new(),
        }
    }

    /// With a learned model: its folder and the fingerprint of its weights file.
    pub fn with_model(mut self, dir: &Path, weights: &Path) -> Result<Self> {
        let bytes = crate::io::read_bytes(weights)?;
        self.model = Some(dir.display().to_string());
        self.model_fingerprint = Some(format!("{:016x}", crate::io::fnv1a64(&bytes)));
        Ok(self)
    }

    /// Same maker: everything but the model's folder name (a copied model is the same).
    pub fn same_maker(&self, other: &Provenance) -> bool {
        self.command == other.command
            && self.method == other.method
            && self.model_fingerprint == other.model_fingerprint
            && self.settings == other.settings
            && self.inputs.len() == other.inputs.len()
            && self
                .inputs
                .iter()
                .zip(&other.inputs)
                .all(|((a, x), (b, y))| a == b && x.same_maker(y))
    }

    /// One line for people: `dcp`, `net (MODEL_DIR)`.
    pub fn describe(&self) -> String {
        match &self.model {
            Some(m) => format!("{} ({m})", self.method),
            None => self.method.clone(),
        }
    }
}

/// The distinct scenes among `scenes`, in order of first appearance.
pub fn distinct<'a>(scenes: impl IntoIterator<Item = &'a Scene>) -> Vec<&'a Scene> {
    let mut out: Vec<&Scene> = Vec::new();
    for s in scenes {
        if !out.iter().any(|o| o.id == s.id) {
            out.push(s);
        }
    }
    out
}

/// The distinct scenes of the frames `keep` selects, in order.
pub fn scenes_of(frames: &[super::FrameRef], keep: impl Fn(usize) -> bool) -> Vec<&Scene> {
    distinct(
        frames
            .iter()
            .enumerate()
            .filter(|(i, _)| keep(*i))
            .map(|(_, f)| &f.scene),
    )
}

/// The record of `what` in `scene`, if there is one.
pub fn read(scene: &Scene, what: Derived) -> Result<Option<Provenance>> {
    let p = what.record_path(scene);
    if !p.exists() {
        return Ok(None);
    }
    super::bop::read_json(&p).map(Some)
}

/// Whether `dir` holds maps (temporary files of a write in progress do not count).
fn has_files(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|d| {
        d.flatten()
            .any(|e| !e.file_name().to_string_lossy().starts_with(".ra6d-tmp-"))
    })
}

/// Claims `what` in `scene` for `p` before a run writes into it. A folder made by
/// another maker (or holding maps with no record, made before records were kept) is an
/// error naming the record and both makers, unless `force` (the run then redoes every
/// frame): the record is replaced.
pub fn claim(scene: &Scene, what: Derived, p: &Provenance, force: bool) -> Result<()> {
    let dir = what.dir(scene);
    let path = what.record_path(scene);
    let existing = read(scene, what)?;
    let conflict = match &existing {
        Some(e) if e.same_maker(p) => return Ok(()),
        Some(e) => Some(format!("made by {} {}", e.command, e.describe())),
        None if has_files(&dir) => Some("made with no record of their method".to_string()),
        None => None,
    };
    if let (Some(c), false) = (conflict, force) {
        return Err(Error::invalid(
            &path,
            "method",
            format!(
                "{} holds maps {c}, not by {} {}; pass --force to replace them",
                dir.display(),
                p.command,
                p.describe()
            ),
        ));
    }
    let json = serde_json::to_string_pretty(p).map_err(|e| Error::malformed(&path, "record", e))?;
    crate::io::write_bytes_atomic(&path, json.as_bytes())
}

/// The makers of `what` over `scenes`, each with the number of scenes it made; scenes
/// with maps but no record count under `None`.
pub fn makers(scenes: &[&Scene], what: Derived) -> Result<Vec<(Option<Provenance>, usize)>> {
    let mut out: Vec<(Option<Provenance>, usize)> = Vec::new();
    for s in scenes {
        let r = read(s, what)?;
        if r.is_none() && !has_files(&what.dir(s)) {
            continue;
        }
        match out.iter_mut().find(|(p, _)| match (p, &r) {
            (Some(a), Some(b)) => a.same_maker(b),
            (None, None) => true,
            _ => false,
        }) {
            Some(e) => e.1 += 1,
            None => out.push((r, 1)),
        }
    }
    Ok(out)
}

/// One line for people: whose `what` maps `scenes` hold ("restored images: dcp (4
/// scenes)"; "…: net (DIR) (3 scenes), no record (1 scene)").
pub fn summary(scenes: &[&Scene], what: Derived) -> Result<(String, serde_json::Value)> {
    let m = makers(scenes, what)?;
    let plural = |n: usize| if n == 1 { "scene" } else { "scenes" };
    let text = m
        .iter()
        .map(|(p, n)| {
            format!(
                "{} ({n} {})",
                p.as_ref()
                    .map_or("no record".to_string(), Provenance::describe),
                plural(*n)
            )
        })
        .collect::<Vec<_>>()
        .join(", ");
    let json = serde_json::Value::Array(
        m.iter()
            .map(|(p, n)| serde_json::json!({"made_by": p, "scenes": n}))
            .collect(),
    );
    Ok((
        format!(
            "{} maps: {}",
            what.name(),
            if text.is_empty() { "none".into() } else { text }
        ),
        json,
    ))
}
