//! Tables from eval summaries: the paper's comparison (Table 1), ablation (Table 3) and
//! timing (Table 2) tables, rendered as aligned text, Markdown, LaTeX or CSV.
//!
//! Compute, then render: [`Table`] holds cells; [`Table::render`] formats them.

pub mod annotate;
pub mod plot;
pub mod render;
pub mod sheet;

use crate::metrics::eval::EvalSummary;
use serde_json::Value;

/// Output format of a table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TableFormat {
    /// Aligned plain text for a terminal.
    Text,
    /// GitHub-flavoured Markdown.
    Markdown,
    /// LaTeX `tabular` with booktabs rules.
    Latex,
    /// CSV.
    Csv,
}

/// Column alignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Align {
    /// Text columns.
    Left,
    /// Numbers.
    Right,
    /// Marks.
    Center,
}

/// A cell: displayed text, and the value CSV should carry when it differs.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// What text formats show.
    pub text: String,
    /// What CSV writes (for example `true` for a ✓).
    pub csv: Option<String>,
}

impl From<String> for Cell {
    fn from(text: String) -> Self {
        Cell { text, csv: None }
    }
}

impl From<&str> for Cell {
    fn from(text: &str) -> Self {
        Cell::from(text.to_string())
    }
}

/// A table of cells with a header row.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Column titles.
    pub header: Vec<String>,
    /// Alignment of each column.
    pub align: Vec<Align>,
    /// Rows of cells, each as long as the header.
    pub rows: Vec<Vec<Cell>>,
}

/// A dash for a missing value (en dash, as in the paper).
pub const MISSING: &str = "–";
/// A check mark for an enabled variant flag.
pub const CHECK: &str = "✓";

/// The stages of a timing table, in pipeline order.
pub const TIMING_STAGES: [&str; 10] = [
    "read", "dehaze", "complete", "localise", "agp", "network", "voting", "fit", "refine", "total",
];

/// The refinement's milliseconds per frame of an `infer --refine` run, which its sidecar
/// records apart from `timing_ms` (as `refine.ms_per_object` over the `accepted` + `kept`
/// estimates it refined): ms per object × refined objects / frames.
fn refine_ms_per_frame(s: &EvalSummary) -> Option<f64> {
    let m = s.metadata.as_ref()?;
    let r = m.get("refine")?.as_object()?;
    let n = |k: &str| r.get(k).and_then(Value::as_f64);
    let frames = m
        .get("frames")
        .and_then(Value::as_f64)
        .filter(|&f| f > 0.0)?;
    Some(n("ms_per_object")? * (n("accepted")? + n("kept")?) / frames)
}

/// Which paper table to build.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TableKind {
    /// Rows method × condition, columns objects + mean (accuracy %).
    Comparison,
    /// Rows variants, ✓/– per flag, mean accuracy %.
    Ablation,
    /// Rows methods, per-stage milliseconds.
    Timing,
    /// The BOP Challenge's per-dataset table: AR, AR_VSD, AR_MSSD, AR_MSPD, time per
    /// image (summaries from `eval --metrics vsd,mssd,mspd`).
    Bop,
    /// Rows method × condition: instances, mean accuracy %, mean AUC %, mean error (mm)
    /// and instances without an estimate.
    Summary,
}

fn meta_str(s: &EvalSummary, key: &str) -> Option<String> {
    s.metadata
        .as_ref()
        .and_then(|m| m.get(key))
        .and_then(Value::as_str)
        .map(str::to_string)
}

/// The method label of a summary: sidecar `method`, else the predictions file stem.
pub fn method_label(s: &EvalSummary) -> String {
    meta_str(s, "method").unwrap_or_else(|| {
        std::path::Path::new(&s.predictions)
            .file_stem()
            .and_then(|n| n.to_str())
            .unwrap_or(&s.predictions)
            .to_string()
    })
}

/// The method labels of summaries, made distinct: a label shared by several gets its
/// predictions file stem (then, if still shared, its position) so that rows of a table
/// can be told apart.
pub fn method_labels(summaries: &[EvalSummary]) -> Vec<String> {
    let base: Vec<String> = summaries.iter().map(method_label).collect();
    let stem = |s: &EvalSummary| {
        std::path::Path::new(&s.predictions)
            .file_stem()
            .and_then(|n| n.to_str())
            .unwrap_or(&s.predictions)
            .to_string()
    };
    let mut out: Vec<String> = base
        .iter()
        .zip(summaries)
        .map(|(b, s)| {
            if base.iter().filter(|x| *x == b).count() > 1 && *b != stem(s) {
                format!("{b} ({})", stem(s))
            } else {
                b.clone()
            }
        })
        .collect();
    let snapshot = out.clone();
    for (i, l) in out.iter_mut().enumerate() {
        if snapshot.iter().filter(|x| *x == l).count() > 1 {
            let k = snapshot[..=i].iter().filter(|x| *x == l).count();
            *l = format!("{l} #{k}");
        }
    }
    out
}

/// The condition of a summary: sidecar `condition`, else –.
pub fn condition_label(s: &EvalSummary) -> String {
    meta_str(s, "condition").unwrap_or_else(|| MISSING.to_string())
}

fn pct(v: f64) -> Cell {
    Cell::from(format!("{:.1}", v * 100.0))
}

/// Builds the table of `kind` from summaries.
pub fn build(kind: TableKind, summaries: &[EvalSummary]) -> Table {
    match kind {
        TableKind::Comparison => comparison(summaries),
        TableKind::Ablation => ablation(summaries),
        TableKind::Timing => timing(summaries),
        TableKind::Bop => bop(summaries),
        TableKind::Summary => overview(summaries),
    }
}

/// One row per summary: instances, mean accuracy and AUC over the objects (%), the mean
/// ADD(-S) error (mm) over the instances with an estimate, and the instances without one.
fn overview(summaries: &[EvalSummary]) -> Table {
    let header: Vec<String> = [
        "condition",
        "method",
        "instances",
        "accuracy",
        "AUC",
        "mean_error_mm",
        "no_estimate",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut align = vec![Align::Left, Align::Left];
    align.extend(std::iter::repeat_n(Align::Right, 5));
    let labels = method_labels(summaries);
    let rows = summaries
        .iter()
        .zip(labels)
        .map(|(s, label)| {
            let n: usize = s.objects.iter().map(|o| o.n).sum();
            let missing: usize = s.objects.iter().map(|o| o.missing).sum();
            let auc = if s.objects.is_empty() {
                MISSING.into()
            } else {
                pct(s.objects.iter().map(|o| o.auc).sum::<f64>() / s.objects.len() as f64)
            };
            // weighted by the instances that have an estimate (what each object's mean is over)
            let (sum, k) = s.objects.iter().fold((0.0, 0usize), |(sum, k), o| {
                let with = o.n - o.missing.min(o.n);
                match o.mean_error_mm {
                    Some(e) if with > 0 => (sum + e * with as f64, k + with),
                    _ => (sum, k),
                }
            });
            let err = if k > 0 {
                Cell::from(format!("{:.1}", sum / k as f64))
            } else {
                Cell::from(MISSING)
            };
            vec![
                condition_label(s).into(),
                label.into(),
                Cell::from(n.to_string()),
                pct(s.mean_accuracy),
                auc,
                err,
                Cell::from(missing.to_string()),
            ]
        })
        .collect();
    Table {
        header,
        align,
        rows,
    }
}

/// BOP's per-dataset leaderboard table: one row per summary, AR values with three
/// decimals as on bop.felk.cvut.cz (CSV: the exact fractions), – where not computed.
fn bop(summaries: &[EvalSummary]) -> Table {
    use crate::metrics::bop::BopMetric;
    let header: Vec<String> = [
        "method",
        "condition",
        "split",
        "AR",
        "AR_VSD",
        "AR_MSSD",
        "AR_MSPD",
        "time_s",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut align = vec![Align::Left, Align::Left, Align::Left];
    align.extend(std::iter::repeat_n(Align::Right, 5));
    let cell = |v: Option<f64>, digits: usize| match v {
        Some(x) => Cell {
            text: format!("{x:.digits$}"),
            csv: Some(format!("{x}")),
        },
        None => Cell {
            text: MISSING.into(),
            csv: Some(String::new()),
        },
    };
    let labels = method_labels(summaries);
    let rows = summaries
        .iter()
        .zip(labels)
        .map(|(s, label)| {
            let b = s.bop.as_ref();
            let m = |k: BopMetric| b.and_then(|b| b.metric(k)).map(|x| x.ar);
            vec![
                label.into(),
                condition_label(s).into(),
                s.split.as_str().into(),
                cell(b.and_then(|b| b.ar), 3),
                cell(m(BopMetric::Vsd), 3),
                cell(m(BopMetric::Mssd), 3),
                cell(m(BopMetric::Mspd), 3),
                cell(b.map(|b| b.time_per_image_s).filter(|t| *t >= 0.0), 3),
            ]
        })
        .collect();
    Table {
        header,
        align,
        rows,
    }
}

/// Summaries without BOP scores (for `table --kind bop`'s warning).
pub fn without_bop(summaries: &[EvalSummary]) -> Vec<String> {
    summaries
        .iter()
        .filter(|s| s.bop.is_none())
        .map(|s| s.predictions.clone())
        .collect()
}

fn comparison(summaries: &[EvalSummary]) -> Table {
    let mut objects: Vec<String> = Vec::new();
    for s in summaries {
        for o in &s.objects {
            if !objects.contains(&o.name) {
                objects.push(o.name.clone());
            }
        }
    }
    let mut header = vec!["condition".to_string(), "method".to_string()];
    header.extend(objects.iter().cloned());
    header.push("mean".into());
    let mut align = vec![Align::Left, Align::Left];
    align.extend(std::iter::repeat_n(Align::Right, objects.len() + 1));
    let labels = method_labels(summaries);
    let rows = summaries
        .iter()
        .zip(labels)
        .map(|(s, label)| {
            let mut row: Vec<Cell> = vec![condition_label(s).into(), label.into()];
            for name in &objects {
                row.push(
                    s.objects
                        .iter()
                        .find(|o| &o.name == name)
                        .map_or_else(|| Cell::from(MISSING), |o| pct(o.accuracy)),
                );
            }
            row.push(pct(s.mean_accuracy));
            row
        })
        .collect();
    Table {
        header,
        align,
        rows,
    }
}

fn object_keys(summaries: &[EvalSummary], field: &str, preferred: &[&str]) -> Vec<String> {
    let mut keys: Vec<String> = Vec::new();
    for p in preferred {
        if summaries
            .iter()
            .any(|s| meta_obj(s, field).is_some_and(|m| m.contains_key(*p)))
        {
            keys.push(p.to_string());
        }
    }
    for s in summaries {
        if let Some(m) = meta_obj(s, field) {
            for k in m.keys() {
                if !keys.contains(k) {
                    keys.push(k.clone());
                }
            }
        }
    }
    keys
}

fn meta_obj<'a>(s: &'a EvalSummary, field: &str) -> Option<&'a serde_json::Map<String, Value>> {
    s.metadata.as_ref()?.get(field)?.as_object()
}

fn ablation(summaries: &[EvalSummary]) -> Table {
    let flags = object_keys(
        summaries,
        "variant",
        &["dehaze", "attention", "kp_loss", "distill"],
    );
    let mut header = vec!["method".to_string()];
    header.extend(flags.iter().cloned());
    header.push("mean".into());
    let mut align = vec![Align::Left];
    align.extend(std::iter::repeat_n(Align::Center, flags.len()));
    align.push(Align::Right);
    let labels = method_labels(summaries);
    let rows = summaries
        .iter()
        .zip(labels)
        .map(|(s, label)| {
            let mut row: Vec<Cell> = vec![label.into()];
            for f in &flags {
                // a flag is ✓ or –; a setting (the depth completion's method, the share
                // of points distilled) shows its value
                let v = meta_obj(s, "variant").and_then(|m| m.get(f));
                let (text, csv) = match v {
                    Some(Value::Bool(b)) => {
                        (if *b { CHECK } else { MISSING }.to_string(), b.to_string())
                    }
                    Some(Value::String(x)) => (x.clone(), x.clone()),
                    Some(Value::Number(x)) => (x.to_string(), x.to_string()),
                    _ => (MISSING.to_string(), String::new()),
                };
                row.push(Cell {
                    text,
                    csv: Some(csv),
                });
            }
            row.push(pct(s.mean_accuracy));
            row
        })
        .collect();
    Table {
        header,
        align,
        rows,
    }
}

fn timing(summaries: &[EvalSummary]) -> Table {
    // pipeline order, then any other stage, `total` last; no column that is 0 everywhere
    // (and the refinement, recorded apart by `infer --refine`, in its place and in the total)
    let mut stages = object_keys(summaries, "timing_ms", &TIMING_STAGES);
    if summaries.iter().any(|s| refine_ms_per_frame(s).is_some())
        && !stages.iter().any(|s| s == "refine")
    {
        let at = stages.iter().position(|s| s == "total");
        stages.insert(at.unwrap_or(stages.len()), "refine".into());
    }
    if let Some(i) = stages.iter().position(|s| s == "total") {
        let t = stages.remove(i);
        stages.push(t);
    }
    let value = |s: &EvalSummary, st: &str| {
        let recorded = |k: &str| {
            meta_obj(s, "timing_ms")
                .and_then(|m| m.get(k))
                .and_then(Value::as_f64)
        };
        let refine = recorded("refine").or_else(|| refine_ms_per_frame(s));
        match st {
            "refine" => refine,
            "total" if recorded("refine").is_none() => {
                recorded("total").map(|t| t + refine.unwrap_or(0.0))
            }
            _ => recorded(st),
        }
    };
    // a column that shows 0.0 everywhere says nothing
    stages.retain(|st| {
        summaries
            .iter()
            .any(|s| value(s, st).is_some_and(|v| v.abs() >= 0.05))
    });
    let mut header = vec!["method".to_string()];
    header.extend(stages.iter().map(|s| format!("{s}_ms")));
    let mut align = vec![Align::Left];
    align.extend(std::iter::repeat_n(Align::Right, stages.len()));
    let labels = method_labels(summaries);
    let rows = summaries
        .iter()
        .zip(labels)
        .map(|(s, label)| {
            let mut row: Vec<Cell> = vec![label.into()];
            for st in &stages {
                row.push(
                    value(s, st)
                        .map_or_else(|| Cell::from(MISSING), |v| Cell::from(format!("{v:.1}"))),
                );
            }
            row
        })
        .collect();
    Table {
        header,
        align,
        rows,
    }
}

/// Summaries whose predictions carry no per-stage timing (`timing_ms` in the sidecar):
/// their predictions files, for a note beside the timing table.
pub fn without_timing(summaries: &[EvalSummary]) -> Vec<String> {
    summaries
        .iter()
        .filter(|s| meta_obj(s, "timing_ms").is_none_or(|m| m.is_empty()))
        .map(|s| s.predictions.clone())
        .collect()
}

fn latex_escape(s: &str) -> String {
    let mut out = String::new();
    for ch in s.chars() {
        match ch {
            '\\' => out.push_str("\\textbackslash{}"),
            '&' | '%' | '$' | '#' | '_' | '{' | '}' => {
                out.push('\\');
                out.push(ch);
            }
            '~' => out.push_str("\\textasciitilde{}"),
            '^' => out.push_str("\\textasciicircum{}"),
            '✓' => out.push_str("\\checkmark"),
            '–' => out.push_str("--"),
            _ => out.push(ch),
        }
    }
    out
}

fn pad(s: &str, width: usize, align: Align) -> String {
    let n = s.chars().count();
    let fill = width.saturating_sub(n);
    match align {
        Align::Left => format!("{s}{}", " ".repeat(fill)),
        Align::Right => format!("{}{s}", " ".repeat(fill)),
        Align::Center => {
            let l = fill / 2;
            format!("{}{s}{}", " ".repeat(l), " ".repeat(fill - l))
        }
    }
}

impl Table {
    /// Renders the table.
    pub fn render(&self, format: TableFormat) -> String {
        match format {
            TableFormat::Text => self.text(),
            TableFormat::Markdown => self.markdown(),
            TableFormat::Latex => self.latex(),
            TableFormat::Csv => self.csv(),
        }
    }

    fn widths(&self) -> Vec<usize> {
        (0..self.header.len())
            .map(|c| {
                self.rows
                    .iter()
                    .map(|r| r[c].text.chars().count())
                    .chain(std::iter::once(self.header[c].chars().count()))
                    .max()
                    .unwrap_or(0)
            })
            .collect()
    }

    fn text(&self) -> String {
        let w = self.widths();
        let line = |cells: Vec<&str>| {
            let parts: Vec<String> = cells
                .iter()
                .enumerate()
                .map(|(c, s)| pad(s, w[c], self.align[c]))
                .collect();
            parts.join("  ").trim_end().to_string() + "\n"
        };
        let mut out = line(self.header.iter().map(String::as_str).collect());
        for r in &self.rows {
            out.push_str(&line(r.iter().map(|c| c.text.as_str()).collect()));
        }
        out
    }

    fn markdown(&self) -> String {
        let w: Vec<usize> = self.widths().into_iter().map(|x| x.max(3)).collect();
        let row = |cells: Vec<&str>| {
            let parts: Vec<String> = cells
                .iter()
                .enumerate()
                .map(|(c, s)| pad(s, w[c], self.align[c]))
                .collect();
            format!("| {} |\n", parts.join(" | "))
        };
        let mut out = row(self.header.iter().map(String::as_str).collect());
        let seps: Vec<String> = self
            .align
            .iter()
            .zip(&w)
            .map(|(a, &n)| match a {
                Align::Left => "-".repeat(n),
                Align::Right => format!("{}:", "-".repeat(n - 1)),
                Align::Center => format!(":{}:", "-".repeat(n - 2)),
            })
            .collect();
        out.push_str(&format!("| {} |\n", seps.join(" | ")));
        for r in &self.rows {
            out.push_str(&row(r.iter().map(|c| c.text.as_str()).collect()));
        }
        out
    }

    fn latex(&self) -> String {
        let spec: String = self
            .align
            .iter()
            .map(|a| match a {
                Align::Left => 'l',
                Align::Right => 'r',
                Align::Center => 'c',
            })
            .collect();
        let mut out = String::from("% needs \\usepackage{booktabs}");
        if self.rows.iter().flatten().any(|c| c.text.contains('✓')) {
            out.push_str(" and \\usepackage{amssymb} (\\checkmark)");
        }
        out.push('\n');
        out.push_str(&format!("\\begin{{tabular}}{{{spec}}}\n\\toprule\n"));
        let head: Vec<String> = self.header.iter().map(|h| latex_escape(h)).collect();
        out.push_str(&format!("{} \\\\\n\\midrule\n", head.join(" & ")));
        for r in &self.rows {
            let cells: Vec<String> = r.iter().map(|c| latex_escape(&c.text)).collect();
            out.push_str(&format!("{} \\\\\n", cells.join(" & ")));
        }
        out.push_str("\\bottomrule\n\\end{tabular}\n");
        out
    }

    fn csv(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        let mut records: Vec<Vec<String>> = vec![self.header.clone()];
        for r in &self.rows {
            records.push(
                r.iter()
                    .map(|c| match (&c.csv, c.text.as_str()) {
                        (Some(v), _) => v.clone(),
                        (None, MISSING) => String::new(),
                        (None, t) => t.to_string(),
                    })
                    .collect(),
            );
        }
        for rec in records {
            // Writing to a Vec cannot fail.
            let _ = w.write_record(&rec);
        }
        String::from_utf8(w.into_inner().unwrap_or_default()).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::eval::ObjectSummary;
    use crate::metrics::Metric;

    fn summary(method: &str, cond: &str, accs: &[(&str, f64)], dehaze: bool) -> EvalSummary {
        let objects: Vec<ObjectSummary> = accs
            .iter()
            .enumerate()
            .map(|(i, (n, a))| ObjectSummary {
                name: n.to_string(),
                obj_id: i as u32,
                metric: Metric::Add,
                n: 10,
                correct: (a * 10.0) as usize,
                accuracy: *a,
                auc: 0.5,
                missing: 0,
                mean_error_mm: None,
                diameter_mm: 100.0,
            })
            .collect();
        let mean = accs.iter().map(|a| a.1).sum::<f64>() / accs.len() as f64;
        let meta = serde_json::json!({"method": method, "condition": cond,
            "variant": {"dehaze": dehaze, "distill": true},
            "timing_ms": {"network": 12.25, "total": 20.0}});
        EvalSummary {
            schema_version: 1,
            predictions: format!("{method}.csv"),
            split: "test".into(),
            threshold: 0.1,
            targets: String::new(),
            ignored_instances: 0,
            objects,
            mean_accuracy: mean,
            metadata: meta.as_object().cloned(),
            bop: None,
        }
    }

    #[test]
    fn comparison_markdown() {
        let s = vec![
            summary(
                "FFB6D",
                "aerosol",
                &[("cat", 0.595), ("glue", 0.287)],
                false,
            ),
            summary("RA6D", "aerosol", &[("cat", 0.809)], true),
        ];
        let md = build(TableKind::Comparison, &s).render(TableFormat::Markdown);
        let expected = "\
| condition | method |  cat | glue | mean |
| --------- | ------ | ---: | ---: | ---: |
| aerosol   | FFB6D  | 59.5 | 28.7 | 44.1 |
| aerosol   | RA6D   | 80.9 |    – | 80.9 |
";
        assert_eq!(md, expected);
    }

    #[test]
    fn ablation_marks_and_latex() {
        let s = vec![
            summary("full", "aerosol", &[("cat", 0.5)], true),
            summary("no dehaze", "aerosol", &[("cat", 0.25)], false),
        ];
        let t = build(TableKind::Ablation, &s);
        assert_eq!(t.header, vec!["method", "dehaze", "distill", "mean"]);
        let tex = t.render(TableFormat::Latex);
        assert!(
            tex.contains("full & \\checkmark & \\checkmark & 50.0 \\\\"),
            "{tex}"
        );
        assert!(
            tex.contains("no dehaze & -- & \\checkmark & 25.0 \\\\"),
            "{tex}"
        );
        let csv = t.render(TableFormat::Csv);
        assert!(csv.contains("no dehaze,false,true,25.0"), "{csv}");
    }

    #[test]
    fn timing_counts_the_refinement_infer_records_apart() {
        // 30 estimates refined (24 + 6 kept) at 8 ms each over 10 frames: 24 ms a frame,
        // in its own column and in the total (20 + 24)
        let plain = summary("RA6D", "aerosol", &[("cat", 0.5)], true);
        let mut refined = summary("RA6D+refine", "aerosol", &[("cat", 0.5)], true);
        let m = refined.metadata.as_mut().unwrap();
        m.insert("frames".into(), 10.into());
        m.insert(
            "refine".into(),
            serde_json::json!({"accepted": 24, "kept": 6, "ms_per_object": 8.0}),
        );
        let t = build(TableKind::Timing, &[plain, refined]);
        assert_eq!(
            t.header,
            vec!["method", "network_ms", "refine_ms", "total_ms"]
        );
        let csv = t.render(TableFormat::Csv);
        assert!(csv.contains("RA6D,12.2,,20.0"), "{csv}");
        assert!(csv.contains("RA6D+refine,12.2,24.0,44.0"), "{csv}");
    }

    #[test]
    fn ablation_shows_a_setting_by_its_value() {
        // the Son et al. row's completion method and a student's distilled share are
        // settings, not flags: shown as they are, and – where absent or null
        let mut son = summary("son", "aerosol", &[("cat", 0.5)], true);
        let mut all = summary("all points", "aerosol", &[("cat", 0.25)], true);
        let set = |s: &mut EvalSummary, k: &str, v: serde_json::Value| {
            let m = s.metadata.as_mut().unwrap();
            m["variant"].as_object_mut().unwrap().insert(k.into(), v);
        };
        set(&mut son, "depth_completion", "ipbasic".into());
        set(&mut son, "distill_top", serde_json::Value::Null);
        set(&mut all, "depth_completion", serde_json::Value::Null);
        set(&mut all, "distill_top", 1.0.into());
        let t = build(TableKind::Ablation, &[son, all]);
        assert_eq!(
            t.header,
            vec![
                "method",
                "dehaze",
                "distill",
                "depth_completion",
                "distill_top",
                "mean"
            ]
        );
        let md = t.render(TableFormat::Markdown);
        assert!(
            md.contains(
                "| son        |   ✓    |    ✓    |     ipbasic      |      –      | 50.0 |"
            ),
            "{md}"
        );
        assert!(
            md.contains(
                "| all points |   ✓    |    ✓    |        –         |     1.0     | 25.0 |"
            ),
            "{md}"
        );
        let csv = t.render(TableFormat::Csv);
        assert!(csv.contains("son,true,true,ipbasic,,50.0"), "{csv}");
        assert!(csv.contains("all points,true,true,,1.0,25.0"), "{csv}");
    }

    #[test]
    fn summary_weights_the_mean_error_by_the_instances_with_an_estimate() {
        let mut s = summary("RA6D", "aerosol", &[("cat", 0.5), ("glue", 0.25)], true);
        // cat: 10 instances, 2 without an estimate, 10 mm over the other 8;
        // glue: 4 instances, all estimated, 40 mm → (8·10 + 4·40) / 12 = 20.0 mm
        s.objects[0].missing = 2;
        s.objects[0].mean_error_mm = Some(10.0);
        s.objects[0].auc = 0.5;
        s.objects[1].n = 4;
        s.objects[1].mean_error_mm = Some(40.0);
        s.objects[1].auc = 0.7;
        // no estimate at all: no mean error (– in the text formats, empty in CSV)
        let mut none = summary("FFB6D", "aerosol", &[("cat", 0.0)], false);
        none.objects[0].missing = 10;
        let t = build(TableKind::Summary, &[s, none]);
        assert_eq!(
            t.render(TableFormat::Csv),
            "condition,method,instances,accuracy,AUC,mean_error_mm,no_estimate\n\
             aerosol,RA6D,14,37.5,60.0,20.0,2\n\
             aerosol,FFB6D,10,0.0,50.0,,10\n"
        );
    }

    #[test]
    fn timing_columns_in_stage_order() {
        let s = vec![summary("RA6D", "aerosol", &[("cat", 0.5)], true)];
        let t = build(TableKind::Timing, &s);
        assert_eq!(t.header, vec!["method", "network_ms", "total_ms"]);
        assert_eq!(
            t.render(TableFormat::Csv),
            "method,network_ms,total_ms\nRA6D,12.2,20.0\n"
        );
    }
}
