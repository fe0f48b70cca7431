//! `ra6d experiment`: a miniature plan end to end, a rerun that skips everything, an
//! interrupted step that runs again, forced steps and bad plans.

use crate::util::{ra6d, s};
use std::path::Path;

fn summary(stdout: &str) -> serde_json::Value {
    serde_json::from_str(stdout).unwrap_or_else(|e| panic!("{e}: {stdout}"))
}

fn states(v: &serde_json::Value) -> Vec<(String, String)> {
    v["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["id"].as_str().unwrap().to_string(),
                s["state"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

fn run(plan: &Path, out: &Path, extra: &[&str]) -> crate::util::Out {
    let mut a = vec!["experiment", s(plan), "--out", s(out), "--format", "json"];
    a.extend_from_slice(extra);
    ra6d(&a)
}

#[test]
fn the_miniature_plan_runs_then_reports_every_step_up_to_date() {
    let t = tempfile::tempdir().unwrap();
    let plan = Path::new("docs/plans/mini.toml");
    let out = t.path().join("study");
    let o = run(plan, &out, &[]);
    o.expect_code(0);
    let first = summary(&o.stdout);
    assert_eq!(first["schema_version"], 1);
    assert!(states(&first).iter().all(|(_, st)| st == "ran"), "{first}");
    for f in [
        "tables/table1.md",
        "tables/table1.tex",
        "tables/table2.md",
        "eval/teacher.json",
        "eval/ra6d.json",
        "figures/fig2.svg",
        "results/correlation.json",
        "experiment.json",
        "plan.toml",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // the student kept its restorations in the shared {cache}: one dehazer, an entry a frame
    let stores: Vec<_> = std::fs::read_dir(out.join("cache/dehaze"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(stores.len(), 1, "{stores:?}");
    assert!(std::fs::read_dir(&stores[0]).unwrap().count() > 0);
    let t1 = std::fs::read_to_string(out.join("tables/table1.md")).unwrap();
    assert!(t1.contains("FFB6D") && t1.contains("RA6D"), "{t1}");
    // the published table is what `ra6d table` makes of the published eval JSON
    let again = ra6d(&[
        "table",
        "--kind",
        "comparison",
        s(&out.join("eval/teacher.json")),
        s(&out.join("eval/ra6d.json")),
    ]);
    again.expect_code(0);
    assert_eq!(again.stdout, t1);
    // no temporary file is left anywhere
    for f in crate::util::files_below(&out) {
        assert!(
            !f.to_string_lossy().contains(".ra6d-tmp-"),
            "{}",
            f.display()
        );
    }

    // a second run: every step up to date, nothing rewritten
    let before = std::fs::metadata(out.join("tables/table1.md"))
        .unwrap()
        .modified()
        .unwrap();
    let o = run(plan, &out, &[]);
    o.expect_code(0);
    let second = summary(&o.stdout);
    assert!(
        states(&second).iter().all(|(_, st)| st == "up to date"),
        "{second}"
    );
    assert!(o.stderr.contains("up to date"), "{}", o.stderr);
    let after = std::fs::metadata(out.join("tables/table1.md"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(before, after);

    // --dry-run lists every step as done, with its command
    let o = ra6d(&["experiment", s(plan), "--out", s(&out), "--dry-run"]);
    o.expect_code(0);
    assert!(o.stdout.contains("12 of 12 steps done"), "{}", o.stdout);
    assert!(o.stdout.contains("ra6d synth --out"), "{}", o.stdout);

    // a step killed before it finished (no record) runs again, alone
    let rec = first["steps"][7]["dir"].as_str().unwrap().to_string() + ".done.json";
    assert!(rec.contains("eval-teacher"), "{rec}");
    std::fs::remove_file(&rec).unwrap();
    let o = run(plan, &out, &[]);
    o.expect_code(0);
    let third = summary(&o.stdout);
    for (id, st) in states(&third) {
        let want = if id == "eval-teacher" {
            "ran"
        } else {
            "up to date"
        };
        assert_eq!(st, want, "{id}");
    }

    // --force a step: it and everything downstream run again
    let o = run(plan, &out, &["--force", "infer-ra6d"]);
    o.expect_code(0);
    let ran: Vec<String> = states(&summary(&o.stdout))
        .into_iter()
        .filter(|(_, st)| st == "ran")
        .map(|(id, _)| id)
        .collect();
    assert_eq!(
        ran,
        ["infer-ra6d", "eval-ra6d", "table1", "table1-tex", "table2"]
    );
}

const TWO_STEPS: &str = r#"
schema_version = 1
[[step]]
id = "data"
run = "synth --out {out} --frames 1 --objects glue --splits test --size 64x48 --seed 3"
[[step]]
id = "check"
run = "validate --dataset {data} --format json"
stdout = "validate.json"
publish = { "validate.json" = "validate.json" }
"#;

#[test]
fn a_failed_step_stops_the_plan_and_its_rerun_continues_from_it() {
    let t = tempfile::tempdir().unwrap();
    let plan = t.path().join("p.toml");
    std::fs::write(
        &plan,
        TWO_STEPS.replace("--format json", "--format nonsense"),
    )
    .unwrap();
    let out = t.path().join("x");
    let o = run(&plan, &out, &[]);
    o.expect_code(2);
    assert!(o.stderr.contains("step check failed"), "{}", o.stderr);
    assert!(o.stderr.contains("logs/check.log"), "{}", o.stderr);
    let v = summary(&o.stdout);
    assert_eq!(
        states(&v),
        [
            ("data".into(), "ran".into()),
            ("check".into(), "failed".into())
        ]
    );
    assert!(!out.join("validate.json").exists());
    // fixed: only the changed step runs
    std::fs::write(&plan, TWO_STEPS).unwrap();
    let o = run(&plan, &out, &[]);
    o.expect_code(0);
    assert_eq!(
        states(&summary(&o.stdout)),
        [
            ("data".into(), "up to date".into()),
            ("check".into(), "ran".into())
        ]
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("validate.json")).unwrap()).unwrap();
    assert!(v.is_object(), "{v}");
}

#[test]
fn a_bad_plan_is_refused_with_its_file_and_field() {
    let t = tempfile::tempdir().unwrap();
    let plan = t.path().join("p.toml");
    let out = t.path().join("x");
    for (text, want) in [
        (TWO_STEPS.replace("{data}", "{dataa}"), "step[2].run"),
        (
            TWO_STEPS.replace("validate --dataset", "validat --dataset"),
            "step[2].run: `validat` is not a ra6d command",
        ),
        (
            TWO_STEPS.replace("schema_version = 1", "schema_version = \"one\""),
            "line 2, column 18",
        ),
        ("not toml at all [".to_string(), "line 1"),
    ] {
        std::fs::write(&plan, &text).unwrap();
        let o = run(&plan, &out, &[]);
        o.expect_code(2);
        assert!(
            o.stderr.contains(s(&plan)) && o.stderr.contains(want),
            "{want}: {}",
            o.stderr
        );
        assert_eq!(o.stderr.trim().lines().count(), 1, "{}", o.stderr);
        assert!(!out.exists(), "{want}: nothing is written for a bad plan");
    }
    let o = run(&t.path().join("missing.toml"), &out, &[]);
    o.expect_code(2);
    assert!(o.stderr.contains("missing.toml"), "{}", o.stderr);
}

/// The study's committed tables (`docs/results/tables/`) are what `ra6d table` makes of
/// its committed eval JSON (`docs/results/eval/`), byte for byte: every `table` step of
/// `docs/plans/paper-cpu.toml` runs again with each `{eval-ID}/FILE` replaced by the
/// file step `eval-ID` published, and its stdout must equal the table the step published.
#[test]
fn the_committed_study_tables_are_what_table_makes_of_the_committed_eval_json() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let plan_path = root.join("docs/plans/paper-cpu.toml");
    let plan: toml::Value = toml::from_str(&std::fs::read_to_string(&plan_path).unwrap())
        .unwrap_or_else(|e| panic!("{}: {e}", plan_path.display()));
    let results = root.join("docs/results");
    let steps = plan["step"].as_array().expect("[[step]]");
    // the committed file a step published from its output `file`
    let published = |id: &str, file: &str| -> std::path::PathBuf {
        let st = steps
            .iter()
            .find(|st| st["id"].as_str() == Some(id))
            .unwrap_or_else(|| panic!("no step {id}"));
        let dest = st["publish"]
            .as_table()
            .and_then(|t| t.iter().find(|(_, src)| src.as_str() == Some(file)))
            .map(|(dest, _)| dest.clone())
            .unwrap_or_else(|| panic!("step {id} publishes no {file}"));
        results.join(dest)
    };
    let mut checked = 0;
    for st in steps {
        let run = st["run"].as_str().unwrap_or_default();
        if !run.starts_with("table ") {
            continue;
        }
        let args: Vec<String> = run
            .split_whitespace()
            .map(
                |a| match a.strip_prefix('{').and_then(|x| x.split_once("}/")) {
                    Some((id, file)) => published(id, file).display().to_string(),
                    None => a.to_string(),
                },
            )
            .collect();
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = ra6d(&args);
        out.expect_code(0);
        let id = st["id"].as_str().unwrap();
        let table = published(id, st["stdout"].as_str().expect("a table step's stdout"));
        let committed =
            std::fs::read_to_string(&table).unwrap_or_else(|e| panic!("{}: {e}", table.display()));
        assert!(
            out.stdout == committed,
            "{}: `ra6d {}` now prints\n{}",
            table.display(),
            args.join(" "),
            out.stdout
        );
        checked += 1;
    }
    assert_eq!(checked, 8, "tables 1–3 and BOP's, markdown and LaTeX");
}
