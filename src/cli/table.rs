//! `ra6d table`: eval JSON summaries → the paper's tables.

use super::{Status, Ui};
use anyhow::Context;
use ra6d::metrics::eval::EvalSummary;
use ra6d::report::{self, TableFormat, TableKind};
use std::io::Read;
use std::path::PathBuf;

/// Render eval JSON summaries (from `ra6d eval --format json`) as the paper's tables.
///
/// Reads the files given (or stdin when none or `-`): any sequence of summary objects or
/// arrays of them. Labels come from each summary's sidecar metadata: `method` (else the
/// predictions file name), `condition`, `variant` flags (ablation) and `timing_ms`
/// (timing).
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// Eval JSON files; stdin when none or `-`.
    files: Vec<PathBuf>,
    /// Which table.
    #[arg(long, value_enum, default_value_t = Kind::Comparison)]
    kind: Kind,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Markdown)]
    format: Format,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Kind {
    /// Rows method × condition, columns objects + mean (accuracy %).
    Comparison,
    /// ✓/– per variant flag, mean accuracy %.
    Ablation,
    /// Per-stage milliseconds.
    Timing,
    /// The BOP Challenge's per-dataset table: AR, AR_VSD, AR_MSSD, AR_MSPD, time per
    /// image (from `ra6d eval --metrics vsd,mssd,mspd --format json`).
    Bop,
    /// Per method × condition: instances, accuracy %, AUC %, mean error (mm), instances
    /// without an estimate.
    Summary,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Format {
    Markdown,
    Latex,
    Csv,
    /// Aligned columns for a terminal (`text` is accepted too).
    #[value(alias = "text")]
    Table,
}

fn parse_summaries(text: &str, source: &str) -> anyhow::Result<Vec<EvalSummary>> {
    let mut out = Vec::new();
    let stream = serde_json::Deserializer::from_str(text).into_iter::<serde_json::Value>();
    for (k, v) in stream.enumerate() {
        let v = v.with_context(|| format!("{source}: not valid JSON"))?;
        let items = match v {
            serde_json::Value::Array(a) => a,
            other => vec![other],
        };
        for item in items {
            let s: EvalSummary = serde_json::from_value(item).with_context(|| {
                format!(
                    "{source}: value {}: not an eval summary (from `ra6d eval --format json`)",
                    k + 1
                )
            })?;
            out.push(s);
        }
    }
    Ok(out)
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let mut summaries = Vec::new();
    let stdin_only = args.files.is_empty();
    let mut sources: Vec<PathBuf> = args.files.clone();
    if stdin_only {
        sources.push(PathBuf::from("-"));
    }
    for src in &sources {
        let (text, name) = if src.as_os_str() == "-" {
            let mut s = String::new();
            std::io::stdin()
                .read_to_string(&mut s)
                .context("reading stdin")?;
            (s, "<stdin>".to_string())
        } else {
            let s = std::fs::read_to_string(src).with_context(|| format!("{}", src.display()))?;
            (s, src.display().to_string())
        };
        summaries.extend(parse_summaries(&text, &name)?);
    }
    if summaries.is_empty() {
        anyhow::bail!("no eval summaries read (pipe `ra6d eval --format json` into `ra6d table`)");
    }
    let kind = match args.kind {
        Kind::Comparison => TableKind::Comparison,
        Kind::Ablation => TableKind::Ablation,
        Kind::Timing => TableKind::Timing,
        Kind::Summary => TableKind::Summary,
        Kind::Bop => TableKind::Bop,
    };
    let format = match args.format {
        Format::Markdown => TableFormat::Markdown,
        Format::Latex => TableFormat::Latex,
        Format::Csv => TableFormat::Csv,
        Format::Table => TableFormat::Text,
    };
    if kind == TableKind::Timing {
        for p in report::without_timing(&summaries) {
            ui.warn(format!(
                "{p}: its predictions carry no per-stage timing (no `timing_ms` in the sidecar): shown as –"
            ));
        }
    }
    if kind == TableKind::Bop {
        for p in report::without_bop(&summaries) {
            ui.warn(format!(
                "{p}: no BOP scores in its summary (score it with `ra6d eval --metrics vsd,mssd,mspd`): shown as –"
            ));
        }
    }
    super::print_stdout(&report::build(kind, &summaries).render(format))?;
    Ok(Status::Ok)
}
