//! `ra6d eval`: ADD(-S) scores of BOP results CSVs.

use super::{Status, Ui};
use anyhow::Context;
use ra6d::dataset::results::{self, RotationCheck};
use ra6d::dataset::Dataset;
use ra6d::metrics::bop::{self, BopMetric};
use ra6d::metrics::eval::{self, EvalConfig, EvalRequest, EvalSummary, FileScore};
use ra6d::report::{Align, Cell, Table, TableFormat};
use std::path::{Path, PathBuf};

/// Score pose estimates (BOP results CSVs) against the ground truth of a split.
///
/// ADD for asymmetric objects, ADD-S for objects with symmetries in models_info.json (or
/// named with --symmetric), on all model vertices (or a seeded sample, --model-points);
/// correct when the error is below --threshold × diameter; AUC of accuracy against
/// threshold over 0–10 cm (YCB-Video VOCap). One estimate per GT instance: the highest
/// score wins; a GT instance without an estimate counts as wrong. Only the JSON files,
/// the meshes and the predictions are read.
///
/// An estimated or GT R that is not a rotation (max |RᵀR − I| > 1e-3 or det ≤ 0) is an
/// error naming the file and line (or image); with --fix-rotations it is replaced by the
/// nearest rotation (SVD) with a warning.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// The dataset folder.
    #[arg(long, default_value = ".")]
    dataset: PathBuf,
    /// The split to score.
    #[arg(long, default_value = "test")]
    split: String,
    /// A BOP results CSV (repeatable); default every *.csv in <dataset>/predictions/.
    #[arg(long = "predictions", value_name = "FILE")]
    predictions: Vec<PathBuf>,
    /// Objects to score, by name or id (cat,glue,16); default all in models_info.json.
    #[arg(long, value_name = "LIST")]
    objects: Option<String>,
    /// Correct when the error is below this fraction of the object diameter.
    #[arg(long, default_value_t = 0.1, value_parser = super::range::positive)]
    threshold: f64,
    /// Objects to score with ADD-S even without symmetries in models_info.json.
    #[arg(long, value_name = "LIST")]
    symmetric: Option<String>,
    /// Score on a seeded random sample of this many model vertices (default: all).
    #[arg(long, value_name = "N")]
    model_points: Option<usize>,
    /// Seed of the --model-points sample.
    #[arg(long, default_value_t = 0, value_parser = super::range::at_least_u64(0))]
    seed: u64,
    /// Write one CSV row per GT instance (both ADD and ADD-S) to this file.
    #[arg(long, value_name = "FILE")]
    errors: Option<PathBuf>,
    /// Replace rotations that are not orthonormal, estimated or ground truth, by the
    /// nearest rotation (with a warning) instead of refusing the file.
    #[arg(long)]
    fix_rotations: bool,
    /// Score only GT instances with at least this visible fraction (scene_gt_info.json),
    /// as BOP's test targets do; estimates of the others are ignored. Unused where the
    /// dataset has BOP's test_targets_bop19.json and the split is a test split: that file
    /// says which instances are scored.
    #[arg(long, default_value_t = 0.1, value_parser = super::range::fraction)]
    min_visib: f64,
    /// Metrics, comma-separated: `add` (ADD or ADD-S by the object's symmetry, the
    /// default), and BOP's `vsd`, `mssd`, `mspd` (`bop` = all three), scored as
    /// bop_toolkit's eval_bop19_pose.py does: recall per BOP19 threshold, the average
    /// recall of each and AR = mean(AR_VSD, AR_MSSD, AR_MSPD) (docs/bop.md).
    #[arg(long, value_name = "LIST", default_value = "add")]
    metrics: String,
    /// The test depth VSD compares against: the clean or the aerosol frame's depth.
    #[arg(long, value_enum, default_value_t = DepthCondition::Clean)]
    depth_condition: DepthCondition,
    /// Output format of the summary.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
    /// Score only part I of N of the images (the split's image k, in (scene, image)
    /// order, when k mod N = I), writing the part with --partial FILE for --merge.
    #[arg(long, value_name = "I/N", default_value = "0/1")]
    shard: ra6d::batch::Shard,
    /// Write this shard's scored instances to FILE (JSON) instead of a summary, for
    /// `ra6d eval --merge`.
    #[arg(long, value_name = "FILE")]
    partial: Option<PathBuf>,
    /// Combine the shards' --partial files into the one-run summary: the same numbers bit
    /// for bit (reads no dataset; --format and --errors apply).
    #[arg(long, value_name = "FILE", num_args = 1.., conflicts_with_all = ["partial", "predictions"])]
    merge: Vec<PathBuf>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum DepthCondition {
    Clean,
    Aerosol,
}

/// `--metrics`: whether ADD(-S) is asked, and the BOP metrics in BOP's order.
fn parse_metrics(spec: &str) -> anyhow::Result<(bool, Vec<BopMetric>)> {
    let mut add = false;
    let mut bop = Vec::new();
    for part in spec.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        match part.to_ascii_lowercase().as_str() {
            "add" | "adds" | "add-s" | "add(-s)" => add = true,
            "vsd" => bop.push(BopMetric::Vsd),
            "mssd" => bop.push(BopMetric::Mssd),
            "mspd" => bop.push(BopMetric::Mspd),
            "bop" | "bop19" => bop.extend(BopMetric::ALL),
            other => anyhow::bail!(ra6d::Error::Usage(format!(
                "--metrics: unknown metric {other:?} (expected add, vsd, mssd, mspd or bop)"
            ))),
        }
    }
    if !add && bop.is_empty() {
        anyhow::bail!(ra6d::Error::Usage(
            "--metrics: expected at least one of add, vsd, mssd, mspd".into()
        ));
    }
    bop.sort();
    bop.dedup();
    Ok((add, bop))
}

/// The images of a dataset for the BOP metrics: intrinsics from `scene_camera.json`,
/// the size from the depth frame (or the colour frame), the test depth for VSD.
struct DatasetImages {
    scenes: std::collections::HashMap<u32, ra6d::dataset::Scene>,
    cameras: std::collections::HashMap<
        u32,
        std::collections::BTreeMap<u32, ra6d::dataset::bop::CameraEntry>,
    >,
    condition: ra6d::dataset::Condition,
}

impl DatasetImages {
    fn open(
        ds: &Dataset,
        split: &str,
        condition: ra6d::dataset::Condition,
    ) -> anyhow::Result<Self> {
        let mut scenes = std::collections::HashMap::new();
        let mut cameras = std::collections::HashMap::new();
        for sc in ds.scenes(split)? {
            cameras.insert(
                sc.id,
                ra6d::dataset::bop::read_scene_camera(&sc.camera_path())?,
            );
            scenes.insert(sc.id, sc);
        }
        Ok(DatasetImages {
            scenes,
            cameras,
            condition,
        })
    }
}

impl bop::ImageSource for DatasetImages {
    fn image(&self, scene_id: u32, im_id: u32, depth: bool) -> ra6d::Result<bop::BopImage> {
        let scene = &self.scenes[&scene_id];
        let cam_path = scene.camera_path();
        let cam = self.cameras[&scene_id].get(&im_id).ok_or_else(|| {
            ra6d::Error::invalid(
                &cam_path,
                format!("\"{im_id}\""),
                "no camera entry for this image",
            )
        })?;
        let k = cam.intrinsics_of(&cam_path, im_id)?;
        let dpath = scene.depth_path(self.condition, im_id);
        if depth {
            let map = ra6d::io::png::read_depth(&dpath, cam.depth_scale)?;
            let d = ra6d::metrics::vsd::test_depth(&map);
            return Ok(bop::BopImage {
                k,
                size: d.size,
                depth: Some(d),
            });
        }
        let path = if dpath.exists() {
            dpath
        } else {
            scene.rgb_path(self.condition, im_id)
        };
        let (w, h) = image::image_dimensions(&path).map_err(|e| {
            ra6d::Error::invalid(
                &path,
                "image size",
                format!("cannot read the image header: {e}"),
            )
        })?;
        Ok(bop::BopImage {
            k,
            size: ra6d::image::ImageSize::new(w as usize, h as usize),
            depth: None,
        })
    }
}

/// Loads the meshes, points and symmetry transformations of `ids` for the BOP metrics.
/// As bop_toolkit (`model_type = "eval"`): from `models_eval/` (its `models_info.json`
/// and `obj_*.ply`) when the dataset has that folder, else from `models/`.
fn bop_objects(
    ds: &Dataset,
    ids: &[u32],
) -> anyhow::Result<std::collections::BTreeMap<u32, bop::BopObject>> {
    use rayon::prelude::*;
    let eval_dir = ds.root.join("models_eval");
    let eval_info_path = eval_dir.join("models_info.json");
    let eval_info = if eval_info_path.exists() {
        Some(ra6d::dataset::bop::read_models_info(&eval_info_path)?)
    } else {
        None
    };
    let v: Vec<ra6d::Result<(u32, bop::BopObject)>> = ids
        .par_iter()
        .map(|&id| {
            let (info, info_path, path) = match &eval_info {
                Some(m) => (
                    m.get(&id).ok_or_else(|| {
                        ra6d::Error::invalid(
                            &eval_info_path,
                            format!("\"{id}\""),
                            "no entry for this object",
                        )
                    })?,
                    eval_info_path.clone(),
                    eval_dir.join(format!("obj_{id:06}.ply")),
                ),
                None => (&ds.models[&id], ds.models_info_path(), ds.mesh_path(id)),
            };
            let syms = bop::symmetry_transformations(info, bop::MAX_SYM_DISC_STEP).map_err(
                |(field, msg)| ra6d::Error::invalid(&info_path, format!("\"{id}\".{field}"), msg),
            )?;
            let mesh = ra6d::io::mesh::load_mesh(&path)?;
            if mesh.vertices.is_empty() {
                return Err(ra6d::Error::invalid(
                    &path,
                    "element vertex",
                    "the mesh has no vertices",
                ));
            }
            Ok((
                id,
                bop::BopObject {
                    obj_id: id,
                    name: ds.object_name(id),
                    diameter: info.diameter,
                    points: mesh.vertices.clone(),
                    mesh: Some(mesh),
                    syms,
                },
            ))
        })
        .collect();
    Ok(v.into_iter().collect::<ra6d::Result<_>>()?)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Format {
    Table,
    Csv,
    /// One JSON document: the summary object for one predictions file, an array of them
    /// for several.
    Json,
    /// One summary object per line (JSON Lines).
    Jsonl,
    Markdown,
}

fn default_predictions(ds: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let dir = ds.join("predictions");
    let mut v: Vec<PathBuf> = match std::fs::read_dir(&dir) {
        Ok(rd) => rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "csv") && p.is_file())
            .collect(),
        Err(_) => Vec::new(),
    };
    v.sort();
    if v.is_empty() {
        anyhow::bail!(
            "{}: no predictions (*.csv) found; pass --predictions FILE",
            dir.display()
        );
    }
    Ok(v)
}

/// Reads the partials and merges them (`--merge`).
fn merged(args: &Args) -> anyhow::Result<Vec<FileScore>> {
    let mut parts = Vec::new();
    for p in &args.merge {
        let v: eval::EvalPartial = ra6d::dataset::bop::read_json(p)?;
        parts.push((p.clone(), v));
    }
    let order: Vec<u32> = parts
        .first()
        .and_then(|(_, p)| p.settings.get("objects"))
        .and_then(|v| serde_json::from_value(v.clone()).ok())
        .unwrap_or_default();
    Ok(eval::merge_partials(parts, &order)?)
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    if !args.merge.is_empty() {
        let scores = merged(&args)?;
        return emit(&args, &scores, &ui);
    }
    let (want_add, bop_metrics) = parse_metrics(&args.metrics)?;
    if !bop_metrics.is_empty() && (args.partial.is_some() || args.shard.count > 1) {
        anyhow::bail!(ra6d::Error::Usage(
            "--metrics vsd/mssd/mspd: not with --shard/--partial (the BOP scores are not merged yet)"
                .into()
        ));
    }
    if args.shard.count > 1 && args.partial.is_none() {
        anyhow::bail!(ra6d::Error::Usage(format!(
            "--shard {}/{}: a shard's part of the scores is written with --partial FILE and combined with --merge",
            args.shard.index, args.shard.count
        )));
    }
    if !(args.threshold.is_finite() && args.threshold > 0.0) {
        anyhow::bail!(
            "--threshold: expected a positive fraction of the diameter, got {}",
            args.threshold
        );
    }
    if args.model_points == Some(0) {
        anyhow::bail!("--model-points: expected at least 1");
    }
    let ds = Dataset::open(&args.dataset)?;
    let objects = match &args.objects {
        Some(s) => ds.resolve_objects(s)?,
        None => ds.models.keys().copied().collect(),
    };
    let symmetric = match &args.symmetric {
        Some(s) => ds.resolve_objects_in(s, "symmetric")?,
        None => Vec::new(),
    };
    let files = if args.predictions.is_empty() {
        default_predictions(&args.dataset)?
    } else {
        args.predictions.clone()
    };
    let rotations = if args.fix_rotations {
        RotationCheck::Repair
    } else {
        RotationCheck::Strict
    };
    // Read every input before computing or writing anything.
    let mut inputs = Vec::new();
    let mut unchecked = Vec::new();
    // the split's GT fingerprint, computed for the first sidecar that has one
    let mut fingerprint: Option<String> = None;
    for f in &files {
        let set = results::read_estimates(f, rotations)?;
        for w in &set.warnings {
            ui.warn(w);
        }
        let meta = results::read_sidecar(f)?;
        match &meta {
            Some(m) => results::Sidecar::from_map(m.clone(), f)?.check_matches(
                f,
                &ds,
                &args.split,
                || {
                    if fingerprint.is_none() {
                        fingerprint = Some(results::gt_fingerprint(&ds, &args.split)?);
                    }
                    Ok(fingerprint.clone().unwrap_or_default())
                },
            )?,
            None => unchecked.push(f.clone()),
        }
        inputs.push((f.clone(), set.estimates, meta));
    }
    let req = EvalRequest {
        split: args.split.clone(),
        objects: objects.clone(),
        symmetric,
        model_points: args.model_points,
        seed: args.seed,
        config: EvalConfig {
            threshold: args.threshold,
            both_metrics: args.errors.is_some() || args.partial.is_some(),
        },
    };
    let mut gt_warnings = Vec::new();
    let all = eval::load_ground_truth(&ds, &args.split, &objects, rotations, &mut gt_warnings)?;
    for w in &gt_warnings {
        ui.warn(w);
    }
    let mut targets = eval::select_targets(&ds.root, &args.split, all, args.min_visib)?;
    if args.shard.count > 1 {
        let mut images: Vec<(u32, u32)> = targets
            .scored
            .iter()
            .chain(&targets.ignored)
            .map(|g| (g.scene_id, g.im_id))
            .collect();
        images.sort_unstable();
        images.dedup();
        let images = ra6d::dataset::shards::ImageShards::new(images);
        let keep = |scene: u32, im: u32| images.keeps(args.shard, scene, im);
        targets.scored.retain(|g| keep(g.scene_id, g.im_id));
        targets.ignored.retain(|g| keep(g.scene_id, g.im_id));
        for (_, estimates, _) in &mut inputs {
            estimates.retain(|e| keep(e.scene_id, e.im_id));
        }
    }
    if !targets.ignored.is_empty() {
        ui.detail(format!(
            "{} GT instance(s) left out ({})",
            targets.ignored.len(),
            targets.rule
        ));
    }
    let gts = &targets.scored;
    for id in &objects {
        if args.objects.is_some() && args.shard.count == 1 && !gts.iter().any(|g| g.obj_id == *id) {
            ui.warn(format!(
                "object {} has no GT instance in split {}; left out",
                ds.object_name(*id),
                args.split
            ));
        }
    }
    let present: Vec<u32> = objects
        .iter()
        .copied()
        .filter(|id| gts.iter().any(|g| g.obj_id == *id))
        .collect();
    let models = if want_add {
        eval::load_objects(
            &ds,
            &EvalRequest {
                objects: present.clone(),
                ..req.clone()
            },
        )?
    } else {
        Default::default()
    };
    let bop_setup = if bop_metrics.is_empty() {
        None
    } else {
        let condition = match args.depth_condition {
            DepthCondition::Clean => ra6d::dataset::Condition::Clean,
            DepthCondition::Aerosol => ra6d::dataset::Condition::Aerosol,
        };
        Some((
            bop_objects(&ds, &present)?,
            bop::bop_targets(&ds.root, &targets)?,
            DatasetImages::open(&ds, &args.split, condition)?,
        ))
    };
    for f in &unchecked {
        ui.warn(format!(
            "{}: no sidecar ({}): cannot check that these estimates are for split {}",
            f.display(),
            results::sidecar_path(f).display(),
            args.split
        ));
    }
    ui.detail(format!(
        "{} GT instances, {} objects",
        gts.len(),
        models.len()
    ));

    let mut scores: Vec<FileScore> = Vec::new();
    for (path, estimates, meta) in inputs {
        let name = path.display().to_string();
        let bar = ui.progress();
        let mut s = eval::score(&models, &targets, &estimates, &req, &name, meta, &bar);
        if let Some((objs, bop_targets, images)) = &bop_setup {
            let taus = bop::bop19_fractions();
            let bar = ui.progress();
            let errors = bop::compute_errors(
                objs,
                bop_targets,
                &estimates,
                &bop_metrics,
                &taus,
                images,
                &bop::Rasteriser,
                &bar,
            )?;
            let order: Vec<(u32, String)> = present
                .iter()
                .map(|id| (*id, ds.object_name(*id)))
                .collect();
            s.summary.bop = Some(bop::score_all(
                &errors,
                &taus,
                &order,
                bop::time_per_image(&estimates),
            ));
        }
        if s.unmatched > 0 {
            ui.warn(format!(
                "{name}: {} estimate(s) for images or objects without GT in split {} were ignored",
                s.unmatched, args.split
            ));
        }
        scores.push(s);
    }
    if let Some(path) = &args.partial {
        let settings = serde_json::json!({
            "objects": objects,
            "symmetric": req.symmetric,
            "model_points": req.model_points,
            "seed": req.seed,
            "both_metrics": req.config.both_metrics,
            "min_visib": args.min_visib,
        });
        let fp = results::gt_fingerprint(&ds, &args.split)?;
        let part = eval::partial(args.shard, fp, settings, &models, &targets, &scores);
        ra6d::io::write_bytes_atomic(path, (serde_json::to_string(&part)? + "\n").as_bytes())?;
        ui.info(format!(
            "wrote {} (shard {}/{}: {} GT instances; combine the shards with `ra6d eval --merge`)",
            path.display(),
            args.shard.index,
            args.shard.count,
            gts.len()
        ));
        return Ok(Status::Ok);
    }
    emit(&args, &scores, &ui)
}

/// Writes `--errors` and prints the summaries.
fn emit(args: &Args, scores: &[FileScore], ui: &Ui) -> anyhow::Result<Status> {
    if let Some(err_path) = &args.errors {
        let mut w = csv::Writer::from_writer(Vec::new());
        for s in scores {
            for r in &s.rows {
                w.serialize(r)?;
            }
        }
        let bytes = w.into_inner().context("writing the errors CSV")?;
        ra6d::io::write_bytes_atomic(err_path, &bytes)?;
        ui.detail(format!("wrote {}", err_path.display()));
    }

    let summaries: Vec<&EvalSummary> = scores.iter().map(|s| &s.summary).collect();
    let text = match args.format {
        Format::Json if summaries.len() == 1 => serde_json::to_string(summaries[0])? + "\n",
        Format::Json => serde_json::to_string(&summaries)? + "\n",
        Format::Jsonl => summaries
            .iter()
            .map(|s| serde_json::to_string(s).map(|j| j + "\n"))
            .collect::<Result<String, _>>()?,
        Format::Table => tables(&summaries, false, TableFormat::Text),
        Format::Markdown => tables(&summaries, false, TableFormat::Markdown),
        Format::Csv => tables(&summaries, true, TableFormat::Csv),
    };
    super::print_stdout(&text)?;
    Ok(Status::Ok)
}

/// The ADD(-S) table (unless only BOP metrics were asked) and, when there are BOP scores,
/// the BOP table after a blank line.
fn tables(summaries: &[&EvalSummary], raw: bool, format: TableFormat) -> String {
    let with_bop = summaries.iter().any(|s| s.bop.is_some());
    let with_add = !with_bop || summaries.iter().any(|s| !s.objects.is_empty());
    let mut out = String::new();
    if with_add {
        out += &summary_table(summaries, raw).render(format);
    }
    if with_bop {
        if with_add {
            out.push('\n');
        }
        out += &bop_table(summaries, raw).render(format);
    }
    out
}

/// BOP rows: per predictions file and metric, one row per object and an `all` row (the
/// recall over every target, as bop_toolkit's `recall`), then the `AR` row. Percentages
/// for people, fractions in CSV.
fn bop_table(summaries: &[&EvalSummary], raw: bool) -> Table {
    let frac = |v: f64| -> Cell {
        if raw {
            Cell::from(format!("{v}"))
        } else {
            Cell::from(format!("{:.1}", v * 100.0))
        }
    };
    let header: Vec<String> = [
        "predictions",
        "metric",
        "object",
        "obj_id",
        "targets",
        if raw { "ar" } else { "ar_%" },
        if raw {
            "recall_at_thresholds"
        } else {
            "recall_%_at_thresholds"
        },
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let align = vec![
        Align::Left,
        Align::Left,
        Align::Left,
        Align::Right,
        Align::Right,
        Align::Right,
        Align::Left,
    ];
    let mut rows = Vec::new();
    for s in summaries {
        let Some(b) = &s.bop else { continue };
        for m in &b.metrics {
            for o in &m.objects {
                rows.push(vec![
                    Cell::from(s.predictions.as_str()),
                    Cell::from(m.metric.as_str()),
                    Cell::from(o.name.as_str()),
                    Cell::from(o.obj_id.to_string()),
                    Cell::from(o.targets.to_string()),
                    frac(o.ar),
                    Cell::from(""),
                ]);
            }
            let recalls: Vec<String> = m
                .recall
                .iter()
                .map(|r| {
                    if raw {
                        format!("{r}")
                    } else {
                        format!("{:.1}", r * 100.0)
                    }
                })
                .collect();
            rows.push(vec![
                Cell::from(s.predictions.as_str()),
                Cell::from(m.metric.as_str()),
                Cell::from("all"),
                Cell::from(""),
                Cell::from(b.targets.to_string()),
                frac(m.ar),
                Cell::from(recalls.join(" ")),
            ]);
        }
        if let Some(ar) = b.ar {
            rows.push(vec![
                Cell::from(s.predictions.as_str()),
                Cell::from("AR"),
                Cell::from("all"),
                Cell::from(""),
                Cell::from(b.targets.to_string()),
                frac(ar),
                Cell::from(""),
            ]);
        }
    }
    Table {
        header,
        align,
        rows,
    }
}

/// Rows (predictions × object, then a mean row per predictions file). For CSV the
/// accuracy and AUC are fractions in [0, 1]; for people, percentages.
fn summary_table(summaries: &[&EvalSummary], raw: bool) -> Table {
    let frac = |v: f64| -> Cell {
        if raw {
            Cell::from(format!("{v}"))
        } else {
            Cell::from(format!("{:.1}", v * 100.0))
        }
    };
    let (acc, auc) = if raw {
        ("accuracy", "auc")
    } else {
        ("accuracy_%", "auc_%")
    };
    let header: Vec<String> = [
        "predictions",
        "object",
        "obj_id",
        "metric",
        "n",
        "correct",
        acc,
        auc,
        "mean_error_mm",
        "missing",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let align = vec![
        Align::Left,
        Align::Left,
        Align::Right,
        Align::Left,
        Align::Right,
        Align::Right,
        Align::Right,
        Align::Right,
        Align::Right,
        Align::Right,
    ];
    let err = |v: Option<f64>| -> Cell {
        match (v, raw) {
            (None, _) => Cell::from(""),
            (Some(e), true) => Cell::from(format!("{e}")),
            (Some(e), false) => Cell::from(format!("{e:.1}")),
        }
    };
    let mut rows = Vec::new();
    for s in summaries {
        for o in &s.objects {
            rows.push(vec![
                Cell::from(s.predictions.as_str()),
                Cell::from(o.name.as_str()),
                Cell::from(o.obj_id.to_string()),
                Cell::from(o.metric.as_str()),
                Cell::from(o.n.to_string()),
                Cell::from(o.correct.to_string()),
                frac(o.accuracy),
                frac(o.auc),
                err(o.mean_error_mm),
                Cell::from(o.missing.to_string()),
            ]);
        }
        // the mean error over every instance with an estimate, whatever its object
        let (sum, k) = s.objects.iter().fold((0.0, 0usize), |(a, k), o| {
            let with = o.n - o.missing;
            (a + o.mean_error_mm.unwrap_or(0.0) * with as f64, k + with)
        });
        let missing: usize = s.objects.iter().map(|o| o.missing).sum();
        let n: usize = s.objects.iter().map(|o| o.n).sum();
        let correct: usize = s.objects.iter().map(|o| o.correct).sum();
        let mean_auc = if s.objects.is_empty() {
            0.0
        } else {
            s.objects.iter().map(|o| o.auc).sum::<f64>() / s.objects.len() as f64
        };
        rows.push(vec![
            Cell::from(s.predictions.as_str()),
            Cell::from("mean"),
            Cell::from(""),
            Cell::from(""),
            Cell::from(n.to_string()),
            Cell::from(correct.to_string()),
            frac(s.mean_accuracy),
            frac(mean_auc),
            err((k > 0).then(|| sum / k as f64)),
            Cell::from(missing.to_string()),
        ]);
    }
    Table {
        header,
        align,
        rows,
    }
}
