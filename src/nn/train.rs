//! `ra6d train`: teacher (clean 9-D clouds + clean RGB) and student (AGP + restored RGB,
//! distilled from the frozen teacher) training on the Flex backend.
//!
//! Samples are drawn on a separate thread (point draw, normals, kNN pyramids) while the
//! network steps, since Flex leaves part of the CPU idle. Every epoch draws new points
//! with a seed from (seed, epoch, frame), so a run is deterministic for a seed on one
//! thread. A checkpoint (weights, `config.json`, `train_log.csv`) is written after every
//! epoch, with Adam's state in `optimizer/` (weights as burnpack, which keeps the parameter
//! ids the moments are keyed by, the optimiser record, and the epoch they belong to);
//! `resume` continues from it — weights, schedule and moments — so that an interrupted run
//! reaches its planned end as an uninterrupted one would.

use super::config::{PoseNetConfig, Role, TrainConfig};
use super::data::{self, Frame, ObjectSet, Sample, Targets, View};
use super::model::{self, DehazeSpec, EpochLog, ModelInfo};
use super::net::{NetOutput, PoseNet};
use crate::attention::Restorer;
use crate::dataset::{Condition, Dataset, FrameRef};
use crate::error::{Error, Result};
use burn::module::Module;
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Int, Tensor, TensorData};
use std::path::PathBuf;
use std::sync::Arc;

/// What to train.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// Architecture (ignored for students, which take the teacher's).
    pub net: PoseNetConfig,
    /// Settings.
    pub train: TrainConfig,
    /// Split to train on.
    pub split: String,
    /// Objects (empty: every object with keypoints).
    pub objects: Vec<u32>,
    /// Teacher model directory (students).
    pub teacher: Option<PathBuf>,
    /// Dehazing of the aerosol frames (students); a relative model path is taken from
    /// `out`, then from the working directory.
    pub dehaze: Option<DehazeSpec>,
    /// Continue from the checkpoint in `out`.
    pub resume: bool,
    /// Teachers: start from this model directory's weights (a new run: epochs from 0,
    /// Adam afresh). Its network may differ from `net` in what is not a weight's shape
    /// (image scale, points, crop) and in its coordinate and fragment heads (those `net`
    /// adds start as initialised).
    pub init: Option<PathBuf>,
    /// A [`crate::attention::cache::DehazeCache`] folder for the students' restorations.
    pub dehaze_cache: Option<PathBuf>,
    /// Use at most this many frames (0: all).
    pub max_frames: usize,
    /// Model directory to write.
    pub out: PathBuf,
    /// Compute device (`cpu` or `cuda`).
    pub device: String,
}

/// A training frame with the views its role needs.
struct TrainFrame {
    frame: Frame,
    clean: Option<View>,
    aerosol: Option<View>,
}

/// Reads a frame's views at the network scale: clean (teachers, and students that
/// distil) and aerosol (students; the raw image, no attention yet).
pub(crate) fn load_views(
    f: &FrameRef,
    scale: f64,
    want_clean: bool,
    want_aerosol: bool,
) -> Result<(Option<View>, Option<View>)> {
    use crate::io::png;
    let clean = if want_clean {
        let depth = png::read_depth(
            &f.scene.depth_path(Condition::Clean, f.im_id),
            f.camera.depth_scale,
        )?;
        let rgb = png::read_rgb(&f.scene.rgb_path(Condition::Clean, f.im_id))?;
        Some(View {
            depth,
            image: data::network_image(&rgb, scale),
            attention: None,
        })
    } else {
        None
    };
    let aer = match want_aerosol {
        true => {
            let dpath = f.scene.depth_path(Condition::Aerosol, f.im_id);
            let rpath = f.scene.rgb_path(Condition::Aerosol, f.im_id);
            if !dpath.exists() || !rpath.exists() {
                return Err(Error::invalid(
                    if dpath.exists() { &rpath } else { &dpath },
                    "aerosol frame",
                    "missing: this model takes aerosol frames (the scene has none)",
                ));
            }
            let depth = png::read_depth(&dpath, f.camera.depth_scale)?;
            let rgb = data::network_image(&png::read_rgb(&rpath)?, scale);
            Some(View {
                depth,
                image: rgb,
                attention: None,
            })
        }
        false => None,
    };
    Ok((clean, aer))
}

/// How a student's aerosol frames are dehazed at load.
#[derive(Clone, Copy)]
struct Dehazing<'a> {
    restorer: &'a Restorer,
    /// Keep the raw aerosol RGB (attention only).
    raw_rgb: bool,
    cache: Option<&'a crate::attention::cache::DehazeCache>,
}

fn load_frames(
    frames: &[FrameRef],
    objects: &ObjectSet,
    scale: f64,
    want_clean: bool,
    want_aerosol: bool,
    aerosol: Option<Dehazing>,
    variant: &super::config::Variant,
) -> Result<Vec<TrainFrame>> {
    use rayon::prelude::*;
    let mut gts = std::collections::BTreeMap::new();
    for f in frames {
        if let std::collections::btree_map::Entry::Vacant(e) = gts.entry(f.scene.id) {
            e.insert(crate::dataset::bop::read_scene_gt(&f.scene.gt_path())?);
        }
    }
    frames
        .par_iter()
        .map(|f| {
            let k = f.camera.intrinsics_of(&f.scene.camera_path(), f.im_id)?;
            let (clean, mut aer) = load_views(f, scale, want_clean, want_aerosol)?;
            if let (Some(v), Some(dh)) = (aer.as_mut(), aerosol) {
                let d = match dh.cache {
                    Some(c) => c.run(dh.restorer, &v.image)?,
                    None => dh.restorer.run(&v.image),
                };
                if !dh.raw_rgb {
                    v.image = d.restored;
                }
                v.attention = Some(d.attention);
            }
            if let (Some(v), Some(c)) = (aer.as_mut(), variant.depth_completion) {
                v.depth = crate::completion::complete(&v.depth, &c.method(), Some(&v.image));
            }
            if let (Some(v), true) = (aer.as_mut(), variant.frame_smooth) {
                super::crop::smooth_frame(&mut v.depth);
            }
            let size = clean
                .as_ref()
                .or(aer.as_ref())
                .map(|v| v.depth.size())
                .unwrap_or(crate::image::ImageSize::new(0, 0));
            let empty = Vec::new();
            let gt = gts
                .get(&f.scene.id)
                .and_then(|g| g.get(&f.im_id))
                .unwrap_or(&empty);
            let (labels, poses) = data::read_labels(f, gt, objects, size)?;
            Ok(TrainFrame {
                frame: Frame {
                    scene_id: f.scene.id,
                    im_id: f.im_id,
                    k,
                    labels,
                    poses,
                },
                clean,
                aerosol: aer,
            })
        })
        .collect()
}

/// One item of a batch: the sample the trained network sees, its targets, and (students
/// that distil) the teacher's sample on the same pixels.
struct Item {
    sample: Sample,
    targets: Targets,
    teacher: Option<Sample>,
}

/// What one training item is cut from: a frame, and for a crop model the instance (an
/// index into the frame's GT poses) the crop is centred on.
#[derive(Debug, Clone, Copy)]
struct ItemRef {
    frame: usize,
    instance: Option<usize>,
}

/// Fewest pixels of an instance's visible mask for a crop around it to be a training
/// item (a crop of an object hidden but for a sliver teaches nothing).
const MIN_CROP_INSTANCE_PIXELS: usize = 200;

/// The items of an epoch: every frame (whole-frame models), or every target instance
/// with at least [`MIN_CROP_INSTANCE_PIXELS`] visible pixels (crop models).
fn item_refs(set: &[TrainFrame], crop: bool) -> Vec<ItemRef> {
    let mut out = Vec::new();
    for (i, tf) in set.iter().enumerate() {
        if !crop {
            out.push(ItemRef {
                frame: i,
                instance: None,
            });
            continue;
        }
        for (j, (cls, _)) in tf.frame.poses.iter().enumerate() {
            let n = tf
                .frame
                .labels
                .iter()
                .filter(|&&l| l as usize == *cls)
                .count();
            if n >= MIN_CROP_INSTANCE_PIXELS {
                out.push(ItemRef {
                    frame: i,
                    instance: Some(j),
                });
            }
        }
    }
    out
}

/// The 3-D centre (m) of instance `j` of a frame.
fn instance_centre(frame: &Frame, objects: &ObjectSet, j: usize) -> (usize, [f64; 3]) {
    let (cls, pose) = &frame.poses[j];
    let q = objects.posed_centre(*cls, pose);
    (*cls, [q.x, q.y, q.z])
}

#[allow(clippy::too_many_arguments)]
fn make_item(
    tf: &TrainFrame,
    at: ItemRef,
    cfg: &PoseNetConfig,
    tc: &TrainConfig,
    objects: &ObjectSet,
    epoch: usize,
    index: usize,
    with_attention: bool,
) -> Option<Item> {
    let mut rng = data::rng_for(tc.seed, epoch as u64, index as u64);
    let distil = tc.role == Role::Student && !tc.variant.no_distill;
    let (view, other) = match tc.role {
        Role::Teacher => (tf.clean.as_ref()?, None),
        Role::Student => (
            tf.aerosol.as_ref()?,
            if distil { tf.clean.as_ref() } else { None },
        ),
    };
    // the crop (dynamic zoom-in around the GT centre) or the whole frame
    let (view, other, k, labels, origin, filled) = match (&cfg.crop, at.instance) {
        (Some(cc), Some(j)) => {
            let (cls, centre) = instance_centre(&tf.frame, objects, j);
            let d = objects.diameters[cls - 1];
            let w = super::crop::Window::jittered(&tf.frame.k, centre, d, cc, &mut rng)?;
            // the localiser's centre error, as the window's shift: the window centre
            // at the object's depth, the depth itself off by up to ± shift · d
            let z = centre[2] + rand::Rng::random_range(&mut rng, -1.0..1.0) * cc.jitter_shift * d;
            let half = w.side as f64 / 2.0;
            let p = w
                .intrinsics(&tf.frame.k)
                .back_project(half - 0.5, half - 0.5, z);
            let origin = [p.x as f32, p.y as f32, p.z as f32];
            let cut = |v: &data::View, labels: &[u8], prep: super::crop::Prep| {
                super::crop::metric_crop(v, &tf.frame.k, labels, &w, cc, [p.x, p.y, p.z], d, prep)
            };
            // the student's depth prepared (the teacher's clean depth as it is)
            let prep = tc.variant.crop_prep();
            let c = cut(view, &tf.frame.labels, prep);
            let o = other.map(|o| cut(o, &[], Default::default()).view);
            (
                std::borrow::Cow::Owned(c.view),
                o.map(std::borrow::Cow::Owned),
                c.k,
                std::borrow::Cow::Owned(c.labels),
                origin,
                c.filled,
            )
        }
        _ => (
            std::borrow::Cow::Borrowed(view),
            other.map(std::borrow::Cow::Borrowed),
            tf.frame.k,
            std::borrow::Cow::Borrowed(tf.frame.labels.as_slice()),
            [0.0f32; 3],
            Vec::new(),
        ),
    };
    let pixels = data::choose_cloud(cfg, &view.depth, other.as_ref().map(|o| &o.depth), &mut rng)?;
    let mut v = view.into_owned();
    if tc.augment {
        v.image = data::augment(&v.image, &mut rng);
    }
    let mut sample = data::build_sample(cfg, &v, &k, &pixels, &labels, with_attention, origin);
    data::mark_filled(&mut sample, &filled, with_attention);
    let targets = data::targets(&sample, &tf.frame, objects);
    let teacher = other.map(|o| data::build_sample(cfg, &o, &k, &pixels, &labels, false, origin));
    Some(Item {
        sample,
        targets,
        teacher,
    })
}

/// Segmentation (focal, γ = 2), keypoint and centre offset losses (FFB6D's).
pub struct KpLosses {
    /// Focal loss.
    pub seg: Tensor<1>,
    /// Keypoint offsets (L1).
    pub kp: Tensor<1>,
    /// Centre offsets (L1).
    pub ctr: Tensor<1>,
    /// Model-frame coordinates (L1), with a coordinate head and its targets.
    pub coord: Option<Tensor<1>>,
}

/// FFB6D's losses on a batch of `b` samples of `n` points.
#[allow(clippy::too_many_arguments)]
pub fn kp_losses(
    out: &NetOutput,
    labels: &[u8],
    kp_targ: &[f32],
    ctr_targ: &[f32],
    coord_targ: Option<&[f32]>,
    b: usize,
    n: usize,
    dev: &Device,
) -> KpLosses {
    let rows = b * n;
    let n_kp = kp_targ.len() / rows / 3;
    let lab: Vec<i64> = labels.iter().map(|&l| i64::from(l)).collect();
    let lab_t: Tensor<2, Int> = Tensor::from_data(TensorData::new(lab, [rows, 1]), dev);
    let logp = log_softmax(out.seg.clone(), 1).gather(1, lab_t);
    let pt = logp.clone().exp();
    let seg = ((pt.neg() + 1.0).powi_scalar(2) * logp).neg().mean();
    let w: Vec<f32> = labels.iter().map(|&l| f32::from(u8::from(l > 0))).collect();
    let w_t: Tensor<2> = Tensor::from_data(TensorData::new(w, [rows, 1]), dev);
    let count = w_t.clone().reshape([b, n]).sum_dim(1).reshape([b, 1]) + 1e-3;
    let off = |pred: Tensor<2>, targ: &[f32], m: usize| -> Tensor<1> {
        let t: Tensor<2> = Tensor::from_data(TensorData::new(targ.to_vec(), [rows, 3 * m]), dev);
        let d = (pred - t).abs() * w_t.clone().expand([rows, 3 * m]);
        let per = d
            .reshape([b, n, m, 3])
            .sum_dim(3)
            .sum_dim(1)
            .reshape([b, m]);
        (per / count.clone().expand([b, m])).mean()
    };
    KpLosses {
        seg,
        kp: off(out.kp.clone(), kp_targ, n_kp),
        ctr: off(out.ctr.clone(), ctr_targ, 1),
        coord: out.coord.clone().zip(coord_targ).map(|(c, t)| off(c, t, 1)),
    }
}

/// The dense heads' losses (localiser): focal segmentation over every pixel (weighted by
/// [`seg_weights`] with `seg_balance`), and L1
/// centre offsets summed over xyz, averaged over each sample's object pixels with depth.
pub fn pixel_losses(
    seg: Tensor<2>,
    ctr: Tensor<2>,
    samples: &[&Sample],
    targets: &[&Targets],
    seg_balance: f32,
    dev: &Device,
) -> (Tensor<1>, Tensor<1>) {
    let b = samples.len();
    let hw = samples[0].pix_labels.len();
    let rows = b * hw;
    let lab: Vec<i64> = samples
        .iter()
        .flat_map(|s| s.pix_labels.iter().map(|&l| i64::from(l)))
        .collect();
    let sw_lab = lab.clone();
    let lab_t: Tensor<2, Int> = Tensor::from_data(TensorData::new(lab, [rows, 1]), dev);
    let logp = log_softmax(seg, 1).gather(1, lab_t);
    let pt = logp.clone().exp();
    let focal = ((pt.neg() + 1.0).powi_scalar(2) * logp).neg();
    let sw = seg_weights(&sw_lab, seg_balance);
    let sw_t: Tensor<2> = Tensor::from_data(TensorData::new(sw, [rows, 1]), dev);
    let l_seg = (focal * sw_t).sum();
    let w: Vec<f32> = samples
        .iter()
        .flat_map(|s| {
            s.pix_labels
                .iter()
                .zip(&s.pix_valid)
                .map(|(&l, &v)| f32::from(u8::from(l > 0 && v)))
        })
        .collect();
    let w_t: Tensor<2> = Tensor::from_data(TensorData::new(w, [rows, 1]), dev);
    let count = w_t.clone().reshape([b, hw]).sum_dim(1).reshape([b, 1]) + 1e-3;
    let t: Vec<f32> = targets
        .iter()
        .flat_map(|t| t.pix_ctr.iter().copied())
        .collect();
    let t: Tensor<2> = Tensor::from_data(TensorData::new(t, [rows, 3]), dev);
    let d = (ctr - t).abs() * w_t.expand([rows, 3]);
    let per = d.reshape([b, hw, 3]).sum_dim(2).sum_dim(1).reshape([b, 1]);
    (l_seg, (per / count).mean())
}

/// Per-pixel weights of the segmentation loss, summing to 1: `1 − balance` of the
/// weight spread evenly over the pixels (a plain mean), `balance` spread evenly over the
/// classes present and, within a class, over its pixels (a class-balanced mean: an
/// object that covers 1 % of the frame weighs as much as the background).
pub fn seg_weights(labels: &[i64], balance: f32) -> Vec<f32> {
    let n = labels.len().max(1) as f32;
    let mut count = std::collections::BTreeMap::<i64, usize>::new();
    for &l in labels {
        *count.entry(l).or_default() += 1;
    }
    let k = count.len().max(1) as f32;
    labels
        .iter()
        .map(|l| (1.0 - balance) / n + balance / (k * count[l] as f32))
        .collect()
}

/// Weights of the distillation loss at one level: the `top` fraction of each sample's
/// `n_l` points with the highest attention get their attention (+ 10⁻³) as weight, the
/// others 0.
pub fn distill_weights(attention: &[&[f32]], n_l: usize, top: f64) -> Vec<f32> {
    let mut w = Vec::with_capacity(attention.len() * n_l);
    for a in attention {
        let a = &a[..n_l];
        let keep = ((n_l as f64 * top).ceil() as usize).clamp(1, n_l);
        let mut order: Vec<usize> = (0..n_l).collect();
        order.sort_by(|&i, &j| a[j].total_cmp(&a[i]).then(i.cmp(&j)));
        let mut ws = vec![0f32; n_l];
        for &i in &order[..keep] {
            ws[i] = a[i] + 1e-3;
        }
        w.extend(ws);
    }
    w
}

/// 1 − cos between student and teacher features, weighted: Σ w (1 − cos) / Σ w.
pub fn distill_loss(student: Tensor<2>, teacher: Tensor<2>, w: Tensor<1>) -> Tensor<1> {
    let [r, _] = student.dims();
    let dot = (student.clone() * teacher.clone()).sum_dim(1).reshape([r]);
    let ns = student.powi_scalar(2).sum_dim(1).reshape([r]).sqrt();
    let nt = teacher.powi_scalar(2).sum_dim(1).reshape([r]).sqrt();
    let cos = dot / (ns * nt + 1e-8);
    let total = w.clone().sum() + 1e-8;
    ((cos.neg() + 1.0) * w).sum() / total
}

fn lr_at(tc: &TrainConfig, step: usize, total: usize) -> f64 {
    let warm = (total / 50).max(1);
    if step < warm {
        return tc.lr * (step + 1) as f64 / warm as f64;
    }
    let t = (step - warm) as f64 / (total - warm).max(1) as f64;
    let lo = tc.lr * 0.01;
    lo + 0.5 * (tc.lr - lo) * (1.0 + (std::f64::consts::PI * t).cos())
}

/// The training settings' ranges (a library caller has no clap to check them).
fn check_settings(tc: &TrainConfig) -> Result<()> {
    let checks = [
        ("epochs", tc.epochs > 0, "expected at least 1"),
        ("batch", tc.batch > 0, "expected at least 1"),
        (
            "lr",
            tc.lr > 0.0 && tc.lr.is_finite(),
            "expected a number > 0",
        ),
        (
            "distill_top",
            tc.distill_top > 0.0 && tc.distill_top <= 1.0,
            "expected a number in (0, 1]",
        ),
        (
            "seg_balance",
            (0.0..=1.0).contains(&tc.seg_balance),
            "expected a number in [0, 1]",
        ),
    ];
    if let Some((name, _, want)) = checks.iter().find(|c| !c.1) {
        return Err(Error::setting(*name, *want));
    }
    Ok(())
}

/// The teacher a student starts from and distils from (`None` for a teacher, and for a
/// student trained from scratch without distillation).
fn load_teacher(
    tc: &TrainConfig,
    opts: &TrainOptions,
    base: &Device,
) -> Result<(Option<ModelInfo>, Option<PoseNet>)> {
    Ok(match (tc.role, &opts.teacher) {
        (Role::Student, Some(dir)) => {
            let (i, n) = model::load(dir, base)?;
            if i.train.role != Role::Teacher {
                return Err(Error::invalid(
                    dir.join("config.json"),
                    "train.role",
                    "expected a teacher model",
                ));
            }
            (Some(i), Some(n))
        }
        (Role::Student, None) if !(tc.variant.no_distill && tc.variant.from_scratch) => {
            return Err(Error::setting(
                "teacher",
                "a student needs a teacher model to start from and distil from (or no distillation and training from scratch)",
            ))
        }
        _ => (None, None),
    })
}

/// The objects to train on: the teacher's (a student), else those asked for, else every
/// object with keypoints.
fn object_ids(ds: &Dataset, opts: &TrainOptions, teacher: Option<&ModelInfo>) -> Result<Vec<u32>> {
    Ok(if let Some(t) = teacher {
        if !opts.objects.is_empty() && opts.objects != t.objects {
            return Err(Error::setting(
                "objects",
                format!(
                    "{:?} differ from the teacher's objects {:?}",
                    opts.objects, t.objects
                ),
            ));
        }
        t.objects.clone()
    } else if opts.objects.is_empty() {
        crate::dataset::keypoints::read(ds)?
            .keys()
            .copied()
            .collect()
    } else {
        opts.objects.clone()
    })
}

/// The split's frames of the objects, at most `max_frames` of them, evenly spaced.
fn select_frames(ds: &Dataset, opts: &TrainOptions, ids: &[u32]) -> Result<Vec<FrameRef>> {
    let mut frames = ds.frames(&opts.split, ids)?;
    if opts.max_frames > 0 && frames.len() > opts.max_frames {
        let step = frames.len() as f64 / opts.max_frames as f64;
        frames = (0..opts.max_frames)
            .map(|i| frames[(i as f64 * step) as usize].clone())
            .collect();
    }
    if frames.is_empty() {
        return Err(Error::Usage(format!(
            "split {}: no frames of objects {ids:?}",
            opts.split
        )));
    }
    Ok(frames)
}

/// The network to train and, when it resumes with them, Adam's moments: the checkpoint
/// in `opts.out` (`resume`; its epochs and history go into `info`), else the teacher's
/// weights widened to the student's input (a student not from scratch), else new weights.
fn start_network(
    opts: &TrainOptions,
    info: &mut ModelInfo,
    ad: &Device,
    log: &dyn Fn(&str),
) -> Result<(PoseNet, Option<burn::optim::ModuleOptimizer>)> {
    let mut resumed_optim = None;
    let net = if opts.resume && opts.out.join("config.json").exists() {
        let (prev, n) = model::load(&opts.out, ad)?;
        // a checkpoint made before `head_scale` (1) goes on with its own scale, though
        // the preset's is now 0.1
        let mut want = info.net.clone();
        want.head_scale = prev.net.head_scale;
        // N is how many points are drawn, not a weight's shape: a run may go on with
        // another (the step's cost grows with it)
        want.points = prev.net.points;
        // nor is the image scale (the RGB a crop is resampled from)
        want.image_scale = prev.net.image_scale;
        if prev.net != want
            || prev.objects != info.objects
            || prev.in_dim != info.in_dim
            || prev.train.role != info.train.role
        {
            return Err(Error::invalid(
                opts.out.join("config.json"),
                "net",
                "--resume: the checkpoint is of another network, role or object set",
            ));
        }
        if prev.net.points != info.net.points {
            log(&format!(
                "resuming with N = {} points per cloud (the checkpoint was trained with {})",
                info.net.points, prev.net.points
            ));
        }
        if prev.net.image_scale != info.net.image_scale {
            log(&format!(
                "resuming with image scale {} (the checkpoint was trained at {})",
                info.net.image_scale, prev.net.image_scale
            ));
        }
        info.net = PoseNetConfig {
            points: info.net.points,
            image_scale: info.net.image_scale,
            ..prev.net.clone()
        };
        info.epochs_done = prev.epochs_done;
        info.history = prev.history;
        info.precise_bn = prev.precise_bn;
        info.init = prev.init;
        // Adam's moments (and the weights they go with), when the checkpoint has the
        // optimiser state of its epoch
        let n = if optimizer_state_exists(&opts.out, info.epochs_done) {
            let (n, o) = load_optimizer_state(&opts.out, info.epochs_done, n)?;
            resumed_optim = Some(o);
            log(&format!(
                "resuming after epoch {} with Adam's moments",
                info.epochs_done
            ));
            n
        } else {
            log(&format!(
                "resuming after epoch {} (no optimiser state of that epoch: Adam starts afresh)",
                info.epochs_done
            ));
            n
        };
        n
    } else if let Some(dir) = &opts.init {
        let prev = model::read_info(dir)?;
        let mut want = info.net.clone();
        want.image_scale = prev.net.image_scale;
        want.points = prev.net.points;
        want.crop = prev.net.crop.clone();
        want.coord_head = prev.net.coord_head;
        want.fragments = prev.net.fragments;
        want.fps_pool = prev.net.fps_pool;
        if prev.net != want || prev.objects != info.objects || prev.in_dim != info.in_dim {
            return Err(Error::invalid(
                dir.join("config.json"),
                "net",
                "--init: a network of another architecture or object set (only the image scale, points, point order, crop and new heads may differ)",
            ));
        }
        // heads the model lacks start as initialised
        let mut fresh = Vec::new();
        if info.net.coord_head && !prev.net.coord_head {
            fresh.push("coord");
        }
        if info.net.fragments > 0 && prev.net.fragments == 0 {
            fresh.push("frag");
        }
        let n = PoseNet::new(&info.net, info.in_dim, info.objects.len() + 1, ad);
        let n = model::load_weights(dir, n, &fresh)?;
        info.init = Some(format!("{} ({} epochs)", dir.display(), prev.epochs_done));
        log(&format!(
            "starting from the weights of {} ({} epochs){}",
            dir.display(),
            prev.epochs_done,
            if fresh.is_empty() {
                String::new()
            } else {
                format!("; new heads start afresh: {}", fresh.join(", "))
            }
        ));
        n
    } else if let (Some(dir), false) = (&opts.teacher, info.train.variant.from_scratch) {
        let (_, n) = model::load(dir, ad)?;
        n.widen_input(info.in_dim)
    } else {
        PoseNet::new(&info.net, info.in_dim, info.objects.len() + 1, ad)
    };
    Ok((net, resumed_optim))
}

/// What a training step needs besides the network and the batch.
struct StepContext<'a> {
    tc: &'a TrainConfig,
    /// Points per sample.
    n: usize,
    /// Points per level of the point pyramid.
    sizes: &'a [usize],
    /// The teacher, when the student distils.
    teacher: Option<&'a PoseNet>,
    /// The device with autodiff (the network) and without (the teacher).
    ad: &'a Device,
    base: &'a Device,
    /// The objects (their surface fragments, for the fragment head's labels).
    objects: &'a ObjectSet,
}

/// The fragment head's loss: cross-entropy of each object point's fragment (the one
/// nearest its model-frame position, from the coordinate targets), averaged over the
/// batch's object points.
pub fn fragment_loss(
    logits: Tensor<2>,
    labels: &[u8],
    coord_targ: &[f32],
    objects: &ObjectSet,
    dev: &Device,
) -> Tensor<1> {
    let rows = labels.len();
    let (frag, w): (Vec<i64>, Vec<f32>) = labels
        .iter()
        .enumerate()
        .map(|(i, &l)| {
            if l == 0 || objects.fragments.is_empty() {
                return (0, 0.0);
            }
            let m = [0, 1, 2].map(|d| f64::from(coord_targ[i * 3 + d]));
            (objects.fragment_of(usize::from(l), m) as i64, 1.0)
        })
        .unzip();
    let count = w.iter().sum::<f32>().max(1.0);
    let f_t: Tensor<2, Int> = Tensor::from_data(TensorData::new(frag, [rows, 1]), dev);
    let w_t: Tensor<2> = Tensor::from_data(TensorData::new(w, [rows, 1]), dev);
    let logp = log_softmax(logits, 1).gather(1, f_t);
    (logp * w_t).sum().neg() / f64::from(count)
}

/// The loss of one batch to back-propagate; the values to log (total, segmentation,
/// keypoints, centres, distillation); and the coordinate and fragment losses (models with
/// those heads).
fn batch_loss(
    net: &PoseNet,
    items: &[Item],
    cx: &StepContext,
) -> (Tensor<1>, [f64; 5], [Option<f64>; 2]) {
    let tc = cx.tc;
    let b = items.len();
    let samples: Vec<&Sample> = items.iter().map(|i| &i.sample).collect();
    let input = data::batch(&samples, cx.ad);
    let out = net.forward(&input);
    let labels: Vec<u8> = items
        .iter()
        .flat_map(|i| i.sample.labels.iter().copied())
        .collect();
    let kp_t: Vec<f32> = items
        .iter()
        .flat_map(|i| i.targets.kp.iter().copied())
        .collect();
    let ctr_t: Vec<f32> = items
        .iter()
        .flat_map(|i| i.targets.ctr.iter().copied())
        .collect();
    let coord_t: Vec<f32> = items
        .iter()
        .flat_map(|i| i.targets.coord.iter().copied())
        .collect();
    let mut l = kp_losses(&out, &labels, &kp_t, &ctr_t, Some(&coord_t), b, cx.n, cx.ad);
    if let Some((ps, pc)) = out.pixels.clone() {
        // the localiser's dense heads, reported with the point terms
        let ts: Vec<&Targets> = items.iter().map(|i| &i.targets).collect();
        let (a, c) = pixel_losses(ps, pc, &samples, &ts, tc.seg_balance as f32, cx.ad);
        l.seg = l.seg + a;
        l.ctr = l.ctr + c;
    }
    let mut l_kp = l.seg.clone() * 2.0 + l.kp.clone() + l.ctr.clone();
    let mut coord = None;
    if let Some(c) = l.coord.clone() {
        coord = Some(f64::from(c.clone().into_scalar::<f32>()));
        l_kp = l_kp + c;
    }
    let mut frag = None;
    if let Some(f) = out.frag.clone() {
        let lf = fragment_loss(f, &labels, &coord_t, cx.objects, cx.ad);
        frag = Some(f64::from(lf.clone().into_scalar::<f32>()));
        l_kp = l_kp + lf * tc.lambda_frag;
    }
    let mut loss = if tc.variant.no_kp_loss {
        l_kp.clone() * 0.0
    } else {
        l_kp.clone() * tc.lambda_kp
    };
    let mut l_d_val = 0.0;
    if let Some(tn) = cx.teacher {
        let ts: Vec<&Sample> = items
            .iter()
            .map(|i| i.teacher.as_ref().expect("teacher sample"))
            .collect();
        let t_out = tn.forward(&data::batch(&ts, cx.base));
        let att: Vec<&[f32]> = items
            .iter()
            .map(|i| i.sample.attention.as_slice())
            .collect();
        let mut ld: Option<Tensor<1>> = None;
        for (lvl, (sf, tf)) in out.features.iter().zip(t_out.features).enumerate() {
            let nl = cx.sizes[lvl + 1];
            let w = distill_weights(&att, nl, tc.distill_top);
            let w_t = Tensor::<1>::from_data(TensorData::new(w, [b * nl]), cx.ad);
            let tf = Tensor::<2>::from_data(tf.into_data(), cx.ad);
            let term = distill_loss(sf.clone(), tf, w_t);
            ld = Some(match ld {
                Some(x) => x + term,
                None => term,
            });
        }
        let ld = ld.expect("4 levels") / 4.0;
        l_d_val = f64::from(ld.clone().into_scalar::<f32>());
        loss = loss + ld * tc.lambda_distill;
    }
    let vals = [
        f64::from(loss.clone().into_scalar::<f32>()),
        f64::from(l.seg.into_scalar::<f32>()),
        f64::from(l.kp.into_scalar::<f32>()),
        f64::from(l.ctr.into_scalar::<f32>()),
        l_d_val,
    ];
    (loss, vals, [coord, frag])
}

/// The error of an epoch whose loader thread panicked (the last checkpoint is kept).
fn loader_panicked(panic: &(dyn std::any::Any + Send), epoch: usize) -> Error {
    let msg = panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "no message".into());
    Error::Internal(format!(
        "epoch {}: the training data loader panicked ({msg}); the checkpoint of epoch {} is kept",
        epoch + 1,
        epoch
    ))
}

/// The checkpoint of an epoch: weights, `config.json` and `train_log.csv`, then Adam's
/// state, stamped with its epoch last (so that a stamp always names complete moments).
fn save_checkpoint(
    out: &std::path::Path,
    info: &ModelInfo,
    net: &PoseNet,
    optim: &burn::optim::ModuleOptimizer,
) -> Result<()> {
    // The order makes a kill at any moment resumable to the same end: first this epoch's
    // optimiser state beside the last one's, then the model, whose config.json (written
    // after the weights) is the commit point, then the old state goes. Until config.json
    // says epoch k, the state of k − 1 is there, and its weights replace whatever
    // model.safetensors holds.
    save_optimizer_state(out, info.epochs_done, net, optim)?;
    model::save(out, info, &net.valid())?;
    remove_other_optimizer_states(out, info.epochs_done);
    Ok(())
}

/// Trains a model and writes its directory after every epoch. `log` receives one line
/// per epoch (and start-up notes); `progress` counts the steps of each epoch.
pub fn train(
    ds: &Dataset,
    opts: &TrainOptions,
    log: &dyn Fn(&str),
    progress: &dyn crate::progress::Progress,
) -> Result<ModelInfo> {
    use burn::optim::{AdamConfig, GradientsParams};
    let tc = opts.train.clone();
    check_settings(&tc)?;
    if tc.role == Role::Student {
        ds.require_pairs(
            &opts.split,
            "a student learns on the aerosol half and (distilled) from the clean half",
        )?;
    }
    let base = super::device(&opts.device)?;
    base.seed(tc.seed);
    let ad = base.clone().autodiff();
    // teacher, architecture and objects
    let (teacher_info, teacher_net) = load_teacher(&tc, opts, &base)?;
    let cfg = teacher_info
        .as_ref()
        .map_or(opts.net.clone(), |t| t.net.clone());
    cfg.check().map_err(crate::error::FieldError::as_setting)?;
    let objects_ids = object_ids(ds, opts, teacher_info.as_ref())?;
    let objects =
        ObjectSet::load(ds, &objects_ids, cfg.keypoints)?.with_fragments(ds, cfg.fragments)?;
    if tc.variant.crop_prep() != super::crop::Prep::default() && cfg.crop.is_none() {
        return Err(Error::setting(
            "variant",
            "only a crop model (the second stage) smooths or fills its crops' depth",
        ));
    }
    if tc.variant.frame_smooth && cfg.crop.is_some() {
        return Err(Error::setting(
            "variant",
            "only a whole-frame model (a localiser) smooths the whole frame's depth; a crop model smooths its crops'",
        ));
    }
    let with_attention = tc.role == Role::Student && !tc.variant.no_attention;
    let in_dim = if with_attention { 10 } else { 9 };
    let distil = tc.role == Role::Student && !tc.variant.no_distill;
    if tc.variant.no_kp_loss && !distil {
        return Err(Error::setting(
            "no_kp_loss",
            "without the keypoint loss only distillation trains: it cannot go with no_distill",
        ));
    }
    // dehazing
    // raw RGB without attention needs no dehazing at all (the FFB6D-on-aerosol baseline)
    let needs_dehaze = !(tc.variant.no_dehaze && tc.variant.no_attention);
    let dehaze = match tc.role {
        Role::Student if needs_dehaze => {
            let spec = opts
                .dehaze
                .clone()
                .ok_or_else(|| Error::setting("dehaze", "a student needs a dehazing method"))?;
            Some((spec.restorer(&opts.out)?, spec))
        }
        _ => None,
    };
    let frames = select_frames(ds, opts, &objects_ids)?;
    log(&format!(
        "loading {} frames of split {}",
        frames.len(),
        opts.split
    ));
    let t0 = std::time::Instant::now();
    let cache = match (&opts.dehaze_cache, &dehaze) {
        (Some(dir), Some((r, _))) => Some(crate::attention::cache::DehazeCache::open(dir, r)?),
        _ => None,
    };
    let set = load_frames(
        &frames,
        &objects,
        cfg.image_scale,
        tc.role == Role::Teacher || distil,
        tc.role == Role::Student,
        dehaze.as_ref().map(|(d, _)| Dehazing {
            restorer: d,
            raw_rgb: tc.variant.no_dehaze,
            cache: cache.as_ref(),
        }),
        &tc.variant,
    )?;
    let cached = cache.as_ref().map_or(String::new(), |c| {
        let (hit, miss) = c.counts();
        format!(
            " ({hit} restorations read from {}, {miss} computed)",
            c.dir().display()
        )
    });
    log(&format!(
        "loaded in {:.1} s{cached}",
        t0.elapsed().as_secs_f64()
    ));
    let set = Arc::new(set);
    // network
    let mut info = ModelInfo {
        kind: model::KIND.into(),
        net: cfg.clone(),
        in_dim,
        objects: objects_ids.clone(),
        dehaze: dehaze.as_ref().map(|(_, s)| s.clone()),
        train: tc.clone(),
        teacher: opts.teacher.as_ref().map(|p| p.display().to_string()),
        data: format!(
            "{} split {}, {} frames",
            ds.root.display(),
            opts.split,
            set.len()
        ),
        epochs_done: 0,
        history: Vec::new(),
        parameters: 0,
        precise_bn: false,
        init: None,
    };
    let (mut net, resumed_optim) = start_network(opts, &mut info, &ad, log)?;
    info.parameters = net.num_params();
    log(&format!(
        "{} network, {} parameters, {} point channels, objects {:?}",
        cfg.preset, info.parameters, in_dim, objects_ids
    ));
    let mut optim = resumed_optim.unwrap_or_else(|| AdamConfig::new().init());
    let refs = Arc::new(item_refs(&set, cfg.crop.is_some()));
    if refs.is_empty() {
        return Err(Error::Usage(format!(
            "split {}: no instance of objects {objects_ids:?} with {MIN_CROP_INSTANCE_PIXELS} visible pixels",
            opts.split
        )));
    }
    if cfg.crop.is_some() {
        log(&format!("{} object crops per epoch", refs.len()));
    }
    let per_epoch = refs.len().div_ceil(tc.batch);
    let total = per_epoch * tc.epochs;
    let n = cfg.points;
    let sizes = cfg.level_sizes();
    let cx = StepContext {
        tc: &tc,
        n,
        sizes: &sizes,
        teacher: if distil { teacher_net.as_ref() } else { None },
        ad: &ad,
        base: &base,
        objects: &objects,
    };
    for epoch in info.epochs_done..tc.epochs {
        let te = std::time::Instant::now();
        // the epoch's order, then a producer thread drawing batches
        let mut order: Vec<usize> = (0..refs.len()).collect();
        {
            let mut rng = data::rng_for(tc.seed, epoch as u64, u64::MAX);
            rand::seq::SliceRandom::shuffle(order.as_mut_slice(), &mut rng);
        }
        let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<Item>>(2);
        let prod = {
            let set = Arc::clone(&set);
            let refs = Arc::clone(&refs);
            let cfg = cfg.clone();
            let tc = tc.clone();
            let objects = objects.clone();
            std::thread::spawn(move || {
                for chunk in order.chunks(tc.batch) {
                    let items: Vec<Item> = chunk
                        .iter()
                        .filter_map(|&i| {
                            let at = refs[i];
                            make_item(
                                &set[at.frame],
                                at,
                                &cfg,
                                &tc,
                                &objects,
                                epoch,
                                i,
                                with_attention,
                            )
                        })
                        .collect();
                    if tx.send(items).is_err() {
                        return;
                    }
                }
            })
        };
        let mut sums = [0f64; 5];
        let mut coord_sum = 0f64;
        let mut frag_sum = 0f64;
        let mut steps = 0usize;
        progress.start(per_epoch as u64, &format!("epoch {}", epoch + 1));
        // where the epoch's time goes: waiting for the loader, forward, backward + step
        let mut prof = [0f64; 3];
        let mut tw = std::time::Instant::now();
        for items in rx {
            prof[0] += tw.elapsed().as_secs_f64();
            if items.is_empty() {
                tw = std::time::Instant::now();
                continue;
            }
            let tf = std::time::Instant::now();
            let (loss, vals, [coord, frag]) = batch_loss(&net, &items, &cx);
            frag_sum += frag.unwrap_or(0.0);
            if let Some(c) = coord {
                coord_sum += c;
            }
            if !vals[0].is_finite() {
                return Err(Error::setting(
                    "lr",
                    format!(
                        "epoch {}: the loss is not finite: lower the learning rate",
                        epoch + 1
                    ),
                ));
            }
            for (s, v) in sums.iter_mut().zip(vals) {
                *s += v;
            }
            let tb = std::time::Instant::now();
            prof[1] += (tb - tf).as_secs_f64();
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            let lr = lr_at(&tc, epoch * per_epoch + steps, total);
            net = optim.step(lr, net, grads);
            prof[2] += tb.elapsed().as_secs_f64();
            steps += 1;
            progress.inc(1);
            tw = std::time::Instant::now();
        }
        progress.finish();
        log(&format!(
            "epoch {}: per step {:.0} ms waiting for data, {:.0} ms forward + losses, {:.0} ms backward + Adam",
            epoch + 1,
            1e3 * prof[0] / steps.max(1) as f64,
            1e3 * prof[1] / steps.max(1) as f64,
            1e3 * prof[2] / steps.max(1) as f64
        ));
        if let Err(panic) = prod.join() {
            return Err(loader_panicked(panic.as_ref(), epoch));
        }
        if cfg.coord_head {
            log(&format!(
                "epoch {}: coordinate loss {:.4}",
                epoch + 1,
                coord_sum / steps.max(1) as f64
            ));
        }
        if cfg.fragments > 0 {
            log(&format!(
                "epoch {}: fragment loss {:.4} (cross-entropy over {} fragments)",
                epoch + 1,
                frag_sum / steps.max(1) as f64,
                cfg.fragments
            ));
        }
        let m = |i: usize| sums[i] / steps.max(1) as f64;
        let entry = EpochLog {
            epoch: epoch + 1,
            loss: m(0),
            seg: m(1),
            kp: m(2),
            ctr: m(3),
            distill: m(4),
            seconds: te.elapsed().as_secs_f64(),
        };
        log(&format!(
            "epoch {:>3}/{}  loss {:.4}  seg {:.4}  kp {:.4}  ctr {:.4}  distill {:.4}  {:.0} s",
            entry.epoch,
            tc.epochs,
            entry.loss,
            entry.seg,
            entry.kp,
            entry.ctr,
            entry.distill,
            entry.seconds
        ));
        info.history.push(entry);
        info.epochs_done = epoch + 1;
        // new weights: the batch-norm statistics of an earlier end (a resumed, finished
        // run given more epochs) no longer describe them
        info.precise_bn = false;
        save_checkpoint(&opts.out, &info, &net, &optim)?;
    }
    if info.epochs_done == tc.epochs && !info.precise_bn {
        net = precise_bn(net, &set, &cfg, &tc, &objects, with_attention, &ad, log);
        info.precise_bn = true;
        model::save(&opts.out, &info, &net.valid())?;
    }
    Ok(info)
}

/// The folder of a checkpoint's optimiser state inside a model directory.
pub const OPTIMIZER_DIR: &str = "optimizer";

/// The files of epoch `epoch`'s optimiser state: the weights again as burnpack (which
/// keeps the parameter ids Adam's moments are keyed by; safetensors does not) and Adam's
/// record. Checkpoints made before the epoch was in the names have `weights.bpk`,
/// `adam.bpk` and `epoch.txt` (the epoch, written last).
fn optimizer_files(dir: &std::path::Path, epoch: usize) -> [std::path::PathBuf; 2] {
    let d = dir.join(OPTIMIZER_DIR);
    let legacy = std::fs::read_to_string(d.join("epoch.txt"))
        .ok()
        .and_then(|t| t.trim().parse::<usize>().ok())
        == Some(epoch);
    let named = [
        d.join(format!("weights-{epoch}.bpk")),
        d.join(format!("adam-{epoch}.bpk")),
    ];
    if legacy && !named.iter().all(|p| p.exists()) {
        [d.join("weights.bpk"), d.join("adam.bpk")]
    } else {
        named
    }
}

/// Whether `dir` holds the whole optimiser state of epoch `epoch`.
pub fn optimizer_state_exists(dir: &std::path::Path, epoch: usize) -> bool {
    optimizer_files(dir, epoch).iter().all(|p| p.exists())
}

/// Writes epoch `epoch`'s optimiser state ([`optimizer_files`]), each file under a
/// temporary name and renamed, beside any other epoch's.
pub fn save_optimizer_state(
    dir: &std::path::Path,
    epoch: usize,
    net: &PoseNet,
    optim: &burn::optim::ModuleOptimizer,
) -> Result<()> {
    use burn::store::{BurnpackStore, ModuleSnapshot};
    let d = dir.join(OPTIMIZER_DIR);
    std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
    let w = d.join(format!("weights-{epoch}.bpk"));
    let o = d.join(format!("adam-{epoch}.bpk"));
    let (wt, ot) = (d.join(".weights.bpk.tmp"), d.join(".adam.bpk.tmp"));
    // what a killed run left half-written (the optimiser's own writer adds a suffix)
    if let Ok(rd) = std::fs::read_dir(&d) {
        for e in rd.flatten() {
            let n = e.file_name().to_string_lossy().into_owned();
            if n.starts_with(".weights.bpk.tmp") || n.starts_with(".adam.bpk.tmp") {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    net.valid()
        .save_into(
            &mut BurnpackStore::from_file(&wt)
                .auto_extension(false)
                .overwrite(true),
        )
        .map_err(|e| Error::malformed(&w, "weights", e))?;
    optim
        .save(&ot)
        .map_err(|e| Error::invalid(&o, "optimizer", format!("{e:?}")))?;
    std::fs::rename(&wt, &w).map_err(|e| Error::io(&w, e))?;
    std::fs::rename(&ot, &o).map_err(|e| Error::io(&o, e))
}

/// Removes every optimiser state but epoch `keep`'s (and the old unnumbered layout).
fn remove_other_optimizer_states(dir: &std::path::Path, keep: usize) {
    let d = dir.join(OPTIMIZER_DIR);
    let mine = [format!("weights-{keep}.bpk"), format!("adam-{keep}.bpk")];
    let Ok(rd) = std::fs::read_dir(&d) else {
        return;
    };
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let state = name.ends_with(".bpk") || name == "epoch.txt";
        if state && !mine.contains(&name) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Reads epoch `epoch`'s optimiser state ([`save_optimizer_state`]): its weights into
/// `net` (values and parameter ids) and Adam.
pub fn load_optimizer_state(
    dir: &std::path::Path,
    epoch: usize,
    mut net: PoseNet,
) -> Result<(PoseNet, burn::optim::ModuleOptimizer)> {
    use burn::optim::AdamConfig;
    use burn::store::{BurnpackStore, ModuleSnapshot};
    let [w, o] = optimizer_files(dir, epoch);
    // read into memory: the next checkpoint replaces these files
    let bytes = |p: &std::path::Path| -> Result<burn::tensor::Bytes> {
        Ok(burn::tensor::Bytes::from_bytes_vec(
            std::fs::read(p).map_err(|e| Error::io(p, e))?,
        ))
    };
    let res = net
        .load_from(&mut BurnpackStore::from_bytes(Some(bytes(&w)?)))
        .map_err(|e| Error::malformed(&w, "weights", e))?;
    if !res.missing.is_empty() || !res.errors.is_empty() {
        return Err(Error::invalid(
            &w,
            "weights",
            "do not match the checkpoint's network",
        ));
    }
    let optim = AdamConfig::new()
        .init()
        .from_bytes(bytes(&o)?)
        .map_err(|e| Error::invalid(&o, "optimizer", format!("{e:?}")))?;
    Ok((net, optim))
}

/// Batches of the final re-estimation of the batch-norm statistics.
pub const PRECISE_BN_BATCHES: usize = 32;

/// Re-estimates every batch norm's running statistics as the plain average over
/// [`PRECISE_BN_BATCHES`] training batches (forward passes only, the weights fixed): the
/// exponential average of the last steps that training leaves behind is noisy, and it
/// is what inference uses.
#[allow(clippy::too_many_arguments)]
fn precise_bn(
    mut net: PoseNet,
    set: &[TrainFrame],
    cfg: &PoseNetConfig,
    tc: &TrainConfig,
    objects: &ObjectSet,
    with_attention: bool,
    ad: &Device,
    log: &dyn Fn(&str),
) -> PoseNet {
    let t = std::time::Instant::now();
    let momentum = net_momentum();
    // items in a shuffled order, so that every object is in the average
    let refs = item_refs(set, cfg.crop.is_some());
    let mut order: Vec<usize> = (0..refs.len()).collect();
    {
        let mut rng = data::rng_for(tc.seed, u64::MAX - 1, u64::MAX);
        rand::seq::SliceRandom::shuffle(order.as_mut_slice(), &mut rng);
    }
    let mut k = 0usize;
    let mut i = 0usize;
    while k < PRECISE_BN_BATCHES && i < order.len() * 2 {
        let items: Vec<Item> = (0..tc.batch)
            .filter_map(|j| {
                let f = order[(i + j) % order.len()];
                let at = refs[f];
                make_item(
                    &set[at.frame],
                    at,
                    cfg,
                    tc,
                    objects,
                    usize::MAX - 1,
                    f,
                    with_attention,
                )
            })
            .collect();
        i += tc.batch;
        if items.is_empty() {
            continue;
        }
        net.set_bn_momentum(1.0 / (k + 1) as f64);
        let samples: Vec<&Sample> = items.iter().map(|it| &it.sample).collect();
        let _ = net.forward(&data::batch(&samples, ad));
        k += 1;
    }
    net.set_bn_momentum(momentum);
    log(&format!(
        "batch-norm statistics re-estimated over {k} batches ({:.0} s)",
        t.elapsed().as_secs_f64()
    ));
    net
}

fn net_momentum() -> f64 {
    burn::nn::BatchNormConfig::new(1).momentum
}
