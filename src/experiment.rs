//! `ra6d experiment`: a study as a declarative plan of ra6d commands, each step's output
//! kept under a key of its command and of the keys of the steps it reads, so that a
//! rerun skips what is done and an interrupted run resumes.
//!
//! A plan is TOML:
//!
//! ```toml
//! schema_version = 1
//! description = "the teacher on a small synthetic split"
//!
//! [vars]
//! seed = 2024
//!
//! [[step]]
//! id = "data"
//! run = "synth --out {out} --frames 20 --seed {seed}"
//! estimate_s = 60
//!
//! [[step]]
//! id = "teacher"
//! run = "train --dataset {data} --role teacher --epochs 4 --resume --out {out}"
//! note = "4 epochs instead of the paper's 20"
//!
//! [[step]]
//! id = "eval-teacher"
//! run = ["eval", "--dataset", "{data}", "--predictions", "{infer-teacher}/p.csv", "--format", "json"]
//! stdout = "eval.json"
//! publish = { "eval/teacher.json" = "eval.json" }
//! ```
//!
//! In `run` (a string split at whitespace, or an array of arguments), `{out}` is the
//! step's own folder, `{ID}` the folder of an earlier step (which makes this step depend
//! on it), `{NAME}` a `[vars]` value, `{cache}` a folder every step shares (`OUT/cache`,
//! for stores that do not change a step's outputs, such as `train --dehaze-cache`). A step's key is a hash of its arguments with every
//! `{ID}` replaced by that step's key: change a setting and that step and everything
//! downstream run again, under new folders; the old ones stay. Inputs from outside the
//! plan (a shipped model, an existing dataset) enter the key by their path only.
//!
//! Steps that can resume on their own (`synth`, `train --resume`) continue an
//! interrupted run in the same folder; any other step simply runs again. A step counts
//! as done once its record `steps/ID-KEY.done.json` exists, written atomically after the
//! command succeeded and its outputs were captured and published.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

/// Version of the plan format and of the step records.
pub const SCHEMA_VERSION: u32 = 1;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlanFile {
    schema_version: u32,
    #[serde(default)]
    description: String,
    #[serde(default)]
    vars: BTreeMap<String, toml::Value>,
    #[serde(default, rename = "step")]
    steps: Vec<StepFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StepFile {
    id: String,
    run: RunSpec,
    #[serde(default)]
    stdout: Option<String>,
    #[serde(default)]
    publish: BTreeMap<String, String>,
    #[serde(default)]
    estimate_s: Option<f64>,
    #[serde(default)]
    note: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum RunSpec {
    Line(String),
    Args(Vec<String>),
}

/// One piece of an argument.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Piece {
    Text(String),
    /// The step's own folder.
    Out,
    /// The folder every step shares, `<out>/cache`: for stores whose content does not
    /// change a step's outputs (`train --dehaze-cache {cache}/dehaze`).
    Cache,
    /// The folder of step `i` (an earlier one).
    Step(usize),
}

/// A step of a plan, resolved.
#[derive(Debug, Clone)]
pub struct Step {
    /// Its id (`[A-Za-z0-9_.-]+`, unique in the plan).
    pub id: String,
    args: Vec<Vec<Piece>>,
    /// The steps it reads (indices of earlier steps), in order of first mention.
    pub deps: Vec<usize>,
    /// 16 hex digits: a hash of its arguments and of its dependencies' keys.
    pub key: String,
    /// Where its stdout goes, relative to its folder (else to its log).
    pub stdout: Option<String>,
    /// Files copied into the experiment folder once it is done: (destination relative to
    /// the experiment folder, source relative to the step folder).
    pub publish: Vec<(String, String)>,
    /// The plan's estimate of its wall time, seconds.
    pub estimate_s: Option<f64>,
    /// What the plan says about it (a reduction against the paper, say).
    pub note: Option<String>,
}

/// A resolved plan.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The plan file.
    pub path: PathBuf,
    /// Its description.
    pub description: String,
    /// Its steps, dependencies always before their dependents.
    pub steps: Vec<Step>,
}

/// The record of a finished step, `steps/ID-KEY.done.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StepRecord {
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// The step's id.
    pub id: String,
    /// Its key.
    pub key: String,
    /// The command as run (after `ra6d`).
    pub argv: Vec<String>,
    /// Wall time of the run that finished it, seconds.
    pub elapsed_s: f64,
    /// When it finished (seconds since the Unix epoch).
    pub finished_unix: u64,
}

/// Where a step stands in an experiment folder.
#[derive(Debug, Clone)]
pub enum StepState {
    /// Finished: its record.
    Done(StepRecord),
    /// Started by an earlier run and not finished (its folder exists).
    Partial,
    /// Not started.
    Todo,
}

impl StepState {
    /// A word for tables: `done`, `partial` or `to do`.
    pub fn word(&self) -> &'static str {
        match self {
            StepState::Done(_) => "done",
            StepState::Partial => "partial",
            StepState::Todo => "to do",
        }
    }
}

fn valid_id(s: &str) -> bool {
    !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        && !s.starts_with('.')
}

/// A relative path inside a folder: no root, no `..`, not empty.
fn inside(p: &str) -> bool {
    let path = Path::new(p);
    !p.is_empty()
        && path
            .components()
            .all(|c| matches!(c, Component::Normal(_) | Component::CurDir))
        && path.components().any(|c| matches!(c, Component::Normal(_)))
}

fn var_text(v: &toml::Value) -> Option<String> {
    match v {
        toml::Value::String(s) => Some(s.clone()),
        toml::Value::Integer(i) => Some(i.to_string()),
        toml::Value::Float(f) => Some(f.to_string()),
        toml::Value::Boolean(b) => Some(b.to_string()),
        _ => None,
    }
}

impl Plan {
    /// Reads and checks a plan file.
    pub fn load(path: &Path) -> Result<Plan> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Plan::parse(&text, path)
    }

    /// Parses and checks plan text (`path` names it in errors).
    pub fn parse(text: &str, path: &Path) -> Result<Plan> {
        let file: PlanFile = toml::from_str(text).map_err(|e| {
            let at = match e.span() {
                Some(span) => {
                    let before = &text[..span.start.min(text.len())];
                    let line = before.matches('\n').count() + 1;
                    let col = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
                    format!("line {line}, column {col}")
                }
                None => "plan".to_string(),
            };
            Error::invalid(path, at, e.message().trim().replace('\n', " "))
        })?;
        if file.schema_version != SCHEMA_VERSION {
            return Err(Error::invalid(
                path,
                "schema_version",
                format!(
                    "this ra6d reads plans of version {SCHEMA_VERSION}, got {}",
                    file.schema_version
                ),
            ));
        }
        let mut vars = BTreeMap::new();
        for (name, v) in &file.vars {
            let field = format!("vars.{name}");
            if !valid_id(name) || name == "out" || name == "cache" {
                return Err(Error::invalid(
                    path,
                    field,
                    "a name of letters, digits, `-`, `_` or `.`, and not `out` or `cache`",
                ));
            }
            let t = var_text(v).ok_or_else(|| {
                Error::invalid(path, &field, "expected a string, number or boolean")
            })?;
            vars.insert(name.clone(), t);
        }
        if file.steps.is_empty() {
            return Err(Error::invalid(path, "step", "the plan has no [[step]]"));
        }
        let mut ids: BTreeMap<String, usize> = BTreeMap::new();
        let mut steps: Vec<Step> = Vec::new();
        let mut published: BTreeMap<String, String> = BTreeMap::new();
        for (k, sf) in file.steps.iter().enumerate() {
            let field = |f: &str| format!("step[{}].{f}", k + 1);
            if !valid_id(&sf.id) || sf.id == "out" || sf.id == "cache" {
                return Err(Error::invalid(
                    path,
                    field("id"),
                    format!(
                        "`{}`: expected letters, digits, `-`, `_` or `.` (not `out` or `cache`)",
                        sf.id
                    ),
                ));
            }
            if ids.contains_key(&sf.id) {
                return Err(Error::invalid(
                    path,
                    field("id"),
                    format!("`{}` is the id of an earlier step too", sf.id),
                ));
            }
            if vars.contains_key(&sf.id) {
                return Err(Error::invalid(
                    path,
                    field("id"),
                    format!("`{}` is also the name of a var", sf.id),
                ));
            }
            let raw: Vec<String> = match &sf.run {
                RunSpec::Line(s) => s.split_whitespace().map(str::to_string).collect(),
                RunSpec::Args(a) => a.clone(),
            };
            if raw.is_empty() {
                return Err(Error::invalid(path, field("run"), "empty command"));
            }
            if raw[0] == "experiment" {
                return Err(Error::invalid(
                    path,
                    field("run"),
                    "a plan cannot run `experiment`",
                ));
            }
            let mut deps = Vec::new();
            let mut args = Vec::new();
            for a in &raw {
                let pieces =
                    split_placeholders(a).map_err(|m| Error::invalid(path, field("run"), m))?;
                let mut out = Vec::new();
                for p in pieces {
                    match p {
                        Raw::Text(t) => out.push(Piece::Text(t)),
                        Raw::Name(n) if n == "out" => out.push(Piece::Out),
                        Raw::Name(n) if n == "cache" => out.push(Piece::Cache),
                        Raw::Name(n) => {
                            if let Some(&i) = ids.get(&n) {
                                if !deps.contains(&i) {
                                    deps.push(i);
                                }
                                out.push(Piece::Step(i));
                            } else if let Some(v) = vars.get(&n) {
                                out.push(Piece::Text(v.clone()));
                            } else {
                                let later = file.steps[k..].iter().any(|s| s.id == n);
                                return Err(Error::invalid(
                                    path,
                                    field("run"),
                                    if later {
                                        format!("{{{n}}}: a step can only read steps before it")
                                    } else {
                                        format!("{{{n}}}: not `out`, a var or an earlier step's id")
                                    },
                                ));
                            }
                        }
                    }
                }
                args.push(merge_text(out));
            }
            if let Some(s) = &sf.stdout {
                if !inside(s) {
                    return Err(Error::invalid(
                        path,
                        field("stdout"),
                        format!("`{s}`: expected a relative path inside the step's folder"),
                    ));
                }
            }
            let mut publish = Vec::new();
            for (dest, src) in &sf.publish {
                if !inside(dest) || !inside(src) {
                    return Err(Error::invalid(
                        path,
                        field("publish"),
                        format!("`{dest}` = `{src}`: expected relative paths without `..`"),
                    ));
                }
                if dest.starts_with("steps/") || dest.starts_with("logs/") {
                    return Err(Error::invalid(
                        path,
                        field("publish"),
                        format!("`{dest}`: `steps/` and `logs/` are the runner's"),
                    ));
                }
                if let Some(other) = published.insert(dest.clone(), sf.id.clone()) {
                    return Err(Error::invalid(
                        path,
                        field("publish"),
                        format!("`{dest}` is published by step `{other}` too"),
                    ));
                }
                publish.push((dest.clone(), src.clone()));
            }
            if let Some(e) = sf.estimate_s {
                if !(e.is_finite() && e >= 0.0) {
                    return Err(Error::invalid(
                        path,
                        field("estimate_s"),
                        "expected seconds ≥ 0",
                    ));
                }
            }
            let key = step_key(&args, &steps, sf.stdout.as_deref(), &publish);
            ids.insert(sf.id.clone(), k);
            steps.push(Step {
                id: sf.id.clone(),
                args,
                deps,
                key,
                stdout: sf.stdout.clone(),
                publish,
                estimate_s: sf.estimate_s,
                note: sf.note.clone(),
            });
        }
        Ok(Plan {
            path: path.to_path_buf(),
            description: file.description,
            steps,
        })
    }

    /// The folder of step `i` in experiment folder `out`.
    pub fn step_dir(&self, out: &Path, i: usize) -> PathBuf {
        let s = &self.steps[i];
        out.join("steps").join(format!("{}-{}", s.id, s.key))
    }

    /// The record file of step `i`.
    pub fn record_path(&self, out: &Path, i: usize) -> PathBuf {
        let s = &self.steps[i];
        out.join("steps")
            .join(format!("{}-{}.done.json", s.id, s.key))
    }

    /// The command of step `i` (after `ra6d`), with its folders in `out`.
    pub fn argv(&self, out: &Path, i: usize) -> Vec<String> {
        self.steps[i]
            .args
            .iter()
            .map(|pieces| {
                pieces
                    .iter()
                    .map(|p| match p {
                        Piece::Text(t) => t.clone(),
                        Piece::Out => self.step_dir(out, i).display().to_string(),
                        Piece::Cache => out.join("cache").display().to_string(),
                        Piece::Step(j) => self.step_dir(out, *j).display().to_string(),
                    })
                    .collect::<String>()
            })
            .collect()
    }

    /// Where step `i` stands in `out` (a record that does not parse, or is of another
    /// key, counts as not done).
    pub fn state(&self, out: &Path, i: usize) -> StepState {
        let rec = self.record_path(out, i);
        if let Ok(text) = std::fs::read_to_string(&rec) {
            if let Ok(r) = serde_json::from_str::<StepRecord>(&text) {
                if r.key == self.steps[i].key && r.id == self.steps[i].id {
                    return StepState::Done(r);
                }
            }
        }
        if self.step_dir(out, i).exists() {
            StepState::Partial
        } else {
            StepState::Todo
        }
    }

    /// Step `i` and every step that reads it, directly or not (indices, ascending).
    pub fn downstream(&self, i: usize) -> Vec<usize> {
        let mut mark = vec![false; self.steps.len()];
        mark[i] = true;
        for j in i + 1..self.steps.len() {
            if self.steps[j].deps.iter().any(|&d| mark[d]) {
                mark[j] = true;
            }
        }
        (0..self.steps.len()).filter(|&j| mark[j]).collect()
    }

    /// The index of the step called `id`.
    pub fn find(&self, id: &str) -> Option<usize> {
        self.steps.iter().position(|s| s.id == id)
    }
}

enum Raw {
    Text(String),
    Name(String),
}

/// Splits `a` at `{name}` placeholders (`{{` and `}}` stand for braces).
fn split_placeholders(a: &str) -> std::result::Result<Vec<Raw>, String> {
    let mut out = Vec::new();
    let mut text = String::new();
    let mut chars = a.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '{' if chars.peek() == Some(&'{') => {
                chars.next();
                text.push('{');
            }
            '}' if chars.peek() == Some(&'}') => {
                chars.next();
                text.push('}');
            }
            '{' => {
                let mut name = String::new();
                loop {
                    match chars.next() {
                        Some('}') => break,
                        Some(ch) => name.push(ch),
                        None => return Err(format!("`{a}`: a `{{` without its `}}`")),
                    }
                }
                if !valid_id(&name) {
                    return Err(format!("`{a}`: `{{{name}}}` is not a placeholder name"));
                }
                if !text.is_empty() {
                    out.push(Raw::Text(std::mem::take(&mut text)));
                }
                out.push(Raw::Name(name));
            }
            '}' => return Err(format!("`{a}`: a `}}` without its `{{` (write `}}}}`)")),
            ch => text.push(ch),
        }
    }
    if !text.is_empty() {
        out.push(Raw::Text(text));
    }
    Ok(out)
}

fn merge_text(pieces: Vec<Piece>) -> Vec<Piece> {
    let mut out: Vec<Piece> = Vec::new();
    for p in pieces {
        match (out.last_mut(), p) {
            (Some(Piece::Text(a)), Piece::Text(b)) => a.push_str(&b),
            (_, p) => out.push(p),
        }
    }
    out
}

/// The key of a step: its arguments (folders of other steps by their keys), its stdout
/// file and what it publishes.
fn step_key(
    args: &[Vec<Piece>],
    earlier: &[Step],
    stdout: Option<&str>,
    publish: &[(String, String)],
) -> String {
    let mut canon = format!("ra6d-experiment/{SCHEMA_VERSION}\n");
    for a in args {
        for p in a {
            match p {
                Piece::Text(t) => canon.push_str(&t.replace('\\', "\\\\").replace('{', "\\{")),
                Piece::Out => canon.push_str("{out}"),
                Piece::Cache => canon.push_str("{cache}"),
                Piece::Step(j) => canon.push_str(&format!("{{step {}}}", earlier[*j].key)),
            }
        }
        canon.push('\n');
    }
    canon.push_str(&format!("stdout {stdout:?}\n"));
    for (d, s) in publish {
        canon.push_str(&format!("publish {d:?} {s:?}\n"));
    }
    format!("{:016x}", crate::io::fnv1a64(canon.as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(text: &str) -> Result<Plan> {
        Plan::parse(text, Path::new("p.toml"))
    }

    const BASE: &str = r#"
schema_version = 1
[vars]
seed = 7
[[step]]
id = "data"
run = "synth --out {out} --seed {seed}"
[[step]]
id = "model"
run = "train --dataset {data} --out {out} --resume"
[[step]]
id = "other"
run = "synth --out {out} --seed 9"
[[step]]
id = "eval"
run = ["eval", "--dataset", "{data}", "--predictions", "{model}/p.csv"]
stdout = "eval.json"
publish = { "eval/model.json" = "eval.json" }
"#;

    #[test]
    fn placeholders_become_folders_and_dependencies() {
        let p = plan(BASE).unwrap();
        assert_eq!(p.steps.len(), 4);
        assert_eq!(p.steps[1].deps, vec![0]);
        assert_eq!(p.steps[3].deps, vec![0, 1]);
        let out = Path::new("/x");
        let argv = p.argv(out, 3);
        assert_eq!(argv[2], p.step_dir(out, 0).display().to_string());
        assert_eq!(argv[4], format!("{}/p.csv", p.step_dir(out, 1).display()));
        assert_eq!(p.argv(out, 0)[4], "7");
        assert_eq!(p.downstream(0), vec![0, 1, 3]);
        assert_eq!(p.downstream(2), vec![2]);
        assert!(p
            .step_dir(out, 1)
            .ends_with(format!("model-{}", p.steps[1].key)));
    }

    #[test]
    fn a_setting_changes_the_key_of_its_step_and_of_everything_downstream() {
        let a = plan(BASE).unwrap();
        let b = plan(&BASE.replace("seed = 7", "seed = 8")).unwrap();
        for i in [0, 1, 3] {
            assert_ne!(a.steps[i].key, b.steps[i].key, "step {i}");
        }
        assert_eq!(a.steps[2].key, b.steps[2].key);
        // the same text gives the same keys, wherever the experiment folder is
        let c = plan(BASE).unwrap();
        for i in 0..4 {
            assert_eq!(a.steps[i].key, c.steps[i].key);
        }
        // renaming a step does not change what it computes
        let d = plan(&BASE.replace("id = \"other\"", "id = \"another\"")).unwrap();
        assert_eq!(a.steps[2].key, d.steps[2].key);
    }

    #[test]
    fn bad_plans_name_the_field() {
        let cases = [
            (BASE.replace("{data} --out", "{nope} --out"), "step[2].run"),
            (
                BASE.replace("--dataset {data} --out", "--dataset {eval} --out"),
                "step[2].run",
            ),
            (
                BASE.replace("id = \"other\"", "id = \"data\""),
                "step[3].id",
            ),
            (
                BASE.replace("schema_version = 1", "schema_version = 2"),
                "schema_version",
            ),
            (
                BASE.replace("\"eval/model.json\"", "\"../x.json\""),
                "step[4].publish",
            ),
            (
                BASE.replace("stdout = \"eval.json\"", "stdout = \"/tmp/e.json\""),
                "step[4].stdout",
            ),
            (BASE.replace("--seed {seed}", "--seed {seed"), "step[1].run"),
            (
                BASE.replace("id = \"other\"", "id = \"seed\""),
                "step[3].id",
            ),
        ];
        for (text, field) in cases {
            let e = plan(&text).unwrap_err().to_string();
            assert!(
                e.starts_with("p.toml: ") && e.contains(field),
                "{field}: {e}"
            );
        }
        let e = plan(&BASE.replace("{data} --out", "{eval} --out"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("only read steps before it"), "{e}");
        assert!(plan("schema_version = 1\n")
            .unwrap_err()
            .to_string()
            .contains("no [[step]]"));
        assert!(plan(&format!("{BASE}\nunknown = 1\n")).is_err());
    }

    #[test]
    fn braces_escape() {
        let p = plan("schema_version = 1\n[[step]]\nid = \"a\"\nrun = [\"eval\", \"{{x}}\"]\n")
            .unwrap();
        assert_eq!(p.argv(Path::new("/o"), 0), vec!["eval", "{x}"]);
    }

    #[test]
    fn a_record_of_another_key_is_not_done() {
        let t = tempfile::tempdir().unwrap();
        let p = plan(BASE).unwrap();
        assert!(matches!(p.state(t.path(), 0), StepState::Todo));
        std::fs::create_dir_all(p.step_dir(t.path(), 0)).unwrap();
        assert!(matches!(p.state(t.path(), 0), StepState::Partial));
        let mut rec = StepRecord {
            schema_version: SCHEMA_VERSION,
            id: "data".into(),
            key: "0000000000000000".into(),
            argv: vec![],
            elapsed_s: 1.0,
            finished_unix: 0,
        };
        let write = |r: &StepRecord| {
            std::fs::write(
                p.record_path(t.path(), 0),
                serde_json::to_string(r).unwrap(),
            )
            .unwrap()
        };
        write(&rec);
        assert!(matches!(p.state(t.path(), 0), StepState::Partial));
        rec.key = p.steps[0].key.clone();
        write(&rec);
        assert!(matches!(p.state(t.path(), 0), StepState::Done(_)));
    }
}
