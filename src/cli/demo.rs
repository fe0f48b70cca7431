//! `ra6d demo`: the whole pipeline on the shipped `sample_data/`.

use super::{Status, Ui};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Run the whole RA6D pipeline on the shipped sample data, writing only into --out:
/// render a test split with the shipped objects (or copy the shipped one), dehaze it (restored RGB + attention maps), build the AGP files,
/// estimate poses with the shipped teacher (clean frames), RA6D student and FFB6D
/// baseline (aerosol frames), score them (ADD(-S) < 0.1 d), draw the poses, and print
/// per model its accuracy, AUC and mean error, the per-object comparison and the timing
/// tables. Every step is an ordinary `ra6d` command, echoed on
/// stderr so that it can be rerun by hand.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// The sample data (a dataset with models/teacher, models/ra6d and, optionally,
    /// models/ffb6d-aerosol); default `./sample_data`, else the `sample_data/` of the
    /// source tree this executable was built from (so that `ra6d demo` runs anywhere).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Output folder (created; the sample data is never written to).
    #[arg(long, default_value = "ra6d-demo")]
    out: PathBuf,
    /// Test frames per object, rendered by `ra6d synth --splits test --seed 1218`
    /// (cluttered scenes from a seed no shipped model was trained or tuned on), so that the
    /// accuracies are more than 0 or 100 %; 0 scores the shipped `sample_data/test` (one
    /// frame per object) instead.
    #[arg(long, default_value_t = 4)]
    frames: usize,
}

/// The seed of the demo's rendered test split (not one any shipped model was tuned on).
const DEMO_SEED: u64 = 1218;

fn copy_tree(from: &Path, to: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(to)?;
    for e in std::fs::read_dir(from)? {
        let e = e?;
        let p = e.path();
        let dest = to.join(e.file_name());
        if e.file_type()?.is_dir() {
            copy_tree(&p, &dest)?;
        } else {
            std::fs::copy(&p, &dest).map_err(|err| anyhow::anyhow!("{}: {err}", p.display()))?;
        }
    }
    Ok(())
}

/// Runs `ra6d ARGS…` (this executable); returns its stdout.
fn step(ui: &Ui, args: &[String]) -> anyhow::Result<String> {
    ui.info(format!("$ ra6d {}", args.join(" ")));
    let exe = std::env::current_exe()?;
    let mut cmd = Command::new(exe);
    cmd.args(args).arg("--quiet");
    let out = cmd.output()?;
    if !out.status.success() {
        anyhow::bail!(
            "`ra6d {}` failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// The sample data to use: `--data`, `./sample_data`, or the source tree's.
fn sample_data(given: Option<&Path>) -> PathBuf {
    if let Some(d) = given {
        return d.to_path_buf();
    }
    let here = PathBuf::from("sample_data");
    if here.join("models").is_dir() {
        return here;
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_data");
    if built.join("models").is_dir() {
        built
    } else {
        here
    }
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let t0 = std::time::Instant::now();
    let src_data = sample_data(args.data.as_deref());
    let models = src_data.join("models");
    for (name, need) in [("teacher", true), ("ra6d", true)] {
        if need && !models.join(name).join("config.json").exists() {
            anyhow::bail!(
                "{}: missing (the shipped pose model; see sample_data/README.md)",
                models.join(name).join("config.json").display()
            );
        }
    }
    if args.out.exists() {
        let canon_out = std::fs::canonicalize(&args.out)?;
        let canon_data = std::fs::canonicalize(&src_data)?;
        if canon_out.starts_with(&canon_data) || canon_data.starts_with(&canon_out) {
            anyhow::bail!("--out must lie outside --data ({})", src_data.display());
        }
    }
    let data = args.out.join("data");
    if data.exists() {
        std::fs::remove_dir_all(&data)?;
    }
    let ds = s(&data);
    if args.frames > 0 {
        // a fresh test split of the same objects (synth writes their models too)
        step(
            &ui,
            &[
                "synth".into(),
                "--out".into(),
                ds.clone(),
                "--splits".into(),
                "test".into(),
                "--frames".into(),
                args.frames.to_string(),
                "--seed".into(),
                DEMO_SEED.to_string(),
            ],
        )?;
    } else {
        // the dataset without the shipped models' weights and predictions
        std::fs::create_dir_all(data.join("models"))?;
        for e in std::fs::read_dir(&models)? {
            let e = e?;
            if e.file_type()?.is_file() {
                std::fs::copy(e.path(), data.join("models").join(e.file_name()))?;
            }
        }
        copy_tree(&src_data.join("test"), &data.join("test"))?;
        ui.info(format!("copied {}/test into {}", s(&src_data), s(&data)));
    }
    let ra6d = models.join("ra6d");
    let dehaze_model = ra6d.join("dehaze");
    let mut dehaze: Vec<String> = vec!["dehaze".into(), "--dataset".into(), ds.clone()];
    if dehaze_model.join("config.json").exists() {
        dehaze.extend([
            "--method".into(),
            "net".into(),
            "--model".into(),
            s(&dehaze_model),
        ]);
    } else {
        dehaze.extend(["--method".into(), "dcp".into()]);
    }
    step(&ui, &dehaze)?;
    step(&ui, &["agp".into(), "--dataset".into(), ds.clone()])?;
    let preds = args.out.join("predictions");
    std::fs::create_dir_all(&preds)?;
    let mut files = Vec::new();
    for name in ["teacher", "ffb6d-aerosol", "ra6d"] {
        let m = models.join(name);
        if !m.join("config.json").exists() {
            continue;
        }
        let out = preds.join(format!("{name}.csv"));
        step(
            &ui,
            &[
                "infer".into(),
                "--dataset".into(),
                ds.clone(),
                "--model".into(),
                s(&m),
                "--out".into(),
                s(&out),
            ],
        )?;
        files.push(out);
    }
    let mut eval_args = vec![
        "eval".to_string(),
        "--dataset".into(),
        ds.clone(),
        "--format".into(),
        "json".into(),
    ];
    for f in &files {
        eval_args.push("--predictions".into());
        eval_args.push(s(f));
    }
    let json = step(&ui, &eval_args)?;
    let eval_path = args.out.join("eval.json");
    ra6d::io::write_bytes_atomic(&eval_path, json.as_bytes())?;
    let table = |kind: &str| {
        step(
            &ui,
            &["table".into(), s(&eval_path), "--kind".into(), kind.into()],
        )
    };
    let overview = table("summary")?;
    let comparison = table("comparison")?;
    let timing = table("timing")?;
    step(
        &ui,
        &[
            "render".into(),
            "--dataset".into(),
            ds.clone(),
            "--predictions".into(),
            s(&preds.join("ra6d.csv")),
            "--out".into(),
            s(&args.out.join("render")),
        ],
    )?;
    let frames = if args.frames > 0 {
        format!(
            "{} cluttered test frames per object rendered with seed {DEMO_SEED}",
            args.frames
        )
    } else {
        "the shipped test frames, one per object".to_string()
    };
    let report = format!(
        "# ra6d demo\n\nADD(-S) at 0.1 × diameter on {frames} (a check of the pipeline; \
         the benchmark, on hundreds of frames, is in docs/results.md). Accuracy and AUC (%) \
         are means over the objects, the error (mm) over the instances with an estimate:\n\n{overview}\n\
         Accuracy (%) per object:\n\n{comparison}\n\
         Per-frame milliseconds (two frames at a time, with the first call's warm-up; the benchmark is in docs/benchmarks.md):\n\n{timing}\n"
    );
    ra6d::io::write_bytes_atomic(&args.out.join("report.md"), report.as_bytes())?;
    super::print_stdout(&report)?;
    ui.info(format!(
        "done in {:.1} s: {} (report.md, eval.json, predictions/, render/, data/ with restored images, attention maps and AGP files)",
        t0.elapsed().as_secs_f64(),
        s(&args.out)
    ));
    Ok(Status::Ok)
}
