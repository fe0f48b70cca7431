//! `ra6d merge`: the shards of one `infer` or `refine` run combined into its results CSV.

use super::{Status, Ui};
use ra6d::dataset::results::{self, RotationCheck, Sidecar};
use ra6d::dataset::shards::{self, Part};
use std::path::PathBuf;

/// Combine the N shards of one `infer --shard I/N` or `refine --shard I/N` run into the
/// one-run BOP results CSV and sidecar.
///
/// Every shard must be given once, and their sidecars must agree in everything but the
/// counts a shard keeps for itself (frames, timings, refinement counts), which are summed
/// or weighted by frames. Rows come out in (scene, image) order, as one run writes them;
/// the poses are the same as one run's (each frame's point draw is seeded by the frame),
/// only the measured times differ. `ra6d eval` has its own `--partial` / `--merge` for a
/// scoring spread over machines.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// The shards' results CSVs (each with its sidecar `<file>.json`).
    #[arg(value_name = "PART.csv", required = true)]
    parts: Vec<PathBuf>,
    /// The merged results CSV to write (and its sidecar).
    #[arg(long, value_name = "OUT.csv")]
    out: PathBuf,
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    if args.parts.iter().any(|q| q == &args.out) {
        anyhow::bail!(ra6d::Error::Usage(format!(
            "--out {}: is one of the parts",
            args.out.display()
        )));
    }
    let mut parts = Vec::new();
    for p in &args.parts {
        let set = results::read_estimates(p, RotationCheck::Strict)?;
        let sidecar = Sidecar::read(p)?.ok_or_else(|| {
            ra6d::Error::invalid(
                results::sidecar_path(p),
                "file",
                "missing: a shard's sidecar records which part it is",
            )
        })?;
        parts.push(Part {
            path: p.clone(),
            estimates: set.estimates,
            sidecar,
        });
    }
    let n = parts.len();
    let (rows, sidecar) = shards::merge(parts)?;
    if let Some(d) = args.out.parent() {
        if !d.as_os_str().is_empty() {
            std::fs::create_dir_all(d)?;
        }
    }
    results::write_estimates(&args.out, &rows)?;
    sidecar.write(&args.out)?;
    ui.info(format!(
        "{}: {} estimates from {n} shards",
        args.out.display(),
        rows.len()
    ));
    println!("{}", args.out.display());
    Ok(Status::Ok)
}
