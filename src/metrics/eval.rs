//! Scoring a set of estimates against the ground truth of a split: one estimate per GT
//! instance (the highest score wins; with several instances of one object in an image,
//! estimates in score order take the unmatched instance they fit best), ADD and ADD-S
//! per instance, accuracy at `threshold × diameter`, AUC, and the summary rows that
//! `ra6d eval` prints and `ra6d table` reads.

use super::{auc, Metric, ModelPoints, AUC_MAX_MM};
use crate::dataset::results::Estimate;
use crate::geometry::Pose;
use crate::progress::Progress;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};

/// Version of the JSON summary and error-row layout.
pub const SCHEMA_VERSION: u32 = 1;

/// An object to score: its points, diameter and metric.
#[derive(Debug)]
pub struct ObjectModel {
    /// Object id.
    pub obj_id: u32,
    /// Object name.
    pub name: String,
    /// Diameter (mm), from `models_info.json`.
    pub diameter: f64,
    /// ADD or ADD-S.
    pub metric: Metric,
    /// Model points (mm) with their KD-tree.
    pub points: ModelPoints,
}

impl ObjectModel {
    /// Object `id` of `ds` scored on `points` (mm): its name and diameter from the
    /// dataset, ADD-S when `models_info.json` marks it symmetric or `symmetric` says so.
    /// `None` when the dataset has no such object.
    pub fn of(
        ds: &crate::dataset::Dataset,
        id: u32,
        points: Vec<nalgebra::Point3<f64>>,
        symmetric: bool,
    ) -> Option<ObjectModel> {
        let info = ds.models.get(&id)?;
        Some(ObjectModel {
            obj_id: id,
            name: ds.object_name(id),
            diameter: info.diameter,
            metric: if info.is_symmetric() || symmetric {
                Metric::Adds
            } else {
                Metric::Add
            },
            points: ModelPoints::new(points),
        })
    }
}

/// One ground-truth object instance.
#[derive(Debug, Clone, PartialEq)]
pub struct GtInstance {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// Index of the instance in the image's `scene_gt.json` list.
    pub gt_index: usize,
    /// GT pose.
    pub pose: Pose,
    /// Visible fraction from `scene_gt_info.json`, when the scene has one.
    pub visib_fract: Option<f64>,
}

/// Scoring options.
#[derive(Debug, Clone, Copy)]
pub struct EvalConfig {
    /// Correct when error < `threshold × diameter` (BOP/FFB6D: 0.1).
    pub threshold: f64,
    /// Compute both ADD and ADD-S for every instance (for the per-instance rows), not
    /// only the object's metric.
    pub both_metrics: bool,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            threshold: 0.1,
            both_metrics: true,
        }
    }
}

/// The score of one GT instance, and one row of `eval --errors` CSV (the columns in
/// this order; the first nine are fixed by the interface). Errors are `None` (an empty
/// cell) when no estimate matched it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InstanceResult {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// ADD (mm), when computed.
    pub add_mm: Option<f64>,
    /// ADD-S (mm), when computed.
    pub adds_mm: Option<f64>,
    /// The object's metric: `add` or `adds`.
    pub metric: Metric,
    /// The metric's error (mm); `None` without an estimate.
    pub error_mm: Option<f64>,
    /// `threshold × diameter` (mm).
    pub threshold_mm: f64,
    /// Error below the threshold.
    pub correct: bool,
    /// Index of the instance in the image's GT list.
    pub gt_index: usize,
    /// Score of the matched estimate.
    pub score: Option<f64>,
    /// The predictions file it was scored from ([`score`] sets it; empty from
    /// [`evaluate`]).
    #[serde(default)]
    pub predictions: String,
}

/// Per-object summary in the eval JSON.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ObjectSummary {
    /// Object name.
    pub name: String,
    /// Object id.
    pub obj_id: u32,
    /// `add` or `adds`.
    pub metric: Metric,
    /// GT instances scored.
    pub n: usize,
    /// Instances correct.
    pub correct: usize,
    /// `correct / n`, in [0, 1].
    pub accuracy: f64,
    /// Area under accuracy vs threshold over 0–10 cm, in [0, 1].
    pub auc: f64,
    /// GT instances without any estimate.
    #[serde(default)]
    pub missing: usize,
    /// Mean ADD(-S) error (mm) of the instances with an estimate (`None`: none had one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_error_mm: Option<f64>,
    /// Diameter (mm).
    #[serde(default)]
    pub diameter_mm: f64,
}

/// The eval summary of one predictions file.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EvalSummary {
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// The predictions file, as given.
    pub predictions: String,
    /// The split scored.
    pub split: String,
    /// Threshold as a fraction of the diameter.
    pub threshold: f64,
    /// Which GT instances were scored: `visib_fract >= X` or BOP's targets file.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub targets: String,
    /// GT instances of the scored objects left out by that rule.
    #[serde(default)]
    pub ignored_instances: usize,
    /// Per-object rows, in the order asked for.
    pub objects: Vec<ObjectSummary>,
    /// Mean of the objects' accuracies, in [0, 1].
    pub mean_accuracy: f64,
    /// The predictions' sidecar (method, condition, variant flags, timings), when present.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub metadata: Option<serde_json::Map<String, serde_json::Value>>,
    /// BOP's VSD / MSSD / MSPD recalls and average recalls (`eval --metrics`), when asked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bop: Option<super::bop::BopScores>,
}

type Key = (u32, u32, u32);

/// Scores `estimates` against `gts` for the objects in `objects` (GT instances of other
/// objects are skipped). Rows come back sorted by (scene, image, object, GT index).
pub fn evaluate(
    objects: &BTreeMap<u32, ObjectModel>,
    gts: &[GtInstance],
    estimates: &[Estimate],
    cfg: &EvalConfig,
    progress: &dyn Progress,
) -> Vec<InstanceResult> {
    let mut groups: BTreeMap<Key, Vec<&GtInstance>> = BTreeMap::new();
    for g in gts.iter().filter(|g| objects.contains_key(&g.obj_id)) {
        groups
            .entry((g.scene_id, g.im_id, g.obj_id))
            .or_default()
            .push(g);
    }
    let mut by_key: HashMap<Key, Vec<&Estimate>> = HashMap::new();
    for e in estimates {
        let k = (e.scene_id, e.im_id, e.obj_id);
        if groups.contains_key(&k) {
            by_key.entry(k).or_default().push(e);
        }
    }
    for v in by_key.values_mut() {
        // highest score first; ties keep file order (stable sort)
        v.sort_by(|a, b| b.score.total_cmp(&a.score));
    }
    let groups: Vec<(Key, Vec<&GtInstance>)> = groups.into_iter().collect();
    progress.start(gts.len() as u64, "scoring");
    let mut rows: Vec<InstanceResult> = groups
        .par_iter()
        .flat_map_iter(|(key, insts)| {
            let obj = &objects[&key.2];
            let ests = by_key.get(key).map(Vec::as_slice).unwrap_or(&[]);
            let out = score_group(obj, insts, ests, cfg);
            progress.inc(insts.len() as u64);
            out
        })
        .collect();
    progress.finish();
    rows.sort_by_key(|r| (r.scene_id, r.im_id, r.obj_id, r.gt_index));
    rows
}

fn score_group(
    obj: &ObjectModel,
    insts: &[&GtInstance],
    ests: &[&Estimate],
    cfg: &EvalConfig,
) -> Vec<InstanceResult> {
    let threshold_mm = cfg.threshold * obj.diameter;
    let mut assigned: Vec<Option<(&Estimate, f64)>> = vec![None; insts.len()];
    for e in ests {
        if assigned.iter().all(Option::is_some) {
            break;
        }
        let best = (0..insts.len())
            .filter(|&i| assigned[i].is_none())
            .map(|i| (i, obj.points.error(obj.metric, &e.pose, &insts[i].pose)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((i, err)) = best {
            assigned[i] = Some((e, err));
        }
    }
    insts
        .iter()
        .zip(assigned)
        .map(|(g, a)| {
            let (add_mm, adds_mm, error_mm, score) = match a {
                None => (None, None, None, None),
                Some((e, err)) => {
                    let other = |m: Metric| {
                        if m == obj.metric {
                            Some(err)
                        } else if cfg.both_metrics {
                            Some(obj.points.error(m, &e.pose, &g.pose))
                        } else {
                            None
                        }
                    };
                    (
                        other(Metric::Add),
                        other(Metric::Adds),
                        Some(err),
                        Some(e.score),
                    )
                }
            };
            InstanceResult {
                scene_id: g.scene_id,
                im_id: g.im_id,
                obj_id: g.obj_id,
                gt_index: g.gt_index,
                add_mm,
                adds_mm,
                metric: obj.metric,
                error_mm,
                threshold_mm,
                correct: error_mm.is_some_and(|e| e < threshold_mm),
                score,
                predictions: String::new(),
            }
        })
        .collect()
}

/// What a summary row says of an object besides its scores (kept in `eval --partial`
/// files, so that `eval --merge` needs no meshes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectMeta {
    /// Object name.
    pub name: String,
    /// `add` or `adds`.
    pub metric: Metric,
    /// Diameter (mm).
    pub diameter: f64,
}

/// The [`ObjectMeta`] of each object.
pub fn metas(objects: &BTreeMap<u32, ObjectModel>) -> BTreeMap<u32, ObjectMeta> {
    objects
        .iter()
        .map(|(id, o)| {
            (
                *id,
                ObjectMeta {
                    name: o.name.clone(),
                    metric: o.metric,
                    diameter: o.diameter,
                },
            )
        })
        .collect()
}

/// Per-object summaries of `rows`, in the order of `order` (ids), and their mean accuracy.
pub fn summarize(
    objects: &BTreeMap<u32, ObjectMeta>,
    order: &[u32],
    rows: &[InstanceResult],
) -> (Vec<ObjectSummary>, f64) {
    let mut out = Vec::new();
    for id in order {
        let Some(obj) = objects.get(id) else { continue };
        let mine: Vec<&InstanceResult> = rows.iter().filter(|r| r.obj_id == *id).collect();
        let n = mine.len();
        let correct = mine.iter().filter(|r| r.correct).count();
        let errors: Vec<Option<f64>> = mine.iter().map(|r| r.error_mm).collect();
        out.push(ObjectSummary {
            name: obj.name.clone(),
            obj_id: *id,
            metric: obj.metric,
            n,
            correct,
            accuracy: if n == 0 {
                0.0
            } else {
                correct as f64 / n as f64
            },
            auc: auc(&errors, AUC_MAX_MM),
            missing: mine.iter().filter(|r| r.error_mm.is_none()).count(),
            mean_error_mm: {
                let e: Vec<f64> = errors.iter().flatten().copied().collect();
                (!e.is_empty()).then(|| e.iter().sum::<f64>() / e.len() as f64)
            },
            diameter_mm: obj.diameter,
        });
    }
    let mean = if out.is_empty() {
        0.0
    } else {
        out.iter().map(|o| o.accuracy).sum::<f64>() / out.len() as f64
    };
    (out, mean)
}

/// What to score: the inputs of `ra6d eval`.
#[derive(Debug, Clone)]
pub struct EvalRequest {
    /// The split (`test`).
    pub split: String,
    /// Objects to score, in report order.
    pub objects: Vec<u32>,
    /// Objects scored with ADD-S whatever `models_info.json` says.
    pub symmetric: Vec<u32>,
    /// Use a seeded sample of this many model vertices instead of all of them.
    pub model_points: Option<usize>,
    /// Seed of that sample.
    pub seed: u64,
    /// Threshold and metric options.
    pub config: EvalConfig,
}

/// Loads the meshes of `req.objects` and builds their KD-trees (in parallel).
pub fn load_objects(
    ds: &crate::dataset::Dataset,
    req: &EvalRequest,
) -> crate::Result<BTreeMap<u32, ObjectModel>> {
    req.objects
        .par_iter()
        .map(|&id| {
            if !ds.models.contains_key(&id) {
                return Err(crate::Error::invalid(
                    ds.models_info_path(),
                    format!("\"{id}\""),
                    "no such object",
                ));
            }
            let path = ds.mesh_path(id);
            let mesh = crate::io::mesh::load_mesh(&path)?;
            if mesh.vertices.is_empty() {
                return Err(crate::Error::invalid(
                    &path,
                    "element vertex",
                    "the mesh has no vertices",
                ));
            }
            let pts = match req.model_points {
                Some(n) => mesh.sample_vertices(n, req.seed),
                None => mesh.vertices,
            };
            let model =
                ObjectModel::of(ds, id, pts, req.symmetric.contains(&id)).expect("checked above");
            Ok((id, model))
        })
        .collect()
}

/// Reads every `scene_gt.json` of the split: the GT instances of the given objects, with
/// their visible fraction where the scene has a `scene_gt_info.json`.
pub fn load_ground_truth(
    ds: &crate::dataset::Dataset,
    split: &str,
    objects: &[u32],
    rotations: crate::dataset::results::RotationCheck,
    warnings: &mut Vec<String>,
) -> crate::Result<Vec<GtInstance>> {
    let mut out = Vec::new();
    for scene in ds.scenes(split)? {
        let mut gt = crate::dataset::bop::read_scene_gt(&scene.gt_path())?;
        warnings.extend(crate::dataset::bop::check_gt_rotations(
            &scene.gt_path(),
            &mut gt,
            rotations,
        )?);
        let info_path = scene.gt_info_path();
        let info = if info_path.exists() {
            Some(crate::dataset::bop::read_scene_gt_info(&info_path)?)
        } else {
            None
        };
        for (im_id, list) in gt {
            let infos = match &info {
                Some(m) => match m.get(&im_id) {
                    Some(v) if v.len() == list.len() => Some(v),
                    found => {
                        return Err(crate::Error::invalid(
                            &info_path,
                            format!("image {im_id}"),
                            format!(
                                "{} entries for the {} instances of scene_gt.json",
                                found.map_or(0, Vec::len),
                                list.len()
                            ),
                        ))
                    }
                },
                None => None,
            };
            for (k, g) in list.iter().enumerate() {
                if objects.contains(&g.obj_id) {
                    out.push(GtInstance {
                        scene_id: scene.id,
                        im_id,
                        obj_id: g.obj_id,
                        gt_index: k,
                        pose: g.pose(),
                        visib_fract: infos.and_then(|v| v[k].visib_fract),
                    });
                }
            }
        }
    }
    Ok(out)
}

/// BOP's file of test targets (BOP 2019 onwards), at the dataset's root.
pub const TEST_TARGETS_FILE: &str = "test_targets_bop19.json";

/// One entry of [`TEST_TARGETS_FILE`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct TestTarget {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// Instances of the object to score in the image.
    pub inst_count: usize,
}

/// The GT instances to score and those left out.
#[derive(Debug, Clone)]
pub struct Targets {
    /// Instances scored.
    pub scored: Vec<GtInstance>,
    /// Instances left out (too little visible, or not in the targets file).
    pub ignored: Vec<GtInstance>,
    /// The rule applied, for people and for the JSON summary.
    pub rule: String,
}

/// Chooses the instances to score as BOP does. With a [`TEST_TARGETS_FILE`] at
/// `ds_root` and a split whose name starts with `test`: the listed (scene, image,
/// object)s, each its `inst_count` most visible instances. Otherwise: instances with
/// `visib_fract >= min_visib` (BOP's test targets use 0.1); an instance without a
/// visible fraction (no `scene_gt_info.json`) is scored.
pub fn select_targets(
    ds_root: &std::path::Path,
    split: &str,
    gts: Vec<GtInstance>,
    min_visib: f64,
) -> crate::Result<Targets> {
    let file = ds_root.join(TEST_TARGETS_FILE);
    if split.starts_with("test") && file.exists() {
        let list: Vec<TestTarget> = crate::dataset::bop::read_json(&file)?;
        let want: HashMap<Key, usize> = list
            .iter()
            .map(|t| ((t.scene_id, t.im_id, t.obj_id), t.inst_count))
            .collect();
        let mut groups: BTreeMap<Key, Vec<GtInstance>> = BTreeMap::new();
        for g in gts {
            groups
                .entry((g.scene_id, g.im_id, g.obj_id))
                .or_default()
                .push(g);
        }
        let (mut scored, mut ignored) = (Vec::new(), Vec::new());
        for (key, mut v) in groups {
            let n = want.get(&key).copied().unwrap_or(0);
            // most visible first; ties (and no visible fraction) keep GT order
            v.sort_by(|a, b| {
                b.visib_fract
                    .unwrap_or(1.0)
                    .total_cmp(&a.visib_fract.unwrap_or(1.0))
            });
            let rest = v.split_off(n.min(v.len()));
            scored.extend(v);
            ignored.extend(rest);
        }
        scored.sort_by_key(|g| (g.scene_id, g.im_id, g.obj_id, g.gt_index));
        return Ok(Targets {
            scored,
            ignored,
            rule: TEST_TARGETS_FILE.to_string(),
        });
    }
    let (scored, ignored) = gts
        .into_iter()
        .partition(|g| g.visib_fract.is_none_or(|v| v >= min_visib));
    Ok(Targets {
        scored,
        ignored,
        rule: format!("visib_fract >= {min_visib}"),
    })
}

/// The outcome of scoring one predictions file.
#[derive(Debug, Clone)]
pub struct FileScore {
    /// Per-GT-instance results, sorted.
    pub rows: Vec<InstanceResult>,
    /// The summary.
    pub summary: EvalSummary,
    /// Estimates for an (image, object) with no GT instance of a scored object in the split.
    pub unmatched: usize,
}

/// Scores one set of estimates: rows and summary (objects without GT instances in the
/// split are left out of the summary).
pub fn score(
    objects: &BTreeMap<u32, ObjectModel>,
    targets: &Targets,
    estimates: &[Estimate],
    req: &EvalRequest,
    predictions: &str,
    metadata: Option<serde_json::Map<String, serde_json::Value>>,
    progress: &dyn Progress,
) -> FileScore {
    let gts = &targets.scored;
    let mut rows = evaluate(objects, gts, estimates, &req.config, progress);
    for r in &mut rows {
        r.predictions = predictions.to_string();
    }
    let present: Vec<u32> = req
        .objects
        .iter()
        .copied()
        .filter(|id| gts.iter().any(|g| g.obj_id == *id))
        .collect();
    let (objs, mean) = summarize(&metas(objects), &present, &rows);
    // estimates of instances left out are ignored, as BOP does, not "unmatched"
    let gt_keys: std::collections::HashSet<Key> = gts
        .iter()
        .chain(&targets.ignored)
        .map(|g| (g.scene_id, g.im_id, g.obj_id))
        .collect();
    let unmatched = estimates
        .iter()
        .filter(|e| !gt_keys.contains(&(e.scene_id, e.im_id, e.obj_id)))
        .count();
    FileScore {
        rows,
        summary: EvalSummary {
            schema_version: SCHEMA_VERSION,
            predictions: predictions.to_string(),
            split: req.split.clone(),
            threshold: req.config.threshold,
            targets: targets.rule.clone(),
            ignored_instances: targets.ignored.len(),
            objects: objs,
            mean_accuracy: mean,
            metadata,
            bop: None,
        },
        unmatched,
    }
}

/// Version of the `eval --partial` file.
pub const PARTIAL_SCHEMA_VERSION: u32 = 1;

/// What `eval --partial` writes for `eval --merge`: one shard's scored instances of every
/// predictions file, and what the numbers depend on, so that the shards of one
/// evaluation are recognised and merge into its summaries bit for bit (the rows are the
/// one run's rows; JSON keeps every f64 exactly).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalPartial {
    /// [`PARTIAL_SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Always `ra6d-eval-partial`.
    pub kind: String,
    /// This part.
    pub shard: usize,
    /// Number of parts.
    pub shards: usize,
    /// The split scored.
    pub split: String,
    /// [`crate::dataset::results::gt_fingerprint`] of its ground truth.
    pub gt_fingerprint: String,
    /// Threshold as a fraction of the diameter.
    pub threshold: f64,
    /// The targets rule.
    pub targets: String,
    /// Everything else that changes an error: objects asked for (report order), objects
    /// forced symmetric, the model-point sample and its seed, and both metrics per row.
    pub settings: serde_json::Value,
    /// Instances of this shard left out by the rule.
    pub ignored_instances: usize,
    /// The objects scored in this shard.
    pub objects: BTreeMap<u32, ObjectMeta>,
    /// One entry per predictions file, in the order given.
    pub files: Vec<PartialFile>,
}

/// One predictions file's part of an [`EvalPartial`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartialFile {
    /// The predictions file, as given.
    pub predictions: String,
    /// Its sidecar.
    pub metadata: Option<serde_json::Map<String, serde_json::Value>>,
    /// Estimates of this shard's images without a GT instance of a scored object.
    pub unmatched: usize,
    /// The scored instances of this shard.
    pub rows: Vec<InstanceResult>,
}

/// The shard's partial of `scores` (as [`score`] made them on the shard's targets).
pub fn partial(
    shard: crate::batch::Shard,
    gt_fingerprint: String,
    settings: serde_json::Value,
    objects: &BTreeMap<u32, ObjectModel>,
    targets: &Targets,
    scores: &[FileScore],
) -> EvalPartial {
    let first = scores.first().map(|s| &s.summary);
    EvalPartial {
        schema_version: PARTIAL_SCHEMA_VERSION,
        kind: "ra6d-eval-partial".into(),
        shard: shard.index,
        shards: shard.count,
        split: first.map(|s| s.split.clone()).unwrap_or_default(),
        gt_fingerprint,
        threshold: first.map_or(0.0, |s| s.threshold),
        targets: targets.rule.clone(),
        settings,
        ignored_instances: targets.ignored.len(),
        objects: metas(objects),
        files: scores
            .iter()
            .map(|s| PartialFile {
                predictions: s.summary.predictions.clone(),
                metadata: s.summary.metadata.clone(),
                unmatched: s.unmatched,
                rows: s.rows.clone(),
            })
            .collect(),
    }
}

/// Merges the shards' partials (any order) into the one run's scores: every shard once,
/// all of one evaluation (split, ground truth, threshold, rule, settings, files). `order`
/// is the report order of the objects (`settings.objects`). Errors name the file and the
/// field.
pub fn merge_partials(
    parts: Vec<(std::path::PathBuf, EvalPartial)>,
    order: &[u32],
) -> crate::Result<Vec<FileScore>> {
    use crate::Error;
    let Some((p0, first)) = parts.first() else {
        return Err(Error::setting("--merge", "no partial files"));
    };
    let mut seen: Vec<Option<&std::path::Path>> = vec![None; first.shards];
    let mut objects: BTreeMap<u32, ObjectMeta> = BTreeMap::new();
    let mut ignored = 0;
    for (path, p) in &parts {
        if p.kind != "ra6d-eval-partial" || p.schema_version != PARTIAL_SCHEMA_VERSION {
            return Err(Error::invalid(
                path,
                "kind",
                format!(
                    "not an eval partial of schema {PARTIAL_SCHEMA_VERSION} (got {} {})",
                    p.kind, p.schema_version
                ),
            ));
        }
        let same = |field: &str, a: String, b: String| {
            if a == b {
                Ok(())
            } else {
                Err(Error::invalid(
                    path,
                    field,
                    format!(
                        "{b}, but {} has {a}: not shards of one evaluation",
                        p0.display()
                    ),
                ))
            }
        };
        same("shards", first.shards.to_string(), p.shards.to_string())?;
        same("split", first.split.clone(), p.split.clone())?;
        same(
            "gt_fingerprint",
            first.gt_fingerprint.clone(),
            p.gt_fingerprint.clone(),
        )?;
        same(
            "threshold",
            first.threshold.to_string(),
            p.threshold.to_string(),
        )?;
        same("targets", first.targets.clone(), p.targets.clone())?;
        same(
            "settings",
            first.settings.to_string(),
            p.settings.to_string(),
        )?;
        let names = |q: &EvalPartial| -> String {
            let v: Vec<&str> = q.files.iter().map(|f| f.predictions.as_str()).collect();
            v.join(", ")
        };
        same("files", names(first), names(p))?;
        if p.shard >= p.shards {
            return Err(Error::invalid(
                path,
                "shard",
                format!("{} of {} parts", p.shard, p.shards),
            ));
        }
        if let Some(other) = seen[p.shard] {
            return Err(Error::invalid(
                path,
                "shard",
                format!(
                    "shard {}/{} again (also {})",
                    p.shard,
                    p.shards,
                    other.display()
                ),
            ));
        }
        seen[p.shard] = Some(path);
        ignored += p.ignored_instances;
        objects.extend(p.objects.iter().map(|(k, v)| (*k, v.clone())));
    }
    if let Some(k) = seen.iter().position(Option::is_none) {
        return Err(Error::invalid(
            p0,
            "shard",
            format!(
                "shard {k}/{} is missing (give all {} partial files)",
                first.shards, first.shards
            ),
        ));
    }
    let present: Vec<u32> = order
        .iter()
        .copied()
        .filter(|id| objects.contains_key(id))
        .collect();
    let mut out = Vec::new();
    for (i, f) in first.files.iter().enumerate() {
        let mut rows: Vec<InstanceResult> = parts
            .iter()
            .flat_map(|(_, p)| p.files[i].rows.iter().cloned())
            .collect();
        rows.sort_by_key(|r| (r.scene_id, r.im_id, r.obj_id, r.gt_index));
        let unmatched = parts.iter().map(|(_, p)| p.files[i].unmatched).sum();
        let (objs, mean) = summarize(&objects, &present, &rows);
        out.push(FileScore {
            rows,
            summary: EvalSummary {
                schema_version: SCHEMA_VERSION,
                predictions: f.predictions.clone(),
                split: first.split.clone(),
                threshold: first.threshold,
                targets: first.targets.clone(),
                ignored_instances: ignored,
                objects: objs,
                mean_accuracy: mean,
                metadata: f.metadata.clone(),
                bop: None,
            },
            unmatched,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Point3, Vector3};

    fn object() -> BTreeMap<u32, ObjectModel> {
        let pts = vec![Point3::origin(), Point3::new(100.0, 0.0, 0.0)];
        let mut m = BTreeMap::new();
        m.insert(
            6,
            ObjectModel {
                obj_id: 6,
                name: "cat".into(),
                diameter: 100.0,
                metric: Metric::Add,
                points: ModelPoints::new(pts),
            },
        );
        m
    }

    fn shifted(x: f64) -> Pose {
        Pose::new(Matrix3::identity(), Vector3::new(x, 0.0, 500.0))
    }

    fn est(im: u32, score: f64, x: f64) -> Estimate {
        Estimate {
            scene_id: 1,
            im_id: im,
            obj_id: 6,
            score,
            pose: shifted(x),
            time: -1.0,
        }
    }

    #[test]
    fn highest_score_wins_and_missing_counts_wrong() {
        let objs = object();
        let gts: Vec<GtInstance> = (0..3)
            .map(|im| GtInstance {
                scene_id: 1,
                im_id: im,
                obj_id: 6,
                gt_index: 0,
                pose: shifted(0.0),
                visib_fract: None,
            })
            .collect();
        // image 0: best-scoring estimate is 5 mm off (correct), a worse-scoring one is exact
        // image 1: only estimate is 20 mm off (wrong at 10 mm); image 2: none.
        let ests = vec![est(0, 0.2, 0.0), est(0, 0.9, 5.0), est(1, 0.5, 20.0)];
        let rows = evaluate(
            &objs,
            &gts,
            &ests,
            &EvalConfig::default(),
            &crate::progress::NoProgress,
        );
        assert_eq!(rows.len(), 3);
        assert_eq!(rows[0].error_mm, Some(5.0));
        assert_eq!(rows[0].score, Some(0.9));
        assert!(rows[0].correct);
        assert!(!rows[1].correct);
        assert_eq!(rows[2].error_mm, None);
        assert!(!rows[2].correct);
        let (s, mean) = summarize(&metas(&objs), &[6], &rows);
        assert_eq!((s[0].n, s[0].correct, s[0].missing), (3, 1, 1));
        assert!((mean - 1.0 / 3.0).abs() < 1e-12);
    }

    fn inst(im: u32, k: usize, visib: Option<f64>) -> GtInstance {
        GtInstance {
            scene_id: 1,
            im_id: im,
            obj_id: 6,
            gt_index: k,
            pose: shifted(300.0 * k as f64),
            visib_fract: visib,
        }
    }

    #[test]
    fn targets_by_visible_fraction_and_by_bop_targets_file() {
        let gts = vec![
            inst(0, 0, Some(0.05)),
            inst(0, 1, Some(0.1)),
            inst(1, 0, None),
            inst(2, 0, Some(0.6)),
            inst(2, 1, Some(0.9)),
        ];
        let dir = tempfile::tempdir().unwrap();
        let t = select_targets(dir.path(), "test", gts.clone(), 0.1).unwrap();
        let keys = |v: &[GtInstance]| -> Vec<(u32, usize)> {
            v.iter().map(|g| (g.im_id, g.gt_index)).collect()
        };
        // 0.1 itself is kept (>=), no visible fraction is kept
        assert_eq!(keys(&t.scored), [(0, 1), (1, 0), (2, 0), (2, 1)]);
        assert_eq!(keys(&t.ignored), [(0, 0)]);
        assert_eq!(t.rule, "visib_fract >= 0.1");
        // an estimate of the left-out instance is neither scored nor "unmatched"
        let objs = object();
        let req = EvalRequest {
            split: "test".into(),
            objects: vec![6],
            symmetric: Vec::new(),
            model_points: None,
            seed: 0,
            config: EvalConfig::default(),
        };
        let only_low = select_targets(dir.path(), "test", vec![gts[0].clone()], 0.5).unwrap();
        let fs = score(
            &objs,
            &only_low,
            &[est(0, 1.0, 0.0)],
            &req,
            "p.csv",
            None,
            &crate::progress::NoProgress,
        );
        assert_eq!((fs.rows.len(), fs.unmatched), (0, 0));
        assert_eq!(fs.summary.ignored_instances, 1);
        // BOP's file: image 2 scores its one most visible instance, image 0 none
        std::fs::write(
            dir.path().join(TEST_TARGETS_FILE),
            r#"[{"im_id": 2, "inst_count": 1, "obj_id": 6, "scene_id": 1},
                {"im_id": 1, "inst_count": 1, "obj_id": 6, "scene_id": 1}]"#,
        )
        .unwrap();
        let t = select_targets(dir.path(), "test", gts.clone(), 0.1).unwrap();
        assert_eq!(keys(&t.scored), [(1, 0), (2, 1)]);
        assert_eq!(t.ignored.len(), 3);
        assert_eq!(t.rule, TEST_TARGETS_FILE);
        // a split that is not a test split does not read it
        let t = select_targets(dir.path(), "val", gts, 0.1).unwrap();
        assert_eq!(t.scored.len(), 4);
    }

    #[test]
    fn two_instances_take_their_best_estimates() {
        let objs = object();
        let gts = vec![
            GtInstance {
                scene_id: 1,
                im_id: 0,
                obj_id: 6,
                gt_index: 0,
                pose: shifted(0.0),
                visib_fract: None,
            },
            GtInstance {
                scene_id: 1,
                im_id: 0,
                obj_id: 6,
                gt_index: 1,
                pose: shifted(300.0),
                visib_fract: None,
            },
        ];
        let ests = vec![est(0, 0.9, 302.0), est(0, 0.8, 1.0)];
        let rows = evaluate(
            &objs,
            &gts,
            &ests,
            &EvalConfig::default(),
            &crate::progress::NoProgress,
        );
        assert_eq!(rows[0].error_mm, Some(1.0));
        assert_eq!(rows[1].error_mm, Some(2.0));
    }
}
