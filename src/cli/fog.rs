//! `ra6d fog`: aerosol on a real (plain BOP) dataset, written in the paired layout.

use super::{Status, Ui};
use ra6d::fog::{self, FogConfig};
use ra6d::synth::aerosol::AerosolParams;
use std::path::PathBuf;

/// Put synthetic steam on the frames of a real (plain-layout) BOP dataset.
///
/// Applies `synth`'s aerosol model to real RGB-D captures: a plume field rising from a
/// ground plane fitted to the depth (the camera's −y when none fits) near the frame's
/// ground-truth objects, the optical depth along each pixel's ray through the real depth
/// (holes filled for this only), the scattering model in linear light with forward blur,
/// and the depth sensor's aerosol degradations (τ-driven coherent dropout, too-near
/// medium returns, extra noise) — no second dose of clean sensor noise, no metal term.
/// Writes the paired layout: `clean/` is the real frame (hard-linked where possible),
/// `aerosol/` the fogged one, with the same ground truth, masks and `models/`; every other
/// command then works on the result. It cannot simulate the light transport of the real
/// scene (the steam is lit by a uniform airlight). Deterministic for a seed; resumable.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// The plain BOP dataset (read only).
    #[arg(long, default_value = ".")]
    dataset: PathBuf,
    /// The paired dataset to write (outside --dataset).
    #[arg(long)]
    out: PathBuf,
    /// Splits to fog, comma-separated (default: every split).
    #[arg(long)]
    splits: Option<String>,
    /// Global seed.
    #[arg(long, default_value_t = 0, value_parser = super::range::at_least_u64(0))]
    seed: u64,
    /// Global aerosol density multiplier (overrides the params file's `density`).
    #[arg(long)]
    density: Option<f64>,
    /// JSON file of aerosol parameters (any subset of aerosol_params.json's fields).
    #[arg(long, value_name = "FILE")]
    params: Option<PathBuf>,
    /// Also write the optical depth τ as aerosol/optical_depth/*.exr.
    #[arg(long)]
    write_optical_depth: bool,
    /// Fog only part I of N of the frames (e.g. a Slurm array).
    #[arg(long, value_name = "I/N", default_value = "0/1")]
    shard: ra6d::batch::Shard,
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let mut params = match &args.params {
        Some(p) => ra6d::dataset::bop::read_json::<AerosolParams>(p)?,
        None => AerosolParams::default(),
    };
    if let Some(d) = args.density {
        params.density = d;
    }
    let splits: Vec<String> = args
        .splits
        .as_deref()
        .unwrap_or("")
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(String::from)
        .collect();
    let cfg = FogConfig {
        dataset: args.dataset.clone(),
        out: args.out.clone(),
        splits,
        seed: args.seed,
        params,
        write_optical_depth: args.write_optical_depth,
        shard: args.shard,
    };
    let bar = ui.progress();
    let t0 = std::time::Instant::now();
    let r = fog::run(&cfg, &bar)?;
    ui.info(format!(
        "{}: {} frames fogged, {} kept ({} with a fitted ground plane), {} files hard-linked, in {:.1} s",
        args.out.display(),
        r.fogged,
        r.kept,
        r.plane_fitted,
        r.linked,
        t0.elapsed().as_secs_f64()
    ));
    if r.fogged > 0 && r.plane_fitted < r.fogged {
        ui.detail(format!(
            "{} of {} frames: no ground plane fitted; \"up\" is the camera's −y",
            r.fogged - r.plane_fitted,
            r.fogged
        ));
    }
    Ok(Status::Ok)
}
