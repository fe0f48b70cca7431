//! `ra6d infer`: poses of a scene or a split from a trained pose model.

use super::{Status, Ui};
use ra6d::dataset::{Dataset, Scene};
use ra6d::nn::infer::{infer_frames, Predictor};
use std::path::{Path, PathBuf};

/// Estimate 6D poses with a trained pose model: (students) dehaze at the network's image
/// scale → AGP in memory → network → for each object, the points labelled as it vote for
/// the centre (MeanShift, Gaussian, bandwidth 0.04 m), the centre cluster's inliers vote
/// for the keypoints, and a Kabsch fit of model to voted keypoints gives the pose.
///
/// A two-stage model (a `localiser/` folder inside MODEL_DIR) first localises each object
/// on the whole frame, then runs the pose network on a metric crop around it, cut from
/// the full-resolution frame; an object the localiser misses gets no estimate.
///
/// A student reads the aerosol frames, a teacher the clean ones. Writes a BOP results CSV
/// (default `<dataset>/predictions/<model name>.csv`) and its sidecar `<file>.json` with
/// the method, condition, model config, variant flags and mean per-stage milliseconds
/// (read, dehaze, localise, agp, network, voting, fit, total). Timings are per frame as measured
/// inside each frame: with --jobs 1 they are latencies, with more jobs frames share the
/// cores.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// The model directory (`ra6d train --out`).
    #[arg(long, value_name = "MODEL_DIR")]
    model: PathBuf,
    /// One scene folder (`DATASET/SPLIT/SCENE`), instead of --dataset.
    #[arg(long, value_name = "SCENE_DIR", conflicts_with = "dataset")]
    scene: Option<PathBuf>,
    /// The dataset folder.
    #[arg(long, default_value = ".")]
    dataset: Option<PathBuf>,
    /// The split (with --dataset).
    #[arg(long, default_value = "test")]
    split: String,
    /// Objects whose frames to process (names or ids); default all the model knows.
    #[arg(long, value_name = "LIST")]
    objects: Option<String>,
    /// Frames processed at once (default: the number of CPUs).
    #[arg(long)]
    jobs: Option<usize>,
    /// Compute device of the network: cpu (Flex) or cuda (needs --features cuda).
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Points drawn per frame (default: the model's N; a multiple of 256).
    #[arg(long)]
    points: Option<usize>,
    /// Seed of the point draw.
    #[arg(long, default_value_t = 0, value_parser = super::range::at_least_u64(0))]
    seed: u64,
    /// Refine every estimate against the frame's depth afterwards (`ra6d refine`'s
    /// robust ICP, unweighted). The refinement time is added to each image's time.
    #[arg(long)]
    refine: bool,
    /// With `--refine`: the global rotation search of `ra6d refine --hypotheses` (0, 12,
    /// 24 or 60 starts; 24 takes about 10× a local refinement's time). Off by default
    /// since session 25, as in `ra6d refine`: from the shipped teacher's estimates a local
    /// refinement scores 84.4 % on the dev seed, the search 79.9 (docs/results.md).
    #[arg(long, default_value_t = 0, value_parser = super::range::hypotheses, requires = "refine")]
    refine_hypotheses: usize,
    /// Two-stage models: up to K localisations of each object per frame (the localiser's
    /// centre votes' K strongest modes, at least half a diameter apart), each its own
    /// crop and estimate, of which the one that fits the depth best is kept (see
    /// `--verify`; with `--refine`, the best after refinement). Default 4 for two-stage
    /// models (the teacher: +2.3 to +4.0 points on four seeds, at ~1.5× the time;
    /// docs/results.md "Session 25"), 1 otherwise.
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u32).range(1..=8))]
    candidates: Option<u32>,
    /// With K ≥ 2 candidates and no `--refine` (the default for two-stage models): of
    /// each object's K estimates keep the one whose pose fits the frame's depth best
    /// (`ra6d refine`'s fit at its finest width: inliers less free-space violations),
    /// without moving any pose. The fitting time is added to each image's time.
    #[arg(long, conflicts_with_all = ["refine", "all_candidates"])]
    verify: bool,
    /// With K ≥ 2 candidates: write every candidate's estimate instead of verifying them
    /// (the localiser's best has the highest score, which `eval` takes).
    #[arg(long, conflicts_with = "refine")]
    all_candidates: bool,
    /// Two-stage models: run the crop network K times on each localised object, each
    /// pass with its own draw of the crop's points, and keep the medoid of the K
    /// estimates (the one whose keypoints lie closest to where the others put them).
    /// The teacher gained 0.9–4.2 points with K = 5 on four seeds (docs/results.md,
    /// "Session 19"), at K times the crop network's time.
    #[arg(long, value_name = "K", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=16))]
    passes: u32,
    /// Two-stage models: N more zoom-ins after the first, each crop centred on the
    /// previous estimate's voted centre instead of the localiser's (the teacher: +0.8
    /// to +2.6 points with N = 1, docs/results.md "Session 24"), at N + 1 times the
    /// crop network's time.
    #[arg(long, value_name = "N", default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=4))]
    recrop: u32,
    /// Two-stage models: leave out the colour check, which settles the half-turns that
    /// leave an object's shape alike (the globe valve about its stem) by the frame's
    /// colours against the mesh's vertex colours (docs/results.md, "Session 25").
    #[arg(long)]
    no_colour_check: bool,
    /// Two-stage students: restore the frame with a pass of the dehazing network at each
    /// stage's scale, instead of once at the localiser's, the crop stage's finer image
    /// then restored from that pass's transmission and residual (docs/benchmarks.md,
    /// "Session 34").
    #[arg(long)]
    dehaze_per_stage: bool,
    /// Output CSV.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Two-stage models: also check the stages against the ground truth and write JSON
    /// to this file — the localiser's recall (centre within 0.25 × diameter), its mean
    /// centre error, and the share of each crop's points on its object, per object and
    /// overall (instances with visib_fract ≥ 0.1).
    #[arg(long, value_name = "FILE")]
    stage_report: Option<PathBuf>,
    /// Diagnostics (two-stage models): run the second stage on the ground-truth centres
    /// instead of the localiser's, to measure the pose stage alone. Not a method: the
    /// sidecar's method name says so.
    #[arg(long)]
    oracle_centres: bool,
    /// How the second stage turns its outputs into a pose: `keypoints` (FFB6D's voted
    /// keypoints and Kabsch), `coords` (the rotation from a robust Kabsch of the
    /// coordinate head's dense model-frame correspondences, the translation that then fits
    /// the voted centre and keypoints; models with a coordinate head), or `auto`: coords
    /// where the model has the head (the better fit, docs/results.md), else keypoints;
    /// `fragments` (models with a fragment head; `auto` uses it there): the rotation,
    /// among the coords fit, a RANSAC of the correspondences kept within their most
    /// likely fragments' cells and their half-turns about the model axes, under which
    /// the fragment head finds the points' fragments most likely.
    #[arg(long, value_enum, default_value = "auto")]
    fit: Fit,
    /// Whose frames to run on: default the model's (students aerosol, teachers clean).
    /// A plain BOP dataset has one set of frames, used whatever this says: say `aerosol`
    /// for real aerosol captures (default then clean). The sidecar records the condition.
    #[arg(long, value_enum)]
    condition: Option<Cond>,
    /// The method's label in the sidecar (`table` rows); default the model's method
    /// name (e.g. `RA6D`, `FFB6D (aerosol)`).
    #[arg(long)]
    label: Option<String>,
    /// Process only part I of N of the frames (frame k when k mod N = I), e.g. one task of
    /// a Slurm array; the sidecar records the shard, and `ra6d merge` combines the N
    /// parts into the one-run CSV and sidecar (docs/scaling.md).
    #[arg(long, value_name = "I/N", default_value = "0/1")]
    shard: ra6d::batch::Shard,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Cond {
    Clean,
    Aerosol,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Fit {
    Auto,
    Keypoints,
    Coords,
    Fragments,
}

fn model_name(dir: &Path) -> String {
    std::fs::canonicalize(dir)
        .ok()
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "model".into())
}

/// Localisations per object of a two-stage model unless `--candidates` says otherwise.
const DEFAULT_CANDIDATES: u32 = 4;

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let (ds, scene) = match (&args.scene, &args.dataset) {
        (Some(s), _) => {
            let scene = Scene::open(s)?;
            let root = s
                .canonicalize()
                .ok()
                .and_then(|p| p.parent().and_then(|p| p.parent()).map(Path::to_path_buf))
                .ok_or_else(|| anyhow::anyhow!("{}: expected DATASET/SPLIT/SCENE", s.display()))?;
            (Dataset::open(&root)?, Some(scene))
        }
        (None, Some(d)) => (Dataset::open(d)?, None),
        (None, None) => anyhow::bail!("give --dataset DIR or --scene SCENE_DIR"),
    };
    let mut pred = Predictor::load(&args.model, &ds, &args.device)?;
    if let Some(n) = args.points {
        pred.set_points(n)?;
    }
    let candidates = match args.candidates {
        Some(k) if k > 1 && pred.localiser.is_none() => {
            anyhow::bail!("--candidates needs a two-stage model (with a localiser)")
        }
        Some(k) => k,
        None if pred.localiser.is_some() => DEFAULT_CANDIDATES,
        None => 1,
    };
    pred.candidates = candidates as usize;
    if args.verify && candidates < 2 {
        anyhow::bail!("--verify chooses among localisations: give --candidates K with K >= 2");
    }
    // verification is the default wherever there is a choice and no refinement
    let verify = candidates > 1 && !args.refine && !args.all_candidates;
    if args.passes > 1 {
        if pred.localiser.is_none() {
            anyhow::bail!("--passes needs a two-stage model (with a localiser)");
        }
        pred.passes = args.passes as usize;
    }
    if args.recrop > 0 {
        if pred.localiser.is_none() {
            anyhow::bail!("--recrop needs a two-stage model (with a localiser)");
        }
        pred.recrop = args.recrop as usize;
    }
    pred.colour_check = !args.no_colour_check;
    pred.dehaze_once = !args.dehaze_per_stage;
    if args.oracle_centres {
        if pred.localiser.is_none() {
            anyhow::bail!("--oracle-centres needs a two-stage model (with a localiser)");
        }
        pred.oracle_centres = true;
    }
    if args.fit == Fit::Auto && pred.info.net.coord_head {
        pred.fit_coords = true;
        pred.fit_fragments = pred.info.net.fragments > 0;
    }
    if args.fit == Fit::Fragments {
        if pred.info.net.fragments == 0 {
            anyhow::bail!(
                "--fit fragments: {} has no fragment head (net.fragments)",
                args.model.join("config.json").display()
            );
        }
        pred.fit_coords = true;
        pred.fit_fragments = true;
    }
    if args.fit == Fit::Coords {
        if !pred.info.net.coord_head {
            anyhow::bail!(
                "--fit coords: {} has no coordinate head (net.coord_head)",
                args.model.join("config.json").display()
            );
        }
        pred.fit_coords = true;
    }
    let objects = match &args.objects {
        Some(s) => {
            let o = ds.resolve_objects(s)?;
            pred.check_objects(&o, &args.model)?;
            o
        }
        None => pred.info.objects.clone(),
    };
    let split = match &scene {
        Some(sc) => sc
            .dir
            .parent()
            .and_then(|p| p.file_name())
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        None => args.split.clone(),
    };
    let frames = match &scene {
        Some(sc) => ds
            .frames(&split, &objects)?
            .into_iter()
            .filter(|f| f.scene.id == sc.id)
            .collect::<Vec<_>>(),
        None => ds.frames(&args.split, &objects)?,
    };
    let frames: Vec<_> = frames
        .into_iter()
        .enumerate()
        .filter(|(k, _)| args.shard.keeps(*k))
        .map(|(_, f)| f)
        .collect();
    if frames.is_empty() {
        anyhow::bail!("no frames to process (objects {objects:?})");
    }
    let jobs = args.jobs.unwrap_or_else(rayon::current_num_threads).max(1);
    let plain = ds.is_plain(&split)?;
    let chosen = match args.condition {
        Some(Cond::Clean) => Some(ra6d::dataset::Condition::Clean),
        Some(Cond::Aerosol) => Some(ra6d::dataset::Condition::Aerosol),
        // a plain dataset's frames are clean unless said otherwise
        None if plain => Some(ra6d::dataset::Condition::Clean),
        None => None,
    };
    pred.condition = chosen;
    if let Some(l) = pred.localiser.as_mut() {
        l.condition = chosen;
    }
    if plain && args.condition.is_none() && pred.info.is_student() {
        ui.warn(format!(
            "{}: a plain BOP dataset; its frames are recorded as clean (pass --condition aerosol for aerosol captures)",
            ds.root.join(&split).display()
        ));
    }
    let condition = pred.condition().dir_name();
    ui.info(format!(
        "{} ({}), {} frames, {condition} condition, {jobs} at a time",
        args.model.display(),
        pred.info.method_name(),
        frames.len()
    ));
    if let Some(path) = &args.stage_report {
        use rayon::prelude::*;
        let per: Vec<_> = frames
            .par_iter()
            .map(|f| pred.check_stages(f, args.seed, 0.1))
            .collect::<ra6d::Result<_>>()?;
        let mut by_obj: std::collections::BTreeMap<u32, ra6d::nn::infer::StageCheck> =
            Default::default();
        let mut total = ra6d::nn::infer::StageCheck::default();
        for m in per {
            for (o, c) in m {
                by_obj.entry(o).or_default().add(&c);
                total.add(&c);
            }
        }
        let row = |c: &ra6d::nn::infer::StageCheck| {
            serde_json::json!({
                "instances": c.instances,
                "localised": c.localised,
                "recall": c.recall(),
                "mean_centre_error_over_diameter": c.centre_err_sum / c.matched.max(1) as f64,
                "crops": c.crops,
                "share_on_object": c.share(),
                "seg_precision": c.seg_both as f64 / c.seg_predicted.max(1) as f64,
                "seg_recall": c.seg_both as f64 / c.seg_truth.max(1) as f64,
                "recall_with_gt_segmentation":
                    c.oracle_seg_localised as f64 / c.instances.max(1) as f64,
                "recall_any_candidate": c.localised_any as f64 / c.instances.max(1) as f64,
            })
        };
        let objects: serde_json::Map<String, serde_json::Value> = by_obj
            .iter()
            .map(|(o, c)| (ds.object_name(*o), row(c)))
            .collect();
        let v = serde_json::json!({
            "schema_version": 1,
            "model": args.model.display().to_string(),
            "split": split,
            "frames": frames.len(),
            "recall_threshold": "centre within 0.25 × diameter",
            "overall": row(&total),
            "objects": objects,
        });
        ra6d::io::write_bytes_atomic(path, serde_json::to_string_pretty(&v)?.as_bytes())?;
        ui.info(format!(
            "stages: localiser recall {:.1} % ({} of {}), share of crop points on the object {:.1} %",
            100.0 * total.recall(),
            total.localised,
            total.instances,
            100.0 * total.share()
        ));
    }
    let bar = ui.progress();
    let mut rep = infer_frames(&pred, &frames, jobs, args.seed, &bar)?;
    let refine_cfg = ra6d::refine::RefineConfig {
        hypotheses: args.refine_hypotheses,
        ..ra6d::refine::RefineConfig::default()
    };
    let refined = if args.refine {
        let cond = pred.condition();
        // unweighted: weighting by 1 − attention did not help (docs/results.md)
        let weight = false;
        let bar = ui.progress();
        let r = ra6d::refine::refine_estimates(
            &ds,
            &split,
            cond,
            weight,
            &rep.estimates,
            &refine_cfg,
            &bar,
        )?;
        ui.info(format!(
            "refine: {} refined, {} kept, {:.2} ms per object{}",
            r.accepted,
            r.kept,
            r.ms_per_object,
            if weight {
                ", weighted by 1 − attention"
            } else {
                ""
            }
        ));
        rep.estimates = if candidates > 1 {
            best_fitting(&r.estimates, &r.fits)
        } else {
            r.estimates.clone()
        };
        Some((r, weight))
    } else if verify {
        // the fit of each estimate as it stands: no Gauss-Newton step, no search
        let cfg = ra6d::refine::RefineConfig {
            iterations: 0,
            hypotheses: 0,
            ..ra6d::refine::RefineConfig::default()
        };
        // objects without a mesh (or a models_info entry) cannot be fitted: their
        // localiser's best candidate is kept
        let info = ra6d::dataset::bop::read_models_info(&ds.models_info_path()).unwrap_or_default();
        let (fit_these, others): (Vec<_>, Vec<_>) = rep
            .estimates
            .iter()
            .cloned()
            .partition(|e| info.contains_key(&e.obj_id) && ds.mesh_path(e.obj_id).exists());
        if !others.is_empty() {
            let ids: std::collections::BTreeSet<u32> = others.iter().map(|e| e.obj_id).collect();
            ui.info(format!(
                "verify: no mesh or models_info entry for object(s) {ids:?}: their localiser's best candidate is kept"
            ));
        }
        let bar = ui.progress();
        let r = ra6d::refine::refine_estimates(
            &ds,
            &split,
            pred.condition(),
            false,
            &fit_these,
            &cfg,
            &bar,
        )?;
        ui.info(format!(
            "verify: {} estimates scored against the depth, {:.2} ms per object",
            r.estimates.len(),
            r.ms_per_object
        ));
        let mut all = r.estimates.clone();
        let mut fits = r.fits.clone();
        fits.extend(others.iter().map(|_| None));
        all.extend(others);
        rep.estimates = best_fitting(&all, &fits);
        rep.estimates
            .sort_by_key(|e| (e.scene_id, e.im_id, e.obj_id));
        None
    } else {
        None
    };
    let out = args.out.clone().unwrap_or_else(|| {
        ds.root
            .join("predictions")
            .join(format!("{}.csv", model_name(&args.model)))
    });
    if let Some(p) = out.parent() {
        if !p.as_os_str().is_empty() {
            std::fs::create_dir_all(p)?;
        }
    }
    ra6d::dataset::results::write_estimates(&out, &rep.estimates)?;
    let v = &pred.info.train.variant;
    let method = match (&args.label, args.oracle_centres) {
        (Some(l), _) => l.clone(),
        (None, true) => format!("{} (GT centres, diagnostic)", pred.info.method_name()),
        (None, false) => pred.info.method_name(),
    };
    let mut sidecar = ra6d::dataset::results::Sidecar::new(&method, condition, &ds, &split)?;
    let extra = serde_json::json!({
        "model": args.model.display().to_string(),
        "model_config": pred.info.net,
        "fit": match (pred.fit_coords, pred.fit_fragments) {
            (true, true) => "fragments",
            (true, false) => "coords",
            _ => "keypoints",
        },
        "candidates": candidates,
        "verify": verify,
        "passes": pred.passes,
        "recrop": pred.recrop,
        "colour_check": pred.colour_check && pred.localiser.is_some(),
        "dehaze_once": pred.dehaze_once && pred.localiser.is_some() && pred.info.is_student(),
        "objects": pred.info.objects,
        "dehaze": pred.info.dehaze,
        "variant": {
            "dehaze": pred.info.is_student() && !v.no_dehaze,
            "attention": pred.info.in_dim == 10,
            "distill": pred.info.is_student() && !v.no_distill,
            "kp_loss": !v.no_kp_loss,
            "teacher_init": pred.info.is_student() && !v.from_scratch,
            "depth_completion": v.depth_completion.map(|c| c.name()),
            "depth_fill": pred.fill.is_some(),
        },
        "timing_ms": rep.mean,
        "frames": rep.frames,
        "frames_without_estimate": rep.empty,
        "jobs": jobs,
        "wall_s": rep.wall_s,
        "frames_per_s": rep.frames as f64 / rep.wall_s.max(1e-9),
        "seed": args.seed,
        "points": args.points.unwrap_or(pred.info.net.points),
    });
    if let serde_json::Value::Object(m) = extra {
        sidecar.extra = m;
    }
    if let Some((r, weight)) = &refined {
        sidecar.extra.insert(
            "refine".into(),
            serde_json::json!({
                "config": refine_cfg,
                "reliability_weighting": weight,
                "accepted": r.accepted,
                "kept": r.kept,
                "ms_per_object": r.ms_per_object,
            }),
        );
    }
    if let Some(r) = ra6d::dataset::shards::ShardRecord::of(args.shard, "infer") {
        r.record(&mut sidecar);
    }
    sidecar.write(&out)?;
    let t = rep.mean;
    ui.info(format!(
        "{}: {} estimates for {} frames ({} without), {:.1} frames/s; per frame ms: read {:.1}, dehaze {:.1}, complete {:.1}, localise {:.1}, agp {:.1}, network {:.1}, voting {:.1}, fit {:.2}, total {:.1}",
        out.display(),
        rep.estimates.len(),
        rep.frames,
        rep.empty,
        rep.frames as f64 / rep.wall_s.max(1e-9),
        t.read_ms, t.dehaze_ms, t.complete_ms, t.localise_ms, t.agp_ms, t.network_ms, t.voting_ms, t.fit_ms, t.total_ms
    ));
    println!("{}", out.display());
    Ok(Status::Ok)
}

/// Of several estimates of one object in one image (the localiser's candidates), the one
/// whose refined pose fits the depth best ([`ra6d::refine::Fit::ranking`]; estimates
/// without a fit rank last, ties keep the first); file order otherwise kept.
fn best_fitting(
    estimates: &[ra6d::dataset::results::Estimate],
    fits: &[Option<ra6d::refine::Fit>],
) -> Vec<ra6d::dataset::results::Estimate> {
    let mut best: std::collections::BTreeMap<(u32, u32, u32), usize> = Default::default();
    for (i, e) in estimates.iter().enumerate() {
        let slot = best.entry((e.scene_id, e.im_id, e.obj_id)).or_insert(i);
        let better = match (&fits[i], &fits[*slot]) {
            (Some(a), Some(b)) => a.better_than(b),
            (Some(_), None) => true,
            (None, None) => e.score > estimates[*slot].score,
            (None, Some(_)) => false,
        };
        if better {
            *slot = i;
        }
    }
    let keep: std::collections::BTreeSet<usize> = best.into_values().collect();
    estimates
        .iter()
        .enumerate()
        .filter(|(i, _)| keep.contains(i))
        .map(|(_, e)| e.clone())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::best_fitting;
    use ra6d::dataset::results::Estimate;
    use ra6d::geometry::Pose;
    use ra6d::refine::Fit;

    #[test]
    fn of_an_objects_candidates_the_best_fitting_is_kept() {
        let e = |im: u32, obj: u32, score: f64| Estimate {
            scene_id: 1,
            im_id: im,
            obj_id: obj,
            score,
            pose: Pose::identity(),
            time: -1.0,
        };
        let fit = |inliers: usize, violations: usize| {
            Some(Fit {
                observed: 500,
                inliers,
                mean_residual_mm: 1.0,
                violations,
            })
        };
        // image 0: object 6's second candidate fits better (300 − 4·10 against 200);
        // object 11 has one; image 1: a candidate without a fit loses to one with
        let est = [
            e(0, 6, 0.9),
            e(0, 6, 0.5),
            e(0, 11, 0.7),
            e(1, 6, 0.9),
            e(1, 6, 0.1),
        ];
        let fits = [fit(200, 0), fit(300, 10), fit(50, 0), None, fit(1, 0)];
        let kept = best_fitting(&est, &fits);
        let got: Vec<(u32, u32, f64)> = kept.iter().map(|e| (e.im_id, e.obj_id, e.score)).collect();
        assert_eq!(got, [(0, 6, 0.5), (0, 11, 0.7), (1, 6, 0.1)]);
    }
}
