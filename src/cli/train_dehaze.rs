//! `ra6d train-dehaze`: train the SCANet-style dehazing network on a split's pairs.

use super::{Status, Ui};
use ra6d::attention::net::{train, Augment, LrSchedule, NetConfig, TrainConfig, TransmissionPrior};
use ra6d::dataset::Dataset;
use std::path::PathBuf;

/// Train the compact SCANet-style dehazing network (attention branch supervised by the
/// pair-derived target, reconstruction branch gated by it) on random crops of the clean /
/// aerosol pairs of a split, on CPU (burn, Flex backend). Writes MODEL_DIR/config.json,
/// model.safetensors and train_log.csv after every epoch; losses go to stderr.
///
/// `--dataset` is repeatable: synthetic pairs (`ra6d synth`) and pairs made from your own
/// real captures (`ra6d fog`) train one model, each dataset drawn equally often. Crops
/// are augmented so that the model learns the haze rather than one camera: one exposure,
/// white balance and tone curve per crop on both halves, sensor noise on the hazy half,
/// crops area-sampled at scales down to 1/4 (where the pose pipeline dehazes) and mirrored.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// A dataset folder (repeatable: every dataset is drawn equally often).
    #[arg(long = "dataset", default_value = ".")]
    datasets: Vec<PathBuf>,
    /// The split to train on: one for every dataset, or one per --dataset in order.
    #[arg(long = "split", default_value = "train")]
    splits: Vec<String>,
    /// Epochs.
    #[arg(long, default_value_t = TrainConfig::default().epochs, value_parser = super::range::at_least(1))]
    epochs: usize,
    /// Optimiser steps per epoch.
    #[arg(long, default_value_t = TrainConfig::default().steps_per_epoch, value_parser = super::range::at_least(1))]
    steps: usize,
    /// Crops per step.
    #[arg(long, default_value_t = TrainConfig::default().batch, value_parser = super::range::at_least(1))]
    batch: usize,
    /// Crop side (px, multiple of 4).
    #[arg(long, default_value_t = TrainConfig::default().crop, value_parser = super::range::at_least(4))]
    crop: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = TrainConfig::default().lr, value_parser = super::range::positive)]
    lr: f64,
    /// Seed.
    #[arg(long, default_value_t = 0, value_parser = super::range::at_least_u64(0))]
    seed: u64,
    /// Weight of the transmission loss SmoothL1(t̂, e^{−τ}) on pairs whose optical depth
    /// is on disk (`synth`/`fog --write-optical-depth`); 0 turns it off.
    #[arg(long, default_value_t = TrainConfig::default().transmission_weight, value_parser = super::range::non_negative)]
    transmission_weight: f64,
    /// Weight of the penalty on a transmission-prior model's departure from the prior
    /// (mean squared logit correction); 0 turns it off.
    #[arg(long, default_value_t = TrainConfig::default().prior_weight, value_parser = super::range::non_negative)]
    prior_weight: f64,
    /// The learning rate over the run: `cosine` (decay to 1 % of --lr at the last step)
    /// or `constant`.
    #[arg(long, value_enum, default_value_t = Schedule::Cosine)]
    lr_schedule: Schedule,
    /// Train without augmentation (one camera response, full-resolution crops only).
    #[arg(long)]
    no_augment: bool,
    /// JSON file of augmentation ranges (any subset of config.json's `train.augment`).
    #[arg(long, value_name = "FILE", conflicts_with = "no_augment")]
    augment_params: Option<PathBuf>,
    /// Start from this model directory's weights and architecture (fine-tuning, e.g. the
    /// shipped dehazer on `ra6d fog` pairs of your own captures).
    #[arg(long, value_name = "MODEL_DIR")]
    init: Option<PathBuf>,
    /// What the transmission starts from: `dark-channel` (the dark channel prior's
    /// transmission, corrected by the network; an untrained model is DCP) or `none`
    /// (learned outright). Ignored with --init, whose model says.
    #[arg(long, value_enum, default_value_t = Prior::DarkChannel)]
    transmission_prior: Prior,
    /// Output model directory.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Schedule {
    Constant,
    Cosine,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Prior {
    None,
    DarkChannel,
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    if args.splits.len() != 1 && args.splits.len() != args.datasets.len() {
        anyhow::bail!(
            "--split: give one split for every dataset or one per --dataset ({} datasets, {} splits)",
            args.datasets.len(),
            args.splits.len()
        );
    }
    let sets: Vec<Dataset> = args
        .datasets
        .iter()
        .map(|d| Dataset::open(d))
        .collect::<Result<_, _>>()?;
    let sources: Vec<(&Dataset, &str)> = sets
        .iter()
        .enumerate()
        .map(|(i, d)| (d, args.splits[i.min(args.splits.len() - 1)].as_str()))
        .collect();
    let augment = if args.no_augment {
        Augment::none()
    } else if let Some(p) = &args.augment_params {
        ra6d::dataset::bop::read_json::<Augment>(p)?
    } else {
        Augment::default()
    };
    let cfg = TrainConfig {
        epochs: args.epochs,
        steps_per_epoch: args.steps,
        batch: args.batch,
        crop: args.crop,
        lr: args.lr,
        seed: args.seed,
        augment,
        transmission_weight: args.transmission_weight,
        prior_weight: args.prior_weight,
        lr_schedule: match args.lr_schedule {
            Schedule::Constant => LrSchedule::Constant,
            Schedule::Cosine => LrSchedule::Cosine,
        },
    };
    let t0 = std::time::Instant::now();
    let info = train(
        &sources,
        &NetConfig {
            transmission_prior: match args.transmission_prior {
                Prior::None => TransmissionPrior::None,
                Prior::DarkChannel => TransmissionPrior::DarkChannel,
            },
            ..NetConfig::default()
        },
        &cfg,
        args.init.as_deref(),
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
