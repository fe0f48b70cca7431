//! `ra6d composite`: training objects pasted onto cluttered frames (FFB6D's fused images).

use super::{Status, Ui};
use ra6d::composite::{self, CompositeConfig};
use std::path::PathBuf;

/// Paste the training objects onto cluttered frames, z-tested (a plain BOP dataset).
///
/// Every annotated instance of each frame of --split is pasted (RGB and depth of its
/// `mask_visib`, at the same pixels, so its pose is unchanged) onto a frame of --bg-split
/// of the --backgrounds dataset that shows none of the same targets and has the same
/// camera; wherever the background's depth lies in front of the object (an occluder, a
/// distractor), the background stays. The background's own targets stay annotated with
/// the pasted pixels taken out of their masks, so every visible target is annotated.
/// Render backgrounds with `ra6d synth --splits clutter` (any split whose name does not
/// start with `train` is cluttered). `ra6d fog --dataset OUT` then adds the aerosol half
/// with the same aerosol model, so that a student's clean and aerosol composites agree.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// The dataset of the training frames (read only).
    #[arg(long, default_value = ".")]
    dataset: PathBuf,
    /// Its split.
    #[arg(long, default_value = "train")]
    split: String,
    /// The dataset of the background frames (read only; default --dataset).
    #[arg(long)]
    backgrounds: Option<PathBuf>,
    /// Its split.
    #[arg(long, default_value = "clutter")]
    bg_split: String,
    /// The plain BOP dataset to write.
    #[arg(long)]
    out: PathBuf,
    /// Split name in --out (default: --split).
    #[arg(long)]
    out_split: Option<String>,
    /// Composites per training frame (each on another background).
    #[arg(long, default_value_t = 1, value_parser = super::range::at_least(1))]
    copies: usize,
    /// Fewest visible share of a pasted object's silhouette.
    #[arg(long, default_value_t = 0.3, value_parser = super::range::fraction)]
    min_visib: f64,
    /// Seed.
    #[arg(long, default_value_t = 0, value_parser = super::range::at_least_u64(0))]
    seed: u64,
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    if args.out.exists()
        && args
            .out
            .join(args.out_split.as_ref().unwrap_or(&args.split))
            .exists()
    {
        anyhow::bail!(
            "{}: the split exists already (remove it or choose --out-split)",
            args.out.display()
        );
    }
    let cfg = CompositeConfig {
        dataset: args.dataset.clone(),
        split: args.split.clone(),
        backgrounds: args.backgrounds.clone().unwrap_or(args.dataset.clone()),
        bg_split: args.bg_split.clone(),
        out: args.out.clone(),
        out_split: args.out_split.clone().unwrap_or(args.split.clone()),
        copies: args.copies,
        min_visib: args.min_visib,
        seed: args.seed,
    };
    let bar = ui.progress();
    let t0 = std::time::Instant::now();
    let r = composite::run(&cfg, &bar)?;
    ui.info(format!(
        "{}: {} composites, {} frames without a background that leaves {:.0} % visible, mean visible share {:.2}, in {:.1} s",
        args.out.display(),
        r.written,
        r.skipped,
        args.min_visib * 100.0,
        r.mean_visib,
        t0.elapsed().as_secs_f64()
    ));
    println!("{}", serde_json::to_string(&r)?);
    Ok(Status::Ok)
}
