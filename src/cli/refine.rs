//! `ra6d refine`: reliability-weighted depth refinement of any method's pose estimates.

use super::{Status, Ui};
use ra6d::dataset::results::{self, RotationCheck, Sidecar};
use ra6d::dataset::{Condition, Dataset};
use ra6d::refine::{Kernel, RefineConfig};
use std::path::PathBuf;

/// Refine pose estimates (a BOP results CSV of any method) against the frames' depth.
///
/// A robust point-to-plane ICP (Tukey's biweight, coarse to fine over 20 %, 10 % and 5 %
/// of the diameter) of each model's camera-facing surface, where the depth has readings,
/// against the nearest back-projected depth readings around it. With `--weight
/// attention`, each aerosol depth reading is weighted by its reliability, 1 − attention
/// (the AGP's 10th channel, from `aerosol/attention/`). A refined pose replaces the estimate only where it fits the
/// depth better (more inliers within the finest width, or as many with a smaller mean
/// residual); otherwise the estimate is kept. Writes a BOP results CSV, the refinement
/// time added to each image's `time` (the same on every row of an image; −1 stays −1),
/// and its sidecar (`<out>.json`) with the method, the condition used and the settings.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// The dataset folder (paired or plain BOP).
    #[arg(long, default_value = ".")]
    dataset: PathBuf,
    /// The split the estimates are for.
    #[arg(long, default_value = "test")]
    split: String,
    /// Whose depth to fit: default the predictions' sidecar `condition`. A plain dataset
    /// has one set of frames, refined whatever the condition (say `aerosol` for real
    /// aerosol captures; default then clean); the output records the condition.
    #[arg(long, value_enum)]
    condition: Option<Cond>,
    /// The estimates (BOP results CSV).
    #[arg(long, value_name = "IN.csv")]
    predictions: PathBuf,
    /// The refined estimates to write (BOP results CSV + sidecar).
    #[arg(long, value_name = "OUT.csv")]
    out: PathBuf,
    /// Per-point weighting: `none`, or `attention` (each aerosol depth reading weighted by
    /// 1 − attention from `aerosol/attention/`; needs `ra6d dehaze` first). Not the
    /// default: on synthetic test frames it did not help (docs/results.md, "Depth
    /// refinement").
    #[arg(long, value_enum, default_value_t = Weight::None)]
    weight: Weight,
    /// The robust kernel: `tukey`, or `one-sided` (a window of a quarter of the width for
    /// depth in front of the model surface, where aerosol returns and occluders lie).
    #[arg(long, value_enum, default_value_t = KernelArg::Tukey)]
    kernel: KernelArg,
    /// Kernel widths, coarse to fine, as fractions of the diameter (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = RefineConfig::default().levels)]
    levels: Vec<f64>,
    /// Gauss–Newton steps per width.
    #[arg(long, default_value_t = RefineConfig::default().iterations, value_parser = super::range::at_least(1))]
    iterations: usize,
    /// Surface samples per model.
    #[arg(long, default_value_t = RefineConfig::default().samples, value_parser = super::range::at_least(1))]
    samples: usize,
    /// Estimate rotations that are not orthonormal are replaced by the nearest rotation.
    #[arg(long)]
    fix_rotations: bool,
    /// Global search over rotations: also start from the estimate's rotation composed
    /// with each rotation of the tetrahedral (12), octahedral (24) or icosahedral (60)
    /// group, at its translation; each gets the coarsest width's steps, the 3 that then
    /// fit best at the finest width go on to the end, and the pose that fits the depth
    /// best is kept. For estimators whose rotations are unreliable and translations good
    /// (about 10× a local refinement's time at 24, 20× at 60); from estimates already
    /// within ~15° it costs accuracy (docs/benchmarks.md). 0: a local refinement.
    #[arg(long, default_value_t = 0, value_parser = super::range::hypotheses)]
    hypotheses: usize,
    /// The trust region, a fraction of the diameter: a refined pose whose translation
    /// moved further from the estimate's is not taken (the estimate keeps its pose); 0:
    /// no limit (docs/results.md, "Session 33").
    #[arg(long, default_value_t = 0.2)]
    max_shift: f64,
    /// Refine only part I of N of the images (the split's image k, in (scene, image)
    /// order, when k mod N = I; estimates for images the split lacks go with part 0); the
    /// sidecar records the shard, and `ra6d merge` combines the N parts (docs/scaling.md).
    #[arg(long, value_name = "I/N", default_value = "0/1")]
    shard: ra6d::batch::Shard,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Cond {
    Clean,
    Aerosol,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Weight {
    Attention,
    None,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum KernelArg {
    Tukey,
    OneSided,
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let ds = Dataset::open(&args.dataset)?;
    let rotations = if args.fix_rotations {
        RotationCheck::Repair
    } else {
        RotationCheck::Strict
    };
    let mut set = results::read_estimates(&args.predictions, rotations)?;
    for w in &set.warnings {
        ui.warn(w);
    }
    if args.shard.count > 1 {
        let images = ra6d::dataset::shards::ImageShards::new(
            ds.frames(&args.split, &[])?
                .iter()
                .map(|f| (f.scene.id, f.im_id)),
        );
        set.estimates
            .retain(|e| images.keeps(args.shard, e.scene_id, e.im_id));
    }
    let side = Sidecar::read(&args.predictions)?;
    if let Some(s) = &side {
        s.check_matches(&args.predictions, &ds, &args.split, || {
            results::gt_fingerprint(&ds, &args.split)
        })?;
    }
    let scenes = ds.scenes(&args.split)?;
    let paired = scenes
        .iter()
        .any(|s| s.layout == ra6d::dataset::SceneLayout::Paired);
    let from_sidecar = side.as_ref().and_then(|s| match s.condition.as_str() {
        "clean" => Some(Condition::Clean),
        "aerosol" => Some(Condition::Aerosol),
        _ => None,
    });
    let cond = match (args.condition, from_sidecar) {
        (Some(Cond::Clean), _) => Condition::Clean,
        (Some(Cond::Aerosol), _) => Condition::Aerosol,
        (None, Some(c)) => c,
        (None, None) if !paired => Condition::Clean,
        (None, None) => anyhow::bail!(ra6d::Error::Usage(format!(
            "--condition: {} has no sidecar saying whose frames its estimates are for; give clean or aerosol",
            args.predictions.display()
        ))),
    };
    // a plain dataset has one set of frames: real aerosol captures are refined there as
    // aerosol (the condition is what the output records), clean captures as clean
    let weight = match args.weight {
        Weight::None => false,
        Weight::Attention => {
            if cond != Condition::Aerosol {
                anyhow::bail!(ra6d::Error::Usage(
                    "--weight attention: attention weights aerosol frames; this refinement fits clean depth".into()
                ));
            }
            true
        }
    };
    if args.levels.is_empty()
        || args
            .levels
            .iter()
            .any(|l| !(l.is_finite() && *l > 0.0 && *l <= 1.0))
    {
        anyhow::bail!(ra6d::Error::Usage(format!(
            "--levels: expected fractions of the diameter in (0, 1], got {:?}",
            args.levels
        )));
    }
    if !(args.max_shift.is_finite() && args.max_shift >= 0.0) {
        anyhow::bail!(ra6d::Error::Usage(format!(
            "--max-shift: expected a fraction of the diameter >= 0, got {}",
            args.max_shift
        )));
    }
    if args.iterations == 0 || args.samples < 10 {
        anyhow::bail!(ra6d::Error::Usage(
            "--iterations: at least 1; --samples: at least 10".into()
        ));
    }
    let cfg = RefineConfig {
        levels: args.levels.clone(),
        iterations: args.iterations,
        samples: args.samples,
        kernel: match args.kernel {
            KernelArg::Tukey => Kernel::Tukey,
            KernelArg::OneSided => Kernel::OneSided,
        },
        hypotheses: args.hypotheses,
        max_shift: args.max_shift,
        ..RefineConfig::default()
    };
    ui.info(format!(
        "{}: {} estimates, {cond} depth, {} weighting, {:?} kernel",
        args.predictions.display(),
        set.estimates.len(),
        if weight { "1 − attention" } else { "no" },
        cfg.kernel
    ));
    let bar = ui.progress();
    let rep =
        ra6d::refine::refine_estimates(&ds, &args.split, cond, weight, &set.estimates, &cfg, &bar)?;
    if rep.no_frame > 0 {
        ui.warn(format!(
            "{} estimate(s) for images not in split {} were passed through unchanged",
            rep.no_frame, args.split
        ));
    }
    let method = side
        .as_ref()
        .map(|s| s.method.clone())
        .filter(|m| !m.is_empty())
        .unwrap_or_else(|| {
            args.predictions
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        });
    let mut out_side = Sidecar::new(
        &format!("{method} + refine"),
        cond.dir_name(),
        &ds,
        &args.split,
    )?;
    if let Some(s) = &side {
        out_side.extra = s.extra.clone();
    }
    out_side.extra.insert(
        "refine".into(),
        serde_json::json!({
            "input": args.predictions.display().to_string(),
            "config": cfg,
            "reliability_weighting": weight,
            "accepted": rep.accepted,
            "kept": rep.kept,
            "no_frame": rep.no_frame,
            "ms_per_object": rep.ms_per_object,
        }),
    );
    if let Some(p) = args.out.parent() {
        if !p.as_os_str().is_empty() {
            std::fs::create_dir_all(p)?;
        }
    }
    if let Some(r) = ra6d::dataset::shards::ShardRecord::of(args.shard, "refine") {
        r.record(&mut out_side);
    }
    results::write_estimates(&args.out, &rep.estimates)?;
    out_side.write(&args.out)?;
    ui.info(format!(
        "{}: {} refined, {} kept (no better fit), {:.2} ms per object",
        args.out.display(),
        rep.accepted,
        rep.kept,
        rep.ms_per_object
    ));
    println!("{}", args.out.display());
    Ok(Status::Ok)
}
