//! A compact SCANet-style dehazing network (burn 0.22, Flex backend on CPU).
//!
//! Attention branch: conv 7×7 (3 → C) + ReLU, residual blocks with channel attention
//! (global pooling → 1×1 convs → sigmoid) and dilated spatial attention (3×3 convs with
//! dilation 1, 2, 3 → 1×1 → sigmoid), conv 7×7 (C → 1) + sigmoid = the attention map m.
//! Reconstruction branch gated by it: x' = α·m·x + (1 − α)·x (α learnable, 0.25 at
//! start), a stride-2 encoder, residual blocks, transposed convolutions back, and a
//! residual output J = x' + Δ. Loss: SmoothL1(J, clean) + 0.3·SmoothL1(m, m_target).
//! No GAN, VGG or SSIM term (see docs/results.md).

use crate::error::FieldError;
use burn::module::{Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig};
use burn::nn::PaddingConfig2d;
use burn::tensor::activation::{relu, sigmoid};
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

/// Network widths and depths (saved as `config.json` in the model directory).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NetConfig {
    /// Channels of the attention branch.
    pub attention_width: usize,
    /// Residual blocks of the attention branch.
    pub attention_blocks: usize,
    /// Channels of the reconstruction branch's first stage (×2, ×4 below).
    pub recon_width: usize,
    /// Residual blocks at the reconstruction branch's lowest resolution.
    pub recon_blocks: usize,
    /// Initial α of the attention gate.
    pub alpha: f32,
    /// How the reconstruction branch forms the restored image (absent in models of
    /// ra6d ≤ 0.1: `residual`).
    #[serde(default = "Output::residual")]
    pub output: Output,
    /// Where the physics output's airlight comes from (absent: `learned`).
    #[serde(default = "Airlight::learned")]
    pub airlight: Airlight,
    /// What the physics output's transmission starts from (absent: `none`).
    #[serde(default)]
    pub transmission_prior: TransmissionPrior,
}

/// The physics output's transmission: learned outright, or as a correction to a
/// classical estimate.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TransmissionPrior {
    /// t̂ = 0.05 + 0.95·σ(head).
    #[default]
    None,
    /// t̂ = 0.05 + 0.95·σ(logit((t_dcp − 0.05)/0.95) + head): the dark channel prior's
    /// guided-filtered transmission (DCP's defaults, under the same airlight, t_dcp
    /// clamped to [0.1, 0.999] as DCP's t0) corrected by the network. The head and the
    /// residual start at zero, so that an untrained network is exactly DCP and training
    /// learns where the prior fails (bright objects, sky, dense haze) instead of
    /// re-learning haze removal from rendered images.
    DarkChannel,
}

/// The airlight of the physics output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Airlight {
    /// Three values from the deepest features (a 1×1 convolution of their global mean).
    Learned,
    /// The dark channel prior's rule on the whole input image (as DehazeNet, Cai et al.
    /// 2016, pairs a learned transmission with a classical airlight): the network only
    /// has to learn the transmission, which depends on local haze cues, not on the
    /// scene's overall colour.
    DarkChannel,
}

impl Airlight {
    fn learned() -> Airlight {
        Airlight::Learned
    }
}

/// The restored image's form.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Output {
    /// J = x' + Δ: the gated input plus a learned residual.
    Residual,
    /// J = (x − A)/t̂ + A + Δ: the scattering model inverted with a learned transmission
    /// map t̂ ∈ [0.05, 1] and a learned global airlight A (3 values from the deepest
    /// features), plus a learned residual. The haze is removed by the formula, as DCP
    /// does, so that it transfers to image content the network has not seen.
    Physics,
}

impl Output {
    fn residual() -> Output {
        Output::Residual
    }
}

impl Default for NetConfig {
    fn default() -> Self {
        NetConfig {
            attention_width: 16,
            attention_blocks: 3,
            recon_width: 16,
            recon_blocks: 2,
            alpha: 0.25,
            output: Output::Physics,
            airlight: Airlight::DarkChannel,
            transmission_prior: TransmissionPrior::DarkChannel,
        }
    }
}

/// A convolution whose weights and bias start at zero.
fn zero_conv(cin: usize, cout: usize, k: usize, dev: &Device) -> Conv2d {
    let p = k / 2;
    Conv2dConfig::new([cin, cout], [k, k])
        .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
        .with_initializer(burn::nn::Initializer::Zeros)
        .init(dev)
}

fn conv(cin: usize, cout: usize, k: usize, dilation: usize, stride: usize, dev: &Device) -> Conv2d {
    let p = dilation * (k / 2);
    Conv2dConfig::new([cin, cout], [k, k])
        .with_stride([stride, stride])
        .with_dilation([dilation, dilation])
        .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
        .init(dev)
}

/// Residual block with channel and dilated spatial attention.
#[derive(Module, Debug)]
pub struct AttnBlock {
    c1: Conv2d,
    c2: Conv2d,
    ca1: Conv2d,
    ca2: Conv2d,
    sa: Vec<Conv2d>,
    sa_out: Conv2d,
}

impl AttnBlock {
    fn new(c: usize, dev: &Device) -> Self {
        AttnBlock {
            c1: conv(c, c, 3, 1, 1, dev),
            c2: conv(c, c, 3, 1, 1, dev),
            ca1: conv(c, (c / 4).max(1), 1, 1, 1, dev),
            ca2: conv((c / 4).max(1), c, 1, 1, 1, dev),
            sa: (1..=3).map(|d| conv(c, 1, 3, d, 1, dev)).collect(),
            sa_out: conv(3, 1, 1, 1, 1, dev),
        }
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let [b, c, h, w] = x.dims();
        let y = self.c2.forward(relu(self.c1.forward(x.clone())));
        let pooled = y.clone().mean_dim(2).mean_dim(3);
        let ca = sigmoid(self.ca2.forward(relu(self.ca1.forward(pooled))));
        let y = y * ca.expand([b, c, h, w]);
        let sa: Vec<Tensor<4>> = self.sa.iter().map(|s| s.forward(y.clone())).collect();
        let sa = sigmoid(self.sa_out.forward(Tensor::cat(sa, 1)));
        x + y * sa.expand([b, c, h, w])
    }
}

/// The dehazing network.
#[derive(Module, Debug)]
pub struct DehazeNet {
    a_head: Conv2d,
    a_blocks: Vec<AttnBlock>,
    a_tail: Conv2d,
    alpha: Param<Tensor<1>>,
    r_in: Conv2d,
    r_down1: Conv2d,
    r_down2: Conv2d,
    r_blocks: Vec<AttnBlock>,
    r_up1: ConvTranspose2d,
    r_up2: ConvTranspose2d,
    r_out: Conv2d,
    /// Transmission head (physics output): full-resolution features → t̂.
    r_trans: Option<Conv2d>,
    /// Airlight head (physics output): pooled deepest features → A.
    r_air: Option<Conv2d>,
}

/// Output of [`DehazeNet::forward`].
#[derive(Debug, Clone)]
pub struct NetOutput {
    /// Restored image [B, 3, H, W] in (about) [0, 1].
    pub restored: Tensor<4>,
    /// Attention map [B, 1, H, W] in [0, 1].
    pub attention: Tensor<4>,
    /// The physics output's transmission map t̂ [B, 1, H, W] (None: residual output).
    pub transmission: Option<Tensor<4>>,
    /// A transmission-prior model's correction of the prior's logit [B, 1, H, W].
    pub correction: Option<Tensor<4>>,
}

impl DehazeNet {
    /// A freshly initialised network on `dev`.
    pub fn new(cfg: &NetConfig, dev: &Device) -> Self {
        let (a, r) = (cfg.attention_width, cfg.recon_width);
        let prior = cfg.output == Output::Physics
            && cfg.transmission_prior == TransmissionPrior::DarkChannel;
        let up = |cin: usize, cout: usize| {
            ConvTranspose2dConfig::new([cin, cout], [4, 4])
                .with_stride([2, 2])
                .with_padding([1, 1])
                .init(dev)
        };
        DehazeNet {
            a_head: conv(3, a, 7, 1, 1, dev),
            a_blocks: (0..cfg.attention_blocks)
                .map(|_| AttnBlock::new(a, dev))
                .collect(),
            a_tail: conv(a, 1, 7, 1, 1, dev),
            alpha: Param::from_tensor(Tensor::from_data(
                TensorData::new(vec![cfg.alpha], [1]),
                dev,
            )),
            r_in: conv(3, r, 3, 1, 1, dev),
            r_down1: conv(r, 2 * r, 3, 1, 2, dev),
            r_down2: conv(2 * r, 4 * r, 3, 1, 2, dev),
            r_blocks: (0..cfg.recon_blocks)
                .map(|_| AttnBlock::new(4 * r, dev))
                .collect(),
            r_up1: up(4 * r, 2 * r),
            r_up2: up(2 * r, r),
            r_out: if prior {
                zero_conv(r, 3, 3, dev)
            } else {
                conv(r, 3, 3, 1, 1, dev)
            },
            r_trans: (cfg.output == Output::Physics).then(|| {
                if prior {
                    zero_conv(r, 1, 3, dev)
                } else {
                    conv(r, 1, 3, 1, 1, dev)
                }
            }),
            r_air: (cfg.output == Output::Physics && cfg.airlight == Airlight::Learned)
                .then(|| conv(4 * r, 3, 1, 1, 1, dev)),
        }
    }

    /// Runs the network on hazy images [B, 3, H, W] in [0, 1]; H and W divisible by 4.
    /// `airlight` [B, 3, 1, 1]: a dark-channel model's airlight (white when absent);
    /// `prior` [B, 1, H, W]: a transmission-prior model's classical transmission (none:
    /// 0.525, the middle of the range).
    pub fn forward(
        &self,
        x: Tensor<4>,
        airlight: Option<Tensor<4>>,
        prior: Option<Tensor<4>>,
    ) -> NetOutput {
        let [b, _, h, w] = x.dims();
        let mut y = relu(self.a_head.forward(x.clone()));
        for blk in &self.a_blocks {
            y = blk.forward(y);
        }
        let m = sigmoid(self.a_tail.forward(y));
        let alpha = self.alpha.val().reshape([1, 1, 1, 1]).expand([b, 3, h, w]);
        let m3 = m.clone().expand([b, 3, h, w]);
        let gated = alpha.clone() * m3 * x.clone() + (alpha.neg() + 1.0) * x.clone();
        let e0 = relu(self.r_in.forward(gated.clone()));
        let e1 = relu(self.r_down1.forward(e0.clone()));
        let mut z = relu(self.r_down2.forward(e1.clone()));
        for blk in &self.r_blocks {
            z = blk.forward(z);
        }
        let pooled = z.clone().mean_dim(2).mean_dim(3);
        let u1 = relu(self.r_up1.forward(z)) + e1;
        let u2 = relu(self.r_up2.forward(u1)) + e0;
        let delta = self.r_out.forward(u2.clone());
        let mut transmission = None;
        let mut correction = None;
        let restored = match &self.r_trans {
            Some(tc) => {
                let head = tc.forward(u2);
                let head = match prior {
                    Some(tp) => {
                        correction = Some(head.clone());
                        let q = (tp.clamp(0.1, 0.999) - 0.05) / 0.95;
                        head + (q.clone() / (q.neg() + 1.0)).log()
                    }
                    None => head,
                };
                let t = sigmoid(head) * 0.95 + 0.05;
                transmission = Some(t.clone());
                let a = match (&self.r_air, airlight) {
                    (Some(ac), _) => sigmoid(ac.forward(pooled)),
                    (None, Some(a)) => a,
                    // no airlight given to a dark-channel model: white
                    (None, None) => Tensor::ones([b, 3, 1, 1], &x.device()),
                }
                .expand([b, 3, h, w]);
                (x - a.clone()) / t.expand([b, 3, h, w]) + a + delta
            }
            None => gated + delta,
        };
        NetOutput {
            restored,
            attention: m,
            transmission,
            correction,
        }
    }
}

/// Training settings of `ra6d train-dehaze`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Epochs.
    pub epochs: usize,
    /// Optimiser steps per epoch.
    pub steps_per_epoch: usize,
    /// Crops per step.
    pub batch: usize,
    /// Crop side (px, multiple of 4).
    pub crop: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Seed of the initialisation and the crops.
    pub seed: u64,
    /// Photometric and scale augmentation (absent in models of ra6d ≤ 0.1: none).
    #[serde(default = "Augment::none")]
    pub augment: Augment,
    /// Weight of SmoothL1(t̂, e^{−τ}) on pairs whose optical depth τ is on disk
    /// (`aerosol/optical_depth/`, from `synth`/`fog --write-optical-depth`); physics
    /// output only (absent: 0).
    #[serde(default)]
    pub transmission_weight: f64,
    /// Weight of the penalty mean(δ²) on a transmission-prior model's correction δ of
    /// the prior's logit: the network departs from the dark channel prior only where the
    /// training pairs consistently ask it to (absent: 0).
    #[serde(default)]
    pub prior_weight: f64,
    /// The learning rate over the run (absent: constant).
    #[serde(default)]
    pub lr_schedule: LrSchedule,
}

/// How the learning rate changes over a `train-dehaze` run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LrSchedule {
    /// `lr` throughout.
    #[default]
    Constant,
    /// Cosine decay from `lr` to 1 % of it at the last step (as `ra6d train`), so that
    /// the last epochs settle instead of jumping between checkpoints.
    Cosine,
}

impl LrSchedule {
    /// The rate at `step` of `total` for peak `lr`.
    pub fn at(self, lr: f64, step: usize, total: usize) -> f64 {
        match self {
            LrSchedule::Constant => lr,
            LrSchedule::Cosine => {
                let t = step as f64 / total.saturating_sub(1).max(1) as f64;
                let lo = 0.01 * lr;
                lo + 0.5 * (lr - lo) * (1.0 + (std::f64::consts::PI * t.min(1.0)).cos())
            }
        }
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            epochs: 8,
            steps_per_epoch: 60,
            batch: 4,
            crop: 128,
            lr: 1e-3,
            seed: 0,
            augment: Augment::default(),
            transmission_weight: 0.5,
            prior_weight: 0.01,
            lr_schedule: LrSchedule::Cosine,
        }
    }
}

/// Augmentation of the training crops. The photometric part is one camera response
/// applied to both halves of a pair (haze happens in the scene; the camera's exposure,
/// white balance and tone curve after it), sensor noise only to the hazy input (the
/// target stays clean); the scale part area-samples a crop from a region up to
/// 1/`min_scale` times larger, so that the network sees haze at the resolution the pose
/// pipeline dehazes at (1/4) as well as at full resolution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Augment {
    /// Exposure gain range (log-uniform).
    pub exposure: [f64; 2],
    /// Tone-curve exponent range (x ↦ x^g, uniform).
    pub gamma: [f64; 2],
    /// Per-channel white-balance gain range (uniform, each channel apart).
    pub white_balance: [f64; 2],
    /// Largest standard deviation of the Gaussian sensor noise on the hazy input (in
    /// [0, 1] units; drawn uniformly from [0, this] per crop).
    pub noise: f64,
    /// Smallest scale of a crop (1: crops at full resolution only), log-uniform.
    pub min_scale: f64,
    /// Mirror half of the crops left–right.
    pub flip: bool,
}

impl Augment {
    /// No augmentation (how models of ra6d ≤ 0.1 were trained).
    pub fn none() -> Self {
        Augment {
            exposure: [1.0, 1.0],
            gamma: [1.0, 1.0],
            white_balance: [1.0, 1.0],
            noise: 0.0,
            min_scale: 1.0,
            flip: false,
        }
    }

    /// Checks the ranges; the error names the field.
    pub fn check(&self) -> Result<(), FieldError> {
        for (n, [lo, hi]) in [
            ("exposure", self.exposure),
            ("gamma", self.gamma),
            ("white_balance", self.white_balance),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
                return Err(FieldError::new(
                    n,
                    format!("expected 0 < lo ≤ hi, got [{lo}, {hi}]"),
                ));
            }
        }
        if !(self.noise.is_finite() && (0.0..=0.5).contains(&self.noise)) {
            return Err(FieldError::new(
                "noise",
                format!("expected a value in [0, 0.5], got {}", self.noise),
            ));
        }
        if !(self.min_scale.is_finite() && self.min_scale > 0.0 && self.min_scale <= 1.0) {
            return Err(FieldError::new(
                "min_scale",
                format!("expected a value in (0, 1], got {}", self.min_scale),
            ));
        }
        Ok(())
    }
}

impl Default for Augment {
    fn default() -> Self {
        Augment {
            exposure: [0.6, 1.6],
            gamma: [0.7, 1.45],
            white_balance: [0.85, 1.15],
            noise: 0.02,
            min_scale: 0.25,
            flip: true,
        }
    }
}

/// What a model directory's `config.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    /// `ra6d-dehaze-net`.
    pub kind: String,
    /// Architecture.
    pub net: NetConfig,
    /// Training settings.
    pub train: TrainConfig,
    /// Training data (dataset folder and split) and pairs used.
    pub data: String,
    /// Epochs completed.
    pub epochs_done: usize,
    /// Mean loss of each completed epoch.
    pub losses: Vec<f64>,
}

/// One training pair in memory: hazy and clean RGB (u8, interleaved) and the target map
/// quantised to u8.
struct Pair {
    w: usize,
    h: usize,
    hazy: Vec<u8>,
    clean: Vec<u8>,
    target: Vec<u8>,
    /// The hazy frame's dark-channel airlight.
    air: [f32; 3],
    /// The true transmission e^{−τ} quantised to u8, where the optical depth is on disk.
    trans: Option<Vec<u8>>,
}

/// One camera response drawn for a crop: per-channel gain, then the tone exponent.
struct Response {
    gain: [f32; 3],
    gamma: f32,
    noise: f32,
}

impl Response {
    fn draw(a: &Augment, rng: &mut impl rand::Rng) -> Response {
        let u = |rng: &mut dyn rand::RngCore, r: [f64; 2]| -> f64 {
            if r[1] > r[0] {
                r[0] + (r[1] - r[0]) * rand::Rng::random::<f64>(rng)
            } else {
                r[0]
            }
        };
        let e = u(rng, [a.exposure[0].ln(), a.exposure[1].ln()]).exp();
        let gain = [0, 1, 2].map(|_| (e * u(rng, a.white_balance)) as f32);
        Response {
            gain,
            gamma: u(rng, a.gamma) as f32,
            noise: (a.noise * rng.random::<f64>()) as f32,
        }
    }

    fn apply(&self, x: f32, c: usize) -> f32 {
        let y = (x * self.gain[c]).clamp(0.0, 1.0);
        if self.gamma == 1.0 {
            y
        } else {
            y.powf(self.gamma)
        }
    }
}

/// A standard normal draw (Box–Muller).
fn gauss(rng: &mut impl rand::Rng) -> f32 {
    let u1: f64 = rng.random::<f64>().max(1e-12);
    let u2: f64 = rng.random();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

/// Area average of channel `ch` (of `nch`) of `img` over the source block of output
/// pixel (u, v) of a `c`×`c` crop taken from the `side`×`side` region at (u0, v0).
#[allow(clippy::too_many_arguments)]
fn area_sample(
    img: &[u8],
    w: usize,
    nch: usize,
    ch: usize,
    (u0, v0, side, c): (usize, usize, usize, usize),
    u: usize,
    v: usize,
    flip: bool,
) -> f32 {
    let uu = if flip { c - 1 - u } else { u };
    let (a0, a1) = (uu * side / c, ((uu + 1) * side / c).max(uu * side / c + 1));
    let (b0, b1) = (v * side / c, ((v + 1) * side / c).max(v * side / c + 1));
    let mut s = 0u32;
    for y in b0..b1 {
        for x in a0..a1 {
            s += u32::from(img[((v0 + y) * w + u0 + x) * nch + ch]);
        }
    }
    s as f32 / ((a1 - a0) * (b1 - b0)) as f32 / 255.0
}

fn crops(
    sources: &[Vec<Pair>],
    cfg: &TrainConfig,
    with_prior: bool,
    rng: &mut impl rand::Rng,
    dev: &Device,
) -> Crops {
    let (b, c) = (cfg.batch, cfg.crop);
    let a = &cfg.augment;
    let mut air = Vec::with_capacity(b * 3);
    let (mut tr, mut tw) = (Vec::with_capacity(b * c * c), Vec::with_capacity(b));
    let (mut x, mut y, mut m) = (
        Vec::with_capacity(b * 3 * c * c),
        Vec::with_capacity(b * 3 * c * c),
        Vec::with_capacity(b * c * c),
    );
    for _ in 0..b {
        // every source (dataset) equally often, then a pair of it
        let pairs = &sources[rng.random_range(0..sources.len())];
        let p = &pairs[rng.random_range(0..pairs.len())];
        let max_side = p.w.min(p.h);
        let scale = if a.min_scale < 1.0 {
            let lo = a.min_scale.max(c as f64 / max_side as f64);
            // log-uniform in [lo, 1]
            (lo.ln() * (1.0 - rng.random::<f64>())).exp()
        } else {
            1.0
        };
        let side = ((c as f64 / scale).round() as usize).clamp(c, max_side);
        let (u0, v0) = (
            rng.random_range(0..=p.w - side),
            rng.random_range(0..=p.h - side),
        );
        let flip = a.flip && rng.random::<bool>();
        let r = Response::draw(a, rng);
        // the frame's airlight through the crop's camera response (pointwise)
        air.extend((0..3).map(|ch| r.apply(p.air[ch], ch)));
        let geo = (u0, v0, side, c);
        for ch in 0..3 {
            for v in 0..c {
                for u in 0..c {
                    let h = area_sample(&p.hazy, p.w, 3, ch, geo, u, v, flip);
                    let n = if r.noise > 0.0 {
                        r.noise * gauss(rng)
                    } else {
                        0.0
                    };
                    x.push((r.apply(h, ch) + n).clamp(0.0, 1.0));
                }
            }
        }
        for ch in 0..3 {
            for v in 0..c {
                for u in 0..c {
                    y.push(r.apply(area_sample(&p.clean, p.w, 3, ch, geo, u, v, flip), ch));
                }
            }
        }
        for v in 0..c {
            for u in 0..c {
                m.push(area_sample(&p.target, p.w, 1, 0, geo, u, v, flip));
                tr.push(
                    p.trans
                        .as_ref()
                        .map_or(1.0, |t| area_sample(t, p.w, 1, 0, geo, u, v, flip)),
                );
            }
        }
        tw.push(if p.trans.is_some() { 1.0f32 } else { 0.0 });
    }
    let t = |v: Vec<f32>, ch: usize| Tensor::<4>::from_data(TensorData::new(v, [b, ch, c, c]), dev);
    let prior = with_prior.then(|| {
        let plane = c * c;
        let mut tp = Vec::with_capacity(b * plane);
        for k in 0..b {
            let xs = &x[k * 3 * plane..(k + 1) * 3 * plane];
            let px: Vec<[f32; 3]> = (0..plane)
                .map(|i| [xs[i], xs[plane + i], xs[2 * plane + i]])
                .collect();
            let a = [air[3 * k], air[3 * k + 1], air[3 * k + 2]];
            tp.extend(super::priors::dcp_transmission_given(
                &px,
                c,
                c,
                a,
                &super::priors::DcpParams::default(),
            ));
        }
        t(tp, 1)
    });
    let air = Tensor::<4>::from_data(TensorData::new(air, [b, 3, 1, 1]), dev);
    let has_t = tw.iter().any(|w| *w > 0.0);
    Crops {
        hazy: t(x, 3),
        clean: t(y, 3),
        target: t(m, 1),
        airlight: air,
        prior,
        transmission: has_t.then(|| {
            (
                t(tr, 1),
                Tensor::<4>::from_data(TensorData::new(tw, [b, 1, 1, 1]), dev),
            )
        }),
    }
}

/// One training batch.
struct Crops {
    hazy: Tensor<4>,
    clean: Tensor<4>,
    target: Tensor<4>,
    airlight: Tensor<4>,
    /// The classical transmission of a transmission-prior model.
    prior: Option<Tensor<4>>,
    /// True transmission and a per-crop weight (1 where the pair has it), when any has.
    transmission: Option<(Tensor<4>, Tensor<4>)>,
}

/// The clean/aerosol pairs of one split of a dataset, at least `crop` px on each side.
fn load_pairs(ds: &crate::dataset::Dataset, split: &str, crop: usize) -> crate::Result<Vec<Pair>> {
    use crate::dataset::Condition;
    let frames = ds.frames(split, &[])?;
    let mut pairs = Vec::new();
    for f in &frames {
        let hazy_path = f.scene.rgb_path(Condition::Aerosol, f.im_id);
        let clean_path = f.scene.rgb_path(Condition::Clean, f.im_id);
        if !clean_path.exists() || !hazy_path.exists() {
            continue;
        }
        let hazy = crate::io::png::read_rgb(&hazy_path)?;
        let clean = crate::io::png::read_rgb(&clean_path)?;
        if clean.size() != hazy.size() || hazy.width() < crop || hazy.height() < crop {
            continue;
        }
        let target = super::target(&clean, &hazy)
            .data()
            .iter()
            .map(|v| (v * 255.0).round() as u8)
            .collect();
        let air = super::priors::dark_channel_airlight(&hazy);
        let tau_path = f
            .scene
            .dir
            .join("aerosol")
            .join("optical_depth")
            .join(format!("{:06}.exr", f.im_id));
        let trans = if tau_path.exists() {
            let tau = crate::io::exr::read_float_map(&tau_path)?;
            if tau.size() != hazy.size() {
                return Err(crate::Error::invalid(
                    &tau_path,
                    "size",
                    format!("optical depth is {}, the frame {}", tau.size(), hazy.size()),
                ));
            }
            Some(
                tau.data()
                    .iter()
                    .map(|t| ((-t.max(0.0)).exp() * 255.0).round() as u8)
                    .collect(),
            )
        } else {
            None
        };
        pairs.push(Pair {
            w: hazy.width(),
            h: hazy.height(),
            air,
            trans,
            hazy: hazy.into_vec(),
            clean: clean.into_vec(),
            target,
        });
    }
    if pairs.is_empty() {
        return Err(crate::Error::invalid(
            ds.root.join(split),
            "pairs",
            format!("no clean/aerosol pairs at least {crop}×{crop} to train on"),
        ));
    }
    Ok(pairs)
}

/// Trains the network on the pairs of every (dataset, split) in `sources` (each source
/// drawn equally often) and writes `out/{config.json, model.safetensors, train_log.csv}`
/// after every epoch. `init`: a model directory to start from (fine-tuning; its
/// architecture replaces `net_cfg`). `log` receives (epoch, mean loss).
pub fn train(
    sources: &[(&crate::dataset::Dataset, &str)],
    net_cfg: &NetConfig,
    cfg: &TrainConfig,
    init: Option<&std::path::Path>,
    out: &std::path::Path,
    log: &dyn Fn(usize, f64),
) -> crate::Result<ModelInfo> {
    use burn::optim::{AdamConfig, GradientsParams};
    use rand::SeedableRng;
    let checks = [
        (
            "crop",
            cfg.crop > 0 && cfg.crop % 4 == 0,
            "expected a positive multiple of 4",
        ),
        ("batch", cfg.batch > 0, "expected at least 1"),
        ("epochs", cfg.epochs > 0, "expected at least 1"),
        (
            "steps_per_epoch",
            cfg.steps_per_epoch > 0,
            "expected at least 1",
        ),
    ];
    if let Some((name, _, want)) = checks.iter().find(|c| !c.1) {
        return Err(crate::Error::setting(*name, *want));
    }
    cfg.augment
        .check()
        .map_err(|e| crate::Error::setting("augment_params", e.to_string()))?;
    for (ds, split) in sources {
        ds.require_pairs(
            split,
            "the dehazing network learns to restore each aerosol frame to its clean twin",
        )?;
    }
    if !(cfg.prior_weight.is_finite() && cfg.prior_weight >= 0.0) {
        return Err(crate::Error::setting(
            "prior_weight",
            format!("expected a number ≥ 0, got {}", cfg.prior_weight),
        ));
    }
    if !(cfg.transmission_weight.is_finite() && cfg.transmission_weight >= 0.0) {
        return Err(crate::Error::setting(
            "transmission_weight",
            format!("expected a number ≥ 0, got {}", cfg.transmission_weight),
        ));
    }
    if sources.is_empty() {
        return Err(crate::Error::setting("dataset", "no dataset given"));
    }
    let mut data = Vec::new();
    let mut described = Vec::new();
    for (ds, split) in sources {
        let pairs = load_pairs(ds, split, cfg.crop)?;
        described.push(format!(
            "{} split {split}, {} pairs",
            ds.root.display(),
            pairs.len()
        ));
        data.push(pairs);
    }
    let base = Device::flex();
    base.seed(cfg.seed);
    let dev = base.clone().autodiff();
    let (net_cfg, mut net, start) = match init {
        None => (
            net_cfg.clone(),
            DehazeNet::new(net_cfg, &dev),
            String::new(),
        ),
        Some(dir) => {
            let (info, net) = load_net(dir, &dev)?;
            (
                info.net,
                net,
                format!("; fine-tuned from {}", dir.display()),
            )
        }
    };
    let net_cfg = &net_cfg;
    let with_prior = net_cfg.output == Output::Physics
        && net_cfg.transmission_prior == TransmissionPrior::DarkChannel;
    let mut optim = AdamConfig::new().init();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed);
    let loss_fn = burn::nn::loss::SmoothL1LossConfig::new().init();
    let mut info = ModelInfo {
        kind: "ra6d-dehaze-net".into(),
        net: net_cfg.clone(),
        train: cfg.clone(),
        data: described.join("; ") + &start,
        epochs_done: 0,
        losses: Vec::new(),
    };
    let mut csv = String::from("epoch,loss\n");
    let steps_total = cfg.epochs * cfg.steps_per_epoch;
    for epoch in 0..cfg.epochs {
        let mut total = 0.0;
        for step in 0..cfg.steps_per_epoch {
            let cr = crops(&data, cfg, with_prior, &mut rng, &dev);
            let o = net.forward(cr.hazy, Some(cr.airlight), cr.prior);
            let mut loss = loss_fn.forward(o.restored, cr.clean).mean()
                + loss_fn.forward(o.attention, cr.target).mean() * 0.3;
            if let Some(d) = o.correction {
                if cfg.prior_weight > 0.0 {
                    loss = loss + (d.clone() * d).mean() * cfg.prior_weight;
                }
            }
            if let (Some(t_hat), Some((t_true, wt))) = (o.transmission, cr.transmission) {
                if cfg.transmission_weight > 0.0 {
                    let [bb, _, hh, ww] = t_hat.dims();
                    let l = loss_fn.forward(t_hat, t_true) * wt.expand([bb, 1, hh, ww]);
                    loss = loss + l.mean() * cfg.transmission_weight;
                }
            }
            total += f64::from(loss.clone().into_scalar::<f32>());
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            let lr = cfg
                .lr_schedule
                .at(cfg.lr, epoch * cfg.steps_per_epoch + step, steps_total);
            net = optim.step(lr, net, grads);
        }
        let mean = total / cfg.steps_per_epoch as f64;
        info.epochs_done = epoch + 1;
        info.losses.push(mean);
        csv.push_str(&format!("{},{mean}\n", epoch + 1));
        log(epoch + 1, mean);
        // checkpoint: weights (written to a temp name, then renamed), config, log
        std::fs::create_dir_all(out).map_err(|e| crate::Error::io(out, e))?;
        crate::io::write_safetensors_atomic(&out.join("model.safetensors"), &net.valid())?;
        let cfg_json =
            serde_json::to_string_pretty(&info).map_err(|source| crate::Error::Json {
                path: out.join("config.json"),
                source,
            })?;
        crate::io::write_bytes_atomic(&out.join("config.json"), (cfg_json + "\n").as_bytes())?;
        crate::io::write_bytes_atomic(&out.join("train_log.csv"), csv.as_bytes())?;
    }
    Ok(info)
}

/// Reads a model directory (`config.json`, `model.safetensors`) onto `dev`.
fn load_net(dir: &std::path::Path, dev: &Device) -> crate::Result<(ModelInfo, DehazeNet)> {
    let config = dir.join("config.json");
    if let Some(e) = crate::io::wrong_model_kind(&config, "ra6d-dehaze-net") {
        return Err(e);
    }
    let info: ModelInfo = crate::dataset::bop::read_json(&config)?;
    let mut net = DehazeNet::new(&info.net, dev);
    crate::io::read_safetensors_into(&dir.join("model.safetensors"), &mut net)?;
    Ok((info, net))
}

/// A trained network ready for inference.
pub struct Dehazer {
    net: DehazeNet,
    dev: Device,
    /// The model's `config.json`.
    pub info: ModelInfo,
    /// FNV-1a 64 of the weights file and the architecture: what the restorations of
    /// [`super::cache::DehazeCache`] are keyed by.
    pub fingerprint: u64,
}

impl std::fmt::Debug for Dehazer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Dehazer").field("info", &self.info).finish()
    }
}

impl Dehazer {
    /// Loads `dir/config.json` and `dir/model.safetensors`.
    pub fn load(dir: &std::path::Path) -> crate::Result<Dehazer> {
        let dev = Device::flex();
        let (info, net) = load_net(dir, &dev)?;
        let mut bytes = crate::io::read_bytes(&dir.join("model.safetensors"))?;
        bytes.extend_from_slice(
            serde_json::to_string(&info.net)
                .unwrap_or_default()
                .as_bytes(),
        );
        let fingerprint = crate::io::fnv1a64(&bytes);
        Ok(Dehazer {
            net,
            dev,
            info,
            fingerprint,
        })
    }

    /// Restores one image: restored RGB and attention map. The image is padded by edge
    /// replication to a multiple of 4 and cropped back.
    pub fn run(&self, img: &crate::image::RgbImage) -> super::Dehazed {
        self.restore(img, false).dehazed
    }

    /// [`Dehazer::run`], keeping what a finer image of the same frame can be restored
    /// with ([`Coarse::finer`]): the physics output's transmission, airlight and residual.
    pub fn run_coarse(&self, img: &crate::image::RgbImage) -> Coarse {
        self.restore(img, true)
    }

    /// The restoration, and with `keep_parts` its physics parts.
    fn restore(&self, img: &crate::image::RgbImage, keep_parts: bool) -> Coarse {
        let (w, h) = (img.width(), img.height());
        let (pw, ph) = (w.div_ceil(4) * 4, h.div_ceil(4) * 4);
        let mut x = vec![0f32; 3 * pw * ph];
        for c in 0..3 {
            for v in 0..ph {
                for u in 0..pw {
                    x[(c * ph + v) * pw + u] =
                        f32::from(img.pixel(u.min(w - 1), v.min(h - 1))[c]) / 255.0;
                }
            }
        }
        let input = if keep_parts { x.clone() } else { Vec::new() };
        let t = Tensor::<4>::from_data(TensorData::new(x, [1, 3, ph, pw]), &self.dev);
        let physics = self.info.net.output == Output::Physics;
        let a = super::priors::dark_channel_airlight(img);
        let given_air = physics && self.info.net.airlight == Airlight::DarkChannel;
        let air = given_air
            .then(|| Tensor::<4>::from_data(TensorData::new(a.to_vec(), [1, 3, 1, 1]), &self.dev));
        let prior = (physics && self.info.net.transmission_prior == TransmissionPrior::DarkChannel)
            .then(|| {
                let tp = super::priors::dcp_transmission_given(
                    &super::priors::to_unit(img),
                    w,
                    h,
                    a,
                    &super::priors::DcpParams::default(),
                );
                let padded: Vec<f32> = (0..ph)
                    .flat_map(|v| (0..pw).map(move |u| (u.min(w - 1), v.min(h - 1))))
                    .map(|(u, v)| tp[v * w + u])
                    .collect();
                Tensor::<4>::from_data(TensorData::new(padded, [1, 1, ph, pw]), &self.dev)
            });
        let o = self.net.forward(t, air, prior);
        let host = |t: Tensor<4>| -> Vec<f32> {
            t.into_data()
                .convert::<f32>()
                .try_into_vec::<f32>()
                .unwrap_or_default()
        };
        let r = host(o.restored);
        let m = host(o.attention);
        let tr = o.transmission.filter(|_| keep_parts).map(host);
        let size = img.size();
        let mut restored = crate::image::RgbImage::new(size);
        let mut attention = crate::image::FloatMap::new(size);
        let ok = r.len() == 3 * pw * ph && m.len() == pw * ph;
        if ok {
            for v in 0..h {
                for u in 0..w {
                    let p = restored.pixel_mut(u, v);
                    for c in 0..3 {
                        p[c] = (r[(c * ph + v) * pw + u].clamp(0.0, 1.0) * 255.0).round() as u8;
                    }
                    attention.set(u, v, m[v * pw + u].clamp(0.0, 1.0));
                }
            }
        }
        // the physics parts: J = (I − A) / t̂ + A + δ, so δ = J − (I − A) / t̂ − A
        let parts = match tr {
            Some(tr) if ok && given_air && tr.len() == pw * ph => {
                let mut transmission = crate::image::FloatMap::new(size);
                let mut residual = [(); 3].map(|_| crate::image::FloatMap::new(size));
                for v in 0..h {
                    for u in 0..w {
                        let tv = tr[v * pw + u];
                        transmission.set(u, v, tv);
                        for (c, res) in residual.iter_mut().enumerate() {
                            let i = (c * ph + v) * pw + u;
                            res.set(u, v, r[i] - (input[i] - a[c]) / tv - a[c]);
                        }
                    }
                }
                Some(Parts {
                    transmission,
                    residual,
                })
            }
            _ => None,
        };
        Coarse {
            dehazed: super::Dehazed {
                restored,
                attention,
                airlight: [0.0; 3],
            },
            airlight: a,
            parts,
        }
    }
}

/// A restoration at a coarse scale, and what restores the same frame at a finer one.
#[derive(Debug, Clone)]
pub struct Coarse {
    /// The restoration at the coarse scale.
    pub dehazed: super::Dehazed,
    airlight: [f32; 3],
    parts: Option<Parts>,
}

/// The physics output's smooth parts at the coarse scale.
#[derive(Debug, Clone)]
struct Parts {
    transmission: crate::image::FloatMap,
    residual: [crate::image::FloatMap; 3],
}

/// Where the centre of pixel `(u, v)` of an image `f` times finer falls on a `w × h` map
/// (pixel centres aligned, edges clamped): the corners and weights of a bilinear sample,
/// computed once for the several maps sampled there.
struct Bilinear {
    x: [usize; 2],
    y: [usize; 2],
    ax: f32,
    ay: f32,
}

impl Bilinear {
    fn at(w: usize, h: usize, f: f32, u: usize, v: usize) -> Self {
        let x = ((u as f32 + 0.5) / f - 0.5).clamp(0.0, (w - 1) as f32);
        let y = ((v as f32 + 0.5) / f - 0.5).clamp(0.0, (h - 1) as f32);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        Bilinear {
            x: [x0, (x0 + 1).min(w - 1)],
            y: [y0, (y0 + 1).min(h - 1)],
            ax: x - x0 as f32,
            ay: y - y0 as f32,
        }
    }

    fn sample(&self, map: &crate::image::FloatMap) -> f32 {
        let row = |y| map.get(self.x[0], y) * (1.0 - self.ax) + map.get(self.x[1], y) * self.ax;
        row(self.y[0]) * (1.0 - self.ay) + row(self.y[1]) * self.ay
    }
}

impl Coarse {
    /// The same frame restored at a finer scale, without another pass of the network:
    /// `fine` is the frame at an integer multiple of the coarse image's size; its pixels
    /// are restored with the coarse pass's transmission and residual (both smooth in a
    /// medium) sampled bilinearly, and the same airlight: J = (I − A) / t̂ + A + δ. The
    /// attention is the coarse map's, sampled the same way. `None` when the model's
    /// output is not the physics one with a given airlight, or the sizes are not an
    /// integer multiple.
    pub fn finer(&self, fine: &crate::image::RgbImage) -> Option<super::Dehazed> {
        let parts = self.parts.as_ref()?;
        let (cw, ch) = (
            self.dehazed.restored.width(),
            self.dehazed.restored.height(),
        );
        let f = fine.width().checked_div(cw).unwrap_or(0);
        if f == 0 || fine.width() != cw * f || fine.height() != ch * f {
            return None;
        }
        let ff = f as f32;
        let size = fine.size();
        let mut restored = crate::image::RgbImage::new(size);
        let mut attention = crate::image::FloatMap::new(size);
        for v in 0..fine.height() {
            for u in 0..fine.width() {
                let at = Bilinear::at(cw, ch, ff, u, v);
                let t = at.sample(&parts.transmission);
                let src: [u8; 3] = [0, 1, 2].map(|c| fine.pixel(u, v)[c]);
                let p = restored.pixel_mut(u, v);
                for c in 0..3 {
                    let a = self.airlight[c];
                    let d = at.sample(&parts.residual[c]);
                    let j = (f32::from(src[c]) / 255.0 - a) / t + a + d;
                    p[c] = (j.clamp(0.0, 1.0) * 255.0).round() as u8;
                }
                attention.set(u, v, at.sample(&self.dehazed.attention).clamp(0.0, 1.0));
            }
        }
        Some(super::Dehazed {
            restored,
            attention,
            airlight: [0.0; 3],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::optim::{AdamConfig, GradientsParams};

    fn tiny() -> NetConfig {
        NetConfig {
            attention_width: 4,
            attention_blocks: 1,
            recon_width: 4,
            recon_blocks: 1,
            alpha: 0.25,
            output: Output::Physics,
            airlight: Airlight::Learned,
            transmission_prior: TransmissionPrior::None,
        }
    }

    fn batch(dev: &Device, seed: u64) -> (Tensor<4>, Tensor<4>, Tensor<4>) {
        let n = 2 * 16 * 24;
        let v = |k: u64, len: usize| -> Vec<f32> {
            (0..len as u64)
                .map(|i| crate::seed::unit(crate::seed::hash(seed + k, &[i])) as f32)
                .collect()
        };
        let clean = v(1, 3 * n);
        let m = v(2, n);
        // hazy = clean·(1 − m) + 0.9·m, per pixel, all channels
        let hazy: Vec<f32> = clean
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let (b, rest) = (i / (3 * 16 * 24), i % (16 * 24));
                let mm = m[b * 16 * 24 + rest];
                c * (1.0 - mm) + 0.9 * mm
            })
            .collect();
        let t =
            |d: Vec<f32>, c: usize| Tensor::<4>::from_data(TensorData::new(d, [2, c, 16, 24]), dev);
        (t(hazy, 3), t(clean, 3), t(m, 1))
    }

    #[test]
    fn shapes_and_ranges() {
        let dev = Device::flex();
        let net = DehazeNet::new(&tiny(), &dev);
        let (x, _, _) = batch(&dev, 0);
        let o = net.forward(x, None, None);
        assert_eq!(o.restored.dims(), [2, 3, 16, 24]);
        assert_eq!(o.attention.dims(), [2, 1, 16, 24]);
        let m: Vec<f32> = o
            .attention
            .into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .unwrap();
        assert!(m.iter().all(|v| (0.0..=1.0).contains(v)));
    }

    #[test]
    fn training_steps_reduce_the_loss() {
        let base = Device::flex();
        base.seed(3);
        let dev = base.autodiff();
        let mut net = DehazeNet::new(&tiny(), &dev);
        let mut optim = AdamConfig::new().init();
        let loss_fn = burn::nn::loss::SmoothL1LossConfig::new().init();
        let (x, y, m) = batch(&dev, 7);
        let mut first = 0.0;
        let mut last = 0.0;
        // initial weights come from the device's global generator, which tests running in
        // parallel share: the bound leaves room for any draw
        for step in 0..100 {
            let o = net.forward(x.clone(), None, None);
            let loss = loss_fn.forward(o.restored, y.clone()).mean()
                + loss_fn.forward(o.attention, m.clone()).mean() * 0.3;
            let l = f64::from(loss.clone().into_scalar::<f32>());
            if step == 0 {
                first = l;
            }
            last = l;
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = optim.step(1e-2, net, grads);
        }
        eprintln!("training test: loss {first} -> {last}");
        assert!(last < 0.8 * first, "loss {first} → {last}");
    }

    /// A convolution that outputs the constant `value` whatever its input.
    fn constant(c: &Conv2d, value: f32, dev: &Device) -> Conv2d {
        let mut c = c.clone();
        c.weight = Param::from_tensor(Tensor::zeros(c.weight.val().dims(), dev));
        let n = c.weight.val().dims()[0];
        c.bias = Some(Param::from_tensor(Tensor::from_data(
            TensorData::new(vec![value; n], [n]),
            dev,
        )));
        c
    }

    #[test]
    fn physics_output_inverts_the_scattering_model() {
        // t̂ = 0.05 + 0.95·σ(b_t), A = σ(b_a), Δ = 0: J = (x − A)/t̂ + A exactly
        let dev = Device::flex();
        let mut net = DehazeNet::new(&tiny(), &dev);
        let logit = |p: f32| (p / (1.0 - p)).ln();
        let (t, a) = (0.05 + 0.95 * 0.4f32, 0.8f32);
        net.r_trans = net.r_trans.as_ref().map(|c| constant(c, logit(0.4), &dev));
        net.r_air = net.r_air.as_ref().map(|c| constant(c, logit(a), &dev));
        net.r_out = constant(&net.r_out, 0.0, &dev);
        let (x, _, _) = batch(&dev, 1);
        let xs: Vec<f32> = x
            .clone()
            .into_data()
            .convert::<f32>()
            .try_into_vec()
            .unwrap();
        let j: Vec<f32> = net
            .forward(x.clone(), None, None)
            .restored
            .into_data()
            .convert::<f32>()
            .try_into_vec()
            .unwrap();
        for (xi, ji) in xs.iter().zip(&j) {
            let want = (xi - a) / t + a;
            assert!((ji - want).abs() < 1e-5, "{ji} vs {want}");
        }
        // a residual model has no physics heads, and old configs read as residual
        let old: NetConfig = serde_json::from_str(
            r#"{"attention_width":4,"attention_blocks":1,"recon_width":4,"recon_blocks":1,"alpha":0.25}"#,
        )
        .unwrap();
        assert_eq!(old.output, Output::Residual);
        assert_eq!(old.airlight, Airlight::Learned);
        let r = DehazeNet::new(&old, &dev);
        assert!(r.r_trans.is_none() && r.r_air.is_none());
        // a dark-channel model takes the airlight it is given
        let cfg = NetConfig {
            airlight: Airlight::DarkChannel,
            ..tiny()
        };
        let mut dc = DehazeNet::new(&cfg, &dev);
        assert!(dc.r_air.is_none());
        dc.r_trans = dc.r_trans.as_ref().map(|c| constant(c, logit(0.4), &dev));
        dc.r_out = constant(&dc.r_out, 0.0, &dev);
        let given =
            Tensor::<4>::from_data(TensorData::new(vec![0.7f32, 0.8, 0.9], [1, 3, 1, 1]), &dev)
                .repeat_dim(0, 2);
        let j: Vec<f32> = dc
            .forward(x, Some(given), None)
            .restored
            .into_data()
            .convert::<f32>()
            .try_into_vec()
            .unwrap();
        let plane = 16 * 24;
        for (i, (xi, ji)) in xs.iter().zip(&j).enumerate() {
            let a = [0.7f32, 0.8, 0.9][(i / plane) % 3];
            assert!((ji - ((xi - a) / t + a)).abs() < 1e-5);
        }
    }

    #[test]
    fn cosine_schedule_runs_from_lr_to_one_percent() {
        let c = LrSchedule::Cosine;
        assert_eq!(c.at(0.5, 0, 101), 0.5);
        assert!((c.at(0.5, 100, 101) - 0.005).abs() < 1e-12);
        // halfway: the mean of the two ends
        assert!((c.at(0.5, 50, 101) - 0.2525).abs() < 1e-12);
        assert_eq!(LrSchedule::Constant.at(0.5, 70, 101), 0.5);
    }

    #[test]
    fn an_untrained_prior_model_is_the_dark_channel_prior() {
        // a hazy image: a smooth scene under a known transmission and airlight
        let (w, h) = (36usize, 28usize);
        let air = [0.85f32, 0.9, 0.95];
        let mut img = crate::image::RgbImage::new(crate::image::ImageSize::new(w, h));
        for v in 0..h {
            for u in 0..w {
                let t = 0.3 + 0.6 * u as f32 / (w - 1) as f32;
                let j = [
                    0.1 + 0.5 * ((u / 6 + v / 5) % 2) as f32,
                    0.2 + 0.3 * v as f32 / h as f32,
                    0.05,
                ];
                let p = img.pixel_mut(u, v);
                for c in 0..3 {
                    p[c] = ((j[c] * t + air[c] * (1.0 - t)) * 255.0).round() as u8;
                }
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let dev = Device::flex();
        let cfg = NetConfig {
            airlight: Airlight::DarkChannel,
            transmission_prior: TransmissionPrior::DarkChannel,
            ..tiny()
        };
        let info = ModelInfo {
            kind: "ra6d-dehaze-net".into(),
            net: cfg.clone(),
            train: TrainConfig::default(),
            data: String::new(),
            epochs_done: 0,
            losses: Vec::new(),
        };
        let net = DehazeNet::new(&cfg, &dev);
        crate::io::write_safetensors_atomic(&dir.path().join("model.safetensors"), &net).unwrap();
        std::fs::write(
            dir.path().join("config.json"),
            serde_json::to_string(&info).unwrap(),
        )
        .unwrap();
        let got = Dehazer::load(dir.path()).unwrap().run(&img);
        let want = super::super::priors::dcp(&img, &super::super::priors::DcpParams::default());
        // DCP's t is clamped at t0 = 0.1 as the prior is; they differ only above
        // t = 0.999 and by rounding of the 8-bit output
        let worst = got
            .restored
            .data()
            .iter()
            .zip(want.restored.data())
            .map(|(a, b)| (i16::from(*a) - i16::from(*b)).abs())
            .max()
            .unwrap();
        assert!(worst <= 1, "largest difference {worst} (8-bit)");
    }

    /// An untrained dehazer of `cfg`, in memory.
    fn dehazer(cfg: NetConfig) -> Dehazer {
        let dev = Device::flex();
        Dehazer {
            net: DehazeNet::new(&cfg, &dev),
            dev,
            info: ModelInfo {
                kind: "ra6d-dehaze-net".into(),
                net: cfg,
                train: TrainConfig::default(),
                data: String::new(),
                epochs_done: 0,
                losses: Vec::new(),
            },
            fingerprint: 0,
        }
    }

    /// A 20 × 16 image of smooth gradients and a checker.
    fn hazy(w: usize, h: usize) -> crate::image::RgbImage {
        let mut img = crate::image::RgbImage::new(crate::image::ImageSize::new(w, h));
        for v in 0..h {
            for u in 0..w {
                let p = img.pixel_mut(u, v);
                p[0] = (120 + 5 * u + 40 * ((u / 3 + v / 3) % 2)) as u8;
                p[1] = (150 + 4 * v) as u8;
                p[2] = (200 - 2 * u) as u8;
            }
        }
        img
    }

    #[test]
    fn the_coarse_parts_give_back_their_own_restoration() {
        // random heads (no prior: the residual and transmission are not zero-initialised)
        let d = dehazer(NetConfig {
            airlight: Airlight::DarkChannel,
            ..tiny()
        });
        let img = hazy(20, 16);
        let c = d.run_coarse(&img);
        assert_eq!(c.dehazed, d.run(&img));
        let same = c
            .finer(&img)
            .expect("a physics model with a given airlight");
        let worst = same
            .restored
            .data()
            .iter()
            .zip(c.dehazed.restored.data())
            .map(|(a, b)| (i16::from(*a) - i16::from(*b)).abs())
            .max()
            .unwrap();
        // J = (I − A) / t̂ + A + δ at the same scale: the 8-bit rounding alone
        assert!(worst <= 1, "largest difference {worst} (8-bit)");
        assert_eq!(same.attention, c.dehazed.attention);
        // a learned airlight is not known per frame: no finer restoration
        assert!(dehazer(tiny()).run_coarse(&img).finer(&img).is_none());
    }

    #[test]
    fn a_finer_image_is_restored_with_the_coarse_transmission_and_residual() {
        let size = crate::image::ImageSize::new(4, 3);
        let constant = |x: f32| {
            let mut m = crate::image::FloatMap::new(size);
            m.data_mut().iter_mut().for_each(|v| *v = x);
            m
        };
        let mut transmission = constant(0.5);
        // t̂ from 0.5 to 0.7 across the top row's first two pixels
        transmission.set(1, 0, 0.7);
        let mut attention = constant(0.3);
        attention.set(1, 0, 0.5);
        let c = Coarse {
            dehazed: crate::attention::Dehazed {
                restored: crate::image::RgbImage::new(size),
                attention,
                airlight: [0.0; 3],
            },
            airlight: [0.8, 0.8, 0.8],
            parts: Some(Parts {
                transmission,
                residual: [constant(0.0), constant(0.02), constant(-0.02)],
            }),
        };
        let fine = hazy(8, 6);
        let r = c.finer(&fine).unwrap();
        // pixel (2, 0) of the fine image sits at x = 2.5 / 2 − 0.5 = 0.75 of the coarse
        // row, y clamped to 0: t̂ = 0.5 + 0.75 · 0.2 = 0.65, attention 0.45
        let t = 0.65f32;
        for (ch, dl) in [0.0f32, 0.02, -0.02].into_iter().enumerate() {
            let i = f32::from(fine.pixel(2, 0)[ch]) / 255.0;
            let want = (((i - 0.8) / t + 0.8 + dl).clamp(0.0, 1.0) * 255.0).round();
            assert!(
                (f32::from(r.restored.pixel(2, 0)[ch]) - want).abs() <= 1.0,
                "channel {ch}: {} against {want}",
                r.restored.pixel(2, 0)[ch]
            );
        }
        assert!((r.attention.get(2, 0) - 0.45).abs() < 1e-6);
        // a pixel of the far corner: the edge clamped, t̂ 0.5
        let i = f32::from(fine.pixel(7, 5)[0]) / 255.0;
        let want = (((i - 0.8) / 0.5 + 0.8).clamp(0.0, 1.0) * 255.0).round();
        assert!((f32::from(r.restored.pixel(7, 5)[0]) - want).abs() <= 1.0);
        // sizes that are not an integer multiple of the coarse one
        assert!(c.finer(&hazy(9, 6)).is_none());
        assert!(c.finer(&hazy(8, 7)).is_none());
    }

    #[test]
    fn crops_are_exact_without_augmentation_and_consistent_with_it() {
        use rand::SeedableRng;
        let dev = Device::flex();
        let (w, h) = (40usize, 32usize);
        let px = |u: usize, v: usize, c: usize| ((u * 5 + v * 3 + c * 50) % 256) as u8;
        let img: Vec<u8> = (0..h)
            .flat_map(|v| (0..w).flat_map(move |u| (0..3).map(move |c| px(u, v, c))))
            .collect();
        let pair = || Pair {
            w,
            h,
            hazy: img.clone(),
            clean: img.clone(),
            target: (0..w * h).map(|i| (i % 256) as u8).collect(),
            air: [0.9; 3],
            trans: None,
        };
        let mut cfg = TrainConfig {
            batch: 1,
            crop: 16,
            augment: Augment::none(),
            ..TrainConfig::default()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let cr = crops(&[vec![pair()]], &cfg, false, &mut rng, &dev);
        let (x, y) = (cr.hazy, cr.clean);
        assert!(cr.transmission.is_none());
        let xs: Vec<f32> = x.into_data().convert::<f32>().try_into_vec().unwrap();
        let ys: Vec<f32> = y.into_data().convert::<f32>().try_into_vec().unwrap();
        assert_eq!(xs, ys);
        // some 16×16 window of the image, value for value
        let found = (0..=h - 16).any(|v0| {
            (0..=w - 16).any(|u0| {
                (0..3).all(|c| {
                    (0..16).all(|v| {
                        (0..16).all(|u| {
                            xs[(c * 16 + v) * 16 + u] == f32::from(px(u0 + u, v0 + v, c)) / 255.0
                        })
                    })
                })
            })
        });
        assert!(found);
        // augmented: hazy and clean of one pair get one response (equal without noise),
        // values stay in [0, 1]
        cfg.augment = Augment {
            noise: 0.0,
            ..Augment::default()
        };
        for s in 0..5 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(s);
            let cr = crops(&[vec![pair()]], &cfg, false, &mut rng, &dev);
            let (x, y, m) = (cr.hazy, cr.clean, cr.target);
            assert_eq!(cr.airlight.dims(), [1, 3, 1, 1]);
            let xs: Vec<f32> = x.into_data().convert::<f32>().try_into_vec().unwrap();
            let ys: Vec<f32> = y.into_data().convert::<f32>().try_into_vec().unwrap();
            assert_eq!(xs, ys);
            assert!(xs.iter().all(|v| (0.0..=1.0).contains(v)));
            assert_eq!(m.dims(), [1, 1, 16, 16]);
        }
    }
}
