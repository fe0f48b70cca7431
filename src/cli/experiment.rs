//! `ra6d experiment`: runs a study plan (`ra6d::experiment`), skipping what is done.

use super::{Status, Ui};
use anyhow::Context;
use ra6d::experiment::{Plan, StepRecord, StepState, SCHEMA_VERSION};
use std::collections::BTreeSet;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::mpsc;
use std::time::Instant;

/// Run a study from a plan: a TOML list of ra6d commands (steps) whose outputs are kept
/// under `OUT/steps/ID-KEY/`, keyed by each step's command and by the keys of the steps
/// it reads.
///
/// A rerun skips every step that is done and reruns what changed (and everything
/// downstream of it); an interrupted step runs again in its folder (`synth` and
/// `train --resume` continue where they stopped). Each step's stderr goes to
/// `OUT/logs/ID.log`; files a step publishes are copied to `OUT/` (tables, eval JSON).
/// One progress line per step on stderr, with its wall time and the plan's estimate of
/// what is left; a summary per step on stdout, and in `OUT/experiment.json`.
///
/// Plan format: docs/experiments.md; examples: docs/plans/.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// The plan file.
    plan: PathBuf,
    /// The experiment folder (steps, logs, published results).
    #[arg(long)]
    out: PathBuf,
    /// Print the steps, what is already done, and their commands; run nothing.
    #[arg(long)]
    dry_run: bool,
    /// Steps run at once (independent steps only). On 2 cores two trainings at once
    /// take about as long as one.
    #[arg(long, default_value_t = 1, value_parser = super::range::at_least(1))]
    jobs: usize,
    /// Run this step again from scratch, and every step downstream of it (repeatable).
    #[arg(long, value_name = "ID")]
    force: Vec<String>,
    /// Output format of the summary (and of --dry-run's list).
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Format {
    /// Aligned text (`text` is accepted too).
    #[value(alias = "text")]
    Table,
    Json,
}

/// What happened to a step in this run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Outcome {
    UpToDate,
    Ran,
    Failed,
    NotRun,
}

impl Outcome {
    fn word(self) -> &'static str {
        match self {
            Outcome::UpToDate => "up to date",
            Outcome::Ran => "ran",
            Outcome::Failed => "failed",
            Outcome::NotRun => "not run",
        }
    }
}

/// An argument as a shell would need it.
fn shell_quote(a: &str) -> String {
    let safe = !a.is_empty()
        && a.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_./:=,+-@%".contains(c));
    if safe {
        a.to_string()
    } else {
        format!("'{}'", a.replace('\'', "'\\''"))
    }
}

fn command_line(argv: &[String]) -> String {
    std::iter::once("ra6d".to_string())
        .chain(argv.iter().map(|a| shell_quote(a)))
        .collect::<Vec<_>>()
        .join(" ")
}

/// `1h02m`, `4m05s`, `12.3s`.
pub fn duration(s: f64) -> String {
    // an empty sum of f64 is −0.0, which would print as "-0.0s"
    let s = s + 0.0;
    if s < 60.0 {
        format!("{s:.1}s")
    } else if s < 3600.0 {
        format!("{}m{:02}s", (s / 60.0) as u64, (s as u64) % 60)
    } else {
        format!("{}h{:02}m", (s / 3600.0) as u64, ((s as u64) / 60) % 60)
    }
}

fn unix_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

/// The last non-empty line of a log (the failed command's error).
fn last_line(log: &Path) -> String {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("")
        .to_string()
}

/// Copies a step's published files into the experiment folder (only when they differ).
fn publish(plan: &Plan, out: &Path, i: usize) -> anyhow::Result<()> {
    let dir = plan.step_dir(out, i);
    for (dest, src) in &plan.steps[i].publish {
        let from = dir.join(src);
        let bytes = std::fs::read(&from).with_context(|| {
            format!(
                "step {}: publish: {} (the step did not write it)",
                plan.steps[i].id,
                from.display()
            )
        })?;
        let to = out.join(dest);
        if std::fs::read(&to).ok().as_deref() != Some(bytes.as_slice()) {
            ra6d::io::write_bytes_atomic(&to, &bytes)?;
        }
    }
    Ok(())
}

/// A step started: its child process's result comes back on the channel.
struct Started {
    log: PathBuf,
    t0: Instant,
}

fn start_step(
    plan: &Plan,
    out: &Path,
    i: usize,
    exe: &Path,
    tx: &mpsc::Sender<(usize, std::io::Result<std::process::ExitStatus>)>,
) -> anyhow::Result<Started> {
    let step = &plan.steps[i];
    let dir = plan.step_dir(out, i);
    std::fs::create_dir_all(&dir).with_context(|| dir.display().to_string())?;
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| logs.display().to_string())?;
    let log_path = logs.join(format!("{}.log", step.id));
    let mut log =
        std::fs::File::create(&log_path).with_context(|| log_path.display().to_string())?;
    let argv = plan.argv(out, i);
    writeln!(log, "# {}", command_line(&argv))?;
    let stdout = match &step.stdout {
        Some(name) => {
            let tmp = capture_tmp(&dir, name);
            if let Some(p) = tmp.parent() {
                std::fs::create_dir_all(p)?;
            }
            Stdio::from(std::fs::File::create(&tmp).with_context(|| tmp.display().to_string())?)
        }
        None => Stdio::from(log.try_clone()?),
    };
    let mut child = std::process::Command::new(exe)
        .args(&argv)
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(Stdio::from(log))
        .spawn()
        .with_context(|| format!("step {}: starting {}", step.id, exe.display()))?;
    let tx = tx.clone();
    std::thread::spawn(move || {
        let r = child.wait();
        let _ = tx.send((i, r));
    });
    Ok(Started {
        log: log_path,
        t0: Instant::now(),
    })
}

/// Where a step's stdout is collected until it succeeds.
fn capture_tmp(dir: &Path, name: &str) -> PathBuf {
    let target = dir.join(name);
    let file = target
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default();
    target.with_file_name(format!("{}stdout-{file}", ra6d::io::TMP_PREFIX))
}

/// Finishes a step that exited 0: its stdout under its name, its published files, its
/// record (last, so that a step counts as done only with all of it).
fn finish_step(plan: &Plan, out: &Path, i: usize, elapsed_s: f64) -> anyhow::Result<()> {
    let step = &plan.steps[i];
    let dir = plan.step_dir(out, i);
    if let Some(name) = &step.stdout {
        let tmp = capture_tmp(&dir, name);
        std::fs::rename(&tmp, dir.join(name))
            .with_context(|| format!("step {}: {}", step.id, tmp.display()))?;
    }
    publish(plan, out, i)?;
    let rec = StepRecord {
        schema_version: SCHEMA_VERSION,
        id: step.id.clone(),
        key: step.key.clone(),
        argv: plan.argv(out, i),
        elapsed_s,
        finished_unix: unix_now(),
    };
    let json = serde_json::to_string_pretty(&rec)? + "\n";
    ra6d::io::write_bytes_atomic(&plan.record_path(out, i), json.as_bytes())?;
    Ok(())
}

fn check_commands(plan: &Plan) -> anyhow::Result<()> {
    use clap::CommandFactory;
    let cli = super::Cli::command();
    for k in 0..plan.steps.len() {
        let name = plan.argv(Path::new("."), k).remove(0);
        if cli.find_subcommand(&name).is_none() {
            anyhow::bail!(
                "{}: step[{}].run: `{name}` is not a ra6d command",
                plan.path.display(),
                k + 1
            );
        }
    }
    Ok(())
}

#[derive(serde::Serialize)]
struct StepSummary<'a> {
    id: &'a str,
    key: &'a str,
    dir: String,
    state: &'a str,
    elapsed_s: Option<f64>,
    estimate_s: Option<f64>,
    note: Option<&'a str>,
    command: String,
}

/// One summary row per step; `state` gives each step's word and wall time.
fn summary_rows<'a>(
    plan: &'a Plan,
    out: &Path,
    state: impl Fn(usize) -> (&'a str, Option<f64>),
) -> Vec<StepSummary<'a>> {
    plan.steps
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let (word, elapsed_s) = state(i);
            StepSummary {
                id: &s.id,
                key: &s.key,
                dir: plan.step_dir(out, i).display().to_string(),
                state: word,
                elapsed_s,
                estimate_s: s.estimate_s,
                note: s.note.as_deref(),
                command: command_line(&plan.argv(out, i)),
            }
        })
        .collect()
}

fn print_list(plan: &Plan, rows: &[StepSummary<'_>], format: Format) -> anyhow::Result<()> {
    let text = match format {
        Format::Json => {
            let v = serde_json::json!({
                "schema_version": SCHEMA_VERSION,
                "plan": plan.path.display().to_string(),
                "steps": rows,
            });
            serde_json::to_string_pretty(&v)? + "\n"
        }
        Format::Table => {
            let w = rows
                .iter()
                .map(|r| r.id.chars().count())
                .max()
                .unwrap_or(4)
                .max(4);
            let mut s = format!(
                "{:>3}  {:<w$}  {:<10}  {:>8}  {:>8}\n",
                "#", "step", "state", "time", "estimate"
            );
            for (k, r) in rows.iter().enumerate() {
                s += &format!(
                    "{:>3}  {:<w$}  {:<10}  {:>8}  {:>8}\n",
                    k + 1,
                    r.id,
                    r.state,
                    r.elapsed_s.map(duration).unwrap_or_else(|| "–".into()),
                    r.estimate_s.map(duration).unwrap_or_else(|| "–".into()),
                );
            }
            s
        }
    };
    super::print_stdout(&text)
}

fn print_dry_run(
    plan: &Plan,
    out: &Path,
    forced: &BTreeSet<usize>,
    format: Format,
) -> anyhow::Result<()> {
    let states: Vec<StepState> = (0..plan.steps.len()).map(|i| plan.state(out, i)).collect();
    let rows = summary_rows(plan, out, |i| {
        let word = if forced.contains(&i) {
            "forced"
        } else {
            states[i].word()
        };
        let elapsed = match &states[i] {
            StepState::Done(r) => Some(r.elapsed_s),
            _ => None,
        };
        (word, elapsed)
    });
    if format == Format::Json {
        return print_list(plan, &rows, format);
    }
    let mut s = String::new();
    if !plan.description.is_empty() {
        s += &format!("{}\n\n", plan.description.trim());
    }
    for (k, r) in rows.iter().enumerate() {
        let time = match r.elapsed_s {
            Some(e) => format!(" in {}", duration(e)),
            None => String::new(),
        };
        let est = r
            .estimate_s
            .map(|e| format!(", estimate {}", duration(e)))
            .unwrap_or_default();
        s += &format!(
            "{:>3}. {} — {}{time}{est}\n     {}\n",
            k + 1,
            r.id,
            r.state,
            r.command
        );
        if let Some(n) = r.note {
            s += &format!("     note: {n}\n");
        }
    }
    let todo = rows.iter().filter(|r| r.state != "done").count();
    let left: f64 = rows
        .iter()
        .filter(|r| r.state != "done")
        .filter_map(|r| r.estimate_s)
        .sum();
    let unknown = rows
        .iter()
        .filter(|r| r.state != "done" && r.estimate_s.is_none())
        .count();
    let without = if unknown > 0 {
        format!(", and {unknown} without an estimate")
    } else {
        String::new()
    };
    s += &format!(
        "\n{} of {} steps done; {todo} to run (estimated {}{without})\n",
        rows.len() - todo,
        rows.len(),
        duration(left)
    );
    super::print_stdout(&s)
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let plan = Plan::load(&args.plan)?;
    check_commands(&plan)?;
    let mut forced = BTreeSet::new();
    for id in &args.force {
        let i = plan
            .find(id)
            .ok_or_else(|| anyhow::anyhow!("--force: no step `{id}` in {}", args.plan.display()))?;
        forced.extend(plan.downstream(i));
    }
    let out = args.out.clone();
    if args.dry_run {
        print_dry_run(&plan, &out, &forced, args.format)?;
        return Ok(Status::Ok);
    }
    std::fs::create_dir_all(&out).with_context(|| out.display().to_string())?;
    let plan_text = std::fs::read(&args.plan).with_context(|| args.plan.display().to_string())?;
    ra6d::io::write_bytes_atomic(&out.join("plan.toml"), &plan_text)?;
    let exe = std::env::current_exe().context("finding the ra6d executable")?;
    let n = plan.steps.len();
    for &i in &forced {
        let _ = std::fs::remove_file(plan.record_path(&out, i));
        let dir = plan.step_dir(&out, i);
        if dir.exists() {
            std::fs::remove_dir_all(&dir).with_context(|| dir.display().to_string())?;
        }
    }
    let mut outcome: Vec<Option<Outcome>> = vec![None; n];
    let mut elapsed: Vec<Option<f64>> = vec![None; n];
    let mut running: Vec<Option<Started>> = (0..n).map(|_| None).collect();
    let (tx, rx) = mpsc::channel();
    let t_plan = Instant::now();
    let mut failure: Option<String> = None;
    // the measured/estimated ratio of the steps run so far, for the time left
    let (mut ran_s, mut ran_est) = (0.0f64, 0.0f64);
    loop {
        // settle every step whose inputs are settled, start what may start
        let mut progressed = true;
        while progressed {
            progressed = false;
            for i in 0..n {
                if outcome[i].is_some() || running[i].is_some() {
                    continue;
                }
                let deps = &plan.steps[i].deps;
                if deps
                    .iter()
                    .any(|&d| matches!(outcome[d], Some(Outcome::Failed) | Some(Outcome::NotRun)))
                    || (failure.is_some() && deps.iter().all(|&d| outcome[d].is_some()))
                {
                    outcome[i] = Some(Outcome::NotRun);
                    progressed = true;
                    continue;
                }
                if !deps
                    .iter()
                    .all(|&d| matches!(outcome[d], Some(Outcome::UpToDate) | Some(Outcome::Ran)))
                {
                    continue;
                }
                let state = plan.state(&out, i);
                if let StepState::Done(rec) = &state {
                    publish(&plan, &out, i)?;
                    ui.info(format!(
                        "[{}/{n}] {}: up to date ({} when it ran)",
                        i + 1,
                        plan.steps[i].id,
                        duration(rec.elapsed_s)
                    ));
                    elapsed[i] = Some(rec.elapsed_s);
                    outcome[i] = Some(Outcome::UpToDate);
                    progressed = true;
                    continue;
                }
                if failure.is_some() || running.iter().filter(|r| r.is_some()).count() >= args.jobs
                {
                    continue;
                }
                let partial = matches!(state, StepState::Partial);
                let est = plan.steps[i]
                    .estimate_s
                    .map(|e| format!(", estimate {}", duration(e)))
                    .unwrap_or_default();
                ui.info(format!(
                    "[{}/{n}] {}: {}{est}",
                    i + 1,
                    plan.steps[i].id,
                    if partial { "resuming" } else { "running" }
                ));
                ui.detail(format!("  {}", command_line(&plan.argv(&out, i))));
                running[i] = Some(start_step(&plan, &out, i, &exe, &tx)?);
                progressed = true;
            }
        }
        if running.iter().all(|r| r.is_none()) {
            break;
        }
        let (i, status) = rx.recv().context("waiting for a step")?;
        let started = running[i].take().context("a step finished twice")?;
        let secs = started.t0.elapsed().as_secs_f64();
        let ok = matches!(&status, Ok(s) if s.success());
        let done = ok
            && finish_step(&plan, &out, i, secs)
                .map_err(|e| failure = Some(super::error_message(&e)))
                .is_ok();
        elapsed[i] = Some(secs);
        if done {
            outcome[i] = Some(Outcome::Ran);
            if let Some(e) = plan.steps[i].estimate_s {
                ran_s += secs;
                ran_est += e;
            }
            let ratio = if ran_est > 0.0 {
                (ran_s / ran_est).clamp(0.25, 4.0)
            } else {
                1.0
            };
            let left: f64 = (0..n)
                .filter(|&j| outcome[j].is_none())
                .filter_map(|j| plan.steps[j].estimate_s)
                .fold(0.0, |a, e| a + e)
                * ratio;
            ui.info(format!(
                "[{}/{n}] {}: done in {} (plan {} elapsed, about {} of steps left)",
                i + 1,
                plan.steps[i].id,
                duration(secs),
                duration(t_plan.elapsed().as_secs_f64()),
                duration(left)
            ));
        } else {
            outcome[i] = Some(Outcome::Failed);
            if failure.is_none() {
                let why = match &status {
                    Ok(s) => match s.code() {
                        Some(c) => format!("exit status {c}"),
                        None => "killed by a signal".into(),
                    },
                    Err(e) => e.to_string(),
                };
                failure = Some(format!(
                    "step {} failed ({why}): {} — log: {}",
                    plan.steps[i].id,
                    last_line(&started.log),
                    started.log.display()
                ));
            }
            ui.warn(format!("[{}/{n}] {}: failed", i + 1, plan.steps[i].id));
        }
    }
    let rows = summary_rows(&plan, &out, |i| {
        (outcome[i].unwrap_or(Outcome::NotRun).word(), elapsed[i])
    });
    let summary = serde_json::json!({
        "schema_version": SCHEMA_VERSION,
        "plan": args.plan.display().to_string(),
        "finished": failure.is_none(),
        "wall_s": t_plan.elapsed().as_secs_f64(),
        "steps": rows,
    });
    ra6d::io::write_bytes_atomic(
        &out.join("experiment.json"),
        (serde_json::to_string_pretty(&summary)? + "\n").as_bytes(),
    )?;
    print_list(&plan, &rows, args.format)?;
    if let Some(f) = failure {
        anyhow::bail!(f);
    }
    let ran = outcome.iter().filter(|o| **o == Some(Outcome::Ran)).count();
    ui.info(format!(
        "{}: {ran} step(s) ran, {} up to date, in {}",
        out.display(),
        n - ran,
        duration(t_plan.elapsed().as_secs_f64())
    ));
    Ok(Status::Ok)
}

#[cfg(test)]
mod tests {
    use super::duration;

    #[test]
    fn durations_read_as_people_write_them() {
        assert_eq!(duration(12.34), "12.3s");
        assert_eq!(duration(245.0), "4m05s");
        assert_eq!(duration(3720.0), "1h02m");
        // what is left of a finished plan: an empty sum, −0.0 in f64
        assert_eq!(duration(std::iter::empty::<f64>().sum()), "0.0s");
    }
}
