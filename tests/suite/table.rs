//! `ra6d table` on eval summaries.

use crate::util::{ra6d, ra6d_in, s};
use std::io::Write;
use std::process::{Command, Stdio};

#[test]
fn comparison_from_eval_json_via_stdin() {
    let t = crate::util::sample_copy();
    let e = ra6d(&["eval", "--dataset", s(t.path()), "--format", "json"]);
    e.expect_code(0);
    // several predictions files: one JSON document, an array (it used to be one object
    // per line, which a JSON parser rejects); `--format jsonl` gives the lines
    let doc: serde_json::Value = serde_json::from_str(&e.stdout).expect("one JSON document");
    assert_eq!(doc.as_array().map(Vec::len), Some(2), "{}", e.stdout);
    let l = ra6d(&["eval", "--dataset", s(t.path()), "--format", "jsonl"]);
    l.expect_code(0);
    let lines: Vec<serde_json::Value> = l
        .stdout
        .lines()
        .map(|x| serde_json::from_str(x).expect("a JSON object per line"))
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(&lines[0], &doc[0]);
    let mut child = Command::new(env!("CARGO_BIN_EXE_ra6d"))
        .args(["table", "--kind", "comparison", "--format", "markdown"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(e.stdout.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let md = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = md.lines().collect();
    assert_eq!(lines.len(), 4, "{md}");
    assert!(lines[0].starts_with("| condition | method "), "{md}");
    assert!(
        lines[0].contains("block") && lines[0].contains("bottle") && lines[0].ends_with("mean |"),
        "{md}"
    );
    // rows in input order (files sorted: large, then small), labelled from the sidecars
    assert!(
        lines[2].starts_with("| aerosol   | GT + large noise |"),
        "{md}"
    );
    assert!(
        lines[3].starts_with("| aerosol   | GT + small noise |"),
        "{md}"
    );
}

#[test]
fn table_from_files_latex_and_bad_json() {
    let t = crate::util::sample_copy();
    let e = ra6d(&["eval", "--dataset", s(t.path()), "--format", "json"]);
    let f = t.path().join("summary.json");
    std::fs::write(&f, &e.stdout).unwrap();
    let out = ra6d(&["table", s(&f), "--format", "latex"]);
    out.expect_code(0);
    assert!(
        out.stdout
            .starts_with("% needs \\usepackage{booktabs}\n\\begin{tabular}{llrrr}\n\\toprule\n"),
        "{}",
        out.stdout
    );
    let bad = t.path().join("bad.json");
    std::fs::write(&bad, "{\"schema_version\": 1}").unwrap();
    let out = ra6d_in(None, &["table", s(&bad)]);
    out.expect_code(2);
    assert!(
        out.stderr.contains("bad.json") && out.stderr.contains("not an eval summary"),
        "{}",
        out.stderr
    );
}

fn summary(
    predictions: &str,
    method: &str,
    timing: Option<serde_json::Value>,
) -> serde_json::Value {
    let mut meta = serde_json::json!({"method": method, "condition": "aerosol"});
    if let Some(t) = timing {
        meta["timing_ms"] = t;
    }
    serde_json::json!({
        "schema_version": 1, "predictions": predictions, "split": "test", "threshold": 0.1,
        "objects": [{"name": "cat", "obj_id": 6, "metric": "add", "n": 2, "correct": 1,
                     "accuracy": 0.5, "auc": 0.5, "missing": 0, "diameter_mm": 155.0}],
        "mean_accuracy": 0.5, "metadata": meta,
    })
}

#[test]
fn labels_stay_distinct_and_the_timing_table_reads_in_pipeline_order() {
    let t = tempfile::tempdir().unwrap();
    let timing = serde_json::json!({"total": 30.0, "fit": 1.0, "network": 20.0, "dehaze": 9.0, "voting": 0.0, "agp": 0.01, "read": 2.0});
    let docs = serde_json::json!([
        summary("runs/a.csv", "ra6d", Some(timing.clone())),
        summary("runs/b.csv", "ra6d", Some(timing)),
        summary("runs/c.csv", "other", None),
    ]);
    let f = t.path().join("s.json");
    std::fs::write(&f, docs.to_string()).unwrap();
    let c = ra6d(&["table", "--kind", "comparison", "--format", "csv", s(&f)]);
    c.expect_code(0);
    let rows: Vec<&str> = c.stdout.lines().skip(1).collect();
    assert!(
        rows[0].contains("ra6d (a)") && rows[1].contains("ra6d (b)"),
        "{}",
        c.stdout
    );
    assert!(rows[2].contains(",other,"), "{}", c.stdout);
    let tm = ra6d(&["table", "--kind", "timing", "--format", "csv", s(&f)]);
    tm.expect_code(0);
    // pipeline order (reading first), `total` last, the columns that show 0.0 everywhere
    // (voting 0, agp 0.01) left out
    assert_eq!(
        tm.stdout.lines().next().unwrap(),
        "method,read_ms,dehaze_ms,network_ms,fit_ms,total_ms"
    );
    assert!(
        tm.stderr.contains("runs/c.csv") && tm.stderr.contains("no per-stage timing"),
        "{}",
        tm.stderr
    );
    let tex = ra6d(&["table", "--kind", "ablation", "--format", "latex", s(&f)]);
    tex.expect_code(0);
    assert!(
        tex.stdout.starts_with("% needs \\usepackage{booktabs}"),
        "{}",
        tex.stdout
    );
}
