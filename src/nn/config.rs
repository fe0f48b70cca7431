//! Architecture and training settings of the pose network (saved in the model directory).

use crate::error::FieldError;
use serde::{Deserialize, Serialize};

/// Architecture of the pose network. Two presets: [`PoseNetConfig::paper`] (FFB6D's
/// ResNet34 / RandLA-Net widths at full resolution) and [`PoseNetConfig::cpu`] (narrow,
/// quarter-resolution image, 2,048 points), which this machine trains and ships.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseNetConfig {
    /// Preset name (`paper`, `cpu`, or `custom`).
    pub preset: String,
    /// Network image = frame × this scale (1 = full 640×480); for a crop model, the scale
    /// of the image its crops are resampled from (students dehaze at this scale).
    pub image_scale: f64,
    /// Points per cloud (N).
    pub points: usize,
    /// Neighbours of every kNN (K).
    pub knn: usize,
    /// Sub-sampling ratio between point levels.
    pub sub_ratio: usize,
    /// Width of the first point layer (FFB6D's `fc0`, 8).
    pub point_fc0: usize,
    /// RandLA-Net `d_out` of the 4 encoder layers (each layer outputs 2·d_out).
    pub point_widths: [usize; 4],
    /// Channels of the RGB stem (stride 2 conv, then max-pool: stride 4).
    pub rgb_stem: usize,
    /// Channels of the 4 RGB encoder stages (the last one is the PSP context module).
    pub rgb_widths: [usize; 4],
    /// Basic blocks of the first three RGB stages (ResNet34: 3, 4, 6+3).
    pub rgb_blocks: [usize; 3],
    /// Channels of the 4 RGB decoder stages (strides 8, 4, 2, 1).
    pub rgb_up_widths: [usize; 4],
    /// Width of the head MLPs.
    pub head_width: usize,
    /// Keypoints per object (FFB6D: 8).
    pub keypoints: usize,
    /// Zoom-in (the second stage): the network sees a metric crop around each localised
    /// object, resampled to a square image; `None`: the whole frame (the localiser, and
    /// models made before the two stages).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crop: Option<CropConfig>,
    /// The offset heads predict the keypoint's (and centre's) position relative to the
    /// cloud's origin, and the point's own position is subtracted from it: offset =
    /// head − xyz. Without it (FFB6D, models made before), the network has to carry every
    /// point's position through to its head, which the `cpu` network did not learn (its
    /// keypoint loss stayed above that of a per-frame constant offset).
    #[serde(default)]
    pub offset_skip: bool,
    /// Dense heads on the last RGB decoder map (the localiser): per-pixel segmentation and
    /// centre offsets, so that an object covering a hundred pixels of the network image
    /// gets a hundred centre votes instead of the dozen of its points.
    #[serde(default)]
    pub pixel_heads: bool,
    /// A per-point head regressing each point's position in the object's model frame
    /// (metres; dense correspondences as CDPN / GDR-Net / Pix2Pose use): what a point is
    /// on the object follows from its local appearance and shape, while its keypoint
    /// offsets also need the object's rotation.
    #[serde(default)]
    pub coord_head: bool,
    /// The second stage as a 2-D network on the organised crop: the AGP's channels as an
    /// image (normalised RGB, position relative to the origin × 10, a depth-valid flag, and
    /// attention for students) through the RGB encoder, PSP and a U-Net decoder back to
    /// full resolution, the heads read at each point's pixel. No point branch, no kNN
    /// index pyramids: a step costs a fraction of the fused network's.
    #[serde(default)]
    pub dense: bool,
    /// The per-point offset and coordinate heads' outputs are multiplied by this before
    /// use (metres = `head_scale` × head output): with 0.1 the heads work in decimetres,
    /// so that one Adam step moves a prediction by a tenth as much. On the 8-frame
    /// learnability probe it cut the centre loss ~8× and the keypoint and coordinate
    /// losses by 15–20 % (docs/results.md). 1 in models made before it.
    #[serde(default = "unit_scale")]
    pub head_scale: f64,
    /// Surface fragments per object (EPOS's): with the coordinate head, a per-point
    /// classification of which of the object's `fragments` surface regions (the cells of
    /// as many farthest-point samples of its mesh) the point lies on. A classification
    /// picks one of two views that look alike where a regression averages them; the fit
    /// takes each point's model position from its fragment. 0: none (models made
    /// before it).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub fragments: usize,
    /// Farthest-point draws: with `fps_pool` = k ≥ 1, k·N pixels with depth are drawn at
    /// random and ordered by farthest-point sampling in the image plane (from the draw's
    /// first pixel), and the first N of that order are the cloud (k = 1: the plain
    /// draw, reordered; k = 4: an even, blue-noise cover of the crop). Every point level
    /// is a prefix of the cloud, so with the plain shuffled order (0, models made before
    /// it) the deep levels (N/64, N/256: 8 and 2 points at N = 512) are a few random
    /// pixels, and the point → pixel fusion hands every pixel of a deep RGB stage the
    /// feature of one of them; in farthest-point order every prefix covers the crop
    /// evenly.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub fps_pool: usize,
}

fn unit_scale() -> f64 {
    1.0
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// The second stage's crop: side = `scale` × the object's projected diameter around its
/// 3-D centre, resampled to `size` × `size`; jittered in training (GDR-Net's dynamic
/// zoom-in).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CropConfig {
    /// Side of the network image (px).
    pub size: usize,
    /// Crop side / the projected diameter.
    pub scale: f64,
    /// Training: side × [1 − s, 1 + s].
    pub jitter_scale: f64,
    /// Training: centre shifted by up to ± this × the projected diameter per axis.
    pub jitter_shift: f64,
    /// The metric crop in 3-D: only depth within this × the diameter of the crop's
    /// 3-D centre is kept (the table and wall behind the object drop out); 0 keeps the
    /// whole window (models made before it).
    #[serde(default)]
    pub radius: f64,
}

impl Default for CropConfig {
    fn default() -> Self {
        CropConfig {
            size: 96,
            scale: 1.2,
            jitter_scale: 0.25,
            jitter_shift: 0.25,
            radius: 1.0,
        }
    }
}

/// Stride (relative to the network image) of the RGB encoder stages.
pub const ENCODER_STRIDES: [usize; 4] = [4, 8, 8, 8];
/// Stride of the RGB decoder stages.
pub const DECODER_STRIDES: [usize; 4] = [8, 4, 2, 1];

impl PoseNetConfig {
    /// The FFB6D-sized network: full 480×640, N = 12,800, RandLA 32/64/128/256, a
    /// ResNet34-deep RGB encoder (3, 4, 9 basic blocks of 64, 128, 384 channels, the
    /// last stage dilated), PSP to 1024: 35.7 M parameters (FFB6D: 33.8 M).
    pub fn paper() -> Self {
        PoseNetConfig {
            preset: "paper".into(),
            image_scale: 1.0,
            points: 12_800,
            knn: 16,
            sub_ratio: 4,
            point_fc0: 8,
            point_widths: [32, 64, 128, 256],
            rgb_stem: 64,
            rgb_widths: [64, 128, 384, 1024],
            rgb_blocks: [3, 4, 9],
            rgb_up_widths: [256, 64, 64, 64],
            head_width: 128,
            keypoints: 8,
            crop: None,
            offset_skip: false,
            pixel_heads: false,
            coord_head: false,
            dense: false,
            head_scale: 1.0,
            fragments: 0,
            fps_pool: 0,
        }
    }

    /// The CPU pose network (second stage): a metric crop around each localised object,
    /// its depth cut from the full-resolution frame, its RGB from the half-resolution
    /// image (where students dehaze) resampled to 96×96, N = 2,048 points drawn in it, RandLA 16/32/64/128, RGB 16/32/64 + PSP 96, one basic block per stage.
    pub fn cpu() -> Self {
        PoseNetConfig {
            preset: "cpu".into(),
            image_scale: 0.5,
            crop: Some(CropConfig::default()),
            offset_skip: true,
            pixel_heads: false,
            coord_head: true,
            dense: false,
            head_scale: 0.1,
            ..Self::localiser()
        }
    }

    /// The second stage as a 2-D network on the organised crop (`dense`): 64×64 crops,
    /// RGB encoder 32/64/128 + PSP 128 (2, 2, 2 basic blocks), U-Net decoder 128/64/64/64.
    pub fn dense() -> Self {
        PoseNetConfig {
            preset: "dense".into(),
            crop: Some(CropConfig {
                size: 64,
                ..CropConfig::default()
            }),
            rgb_stem: 32,
            rgb_widths: [32, 64, 128, 128],
            rgb_blocks: [2, 2, 2],
            rgb_up_widths: [128, 64, 64, 64],
            dense: true,
            ..Self::cpu()
        }
    }

    /// The first stage on the CPU, the localiser: the whole frame at quarter resolution
    /// (160×120 from 640×480), N = 2,048, RandLA 16/32/64/128, RGB 16/32/64 + PSP 96,
    /// one basic block per stage (the `cpu` preset before the two stages).
    pub fn localiser() -> Self {
        PoseNetConfig {
            preset: "localiser".into(),
            image_scale: 0.25,
            points: 2048,
            knn: 16,
            sub_ratio: 4,
            point_fc0: 8,
            point_widths: [16, 32, 64, 128],
            rgb_stem: 16,
            rgb_widths: [16, 32, 64, 96],
            rgb_blocks: [1, 1, 2],
            rgb_up_widths: [64, 32, 32, 32],
            head_width: 64,
            keypoints: 8,
            crop: None,
            offset_skip: false,
            pixel_heads: true,
            coord_head: false,
            dense: false,
            head_scale: 1.0,
            fragments: 0,
            fps_pool: 0,
        }
    }

    /// A very small network for tests.
    pub fn tiny() -> Self {
        PoseNetConfig {
            preset: "tiny".into(),
            image_scale: 0.125,
            points: 256,
            knn: 8,
            sub_ratio: 4,
            point_fc0: 4,
            point_widths: [4, 8, 8, 8],
            rgb_stem: 4,
            rgb_widths: [4, 8, 8, 8],
            rgb_blocks: [1, 1, 1],
            rgb_up_widths: [8, 8, 4, 4],
            head_width: 8,
            keypoints: 8,
            crop: None,
            offset_skip: false,
            pixel_heads: false,
            coord_head: false,
            dense: false,
            head_scale: 1.0,
            fragments: 0,
            fps_pool: 0,
        }
    }

    /// A very small crop network for tests (32×32 crops).
    pub fn tiny_crop() -> Self {
        PoseNetConfig {
            preset: "tiny-crop".into(),
            image_scale: 1.0,
            crop: Some(CropConfig {
                size: 32,
                ..CropConfig::default()
            }),
            offset_skip: true,
            ..Self::tiny()
        }
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "paper" => Some(Self::paper()),
            "cpu" => Some(Self::cpu()),
            "tiny" => Some(Self::tiny()),
            "localiser" => Some(Self::localiser()),
            "dense" => Some(Self::dense()),
            "tiny-crop" => Some(Self::tiny_crop()),
            _ => None,
        }
    }

    /// Points at each of the 5 levels (N, N/r, N/r², N/r³, N/r⁴).
    pub fn level_sizes(&self) -> [usize; 5] {
        let mut n = [self.points; 5];
        for l in 1..5 {
            n[l] = (n[l - 1] / self.sub_ratio).max(1);
        }
        n
    }

    /// Checks the numbers make a network.
    pub fn check(&self) -> Result<(), FieldError> {
        if !(self.image_scale > 0.0 && self.image_scale <= 1.0) {
            return Err(FieldError::new(
                "image_scale",
                format!("expected (0, 1], got {}", self.image_scale),
            ));
        }
        if self.knn == 0 {
            return Err(FieldError::new("knn", "expected at least 1"));
        }
        if self.sub_ratio < 2 {
            return Err(FieldError::new(
                "sub_ratio",
                format!("expected at least 2, got {}", self.sub_ratio),
            ));
        }
        let r4 = self.sub_ratio.pow(4);
        if self.points < r4 || self.points % r4 != 0 {
            return Err(FieldError::new(
                "points",
                format!(
                    "expected a multiple of sub_ratio⁴ = {r4}, got {}",
                    self.points
                ),
            ));
        }
        if self.keypoints == 0 {
            return Err(FieldError::new("keypoints", "expected at least 1"));
        }
        if self.fragments > 0 && !self.coord_head {
            return Err(FieldError::new(
                "fragments",
                "surface fragments need the coordinate head (coord_head)",
            ));
        }
        if self.fragments > 1024 {
            return Err(FieldError::new(
                "fragments",
                format!("expected at most 1024, got {}", self.fragments),
            ));
        }
        let all = self
            .point_widths
            .iter()
            .chain(&self.rgb_widths)
            .chain(&self.rgb_up_widths)
            .chain([&self.rgb_stem, &self.head_width, &self.point_fc0]);
        if all.clone().any(|&w| w == 0) || self.point_widths.iter().any(|w| w % 2 != 0) {
            return Err(FieldError::new(
                "widths",
                "expected positive widths (the point widths even)",
            ));
        }
        Ok(())
    }
}

/// Which network a training run makes, and from what.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Clean 9-D clouds + clean RGB.
    Teacher,
    /// AGP (10-D) + restored RGB, distilled from a teacher.
    Student,
}

/// Variant flags of a student (the paper's ablations).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Variant {
    /// Raw aerosol RGB instead of the restored image.
    pub no_dehaze: bool,
    /// No distillation loss.
    pub no_distill: bool,
    /// No keypoint loss (distillation alone; the heads stay the teacher's).
    pub no_kp_loss: bool,
    /// 9-D input (no attention channel).
    pub no_attention: bool,
    /// Not initialised from the teacher.
    pub from_scratch: bool,
    /// The aerosol depth completed before the network sees it (the restoration-first
    /// baseline, after Son et al.); none for models trained before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_completion: Option<DepthCompletion>,
    /// Crop models: the holes of each crop's aerosol depth filled
    /// ([`super::crop::Crop::fill_holes`]) and the filled points' attention set to 1 —
    /// the AGP marks them as depth not to be trusted. False for models trained before it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub crop_fill: bool,
    /// Crop models: each crop's aerosol depth smoothed, edges kept
    /// ([`super::crop::Crop::smooth_depth`]): the medium's depth noise grows with its
    /// optical depth. False for models trained before it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub crop_smooth: bool,
    /// Whole-frame models (localisers): the frame's aerosol depth smoothed as
    /// [`Variant::crop_smooth`] smooths a crop's ([`super::crop::smooth_frame`]),
    /// before the points are drawn. False for models trained before it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub frame_smooth: bool,
}

/// How a student's aerosol depth is completed (`ra6d complete-depth`'s methods, with
/// their default settings).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DepthCompletion {
    /// IP-Basic's fast fill.
    Ipbasic,
    /// The joint-bilateral fill guided by the (restored) RGB.
    Guided,
}

impl DepthCompletion {
    /// The name (`ipbasic`, `guided`).
    pub fn name(self) -> &'static str {
        match self {
            DepthCompletion::Ipbasic => "ipbasic",
            DepthCompletion::Guided => "guided",
        }
    }

    /// The method with its default settings.
    pub fn method(self) -> crate::completion::Method {
        match self {
            DepthCompletion::Ipbasic => crate::completion::Method::IpBasic(Default::default()),
            DepthCompletion::Guided => crate::completion::Method::Guided(Default::default()),
        }
    }
}

impl Variant {
    /// What this variant does to a crop's depth.
    pub fn crop_prep(&self) -> super::crop::Prep {
        super::crop::Prep {
            smooth: self.crop_smooth,
            fill: self.crop_fill,
        }
    }

    /// The flags as a short label (`full` when none is set). The crop depth's preparation
    /// ([`Variant::crop_prep`]) is not a flag here: it is the input's preprocessing, the
    /// same for a method and its baseline (`config.json` records it).
    pub fn label(&self) -> String {
        let mut v = Vec::new();
        if self.no_dehaze {
            v.push("no-dehaze");
        }
        if self.no_distill {
            v.push("no-distill");
        }
        if self.no_kp_loss {
            v.push("no-kp-loss");
        }
        if self.no_attention {
            v.push("no-attention");
        }
        if self.from_scratch {
            v.push("from-scratch");
        }
        let completed;
        if let Some(c) = self.depth_completion {
            completed = format!("completed-{}", c.name());
            v.push(&completed);
        }
        if v.is_empty() {
            "full".into()
        } else {
            v.join(",")
        }
    }
}

/// Training settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Teacher or student.
    pub role: Role,
    /// Variant flags (students).
    pub variant: Variant,
    /// Epochs.
    pub epochs: usize,
    /// Frames per step.
    pub batch: usize,
    /// Peak Adam learning rate (cosine decay to 1 % of it).
    pub lr: f64,
    /// Weight of the keypoint loss.
    pub lambda_kp: f64,
    /// Weight of the distillation loss.
    pub lambda_distill: f64,
    /// Fraction of points (highest attention) the distillation loss uses.
    pub distill_top: f64,
    /// Seed of the initialisation, point draws and augmentation.
    pub seed: u64,
    /// Colour jitter and blur on the training images.
    pub augment: bool,
    /// Dense heads (a localiser): the share of the segmentation loss's weight spread
    /// over the classes present rather than over the pixels (see `train::seg_weights`);
    /// 0 for models trained before it existed.
    #[serde(default)]
    pub seg_balance: f64,
    /// Weight of the surface-fragment cross-entropy (networks with the fragment head; a
    /// 64-way cross-entropy starts at ln 64 ≈ 4.2 against the offset terms' ~0.1–0.5).
    #[serde(default = "frag_weight")]
    pub lambda_frag: f64,
}

fn frag_weight() -> f64 {
    0.1
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            role: Role::Teacher,
            variant: Variant::default(),
            epochs: 20,
            batch: 4,
            lr: 2e-3,
            lambda_kp: 1.0,
            lambda_distill: 1.0,
            distill_top: 0.3,
            seed: 0,
            augment: true,
            seg_balance: 0.5,
            lambda_frag: frag_weight(),
        }
    }
}
