//! `models/keypoints.json`: FFB6D's farthest-point keypoints and the bounding-box centre
//! of every object, the targets of the pose network's keypoint offsets. `ra6d synth`
//! writes it; `ra6d keypoints` makes it for a BOP dataset, which has none.

use super::Dataset;
use crate::error::{Error, Result};
use crate::geometry::Mesh;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Keypoints FFB6D uses per object (plus the centre).
pub const DEFAULT_COUNT: usize = 8;

/// One object's entry: farthest-point keypoints and the bbox centre (mm, model frame).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Keypoints {
    /// The keypoints.
    pub keypoints: Vec<[f64; 3]>,
    /// Centre of the 3-D bounding box.
    pub center: [f64; 3],
}

impl Keypoints {
    /// `n` farthest-point keypoints of `mesh` ([`Mesh::farthest_point_keypoints`]) and
    /// its bounding-box centre.
    pub fn of_mesh(mesh: &Mesh, n: usize) -> Self {
        let center = mesh.aabb().map_or([0.0; 3], |b| {
            let c = b.center();
            [c.x, c.y, c.z]
        });
        Keypoints {
            keypoints: mesh
                .farthest_point_keypoints(n)
                .iter()
                .map(|p| [p.x, p.y, p.z])
                .collect(),
            center,
        }
    }
}

/// Reads `models/keypoints.json`; a missing file is an error that says how to make it.
pub fn read(ds: &Dataset) -> Result<BTreeMap<u32, Keypoints>> {
    let path = ds.keypoints_path();
    if !path.exists() {
        return Err(Error::invalid(
            &path,
            "file",
            format!(
                "missing: the pose network needs each object's keypoints; make them with `ra6d keypoints --dataset {}` (FFB6D's 8 farthest-point keypoints)",
                ds.root.display()
            ),
        ));
    }
    super::bop::read_id_map(&path)
}

/// Writes `models/keypoints.json` for every object of `models_info.json` (`n` keypoints
/// each, from its mesh). An existing file is kept unless `force`; a mesh with fewer than
/// `n` vertices is an error naming it. Returns the path.
pub fn write_keypoints(ds: &Dataset, n: usize, force: bool) -> Result<PathBuf> {
    let path = ds.keypoints_path();
    if path.exists() && !force {
        return Err(Error::invalid(
            &path,
            "file",
            "exists; pass --force to replace it",
        ));
    }
    if n == 0 {
        return Err(Error::Usage(
            "keypoints: expected at least 1 per object".into(),
        ));
    }
    let mut all = BTreeMap::new();
    for &id in ds.models.keys() {
        let mp = ds.mesh_path(id);
        let mesh = crate::io::mesh::load_mesh(&mp)?;
        if mesh.vertices.len() < n {
            return Err(Error::invalid(
                &mp,
                "vertices",
                format!(
                    "{} vertices, fewer than the {n} keypoints asked for",
                    mesh.vertices.len()
                ),
            ));
        }
        all.insert(id, Keypoints::of_mesh(&mesh, n));
    }
    super::bop::write_id_map(&path, &all)?;
    Ok(path)
}
