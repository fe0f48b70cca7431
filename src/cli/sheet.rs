//! `ra6d sheet`: a contact sheet of dataset frames.

use super::{Status, Ui};
use ra6d::dataset::Dataset;
use ra6d::io::{exr, png};
use ra6d::report::sheet;
use std::path::PathBuf;

/// Draw a contact sheet: one row per scene (the first --frames of each), columns clean
/// RGB, aerosol RGB, clean depth, aerosol depth (near = bright, no reading = black) and,
/// when present, the optical depth τ (aerosol/optical_depth/, 0–3) or the attention map.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// The dataset folder.
    #[arg(long, default_value = ".")]
    dataset: PathBuf,
    /// The split.
    #[arg(long, default_value = "test")]
    split: String,
    /// Frames per scene.
    #[arg(long, default_value_t = 1, value_parser = super::range::at_least(1))]
    frames: usize,
    /// Downscale factor of each tile.
    #[arg(long, default_value_t = 2, value_parser = super::range::at_least(1))]
    scale: usize,
    /// Depth range of the colour map (mm).
    #[arg(long, default_value = "300,1600")]
    depth_range: String,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let (lo, hi) = args
        .depth_range
        .split_once(',')
        .and_then(|(a, b)| Some((a.trim().parse::<f64>().ok()?, b.trim().parse::<f64>().ok()?)))
        .ok_or_else(|| {
            anyhow::anyhow!(
                "--depth-range: expected LO,HI in mm, got \"{}\"",
                args.depth_range
            )
        })?;
    let ds = Dataset::open(&args.dataset)?;
    let mut rows = Vec::new();
    for scene in ds.scenes(&args.split)? {
        let cams = ra6d::dataset::bop::read_scene_camera(&scene.camera_path())?;
        for (&im, cam) in cams.iter().take(args.frames) {
            let mut row = Vec::new();
            for cond in scene.conditions() {
                row.push(png::read_rgb(&scene.rgb_path(cond, im))?);
            }
            for cond in scene.conditions() {
                let d = png::read_depth(&scene.depth_path(cond, im), cam.depth_scale)?;
                row.push(sheet::depth_to_rgb(
                    &d.raw,
                    lo / cam.depth_scale,
                    hi / cam.depth_scale,
                ));
            }
            let tau = scene
                .dir
                .join("aerosol")
                .join("optical_depth")
                .join(format!("{im:06}.exr"));
            if tau.exists() {
                row.push(sheet::map_to_rgb(&exr::read_float_map(&tau)?, 0.0, 3.0));
            } else if scene.attention_path(im).exists() {
                row.push(sheet::map_to_rgb(
                    &exr::read_float_map(&scene.attention_path(im))?,
                    0.0,
                    1.0,
                ));
            }
            rows.push(
                row.iter()
                    .map(|t| ra6d::image::downscale(t, args.scale))
                    .collect::<Vec<_>>(),
            );
        }
    }
    if rows.is_empty() {
        anyhow::bail!(
            "{}: no frames in split {}",
            args.dataset.display(),
            args.split
        );
    }
    png::write_rgb(&args.out, &sheet::tile(&rows, 4))?;
    ui.info(format!(
        "wrote {} ({} rows)",
        args.out.display(),
        rows.len()
    ));
    Ok(Status::Ok)
}
