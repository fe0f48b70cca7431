//! Shards of a per-image run (`infer --shard I/N`, `refine --shard I/N`) and their merge
//! into the one-run results CSV and sidecar (`ra6d merge`).
//!
//! A shard's sidecar records `shard: {index, count, command}`. Merging checks that the
//! parts are the `count` shards of one run — every index once, every other sidecar field
//! the same — concatenates their rows in (scene, image) order and combines the fields a
//! shard counts for itself: `infer`'s `frames`, `frames_without_estimate`, `wall_s` (summed),
//! `timing_ms` (means weighted by frames), `frames_per_s` (frames over the summed wall
//! time), and the `refine` counts (`accepted`, `kept`, `no_frame` summed, `ms_per_object`
//! weighted by the refined objects).

use super::results::{sidecar_path, Estimate, Sidecar};
use crate::batch::Shard;
use crate::error::{Error, Result};
use serde_json::{Map, Value};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The sidecar field that marks a shard.
pub const SHARD_FIELD: &str = "shard";

/// What a shard's sidecar records under [`SHARD_FIELD`].
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ShardRecord {
    /// This part, `0..count`.
    pub index: usize,
    /// Number of parts.
    pub count: usize,
    /// The command that made it: `infer` or `refine`.
    pub command: String,
}

impl ShardRecord {
    /// The record of `shard` of a `command` run, or `None` for a whole run.
    pub fn of(shard: Shard, command: &str) -> Option<ShardRecord> {
        (shard.count > 1).then(|| ShardRecord {
            index: shard.index,
            count: shard.count,
            command: command.to_string(),
        })
    }

    /// Puts it into a sidecar.
    pub fn record(&self, side: &mut Sidecar) {
        side.extra.insert(
            SHARD_FIELD.into(),
            serde_json::to_value(self).expect("a shard record serialises"),
        );
    }
}

/// The shard of each image of a list in (scene, image) order: image k is in shard
/// `k mod N`. Images not in the list (estimates for frames the split does not have) belong
/// to shard 0, so that every estimate is in exactly one shard.
pub struct ImageShards {
    index: HashMap<(u32, u32), usize>,
}

impl ImageShards {
    /// Over `images` (their order defines the shards).
    pub fn new(images: impl IntoIterator<Item = (u32, u32)>) -> Self {
        let mut index = HashMap::new();
        for im in images {
            let k = index.len();
            index.entry(im).or_insert(k);
        }
        ImageShards { index }
    }

    /// Whether `shard` holds image (scene_id, im_id).
    pub fn keeps(&self, shard: Shard, scene_id: u32, im_id: u32) -> bool {
        match self.index.get(&(scene_id, im_id)) {
            Some(&k) => shard.keeps(k),
            None => shard.index == 0,
        }
    }
}

/// One part to merge: the results CSV's path, its rows and its sidecar.
pub struct Part {
    /// The results CSV.
    pub path: PathBuf,
    /// Its rows.
    pub estimates: Vec<Estimate>,
    /// Its sidecar.
    pub sidecar: Sidecar,
}

/// Top-level counts of an `infer` shard (summed or combined, not compared).
const INFER_COUNTS: [&str; 5] = [
    "frames",
    "frames_without_estimate",
    "wall_s",
    "frames_per_s",
    "timing_ms",
];
/// Counts of the `refine` object (of `refine`, or of `infer --refine`).
const REFINE_COUNTS: [&str; 4] = ["accepted", "kept", "no_frame", "ms_per_object"];
/// The `refine` object's input file: refinements of different shards read different ones.
const REFINE_INPUT: &str = "input";

fn shard_of(p: &Part) -> Result<ShardRecord> {
    let side = sidecar_path(&p.path);
    let v = p.sidecar.extra.get(SHARD_FIELD).ok_or_else(|| {
        Error::invalid(
            &side,
            SHARD_FIELD,
            "not a shard (made without --shard I/N): nothing to merge",
        )
    })?;
    serde_json::from_value(v.clone()).map_err(|e| Error::malformed(&side, SHARD_FIELD, e))
}

fn num(p: &Path, m: &Map<String, Value>, field: &str) -> Result<f64> {
    match m.get(field) {
        None => Ok(0.0),
        Some(v) => v.as_f64().ok_or_else(|| {
            Error::invalid(
                sidecar_path(p),
                field,
                format!("expected a number, got {v}"),
            )
        }),
    }
}

/// The fields of `m` that are compared between shards: all but the counts.
fn comparable(m: &Map<String, Value>, command: &str) -> Map<String, Value> {
    let mut c = m.clone();
    c.remove(SHARD_FIELD);
    if command == "infer" {
        for k in INFER_COUNTS {
            c.remove(k);
        }
    }
    if let Some(Value::Object(r)) = c.get_mut("refine") {
        for k in REFINE_COUNTS.iter().chain(&[REFINE_INPUT]) {
            r.remove(*k);
        }
    }
    c
}

/// The first field (dotted path) where two JSON objects differ.
fn first_difference(a: &Map<String, Value>, b: &Map<String, Value>) -> Option<String> {
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    for k in keys {
        match (a.get(k), b.get(k)) {
            (Some(Value::Object(x)), Some(Value::Object(y))) => {
                if let Some(d) = first_difference(x, y) {
                    return Some(format!("{k}.{d}"));
                }
            }
            (x, y) if x != y => return Some(k.clone()),
            _ => {}
        }
    }
    None
}

/// Merges the shards of one run into its one-run rows (in (scene, image) order, each
/// image's rows as its shard wrote them) and sidecar. Errors name the part's sidecar and
/// the field: not a shard, shards of different runs or counts, an index twice or missing.
pub fn merge(parts: Vec<Part>) -> Result<(Vec<Estimate>, Sidecar)> {
    let Some(first) = parts.first() else {
        return Err(Error::setting("parts", "nothing to merge"));
    };
    let rec0 = shard_of(first)?;
    let typed = |s: &Sidecar| {
        let mut s = s.clone();
        s.extra = Map::new();
        s
    };
    let base = comparable(&first.sidecar.extra, &rec0.command);
    let mut seen: Vec<Option<&Path>> = vec![None; rec0.count];
    for p in &parts {
        let side = sidecar_path(&p.path);
        let rec = shard_of(p)?;
        if rec.count != rec0.count || rec.command != rec0.command {
            return Err(Error::invalid(
                &side,
                SHARD_FIELD,
                format!(
                    "shard {}/{} of a `{}` run, but {} is a shard of {} of a `{}` run",
                    rec.index,
                    rec.count,
                    rec.command,
                    first.path.display(),
                    rec0.count,
                    rec0.command
                ),
            ));
        }
        if rec.index >= rec.count {
            return Err(Error::invalid(
                &side,
                SHARD_FIELD,
                format!("index {} of {} parts", rec.index, rec.count),
            ));
        }
        if let Some(other) = seen[rec.index] {
            return Err(Error::invalid(
                &side,
                SHARD_FIELD,
                format!(
                    "shard {}/{} again (also {})",
                    rec.index,
                    rec.count,
                    other.display()
                ),
            ));
        }
        seen[rec.index] = Some(&p.path);
        let field = if typed(&p.sidecar) != typed(&first.sidecar) {
            let a = serde_json::to_value(typed(&first.sidecar)).unwrap_or_default();
            let b = serde_json::to_value(typed(&p.sidecar)).unwrap_or_default();
            match (a, b) {
                (Value::Object(a), Value::Object(b)) => first_difference(&a, &b),
                _ => Some("top level".into()),
            }
        } else {
            first_difference(&base, &comparable(&p.sidecar.extra, &rec.command))
        };
        if let Some(f) = field {
            return Err(Error::invalid(
                &side,
                f,
                format!(
                    "differs from {}: the parts are not shards of one run",
                    sidecar_path(&first.path).display()
                ),
            ));
        }
    }
    if let Some(missing) = seen.iter().position(Option::is_none) {
        return Err(Error::invalid(
            sidecar_path(&first.path),
            SHARD_FIELD,
            format!(
                "shard {missing}/{} is missing (give all {} parts)",
                rec0.count, rec0.count
            ),
        ));
    }

    let mut merged = first.sidecar.clone();
    merged.extra.remove(SHARD_FIELD);
    if rec0.command == "infer" {
        let (mut frames, mut empty, mut wall) = (0.0, 0.0, 0.0);
        let mut timing: Map<String, Value> = Map::new();
        let mut sums: Vec<(String, f64)> = Vec::new();
        for p in &parts {
            let m = &p.sidecar.extra;
            let f = num(&p.path, m, "frames")?;
            frames += f;
            empty += num(&p.path, m, "frames_without_estimate")?;
            wall += num(&p.path, m, "wall_s")?;
            if let Some(Value::Object(t)) = m.get("timing_ms") {
                for (k, v) in t {
                    let x = v.as_f64().ok_or_else(|| {
                        Error::invalid(
                            sidecar_path(&p.path),
                            format!("timing_ms.{k}"),
                            "expected a number",
                        )
                    })?;
                    match sums.iter_mut().find(|(n, _)| n == k) {
                        Some(s) => s.1 += x * f,
                        None => sums.push((k.clone(), x * f)),
                    }
                }
            }
        }
        for (k, s) in sums {
            timing.insert(k, Value::from(s / frames.max(1.0)));
        }
        let ins = |m: &mut Map<String, Value>, k: &str, v: Value| {
            m.insert(k.into(), v);
        };
        ins(&mut merged.extra, "frames", Value::from(frames as u64));
        ins(
            &mut merged.extra,
            "frames_without_estimate",
            Value::from(empty as u64),
        );
        ins(&mut merged.extra, "wall_s", Value::from(wall));
        ins(
            &mut merged.extra,
            "frames_per_s",
            Value::from(frames / wall.max(1e-9)),
        );
        if !timing.is_empty() {
            ins(&mut merged.extra, "timing_ms", Value::Object(timing));
        }
    }
    if merged.extra.get("refine").is_some_and(Value::is_object) {
        let (mut accepted, mut kept, mut no_frame, mut ms) = (0.0, 0.0, 0.0, 0.0);
        let mut inputs: Vec<Value> = Vec::new();
        for p in &parts {
            let Some(Value::Object(r)) = p.sidecar.extra.get("refine") else {
                continue;
            };
            if let Some(i) = r.get(REFINE_INPUT) {
                if !inputs.contains(i) {
                    inputs.push(i.clone());
                }
            }
            let a = num(&p.path, r, "accepted")?;
            let k = num(&p.path, r, "kept")?;
            accepted += a;
            kept += k;
            no_frame += num(&p.path, r, "no_frame")?;
            ms += num(&p.path, r, "ms_per_object")? * (a + k);
        }
        if let Some(Value::Object(r)) = merged.extra.get_mut("refine") {
            r.insert("accepted".into(), Value::from(accepted as u64));
            r.insert("kept".into(), Value::from(kept as u64));
            if r.contains_key("no_frame") {
                r.insert("no_frame".into(), Value::from(no_frame as u64));
            }
            r.insert(
                "ms_per_object".into(),
                Value::from(ms / (accepted + kept).max(1.0)),
            );
            if inputs.len() > 1 {
                r.insert(REFINE_INPUT.into(), Value::Array(inputs));
            }
        }
    }
    merged
        .extra
        .insert("merged_shards".into(), Value::from(rec0.count as u64));

    let mut order: Vec<&Part> = parts.iter().collect();
    order.sort_by_key(|p| shard_of(p).map(|r| r.index).unwrap_or(usize::MAX));
    let mut rows: Vec<Estimate> = order
        .into_iter()
        .flat_map(|p| p.estimates.iter().cloned())
        .collect();
    rows.sort_by_key(|e| (e.scene_id, e.im_id));
    Ok((rows, merged))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn images_are_dealt_round_robin_and_unknown_ones_go_to_shard_0() {
        let s = ImageShards::new([(1, 0), (1, 1), (2, 0), (1, 0)]);
        let a = Shard { index: 0, count: 2 };
        let b = Shard { index: 1, count: 2 };
        assert!(s.keeps(a, 1, 0) && !s.keeps(b, 1, 0));
        assert!(s.keeps(b, 1, 1) && !s.keeps(a, 1, 1));
        assert!(s.keeps(a, 2, 0));
        assert!(s.keeps(a, 9, 9) && !s.keeps(b, 9, 9));
    }

    #[test]
    fn the_first_difference_is_named_by_its_path() {
        let a: Map<String, Value> =
            serde_json::from_str(r#"{"x": 1, "m": {"p": 1, "q": [1]}}"#).unwrap();
        let b: Map<String, Value> =
            serde_json::from_str(r#"{"x": 1, "m": {"p": 1, "q": [2]}}"#).unwrap();
        assert_eq!(first_difference(&a, &b).as_deref(), Some("m.q"));
        assert_eq!(first_difference(&a, &a), None);
    }
}
