//! A model directory: `config.json` (architecture, objects, dehazing, training
//! settings and history), `model.safetensors` and `train_log.csv`.

use super::config::{PoseNetConfig, Role, TrainConfig};
use super::data::ObjectSet;
use super::net::PoseNet;
use crate::error::{Error, Result};
use burn::tensor::Device;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `kind` of a pose model's `config.json`.
pub const KIND: &str = "ra6d-pose-net";

/// The dehazing a model's inputs went through (students; run at the network image
/// scale, so that restored RGB and attention match the network's resolution).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DehazeSpec {
    /// `net` (a `ra6d train-dehaze` model), `dcp` or `cap`.
    pub method: String,
    /// The dehazing model directory for `net`, relative to the pose model directory
    /// (or absolute).
    pub model: Option<PathBuf>,
}

impl DehazeSpec {
    /// The restoration it names; a relative `model` path is taken from `base` (the pose
    /// model directory), then from the working directory.
    pub fn restorer(&self, base: &Path) -> crate::Result<crate::attention::Restorer> {
        self.restorer_in(&[base])
    }

    /// [`Self::restorer`] with a relative `model` path looked up in each of `bases` in
    /// turn (a two-stage model's localiser: its own folder, then the model's, whose
    /// `dehaze/` both stages share), then in the working directory. A path found in none
    /// is an error naming it under the first base.
    pub fn restorer_in(&self, bases: &[&Path]) -> crate::Result<crate::attention::Restorer> {
        use crate::attention::{CapParams, DcpParams, Restorer};
        match self.method.as_str() {
            "net" => {
                let m = self.model.as_ref().ok_or_else(|| {
                    crate::Error::Usage("dehaze method net needs a model directory".into())
                })?;
                let dir = if m.is_absolute() {
                    m.clone()
                } else if let Some(b) = bases.iter().find(|b| b.join(m).exists()) {
                    b.join(m)
                } else if m.exists() || bases.is_empty() {
                    m.clone()
                } else {
                    let config = bases[0].join("config.json");
                    return Err(crate::Error::invalid(
                        config,
                        "dehaze.model",
                        format!(
                            "no dehazing model at {}",
                            bases
                                .iter()
                                .map(|b| b.join(m).display().to_string())
                                .collect::<Vec<_>>()
                                .join(" or ")
                        ),
                    ));
                };
                Ok(Restorer::Net(std::sync::Arc::new(
                    crate::attention::net::Dehazer::load(&dir)?,
                )))
            }
            "dcp" => Ok(Restorer::Dcp(DcpParams::default())),
            "cap" => Ok(Restorer::Cap(CapParams::default())),
            other => Err(crate::Error::Usage(format!(
                "dehaze method: expected net, dcp or cap, got \"{other}\""
            ))),
        }
    }
}

/// One epoch of the training history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochLog {
    /// Epoch (1-based).
    pub epoch: usize,
    /// Mean total loss.
    pub loss: f64,
    /// Mean segmentation (focal) loss.
    pub seg: f64,
    /// Mean keypoint offset loss.
    pub kp: f64,
    /// Mean centre offset loss.
    pub ctr: f64,
    /// Mean distillation loss (0 when off).
    pub distill: f64,
    /// Seconds the epoch took.
    pub seconds: f64,
}

/// What `config.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    /// [`KIND`].
    pub kind: String,
    /// Architecture.
    pub net: PoseNetConfig,
    /// Point channels (9: xyz rgb normal; 10: + attention).
    pub in_dim: usize,
    /// Object ids, in class order (class 0 is background).
    pub objects: Vec<u32>,
    /// Dehazing of the aerosol inputs (students).
    pub dehaze: Option<DehazeSpec>,
    /// Training settings.
    pub train: TrainConfig,
    /// Teacher model directory (students).
    pub teacher: Option<String>,
    /// Training data.
    pub data: String,
    /// Epochs completed.
    pub epochs_done: usize,
    /// Per-epoch losses.
    pub history: Vec<EpochLog>,
    /// Parameters.
    pub parameters: usize,
    /// Whether the batch-norm statistics were re-estimated after the last epoch.
    #[serde(default)]
    pub precise_bn: bool,
    /// The model this training started from (`ra6d train --init`) and its epochs; its
    /// own history is not in `history`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init: Option<String>,
}

impl ModelInfo {
    /// Segmentation classes (background + objects).
    pub fn classes(&self) -> usize {
        self.objects.len() + 1
    }

    /// Whether the model takes aerosol frames.
    pub fn is_student(&self) -> bool {
        self.train.role == Role::Student
    }

    /// A short name (`teacher`, `ra6d`, or the variant label).
    pub fn method_name(&self) -> String {
        match self.train.role {
            Role::Teacher => "teacher".into(),
            Role::Student => {
                let v = &self.train.variant;
                // raw aerosol RGB, the 9-D cloud, no distillation, both losses: FFB6D
                // trained on aerosol frames (from scratch or fine-tuned from the teacher)
                if v.no_attention
                    && v.no_distill
                    && v.no_dehaze
                    && !v.no_kp_loss
                    && v.depth_completion.is_none()
                {
                    "ffb6d-aerosol".into()
                } else if let (Some(c), true, true, false) = (
                    v.depth_completion,
                    v.no_attention,
                    v.no_distill,
                    v.no_dehaze,
                ) {
                    // dehazed RGB, completed depth, a plain 9-D network: Son et al.
                    format!("restoration-first ({})", c.name())
                } else if v.label() == "full" {
                    "ra6d".into()
                } else {
                    format!("ra6d ({})", v.label())
                }
            }
        }
    }
}

/// Reads and checks `dir/config.json`.
pub fn read_info(dir: &Path) -> Result<ModelInfo> {
    let path = dir.join("config.json");
    if !path.exists() {
        return Err(Error::invalid(
            &path,
            "config.json",
            "missing: not a pose model directory (make one with `ra6d train`)",
        ));
    }
    if let Some(e) = crate::io::wrong_model_kind(&path, KIND) {
        return Err(e);
    }
    let info: ModelInfo = crate::dataset::bop::read_json(&path)?;
    if info.kind != KIND {
        return Err(Error::invalid(
            &path,
            "kind",
            format!("expected \"{KIND}\", got \"{}\"", info.kind),
        ));
    }
    info.net.check().map_err(|e| e.in_file_at(&path, "net"))?;
    if info.in_dim != 9 && info.in_dim != 10 {
        return Err(Error::invalid(
            &path,
            "in_dim",
            format!("expected 9 or 10, got {}", info.in_dim),
        ));
    }
    if info.objects.is_empty() {
        return Err(Error::invalid(
            &path,
            "objects",
            "expected at least one object",
        ));
    }
    Ok(info)
}

/// Loads a model directory's network on `dev`. Mismatched or missing tensors are errors.
pub fn load(dir: &Path, dev: &Device) -> Result<(ModelInfo, PoseNet)> {
    let info = read_info(dir)?;
    let net = PoseNet::new(&info.net, info.in_dim, info.classes(), dev);
    let net = load_weights(dir, net, &[])?;
    Ok((info, net))
}

/// Loads `dir`'s `model.safetensors` into `net`. Mismatched tensors are errors, and so are
/// missing ones except under the top-level fields named in `fresh` (heads the file's
/// network does not have: they keep their initial weights).
pub fn load_weights(dir: &Path, mut net: PoseNet, fresh: &[&str]) -> Result<PoseNet> {
    use burn::store::{ModuleSnapshot, SafetensorsStore};
    let weights = dir.join("model.safetensors");
    if !weights.exists() {
        return Err(Error::io(
            &weights,
            std::io::Error::new(std::io::ErrorKind::NotFound, "model weights not found"),
        ));
    }
    let res = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        // missing tensors are checked below (`fresh` may name some)
        net.load_from(&mut SafetensorsStore::from_file(&weights).allow_partial(true))
    }))
    .map_err(|_| Error::invalid(&weights, "weights", "could not be read"))?
    .map_err(|e| {
        let mut m = e.to_string();
        if m.len() > 300 {
            let cut = (0..=300)
                .rev()
                .find(|&i| m.is_char_boundary(i))
                .unwrap_or(0);
            m.truncate(cut);
            m.push('…');
        }
        Error::invalid(
            &weights,
            "weights",
            format!("do not match config.json's network: {m}"),
        )
    })?;
    let missing: Vec<&String> = res
        .missing
        .iter()
        .map(|(m, _)| m)
        .filter(|m| !fresh.iter().any(|f| m.split('.').next() == Some(f)))
        .collect();
    if !missing.is_empty() || !res.errors.is_empty() {
        let mut what: Vec<String> = res.errors.iter().map(|e| e.to_string()).collect();
        what.extend(missing.iter().map(|m| format!("missing {m:?}")));
        what.truncate(3);
        return Err(Error::invalid(
            &weights,
            "weights",
            format!("do not match config.json's network: {}", what.join("; ")),
        ));
    }
    Ok(net)
}

/// Writes the network (from its inference copy), `config.json` and `train_log.csv`
/// atomically into `dir`.
pub fn save(dir: &Path, info: &ModelInfo, net: &PoseNet) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    crate::io::write_safetensors_atomic(&dir.join("model.safetensors"), net)?;
    let json = serde_json::to_string_pretty(info).map_err(|source| Error::Json {
        path: dir.join("config.json"),
        source,
    })?;
    crate::io::write_bytes_atomic(&dir.join("config.json"), (json + "\n").as_bytes())?;
    let mut csv = String::from("epoch,loss,seg,kp,ctr,distill,seconds\n");
    for h in &info.history {
        csv.push_str(&format!(
            "{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.1}\n",
            h.epoch, h.loss, h.seg, h.kp, h.ctr, h.distill, h.seconds
        ));
    }
    crate::io::write_bytes_atomic(&dir.join("train_log.csv"), csv.as_bytes())
}

/// The model's objects with their keypoints, from the dataset's `keypoints.json`.
pub fn objects(info: &ModelInfo, ds: &crate::dataset::Dataset) -> Result<ObjectSet> {
    ObjectSet::load(ds, &info.objects, info.net.keypoints)?.with_fragments(ds, info.net.fragments)
}
