//! `ra6d infer`: dehaze → AGP in memory → network → per object MeanShift voting and the
//! Kabsch fit → BOP estimates, with per-stage timings.

use super::data::{self, ObjectSet};
use super::model::{self, DehazeSpec, ModelInfo};
use super::net::PoseNet;
use super::voting::{kabsch, mean_shift, MeanShiftConfig};
use crate::attention::{cap, dcp, CapParams, DcpParams, Dehazed};
use crate::dataset::{Dataset, FrameRef};
use crate::error::{Error, Result};
use crate::geometry::Pose;
use crate::image::RgbImage;
use burn::tensor::Device;
use nalgebra::Vector3;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// A dehazing method ready to run.
#[derive(Debug, Clone)]
pub enum Dehaze {
    /// The learned network.
    Net(Arc<crate::attention::net::Dehazer>),
    /// Dark channel prior.
    Dcp(DcpParams),
    /// Colour attenuation prior.
    Cap(CapParams),
}

impl Dehaze {
    /// Resolves a spec; a relative `model` path is taken from `base` (the pose model
    /// directory), then from the working directory.
    pub fn from_spec(spec: &DehazeSpec, base: &Path) -> Result<Dehaze> {
        match spec.method.as_str() {
            "net" => {
                let m = spec.model.as_ref().ok_or_else(|| {
                    Error::Usage("dehaze method net needs a model directory".into())
                })?;
                let dir = if m.is_absolute() || !base.join(m).exists() {
                    m.clone()
                } else {
                    base.join(m)
                };
                Ok(Dehaze::Net(Arc::new(crate::attention::net::Dehazer::load(
                    &dir,
                )?)))
            }
            "dcp" => Ok(Dehaze::Dcp(DcpParams::default())),
            "cap" => Ok(Dehaze::Cap(CapParams::default())),
            other => Err(Error::Usage(format!(
                "dehaze method: expected net, dcp or cap, got \"{other}\""
            ))),
        }
    }

    /// Restored image and attention map.
    pub fn run(&self, img: &RgbImage) -> Dehazed {
        match self {
            Dehaze::Net(n) => n.run(img),
            Dehaze::Dcp(p) => dcp(img, p),
            Dehaze::Cap(p) => cap(img, p),
        }
    }
}

/// Mean milliseconds of each stage.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StageTimes {
    /// Reading the frame (PNG decoding).
    pub read: f64,
    /// Dehazing (restored RGB + attention).
    pub dehaze: f64,
    /// Point draw, normals, features and index pyramids.
    pub agp: f64,
    /// Network forward.
    pub network: f64,
    /// MeanShift voting.
    pub voting: f64,
    /// Kabsch fits.
    pub fit: f64,
    /// Whole frame.
    pub total: f64,
}

impl StageTimes {
    /// Adds another frame's times.
    pub fn add(&mut self, o: &StageTimes) {
        self.read += o.read;
        self.dehaze += o.dehaze;
        self.agp += o.agp;
        self.network += o.network;
        self.voting += o.voting;
        self.fit += o.fit;
        self.total += o.total;
    }

    /// Divides every stage by `n`.
    pub fn scaled(&self, n: f64) -> StageTimes {
        StageTimes {
            read: self.read / n,
            dehaze: self.dehaze / n,
            agp: self.agp / n,
            network: self.network / n,
            voting: self.voting / n,
            fit: self.fit / n,
            total: self.total / n,
        }
    }
}

/// One pose estimate of a frame.
#[derive(Debug, Clone)]
pub struct Detection {
    /// Object id.
    pub obj_id: u32,
    /// Pose (t in mm).
    pub pose: Pose,
    /// Score: the fraction of the cloud's points that voted for the centre.
    pub score: f64,
}

/// A loaded model ready to predict.
pub struct Predictor {
    /// Its `config.json`.
    pub info: ModelInfo,
    net: PoseNet,
    dev: Device,
    objects: ObjectSet,
    dehaze: Option<Dehaze>,
    /// MeanShift settings.
    pub mean_shift: MeanShiftConfig,
    /// Fewest points labelled as an object to vote for it.
    pub min_points: usize,
    /// Points drawn per frame (the model's N unless changed with [`Predictor::set_points`]).
    points: usize,
}

impl std::fmt::Debug for Predictor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Predictor")
            .field("info", &self.info)
            .finish()
    }
}

impl Predictor {
    /// Loads `model_dir` and the keypoints of its objects from `ds`.
    /// `device`: `cpu` or `cuda` (see [`super::device`]).
    pub fn load(model_dir: &Path, ds: &Dataset, device: &str) -> Result<Predictor> {
        let dev = super::device(device)?;
        let (info, net) = model::load(model_dir, &dev)?;
        let objects = model::objects(&info, ds)?;
        let dehaze = match &info.dehaze {
            Some(spec) if info.is_student() => Some(Dehaze::from_spec(spec, model_dir)?),
            _ => None,
        };
        Ok(Predictor {
            info,
            net,
            dev,
            objects,
            dehaze,
            mean_shift: MeanShiftConfig::default(),
            min_points: 10,
            points: 0,
        })
        .map(|mut p| {
            p.points = p.info.net.points;
            p
        })
    }

    /// Draws `n` points per frame instead of the model's N (a multiple of
    /// sub_ratio⁴); the network is the same, its neighbourhoods denser.
    pub fn set_points(&mut self, n: usize) -> Result<()> {
        let mut c = self.info.net.clone();
        c.points = n;
        c.check()
            .map_err(|m| Error::Usage(format!("--points: {m}")))?;
        self.points = n;
        Ok(())
    }

    /// An error unless the model knows every one of `wanted`.
    pub fn check_objects(&self, wanted: &[u32], model_dir: &Path) -> Result<()> {
        let missing: Vec<u32> = wanted
            .iter()
            .copied()
            .filter(|o| !self.info.objects.contains(o))
            .collect();
        if missing.is_empty() {
            Ok(())
        } else {
            Err(Error::invalid(
                model_dir.join("config.json"),
                "objects",
                format!(
                    "the model was trained for objects {:?}, not {:?}",
                    self.info.objects, missing
                ),
            ))
        }
    }

    /// Predicts the poses of the model's objects in one frame.
    pub fn predict(&self, f: &FrameRef, seed: u64) -> Result<(Vec<Detection>, StageTimes)> {
        let t_all = Instant::now();
        let mut t = StageTimes::default();
        let k = f.camera.intrinsics().map_err(|m| {
            Error::invalid(f.scene.camera_path(), format!("\"{}\".cam_K", f.im_id), m)
        })?;
        let scale = self.info.net.image_scale;
        let t0 = Instant::now();
        let view = if self.info.is_student() {
            // read, then dehaze (timed apart)
            let (_, aer) = super::train::load_views(f, scale, false, true)?;
            let mut v = aer.expect("aerosol view");
            t.read = t0.elapsed().as_secs_f64() * 1e3;
            if let Some(dh) = &self.dehaze {
                let td = Instant::now();
                let d = dh.run(&v.image);
                t.dehaze = td.elapsed().as_secs_f64() * 1e3;
                if !self.info.train.variant.no_dehaze {
                    v.image = d.restored;
                }
                v.attention = Some(d.attention);
            } else if self.info.in_dim == 10 || !self.info.train.variant.no_dehaze {
                return Err(Error::invalid(
                    "config.json",
                    "dehaze",
                    "this student model needs a dehazing method",
                ));
            }
            v
        } else {
            let (clean, _) = super::train::load_views(f, scale, true, false)?;
            t.read = t0.elapsed().as_secs_f64() * 1e3;
            clean.expect("clean view")
        };
        let ta = Instant::now();
        let mut rng = data::rng_for(seed, u64::from(f.scene.id), u64::from(f.im_id));
        let mut cfg = self.info.net.clone();
        cfg.points = self.points;
        let Some(pixels) = data::choose_pixels(&view.depth, None, cfg.points, &mut rng) else {
            t.total = t_all.elapsed().as_secs_f64() * 1e3;
            return Ok((Vec::new(), t));
        };
        let sample = data::build_sample(&cfg, &view, &k, &pixels, &[], self.info.in_dim == 10);
        t.agp = ta.elapsed().as_secs_f64() * 1e3;
        let tn = Instant::now();
        let input = data::batch(&[&sample], &self.dev);
        let out = self.net.forward(&input);
        let seg = to_vec(out.seg);
        let kp = to_vec(out.kp);
        let ctr = to_vec(out.ctr);
        t.network = tn.elapsed().as_secs_f64() * 1e3;
        let classes = self.objects.ids.len() + 1;
        let label = argmax_rows(&seg, classes);
        let (dets, voting, fit) = vote(
            &sample.xyz,
            &label,
            &kp,
            &ctr,
            &self.objects,
            &self.mean_shift,
            self.min_points,
        );
        t.voting = voting;
        t.fit = fit;
        t.total = t_all.elapsed().as_secs_f64() * 1e3;
        Ok((dets, t))
    }
}

/// The class with the highest logit of each row of `[rows, classes]`.
pub fn argmax_rows(logits: &[f32], classes: usize) -> Vec<usize> {
    logits
        .chunks_exact(classes)
        .map(|row| {
            (0..classes)
                .max_by(|&a, &b| row[a].total_cmp(&row[b]).then(b.cmp(&a)))
                .unwrap_or(0)
        })
        .collect()
}

/// Poses from per-point outputs: for each object, the points labelled as it vote for the
/// centre (point + centre offset, MeanShift); the centre cluster's inliers vote for each
/// keypoint (point + keypoint offset, MeanShift); Kabsch fits the model's centre and
/// keypoints to the voted ones. Returns the detections and the milliseconds spent
/// voting and fitting.
pub fn vote(
    xyz: &[[f32; 3]],
    label: &[usize],
    kp: &[f32],
    ctr: &[f32],
    objects: &ObjectSet,
    ms: &MeanShiftConfig,
    min_points: usize,
) -> (Vec<Detection>, f64, f64) {
    let n = xyz.len();
    let n_kp = objects.keypoints.first().map_or(0, Vec::len);
    let (mut t_vote, mut t_fit) = (0.0, 0.0);
    let mut dets = Vec::new();
    let p = |i: usize| {
        let q = xyz[i];
        Vector3::new(f64::from(q[0]), f64::from(q[1]), f64::from(q[2]))
    };
    let off = |v: &[f32], o: usize| {
        Vector3::new(f64::from(v[o]), f64::from(v[o + 1]), f64::from(v[o + 2]))
    };
    for (ci, &obj_id) in objects.ids.iter().enumerate() {
        let cls = ci + 1;
        let pts: Vec<usize> = (0..n).filter(|&i| label[i] == cls).collect();
        if pts.len() < min_points.max(1) {
            continue;
        }
        let tv = Instant::now();
        let cv: Vec<Vector3<f64>> = pts.iter().map(|&i| p(i) + off(ctr, i * 3)).collect();
        let Some(cm) = mean_shift(&cv, ms) else {
            continue;
        };
        let inliers: Vec<usize> = cm.inliers.iter().map(|&j| pts[j]).collect();
        let voters = if inliers.len() >= 3 {
            inliers
        } else {
            pts.clone()
        };
        let mut found = vec![cm.centre];
        let mut model_pts = vec![Vector3::from(objects.centres[ci])];
        for j in 0..n_kp {
            let votes: Vec<Vector3<f64>> = voters
                .iter()
                .map(|&i| p(i) + off(kp, (i * n_kp + j) * 3))
                .collect();
            if let Some(m) = mean_shift(&votes, ms) {
                found.push(m.centre);
                model_pts.push(Vector3::from(objects.keypoints[ci][j]));
            }
        }
        t_vote += tv.elapsed().as_secs_f64() * 1e3;
        let tf = Instant::now();
        if let Some((r, tr)) = kabsch(&model_pts, &found) {
            dets.push(Detection {
                obj_id,
                pose: Pose::new(r, tr * 1000.0),
                score: cm.inliers.len() as f64 / n as f64,
            });
        }
        t_fit += tf.elapsed().as_secs_f64() * 1e3;
    }
    (dets, t_vote, t_fit)
}

fn to_vec<const D: usize>(t: burn::tensor::Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .unwrap_or_default()
}

/// What [`infer_frames`] returns.
#[derive(Debug, Clone, Default)]
pub struct InferReport {
    /// Estimates in frame order.
    pub estimates: Vec<crate::dataset::results::Estimate>,
    /// Mean per-stage times over the frames (ms).
    pub mean: StageTimes,
    /// Frames processed.
    pub frames: usize,
    /// Frames without any estimate.
    pub empty: usize,
    /// Wall-clock seconds of the whole batch.
    pub wall_s: f64,
}

/// Predicts every frame, `jobs` frames at a time (each frame's network runs on the
/// shared rayon pool). The first error stops the batch.
pub fn infer_frames(
    pred: &Predictor,
    frames: &[FrameRef],
    jobs: usize,
    seed: u64,
    progress: &dyn crate::progress::Progress,
) -> Result<InferReport> {
    use rayon::prelude::*;
    let t0 = Instant::now();
    progress.start(frames.len() as u64, "frames");
    let run = |f: &FrameRef| {
        let r = pred.predict(f, seed);
        progress.inc(1);
        r
    };
    let results: Vec<Result<(Vec<Detection>, StageTimes)>> = if jobs <= 1 {
        frames.iter().map(run).collect()
    } else {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(jobs)
            .build()
            .map_err(|e| Error::Usage(format!("--jobs: {e}")))?;
        pool.install(|| frames.par_iter().map(run).collect())
    };
    progress.finish();
    let mut rep = InferReport {
        frames: frames.len(),
        ..InferReport::default()
    };
    let mut sum = StageTimes::default();
    for (f, r) in frames.iter().zip(results) {
        let (dets, t) = r?;
        sum.add(&t);
        if dets.is_empty() {
            rep.empty += 1;
        }
        for d in dets {
            rep.estimates.push(crate::dataset::results::Estimate {
                scene_id: f.scene.id,
                im_id: f.im_id,
                obj_id: d.obj_id,
                score: d.score,
                pose: d.pose,
                time: t.total / 1000.0,
            });
        }
    }
    rep.mean = sum.scaled(frames.len().max(1) as f64);
    rep.wall_s = t0.elapsed().as_secs_f64();
    Ok(rep)
}
