//! `ra6d quality`: PSNR and SSIM of restored (or raw aerosol) images against the clean ones.

use super::{Status, Ui};
use ra6d::dataset::{Condition, Dataset};
use ra6d::io::png;
use ra6d::metrics::image::{psnr, ssim};
use ra6d::report::{Align, Cell, Table, TableFormat};
use rayon::prelude::*;
use std::path::PathBuf;

/// PSNR (dB, RGB) and SSIM (luminance, 11×11 Gaussian σ 1.5) of `aerosol/restored/` — or
/// of the raw aerosol RGB with --images aerosol (the no-dehaze baseline) — against the
/// clean RGB, per object and over all frames of a split.
///
/// With --depth, the depth instead: `completed` (`aerosol/completed/` from `ra6d
/// complete-depth`) or the raw `aerosol` depth against the clean depth, over the clean
/// depth's valid pixels: coverage (share with a value), MAE and RMSE in mm over the
/// covered pixels, and the share within 10 mm (a hole counts as outside).
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// The dataset folder.
    #[arg(long, default_value = ".")]
    dataset: PathBuf,
    /// The split.
    #[arg(long, default_value = "test")]
    split: String,
    /// Which images to score.
    #[arg(long, value_enum, default_value_t = Images::Restored)]
    images: Images,
    /// Score depth maps instead of images.
    #[arg(long, value_enum)]
    depth: Option<DepthArg>,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

#[derive(Debug, Clone, Copy, PartialEq, clap::ValueEnum)]
enum DepthArg {
    Completed,
    Aerosol,
}

#[derive(Debug, Clone, Copy, PartialEq, clap::ValueEnum)]
enum Images {
    Restored,
    Aerosol,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Format {
    Table,
    Json,
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let ds = Dataset::open(&args.dataset)?;
    ds.require_pairs(
        &args.split,
        "quality compares each restored or aerosol frame with its clean twin",
    )?;
    if let Some(which) = args.depth {
        return run_depth(&ds, &args, which, ui);
    }
    let jobs: Vec<_> = ds
        .frames(&args.split, &[])?
        .into_iter()
        .filter_map(|f| f.objects.first().map(|&o| (f.scene, f.im_id, o)))
        .collect();
    // whose restored images these are
    let restored_by = if args.images == Images::Restored {
        let scenes = ra6d::dataset::provenance::distinct(jobs.iter().map(|j| &j.0));
        let (line, json) = ra6d::dataset::provenance::summary(
            &scenes,
            ra6d::dataset::provenance::Derived::Restored,
        )?;
        ui.info(line);
        json
    } else {
        serde_json::Value::Null
    };
    let bar = ui.progress();
    ra6d::progress::Progress::start(&bar, jobs.len() as u64, "frames");
    let scores: Vec<anyhow::Result<(u32, f64, f64)>> = jobs
        .par_iter()
        .map(|(scene, im, obj)| {
            let clean = png::read_rgb(&scene.rgb_path(Condition::Clean, *im))?;
            let path = match args.images {
                Images::Restored => scene.restored_path(*im),
                Images::Aerosol => scene.rgb_path(Condition::Aerosol, *im),
            };
            if !path.exists() {
                anyhow::bail!(
                    "{}: missing (run `ra6d dehaze` first, or pass --images aerosol)",
                    path.display()
                );
            }
            let img = png::read_rgb(&path)?;
            if img.size() != clean.size() {
                anyhow::bail!(
                    "{}: size {} differs from the clean image ({})",
                    path.display(),
                    img.size(),
                    clean.size()
                );
            }
            ra6d::progress::Progress::inc(&bar, 1);
            Ok((*obj, psnr(&img, &clean), ssim(&img, &clean)))
        })
        .collect();
    ra6d::progress::Progress::finish(&bar);
    let scores: Vec<(u32, f64, f64)> = scores.into_iter().collect::<anyhow::Result<_>>()?;
    let mut groups: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for id in ds.models.keys() {
        let v: Vec<(f64, f64)> = scores
            .iter()
            .filter(|s| s.0 == *id)
            .map(|s| (s.1, s.2))
            .collect();
        if !v.is_empty() {
            groups.push((ds.object_name(*id), v));
        }
    }
    groups.push(("all".into(), scores.iter().map(|s| (s.1, s.2)).collect()));
    let mean = |v: &[(f64, f64)], k: usize| {
        v.iter()
            .map(|p| if k == 0 { p.0 } else { p.1 })
            .sum::<f64>()
            / v.len() as f64
    };
    let text = match args.format {
        Format::Json => {
            let rows: Vec<serde_json::Value> = groups
                .iter()
                .map(|(n, v)| serde_json::json!({"object": n, "frames": v.len(), "psnr_db": mean(v, 0), "ssim": mean(v, 1)}))
                .collect();
            serde_json::to_string_pretty(
                &serde_json::json!({"schema_version": 1, "images": format!("{:?}", args.images).to_lowercase(), "restored_by": restored_by, "rows": rows}),
            )? + "\n"
        }
        Format::Table => Table {
            header: vec![
                "object".into(),
                "frames".into(),
                "psnr_db".into(),
                "ssim".into(),
            ],
            align: vec![Align::Left, Align::Right, Align::Right, Align::Right],
            rows: groups
                .iter()
                .map(|(n, v)| {
                    vec![
                        Cell::from(n.as_str()),
                        Cell::from(v.len().to_string()),
                        Cell::from(format!("{:.2}", mean(v, 0))),
                        Cell::from(format!("{:.4}", mean(v, 1))),
                    ]
                })
                .collect(),
        }
        .render(TableFormat::Text),
    };
    super::print_stdout(&text)?;
    Ok(Status::Ok)
}

/// `quality --depth`: completed or raw aerosol depth against the clean depth.
fn run_depth(ds: &Dataset, args: &Args, which: DepthArg, ui: Ui) -> anyhow::Result<Status> {
    use ra6d::completion::DepthError;
    use ra6d::dataset::provenance::{distinct, summary, Derived};
    let jobs: Vec<_> = ds
        .frames(&args.split, &[])?
        .into_iter()
        .filter_map(|f| f.objects.first().copied().map(|o| (f, o)))
        .collect();
    let made_by = if which == DepthArg::Completed {
        let (line, json) = summary(
            &distinct(jobs.iter().map(|j| &j.0.scene)),
            Derived::Completed,
        )?;
        ui.info(line);
        json
    } else {
        serde_json::Value::Null
    };
    let bar = ui.progress();
    ra6d::progress::Progress::start(&bar, jobs.len() as u64, "frames");
    let scores: Vec<anyhow::Result<(u32, DepthError)>> = jobs
        .par_iter()
        .map(|(f, obj)| {
            let scale = f.camera.depth_scale;
            let clean = png::read_depth(&f.scene.depth_path(Condition::Clean, f.im_id), scale)?;
            let path = match which {
                DepthArg::Completed => f.scene.completed_path(f.im_id),
                DepthArg::Aerosol => f.scene.depth_path(Condition::Aerosol, f.im_id),
            };
            if !path.exists() {
                anyhow::bail!(
                    "{}: missing (run `ra6d complete-depth` first, or pass --depth aerosol)",
                    path.display()
                );
            }
            let got = png::read_depth(&path, scale)?;
            if got.size() != clean.size() {
                anyhow::bail!(
                    "{}: size {} differs from the clean depth ({})",
                    path.display(),
                    got.size(),
                    clean.size()
                );
            }
            ra6d::progress::Progress::inc(&bar, 1);
            Ok((*obj, DepthError::of(&got, &clean)))
        })
        .collect();
    ra6d::progress::Progress::finish(&bar);
    let scores: Vec<(u32, DepthError)> = scores.into_iter().collect::<anyhow::Result<_>>()?;
    let mut groups: Vec<(String, usize, DepthError)> = Vec::new();
    let sum = |keep: &dyn Fn(u32) -> bool| {
        let mut e = DepthError::default();
        let mut n = 0;
        for (o, s) in &scores {
            if keep(*o) {
                e.add(s);
                n += 1;
            }
        }
        (n, e)
    };
    for id in ds.models.keys() {
        let (n, e) = sum(&|o| o == *id);
        if n > 0 {
            groups.push((ds.object_name(*id), n, e));
        }
    }
    let (n, e) = sum(&|_| true);
    groups.push(("all".into(), n, e));
    let depth_name = format!("{which:?}").to_lowercase();
    let text = match args.format {
        Format::Json => {
            let rows: Vec<serde_json::Value> = groups
                .iter()
                .map(|(name, n, e)| {
                    serde_json::json!({"object": name, "frames": n, "pixels": e.pixels,
                        "coverage": e.coverage(), "mae_mm": e.mae(), "rmse_mm": e.rmse(),
                        "within_10mm": e.within_10mm_share()})
                })
                .collect();
            serde_json::to_string_pretty(&serde_json::json!({"schema_version": 1,
                "depth": depth_name, "completed_by": made_by, "rows": rows}))?
                + "\n"
        }
        Format::Table => Table {
            header: [
                "object",
                "frames",
                "coverage",
                "mae_mm",
                "rmse_mm",
                "within_10mm",
            ]
            .map(String::from)
            .to_vec(),
            align: vec![
                Align::Left,
                Align::Right,
                Align::Right,
                Align::Right,
                Align::Right,
                Align::Right,
            ],
            rows: groups
                .iter()
                .map(|(name, n, e)| {
                    vec![
                        Cell::from(name.as_str()),
                        Cell::from(n.to_string()),
                        Cell::from(format!("{:.4}", e.coverage())),
                        Cell::from(format!("{:.2}", e.mae())),
                        Cell::from(format!("{:.2}", e.rmse())),
                        Cell::from(format!("{:.4}", e.within_10mm_share())),
                    ]
                })
                .collect(),
        }
        .render(TableFormat::Text),
    };
    super::print_stdout(&text)?;
    Ok(Status::Ok)
}
