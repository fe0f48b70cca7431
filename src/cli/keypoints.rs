//! `ra6d keypoints`: FFB6D's farthest-point keypoints for a dataset's objects.

use super::{Status, Ui};
use ra6d::dataset::Dataset;
use std::path::PathBuf;

/// Write `models/keypoints.json`: for every object of `models/models_info.json`, --count
/// keypoints by farthest-point sampling over its mesh's vertices (FFB6D's scheme: the
/// first is the vertex farthest from the bounding-box centre, each next one the vertex
/// farthest from those chosen) and the bounding-box centre, in mm. A BOP dataset has no
/// such file; `train` and `infer` need it. An existing file is kept unless --force.
#[derive(Debug, clap::Args)]
#[command(long_about)]
pub struct Args {
    /// The dataset folder.
    #[arg(long, default_value = ".")]
    dataset: PathBuf,
    /// Keypoints per object (FFB6D: 8).
    #[arg(long, default_value_t = ra6d::dataset::keypoints::DEFAULT_COUNT, value_parser = super::range::at_least(1))]
    count: usize,
    /// Replace an existing keypoints.json.
    #[arg(long)]
    force: bool,
}

pub fn run(args: Args, ui: Ui) -> anyhow::Result<Status> {
    let ds = Dataset::open(&args.dataset)?;
    let path = ra6d::dataset::keypoints::write_keypoints(&ds, args.count, args.force)?;
    ui.info(format!(
        "wrote {} ({} objects, {} keypoints each + centre)",
        path.display(),
        ds.models.len(),
        args.count
    ));
    Ok(Status::Ok)
}
