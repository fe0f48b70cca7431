//! Learned depth hole filling for RA6D's aerosol frames (`ra6d train-fill`).
//!
//! The medium's dropout leaves blobs of missing depth, densest where the aerosol is: a
//! probe on the development split found that filling the aerosol depth's holes from the
//! clean twin (readings kept as measured) raises the shipped RA6D student from 51.7 to
//! 70.4 % — as much as the whole clean depth (69.7 %) — while replacing the readings'
//! noise by the clean depth (holes kept) gives 53.4 % (docs/results.md, "Session 30").
//! The holes, not the noise, are what the aerosol costs.
//!
//! A small U-Net sees, at the localiser's image size, the frame's aerosol depth (the
//! mean of each footprint's readings, and their share), its push-pull interpolation
//! ([`crate::fog::fill_holes`]), the dehazer's restored RGB and its attention, and
//! predicts a correction to the push-pull depth; it is trained on paired frames (the
//! clean depth is the target), as the dehazer is. Its output layer starts at zero, so
//! that an untrained filler is push-pull, as the dehazer's correction of its prior starts
//! at the dark channel prior: a filler that predicted the absolute depth (session 30)
//! was far worse than push-pull on the test split's object holes (112–143 mm against
//! 62 mm). At inference only the holes of the full-resolution depth take its prediction
//! (bilinear); every reading stays as the sensor measured it.

use crate::image::{DepthMap, FloatMap, ImageSize, RgbImage};
use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig, ConvTranspose2d, ConvTranspose2dConfig};
use burn::nn::PaddingConfig2d;
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

/// `kind` of a filler's `config.json`.
pub const KIND: &str = "ra6d-depth-fill";
/// Input channels: depth (m), reading share, RGB, attention, push-pull depth (m).
pub const IN_CHANNELS: usize = 7;
/// The input channel of the push-pull depth, to which the network's output is added.
const PUSH_PULL: usize = 6;

/// Widths of the filler (saved in its `config.json`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FillConfig {
    /// Channels at full network resolution (×2, ×4 below).
    pub width: usize,
    /// Image scale of the input relative to the frame (the localiser's, 0.25).
    pub image_scale: f64,
}

impl Default for FillConfig {
    fn default() -> Self {
        FillConfig {
            width: 24,
            image_scale: 0.25,
        }
    }
}

fn conv(cin: usize, cout: usize, stride: usize, dilation: usize, dev: &Device) -> Conv2d {
    let p = dilation;
    Conv2dConfig::new([cin, cout], [3, 3])
        .with_stride([stride, stride])
        .with_dilation([dilation, dilation])
        .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
        .init(dev)
}

fn up(cin: usize, cout: usize, dev: &Device) -> ConvTranspose2d {
    ConvTranspose2dConfig::new([cin, cout], [4, 4])
        .with_stride([2, 2])
        .with_padding([1, 1])
        .init(dev)
}

/// The filler: three resolutions, dilated convolutions at the lowest (a receptive field
/// of ~60 network pixels, ~240 frame pixels at scale 0.25), skips back up.
#[derive(Module, Debug)]
pub struct FillNet {
    e0a: Conv2d,
    e0b: Conv2d,
    e1a: Conv2d,
    e1b: Conv2d,
    e2a: Conv2d,
    e2b: Conv2d,
    e2c: Conv2d,
    e2d: Conv2d,
    u1: ConvTranspose2d,
    d1: Conv2d,
    u0: ConvTranspose2d,
    d0: Conv2d,
    out: Conv2d,
}

impl FillNet {
    /// A freshly initialised filler.
    pub fn new(cfg: &FillConfig, dev: &Device) -> Self {
        let w = cfg.width;
        // the correction starts at zero: the untrained filler is push-pull
        let out = Conv2dConfig::new([w, 1], [1, 1])
            .with_initializer(burn::nn::Initializer::Zeros)
            .init(dev);
        FillNet {
            e0a: conv(IN_CHANNELS, w, 1, 1, dev),
            e0b: conv(w, w, 1, 1, dev),
            e1a: conv(w, 2 * w, 2, 1, dev),
            e1b: conv(2 * w, 2 * w, 1, 1, dev),
            e2a: conv(2 * w, 4 * w, 2, 1, dev),
            e2b: conv(4 * w, 4 * w, 1, 2, dev),
            e2c: conv(4 * w, 4 * w, 1, 4, dev),
            e2d: conv(4 * w, 4 * w, 1, 8, dev),
            u1: up(4 * w, 2 * w, dev),
            d1: conv(4 * w, 2 * w, 1, 1, dev),
            u0: up(2 * w, w, dev),
            d0: conv(2 * w, w, 1, 1, dev),
            out,
        }
    }

    /// One frame's padded input [7, H, W] (`[h, w]` = [H, W]) → its depth (m), H × W
    /// (empty if the backend fails).
    pub fn predict(&self, x: Vec<f32>, [h, w]: [usize; 2], dev: &Device) -> Vec<f32> {
        let t = Tensor::<4>::from_data(TensorData::new(x, [1, IN_CHANNELS, h, w]), dev);
        self.forward(t)
            .into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .unwrap_or_default()
    }

    /// Inputs [B, 7, H, W] (H, W divisible by 4) → depth (m) [B, 1, H, W]: the
    /// push-pull channel plus the learned correction.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let push_pull = x.clone().narrow(1, PUSH_PULL, 1);
        let f0 = relu(self.e0b.forward(relu(self.e0a.forward(x))));
        let f1 = relu(self.e1b.forward(relu(self.e1a.forward(f0.clone()))));
        let mut z = relu(self.e2a.forward(f1.clone()));
        for c in [&self.e2b, &self.e2c, &self.e2d] {
            z = z.clone() + relu(c.forward(z));
        }
        let y1 = relu(self.u1.forward(z));
        let y1 = relu(self.d1.forward(Tensor::cat(vec![y1, f1], 1)));
        let y0 = relu(self.u0.forward(y1));
        let y0 = relu(self.d0.forward(Tensor::cat(vec![y0, f0], 1)));
        push_pull + self.out.forward(y0)
    }
}

/// `x` ([C, H, W] at `net`) padded with zeros to sides divisible by 4 (no depth, no
/// readings: the padding looks like holes at the frame's edge).
pub fn pad4(x: &[f32], net: ImageSize) -> Vec<f32> {
    let (w, h) = (net.width, net.height);
    let (pw, ph) = (w.div_ceil(4) * 4, h.div_ceil(4) * 4);
    if (pw, ph) == (w, h) {
        return x.to_vec();
    }
    let c = x.len() / net.area().max(1);
    let mut out = vec![0f32; c * pw * ph];
    for k in 0..c {
        for v in 0..h {
            let src = &x[(k * h + v) * w..(k * h + v) * w + w];
            out[(k * ph + v) * pw..(k * ph + v) * pw + w].copy_from_slice(src);
        }
    }
    out
}

/// The full-resolution footprint `[a, b)` of network pixel `p` of `net` along an axis of
/// `full` pixels.
fn span(p: usize, net: usize, full: usize) -> (usize, usize) {
    let a = p * full / net;
    let b = ((p + 1) * full / net).max(a + 1).min(full);
    (a, b)
}

/// Mean depth (m) of each network pixel's footprint's readings (0 where it has none),
/// and the share of its pixels with a reading.
pub fn pool_depth(depth: &DepthMap, net: ImageSize) -> (Vec<f32>, Vec<f32>) {
    let full = depth.size();
    let mut mean = vec![0f32; net.area()];
    let mut share = vec![0f32; net.area()];
    for y in 0..net.height {
        let (v0, v1) = span(y, net.height, full.height);
        for x in 0..net.width {
            let (u0, u1) = span(x, net.width, full.width);
            let (mut s, mut n) = (0.0f64, 0usize);
            for v in v0..v1 {
                for u in u0..u1 {
                    if let Some(mm) = depth.mm(u, v) {
                        s += mm;
                        n += 1;
                    }
                }
            }
            let i = y * net.width + x;
            if n > 0 {
                mean[i] = (s / n as f64 / 1000.0) as f32;
            }
            share[i] = n as f32 / ((v1 - v0) * (u1 - u0)) as f32;
        }
    }
    (mean, share)
}

/// The filler's input [7, H, W] for one frame: its depth (full resolution), the
/// restored RGB and attention at the network size `image.size()` (attention 0 where
/// absent), and the pooled depth's push-pull interpolation.
pub fn inputs(depth: &DepthMap, image: &RgbImage, attention: Option<&FloatMap>) -> Vec<f32> {
    let net = image.size();
    let (mean, share) = pool_depth(depth, net);
    let n = net.area();
    let mut x = Vec::with_capacity(IN_CHANNELS * n);
    x.extend_from_slice(&mean);
    x.extend_from_slice(&share);
    for c in 0..3 {
        x.extend(
            image
                .data()
                .chunks_exact(3)
                .map(|p| f32::from(p[c]) / 255.0),
        );
    }
    match attention {
        Some(a) if a.size() == net => x.extend_from_slice(a.data()),
        _ => x.extend(std::iter::repeat_n(0.0, n)),
    }
    x.extend(crate::fog::fill_holes(&mean, net));
    x
}

/// Fills `depth`'s holes with `pred` (m, at `net` size), bilinearly; readings stay.
/// Returns how many pixels were filled.
pub fn fill_holes(depth: &mut DepthMap, pred: &[f32], net: ImageSize) -> usize {
    let full = depth.size();
    let scale = depth.depth_scale;
    let sx = net.width as f64 / full.width as f64;
    let sy = net.height as f64 / full.height as f64;
    let at = |x: usize, y: usize| f64::from(pred[y * net.width + x]);
    let mut filled = 0;
    for v in 0..full.height {
        let fy = ((v as f64 + 0.5) * sy - 0.5).clamp(0.0, (net.height - 1) as f64);
        let (y0, ty) = (fy.floor() as usize, fy - fy.floor());
        let y1 = (y0 + 1).min(net.height - 1);
        for u in 0..full.width {
            if depth.raw.get(u, v) != 0 {
                continue;
            }
            let fx = ((u as f64 + 0.5) * sx - 0.5).clamp(0.0, (net.width - 1) as f64);
            let (x0, tx) = (fx.floor() as usize, fx - fx.floor());
            let x1 = (x0 + 1).min(net.width - 1);
            let z = (1.0 - ty) * ((1.0 - tx) * at(x0, y0) + tx * at(x1, y0))
                + ty * ((1.0 - tx) * at(x0, y1) + tx * at(x1, y1));
            if z.is_finite() && z > 0.05 {
                let raw = (z * 1000.0 / scale).round();
                if raw >= 1.0 && raw <= f64::from(u16::MAX) {
                    depth.raw.set(u, v, raw as u16);
                    filled += 1;
                }
            }
        }
    }
    filled
}

/// The training target of one frame: the clean depth pooled to `net` (m), and each
/// network pixel's weight — 0 without a clean reading; where the aerosol frame has a
/// hole 1 (these are the pixels the filler fills), else 0.1; ×4 on the objects.
/// `aer_share`: the aerosol frame's share of reading pixels per network pixel
/// ([`pool_depth`]).
pub fn targets(
    clean: &DepthMap,
    aer_share: &[f32],
    labels: &[u8],
    net: ImageSize,
) -> (Vec<f32>, Vec<f32>) {
    let (target, clean_share) = pool_depth(clean, net);
    let full = clean.size();
    let mut weight = vec![0f32; net.area()];
    for y in 0..net.height {
        let (v0, v1) = span(y, net.height, full.height);
        for x in 0..net.width {
            let i = y * net.width + x;
            if clean_share[i] < 0.5 {
                continue;
            }
            let (u0, u1) = span(x, net.width, full.width);
            let on_object = !labels.is_empty()
                && (v0..v1).any(|v| (u0..u1).any(|u| labels[v * full.width + u] > 0));
            let hole = 1.0 - aer_share[i];
            weight[i] = (0.1 + 0.9 * hole) * if on_object { 4.0 } else { 1.0 };
        }
    }
    (target, weight)
}

/// The filler's `config.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FillInfo {
    /// Always [`KIND`].
    pub kind: String,
    /// The architecture.
    pub net: FillConfig,
    /// Epochs trained.
    pub epochs_done: usize,
    /// Mean training loss (m, weighted L1) per epoch.
    pub history: Vec<f64>,
    /// Validation after each epoch (`--val`).
    #[serde(default)]
    pub validation: Vec<FillValidation>,
    /// The command's settings, as run.
    pub train: serde_json::Value,
}

/// A trained filler, ready for inference.
pub struct DepthFiller {
    net: FillNet,
    dev: Device,
    /// Its `config.json`.
    pub info: FillInfo,
}

impl std::fmt::Debug for DepthFiller {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DepthFiller")
            .field("info", &self.info)
            .finish()
    }
}

/// Loads a filler's weights into a new [`FillNet`].
fn load_net(dir: &std::path::Path, dev: &Device) -> crate::Result<(FillInfo, FillNet)> {
    let config = dir.join("config.json");
    if let Some(e) = crate::io::wrong_model_kind(&config, KIND) {
        return Err(e);
    }
    let info: FillInfo = crate::dataset::bop::read_json(&config)?;
    let mut net = FillNet::new(&info.net, dev);
    crate::io::read_safetensors_into(&dir.join("model.safetensors"), &mut net)?;
    Ok((info, net))
}

impl DepthFiller {
    /// Loads `dir/config.json` and `dir/model.safetensors`.
    pub fn load(dir: &std::path::Path) -> crate::Result<DepthFiller> {
        let dev = Device::flex();
        let (info, net) = load_net(dir, &dev)?;
        Ok(DepthFiller { net, dev, info })
    }

    /// Fills `depth`'s holes from the network's prediction at the size of `image` (the
    /// restored RGB at [`FillConfig::image_scale`]; `attention` at the same size, or
    /// taken as 0). Returns the number of pixels filled.
    pub fn fill(
        &self,
        depth: &mut DepthMap,
        image: &RgbImage,
        attention: Option<&FloatMap>,
    ) -> usize {
        let net = image.size();
        let x = pad4(&inputs(depth, image, attention), net);
        let (pw, ph) = (net.width.div_ceil(4) * 4, net.height.div_ceil(4) * 4);
        let out = self.net.predict(x, [ph, pw], &self.dev);
        if out.len() != pw * ph {
            return 0;
        }
        let pred: Vec<f32> = (0..net.height)
            .flat_map(|v| out[v * pw..v * pw + net.width].iter().copied())
            .collect();
        fill_holes(depth, &pred, net)
    }
}

/// Settings of `ra6d train-fill`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FillTrainOptions {
    /// The split of paired frames.
    pub split: String,
    /// Frames used (evenly spaced; 0: all).
    pub max_frames: usize,
    /// Epochs.
    pub epochs: usize,
    /// Frames per step.
    pub batch: usize,
    /// Adam's learning rate (cosine decay to 1 % of it).
    pub lr: f64,
    /// Seed of the weights and the order.
    pub seed: u64,
}

/// One training frame's input, target and weight at the network size.
struct FillItem {
    x: Vec<f32>,
    target: Vec<f32>,
    weight: Vec<f32>,
    /// Network pixels on an object whose aerosol footprint is mostly a hole and whose
    /// clean one mostly read (what validation scores; unpadded).
    object_holes: Vec<bool>,
}

/// Reads one paired frame: the filler's input (aerosol depth, `restorer`'s RGB and
/// attention) and its target (the clean depth) at `scale`.
fn load_item(
    f: &crate::dataset::FrameRef,
    restorer: &crate::attention::Restorer,
    scale: f64,
) -> crate::Result<(FillItem, ImageSize)> {
    use crate::dataset::Condition;
    use crate::io::png;
    let ds = f.camera.depth_scale;
    let clean = png::read_depth(&f.scene.depth_path(Condition::Clean, f.im_id), ds)?;
    let aer_depth = png::read_depth(&f.scene.depth_path(Condition::Aerosol, f.im_id), ds)?;
    let aer_rgb = png::read_rgb(&f.scene.rgb_path(Condition::Aerosol, f.im_id))?;
    let image = super::data::network_image(&aer_rgb, scale);
    let d = restorer.run(&image);
    let net = d.restored.size();
    let full = clean.size();
    let mut labels = vec![0u8; full.area()];
    let gt = crate::dataset::bop::read_scene_gt(&f.scene.gt_path())?;
    for (k, _) in gt.get(&f.im_id).into_iter().flatten().enumerate() {
        let path = f.scene.mask_visib_path(f.im_id, k);
        if !path.exists() {
            continue;
        }
        let m = crate::io::png::read_mask(&path)?;
        if m.size() == full {
            for (l, &v) in labels.iter_mut().zip(m.data()) {
                if v > 0 {
                    *l = 1;
                }
            }
        }
    }
    let input = inputs(&aer_depth, &d.restored, Some(&d.attention));
    // the reading share is the input's second channel
    let aer_share = &input[net.area()..2 * net.area()];
    let (target, weight) = targets(&clean, aer_share, &labels, net);
    let object_holes = weight
        .iter()
        .zip(aer_share)
        .map(|(&w, &a)| w > 1.0 && a < 0.5)
        .collect();
    Ok((
        FillItem {
            x: pad4(&input, net),
            target: pad4(&target, net),
            weight: pad4(&weight, net),
            object_holes,
        },
        net,
    ))
}

/// Validation of a filler on held-out frames: on the object pixels the aerosol frame
/// lost, the mean absolute error (mm) of its depth, of push-pull interpolation of the
/// aerosol readings ([`crate::fog::fill_holes`], the untrained fill) and the share of
/// pixels within 20 mm of the clean depth for each.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct FillValidation {
    /// Pixels scored (network resolution).
    pub pixels: usize,
    /// The filler's mean absolute error (mm).
    pub mae_mm: f64,
    /// Push-pull's mean absolute error (mm).
    pub push_pull_mae_mm: f64,
    /// Share of the filler's pixels within 20 mm.
    pub within_20mm: f64,
    /// Share of push-pull's pixels within 20 mm.
    pub push_pull_within_20mm: f64,
}

fn validate(model: &FillNet, items: &[FillItem], net: ImageSize, dev: &Device) -> FillValidation {
    let (pw, ph) = (net.width.div_ceil(4) * 4, net.height.div_ceil(4) * 4);
    let (mut e, mut ep, mut w, mut wp, mut count) = (0.0, 0.0, 0usize, 0usize, 0usize);
    for it in items {
        let out = model.predict(it.x.clone(), [ph, pw], dev);
        if out.len() != pw * ph {
            continue;
        }
        // the unpadded push-pull channel
        let pp = &it.x[PUSH_PULL * pw * ph..];
        for (i, &hole) in it.object_holes.iter().enumerate() {
            if !hole {
                continue;
            }
            let (v, u) = (i / net.width, i % net.width);
            let truth = f64::from(it.target[v * pw + u]);
            let a = (f64::from(out[v * pw + u]) - truth).abs() * 1000.0;
            let b = (f64::from(pp[v * pw + u]) - truth).abs() * 1000.0;
            e += a;
            ep += b;
            w += usize::from(a <= 20.0);
            wp += usize::from(b <= 20.0);
            count += 1;
        }
    }
    let c = count.max(1) as f64;
    FillValidation {
        pixels: count,
        mae_mm: e / c,
        push_pull_mae_mm: ep / c,
        within_20mm: w as f64 / c,
        push_pull_within_20mm: wp as f64 / c,
    }
}

/// Mirrors a [C, H, W] map left–right.
fn flip(x: &[f32], w: usize) -> Vec<f32> {
    x.chunks_exact(w)
        .flat_map(|row| row.iter().rev().copied())
        .collect()
}

/// Frames validation reads (evenly spaced).
const VAL_FRAMES: usize = 120;

/// Up to `max_frames` (0: all) evenly spaced frames of a split, read and dehazed; those
/// whose network size is not `net` (default: the first frame's) are left out.
fn load_items(
    ds: &crate::dataset::Dataset,
    split: &str,
    max_frames: usize,
    restorer: &crate::attention::Restorer,
    scale: f64,
    net: Option<ImageSize>,
) -> crate::Result<(Vec<FillItem>, ImageSize)> {
    use rayon::prelude::*;
    let mut frames = ds.frames(split, &[])?;
    if max_frames > 0 && frames.len() > max_frames {
        let step = frames.len() as f64 / max_frames as f64;
        frames = (0..max_frames)
            .map(|i| frames[(i as f64 * step) as usize].clone())
            .collect();
    }
    if frames.is_empty() {
        return Err(crate::Error::Usage(format!("split {split}: no frames")));
    }
    let loaded: Vec<(FillItem, ImageSize)> = frames
        .par_iter()
        .map(|f| load_item(f, restorer, scale))
        .collect::<crate::Result<_>>()?;
    let net = net.unwrap_or(loaded[0].1);
    Ok((
        loaded
            .into_iter()
            .filter(|(_, n)| *n == net)
            .map(|(i, _)| i)
            .collect(),
        net,
    ))
}

/// Writes a filler's weights, then its `config.json` (the commit point), atomically.
pub fn save(out: &std::path::Path, info: &FillInfo, net: &FillNet) -> crate::Result<()> {
    std::fs::create_dir_all(out).map_err(|e| crate::Error::io(out, e))?;
    crate::io::write_safetensors_atomic(&out.join("model.safetensors"), net)?;
    let json = serde_json::to_string_pretty(info).unwrap_or_default();
    crate::io::write_bytes_atomic(&out.join("config.json"), (json + "\n").as_bytes())
}

/// Trains a filler on `ds`'s paired frames and writes `out/` (config.json,
/// model.safetensors) after every epoch. `log` gets one line per epoch.
#[allow(clippy::too_many_arguments)]
pub fn train(
    ds: &crate::dataset::Dataset,
    val: Option<(&crate::dataset::Dataset, &str)>,
    restorer: &crate::attention::Restorer,
    cfg: &FillConfig,
    init: Option<&std::path::Path>,
    opts: &FillTrainOptions,
    out: &std::path::Path,
    log: &dyn Fn(String),
) -> crate::Result<FillInfo> {
    use burn::optim::{AdamConfig, GradientsParams};
    use rand::seq::SliceRandom;
    use rand::{Rng, SeedableRng};
    ds.require_pairs(
        &opts.split,
        "the depth filler learns each aerosol frame's clean depth",
    )?;
    let t0 = std::time::Instant::now();
    let (items, net) = load_items(
        ds,
        &opts.split,
        opts.max_frames,
        restorer,
        cfg.image_scale,
        None,
    )?;
    let val_items = match val {
        Some((vds, split)) => {
            vds.require_pairs(split, "validation compares the filled depth with the clean")?;
            Some(load_items(vds, split, VAL_FRAMES, restorer, cfg.image_scale, Some(net))?.0)
        }
        None => None,
    };
    log(format!(
        "{} frames at {}×{} read and dehazed in {:.0} s",
        items.len(),
        net.width,
        net.height,
        t0.elapsed().as_secs_f64()
    ));
    let (pw, ph) = (net.width.div_ceil(4) * 4, net.height.div_ceil(4) * 4);
    let base = Device::flex();
    base.seed(opts.seed);
    let dev = base.clone().autodiff();
    let mut model = FillNet::new(cfg, &dev);
    if let Some(dir) = init {
        let (_, start) = load_net(dir, &dev)?;
        model = start;
    }
    let report = |model: &FillNet, epoch: usize| -> Option<FillValidation> {
        let v = validate(&model.valid(), val_items.as_ref()?, net, &base);
        log(format!(
            "validation after epoch {epoch}: object holes {} px, MAE {:.1} mm ({:.1} % within 20 mm); push-pull {:.1} mm ({:.1} %)",
            v.pixels,
            v.mae_mm,
            100.0 * v.within_20mm,
            v.push_pull_mae_mm,
            100.0 * v.push_pull_within_20mm
        ));
        Some(v)
    };
    if init.is_some() {
        report(&model, 0);
    }
    let mut optim = AdamConfig::new().init();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed);
    let steps_per_epoch = items.len().div_ceil(opts.batch.max(1));
    let total = steps_per_epoch * opts.epochs;
    let mut info = FillInfo {
        kind: KIND.to_string(),
        net: *cfg,
        epochs_done: 0,
        history: Vec::new(),
        validation: Vec::new(),
        train: serde_json::to_value(opts).unwrap_or_default(),
    };
    let mut step = 0usize;
    for epoch in 1..=opts.epochs {
        let mut order: Vec<usize> = (0..items.len()).collect();
        order.shuffle(&mut rng);
        let (mut sum, mut n) = (0.0f64, 0usize);
        for chunk in order.chunks(opts.batch.max(1)) {
            let (mut xs, mut ts, mut ws) = (Vec::new(), Vec::new(), Vec::new());
            for &i in chunk {
                let it = &items[i];
                if rng.random_bool(0.5) {
                    xs.extend(flip(&it.x, pw));
                    ts.extend(flip(&it.target, pw));
                    ws.extend(flip(&it.weight, pw));
                } else {
                    xs.extend_from_slice(&it.x);
                    ts.extend_from_slice(&it.target);
                    ws.extend_from_slice(&it.weight);
                }
            }
            let b = chunk.len();
            let x = Tensor::<4>::from_data(TensorData::new(xs, [b, IN_CHANNELS, ph, pw]), &dev);
            let t = Tensor::<4>::from_data(TensorData::new(ts, [b, 1, ph, pw]), &dev);
            let w = Tensor::<4>::from_data(TensorData::new(ws, [b, 1, ph, pw]), &dev);
            let pred = model.forward(x);
            let loss = ((pred - t).abs() * w.clone()).sum() / (w.sum() + 1e-6);
            let l = f64::from(loss.clone().into_scalar::<f32>());
            let lr = opts.lr
                * (0.01
                    + 0.99
                        * 0.5
                        * (1.0 + (std::f64::consts::PI * step as f64 / total.max(1) as f64).cos()));
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = optim.step(lr, model, grads);
            sum += l;
            n += 1;
            step += 1;
        }
        info.epochs_done = epoch;
        info.history.push(sum / n.max(1) as f64);
        if let Some(v) = report(&model, epoch) {
            info.validation.push(v);
        }
        save(out, &info, &model.valid())?;
        log(format!(
            "epoch {epoch}/{}: weighted L1 {:.1} mm ({:.0} s)",
            opts.epochs,
            1000.0 * sum / n.max(1) as f64,
            t0.elapsed().as_secs_f64()
        ));
    }
    Ok(info)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::Image;

    /// A filler small enough for a test.
    const TINY: FillConfig = FillConfig {
        width: 4,
        image_scale: 0.25,
    };

    fn depth(w: usize, h: usize, f: impl Fn(usize, usize) -> u16) -> DepthMap {
        let mut raw = Image::<u16, 1>::new(ImageSize::new(w, h));
        for v in 0..h {
            for u in 0..w {
                raw.set(u, v, f(u, v));
            }
        }
        DepthMap::new(raw, 1.0)
    }

    #[test]
    fn pooling_averages_readings_and_counts_them() {
        // 8×4 frame → 2×1: left block all 1000 mm, right block half 2000 mm, half holes
        let d = depth(8, 4, |u, v| match (u < 4, v < 2) {
            (true, _) => 1000,
            (false, true) => 2000,
            (false, false) => 0,
        });
        let (mean, share) = pool_depth(&d, ImageSize::new(2, 1));
        assert_eq!(mean, vec![1.0, 2.0]);
        assert_eq!(share, vec![1.0, 0.5]);
    }

    #[test]
    fn only_holes_are_filled_bilinearly() {
        // prediction a ramp over 2 network pixels; the frame's pixel centres sample it
        let mut d = depth(4, 2, |u, _| if u == 0 { 700 } else { 0 });
        let n = fill_holes(&mut d, &[1.0, 2.0], ImageSize::new(2, 1));
        assert_eq!(n, 6);
        // reading kept
        assert_eq!(d.raw.get(0, 0), 700);
        // u = 1: x = (1.5)·0.5 − 0.5 = 0.25 → 1.25 m; u = 2: 0.75 → 1.75; u = 3: clamped 2.0
        assert_eq!(d.raw.get(1, 1), 1250);
        assert_eq!(d.raw.get(2, 0), 1750);
        assert_eq!(d.raw.get(3, 1), 2000);
    }

    #[test]
    fn targets_weigh_holes_and_objects() {
        let clean = depth(4, 2, |_, _| 1000);
        let aer = depth(4, 2, |u, _| if u < 2 { 1000 } else { 0 });
        let mut labels = vec![0u8; 8];
        labels[3] = 1; // (3, 0) on an object
        let net = ImageSize::new(2, 1);
        let (t, w) = targets(&clean, &pool_depth(&aer, net).1, &labels, net);
        assert_eq!(t, vec![1.0, 1.0]);
        assert!((w[0] - 0.1).abs() < 1e-6, "{w:?}");
        assert!((w[1] - 4.0).abs() < 1e-6, "{w:?}");
    }

    #[test]
    fn the_network_runs_at_the_net_size() {
        let dev = Device::flex();
        let cfg = TINY;
        let net = FillNet::new(&cfg, &dev);
        let x = Tensor::<4>::zeros([2, IN_CHANNELS, 12, 16], &dev);
        assert_eq!(net.forward(x).dims(), [2, 1, 12, 16]);
        // a 3×2 map padded to 4×4
        let p = pad4(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], ImageSize::new(3, 2));
        assert_eq!(p.len(), 16);
        assert_eq!(&p[..8], &[1.0, 2.0, 3.0, 0.0, 4.0, 5.0, 6.0, 0.0]);
    }

    #[test]
    fn an_untrained_filler_is_push_pull() {
        let dev = Device::flex();
        let cfg = TINY;
        let model = FillNet::new(&cfg, &dev);
        // 32×16 frame → 8×4 network: a ramp in depth, a hole in the middle
        let aer = depth(32, 16, |u, v| {
            if (12..20).contains(&u) && (4..12).contains(&v) {
                0
            } else {
                900 + 10 * u as u16
            }
        });
        let net = ImageSize::new(8, 4);
        let x = inputs(&aer, &RgbImage::new(net), None);
        let (mean, _) = pool_depth(&aer, net);
        let want = crate::fog::fill_holes(&mean, net);
        assert_eq!(&x[PUSH_PULL * net.area()..], &want[..]);
        let out = model.predict(x, [4, 8], &dev);
        assert_eq!(out, want, "the correction starts at exactly zero");
    }

    #[test]
    fn a_tiny_filler_learns_what_push_pull_misses_and_fills_from_its_saved_weights() {
        use burn::optim::{AdamConfig, GradientsParams};
        let base = Device::flex();
        base.seed(5);
        let dev = base.autodiff();
        let cfg = TINY;
        let mut model = FillNet::new(&cfg, &dev);
        let mut optim = AdamConfig::new().init();
        // 32×16 frame → 8×4 network: a wall at 1.2 m on the left, a white box at 1.0 m on
        // the right whose depth the aerosol lost; push-pull fills it from the wall
        let clean = depth(32, 16, |u, _| if u < 16 { 1200 } else { 1000 });
        let aer = depth(32, 16, |u, _| if u < 16 { 1200 } else { 0 });
        let net = ImageSize::new(8, 4);
        let mut img = RgbImage::new(net);
        for v in 0..4 {
            for u in 4..8 {
                img.pixel_mut(u, v).copy_from_slice(&[255, 255, 255]);
            }
        }
        let x = inputs(&aer, &img, None);
        let (t, w) = targets(&clean, &pool_depth(&aer, net).1, &[], net);
        let xt = Tensor::<4>::from_data(TensorData::new(x, [1, IN_CHANNELS, 4, 8]), &dev);
        let tt = Tensor::<4>::from_data(TensorData::new(t, [1, 1, 4, 8]), &dev);
        let wt = Tensor::<4>::from_data(TensorData::new(w, [1, 1, 4, 8]), &dev);
        let (mut first, mut last) = (0.0, 0.0);
        for step in 0..200 {
            let pred = model.forward(xt.clone());
            let loss = ((pred - tt.clone()).abs() * wt.clone()).sum() / wt.clone().sum();
            let l = f64::from(loss.clone().into_scalar::<f32>());
            if step == 0 {
                first = l;
            }
            last = l;
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = optim.step(3e-3, model, grads);
        }
        // push-pull is 0.2 m off on the box (weight 1 against the wall's 0.1): ~0.18 m
        assert!(first > 0.1 && last < 0.03, "loss {first} → {last}");
        let dir = tempfile::tempdir().unwrap();
        let info = FillInfo {
            kind: KIND.to_string(),
            net: cfg,
            epochs_done: 1,
            history: vec![last],
            validation: Vec::new(),
            train: serde_json::Value::Null,
        };
        save(dir.path(), &info, &model.valid()).unwrap();
        let filler = DepthFiller::load(dir.path()).unwrap();
        let mut d = aer.clone();
        let n = filler.fill(&mut d, &img, None);
        assert_eq!(n, 16 * 16);
        for v in 0..16 {
            assert_eq!(d.raw.get(3, v), 1200, "a reading is kept");
            let z = f64::from(d.raw.get(25, v));
            assert!((z - 1000.0).abs() < 60.0, "filled {z} mm, want 1000 ± 60");
        }
    }

    #[test]
    fn a_wrong_kind_of_model_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join("config.json"),
            r#"{"kind": "ra6d-dehaze-net"}"#,
        )
        .unwrap();
        let e = DepthFiller::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("config.json"), "{e}");
    }
}
