//! `ra6d synth`: generate the paired clean/aerosol benchmark.

use super::{Status, Ui};
use ra6d::image::ImageSize;
use ra6d::synth::aerosol::AerosolParams;
use ra6d::synth::appearance::AppearanceRanges;
use ra6d::synth::{self, SynthConfig, UserMesh};
use std::path::PathBuf;

/// Generate a paired clean/aerosol RGB-D dataset with exact ground truth.
///
/// Four procedural objects (cat 6, glue 11, ballvalve 16, globevalve 17) on a turntable,
/// D435-like intrinsics, one scene per object and split (scene id = object id): `train`
/// with plain backgrounds, `test` cluttered with distractors and occlusion. Each frame is
/// rendered in clear air and in steam: a non-uniform plume field, optical depth by ray
/// marching, I = J·t + A·(1 − t) with forward-scatter blur and sensor noise, and an
/// active-stereo depth sensor with dropout, extra noise and medium returns rising with τ
/// (worse on metal). Lighting, colour cast, albedo, exposure, gamma and camera gain are
/// drawn per frame (`--appearance-params`, `--fixed-appearance`). Resumable: complete frames are kept. Same arguments → same bytes.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// Output dataset folder.
    #[arg(long)]
    out: PathBuf,
    /// Built-in objects (cat,glue,ballvalve,globevalve); `none` for only --mesh objects.
    #[arg(long, default_value = "cat,glue,ballvalve,globevalve")]
    objects: String,
    /// Frames per object per split.
    #[arg(long, default_value_t = 100, value_parser = super::range::at_least_u32(1))]
    frames: u32,
    /// Splits to write (train: plain backgrounds, test: cluttered).
    #[arg(long, default_value = "train,test")]
    splits: String,
    /// Global seed.
    #[arg(long, default_value_t = 0, value_parser = super::range::at_least_u64(0))]
    seed: u64,
    /// Image size WIDTHxHEIGHT (intrinsics scale with it).
    #[arg(long, default_value = "640x480")]
    size: String,
    /// Global aerosol density multiplier (overrides the params file's `density`).
    #[arg(long)]
    density: Option<f64>,
    /// JSON file of aerosol parameters (any subset of aerosol_params.json's fields).
    #[arg(long, value_name = "FILE")]
    params: Option<PathBuf>,
    /// JSON file of appearance ranges (any subset of appearance_params.json's fields:
    /// light, colour cast, albedo, exposure, gamma, gain).
    #[arg(long, value_name = "FILE")]
    appearance_params: Option<PathBuf>,
    /// Render every frame with one fixed look (one light level, no colour cast, a linear
    /// camera), as ra6d ≤ 0.1 did.
    #[arg(long)]
    fixed_appearance: bool,
    /// Also write the optical depth τ as aerosol/optical_depth/*.exr.
    #[arg(long)]
    write_optical_depth: bool,
    /// How the train splits look: `plain` (plain backgrounds, no distractors: the paper's
    /// protocol) or `cluttered` (like the test splits; the seeds stay disjoint).
    #[arg(long, value_enum, default_value_t = TrainScenesArg::Plain)]
    train_scenes: TrainScenesArg,
    /// Add an OBJ/PLY object (repeatable; with --name for each).
    #[arg(long = "mesh", value_name = "PATH")]
    meshes: Vec<PathBuf>,
    /// Name of each --mesh object.
    #[arg(long = "name", value_name = "NAME")]
    names: Vec<String>,
    /// Mark --mesh objects as symmetric (ADD-S), by name (repeatable).
    #[arg(long = "symmetric", value_name = "NAME")]
    symmetric: Vec<String>,
    /// Factor turning --mesh units into mm (1000 for metres).
    #[arg(long, default_value_t = 1.0, value_parser = super::range::positive)]
    mesh_scale: f64,
    /// Render only part I of N of the frames (e.g. a Slurm array); a final run without
    /// --shard keeps every frame and completes the scene JSON files.
    #[arg(long, value_name = "I/N", default_value = "0/1")]
    shard: ra6d::batch::Shard,
}

fn parse_size(s: &str) -> anyhow::Result<ImageSize> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| anyhow::anyhow!("--size: expected WIDTHxHEIGHT, got \"{s}\""))?;
    let w: usize = w
        .trim()
        .parse()
        .map_err(|_| anyhow::anyhow!("--size: bad width \"{w}\""))?;
    let h: usize = h
        .trim()
        .parse()
        .map_err(|_| anyhow::anyhow!("--size: bad height \"{h}\""))?;
    Ok(ImageSize::new(w, h))
}

fn list(s: &str) -> Vec<String> {
    s.split(',')
        .map(str::trim)
        .filter(|x| !x.is_empty())
        .map(String::from)
        .collect()
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let size = parse_size(&args.size)?;
    let mut params = match &args.params {
        Some(p) => ra6d::dataset::bop::read_json::<AerosolParams>(p)?,
        None => AerosolParams::default(),
    };
    if let Some(d) = args.density {
        params.density = d;
    }
    let mut appearance = match &args.appearance_params {
        Some(p) => ra6d::dataset::bop::read_json::<AppearanceRanges>(p)?,
        None => AppearanceRanges::default(),
    };
    if args.fixed_appearance {
        appearance.enabled = false;
    }
    if args.meshes.len() != args.names.len() {
        anyhow::bail!(
            "--mesh and --name: give one --name per --mesh ({} meshes, {} names)",
            args.meshes.len(),
            args.names.len()
        );
    }
    if !(args.mesh_scale.is_finite() && args.mesh_scale > 0.0) {
        anyhow::bail!(
            "--mesh-scale: expected a positive factor, got {}",
            args.mesh_scale
        );
    }
    for s in &args.symmetric {
        if !args.names.contains(s) {
            anyhow::bail!("--symmetric: \"{s}\" is not the --name of a --mesh");
        }
    }
    let objects = if args.objects.trim() == "none" {
        Vec::new()
    } else {
        list(&args.objects)
    };
    let splits = list(&args.splits);
    if splits.is_empty() {
        anyhow::bail!("--splits: no split given");
    }
    for s in &splits {
        if s.contains(['/', '\\']) || s == "models" || s.starts_with('.') {
            anyhow::bail!("--splits: \"{s}\" is not a valid split folder name");
        }
    }
    let cfg = SynthConfig {
        out: args.out.clone(),
        objects,
        user_meshes: args
            .meshes
            .iter()
            .zip(&args.names)
            .map(|(p, n)| UserMesh {
                path: p.clone(),
                name: n.clone(),
                symmetric: args.symmetric.contains(n),
                scale: args.mesh_scale,
            })
            .collect(),
        frames: args.frames,
        splits,
        seed: args.seed,
        size,
        params,
        appearance,
        write_optical_depth: args.write_optical_depth,
        train_scenes: match args.train_scenes {
            TrainScenesArg::Plain => ra6d::synth::TrainScenes::Plain,
            TrainScenesArg::Cluttered => ra6d::synth::TrainScenes::Cluttered,
        },
        shard: args.shard,
    };
    let bar = ui.progress();
    let t0 = std::time::Instant::now();
    let report = synth::run(&cfg, &bar)?;
    ui.info(format!(
        "{}: {} frame pairs rendered, {} kept, in {:.1} s",
        args.out.display(),
        report.rendered,
        report.kept,
        t0.elapsed().as_secs_f64()
    ));
    Ok(Status::Ok)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum TrainScenesArg {
    Plain,
    Cluttered,
}
