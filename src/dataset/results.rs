//! BOP results CSV (`scene_id,im_id,obj_id,score,R,t,time`) and its JSON sidecar.
//!
//! `R` is 9 space-separated values, row-major; `t` 3 values in mm; `time` seconds per
//! image (−1 unknown). The sidecar `<file>.json` (for example `ra6d.csv.json`) carries
//! the method, condition, model config, variant flags and per-stage timings.

use crate::error::{Error, Result};
use crate::geometry::Pose;
use std::path::{Path, PathBuf};

/// Columns a results CSV must have (`time` is optional and defaults to −1).
pub const REQUIRED_COLUMNS: [&str; 6] = ["scene_id", "im_id", "obj_id", "score", "R", "t"];

/// One pose estimate (a row of a BOP results CSV).
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// Confidence; the highest-scoring estimate wins a GT instance.
    pub score: f64,
    /// Estimated pose, model → camera, t in mm.
    pub pose: Pose,
    /// Seconds spent on the image (−1 unknown).
    pub time: f64,
}

/// What to do with an estimated R that is not a rotation (‖RᵀR − I‖ > 1e-3 or det ≤ 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RotationCheck {
    /// Refuse the file with an error naming the line (default).
    #[default]
    Strict,
    /// Replace R by the nearest rotation and report a warning.
    Repair,
}

/// Estimates read from a results CSV, with warnings for the user.
#[derive(Debug, Clone, Default)]
pub struct EstimateSet {
    /// The rows, in file order.
    pub estimates: Vec<Estimate>,
    /// Warnings (repaired rotations).
    pub warnings: Vec<String>,
}

fn parse_num<T: std::str::FromStr>(path: &Path, line: u64, col: &str, s: &str) -> Result<T> {
    s.trim().parse::<T>().map_err(|_| {
        Error::invalid(
            path,
            format!("line {line}, column {col}"),
            format!("expected a number, got \"{s}\""),
        )
    })
}

fn parse_vec(path: &Path, line: u64, col: &str, s: &str, n: usize) -> Result<Vec<f64>> {
    let vals: Vec<&str> = s.split_whitespace().collect();
    if vals.len() != n {
        return Err(Error::invalid(
            path,
            format!("line {line}, column {col}"),
            format!("expected {n} space-separated numbers, got {}", vals.len()),
        ));
    }
    let v: Vec<f64> = vals
        .iter()
        .map(|x| parse_num::<f64>(path, line, col, x))
        .collect::<Result<_>>()?;
    if v.iter().any(|x| !x.is_finite()) {
        return Err(Error::invalid(
            path,
            format!("line {line}, column {col}"),
            "values must be finite",
        ));
    }
    Ok(v)
}

/// Reads a BOP results CSV. Columns are found by name; every bad field is an error
/// naming the line and column.
pub fn read_estimates(path: &Path, rotations: RotationCheck) -> Result<EstimateSet> {
    let bytes = crate::io::read_bytes(path)?;
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(bytes.as_slice());
    let csv_err = |e: csv::Error| {
        match e.kind() {
        csv::ErrorKind::UnequalLengths {
            pos,
            expected_len,
            len,
        } => Error::invalid(
            path,
            format!("line {}", pos.as_ref().map_or(0, |p| p.line())),
            format!(
                "{len} columns, expected {expected_len} like the header (BOP's results layout: scene_id,im_id,obj_id,score,R,t,time; R and t space-separated)"
            ),
        ),
        _ => Error::malformed(path, "CSV", e),
    }
    };
    let headers = rdr.headers().map_err(csv_err)?.clone();
    let find = |name: &str| headers.iter().position(|h| h == name);
    let mut cols = [0usize; 6];
    for (k, name) in REQUIRED_COLUMNS.iter().enumerate() {
        cols[k] = find(name).ok_or_else(|| {
            Error::invalid(
                path,
                "header",
                format!(
                    "missing column \"{name}\" (expected scene_id,im_id,obj_id,score,R,t,time; got {})",
                    headers.iter().collect::<Vec<_>>().join(",")
                ),
            )
        })?;
    }
    let time_col = find("time");
    let mut set = EstimateSet::default();
    for rec in rdr.records() {
        let rec = rec.map_err(csv_err)?;
        let line = rec.position().map_or(0, |p| p.line());
        let get = |k: usize| rec.get(cols[k]).unwrap_or("");
        let scene_id = parse_num(path, line, "scene_id", get(0))?;
        let im_id = parse_num(path, line, "im_id", get(1))?;
        let obj_id = parse_num(path, line, "obj_id", get(2))?;
        let score: f64 = parse_num(path, line, "score", get(3))?;
        if !score.is_finite() {
            return Err(Error::invalid(
                path,
                format!("line {line}, column score"),
                format!("expected a finite number, got \"{}\"", get(3)),
            ));
        }
        let r = parse_vec(path, line, "R", get(4), 9)?;
        let t = parse_vec(path, line, "t", get(5), 3)?;
        let time = match time_col.and_then(|c| rec.get(c)) {
            Some(s) if !s.is_empty() => parse_num(path, line, "time", s)?,
            _ => -1.0,
        };
        let mut pose = Pose::from_bop(&r, &t);
        if !pose.is_rotation() {
            let (err, det) = pose.orthonormality_error();
            let what = format!("R is not a rotation (max |RᵀR − I| = {err:.2e}, det = {det:.4})");
            match rotations {
                RotationCheck::Strict => {
                    return Err(Error::invalid(
                        path,
                        format!("line {line}, column R"),
                        format!(
                            "{what}; pass --fix-rotations to replace it by the nearest rotation"
                        ),
                    ))
                }
                RotationCheck::Repair => {
                    set.warnings.push(format!(
                        "{}: line {line}: {what}; replaced by the nearest rotation",
                        path.display()
                    ));
                    pose = pose.orthonormalized();
                }
            }
        }
        set.estimates.push(Estimate {
            scene_id,
            im_id,
            obj_id,
            score,
            pose,
            time,
        });
    }
    Ok(set)
}

/// Formats estimates as a BOP results CSV (shortest round-trip decimal for every value).
pub fn estimates_to_csv(estimates: &[Estimate]) -> String {
    let mut s = String::from("scene_id,im_id,obj_id,score,R,t,time\n");
    for e in estimates {
        let r: Vec<String> = e
            .pose
            .r_row_major()
            .iter()
            .map(|v| format!("{v}"))
            .collect();
        let t: Vec<String> = e.pose.t.iter().map(|v| format!("{v}")).collect();
        s.push_str(&format!(
            "{},{},{},{},{},{},{}\n",
            e.scene_id,
            e.im_id,
            e.obj_id,
            e.score,
            r.join(" "),
            t.join(" "),
            e.time
        ));
    }
    s
}

/// Writes a results CSV atomically.
pub fn write_estimates(path: &Path, estimates: &[Estimate]) -> Result<()> {
    crate::io::write_bytes_atomic(path, estimates_to_csv(estimates).as_bytes())
}

/// The sidecar path of a results file: `<file>.json`.
pub fn sidecar_path(results: &Path) -> PathBuf {
    let mut s = results.as_os_str().to_os_string();
    s.push(".json");
    PathBuf::from(s)
}

/// Version of the sidecar layout written by [`Sidecar`]: 2 adds `dataset`, `split` and
/// `gt_fingerprint`.
pub const SIDECAR_SCHEMA_VERSION: u32 = 2;

/// The sidecar of a results CSV: who made the estimates, on which frames. The fields
/// every consumer relies on are typed; anything else a writer records (model config,
/// variant flags, timings, counts) is kept in `extra`, in order.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Sidecar {
    /// [`SIDECAR_SCHEMA_VERSION`] (1: files of ra6d ≤ 0.1, without the fields below).
    pub schema_version: u32,
    /// Method label (`ra6d table` rows).
    #[serde(default)]
    pub method: String,
    /// Whose frames the estimates were made on: `clean` or `aerosol`.
    #[serde(default)]
    pub condition: String,
    /// The dataset folder the estimates were made on, as given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset: Option<String>,
    /// The split.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub split: Option<String>,
    /// [`gt_fingerprint`] of that split's ground truth.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gt_fingerprint: Option<String>,
    /// Everything else.
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

impl Sidecar {
    /// A sidecar of the current schema for estimates made on `split` of `ds`.
    pub fn new(method: &str, condition: &str, ds: &super::Dataset, split: &str) -> Result<Sidecar> {
        Ok(Sidecar {
            schema_version: SIDECAR_SCHEMA_VERSION,
            method: method.to_string(),
            condition: condition.to_string(),
            dataset: Some(ds.root.display().to_string()),
            split: Some(split.to_string()),
            gt_fingerprint: Some(gt_fingerprint(ds, split)?),
            extra: serde_json::Map::new(),
        })
    }

    /// Reads the sidecar of a results file, when there is one.
    pub fn read(results: &Path) -> Result<Option<Sidecar>> {
        read_sidecar(results)?
            .map(|m| Sidecar::from_map(m, results))
            .transpose()
    }

    /// The typed view of a sidecar read by [`read_sidecar`] (of `results`).
    pub fn from_map(
        m: serde_json::Map<String, serde_json::Value>,
        results: &Path,
    ) -> Result<Sidecar> {
        serde_json::from_value(serde_json::Value::Object(m)).map_err(|source| Error::Json {
            path: sidecar_path(results),
            source,
        })
    }

    /// Writes it beside `results` (atomically, pretty JSON).
    pub fn write(&self, results: &Path) -> Result<()> {
        let p = sidecar_path(results);
        let json = serde_json::to_string_pretty(self).map_err(|source| Error::Json {
            path: p.clone(),
            source,
        })?;
        crate::io::write_bytes_atomic(&p, (json + "\n").as_bytes())
    }

    /// Checks that estimates with this sidecar belong to `split` of `ds`, whose
    /// [`gt_fingerprint`] `here` gives (called only when the sidecar has one, so that
    /// callers checking several files compute it once): the error names the sidecar and
    /// the field that differs. A sidecar without the fields (schema 1) passes.
    pub fn check_matches(
        &self,
        results: &Path,
        ds: &super::Dataset,
        split: &str,
        here: impl FnOnce() -> Result<String>,
    ) -> Result<()> {
        let p = sidecar_path(results);
        if let Some(s) = &self.split {
            if s != split {
                return Err(Error::invalid(
                    &p,
                    "split",
                    format!("the estimates are for split {s}, not {split} (use --split {s})"),
                ));
            }
        }
        if let Some(f) = &self.gt_fingerprint {
            let here = here()?;
            if *f != here {
                return Err(Error::invalid(
                    &p,
                    "gt_fingerprint",
                    format!(
                        "the estimates were made on other ground truth ({} split {}: {f}; {} split {split}: {here})",
                        self.dataset.as_deref().unwrap_or("?"),
                        self.split.as_deref().unwrap_or("?"),
                        ds.root.display()
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// A fingerprint of a split's ground truth: FNV-1a (64 bit, hex) over every scene's id
/// and every image's instances (object id, R and t as exact decimal f64), in id order.
/// Formatting of the JSON files does not enter it; any change of an id or a pose does.
pub fn gt_fingerprint(ds: &super::Dataset, split: &str) -> Result<String> {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut feed = |s: &str| {
        for b in s.bytes().chain(std::iter::once(b';')) {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for scene in ds.scenes(split)? {
        feed(&format!("scene {}", scene.id));
        for (im, list) in super::bop::read_scene_gt(&scene.gt_path())? {
            feed(&format!("im {im}"));
            for g in list {
                let p = g.pose();
                feed(&format!(
                    "{} {:?} {:?}",
                    g.obj_id,
                    p.r.as_slice(),
                    p.t.as_slice()
                ));
            }
        }
    }
    Ok(format!("fnv1a64:{h:016x}"))
}

/// Reads the sidecar of a results file when it exists (must be a JSON object).
pub fn read_sidecar(results: &Path) -> Result<Option<serde_json::Map<String, serde_json::Value>>> {
    let p = sidecar_path(results);
    if !p.exists() {
        return Ok(None);
    }
    let v: serde_json::Value = super::bop::read_json(&p)?;
    match v {
        serde_json::Value::Object(m) => Ok(Some(m)),
        _ => Err(Error::invalid(&p, "top level", "expected a JSON object")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    fn est(scene: u32, im: u32) -> Estimate {
        Estimate {
            scene_id: scene,
            im_id: im,
            obj_id: 6,
            score: 0.875,
            pose: Pose::new(
                *Rotation3::from_euler_angles(0.1, 0.2, 0.3).matrix(),
                Vector3::new(1.5, -2.25, 700.125),
            ),
            time: 0.061,
        }
    }

    #[test]
    fn csv_round_trip_is_exact() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.csv");
        let v = vec![est(1, 0), est(1, 5), est(2, 3)];
        write_estimates(&p, &v).unwrap();
        let back = read_estimates(&p, RotationCheck::Strict).unwrap();
        assert_eq!(back.estimates, v);
        assert!(back.warnings.is_empty());
    }

    fn err_of(body: &str) -> String {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.csv");
        std::fs::write(&p, body).unwrap();
        read_estimates(&p, RotationCheck::Strict)
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn bad_rows_name_line_and_column() {
        let h = "scene_id,im_id,obj_id,score,R,t,time\n";
        let e = err_of("scene_id,im_id,obj_id,score,R,time\n1,0,6,1,1 0 0 0 1 0 0 0 1,-1\n");
        assert!(
            e.contains("bad.csv") && e.contains("missing column \"t\""),
            "{e}"
        );
        let e = err_of(&format!("{h}1,x,6,1,1 0 0 0 1 0 0 0 1,0 0 1,-1\n"));
        assert!(e.contains("line 2, column im_id"), "{e}");
        let e = err_of(&format!("{h}1,0,6,1,1 0 0 0 1 0 0 0,0 0 1,-1\n"));
        assert!(e.contains("column R") && e.contains("expected 9"), "{e}");
        let e = err_of(&format!("{h}1,0,6,1,1 0 0 0 2 0 0 0 1,0 0 1,-1\n"));
        assert!(e.contains("not a rotation"), "{e}");
    }

    #[test]
    fn repair_replaces_bad_rotation_with_warning() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.csv");
        std::fs::write(
            &p,
            "scene_id,im_id,obj_id,score,R,t,time\n1,0,6,1,1.01 0 0 0 1 0 0 0 1,0 0 1,-1\n",
        )
        .unwrap();
        let s = read_estimates(&p, RotationCheck::Repair).unwrap();
        assert_eq!(s.warnings.len(), 1);
        assert!(s.estimates[0].pose.is_rotation());
    }
}
