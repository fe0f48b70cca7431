//! Scale-out: `--shard I/N` parts of infer, refine and eval merge into the one-run output.

use crate::util::{ra6d, ra6d_in, s};
use std::path::{Path, PathBuf};

fn sample_data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_data")
}

/// The rows of a results CSV without their `time` (measured, so never the same twice).
fn poses(csv: &Path) -> Vec<String> {
    std::fs::read_to_string(csv)
        .unwrap()
        .lines()
        .map(|l| l.rsplit_once(',').unwrap().0.to_string())
        .collect()
}

fn sidecar(csv: &Path) -> serde_json::Value {
    let p = ra6d::dataset::results::sidecar_path(csv);
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn infer_and_refine_shards_merge_into_the_one_run_results() {
    let t = tempfile::tempdir().unwrap();
    let ds = sample_data();
    let model = ds.join("models/teacher");
    let infer = |out: &Path, extra: &[&str]| {
        let mut a = vec![
            "infer",
            "--dataset",
            s(&ds),
            "--model",
            s(&model),
            "--condition",
            "clean",
            "--jobs",
            "1",
            "--out",
            s(out),
        ];
        a.extend_from_slice(extra);
        ra6d(&a).expect_code(0);
    };
    let one = t.path().join("one.csv");
    infer(&one, &[]);
    let part = |i: usize| t.path().join(format!("p{i}.csv"));
    for i in 0..3 {
        infer(&part(i), &["--shard", &format!("{i}/3")]);
        assert_eq!(sidecar(&part(i))["shard"]["count"], 3);
    }
    let merged = t.path().join("m.csv");
    // any order of the parts
    ra6d(&[
        "merge",
        s(&part(2)),
        s(&part(0)),
        s(&part(1)),
        "--out",
        s(&merged),
    ])
    .expect_code(0);
    assert!(poses(&one).len() > 1, "the shipped teacher found nothing");
    assert_eq!(poses(&one), poses(&merged));
    let (a, b) = (sidecar(&one), sidecar(&merged));
    assert_eq!(a["frames"], b["frames"]);
    assert_eq!(a["frames_without_estimate"], b["frames_without_estimate"]);
    assert_eq!(a["method"], b["method"]);
    assert_eq!(b["merged_shards"], 3);
    assert!(b.get("shard").is_none());
    // eval reads the merged file as one run's
    ra6d(&["eval", "--dataset", s(&ds), "--predictions", s(&merged)]).expect_code(0);

    // refine: the shards of one refinement, merged, are the one-run refinement
    let refine = |out: &Path, extra: &[&str]| {
        let mut a = vec![
            "refine",
            "--dataset",
            s(&ds),
            "--predictions",
            s(&one),
            "--out",
            s(out),
        ];
        a.extend_from_slice(extra);
        ra6d(&a).expect_code(0);
    };
    let r1 = t.path().join("r1.csv");
    refine(&r1, &[]);
    let rp = |i: usize| t.path().join(format!("r{i}of2.csv"));
    for i in 0..2 {
        refine(&rp(i), &["--shard", &format!("{i}/2")]);
    }
    let rm = t.path().join("rm.csv");
    ra6d(&["merge", s(&rp(0)), s(&rp(1)), "--out", s(&rm)]).expect_code(0);
    assert_eq!(poses(&r1), poses(&rm));
    let (a, b) = (sidecar(&r1), sidecar(&rm));
    assert_eq!(a["refine"]["accepted"], b["refine"]["accepted"]);
    assert_eq!(a["refine"]["kept"], b["refine"]["kept"]);

    // parts that are not the shards of one run are refused, naming the file and field
    let bad = |parts: &[&Path], needle: &str| {
        let mut a = vec!["merge"];
        a.extend(parts.iter().map(|p| s(p)));
        let out = t.path().join("bad.csv");
        a.extend_from_slice(&["--out", s(&out)]);
        let o = ra6d(&a);
        o.expect_code(2);
        assert!(o.stderr.contains(needle), "{needle}: {}", o.stderr);
        assert!(!out.exists());
    };
    bad(&[&part(0), &part(1)], "shard 2/3 is missing");
    bad(&[&part(0), &part(1), &part(1), &part(2)], "again");
    bad(&[&one], "not a shard");
    bad(&[&part(0), &rp(1)], "shard");
    let other = t.path().join("seed5.csv");
    infer(&other, &["--shard", "2/3", "--seed", "5"]);
    bad(&[&part(0), &part(1), &other], "seed");
}

#[test]
fn eval_shards_merge_into_the_one_run_summary_bit_for_bit() {
    let t = tempfile::tempdir().unwrap();
    crate::eval::write_eval_fixture(t.path());
    let run = |args: &[&str]| {
        let o = ra6d_in(Some(t.path()), args);
        o.expect_code(0);
        o.stdout
    };
    let one_json = run(&["eval", "--format", "json", "--errors", "one.csv"]);
    let one_table = run(&["eval"]);
    for i in 0..3 {
        run(&[
            "eval",
            "--shard",
            &format!("{i}/3"),
            "--partial",
            &format!("part{i}.json"),
        ]);
    }
    let merged_json = run(&[
        "eval",
        "--merge",
        "part2.json",
        "part0.json",
        "part1.json",
        "--format",
        "json",
        "--errors",
        "merged.csv",
    ]);
    assert_eq!(one_json, merged_json);
    let read = |f: &str| std::fs::read(t.path().join(f)).unwrap();
    assert_eq!(read("one.csv"), read("merged.csv"));
    let merged_table = run(&["eval", "--merge", "part0.json", "part1.json", "part2.json"]);
    assert_eq!(one_table, merged_table);

    // a missing shard, a shard twice, and a shard without --partial are refused
    let fail = |args: &[&str], needle: &str| {
        let o = ra6d_in(Some(t.path()), args);
        o.expect_code(2);
        assert!(o.stderr.contains(needle), "{needle}: {}", o.stderr);
    };
    fail(
        &["eval", "--merge", "part0.json", "part1.json"],
        "shard 2/3 is missing",
    );
    fail(
        &["eval", "--merge", "part0.json", "part0.json", "part2.json"],
        "again",
    );
    fail(&["eval", "--shard", "1/3"], "--partial");
    // the partial of another threshold is another evaluation
    run(&[
        "eval",
        "--shard",
        "2/3",
        "--threshold",
        "0.2",
        "--partial",
        "other.json",
    ]);
    fail(
        &["eval", "--merge", "part0.json", "part1.json", "other.json"],
        "threshold",
    );
}
