//! `ra6d train-fill`: train RA6D's depth hole filler on a split's pairs.

use super::{Status, Ui};
use ra6d::attention::{net::Dehazer, Restorer};
use ra6d::dataset::Dataset;
use ra6d::nn::fill::{train, FillConfig, FillTrainOptions};
use std::path::PathBuf;

/// Train the depth hole filler of an RA6D student on the clean/aerosol pairs of a split:
/// a small U-Net that sees the aerosol depth, its push-pull interpolation, the dehazer's
/// restored RGB and its attention at the localiser's image size and learns a correction
/// to the push-pull depth towards the clean (zero at the start: an untrained filler is
/// push-pull). At inference the
/// student's holes take its prediction (readings are kept). Put the output in the
/// student's model directory as `fill/` for `ra6d infer` to use it. Writes MODEL_DIR/
/// config.json and model.safetensors after every epoch.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// A paired dataset folder (`ra6d composite` + `ra6d fog`, or `ra6d synth`).
    #[arg(long, default_value = ".")]
    dataset: PathBuf,
    /// The split to train on.
    #[arg(long, default_value = "train")]
    split: String,
    /// The learned dehazer whose restored RGB and attention the filler sees (the
    /// student's `dehaze/`).
    #[arg(long, value_name = "MODEL_DIR")]
    dehaze_model: PathBuf,
    /// Frames used, evenly spaced over the split (0: all).
    #[arg(long, default_value_t = 1200)]
    max_frames: usize,
    /// Epochs.
    #[arg(long, default_value_t = 12, value_parser = super::range::at_least(1))]
    epochs: usize,
    /// Frames per step.
    #[arg(long, default_value_t = 8, value_parser = super::range::at_least(1))]
    batch: usize,
    /// Adam learning rate (cosine decay to 1 % of it).
    #[arg(long, default_value_t = 2e-3, value_parser = super::range::positive)]
    lr: f64,
    /// Channels of the network's first stage.
    #[arg(long, default_value_t = FillConfig::default().width, value_parser = super::range::at_least(1))]
    width: usize,
    /// Seed.
    #[arg(long, default_value_t = 0, value_parser = super::range::at_least_u64(0))]
    seed: u64,
    /// Held-out paired frames scored after every epoch (the object pixels the aerosol
    /// lost: mean error against the clean depth, beside push-pull interpolation).
    #[arg(long, value_name = "DATASET")]
    val: Option<PathBuf>,
    /// The split of --val.
    #[arg(long, default_value = "test")]
    val_split: String,
    /// Start from this filler's weights (its width is used; validated before training).
    #[arg(long, value_name = "MODEL_DIR")]
    init: Option<PathBuf>,
    /// Output model directory.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let ds = Dataset::open(&args.dataset)?;
    let restorer = Restorer::Net(std::sync::Arc::new(Dehazer::load(&args.dehaze_model)?));
    let cfg = match &args.init {
        Some(dir) => {
            let info: ra6d::nn::fill::FillInfo =
                ra6d::dataset::bop::read_json(&dir.join("config.json"))?;
            info.net
        }
        None => FillConfig {
            width: args.width,
            ..FillConfig::default()
        },
    };
    let val = args.val.as_deref().map(Dataset::open).transpose()?;
    let opts = FillTrainOptions {
        split: args.split.clone(),
        max_frames: args.max_frames,
        epochs: args.epochs,
        batch: args.batch,
        lr: args.lr,
        seed: args.seed,
    };
    let info = train(
        &ds,
        val.as_ref().map(|v| (v, args.val_split.as_str())),
        &restorer,
        &cfg,
        args.init.as_deref(),
        &opts,
        &args.out,
        &|l| ui.info(l),
    )?;
    ui.info(format!(
        "{}: {} epochs, weighted L1 {:.1} mm at the last",
        args.out.display(),
        info.epochs_done,
        1000.0 * info.history.last().copied().unwrap_or(f64::NAN)
    ));
    Ok(Status::Ok)
}
