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

/// The score of one GT instance. Errors are `None` when no estimate matched it.
#[derive(Debug, Clone, PartialEq)]
pub struct InstanceResult {
    /// The instance.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// Index in the image's GT list.
    pub gt_index: usize,
    /// ADD (mm), when computed.
    pub add_mm: Option<f64>,
    /// ADD-S (mm), when computed.
    pub adds_mm: Option<f64>,
    /// The object's metric.
    pub metric: Metric,
    /// The metric's error (mm); `None` without an estimate.
    pub error_mm: Option<f64>,
    /// `threshold × diameter` (mm).
    pub threshold_mm: f64,
    /// Error below the threshold.
    pub correct: bool,
    /// Score of the matched estimate.
    pub score: Option<f64>,
}

/// One row of `--errors` CSV: the first nine columns are fixed by the interface.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ErrorRow {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// ADD (mm), empty without an estimate.
    pub add_mm: Option<f64>,
    /// ADD-S (mm), empty without an estimate.
    pub adds_mm: Option<f64>,
    /// `add` or `adds`.
    pub metric: Metric,
    /// The metric's error (mm), empty without an estimate.
    pub error_mm: Option<f64>,
    /// `threshold × diameter` (mm).
    pub threshold_mm: f64,
    /// Whether the instance counts as correct.
    pub correct: bool,
    /// Index of the instance in the image's GT list.
    pub gt_index: usize,
    /// Score of the matched estimate, empty without one.
    pub score: Option<f64>,
    /// The predictions file.
    pub predictions: String,
}

impl ErrorRow {
    /// The row of `r` for predictions file `predictions`.
    pub fn new(r: &InstanceResult, predictions: &str) -> Self {
        ErrorRow {
            scene_id: r.scene_id,
            im_id: r.im_id,
            obj_id: r.obj_id,
            add_mm: r.add_mm,
            adds_mm: r.adds_mm,
            metric: r.metric,
            error_mm: r.error_mm,
            threshold_mm: r.threshold_mm,
            correct: r.correct,
            gt_index: r.gt_index,
            score: r.score,
            predictions: predictions.to_string(),
        }
    }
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
    /// Per-object rows, in the order asked for.
    pub objects: Vec<ObjectSummary>,
    /// Mean of the objects' accuracies, in [0, 1].
    pub mean_accuracy: f64,
    /// The predictions' sidecar (method, condition, variant flags, timings), when present.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub metadata: Option<serde_json::Map<String, serde_json::Value>>,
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
            }
        })
        .collect()
}

/// Per-object summaries of `rows`, in the order of `order` (ids), and their mean accuracy.
pub fn summarize(
    objects: &BTreeMap<u32, ObjectModel>,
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
        let (s, mean) = summarize(&objs, &[6], &rows);
        assert_eq!((s[0].n, s[0].correct, s[0].missing), (3, 1, 1));
        assert!((mean - 1.0 / 3.0).abs() < 1e-12);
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
            },
            GtInstance {
                scene_id: 1,
                im_id: 0,
                obj_id: 6,
                gt_index: 1,
                pose: shifted(300.0),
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
            let info = ds.models.get(&id).ok_or_else(|| {
                crate::Error::invalid(ds.models_info_path(), format!("\"{id}\""), "no such object")
            })?;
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
            let metric = if info.is_symmetric() || req.symmetric.contains(&id) {
                Metric::Adds
            } else {
                Metric::Add
            };
            Ok((
                id,
                ObjectModel {
                    obj_id: id,
                    name: ds.object_name(id),
                    diameter: info.diameter,
                    metric,
                    points: ModelPoints::new(pts),
                },
            ))
        })
        .collect()
}

/// Reads every `scene_gt.json` of the split: the GT instances of the given objects.
pub fn load_ground_truth(
    ds: &crate::dataset::Dataset,
    split: &str,
    objects: &[u32],
) -> crate::Result<Vec<GtInstance>> {
    let mut out = Vec::new();
    for scene in ds.scenes(split)? {
        let gt = crate::dataset::bop::read_scene_gt(&scene.gt_path())?;
        for (im_id, list) in gt {
            for (k, g) in list.iter().enumerate() {
                if objects.contains(&g.obj_id) {
                    out.push(GtInstance {
                        scene_id: scene.id,
                        im_id,
                        obj_id: g.obj_id,
                        gt_index: k,
                        pose: g.pose(),
                    });
                }
            }
        }
    }
    Ok(out)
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
    gts: &[GtInstance],
    estimates: &[Estimate],
    req: &EvalRequest,
    predictions: &str,
    metadata: Option<serde_json::Map<String, serde_json::Value>>,
    progress: &dyn Progress,
) -> FileScore {
    let rows = evaluate(objects, gts, estimates, &req.config, progress);
    let present: Vec<u32> = req
        .objects
        .iter()
        .copied()
        .filter(|id| gts.iter().any(|g| g.obj_id == *id))
        .collect();
    let (objs, mean) = summarize(objects, &present, &rows);
    let gt_keys: std::collections::HashSet<Key> = gts
        .iter()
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
            objects: objs,
            mean_accuracy: mean,
            metadata,
        },
        unmatched,
    }
}
