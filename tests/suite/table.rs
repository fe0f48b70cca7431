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
            .starts_with("\\begin{tabular}{llrrr}\n\\toprule\n"),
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
