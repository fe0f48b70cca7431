//! ra6d's side of the reference comparisons in `benches/reference/` (docs/benchmarks.md,
//! "Side by side with the references"): library kernels that no command times alone.
//!
//! ```text
//! bench_kernels normals DEPTH_PNG DEPTH_SCALE FX FY CX CY OUT.f32 REPEATS
//!     agp::normals on every pixel (the AGP's normal estimate); prints the times (ms) as
//!     JSON and writes the normals (f32 LE, h·w·3, zero where none) to OUT.f32
//! bench_kernels spearman DIR REPEATS
//!     pack + stats::rank::spearman_samples on DIR/att.f32 and DIR/err.u16 (written by
//!     benches/reference/spearman_vs_scipy.py); prints the times (ms) and ρ as JSON
//! bench_kernels refine-scenes DATASET SPLIT CONDITION ESTIMATES.csv OUT_DIR
//!     for every estimate, the scene points `ra6d refine` fits it against
//!     (OUT_DIR/scenes.bin: per estimate a u32 LE count then count·3 f64 LE, mm), and per
//!     object the surface samples it fits (OUT_DIR/samples_OBJ.bin: n·6 f64 LE, point
//!     and normal)
//! bench_kernels decode DATASET SPLIT REPEATS
//!     decode what `ra6d agp` reads per frame (aerosol depth, restored RGB, attention EXR,
//!     clean depth, clean RGB), frames in parallel as agp runs them; prints the times (ms)
//! ```
//!
//! Build: `cargo build --release --example bench_kernels`.

use ra6d::camera::Intrinsics;
use ra6d::dataset::results::{read_estimates, RotationCheck};
use ra6d::dataset::{Condition, Dataset};
use ra6d::refine::{scene_points, RefineConfig, RefineFrame, RefineModel};
use ra6d::stats::rank::{pack, spearman_samples, Sample};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn num<T: std::str::FromStr>(s: &str, what: &str) -> Res<T> {
    s.parse::<T>()
        .map_err(|_| format!("{what}: expected a number, got {s:?}").into())
}

fn ms_json(ms: &[f64]) -> String {
    let v: Vec<String> = ms.iter().map(|m| format!("{m:.3}")).collect();
    format!("[{}]", v.join(", "))
}

fn normals(a: &[String]) -> Res<()> {
    let [path, scale, fx, fy, cx, cy, out, repeats] = a else {
        return Err("normals DEPTH_PNG DEPTH_SCALE FX FY CX CY OUT.f32 REPEATS".into());
    };
    let depth = ra6d::io::png::read_depth(Path::new(path), num(scale, "DEPTH_SCALE")?)?;
    let k = Intrinsics::new(
        num(fx, "FX")?,
        num(fy, "FY")?,
        num(cx, "CX")?,
        num(cy, "CY")?,
    );
    let mut ms = Vec::new();
    let mut n = Vec::new();
    for _ in 0..num::<usize>(repeats, "REPEATS")?.max(1) {
        let t0 = Instant::now();
        n = ra6d::agp::normals(&depth, &k);
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    let bytes: Vec<u8> = n.iter().flatten().flat_map(|c| c.to_le_bytes()).collect();
    std::fs::write(out, bytes)?;
    let size = depth.size();
    let with = n.iter().filter(|v| **v != [0.0; 3]).count();
    println!(
        "{{\"ms\": {}, \"width\": {}, \"height\": {}, \"with_normal\": {with}}}",
        ms_json(&ms),
        size.width,
        size.height
    );
    Ok(())
}

fn spearman(a: &[String]) -> Res<()> {
    let [dir, repeats] = a else {
        return Err("spearman DIR REPEATS".into());
    };
    let dir = PathBuf::from(dir);
    let att: Vec<f32> = std::fs::read(dir.join("att.f32"))?
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    let err: Vec<u16> = std::fs::read(dir.join("err.u16"))?
        .chunks_exact(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]))
        .collect();
    if att.len() != err.len() {
        return Err(format!("{} attention values, {} errors", att.len(), err.len()).into());
    }
    let (mut ms, mut rho) = (Vec::new(), None);
    for _ in 0..num::<usize>(repeats, "REPEATS")?.max(1) {
        let t0 = Instant::now();
        let samples: Vec<u64> = att
            .iter()
            .zip(&err)
            .map(|(a, e)| {
                pack(&Sample {
                    attention: *a,
                    error: *e,
                    frame: 0,
                })
            })
            .collect();
        rho = spearman_samples(samples, 1).0;
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    let rho = rho.map_or("null".to_string(), |r| format!("{r:.17}"));
    println!(
        "{{\"ms\": {}, \"pixels\": {}, \"spearman\": {rho}}}",
        ms_json(&ms),
        att.len()
    );
    Ok(())
}

fn refine_scenes(a: &[String]) -> Res<()> {
    let [dataset, split, cond, csv, out] = a else {
        return Err("refine-scenes DATASET SPLIT CONDITION ESTIMATES.csv OUT_DIR".into());
    };
    let cond = match cond.as_str() {
        "clean" => Condition::Clean,
        "aerosol" => Condition::Aerosol,
        other => return Err(format!("CONDITION: clean or aerosol, got {other:?}").into()),
    };
    let ds = Dataset::open(Path::new(dataset))?;
    let estimates = read_estimates(Path::new(csv), RotationCheck::Strict)?.estimates;
    let info = ra6d::dataset::bop::read_models_info(&ds.models_info_path())?;
    let cfg = RefineConfig::default();
    let out = PathBuf::from(out);
    std::fs::create_dir_all(&out)?;
    // the models exactly as refine_estimates makes them
    let mut models: BTreeMap<u32, RefineModel> = BTreeMap::new();
    for e in &estimates {
        if models.contains_key(&e.obj_id) {
            continue;
        }
        let mi = info
            .get(&e.obj_id)
            .ok_or_else(|| format!("object {} not in models_info.json", e.obj_id))?;
        let mesh = ra6d::io::mesh::load_mesh(&ds.mesh_path(e.obj_id))?;
        let m = RefineModel::new(&mesh, mi.diameter, cfg.samples, u64::from(e.obj_id))
            .map_err(|e| e.message.clone())?;
        let (p, n) = m.samples();
        let mut f = std::io::BufWriter::new(std::fs::File::create(
            out.join(format!("samples_{}.bin", e.obj_id)),
        )?);
        for (p, n) in p.iter().zip(n) {
            for c in [p.x, p.y, p.z, n.x, n.y, n.z] {
                f.write_all(&c.to_le_bytes())?;
            }
        }
        f.flush()?;
        models.insert(e.obj_id, m);
    }
    let frames: BTreeMap<(u32, u32), ra6d::dataset::FrameRef> = ds
        .frames(split, &[])?
        .into_iter()
        .map(|f| ((f.scene.id, f.im_id), f))
        .collect();
    let mut f = std::io::BufWriter::new(std::fs::File::create(out.join("scenes.bin"))?);
    let mut cache: Option<((u32, u32), ra6d::image::DepthMap, Intrinsics)> = None;
    for e in &estimates {
        let key = (e.scene_id, e.im_id);
        let fr = frames
            .get(&key)
            .ok_or_else(|| format!("no frame {key:?} in split {split}"))?;
        if cache.as_ref().is_none_or(|c| c.0 != key) {
            let depth = ra6d::io::png::read_depth(
                &fr.scene.depth_path(cond, fr.im_id),
                fr.camera.depth_scale,
            )?;
            let k = fr.camera.intrinsics_of(&fr.scene.camera_path(), fr.im_id)?;
            cache = Some((key, depth, k));
        }
        let (_, depth, k) = cache.as_ref().expect("just filled");
        let frame = RefineFrame {
            depth,
            k,
            reliability: None,
        };
        let pts = scene_points(&models[&e.obj_id], &e.pose, &frame).unwrap_or_default();
        f.write_all(&(pts.len() as u32).to_le_bytes())?;
        for p in pts {
            for c in p {
                f.write_all(&c.to_le_bytes())?;
            }
        }
    }
    f.flush()?;
    println!(
        "{{\"estimates\": {}, \"objects\": {}}}",
        estimates.len(),
        models.len()
    );
    Ok(())
}

fn decode(a: &[String]) -> Res<()> {
    use rayon::prelude::*;
    let [dataset, split, repeats] = a else {
        return Err("decode DATASET SPLIT REPEATS".into());
    };
    let ds = Dataset::open(Path::new(dataset))?;
    let frames = ds.frames(split, &[])?;
    let mut ms = Vec::new();
    for _ in 0..num::<usize>(repeats, "REPEATS")?.max(1) {
        let t0 = Instant::now();
        let pixels: Vec<usize> = frames
            .par_iter()
            .map(|f| -> ra6d::Result<usize> {
                let (s, im, scale) = (&f.scene, f.im_id, f.camera.depth_scale);
                let d = ra6d::io::png::read_depth(&s.depth_path(Condition::Aerosol, im), scale)?;
                let r = ra6d::io::png::read_rgb(&s.restored_path(im))?;
                let a = ra6d::io::exr::read_float_map(&s.attention_path(im))?;
                let cd = ra6d::io::png::read_depth(&s.depth_path(Condition::Clean, im), scale)?;
                let cr = ra6d::io::png::read_rgb(&s.rgb_path(Condition::Clean, im))?;
                Ok(d.size().area()
                    + r.size().area()
                    + a.size().area()
                    + cd.size().area()
                    + cr.size().area())
            })
            .collect::<ra6d::Result<_>>()?;
        std::hint::black_box(pixels);
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    println!("{{\"ms\": {}, \"frames\": {}}}", ms_json(&ms), frames.len());
    Ok(())
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let r = match args.first().map(String::as_str) {
        Some("normals") => normals(&args[1..]),
        Some("spearman") => spearman(&args[1..]),
        Some("refine-scenes") => refine_scenes(&args[1..]),
        Some("decode") => decode(&args[1..]),
        _ => Err(
            "usage: bench_kernels normals|spearman|refine-scenes|decode … (see the source)".into(),
        ),
    };
    if let Err(e) = r {
        eprintln!("bench_kernels: {e}");
        std::process::exit(2);
    }
}
