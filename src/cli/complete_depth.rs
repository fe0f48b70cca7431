//! `ra6d complete-depth`: the aerosol depth's holes filled (the restoration-first
//! baseline's second step, after Son et al.).

use super::{Status, Ui};
use ra6d::completion::{complete_dataset, CompleteConfig, GuidedParams, IpBasicParams, Method};

/// Write `aerosol/completed/*.png` for every frame of a split: the aerosol depth
/// completed by IP-Basic's fast fill (`ipbasic`: Ku et al. 2018, the copy in FFB6D's
/// repository — invert, 5×5 diamond dilation, 5×5 closing, 7×7 hole fill, 5×5 median,
/// bilateral blur; it fills and smooths every pixel) or by a joint-bilateral fill guided
/// by the restored RGB (`guided`: holes only, measured pixels kept; needs
/// `aerosol/restored/` from `ra6d dehaze`). The PNGs keep the depth's format and
/// `depth_scale`. On a plain BOP dataset the scenes' `depth/` is completed into
/// `completed/`.
///
/// Each scene records the method in `.ra6d/completed.json`: a run with another method
/// is refused unless --force, which replaces the maps. Existing outputs are kept unless
/// --force. `ra6d quality --depth completed` scores them against the clean depth.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    #[command(flatten)]
    select: super::select::Selection,
    /// Completion method.
    #[arg(long, value_enum)]
    method: MethodArg,
    /// Redo frames whose outputs exist (and replace another method's maps).
    #[arg(long)]
    force: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum MethodArg {
    Ipbasic,
    Guided,
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let (ds, objects) = args.select.open()?;
    let method = match args.method {
        MethodArg::Ipbasic => Method::IpBasic(IpBasicParams::default()),
        MethodArg::Guided => Method::Guided(GuidedParams::default()),
    };
    let cfg = CompleteConfig {
        split: args.select.split.clone(),
        objects,
        method,
        force: args.force,
        shard: args.select.shard,
    };
    let bar = ui.progress();
    let t0 = std::time::Instant::now();
    let rep = complete_dataset(&ds, &cfg, &bar)?;
    super::finish_batch(
        ui,
        &args.select.dataset,
        &format!("depth maps completed ({})", method.name()),
        &rep,
        t0,
    )
}
