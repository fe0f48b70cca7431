//! `ra6d sheet`: a contact sheet of dataset frames.

use super::{Status, Ui};
use ra6d::dataset::{Condition, Dataset};
use ra6d::image::RgbImage;
use ra6d::io::{exr, png};
use ra6d::report::{annotate, sheet};
use std::path::PathBuf;

/// Draw a contact sheet: one row per frame (the first --frames of each scene), labelled
/// with its scene and image id, under column headers: the RGB and the depth of each
/// condition (near = bright, no reading = black), then the optical depth τ
/// (aerosol/optical_depth/, 0–3) and the attention map (0–1) where any scene has them —
/// the same columns in every row, a grey "missing" tile where a file is absent — and a
/// colour bar for each colour map at the right.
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
    let scenes = ds.scenes(&args.split)?;
    let conditions: Vec<Condition> = Condition::ALL
        .into_iter()
        .filter(|c| scenes.iter().any(|sc| sc.conditions().contains(c)))
        .collect();
    let tau_path = |scene: &ra6d::dataset::Scene, im: u32| {
        scene
            .dir
            .join("aerosol")
            .join("optical_depth")
            .join(format!("{im:06}.exr"))
    };
    // the frames drawn, and which optional columns any of them has
    let mut frames = Vec::new();
    for scene in &scenes {
        let cams = ra6d::dataset::bop::read_scene_camera(&scene.camera_path())?;
        for (&im, cam) in cams.iter().take(args.frames) {
            frames.push((scene, im, cam.depth_scale));
        }
    }
    if frames.is_empty() {
        anyhow::bail!(
            "{}: no frames in split {}",
            args.dataset.display(),
            args.split
        );
    }
    let with_tau = frames.iter().any(|(sc, im, _)| tau_path(sc, *im).exists());
    let with_att = frames
        .iter()
        .any(|(sc, im, _)| sc.attention_path(*im).exists());
    let mut headers: Vec<String> = conditions.iter().map(|c| format!("{c} RGB")).collect();
    headers.extend(conditions.iter().map(|c| format!("{c} depth")));
    if with_tau {
        headers.push("optical depth τ".into());
    }
    if with_att {
        headers.push("attention".into());
    }
    let mut rows = Vec::new();
    let mut labels = Vec::new();
    for &(scene, im, depth_scale) in &frames {
        let have = scene.conditions();
        let mut row: Vec<Option<RgbImage>> = Vec::new();
        for &cond in &conditions {
            row.push(if have.contains(&cond) {
                Some(png::read_rgb(&scene.rgb_path(cond, im))?)
            } else {
                None
            });
        }
        for &cond in &conditions {
            row.push(if have.contains(&cond) {
                let d = png::read_depth(&scene.depth_path(cond, im), depth_scale)?;
                Some(sheet::depth_to_rgb(
                    &d.raw,
                    lo / depth_scale,
                    hi / depth_scale,
                ))
            } else {
                None
            });
        }
        if with_tau {
            let p = tau_path(scene, im);
            row.push(if p.exists() {
                Some(sheet::map_to_rgb(&exr::read_float_map(&p)?, 0.0, 3.0))
            } else {
                None
            });
        }
        if with_att {
            let p = scene.attention_path(im);
            row.push(if p.exists() {
                Some(sheet::map_to_rgb(&exr::read_float_map(&p)?, 0.0, 1.0))
            } else {
                None
            });
        }
        rows.push(
            row.into_iter()
                .map(|t| t.map(|t| ra6d::image::downscale(&t, args.scale)))
                .collect::<Vec<_>>(),
        );
        labels.push(format!("scene {}\nimage {im}", scene.id));
    }
    let px = 13;
    let grid = sheet::labelled_sheet(&headers, &labels, &rows, 4, px);
    let bar_h = grid.height().clamp(120, 260);
    let mut out = annotate::beside(
        &grid,
        &annotate::colour_bar(bar_h, sheet::ramp, lo, hi, true, "depth (mm)", px),
    );
    if with_tau {
        out = annotate::beside(
            &out,
            &annotate::colour_bar(bar_h, sheet::ramp, 0.0, 3.0, false, "τ", px),
        );
    }
    if with_att {
        out = annotate::beside(
            &out,
            &annotate::colour_bar(bar_h, sheet::ramp, 0.0, 1.0, false, "attention", px),
        );
    }
    png::write_rgb(&args.out, &out)?;
    ui.info(format!(
        "wrote {} ({} rows)",
        args.out.display(),
        rows.len()
    ));
    Ok(Status::Ok)
}
