//! Meshes from PLY (any BOP `models/*.ply`: ASCII or binary, with or without colours
//! and normals) and OBJ (through `tobj`), and meshes written as binary PLY.

use super::ply::{self, Element, Ply, PlyFormat, Property, PropertyData, PropertyKind, ScalarType};
use crate::error::{Error, Result};
use crate::geometry::Mesh;
use nalgebra::{Point3, Vector3};
use std::path::Path;

/// Loads a mesh from `.ply` or `.obj` (chosen by extension, case-insensitive).
pub fn load_mesh(path: &Path) -> Result<Mesh> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("ply") => mesh_from_ply(&ply::read_ply(path)?, path),
        Some("obj") => load_obj(path),
        _ => Err(Error::invalid(
            path,
            "extension",
            "expected a mesh file ending in .ply or .obj",
        )),
    }
}

fn color_channel<'a>(v: &'a Element, names: &[&str]) -> Option<&'a [f64]> {
    names.iter().find_map(|n| v.scalar(n))
}

/// Turns a parsed PLY into a mesh: `vertex` with `x y z` (required), optional `nx ny
/// nz`, optional `red green blue` (or `diffuse_*`), and optional `face` with
/// `vertex_indices` (or `vertex_index`), fan-triangulated.
pub fn mesh_from_ply(ply: &Ply, path: &Path) -> Result<Mesh> {
    let v = ply
        .element("vertex")
        .ok_or_else(|| Error::invalid(path, "element vertex", "the PLY has no vertex element"))?;
    let coord = |name: &str| {
        v.scalar(name).ok_or_else(|| {
            Error::invalid(path, format!("element vertex, property {name}"), "missing")
        })
    };
    let (x, y, z) = (coord("x")?, coord("y")?, coord("z")?);
    let vertices: Vec<Point3<f64>> = (0..v.count)
        .map(|i| Point3::new(x[i], y[i], z[i]))
        .collect();
    if let Some(i) = vertices
        .iter()
        .position(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(Error::invalid(
            path,
            format!("element vertex, row {i}"),
            "coordinate is not a finite number",
        ));
    }
    let normals = match (v.scalar("nx"), v.scalar("ny"), v.scalar("nz")) {
        (Some(a), Some(b), Some(c)) => Some(
            (0..v.count)
                .map(|i| Vector3::new(a[i] as f32, b[i] as f32, c[i] as f32))
                .collect(),
        ),
        _ => None,
    };
    let colors = match (
        color_channel(v, &["red", "diffuse_red", "r"]),
        color_channel(v, &["green", "diffuse_green", "g"]),
        color_channel(v, &["blue", "diffuse_blue", "b"]),
    ) {
        (Some(r), Some(g), Some(b)) => {
            let float = v.properties.iter().any(|p| {
                matches!(p.name.as_str(), "red" | "diffuse_red" | "r")
                    && matches!(
                        p.kind,
                        PropertyKind::Scalar(ScalarType::F32 | ScalarType::F64)
                    )
            });
            let to_u8 = |c: f64| {
                let c = if float { c * 255.0 } else { c };
                c.round().clamp(0.0, 255.0) as u8
            };
            Some(
                (0..v.count)
                    .map(|i| [to_u8(r[i]), to_u8(g[i]), to_u8(b[i])])
                    .collect(),
            )
        }
        _ => None,
    };
    let mut faces = Vec::new();
    if let Some(f) = ply.element("face") {
        let lists = f
            .list("vertex_indices")
            .or_else(|| f.list("vertex_index"))
            .ok_or_else(|| {
                Error::invalid(
                    path,
                    "element face",
                    "no vertex_indices (or vertex_index) list",
                )
            })?;
        faces.reserve(lists.len());
        for (row, poly) in lists.iter().enumerate() {
            let mut idx = Vec::with_capacity(poly.len());
            for &i in poly {
                if !(i >= 0.0 && (i as usize) < vertices.len() && i.fract() == 0.0) {
                    return Err(Error::invalid(
                        path,
                        format!("element face, row {row}, property vertex_indices"),
                        format!(
                            "vertex index {i} out of range (the mesh has {} vertices)",
                            vertices.len()
                        ),
                    ));
                }
                idx.push(i as u32);
            }
            for k in 1..idx.len().saturating_sub(1) {
                faces.push([idx[0], idx[k], idx[k + 1]]);
            }
        }
    }
    Ok(Mesh {
        vertices,
        faces,
        colors,
        normals,
    })
}

fn load_obj(path: &Path) -> Result<Mesh> {
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let (models, _materials) =
        tobj::load_obj(path, &opts).map_err(|e| Error::malformed(path, "OBJ", e))?;
    let mut mesh = Mesh::default();
    let mut colors = Vec::new();
    let mut have_colors = !models.is_empty();
    for m in &models {
        let base = mesh.vertices.len() as u32;
        let p = &m.mesh.positions;
        mesh.vertices
            .extend(p.chunks_exact(3).map(|c| Point3::new(c[0], c[1], c[2])));
        mesh.faces.extend(
            m.mesh
                .indices
                .chunks_exact(3)
                .map(|f| [f[0] + base, f[1] + base, f[2] + base]),
        );
        if m.mesh.vertex_color.len() == p.len() {
            colors.extend(
                m.mesh
                    .vertex_color
                    .chunks_exact(3)
                    .map(|c| [0, 1, 2].map(|k| (c[k] * 255.0).round().clamp(0.0, 255.0) as u8)),
            );
        } else {
            have_colors = false;
        }
    }
    if mesh.vertices.is_empty() {
        return Err(Error::invalid(path, "vertices", "the OBJ has no vertices"));
    }
    if have_colors {
        mesh.colors = Some(colors);
    }
    Ok(mesh)
}

/// A mesh as a PLY: `float x y z`, `float nx ny nz` and `uchar red green blue` when
/// present, and `face` with `list uchar int vertex_indices`.
pub fn mesh_to_ply(mesh: &Mesh, format: PlyFormat, comments: Vec<String>) -> Ply {
    let n = mesh.vertices.len();
    let mut props = Vec::new();
    let mut data = Vec::new();
    let f32p = |name: &str| Property {
        name: name.into(),
        kind: PropertyKind::Scalar(ScalarType::F32),
    };
    for (k, name) in ["x", "y", "z"].iter().enumerate() {
        props.push(f32p(name));
        data.push(PropertyData::Scalar(
            mesh.vertices.iter().map(|p| p[k]).collect(),
        ));
    }
    if let Some(nrm) = &mesh.normals {
        for (k, name) in ["nx", "ny", "nz"].iter().enumerate() {
            props.push(f32p(name));
            data.push(PropertyData::Scalar(
                nrm.iter().map(|v| f64::from(v[k])).collect(),
            ));
        }
    }
    if let Some(col) = &mesh.colors {
        for (k, name) in ["red", "green", "blue"].iter().enumerate() {
            props.push(Property {
                name: (*name).into(),
                kind: PropertyKind::Scalar(ScalarType::U8),
            });
            data.push(PropertyData::Scalar(
                col.iter().map(|c| f64::from(c[k])).collect(),
            ));
        }
    }
    let mut elements = vec![Element {
        name: "vertex".into(),
        count: n,
        properties: props,
        data,
    }];
    elements.push(Element {
        name: "face".into(),
        count: mesh.faces.len(),
        properties: vec![Property {
            name: "vertex_indices".into(),
            kind: PropertyKind::List {
                count: ScalarType::U8,
                item: ScalarType::I32,
            },
        }],
        data: vec![PropertyData::List(
            mesh.faces
                .iter()
                .map(|f| f.iter().map(|&i| f64::from(i)).collect())
                .collect(),
        )],
    });
    Ply {
        format,
        comments,
        obj_info: Vec::new(),
        elements,
    }
}

/// Writes a mesh as a binary little-endian PLY, atomically.
pub fn write_mesh_ply(path: &Path, mesh: &Mesh, comments: Vec<String>) -> Result<()> {
    let ply = mesh_to_ply(mesh, PlyFormat::BinaryLittleEndian, comments);
    super::write_atomic(path, |w| {
        ply::write_ply(&ply, w).map_err(|e| Error::io(path, e))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> Mesh {
        Mesh {
            vertices: vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(10.0, 0.0, 0.0),
                Point3::new(0.0, 20.0, 0.0),
                Point3::new(0.0, 0.0, 30.5),
            ],
            faces: vec![[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]],
            colors: Some(vec![[255, 0, 0], [0, 255, 0], [0, 0, 255], [9, 9, 9]]),
            normals: None,
        }
    }

    #[test]
    fn ply_round_trip_all_formats() {
        let dir = tempfile::tempdir().unwrap();
        for fmt in [
            PlyFormat::Ascii,
            PlyFormat::BinaryLittleEndian,
            PlyFormat::BinaryBigEndian,
        ] {
            let p = dir.path().join("m.ply");
            let ply = mesh_to_ply(&tetra(), fmt, vec!["test".into()]);
            crate::io::write_atomic(&p, |w| {
                ply::write_ply(&ply, w).map_err(|e| Error::io(&p, e))
            })
            .unwrap();
            assert_eq!(load_mesh(&p).unwrap(), tetra(), "{fmt:?}");
        }
    }

    #[test]
    fn obj_loads_with_quads_triangulated() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("q.obj");
        std::fs::write(&p, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n").unwrap();
        let m = load_mesh(&p).unwrap();
        assert_eq!(m.vertices.len(), 4);
        assert_eq!(m.faces.len(), 2);
    }

    #[test]
    fn face_index_out_of_range_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.ply");
        std::fs::write(
            &p,
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n",
        )
        .unwrap();
        let err = load_mesh(&p).unwrap_err().to_string();
        assert!(
            err.contains("bad.ply") && err.contains("out of range"),
            "{err}"
        );
    }
}
