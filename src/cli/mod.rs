//! Command-line interface: the `Cli` definition, one module per subcommand, progress
//! bars and output helpers. Data goes to stdout; logs, warnings and progress to stderr.

mod agp;
mod complete_depth;
mod composite;
mod correlate;
mod dehaze;
mod demo;
mod eval;
mod experiment;
mod fog;
mod infer;
mod inspect;
mod keypoints;
mod merge;
mod progress;
mod quality;
mod refine;
mod render;
mod select;
mod sheet;
mod synth;
mod table;
mod train;
mod train_dehaze;
mod train_fill;
mod validate;

use clap::{Parser, Subcommand};
use std::io::Write;

/// What a successful run reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Status {
    /// Everything passed.
    Ok = 0,
    /// The run completed but a check failed.
    Failed = 1,
}

/// ra6d — robust 6D object pose estimation in aerosol environments (RA6D).
///
/// Exit status: 0 success, 1 the run completed but a check failed (validate found
/// problems), 2 bad usage, bad input or a runtime error. Data goes to stdout; logs,
/// warnings and progress to stderr.
#[derive(Debug, Parser)]
#[command(name = "ra6d", version, about, long_about, max_term_width = 100)]
pub struct Cli {
    /// Print nothing on stderr but errors.
    #[arg(short, long, global = true)]
    quiet: bool,
    /// Print more detail on stderr.
    #[arg(short, long, global = true, conflicts_with = "quiet")]
    verbose: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the whole pipeline on the shipped sample data (dehaze → AGP → infer → eval → table).
    Demo(demo::Args),
    /// Check a dataset: frames, sizes, bit depths, intrinsics, poses, meshes, diameters.
    Validate(validate::Args),
    /// Score BOP results CSVs with ADD / ADD-S against the ground truth.
    Eval(eval::Args),
    /// Run a study plan (TOML) of ra6d commands, resuming: each step's output is keyed by its inputs.
    Experiment(experiment::Args),
    /// Render eval JSON summaries as the paper's tables (comparison, ablation, timing).
    Table(table::Args),
    /// Describe dataset files (PNG, depth, EXR, PLY, OBJ) and check them.
    Inspect(inspect::Args),
    /// Generate a paired clean/aerosol RGB-D benchmark with exact ground truth.
    Synth(synth::Args),
    /// Put synthetic steam on a real (plain BOP) dataset, writing the paired layout.
    Fog(fog::Args),
    /// Paste training objects onto cluttered frames, z-tested (FFB6D's fused images).
    Composite(composite::Args),
    /// Draw a contact sheet of frames (clean vs aerosol RGB, depth, optical depth).
    Sheet(sheet::Args),
    /// Restored images and attention maps (network, DCP, CAP or the pair target).
    Dehaze(dehaze::Args),
    /// Complete the aerosol depth (IP-Basic, or a fill guided by the restored RGB).
    CompleteDepth(complete_depth::Args),
    /// FFB6D's farthest-point keypoints of every object (models/keypoints.json).
    Keypoints(keypoints::Args),
    /// Train the pose network: a teacher on clean frames, or a student distilled from it.
    Train(train::Args),
    /// Estimate poses with a trained pose model (writes a BOP results CSV + sidecar).
    Infer(infer::Args),
    /// Train the SCANet-style dehazing network on a split's clean/aerosol pairs.
    TrainDehaze(train_dehaze::Args),
    /// Train RA6D's depth hole filler (a learned correction to push-pull interpolation).
    TrainFill(train_fill::Args),
    /// Spearman correlation between attention and depth error (the paper's Fig. 2).
    Correlate(correlate::Args),
    /// Attention-Guided Point clouds (10-D) and their clean twins (9-D), as PLY.
    Agp(agp::Args),
    /// PSNR / SSIM of restored (or raw aerosol) images against the clean ones.
    Quality(quality::Args),
    /// Refine pose estimates against the depth (robust ICP, weighted by 1 − attention).
    Refine(refine::Args),
    /// Combine the shards (`--shard I/N`) of one infer or refine run into its results CSV.
    Merge(merge::Args),
    /// Draw estimated and ground-truth poses over the RGB, with the attention map beside it.
    Render(render::Args),
}

/// How chatty stderr is; handed to every subcommand.
#[derive(Debug, Clone, Copy)]
pub struct Ui {
    quiet: bool,
    verbose: bool,
}

impl Ui {
    /// An informational line on stderr (hidden with `-q`).
    pub fn info(&self, msg: impl std::fmt::Display) {
        if !self.quiet {
            eprintln!("{msg}");
        }
    }

    /// A detail line on stderr (only with `-v`).
    pub fn detail(&self, msg: impl std::fmt::Display) {
        if self.verbose {
            eprintln!("{msg}");
        }
    }

    /// A warning on stderr (hidden with `-q`).
    pub fn warn(&self, msg: impl std::fmt::Display) {
        if !self.quiet {
            eprintln!("warning: {msg}");
        }
    }

    /// A progress reporter for library loops (a bar on a terminal, else nothing).
    pub fn progress(&self) -> progress::Bar {
        progress::Bar::new(!self.quiet)
    }
}

/// Parses the command line. Negative numbers are taken as values (so that `--frames -1`
/// is refused by the flag's range, not as an unknown flag `-1`).
pub fn parse() -> Result<Cli, clap::Error> {
    use clap::{CommandFactory, FromArgMatches};
    let cmd = Cli::command().mut_subcommands(|c| c.allow_negative_numbers(true));
    Cli::from_arg_matches(&cmd.try_get_matches()?)
}

/// Value ranges of numeric flags, one message for all: "expected RANGE, got VALUE"
/// (clap puts the flag in front).
pub mod range {
    /// A whole number ≥ `min`.
    pub fn at_least(min: usize) -> impl Fn(&str) -> Result<usize, String> + Clone + Send + Sync {
        move |s: &str| match s.trim().parse::<i128>() {
            Ok(v) if v >= min as i128 && v <= usize::MAX as i128 => Ok(v as usize),
            _ => Err(format!("expected a whole number ≥ {min}, got {s}")),
        }
    }

    /// A whole number ≥ `min`, as u32.
    pub fn at_least_u32(min: u32) -> impl Fn(&str) -> Result<u32, String> + Clone + Send + Sync {
        move |s: &str| match s.trim().parse::<i128>() {
            Ok(v) if v >= i128::from(min) && v <= i128::from(u32::MAX) => Ok(v as u32),
            _ => Err(format!("expected a whole number ≥ {min}, got {s}")),
        }
    }

    /// A whole number ≥ `min`, as u64.
    pub fn at_least_u64(min: u64) -> impl Fn(&str) -> Result<u64, String> + Clone + Send + Sync {
        move |s: &str| match s.trim().parse::<i128>() {
            Ok(v) if v >= i128::from(min) && v <= i128::from(u64::MAX) => Ok(v as u64),
            _ => Err(format!("expected a whole number ≥ {min}, got {s}")),
        }
    }

    /// The size of a global rotation search: 0 (none), 12, 24 or 60.
    pub fn hypotheses(s: &str) -> Result<usize, String> {
        match s.trim() {
            "0" => Ok(0),
            "12" => Ok(12),
            "24" => Ok(24),
            "60" => Ok(60),
            _ => Err(format!("expected 0, 12, 24 or 60, got {s}")),
        }
    }

    /// A number > 0.
    pub fn positive(s: &str) -> Result<f64, String> {
        match s.trim().parse::<f64>() {
            Ok(v) if v > 0.0 && v.is_finite() => Ok(v),
            _ => Err(format!("expected a number > 0, got {s}")),
        }
    }

    /// A number ≥ 0.
    pub fn non_negative(s: &str) -> Result<f64, String> {
        match s.trim().parse::<f64>() {
            Ok(v) if v >= 0.0 && v.is_finite() => Ok(v),
            _ => Err(format!("expected a number ≥ 0, got {s}")),
        }
    }

    /// A number in (0, 1].
    pub fn share(s: &str) -> Result<f64, String> {
        match s.trim().parse::<f64>() {
            Ok(v) if v > 0.0 && v <= 1.0 => Ok(v),
            _ => Err(format!("expected a number in (0, 1], got {s}")),
        }
    }

    /// A number in [0, 1].
    pub fn fraction(s: &str) -> Result<f64, String> {
        match s.trim().parse::<f64>() {
            Ok(v) if (0.0..=1.0).contains(&v) => Ok(v),
            _ => Err(format!("expected a number in [0, 1], got {s}")),
        }
    }
}

/// The command-line flag of a library setting (a configuration field): `distill_top` is
/// `--distill-top`; the few whose flag is named otherwise are listed.
pub fn flag_of(setting: &str) -> String {
    let flag = match setting {
        "steps_per_epoch" => "steps",
        "no_kp_loss" => "no-kp-loss",
        other => other,
    };
    format!("--{}", flag.replace('_', "-"))
}

/// Runs the parsed command.
pub fn run(cli: Cli) -> anyhow::Result<Status> {
    let ui = Ui {
        quiet: cli.quiet,
        verbose: cli.verbose,
    };
    match cli.command {
        Command::Demo(a) => demo::run(a, ui),
        Command::Validate(a) => validate::run(a, ui),
        Command::Eval(a) => eval::run(a, ui),
        Command::Experiment(a) => experiment::run(a, ui),
        Command::Table(a) => table::run(a, ui),
        Command::Inspect(a) => inspect::run(a, ui),
        Command::Keypoints(a) => keypoints::run(a, ui),
        Command::Synth(a) => synth::run(a, ui),
        Command::Fog(a) => fog::run(a, ui),
        Command::Composite(a) => composite::run(a, ui),
        Command::Sheet(a) => sheet::run(a, ui),
        Command::Dehaze(a) => dehaze::run(a, ui),
        Command::CompleteDepth(a) => complete_depth::run(a, ui),
        Command::Train(a) => train::run(a, ui),
        Command::Infer(a) => infer::run(a, ui),
        Command::TrainDehaze(a) => train_dehaze::run(a, ui),
        Command::TrainFill(a) => train_fill::run(a, ui),
        Command::Correlate(a) => correlate::run(a, ui),
        Command::Agp(a) => agp::run(a, ui),
        Command::Quality(a) => quality::run(a, ui),
        Command::Refine(a) => refine::run(a, ui),
        Command::Merge(a) => merge::run(a, ui),
        Command::Render(a) => render::run(a, ui),
    }
}

/// The end of a per-frame batch command: each failed frame's error, one summary line
/// (`DATASET: N <done>, K kept, F failed, in S s`), and exit 2 when any frame failed.
pub fn finish_batch(
    ui: Ui,
    dataset: &std::path::Path,
    done: &str,
    rep: &ra6d::batch::BatchReport,
    t0: std::time::Instant,
) -> anyhow::Result<Status> {
    for e in &rep.failed {
        eprintln!("error: {e}");
    }
    ui.info(format!(
        "{}: {} {done}, {} kept, {} failed, in {:.1} s",
        dataset.display(),
        rep.done,
        rep.kept,
        rep.failed.len(),
        t0.elapsed().as_secs_f64()
    ));
    if rep.failed.is_empty() {
        Ok(Status::Ok)
    } else {
        anyhow::bail!("{} frame(s) failed", rep.failed.len())
    }
}

/// Whether an error is a closed stdout pipe (`ra6d … | head`), which exits 0.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// Writes `text` to stdout in one go.
pub fn print_stdout(text: &str) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())?;
    out.flush()?;
    Ok(())
}

/// The error and its causes on one line, leaving out a cause whose text the message
/// before it already contains (library errors embed their source's text).
pub fn error_message(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = match cause.downcast_ref::<ra6d::Error>() {
            Some(ra6d::Error::Setting { setting, message }) => {
                format!("{}: {message}", flag_of(setting))
            }
            _ => cause.to_string(),
        };
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_are_shown_as_their_flags() {
        assert_eq!(flag_of("distill_top"), "--distill-top");
        assert_eq!(flag_of("steps_per_epoch"), "--steps");
        let e = anyhow::Error::new(ra6d::Error::setting("seg_balance", "expected [0, 1]"));
        assert_eq!(error_message(&e), "--seg-balance: expected [0, 1]");
        // a setting error under context keeps the context and shows the flag
        let e = e.context("training");
        assert_eq!(
            error_message(&e),
            "training: --seg-balance: expected [0, 1]"
        );
    }
}
