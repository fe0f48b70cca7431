//! `ra6d inspect FILE…`: what a dataset file holds (size, pixel type, value ranges, PLY
//! elements), checked against what its kind must be.

use super::{Status, Ui};
use ra6d::io::{exr, mesh, ply, png};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// Describe dataset files: RGB/depth/mask PNGs, attention EXRs, PLY clouds and meshes,
/// OBJ meshes. One JSON object per file on stdout (`--format json`) or one line each.
///
/// The kind is guessed from the extension and pixel type unless --as names it; a file
/// that cannot be read as that kind (truncated PNG, 8-bit depth, EXR with two channels,
/// PLY whose element counts disagree with its data) is an error naming the file (exit 2).
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// Files to describe.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// What the files must be (default: guess from extension and content).
    #[arg(long = "as", value_enum, default_value_t = Kind::Auto)]
    kind: Kind,
    /// Millimetres per depth unit, for depth statistics.
    #[arg(long, default_value_t = 1.0, value_parser = super::range::positive)]
    depth_scale: f64,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Kind {
    Auto,
    Rgb,
    Depth,
    Mask,
    Map,
    Ply,
    Mesh,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Format {
    /// One line per file (`text` is accepted too).
    #[value(alias = "text")]
    Table,
    Json,
}

fn guess(path: &Path) -> anyhow::Result<Kind> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    Ok(match ext.as_str() {
        "exr" => Kind::Map,
        "ply" => Kind::Ply,
        "obj" => Kind::Mesh,
        "png" | "jpg" | "jpeg" => match png::read_any(path)?.1 {
            png::PixelKind::Gray16 => Kind::Depth,
            png::PixelKind::Gray8 => Kind::Mask,
            _ => Kind::Rgb,
        },
        _ => anyhow::bail!(
            "{}: extension: cannot tell the kind of file; pass --as rgb|depth|mask|map|ply|mesh",
            path.display()
        ),
    })
}

fn stats(values: impl Iterator<Item = f64>) -> Value {
    let (mut n, mut min, mut max, mut sum) = (0usize, f64::INFINITY, f64::NEG_INFINITY, 0.0);
    for v in values {
        n += 1;
        min = min.min(v);
        max = max.max(v);
        sum += v;
    }
    if n == 0 {
        return json!({"n": 0});
    }
    json!({"n": n, "min": min, "max": max, "mean": sum / n as f64})
}

fn describe(path: &Path, kind: Kind, depth_scale: f64) -> anyhow::Result<Value> {
    let kind = if kind == Kind::Auto {
        guess(path)?
    } else {
        kind
    };
    let file = path.display().to_string();
    Ok(match kind {
        Kind::Rgb => {
            let img = png::read_rgb(path)?;
            json!({"file": file, "kind": "rgb", "size": img.size().to_string(),
                   "luma": stats(img.data().chunks_exact(3).map(|p| 0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2])))})
        }
        Kind::Depth => {
            let d = png::read_depth(path, depth_scale)?;
            let valid = d.raw.data().iter().filter(|v| **v > 0).count();
            json!({"file": file, "kind": "depth", "size": d.size().to_string(),
                   "valid_fraction": valid as f64 / d.size().area().max(1) as f64,
                   "depth_mm": stats(d.raw.data().iter().filter(|v| **v > 0).map(|v| f64::from(*v) * depth_scale))})
        }
        Kind::Mask => {
            let m = png::read_mask(path)?;
            let inside = m.data().iter().filter(|v| **v > 0).count();
            json!({"file": file, "kind": "mask", "size": m.size().to_string(), "pixels_inside": inside})
        }
        Kind::Map => {
            let m = exr::read_float_map(path)?;
            json!({"file": file, "kind": "map", "size": m.size().to_string(),
                   "values": stats(m.data().iter().map(|v| f64::from(*v)))})
        }
        Kind::Ply => {
            let p = ply::read_ply(path)?;
            let elements: Vec<Value> = p
                .elements
                .iter()
                .map(|e| {
                    json!({"name": e.name, "count": e.count,
                           "properties": e.properties.iter().map(|p| p.name.clone()).collect::<Vec<_>>()})
                })
                .collect();
            json!({"file": file, "kind": "ply", "format": p.format.header_name(),
                   "comments": p.comments, "elements": elements})
        }
        Kind::Mesh => {
            let m = mesh::load_mesh(path)?;
            let bb = m.aabb();
            json!({"file": file, "kind": "mesh", "vertices": m.vertices.len(), "faces": m.faces.len(),
                   "colors": m.colors.is_some(), "normals": m.normals.is_some(),
                   "diameter": m.diameter(),
                   "size": bb.map(|b| vec![b.size().x, b.size().y, b.size().z])})
        }
        Kind::Auto => unreachable!("resolved above"),
    })
}

/// `v` with every non-integer number rounded to 4 decimals (for people; JSON keeps the
/// full values).
fn rounded(v: &Value) -> Value {
    match v {
        Value::Number(n) if n.is_f64() => {
            let x = n.as_f64().unwrap_or(0.0);
            json!((x * 1e4).round() / 1e4)
        }
        Value::Array(a) => Value::Array(a.iter().map(rounded).collect()),
        Value::Object(m) => Value::Object(m.iter().map(|(k, x)| (k.clone(), rounded(x))).collect()),
        other => other.clone(),
    }
}

fn line(v: &Value) -> String {
    let v = &rounded(v);
    let mut parts = Vec::new();
    if let Value::Object(m) = v {
        for (k, val) in m {
            if k == "file" {
                continue;
            }
            parts.push(format!("{k}={}", val));
        }
    }
    format!(
        "{}: {}\n",
        v["file"].as_str().unwrap_or(""),
        parts.join(" ")
    )
}

pub fn run(args: Args, _ui: Ui) -> anyhow::Result<Status> {
    // Describe everything first: a bad file stops the run before any output.
    let described: Vec<Value> = args
        .files
        .iter()
        .map(|f| describe(f, args.kind, args.depth_scale))
        .collect::<anyhow::Result<_>>()?;
    let text: String = match args.format {
        Format::Json => described
            .iter()
            .map(|v| {
                let mut v = v.clone();
                v["schema_version"] = json!(1);
                format!("{v}\n")
            })
            .collect(),
        Format::Table => described.iter().map(line).collect(),
    };
    super::print_stdout(&text)?;
    Ok(Status::Ok)
}
