//! The BOP JSON files: `scene_camera.json`, `scene_gt.json`, `scene_gt_info.json` and
//! `models/models_info.json` (with ra6d's `name` field), read with field-level errors
//! and written in bop_toolkit's layout (one image per line, keys in numeric order).
//!
//! Unknown fields are kept (`extra`) so that rewriting a file loses nothing.

use crate::camera::Intrinsics;
use crate::error::{Error, Result};
use crate::geometry::Pose;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Extra JSON fields preserved on round trip.
pub type Extra = serde_json::Map<String, serde_json::Value>;

/// One image's entry in `scene_camera.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraEntry {
    /// Row-major 3×3 intrinsic matrix (9 values).
    #[serde(rename = "cam_K")]
    pub cam_k: Vec<f64>,
    /// Millimetres per depth-PNG unit.
    #[serde(default = "one")]
    pub depth_scale: f64,
    /// Other fields (`cam_R_w2c`, `cam_t_w2c`, `elev`, `mode`, …).
    #[serde(flatten)]
    pub extra: Extra,
}

fn one() -> f64 {
    1.0
}

impl CameraEntry {
    /// The intrinsics, checked to be a plausible pinhole matrix (no image size check).
    pub fn intrinsics(&self) -> std::result::Result<Intrinsics, crate::error::FieldError> {
        Intrinsics::from_cam_k(&self.cam_k, None)
    }

    /// [`CameraEntry::intrinsics`] of image `im` of the `scene_camera.json` at `path`,
    /// the error naming the file and the key (`"12".cam_K`).
    pub fn intrinsics_of(&self, path: &std::path::Path, im: u32) -> crate::Result<Intrinsics> {
        self.intrinsics()
            .map_err(|e| crate::Error::invalid(path, format!("\"{im}\".{}", e.field), e.message))
    }
}

/// One object instance in `scene_gt.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GtEntry {
    /// Rotation model → camera, row-major (9 values).
    #[serde(rename = "cam_R_m2c")]
    pub cam_r_m2c: Vec<f64>,
    /// Translation model → camera in mm (3 values).
    #[serde(rename = "cam_t_m2c")]
    pub cam_t_m2c: Vec<f64>,
    /// Object id (a key of `models_info.json`).
    pub obj_id: u32,
    /// Other fields.
    #[serde(flatten)]
    pub extra: Extra,
}

impl GtEntry {
    /// The pose. Lengths are checked when the file is loaded.
    pub fn pose(&self) -> Pose {
        Pose::from_bop(&self.cam_r_m2c, &self.cam_t_m2c)
    }

    /// An entry for `obj_id` at `pose`.
    pub fn new(obj_id: u32, pose: &Pose) -> Self {
        GtEntry {
            cam_r_m2c: pose.r_row_major().to_vec(),
            cam_t_m2c: pose.t.iter().copied().collect(),
            obj_id,
            extra: Extra::new(),
        }
    }
}

/// One object instance in `scene_gt_info.json`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct GtInfoEntry {
    /// Bounding box of the whole projected object `[x, y, w, h]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bbox_obj: Option<[i64; 4]>,
    /// Bounding box of the visible part `[x, y, w, h]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bbox_visib: Option<[i64; 4]>,
    /// Pixels of the whole projected object.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub px_count_all: Option<u64>,
    /// Object pixels with a valid depth reading.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub px_count_valid: Option<u64>,
    /// Visible object pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub px_count_visib: Option<u64>,
    /// Visible fraction of the object, in [0, 1].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub visib_fract: Option<f64>,
    /// Other fields.
    #[serde(flatten)]
    pub extra: Extra,
}

/// A continuous symmetry in `models_info.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContinuousSymmetry {
    /// Rotation axis (unit vector, model frame).
    pub axis: [f64; 3],
    /// A point on the axis (mm).
    pub offset: [f64; 3],
}

/// One object in `models_info.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    /// Largest distance between two vertices (mm).
    pub diameter: f64,
    /// Bounding box minimum, x (mm).
    #[serde(default)]
    pub min_x: f64,
    /// Bounding box minimum, y (mm).
    #[serde(default)]
    pub min_y: f64,
    /// Bounding box minimum, z (mm).
    #[serde(default)]
    pub min_z: f64,
    /// Bounding box extent, x (mm).
    #[serde(default)]
    pub size_x: f64,
    /// Bounding box extent, y (mm).
    #[serde(default)]
    pub size_y: f64,
    /// Bounding box extent, z (mm).
    #[serde(default)]
    pub size_z: f64,
    /// Discrete symmetries as flattened row-major 4×4 transforms (t in mm).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub symmetries_discrete: Vec<Vec<f64>>,
    /// Continuous symmetries.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub symmetries_continuous: Vec<ContinuousSymmetry>,
    /// ra6d's object name (`cat`, `glue`, …); absent in plain BOP datasets.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Other fields.
    #[serde(flatten)]
    pub extra: Extra,
}

impl ModelInfo {
    /// Whether the object has any symmetry (then ADD-S is its metric).
    pub fn is_symmetric(&self) -> bool {
        !self.symmetries_discrete.is_empty() || !self.symmetries_continuous.is_empty()
    }
}

/// Reads a JSON file into `T`, naming the file in errors.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = crate::io::read_bytes(path)?;
    serde_json::from_slice(&bytes).map_err(|source| Error::Json {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads a BOP map keyed by decimal ids (`{"0": …, "1": …}`).
pub fn read_id_map<T: DeserializeOwned>(path: &Path) -> Result<BTreeMap<u32, T>> {
    let raw: BTreeMap<String, T> = read_json(path)?;
    let mut out = BTreeMap::new();
    for (k, v) in raw {
        let id: u32 = k.trim().parse().map_err(|_| {
            Error::invalid(
                path,
                format!("key \"{k}\""),
                "expected a non-negative integer id",
            )
        })?;
        out.insert(id, v);
    }
    Ok(out)
}

/// Reads `scene_camera.json`, checking that every `cam_K` has 9 values.
pub fn read_scene_camera(path: &Path) -> Result<BTreeMap<u32, CameraEntry>> {
    let map: BTreeMap<u32, CameraEntry> = read_id_map(path)?;
    for (id, c) in &map {
        if c.cam_k.len() != 9 {
            return Err(Error::invalid(
                path,
                format!("\"{id}\".cam_K"),
                format!("expected 9 numbers (row-major 3x3), got {}", c.cam_k.len()),
            ));
        }
        if !(c.depth_scale.is_finite() && c.depth_scale > 0.0) {
            return Err(Error::invalid(
                path,
                format!("\"{id}\".depth_scale"),
                format!("expected a positive number, got {}", c.depth_scale),
            ));
        }
    }
    Ok(map)
}

/// Checks that every GT rotation of a `scene_gt.json` is one (the tolerance used for
/// estimates): [`RotationCheck::Strict`] refuses the first that is not, naming the file,
/// the image and the error; [`RotationCheck::Repair`] replaces it by the nearest rotation
/// and returns a warning for it.
///
/// [`RotationCheck::Strict`]: super::results::RotationCheck::Strict
/// [`RotationCheck::Repair`]: super::results::RotationCheck::Repair
pub fn check_gt_rotations(
    path: &Path,
    gt: &mut BTreeMap<u32, Vec<GtEntry>>,
    rotations: super::results::RotationCheck,
) -> Result<Vec<String>> {
    let mut warnings = Vec::new();
    for (im_id, list) in gt.iter_mut() {
        for (k, g) in list.iter_mut().enumerate() {
            let pose = g.pose();
            if pose.is_rotation() {
                continue;
            }
            let (err, det) = pose.orthonormality_error();
            let what =
                format!("cam_R_m2c is not a rotation (max |RᵀR − I| = {err:.2e}, det = {det:.4})");
            match rotations {
                super::results::RotationCheck::Strict => {
                    return Err(Error::invalid(
                        path,
                        format!("image {im_id}, instance {k}"),
                        format!(
                            "{what}; pass --fix-rotations to replace it by the nearest rotation"
                        ),
                    ))
                }
                super::results::RotationCheck::Repair => {
                    warnings.push(format!(
                        "{}: image {im_id}, instance {k}: {what}; replaced by the nearest rotation",
                        path.display()
                    ));
                    g.cam_r_m2c = pose.orthonormalized().r_row_major().to_vec();
                }
            }
        }
    }
    Ok(warnings)
}

/// Reads `scene_gt.json`, checking that every rotation has 9 and every translation 3
/// finite values.
pub fn read_scene_gt(path: &Path) -> Result<BTreeMap<u32, Vec<GtEntry>>> {
    let map: BTreeMap<u32, Vec<GtEntry>> = read_id_map(path)?;
    for (id, list) in &map {
        for (k, g) in list.iter().enumerate() {
            let check = |name: &str, v: &[f64], n: usize| {
                if v.len() != n || v.iter().any(|x| !x.is_finite()) {
                    Err(Error::invalid(
                        path,
                        format!("\"{id}\"[{k}].{name}"),
                        format!("expected {n} finite numbers, got {:?}", v),
                    ))
                } else {
                    Ok(())
                }
            };
            check("cam_R_m2c", &g.cam_r_m2c, 9)?;
            check("cam_t_m2c", &g.cam_t_m2c, 3)?;
        }
    }
    Ok(map)
}

/// Reads `scene_gt_info.json`.
pub fn read_scene_gt_info(path: &Path) -> Result<BTreeMap<u32, Vec<GtInfoEntry>>> {
    read_id_map(path)
}

/// Reads `models_info.json`, checking diameters and that names are unique.
pub fn read_models_info(path: &Path) -> Result<BTreeMap<u32, ModelInfo>> {
    let map: BTreeMap<u32, ModelInfo> = read_id_map(path)?;
    let mut names = BTreeMap::new();
    for (id, m) in &map {
        if !(m.diameter.is_finite() && m.diameter > 0.0) {
            return Err(Error::invalid(
                path,
                format!("\"{id}\".diameter"),
                format!("expected a positive diameter in mm, got {}", m.diameter),
            ));
        }
        for (k, s) in m.symmetries_discrete.iter().enumerate() {
            if s.len() != 16 {
                return Err(Error::invalid(
                    path,
                    format!("\"{id}\".symmetries_discrete[{k}]"),
                    format!("expected 16 numbers (row-major 4x4), got {}", s.len()),
                ));
            }
        }
        if let Some(n) = &m.name {
            if let Some(other) = names.insert(n.clone(), *id) {
                return Err(Error::invalid(
                    path,
                    format!("\"{id}\".name"),
                    format!("name \"{n}\" is also used by object {other}"),
                ));
            }
        }
    }
    Ok(map)
}

/// Writes a BOP id map the way bop_toolkit does: one entry per line, ids in numeric
/// order, compact values. Atomic.
pub fn write_id_map<T: Serialize>(path: &Path, map: &BTreeMap<u32, T>) -> Result<()> {
    let mut out = String::from("{\n");
    let n = map.len();
    for (i, (id, v)) in map.iter().enumerate() {
        let value = serde_json::to_string(v).map_err(|source| Error::Json {
            path: path.to_path_buf(),
            source,
        })?;
        out.push_str(&format!("  \"{id}\": {value}"));
        out.push_str(if i + 1 < n { ",\n" } else { "\n" });
    }
    out.push_str("}\n");
    crate::io::write_bytes_atomic(path, out.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_gt_round_trip_and_field_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("scene_gt.json");
        let mut map = BTreeMap::new();
        map.insert(3, vec![GtEntry::new(6, &Pose::identity())]);
        map.insert(10, vec![]);
        write_id_map(&p, &map).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.starts_with("{\n  \"3\": [{\"cam_R_m2c\""), "{text}");
        assert_eq!(read_scene_gt(&p).unwrap(), map);

        std::fs::write(
            &p,
            r#"{"0": [{"obj_id": 1, "cam_R_m2c": [1,0,0,0,1,0,0,0], "cam_t_m2c": [0,0,1]}]}"#,
        )
        .unwrap();
        let e = read_scene_gt(&p).unwrap_err().to_string();
        assert!(
            e.contains("scene_gt.json") && e.contains("\"0\"[0].cam_R_m2c"),
            "{e}"
        );

        std::fs::write(&p, "not json").unwrap();
        let e = read_scene_gt(&p).unwrap_err().to_string();
        assert!(e.contains("scene_gt.json") && e.contains("line 1"), "{e}");
    }

    #[test]
    fn models_info_keeps_unknown_fields() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("models_info.json");
        std::fs::write(
            &p,
            r#"{"11": {"diameter": 175.889, "min_x": -37.9, "min_y": -38.7, "min_z": -45.9, "size_x": 75.8, "size_y": 77.5, "size_z": 91.8, "symmetries_discrete": [[-1,0,0,0, 0,-1,0,0, 0,0,1,0, 0,0,0,1]], "name": "glue", "color": "blue"}}"#,
        )
        .unwrap();
        let m = read_models_info(&p).unwrap();
        assert!(m[&11].is_symmetric());
        assert_eq!(m[&11].name.as_deref(), Some("glue"));
        assert_eq!(m[&11].extra["color"], "blue");
    }
}
