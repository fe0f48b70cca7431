//! `ra6d train-dehaze`: train the SCANet-style dehazing network on a split's pairs.

use super::{Status, Ui};
use ra6d::attention::net::{train, NetConfig, TrainConfig};
use ra6d::dataset::Dataset;
use std::path::PathBuf;

/// Train the compact SCANet-style dehazing network (attention branch supervised by the
/// pair-derived target, reconstruction branch gated by it) on random crops of the clean /
/// aerosol pairs of a split, on CPU (burn, Flex backend). Writes MODEL_DIR/config.json,
/// model.safetensors and train_log.csv after every epoch; losses go to stderr.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// The dataset folder.
    #[arg(long, default_value = ".")]
    dataset: PathBuf,
    /// The split to train on.
    #[arg(long, default_value = "train")]
    split: String,
    /// Epochs.
    #[arg(long, default_value_t = TrainConfig::default().epochs)]
    epochs: usize,
    /// Optimiser steps per epoch.
    #[arg(long, default_value_t = TrainConfig::default().steps_per_epoch)]
    steps: usize,
    /// Crops per step.
    #[arg(long, default_value_t = TrainConfig::default().batch)]
    batch: usize,
    /// Crop side (px, multiple of 4).
    #[arg(long, default_value_t = TrainConfig::default().crop)]
    crop: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = TrainConfig::default().lr)]
    lr: f64,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output model directory.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let ds = Dataset::open(&args.dataset)?;
    let cfg = TrainConfig {
        epochs: args.epochs,
        steps_per_epoch: args.steps,
        batch: args.batch,
        crop: args.crop,
        lr: args.lr,
        seed: args.seed,
    };
    let t0 = std::time::Instant::now();
    let info = train(
        &ds,
        &args.split,
        &NetConfig::default(),
        &cfg,
        &args.out,
        &|e, l| {
            ui.info(format!(
                "epoch {e}/{}: loss {l:.5} ({:.0} s)",
                cfg.epochs,
                t0.elapsed().as_secs_f64()
            ));
        },
    )?;
    ui.info(format!(
        "{}: {} epochs on {} in {:.0} s",
        args.out.display(),
        info.epochs_done,
        info.data,
        t0.elapsed().as_secs_f64()
    ));
    Ok(Status::Ok)
}
