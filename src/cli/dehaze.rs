//! `ra6d dehaze`: restored images and attention maps for a dataset's aerosol frames.

use super::{Status, Ui};
use ra6d::attention::run::{dehaze_dataset, DehazeConfig, Method};
use ra6d::attention::{CapParams, DcpParams, Restorer};

/// Write `aerosol/restored/*.png` and `aerosol/attention/*.exr` (one float32 channel `Y`,
/// [0, 1], high = unreliable) for every frame of a split.
///
/// Methods: `net` (the SCANet-style network trained by `ra6d train-dehaze`, --model),
/// `dcp` (dark channel prior, 15×15 patch, ω 0.95, t0 0.1, guided filter r 60),
/// `cap` (colour attenuation prior), `target` (the pair-derived target Y_aerosol −
/// Y_clean, min-max normalised; attention only, needs the clean half). Frames are done in
/// parallel; existing outputs are kept unless --force. Each scene records which method
/// (and model) made its maps in `.ra6d/restored.json` and `.ra6d/attention.json`: a run
/// with another method is refused unless --force, which replaces them. A bad frame is reported and the
/// others go on; the exit status is 2 if any failed.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    #[command(flatten)]
    select: super::select::Selection,
    /// Attention source.
    #[arg(long, value_enum)]
    method: MethodArg,
    /// Model directory of `--method net` (from `ra6d train-dehaze`).
    #[arg(long, value_name = "MODEL_DIR")]
    model: Option<std::path::PathBuf>,
    /// Redo frames whose outputs exist.
    #[arg(long)]
    force: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum MethodArg {
    Net,
    Dcp,
    Cap,
    Target,
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let (ds, objects) = args.select.open()?;
    let method = match args.method {
        MethodArg::Dcp => Method::Restore(Restorer::Dcp(DcpParams::default())),
        MethodArg::Cap => Method::Restore(Restorer::Cap(CapParams::default())),
        MethodArg::Target => Method::Target,
        MethodArg::Net => {
            let dir = args.model.as_ref().ok_or_else(|| {
                anyhow::anyhow!("--method net: pass --model MODEL_DIR (from `ra6d train-dehaze`)")
            })?;
            Method::Restore(Restorer::Net(std::sync::Arc::new(
                ra6d::attention::net::Dehazer::load(dir)?,
            )))
        }
    };
    let provenance = method.provenance(args.model.as_deref())?;
    let cfg = DehazeConfig {
        split: args.select.split.clone(),
        objects,
        method,
        force: args.force,
        shard: args.select.shard,
        provenance,
    };
    let bar = ui.progress();
    let t0 = std::time::Instant::now();
    let rep = dehaze_dataset(&ds, &cfg, &bar)?;
    super::finish_batch(ui, &args.select.dataset, "frames dehazed", &rep, t0)
}
