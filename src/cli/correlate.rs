//! `ra6d correlate`: does attention predict depth error?

use super::{Status, Ui};
use ra6d::correlate::{correlate, AttentionSource, CorrelateConfig, Missing, Report};
use ra6d::report::{Align, Cell, Table, TableFormat};
use std::path::PathBuf;

/// Spearman correlation between attention and depth error e = |D_aerosol − D_clean| (the
/// paper's Fig. 2), per object and pooled, over whole scenes and inside the target masks.
///
/// Per row: the per-pixel ρ (exact average ranks for ties), a 95 % bootstrap interval
/// resampling frames (the pooled sample's ranks are kept within each replicate), and the
/// binned ρ of the paper's form — attention rounded to the nearest of 0, 1/(B−1), …, 1,
/// ρ between the level and the level's mean error over non-empty levels. A missing
/// aerosol reading counts literally (error = clean depth) unless --missing exclude.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    #[command(flatten)]
    select: super::select::Selection,
    /// Attention: the maps `ra6d dehaze` wrote, or the pair-derived target.
    #[arg(long, value_enum, default_value_t = Source::Files)]
    attention: Source,
    /// A missing aerosol reading: counted literally (error = clean depth) or excluded.
    #[arg(long, value_enum, default_value_t = MissingArg::Literal)]
    missing: MissingArg,
    /// Attention levels of the binned coefficient.
    #[arg(long, default_value_t = 11, value_parser = super::range::at_least(2))]
    bins: usize,
    /// Bootstrap replicates (frames resampled).
    #[arg(long, default_value_t = 1000, value_parser = super::range::at_least(0))]
    bootstrap: usize,
    /// Bootstrap seed.
    #[arg(long, default_value_t = 0, value_parser = super::range::at_least_u64(0))]
    seed: u64,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
    /// With --shard: write this shard's samples to FILE (nothing on stdout), for
    /// `correlate --merge`.
    #[arg(long, value_name = "FILE")]
    partial: Option<PathBuf>,
    /// Combine the shards' --partial files into the one-run report (the same numbers bit
    /// for bit); the other settings must be the shards'.
    #[arg(long, value_name = "FILE", num_args = 1.., conflicts_with = "partial")]
    merge: Vec<PathBuf>,
    /// Also draw the binned curves and the attention/error density (.png or .svg).
    #[arg(long, value_name = "FILE")]
    plot: Option<std::path::PathBuf>,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Source {
    Files,
    Target,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum MissingArg {
    Literal,
    Exclude,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Format {
    Table,
    Csv,
    Json,
}

fn table(rep: &Report, raw: bool) -> Table {
    let f = |v: Option<f64>| -> Cell {
        match v {
            Some(x) if raw => Cell::from(format!("{x}")),
            Some(x) => Cell::from(format!("{x:.4}")),
            None => Cell::from(if raw { "" } else { "–" }),
        }
    };
    let header: Vec<String> = [
        "scope",
        "object",
        "frames",
        "pixels",
        "spearman",
        "ci95_low",
        "ci95_high",
        "spearman_binned",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut align = vec![Align::Left, Align::Left];
    align.extend(std::iter::repeat_n(Align::Right, 6));
    let rows = rep
        .rows
        .iter()
        .map(|r| {
            vec![
                Cell::from(r.scope.as_str()),
                Cell::from(r.object.as_str()),
                Cell::from(r.frames.to_string()),
                Cell::from(r.pixels.to_string()),
                f(r.spearman),
                f(r.ci95.map(|c| c[0])),
                f(r.ci95.map(|c| c[1])),
                f(r.spearman_binned),
            ]
        })
        .collect();
    Table {
        header,
        align,
        rows,
    }
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let (ds, objects) = args.select.open()?;
    let objects = if objects.is_empty() {
        ds.models.keys().copied().collect()
    } else {
        objects
    };
    let cfg = CorrelateConfig {
        split: args.select.split.clone(),
        objects,
        source: match args.attention {
            Source::Files => AttentionSource::Files,
            Source::Target => AttentionSource::Target,
        },
        missing: match args.missing {
            MissingArg::Literal => Missing::Literal,
            MissingArg::Exclude => Missing::Exclude,
        },
        bins: args.bins,
        bootstrap: args.bootstrap,
        seed: args.seed,
    };
    let bar = ui.progress();
    if let Some(p) = &args.plot {
        if !p.extension().is_some_and(|e| e == "png" || e == "svg") {
            anyhow::bail!(
                "{}: --plot: expected a file ending in .png or .svg",
                p.display()
            );
        }
    }
    let shard = args.select.shard;
    if let Some(p) = &args.partial {
        let part = ra6d::correlate::correlate_partial(&ds, &cfg, shard, &bar)?;
        part.write(p)?;
        ui.info(format!(
            "wrote {} ({} of {} frames; combine the shards with `ra6d correlate --merge`)",
            p.display(),
            part.frames.len(),
            part.header.jobs
        ));
        return Ok(Status::Ok);
    }
    if shard.count > 1 && args.merge.is_empty() {
        anyhow::bail!(
            "--shard {}/{}: a shard's part of the analysis is written with --partial FILE and combined with --merge",
            shard.index,
            shard.count
        );
    }
    let rep = if args.merge.is_empty() {
        correlate(&ds, &cfg, &bar)?
    } else {
        let parts = args
            .merge
            .iter()
            .map(|f| Ok((f.clone(), ra6d::correlate::Partial::read(f)?)))
            .collect::<ra6d::Result<Vec<_>>>()?;
        ra6d::correlate::merge(&ds, &cfg, parts)?
    };
    if cfg.source == AttentionSource::Files {
        let frames = ds.frames(&cfg.split, &cfg.objects)?;
        let scenes = ra6d::dataset::provenance::scenes_of(&frames, |_| true);
        ui.info(
            ra6d::dataset::provenance::summary(
                &scenes,
                ra6d::dataset::provenance::Derived::Attention,
            )?
            .0,
        );
    }
    if let Some(p) = &args.plot {
        ra6d::report::plot::correlation_plot(&rep, p)?;
        ui.info(format!("wrote {}", p.display()));
    }
    let text = match args.format {
        Format::Json => serde_json::to_string_pretty(&rep)? + "\n",
        Format::Table => table(&rep, false).render(TableFormat::Text),
        Format::Csv => table(&rep, true).render(TableFormat::Csv),
    };
    super::print_stdout(&text)?;
    Ok(Status::Ok)
}
