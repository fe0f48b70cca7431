//! `ra6d agp`: Attention-Guided Point clouds (and the clean twins) for a split.

use super::{Status, Ui};
use ra6d::agp::{agp_dataset, AgpConfig, RgbSource};

/// Write `agp/*.ply` (10-D: x y z red green blue nx ny nz attention, plus u v; metres,
/// camera frame, binary little-endian) and, where the clean half exists,
/// `clean/cloud/*.ply` (9-D) on exactly the same pixels.
///
/// Needs `aerosol/attention/*.exr` (and, with --rgb restored, `aerosol/restored/*.png`)
/// from `ra6d dehaze`. Points: a seeded random choice without replacement among valid
/// pixels (all when fewer than --points). Normals as FFB6D's normalSpeed computes them.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    #[command(flatten)]
    select: super::select::Selection,
    /// Points per cloud (FFB6D: 12,800).
    #[arg(long, default_value_t = 12_800, value_parser = super::range::at_least(1))]
    points: usize,
    /// Seed of the point choice.
    #[arg(long, default_value_t = 0, value_parser = super::range::at_least_u64(0))]
    seed: u64,
    /// Colour: the restored image, or the raw aerosol RGB (no-dehaze ablation).
    #[arg(long, value_enum, default_value_t = Rgb::Restored)]
    rgb: Rgb,
    /// Redo frames whose outputs exist.
    #[arg(long)]
    force: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Rgb {
    Restored,
    Raw,
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let (ds, objects) = args.select.open()?;
    let cfg = AgpConfig {
        split: args.select.split.clone(),
        objects,
        points: args.points,
        seed: args.seed,
        rgb: match args.rgb {
            Rgb::Restored => RgbSource::Restored,
            Rgb::Raw => RgbSource::Raw,
        },
        force: args.force,
        shard: args.select.shard,
    };
    let bar = ui.progress();
    let t0 = std::time::Instant::now();
    let rep = agp_dataset(&ds, &cfg, &bar)?;
    {
        use ra6d::dataset::provenance::{scenes_of, summary, Derived};
        let frames = ds.frames(&cfg.split, &cfg.objects)?;
        let scenes = scenes_of(&frames, |i| cfg.shard.keeps(i));
        let mut used = vec![summary(&scenes, Derived::Attention)?.0];
        if cfg.rgb == RgbSource::Restored {
            used.push(summary(&scenes, Derived::Restored)?.0);
        }
        ui.info(format!("built from {}", used.join("; ")));
    }
    super::finish_batch(ui, &args.select.dataset, "clouds written", &rep, t0)
}
