//! The dataset, split and objects that the per-frame commands share.

use ra6d::dataset::Dataset;
use std::path::PathBuf;

/// Which frames a command works on.
#[derive(Debug, clap::Args)]
pub struct Selection {
    /// The dataset folder.
    #[arg(long, default_value = ".")]
    pub dataset: PathBuf,
    /// The split.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Objects whose frames to use (names or ids); default all.
    #[arg(long, value_name = "LIST")]
    pub objects: Option<String>,
    /// Process only part I of N of the frames (0-based: frame k when k mod N = I), e.g.
    /// `--shard $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT` in a Slurm array; outputs
    /// merge by file.
    #[arg(long, value_name = "I/N", default_value = "0/1")]
    pub shard: ra6d::batch::Shard,
}

impl Selection {
    /// Opens the dataset and resolves the objects (empty when none were named).
    pub fn open(&self) -> anyhow::Result<(Dataset, Vec<u32>)> {
        let ds = Dataset::open(&self.dataset)?;
        let objects = match &self.objects {
            Some(s) => ds.resolve_objects(s)?,
            None => Vec::new(),
        };
        Ok((ds, objects))
    }
}
