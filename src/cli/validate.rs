//! `ra6d validate DIR`: one line per problem on stdout; exit 1 when any is found.

use super::{Status, Ui};
use std::path::PathBuf;

/// Check a dataset: every frame listed in the JSON files exists and decodes, sizes agree
/// across rgb / depth / mask / clean / aerosol, depth is 16-bit, cam_K is a plausible
/// pinhole matrix, rotations are orthonormal (1e-3), obj_ids are known, meshes load and
/// their diameters agree with models_info.json (1 %).
///
/// Prints one line per problem (`file: what is wrong (expected …)`) on stdout, or the
/// problems as JSON with --format json. Exit 0 clean, 1 problems found, 2 could not run.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// The dataset folder (holding models/ and split folders); `validate DIR` is short
    /// for `validate --dataset DIR`.
    #[arg(default_value = ".", conflicts_with = "dataset")]
    dir: PathBuf,
    /// The dataset folder.
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Format {
    /// One line per problem (`text` is accepted too).
    #[value(alias = "text")]
    Table,
    Json,
}

#[derive(serde::Serialize)]
struct ProblemRow {
    path: String,
    message: String,
}

#[derive(serde::Serialize)]
struct Report {
    schema_version: u32,
    dataset: String,
    problems: Vec<ProblemRow>,
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let bar = ui.progress();
    let dir = args.dataset.clone().unwrap_or_else(|| args.dir.clone());
    let (problems, checked) = ra6d::dataset::validate::validate_counted(&dir, &bar)?;
    ui.detail(format!(
        "{}: checked {} scenes, {} frames and {} files",
        dir.display(),
        checked.scenes,
        checked.frames,
        checked.files
    ));
    match args.format {
        Format::Table => {
            let text: String = problems.iter().map(|p| format!("{p}\n")).collect();
            super::print_stdout(&text)?;
        }
        Format::Json => {
            let report = Report {
                schema_version: 1,
                dataset: dir.display().to_string(),
                problems: problems
                    .iter()
                    .map(|p| ProblemRow {
                        path: p.path.display().to_string(),
                        message: p.message.clone(),
                    })
                    .collect(),
            };
            super::print_stdout(&(serde_json::to_string_pretty(&report)? + "\n"))?;
        }
    }
    if problems.is_empty() {
        ui.info(format!("{}: no problems found", dir.display()));
        Ok(Status::Ok)
    } else {
        ui.info(format!(
            "{}: {} problem(s) found",
            dir.display(),
            problems.len()
        ));
        Ok(Status::Failed)
    }
}
