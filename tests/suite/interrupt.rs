//! Interrupted runs: each command is killed (SIGKILL) at moments spread over its own
//! uninterrupted run time, then run again. The killed run may leave only whole files
//! under their final names (each byte-equal to the uninterrupted run's, or a complete
//! JSON progress record); the rerun ends with the uninterrupted run's outputs, byte for
//! byte, and no temporary file.

use crate::util::{files_below, s};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn cmd(args: &[String]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ra6d"));
    c.args(args)
        .arg("-q")
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    c
}

/// Runs to the end; returns the time it took.
fn run(args: &[String]) -> Duration {
    let t = Instant::now();
    let o = cmd(args).stderr(Stdio::piped()).output().unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    t.elapsed()
}

/// Starts `args` and kills it after `after`; whether it was still running then.
fn kill_after(args: &[String], after: Duration) -> bool {
    let mut child = cmd(args).spawn().unwrap();
    let t = Instant::now();
    while t.elapsed() < after {
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    true
}

fn is_temporary(p: &Path) -> bool {
    let n = p.file_name().unwrap().to_string_lossy();
    n.starts_with(ra6d::io::TMP_PREFIX) || n.ends_with(".tmp")
}

/// After a kill: every file under a final name is whole (but `rewritten` ones, such as a
/// checkpoint of an earlier epoch, which the rerun must be able to load).
fn only_whole_files(done: &Path, killed: &Path, rewritten: &dyn Fn(&Path) -> bool, what: &str) {
    for f in files_below(killed) {
        if is_temporary(&f) || rewritten(&f) {
            continue;
        }
        let got = std::fs::read(killed.join(&f)).unwrap();
        let want = std::fs::read(done.join(&f)).ok();
        let whole = want.as_deref() == Some(got.as_slice())
            || (f.extension().is_some_and(|e| e == "json")
                && serde_json::from_slice::<serde_json::Value>(&got).is_ok());
        assert!(whole, "{what}: {} is not whole after the kill", f.display());
    }
}

/// After the rerun: the same files with the same bytes (but those `volatile` says hold
/// measured times), and no temporary file.
fn same_outputs(done: &Path, rerun: &Path, volatile: &dyn Fn(&Path) -> bool, what: &str) {
    let keep = |d: &Path| -> Vec<PathBuf> {
        files_below(d)
            .into_iter()
            .filter(|f| !volatile(f))
            .collect()
    };
    for f in files_below(rerun) {
        assert!(!is_temporary(&f), "{what}: {} left", f.display());
    }
    let (a, b) = (keep(done), keep(rerun));
    assert_eq!(a, b, "{what}: the file lists differ");
    for f in &a {
        assert!(
            std::fs::read(done.join(f)).unwrap() == std::fs::read(rerun.join(f)).unwrap(),
            "{what}: {} differs from the uninterrupted run's",
            f.display()
        );
    }
}

/// Kills `args` (run in a fresh folder, a copy of `input` when given) at 20 %, 50 % and
/// 80 % of its uninterrupted time, checks what the kill left, runs the same command again
/// to its end, and compares with the uninterrupted run.
fn interrupted(
    what: &str,
    input: Option<&Path>,
    args: &dyn Fn(&Path) -> Vec<String>,
    volatile: &dyn Fn(&Path) -> bool,
    rewritten: &dyn Fn(&Path) -> bool,
) {
    // every run works in the same folder (outputs record their sources' paths), and the
    // uninterrupted run's outputs are moved aside
    let t = tempfile::tempdir().unwrap();
    let work = t.path().join("work");
    let fresh = || {
        let _ = std::fs::remove_dir_all(&work);
        match input {
            Some(i) => copy_tree(i, &work),
            None => std::fs::create_dir_all(&work).unwrap(),
        }
    };
    fresh();
    let took = run(&args(&work));
    let done = t.path().join("done");
    std::fs::rename(&work, &done).unwrap();
    let mut killed_once = false;
    for frac in [0.2, 0.5, 0.8] {
        fresh();
        let killed = kill_after(&args(&work), took.mul_f64(frac));
        killed_once |= killed;
        if killed {
            only_whole_files(&done, &work, rewritten, what);
        }
        run(&args(&work));
        same_outputs(&done, &work, volatile, what);
    }
    assert!(killed_once, "{what}: finished before every kill ({took:?})");
}

fn copy_tree(from: &Path, to: &Path) {
    for f in files_below(from) {
        let dst = to.join(&f);
        std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
        std::fs::copy(from.join(&f), dst).unwrap();
    }
    std::fs::create_dir_all(to).unwrap();
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

fn synth_args(d: &Path) -> Vec<String> {
    strings(&[
        "synth",
        "--out",
        s(&d.join("ds")),
        "--objects",
        "cat,globevalve",
        "--frames",
        "3",
        "--size",
        "160x120",
        "--splits",
        "train,test",
        "--seed",
        "5",
    ])
}

fn never(_: &Path) -> bool {
    false
}

#[test]
fn synth_dehaze_and_agp_killed_and_rerun_end_as_one_run() {
    interrupted("synth", None, &synth_args, &never, &never);
    // a dataset to work on
    let t = tempfile::tempdir().unwrap();
    run(&synth_args(t.path()));
    let data = t.path().to_path_buf();
    let dehaze = |d: &Path| strings(&["dehaze", "--dataset", s(&d.join("ds")), "--method", "dcp"]);
    interrupted("dehaze", Some(&data), &dehaze, &never, &never);
    run(&dehaze(&data));
    let agp = |d: &Path| strings(&["agp", "--dataset", s(&d.join("ds"))]);
    interrupted("agp", Some(&data), &agp, &never, &never);
}

#[test]
fn infer_killed_and_rerun_writes_the_same_poses() {
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_data");
    let infer = |d: &Path| {
        strings(&[
            "infer",
            "--dataset",
            s(&sample),
            "--model",
            s(&sample.join("models/teacher")),
            "--condition",
            "clean",
            "--out",
            s(&d.join("teacher.csv")),
        ])
    };
    // the CSV's time column and the sidecar's timings are measured: compare the rest
    let t = tempfile::tempdir().unwrap();
    let (a, b) = (t.path().join("a"), t.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let took = run(&infer(&a));
    assert!(
        kill_after(&infer(&b), took / 2),
        "infer ended before the kill"
    );
    let rows = |d: &Path| -> Vec<String> {
        std::fs::read_to_string(d.join("teacher.csv"))
            .unwrap()
            .lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_string())
            .collect()
    };
    // the CSV is written once, at the end: absent, or whole
    if b.join("teacher.csv").exists() {
        assert_eq!(rows(&a), rows(&b), "a partial CSV under its final name");
    }
    run(&infer(&b));
    assert_eq!(rows(&a), rows(&b));
}

#[test]
fn train_killed_anywhere_resumes_to_the_uninterrupted_weights() {
    // the shipped sample data (read only): it has keypoints
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_data");
    let train = |d: &Path| {
        strings(&[
            "train",
            "--dataset",
            s(&data),
            "--split",
            "test",
            "--role",
            "teacher",
            "--preset",
            "tiny",
            "--batch",
            "2",
            "--epochs",
            "3",
            "--resume",
            "--out",
            s(&d.join("m")),
        ])
    };
    // the training log and config.json hold each epoch's seconds; burn lays out a
    // burnpack's bytes in another order on every run, even of the same weights (seen: three
    // uninterrupted runs, three different `optimizer/*.bpk`), so the optimiser state is
    // judged by what it leads to: the final weights, byte for byte
    let volatile = |f: &Path| {
        let n = f.file_name().unwrap().to_string_lossy();
        n == "train_log.csv" || n == "config.json" || n.ends_with(".bpk")
    };
    // every file of the model directory is a checkpoint, rewritten each epoch
    let checkpoint = |f: &Path| f.starts_with("m");
    interrupted("train", None, &train, &volatile, &checkpoint);
}

#[test]
fn experiment_killed_and_rerun_publishes_the_same_tables() {
    let plan = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/plans/mini.toml");
    let t = tempfile::tempdir().unwrap();
    let exp = |d: &Path| strings(&["experiment", s(&plan), "--out", s(d)]);
    let (a, b) = (t.path().join("a"), t.path().join("b"));
    let took = run(&exp(&a));
    assert!(
        kill_after(&exp(&b), took / 2),
        "the plan ended before the kill"
    );
    run(&exp(&b));
    // Table 1 and the eval JSONs' scores; Table 2 and the sidecars hold measured times
    let read = |d: &Path, f: &str| std::fs::read_to_string(d.join(f)).unwrap();
    assert_eq!(read(&a, "tables/table1.md"), read(&b, "tables/table1.md"));
    for f in ["eval/teacher.json", "eval/ra6d.json"] {
        let v = |d: &Path| {
            let j: serde_json::Value = serde_json::from_str(&read(d, f)).unwrap();
            j["objects"].clone()
        };
        assert_eq!(v(&a), v(&b), "{f}");
    }
    for f in files_below(&b) {
        assert!(!is_temporary(&f), "{} left", f.display());
    }
}
