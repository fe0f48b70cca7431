//! `ra6d infer`: dehaze → AGP in memory → network → per object MeanShift voting and the
//! Kabsch fit → BOP estimates, with per-stage timings.

use super::data::{self, ColouredSurface, ObjectSet};
use super::model::{self, ModelInfo};
use super::net::PoseNet;
use super::voting::{kabsch, mean_shift, ransac_kabsch, robust_kabsch, MeanShiftConfig};
use crate::attention::net::Coarse;
use crate::attention::Restorer;
use crate::dataset::{Dataset, FrameRef};
use crate::error::{Error, Result};
use crate::geometry::Pose;
use crate::image::RgbImage;
use burn::tensor::activation::log_softmax;
use burn::tensor::Device;
use nalgebra::{Matrix3, Vector3};
use std::path::Path;
use std::time::Instant;

/// Mean milliseconds of each stage.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StageTimes {
    /// Reading the frame (PNG decoding).
    #[serde(rename = "read")]
    pub read_ms: f64,
    /// Dehazing (restored RGB + attention).
    #[serde(rename = "dehaze")]
    pub dehaze_ms: f64,
    /// Depth completion (restoration-first models).
    #[serde(rename = "complete", default, skip_serializing_if = "is_zero")]
    pub complete_ms: f64,
    /// The first stage (two-stage models): the localiser's point draw, network and
    /// centre voting on the whole frame.
    #[serde(rename = "localise")]
    pub localise_ms: f64,
    /// Point draw, normals, features and index pyramids.
    #[serde(rename = "agp")]
    pub agp_ms: f64,
    /// Network forward.
    #[serde(rename = "network")]
    pub network_ms: f64,
    /// MeanShift voting.
    #[serde(rename = "voting")]
    pub voting_ms: f64,
    /// Kabsch fits.
    #[serde(rename = "fit")]
    pub fit_ms: f64,
    /// Whole frame.
    #[serde(rename = "total")]
    pub total_ms: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl StageTimes {
    /// Adds another frame's times.
    pub fn add(&mut self, o: &StageTimes) {
        self.read_ms += o.read_ms;
        self.dehaze_ms += o.dehaze_ms;
        self.complete_ms += o.complete_ms;
        self.localise_ms += o.localise_ms;
        self.agp_ms += o.agp_ms;
        self.network_ms += o.network_ms;
        self.voting_ms += o.voting_ms;
        self.fit_ms += o.fit_ms;
        self.total_ms += o.total_ms;
    }

    /// Divides every stage by `n`.
    pub fn scaled(&self, n: f64) -> StageTimes {
        StageTimes {
            read_ms: self.read_ms / n,
            dehaze_ms: self.dehaze_ms / n,
            complete_ms: self.complete_ms / n,
            localise_ms: self.localise_ms / n,
            agp_ms: self.agp_ms / n,
            network_ms: self.network_ms / n,
            voting_ms: self.voting_ms / n,
            fit_ms: self.fit_ms / n,
            total_ms: self.total_ms / n,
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
    /// The voted 3-D centre (m, camera frame).
    pub centre: [f64; 3],
}

/// A loaded model ready to predict.
pub struct Predictor {
    /// Its `config.json`.
    pub info: ModelInfo,
    net: PoseNet,
    dev: Device,
    objects: ObjectSet,
    dehaze: Option<Restorer>,
    /// A two-stage student's learned depth hole filler (`MODEL_DIR/fill/`, `ra6d
    /// train-fill`): the frame's holes filled before both stages.
    pub fill: Option<super::fill::DepthFiller>,
    /// MeanShift settings.
    pub mean_shift: MeanShiftConfig,
    /// Fewest points labelled as an object to vote for it.
    pub min_points: usize,
    /// Points drawn per frame (the model's N unless changed with [`Predictor::set_points`]).
    points: usize,
    /// The first stage of a two-stage (crop) model: `MODEL_DIR/localiser/`.
    pub localiser: Option<Box<Predictor>>,
    /// Diagnostics: the second stage on the ground-truth centres instead of the
    /// localiser's (the pose stage's own accuracy; not a method).
    pub oracle_centres: bool,
    /// Two-stage models: up to this many localisations of each object per frame, each
    /// its own crop and estimate (best first; 1: the localiser's best alone).
    pub candidates: usize,
    /// Two-stage models: the crop network this many times on each localisation (each
    /// pass its own draw of the crop's points); of the passes' estimates the medoid is
    /// kept ([`Predictor::medoid`]). 1: one pass.
    pub passes: usize,
    /// Two-stage models: after the crop network's first estimate of each object, this
    /// many more zoom-ins, each a new crop around the previous estimate's voted centre
    /// (the localiser's centre is the first crop's). 0: the localiser's crop alone.
    pub recrop: usize,
    /// Two-stage models: settle the half-turns that leave an object's shape alike by its
    /// colours (`Predictor::check_colours`; `ra6d infer --no-colour-check` turns it off).
    pub colour_check: bool,
    /// Fit the second stage's poses to the coordinate head's dense model-frame
    /// correspondences instead of the voted keypoints (models with `coord_head`).
    pub fit_coords: bool,
    /// With `fit_coords` and a fragment head: the fragment fit (the rotation hypothesis
    /// under which the fragment head finds the points' fragments most likely, see
    /// [`vote`]).
    pub fit_fragments: bool,
    /// Two-stage students: restore each frame once, at the localiser's scale, and the
    /// crop stage's finer image from that restoration's transmission and residual
    /// ([`Coarse::finer`]) instead of a second pass of the dehazing network (`ra6d infer
    /// --dehaze-per-stage` turns it off).
    pub dehaze_once: bool,
    /// Whose frames to read: `None`, the model's own (students aerosol, teachers clean).
    /// A plain BOP dataset has one set of frames, read whatever this says.
    pub condition: Option<crate::dataset::Condition>,
}

/// The folder of a two-stage model's first stage.
pub const LOCALISER_DIR: &str = "localiser";
/// The folder of a two-stage student's depth hole filler.
pub const FILL_DIR: &str = "fill";

/// A frame's sensor data at full resolution: depth and RGB of the model's condition.
struct RawFrame {
    depth: crate::image::DepthMap,
    rgb: RgbImage,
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
        Self::load_in(model_dir, None, ds, device)
    }

    /// [`Self::load`]; `outer`: the two-stage model directory that holds this one (a
    /// localiser), where a relative dehazing model is looked for after `model_dir`.
    fn load_in(
        model_dir: &Path,
        outer: Option<&Path>,
        ds: &Dataset,
        device: &str,
    ) -> Result<Predictor> {
        let dev = super::device(device)?;
        let (info, net) = model::load(model_dir, &dev)?;
        let objects = model::objects(&info, ds)?;
        let bases: Vec<&Path> = std::iter::once(model_dir).chain(outer).collect();
        let dehaze = match &info.dehaze {
            Some(spec) if info.is_student() => Some(spec.restorer_in(&bases)?),
            _ => None,
        };
        let fill_dir = model_dir.join(FILL_DIR);
        let fill = if outer.is_none()
            && info.is_student()
            && info.net.crop.is_some()
            && fill_dir.join("config.json").exists()
        {
            Some(super::fill::DepthFiller::load(&fill_dir)?)
        } else {
            None
        };
        let localiser = if info.net.crop.is_some() {
            let dir = model_dir.join(LOCALISER_DIR);
            if !dir.join("config.json").exists() {
                return Err(Error::invalid(
                    model_dir.join("config.json"),
                    "net.crop",
                    format!("a two-stage model needs its localiser in {}", dir.display()),
                ));
            }
            let l = Predictor::load_in(&dir, Some(model_dir), ds, device)?;
            if l.info.net.crop.is_some() || l.info.is_student() != info.is_student() {
                return Err(Error::invalid(
                    dir.join("config.json"),
                    "net",
                    "the localiser must be a whole-frame model of the same condition",
                ));
            }
            Some(Box::new(l))
        } else {
            None
        };
        Ok(Predictor {
            info,
            net,
            dev,
            objects,
            dehaze,
            fill,
            mean_shift: MeanShiftConfig::default(),
            min_points: 10,
            points: 0,
            localiser,
            oracle_centres: false,
            candidates: 1,
            passes: 1,
            recrop: 0,
            colour_check: true,
            fit_coords: false,
            fit_fragments: false,
            dehaze_once: true,
            condition: None,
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
        c.check().map_err(crate::error::FieldError::as_setting)?;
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

    /// Whose frames [`Predictor::predict`] reads: [`Predictor::condition`], else the
    /// model's own.
    pub fn condition(&self) -> crate::dataset::Condition {
        use crate::dataset::Condition;
        self.condition.unwrap_or(if self.info.is_student() {
            Condition::Aerosol
        } else {
            Condition::Clean
        })
    }

    /// Reads the frame's depth and RGB of [`Predictor::condition`] at full resolution.
    fn read(&self, f: &FrameRef) -> Result<RawFrame> {
        use crate::dataset::Condition;
        use crate::io::png;
        let cond = self.condition();
        let dpath = f.scene.depth_path(cond, f.im_id);
        let rpath = f.scene.rgb_path(cond, f.im_id);
        if cond == Condition::Aerosol && (!dpath.exists() || !rpath.exists()) {
            return Err(Error::invalid(
                if dpath.exists() { &rpath } else { &dpath },
                "aerosol frame",
                "missing: the scene has no aerosol frames (pass --condition clean to run on its clean frames)",
            ));
        }
        Ok(RawFrame {
            depth: png::read_depth(&dpath, f.camera.depth_scale)?,
            rgb: png::read_rgb(&rpath)?,
        })
    }

    /// Whether this model's second stage restores the frame from its localiser's
    /// restoration rather than with a second pass of the dehazing network: both stages
    /// use the same learned dehazer and [`Predictor::dehaze_once`] is on.
    fn shares_dehazing(&self, loc: &Predictor) -> bool {
        self.dehaze_once
            && match (&self.dehaze, &loc.dehaze) {
                (Some(a @ Restorer::Net(_)), Some(b)) => a.fingerprint() == b.fingerprint(),
                _ => false,
            }
    }

    /// The network view of a frame at this model's image scale (students: dehazed).
    /// With `shared`, the two stages restore the frame once: an empty slot is filled
    /// with this scale's restoration (the localiser's, the coarser), a filled one gives
    /// this scale's from it ([`Coarse::finer`]) where it can.
    fn view(
        &self,
        raw: &RawFrame,
        t: &mut StageTimes,
        shared: Option<&mut Option<Coarse>>,
    ) -> Result<data::View> {
        let mut v = data::View {
            depth: raw.depth.clone(),
            image: data::network_image(&raw.rgb, self.info.net.image_scale),
            attention: None,
        };
        if self.info.is_student() {
            if let Some(dh) = &self.dehaze {
                let td = Instant::now();
                let d = match (shared, dh) {
                    (Some(slot), Restorer::Net(n)) => match slot {
                        Some(c) => c.finer(&v.image).unwrap_or_else(|| dh.run(&v.image)),
                        None => {
                            let c = n.run_coarse(&v.image);
                            let d = c.dehazed.clone();
                            *slot = Some(c);
                            d
                        }
                    },
                    _ => dh.run(&v.image),
                };
                t.dehaze_ms += td.elapsed().as_secs_f64() * 1e3;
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
            if let Some(c) = self.info.train.variant.depth_completion {
                let tc = Instant::now();
                v.depth = crate::completion::complete(&v.depth, &c.method(), Some(&v.image));
                t.complete_ms += tc.elapsed().as_secs_f64() * 1e3;
            }
        }
        if self.info.train.variant.frame_smooth {
            super::crop::smooth_frame(&mut v.depth);
        }
        Ok(v)
    }

    /// Predicts the poses of the model's objects in one frame.
    pub fn predict(&self, f: &FrameRef, seed: u64) -> Result<(Vec<Detection>, StageTimes)> {
        let t_all = Instant::now();
        let mut t = StageTimes::default();
        let k = f.camera.intrinsics_of(&f.scene.camera_path(), f.im_id)?;
        let t0 = Instant::now();
        let raw = self.read(f)?;
        t.read_ms = t0.elapsed().as_secs_f64() * 1e3;
        let mut rng = data::rng_for(seed, u64::from(f.scene.id), u64::from(f.im_id));
        let dets = match &self.localiser {
            None => {
                let view = self.view(&raw, &mut t, None)?;
                self.predict_whole(&view, &k, &mut rng, &mut t, 1)
            }
            Some(loc) => {
                // first stage: the localiser on the whole frame
                let tl = Instant::now();
                let mut coarse = None;
                let share = self.shares_dehazing(loc);
                let mut lview = loc.view(&raw, &mut t, share.then_some(&mut coarse))?;
                let filled;
                let raw = match &self.fill {
                    Some(fl) => {
                        // the holes filled once, from the localiser's restored image and
                        // attention, for both stages
                        let tf = Instant::now();
                        let mut depth = raw.depth.clone();
                        fl.fill(&mut depth, &lview.image, lview.attention.as_ref());
                        lview.depth = depth.clone();
                        if loc.info.train.variant.frame_smooth {
                            super::crop::smooth_frame(&mut lview.depth);
                        }
                        filled = RawFrame {
                            depth,
                            rgb: raw.rgb.clone(),
                        };
                        t.complete_ms += tf.elapsed().as_secs_f64() * 1e3;
                        &filled
                    }
                    None => &raw,
                };
                let td = t.dehaze_ms + t.complete_ms;
                let mut lt = StageTimes::default();
                let found = if self.oracle_centres {
                    self.gt_centres(f)?
                } else {
                    loc.predict_whole(&lview, &k, &mut rng, &mut lt, self.candidates)
                };
                t.localise_ms = tl.elapsed().as_secs_f64() * 1e3 - td;
                // second stage: a metric crop around each localised object
                let view = self.view(raw, &mut t, share.then_some(&mut coarse))?;
                let mut found = found;
                let mut dets = self.zoom_in(&view, &raw.rgb, &k, &found, &mut rng, &mut t);
                for _ in 0..self.recrop {
                    // the next crop around each estimate's voted centre (better than
                    // its posed centre: 73.2 / 71.2 % against 71.1 / 69.9 on two
                    // draws, teacher, dev seed); an object without an estimate keeps
                    // none
                    found = found
                        .iter()
                        .zip(&dets)
                        .filter_map(|(f, d)| {
                            let d = d.as_ref()?;
                            let mut g = f.clone();
                            g.centre = d.centre;
                            Some(g)
                        })
                        .collect();
                    dets = self.zoom_in(&view, &raw.rgb, &k, &found, &mut rng, &mut t);
                }
                dets.into_iter().flatten().collect()
            }
        };
        t.total_ms = t_all.elapsed().as_secs_f64() * 1e3;
        Ok((dets, t))
    }

    /// The crop network on a crop around each of `found`'s centres, `passes` times; of
    /// each one's estimates the medoid. `rgb`: the frame's full-resolution colours.
    fn zoom_in(
        &self,
        view: &data::View,
        rgb: &RgbImage,
        k: &crate::camera::Intrinsics,
        found: &[Detection],
        rng: &mut rand_chacha::ChaCha8Rng,
        t: &mut StageTimes,
    ) -> Vec<Option<Detection>> {
        let mut all: Vec<Vec<Detection>> = vec![Vec::new(); found.len()];
        for _ in 0..self.passes.max(1) {
            let next = self.predict_crops(view, rgb, k, found, rng, t);
            for (a, n) in all.iter_mut().zip(next) {
                a.extend(n);
            }
        }
        all.iter().map(|a| self.medoid(a)).collect()
    }

    /// [`medoid`] of one object's estimates, by its keypoints and centre.
    fn medoid(&self, a: &[Detection]) -> Option<Detection> {
        let cls = self.objects.class_of(a.first()?.obj_id)?;
        let mut pts = self.objects.keypoints[cls - 1].clone();
        pts.push(self.objects.centres[cls - 1]);
        medoid(a, &pts)
    }

    /// The GT centres of the frame's instances of the model's objects, as detections.
    fn gt_centres(&self, f: &FrameRef) -> Result<Vec<Detection>> {
        let gt = crate::dataset::bop::read_scene_gt(&f.scene.gt_path())?;
        Ok(gt
            .get(&f.im_id)
            .map(|l| l.as_slice())
            .unwrap_or_default()
            .iter()
            .filter_map(|e| {
                let cls = self.objects.class_of(e.obj_id)?;
                let p = e.pose();
                let g = self.objects.posed_centre(cls, &p);
                Some(Detection {
                    obj_id: e.obj_id,
                    pose: p,
                    score: 1.0,
                    centre: [g.x, g.y, g.z],
                })
            })
            .collect())
    }

    /// The whole frame through the network, then voting and the fit for every object.
    fn predict_whole(
        &self,
        view: &data::View,
        k: &crate::camera::Intrinsics,
        rng: &mut rand_chacha::ChaCha8Rng,
        t: &mut StageTimes,
        modes: usize,
    ) -> Vec<Detection> {
        self.predict_whole_probed(view, k, rng, t, &[], None, modes)
    }

    /// [`Self::predict_whole`], and with `probe` (a localiser under `--stage-report`,
    /// `labels` the frame's full-resolution classes) what the dense heads did: per
    /// class, segmented pixels against the ground truth, and the centre voted by the
    /// pixels of the GT mask (the segmentation taken as perfect). Two-stage localisers:
    /// up to `modes` centres per object.
    #[allow(clippy::too_many_arguments)]
    fn predict_whole_probed(
        &self,
        view: &data::View,
        k: &crate::camera::Intrinsics,
        rng: &mut rand_chacha::ChaCha8Rng,
        t: &mut StageTimes,
        labels: &[u8],
        probe: Option<&mut Vec<PixelProbe>>,
        modes: usize,
    ) -> Vec<Detection> {
        let ta = Instant::now();
        let mut cfg = self.info.net.clone();
        cfg.points = self.points;
        let Some(pixels) = data::choose_cloud(&cfg, &view.depth, None, rng) else {
            return Vec::new();
        };
        let sample = data::build_sample(
            &cfg,
            view,
            k,
            &pixels,
            labels,
            self.info.in_dim == 10,
            [0.0; 3],
        );
        t.agp_ms += ta.elapsed().as_secs_f64() * 1e3;
        let tn = Instant::now();
        let input = data::batch(&[&sample], &self.dev);
        let out = self.net.forward(&input);
        let pixels = out.pixels.map(|(s, c)| (to_vec(s), to_vec(c)));
        let seg = to_vec(out.seg);
        let kp = to_vec(out.kp);
        let ctr = to_vec(out.ctr);
        t.network_ms += tn.elapsed().as_secs_f64() * 1e3;
        let classes = self.objects.ids.len() + 1;
        let label = argmax_rows(&seg, classes);
        let (mut dets, voting, fit) = vote(
            &sample.xyz,
            &label,
            &kp,
            &ctr,
            None,
            None,
            &self.objects,
            &self.mean_shift,
            self.min_points,
            None,
            [0.0; 3],
        );
        t.voting_ms += voting;
        t.fit_ms += fit;
        if let Some((ps, pc)) = pixels {
            // the dense heads' centres replace the points' (a localiser)
            let tv = Instant::now();
            // candidates further apart than half the diameter are other places
            let exclusion: Vec<f64> = self.objects.diameters.iter().map(|d| 0.5 * d).collect();
            let centres = pixel_centres(
                &sample,
                &ps,
                &pc,
                classes,
                &self.mean_shift,
                10,
                modes.max(1),
                &exclusion,
            );
            if let Some(probe) = probe {
                *probe = probe_pixels(&sample, &ps, &pc, classes, &self.mean_shift);
            }
            let mut out = Vec::new();
            for (ci, &obj_id) in self.objects.ids.iter().enumerate() {
                for (j, &(c, score)) in centres[ci].iter().enumerate() {
                    // the whole-frame vote's pose goes with the best candidate only
                    let whole = (j == 0)
                        .then(|| dets.iter().find(|d| d.obj_id == obj_id))
                        .flatten();
                    let mut d = whole.cloned().unwrap_or(Detection {
                        obj_id,
                        pose: Pose::new(nalgebra::Matrix3::identity(), c * 1000.0),
                        score,
                        centre: [0.0; 3],
                    });
                    d.centre = [c.x, c.y, c.z];
                    d.score = score;
                    out.push(d);
                }
            }
            dets = out;
            t.voting_ms += tv.elapsed().as_secs_f64() * 1e3;
        }
        dets
    }

    /// The second stage: for each localised object a metric crop around its centre, all
    /// crops of the frame through the network as one batch, then voting and the fit of
    /// the crop's object. An object the localiser missed gets no estimate. One entry
    /// per localisation in `found`, `None` where it gave no estimate.
    fn predict_crops(
        &self,
        view: &data::View,
        rgb: &RgbImage,
        k: &crate::camera::Intrinsics,
        found: &[Detection],
        rng: &mut rand_chacha::ChaCha8Rng,
        t: &mut StageTimes,
    ) -> Vec<Option<Detection>> {
        let mut dets = vec![None; found.len()];
        let Some(cc) = &self.info.net.crop else {
            return dets;
        };
        let ta = Instant::now();
        let mut cfg = self.info.net.clone();
        cfg.points = self.points;
        let mut samples = Vec::new();
        let prep = self.info.train.variant.crop_prep();
        for (i, d) in found.iter().enumerate() {
            let Some(cls) = self.objects.class_of(d.obj_id) else {
                continue;
            };
            let diam = self.objects.diameters[cls - 1];
            let Some(w) = super::crop::Window::around(k, d.centre, diam, cc.scale) else {
                continue;
            };
            let c = super::crop::metric_crop(view, k, &[], &w, cc, d.centre, diam, prep);
            let Some(pixels) = data::choose_cloud(&cfg, &c.view.depth, None, rng) else {
                continue;
            };
            let origin = d.centre.map(|x| x as f32);
            let mut s = data::build_sample(
                &cfg,
                &c.view,
                &c.k,
                &pixels,
                &[],
                self.info.in_dim == 10,
                origin,
            );
            data::mark_filled(&mut s, &c.filled, self.info.in_dim == 10);
            samples.push((i, cls, d.score, s, w));
        }
        t.agp_ms += ta.elapsed().as_secs_f64() * 1e3;
        if samples.is_empty() {
            return dets;
        }
        let tn = Instant::now();
        let refs: Vec<&data::Sample> = samples.iter().map(|(_, _, _, s, _)| s).collect();
        let out = self.net.forward(&data::batch(&refs, &self.dev));
        let seg = to_vec(out.seg);
        let kp = to_vec(out.kp);
        let ctr = to_vec(out.ctr);
        let coord = out.coord.filter(|_| self.fit_coords).map(to_vec);
        let frag = out
            .frag
            .filter(|_| self.fit_coords && self.fit_fragments)
            .map(|f| to_vec(log_softmax(f, 1)));
        t.network_ms += tn.elapsed().as_secs_f64() * 1e3;
        let classes = self.objects.ids.len() + 1;
        let n = cfg.points;
        let nf = cfg.fragments;
        let n_kp = self.objects.keypoints.first().map_or(0, Vec::len);
        for (b, (i, cls, loc_score, s, w)) in samples.iter().enumerate() {
            let label = argmax_rows(&seg[b * n * classes..(b + 1) * n * classes], classes);
            let (found, voting, fit) = vote(
                &s.xyz,
                &label,
                &kp[b * n * 3 * n_kp..(b + 1) * n * 3 * n_kp],
                &ctr[b * n * 3..(b + 1) * n * 3],
                coord.as_ref().map(|c| &c[b * n * 3..(b + 1) * n * 3]),
                frag.as_ref().map(|f| &f[b * n * nf..(b + 1) * n * nf]),
                &self.objects,
                &self.mean_shift,
                self.min_points,
                Some(*cls),
                s.origin,
            );
            t.voting_ms += voting;
            t.fit_ms += fit;
            let tc = Instant::now();
            // one object per crop: the crop's inlier share, times the localiser's
            dets[*i] = found.into_iter().next().map(|mut d| {
                d.score *= loc_score.max(1e-6).sqrt();
                if self.colour_check {
                    self.check_colours(&mut d, *cls, view, rgb, k, w);
                }
                d
            });
            t.fit_ms += tc.elapsed().as_secs_f64() * 1e3;
        }
        dets
    }

    /// [`colour_turn`] for one estimate of class `cls` from the crop in window `w`.
    fn check_colours(
        &self,
        d: &mut Detection,
        cls: usize,
        view: &data::View,
        rgb: &RgbImage,
        k: &crate::camera::Intrinsics,
        w: &super::crop::Window,
    ) {
        let Some(surf) = self.objects.surfaces.get(cls - 1).and_then(Option::as_ref) else {
            return;
        };
        let centre = self.objects.posed_centre(cls, &d.pose);
        let diam = self.objects.diameters[cls - 1];
        d.pose.r = colour_turn(surf, &d.pose, &centre, diam, &view.depth, rgb, k, w);
    }
}

/// The colour check: of an estimate (`pose`, t in mm) and its half-turns that leave the
/// object's shape alike ([`ColouredSurface::alike_turns`]: depth and shape cannot tell
/// them apart, and the network confuses them — the globe valve turned about its stem,
/// 40 % of its raw estimates on the dev seed), the rotation the frame's colours prefer
/// by a margin: [`ColouredSurface::contrast`] on every second full-resolution pixel of
/// window `w` (`depth`, `rgb`, intrinsics `k`) within 0.6 d of the estimate's centre
/// (`centre`, m), points within 0.03 d of the surface, colours differing by > 0.1 (L1),
/// margin 0.1. The teacher on the dev seed: globe valve 57.7 → 72.5 % (docs/results.md,
/// "Session 25").
#[allow(clippy::too_many_arguments)]
pub fn colour_turn(
    surf: &ColouredSurface,
    pose: &Pose,
    centre: &Vector3<f64>,
    diam: f64,
    depth: &crate::image::DepthMap,
    rgb: &RgbImage,
    k: &crate::camera::Intrinsics,
    w: &super::crop::Window,
) -> Matrix3<f64> {
    if surf.alike_turns().is_empty() {
        return pose.r;
    }
    let full = depth.size();
    let (mut pts, mut seen) = (Vec::new(), Vec::new());
    for y in (0..w.side).step_by(2) {
        for x in (0..w.side).step_by(2) {
            let (u, v) = (w.u0 + x as i64, w.v0 + y as i64);
            if u < 0 || v < 0 || u as usize >= full.width || v as usize >= full.height {
                continue;
            }
            let (u, v) = (u as usize, v as usize);
            let Some(z) = depth.mm(u, v) else {
                continue;
            };
            let p = k.back_project(u as f64, v as f64, z / 1000.0).coords;
            if (p - centre).norm() > 0.6 * diam {
                continue;
            }
            let c = rgb.pixel(u, v);
            pts.push(p);
            seen.push([0, 1, 2].map(|i| f32::from(c[i]) / 255.0));
        }
    }
    let (r, t) = (pose.r, pose.t / 1000.0);
    let mut best = (r, 0.1);
    for h in surf.alike_turns() {
        let rb = r * h;
        let c = surf.contrast(&pts, &seen, (&rb, &t), (&r, &t), 0.1, 0.03 * diam);
        if c > best.1 {
            best = (rb, c);
        }
    }
    best.0
}

/// What the two stages did on the instances of some frames, against the ground truth
/// (`ra6d infer --stage-report`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct StageCheck {
    /// GT instances of the model's objects with `visib_fract` ≥ `min_visib`.
    pub instances: usize,
    /// Of those, localised with the centre within 0.25 × diameter of the GT centre.
    pub localised: usize,
    /// Crops made (one per localised object that matched a GT instance of its id).
    pub crops: usize,
    /// Sum over the crops of the share of the crop's points on the crop's object.
    pub share_sum: f64,
    /// Sum over matched instances of the centre error / diameter.
    pub centre_err_sum: f64,
    /// Instances for which the localiser gave an estimate of the object at all.
    pub matched: usize,
    /// Dense heads, summed over instances: pixels with depth segmented as the object,
    /// pixels of its GT mask (`mask_visib`), and pixels in both (at the localiser's
    /// resolution). 0 without dense heads.
    pub seg_predicted: usize,
    /// See `seg_predicted`.
    pub seg_truth: usize,
    /// See `seg_predicted`.
    pub seg_both: usize,
    /// Instances whose centre, voted by the pixels of the GT mask alone, is within
    /// 0.25 d: the recall with a perfect segmentation.
    pub oracle_seg_localised: usize,
    /// Instances with any of the localiser's candidates (`--candidates`) within 0.25 d.
    pub localised_any: usize,
}

impl StageCheck {
    /// Adds another frame's counts.
    pub fn add(&mut self, o: &StageCheck) {
        self.instances += o.instances;
        self.localised += o.localised;
        self.crops += o.crops;
        self.share_sum += o.share_sum;
        self.centre_err_sum += o.centre_err_sum;
        self.matched += o.matched;
        self.seg_predicted += o.seg_predicted;
        self.seg_truth += o.seg_truth;
        self.seg_both += o.seg_both;
        self.oracle_seg_localised += o.oracle_seg_localised;
        self.localised_any += o.localised_any;
    }

    /// Localiser recall (centre within 0.25 d).
    pub fn recall(&self) -> f64 {
        self.localised as f64 / self.instances.max(1) as f64
    }

    /// Mean share of crop points on the object.
    pub fn share(&self) -> f64 {
        self.share_sum / self.crops.max(1) as f64
    }
}

impl Predictor {
    /// Runs the first stage on a frame and checks it against the frame's ground truth:
    /// localiser recall (centre within 0.25 × diameter) and, for each crop the second
    /// stage would cut, the share of its points on the object (from `mask_visib`).
    pub fn check_stages(
        &self,
        f: &FrameRef,
        seed: u64,
        min_visib: f64,
    ) -> Result<std::collections::BTreeMap<u32, StageCheck>> {
        let (Some(loc), Some(cc)) = (&self.localiser, &self.info.net.crop) else {
            return Err(Error::setting(
                "stage_report",
                "needs a two-stage model (one with a localiser)",
            ));
        };
        let prep = self.info.train.variant.crop_prep();
        let k = f.camera.intrinsics_of(&f.scene.camera_path(), f.im_id)?;
        let raw = self.read(f)?;
        let gt_all = crate::dataset::bop::read_scene_gt(&f.scene.gt_path())?;
        let gt = gt_all.get(&f.im_id).cloned().unwrap_or_default();
        let info = if f.scene.gt_info_path().exists() {
            crate::dataset::bop::read_scene_gt_info(&f.scene.gt_info_path())?
                .get(&f.im_id)
                .cloned()
                .unwrap_or_default()
        } else {
            Vec::new()
        };
        let (labels, _) = data::read_labels(f, &gt, &self.objects, raw.depth.size())?;
        let mut t = StageTimes::default();
        let mut rng = data::rng_for(seed, u64::from(f.scene.id), u64::from(f.im_id));
        let mut coarse = None;
        let share = self.shares_dehazing(loc);
        let lview = loc.view(&raw, &mut t, share.then_some(&mut coarse))?;
        let mut probe = Vec::new();
        let found = loc.predict_whole_probed(
            &lview,
            &k,
            &mut rng,
            &mut t,
            &labels,
            Some(&mut probe),
            self.candidates,
        );
        let view = self.view(&raw, &mut t, share.then_some(&mut coarse))?;
        let mut all = std::collections::BTreeMap::new();
        for (j, e) in gt.iter().enumerate() {
            let Some(cls) = self.objects.class_of(e.obj_id) else {
                continue;
            };
            let out: &mut StageCheck = all.entry(e.obj_id).or_default();
            if info
                .get(j)
                .and_then(|i| i.visib_fract)
                .is_some_and(|v| v < min_visib)
            {
                continue;
            }
            out.instances += 1;
            let g = self.objects.posed_centre(cls, &e.pose());
            let diam = self.objects.diameters[cls - 1];
            if let Some(p) = probe.get(cls - 1) {
                out.seg_predicted += p.predicted;
                out.seg_truth += p.truth;
                out.seg_both += p.both;
                if p.oracle_centre
                    .is_some_and(|c| (c - g).norm() / diam <= 0.25)
                {
                    out.oracle_seg_localised += 1;
                }
            }
            if found
                .iter()
                .filter(|d| d.obj_id == e.obj_id)
                .any(|d| (Vector3::from(d.centre) - g).norm() / diam <= 0.25)
            {
                out.localised_any += 1;
            }
            let Some(d) = found.iter().find(|d| d.obj_id == e.obj_id) else {
                continue;
            };
            out.matched += 1;
            let err = (Vector3::from(d.centre) - g).norm() / diam;
            out.centre_err_sum += err;
            if err <= 0.25 {
                out.localised += 1;
            }
            let Some(w) = super::crop::Window::around(&k, d.centre, diam, cc.scale) else {
                continue;
            };
            let cr = super::crop::metric_crop(&view, &k, &labels, &w, cc, d.centre, diam, prep);
            let Some(px) = data::choose_pixels(&cr.view.depth, None, self.points, &mut rng) else {
                continue;
            };
            let on = px.iter().filter(|&&i| cr.labels[i] as usize == cls).count();
            out.crops += 1;
            out.share_sum += on as f64 / px.len() as f64;
        }
        Ok(all)
    }
}

/// Centres from the dense heads: for each class, the pixels labelled as it that have
/// depth vote (position + centre offset) and MeanShift finds the centre; the score is
/// the share of the frame's pixels with depth in the centre cluster. Up to `modes`
/// centres per class, best first: each further one from the votes farther than
/// `exclusion[cls − 1]` (m) from every centre found before. None for a class with fewer
/// than `min_pixels` pixels (and no further one from fewer remaining votes).
#[allow(clippy::too_many_arguments)]
pub(crate) fn pixel_centres(
    sample: &data::Sample,
    seg: &[f32],
    ctr: &[f32],
    classes: usize,
    ms: &MeanShiftConfig,
    min_pixels: usize,
    modes: usize,
    exclusion: &[f64],
) -> Vec<Vec<(Vector3<f64>, f64)>> {
    let label = argmax_rows(seg, classes);
    let o = sample.origin.map(f64::from);
    let valid = sample.pix_valid.iter().filter(|&&v| v).count().max(1);
    (1..classes)
        .map(|cls| {
            let votes: Vec<Vector3<f64>> = (0..label.len())
                .filter(|&i| label[i] == cls && sample.pix_valid[i])
                .map(|i| {
                    let p = sample.pix_xyz[i];
                    Vector3::new(
                        f64::from(p[0]) + f64::from(ctr[i * 3]) + o[0],
                        f64::from(p[1]) + f64::from(ctr[i * 3 + 1]) + o[1],
                        f64::from(p[2]) + f64::from(ctr[i * 3 + 2]) + o[2],
                    )
                })
                .collect();
            // MeanShift costs votes × seeds: an even subsample of at most 1,500 votes
            let step = votes.len().div_ceil(1500).max(1);
            let mut left: Vec<Vector3<f64>> = votes.into_iter().step_by(step).collect();
            let radius = exclusion.get(cls - 1).copied().unwrap_or(0.0);
            let mut found = Vec::new();
            while found.len() < modes && left.len() * step >= min_pixels {
                let Some(m) = mean_shift(&left, ms) else {
                    break;
                };
                found.push((m.centre, (m.inliers.len() * step) as f64 / valid as f64));
                left.retain(|v| (v - m.centre).norm() > radius);
            }
            found
        })
        .collect()
}

/// What a localiser's dense heads did for one class of a frame (see
/// [`StageCheck`]): pixels with depth segmented as the class, in its GT mask, in both;
/// and the centre voted by the GT mask's pixels.
#[derive(Debug, Clone, Default)]
pub(crate) struct PixelProbe {
    pub predicted: usize,
    pub truth: usize,
    pub both: usize,
    pub oracle_centre: Option<Vector3<f64>>,
}

/// Per class (index `cls - 1`), a [`PixelProbe`] of the dense heads' outputs against
/// the sample's pixel labels.
fn probe_pixels(
    sample: &data::Sample,
    seg: &[f32],
    ctr: &[f32],
    classes: usize,
    ms: &MeanShiftConfig,
) -> Vec<PixelProbe> {
    let label = argmax_rows(seg, classes);
    let mut onehot = vec![0f32; label.len() * classes];
    for (i, &l) in sample.pix_labels.iter().enumerate() {
        onehot[i * classes + l as usize] = 1.0;
    }
    let oracle = pixel_centres(sample, &onehot, ctr, classes, ms, 10, 1, &[]);
    (1..classes)
        .map(|cls| {
            let mut p = PixelProbe {
                oracle_centre: oracle[cls - 1].first().map(|(c, _)| *c),
                ..PixelProbe::default()
            };
            let pixels = label.iter().zip(&sample.pix_labels).zip(&sample.pix_valid);
            for ((&l, &g), _) in pixels.filter(|(_, &v)| v) {
                let (a, b) = (l == cls, g as usize == cls);
                p.predicted += usize::from(a);
                p.truth += usize::from(b);
                p.both += usize::from(a && b);
            }
            p
        })
        .collect()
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

/// Of several estimates of one object, the one whose model points `pts` (m, model
/// frame) lie closest, summed over the others, to where the others put them (the first
/// of equals; `None` for none). One estimate is its own medoid.
pub fn medoid(a: &[Detection], pts: &[[f64; 3]]) -> Option<Detection> {
    let placed: Vec<Vec<Vector3<f64>>> = a
        .iter()
        .map(|d| {
            pts.iter()
                .map(|p| d.pose.r * Vector3::from(*p) * 1000.0 + d.pose.t)
                .collect()
        })
        .collect();
    let cost = |i: usize| -> f64 {
        placed
            .iter()
            .map(|q| {
                q.iter()
                    .zip(&placed[i])
                    .map(|(x, y)| (x - y).norm())
                    .sum::<f64>()
            })
            .sum()
    };
    (0..a.len())
        .min_by(|&i, &j| cost(i).total_cmp(&cost(j)))
        .map(|i| a[i].clone())
}

/// Poses from per-point outputs: for each object, the points labelled as it vote for the
/// centre (point + centre offset, MeanShift); the centre cluster's inliers vote for each
/// keypoint (point + keypoint offset, MeanShift); Kabsch fits the model's centre and
/// keypoints to the voted ones — or, given `coord` (the coordinate head's model-frame
/// position of every point), a [`robust_kabsch`] of the inliers' correspondences; given
/// also `frag` (the fragment head's log-probabilities, `[n·F]`), the rotation among
/// `fragment_fit`'s hypotheses that `fragment_likelihood` ranks first. `only`: vote for this class alone (a crop's object);
/// `origin` is added back to positions taken relative to it. Returns the detections and
/// the milliseconds spent voting and fitting.
#[allow(clippy::too_many_arguments)]
pub fn vote(
    xyz: &[[f32; 3]],
    label: &[usize],
    kp: &[f32],
    ctr: &[f32],
    coord: Option<&[f32]>,
    frag: Option<&[f32]>,
    objects: &ObjectSet,
    ms: &MeanShiftConfig,
    min_points: usize,
    only: Option<usize>,
    origin: [f32; 3],
) -> (Vec<Detection>, f64, f64) {
    let n = xyz.len();
    let n_kp = objects.keypoints.first().map_or(0, Vec::len);
    let (mut t_vote, mut t_fit) = (0.0, 0.0);
    let mut dets = Vec::new();
    let o = Vector3::new(
        f64::from(origin[0]),
        f64::from(origin[1]),
        f64::from(origin[2]),
    );
    let p = |i: usize| {
        let q = xyz[i];
        Vector3::new(f64::from(q[0]), f64::from(q[1]), f64::from(q[2])) + o
    };
    let off = |v: &[f32], o: usize| {
        Vector3::new(f64::from(v[o]), f64::from(v[o + 1]), f64::from(v[o + 2]))
    };
    for (ci, &obj_id) in objects.ids.iter().enumerate() {
        let cls = ci + 1;
        if only.is_some_and(|c| c != cls) {
            continue;
        }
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
        // with the coordinate head: the pose of its dense correspondences (a robust
        // Kabsch), translation included; else Kabsch of the voted keypoints. The voted
        // centre and keypoints of a crop network stay where the crop's origin puts them
        // (its offset heads learned the centre at the origin: an origin 0.15 d off moves
        // them 0.15 d), while the model-frame coordinates follow the object; their
        // translation took the teacher from 59.8 to 70.6 % with both stages
        // (docs/results.md, "Session 24")
        // the fragment fit where this object has fragments, else the coordinate fit
        let frag = frag.filter(|_| objects.fragments.get(ci).is_some_and(|f| !f.is_empty()));
        let fitted = match (coord, frag) {
            (Some(co), None) => {
                let (m, c): (Vec<_>, Vec<_>) =
                    voters.iter().map(|&i| (off(co, i * 3), p(i))).unzip();
                let floor = 0.02 * objects.diameters[ci];
                robust_kabsch(&m, &c, floor).map(|(r, t, _)| (r, t))
            }
            (Some(co), Some(fl)) => {
                let pts: Vec<Vector3<f64>> = voters.iter().map(|&i| p(i)).collect();
                // the hypothesis the fragment head finds most likely
                fragment_fit(co, fl, &voters, &pts, objects, cls).and_then(|hyps| {
                    hyps.into_iter()
                        .map(|(r, t)| {
                            let ll = fragment_likelihood(fl, &voters, &pts, &r, &t, objects, cls);
                            (ll, r, t)
                        })
                        .max_by(|a, b| a.0.total_cmp(&b.0))
                        .map(|(_, r, t)| (r, t))
                })
            }
            _ => kabsch(&model_pts, &found),
        };
        if let Some((r, tr)) = fitted {
            dets.push(Detection {
                obj_id,
                pose: Pose::new(r, tr * 1000.0),
                score: cm.inliers.len() as f64 / n as f64,
                centre: [cm.centre.x, cm.centre.y, cm.centre.z],
            });
        }
        t_fit += tf.elapsed().as_secs_f64() * 1e3;
    }
    (dets, t_vote, t_fit)
}

/// The poses the fragment fit weighs (`fragment_fit`): the robust Kabsch of the
/// coordinate head's correspondences, RANSAC ([`ransac_kabsch`], threshold 0.1 d) of
/// the same correspondences kept within their fragments' cells ([`snap_to_fragments`]),
/// and each of the two turned by a half-turn about each model axis through the model's
/// origin (the views a near-symmetric object confuses), which keeps the translation.
/// `None` without a fit.
fn fragment_fit(
    coord: &[f32],
    frag_logp: &[f32],
    voters: &[usize],
    pts: &[Vector3<f64>],
    objects: &ObjectSet,
    cls: usize,
) -> Option<Vec<(Matrix3<f64>, Vector3<f64>)>> {
    let nf = objects.fragments.get(cls - 1).map_or(0, Vec::len);
    if nf == 0 {
        return None;
    }
    let d = objects.diameters[cls - 1];
    let at = |v: &[f32], i: usize| {
        Vector3::new(
            f64::from(v[i * 3]),
            f64::from(v[i * 3 + 1]),
            f64::from(v[i * 3 + 2]),
        )
    };
    let raw: Vec<Vector3<f64>> = voters.iter().map(|&i| at(coord, i)).collect();
    let mut snapped: Vec<f32> = voters
        .iter()
        .flat_map(|&i| coord[i * 3..i * 3 + 3].to_vec())
        .collect();
    let logits: Vec<f32> = voters
        .iter()
        .flat_map(|&i| frag_logp[i * nf..(i + 1) * nf].to_vec())
        .collect();
    snap_to_fragments(&mut snapped, &logits, objects, cls);
    let snapped: Vec<Vector3<f64>> = (0..voters.len()).map(|i| at(&snapped, i)).collect();
    let mut base = Vec::new();
    if let Some((r, t, _)) = robust_kabsch(&raw, pts, 0.02 * d) {
        base.push((r, t));
    }
    if let Some((r, t, _)) = ransac_kabsch(&snapped, pts, 0.1 * d, 256) {
        base.push((r, t));
    }
    if base.is_empty() {
        return None;
    }
    let turns = [
        Matrix3::identity(),
        Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0)),
        Matrix3::from_diagonal(&Vector3::new(-1.0, 1.0, -1.0)),
        Matrix3::from_diagonal(&Vector3::new(-1.0, -1.0, 1.0)),
    ];
    Some(
        base.iter()
            .flat_map(|(r, t)| turns.iter().map(move |h| (r * h, *t)))
            .collect(),
    )
}

/// The mean log-probability, under the fragment head, of the fragments a pose puts the
/// voters' points on: each point taken into the model frame (Rᵀ(p − t)), its nearest
/// fragment, that fragment's log-probability at the point.
fn fragment_likelihood(
    frag_logp: &[f32],
    voters: &[usize],
    pts: &[Vector3<f64>],
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    objects: &ObjectSet,
    cls: usize,
) -> f64 {
    let nf = objects.fragments.get(cls - 1).map_or(0, Vec::len);
    if nf == 0 || voters.is_empty() {
        return f64::NEG_INFINITY;
    }
    let sum: f64 = voters
        .iter()
        .zip(pts)
        .map(|(&i, p)| {
            let m = r.transpose() * (p - t);
            let f = objects.fragment_of(cls, [m.x, m.y, m.z]);
            f64::from(frag_logp[i * nf + f])
        })
        .sum();
    sum / voters.len() as f64
}

/// Keeps each point's coordinate prediction (`coord`, `[n·3]`, m) within the cell of its
/// most likely surface fragment of class `cls` (`frag`: `[n·F]` logits): the model
/// position becomes the fragment's centre plus the prediction's offset from it, cut to
/// half the fragments' median spacing. Where the coordinate head averages two views that
/// look alike, the classification has picked one.
pub fn snap_to_fragments(coord: &mut [f32], frag: &[f32], objects: &ObjectSet, cls: usize) {
    let Some(centres) = objects.fragments.get(cls - 1) else {
        return;
    };
    let nf = centres.len();
    if nf == 0 || frag.len() != coord.len() / 3 * nf {
        return;
    }
    let radius = 0.5 * fragment_spacing(centres);
    for (i, logits) in frag.chunks(nf).enumerate() {
        let f = argmax_rows(logits, nf)[0];
        let c = centres[f];
        let q = &mut coord[i * 3..i * 3 + 3];
        let d = [0, 1, 2].map(|k| f64::from(q[k]) - c[k]);
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let s = if len > radius { radius / len } else { 1.0 };
        for k in 0..3 {
            q[k] = (c[k] + d[k] * s) as f32;
        }
    }
}

/// The median distance from each fragment centre to its nearest other one (m).
fn fragment_spacing(centres: &[[f64; 3]]) -> f64 {
    let mut nn: Vec<f64> = centres
        .iter()
        .enumerate()
        .map(|(i, a)| {
            centres
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(_, b)| {
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
                })
                .fold(f64::INFINITY, f64::min)
        })
        .filter(|d| d.is_finite())
        .collect();
    if nn.is_empty() {
        return 0.0;
    }
    nn.sort_by(f64::total_cmp);
    nn[nn.len() / 2]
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
            .map_err(|e| Error::setting("jobs", e.to_string()))?;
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
                time: t.total_ms / 1000.0,
            });
        }
    }
    rep.mean = sum.scaled(frames.len().max(1) as f64);
    rep.wall_s = t0.elapsed().as_secs_f64();
    Ok(rep)
}
