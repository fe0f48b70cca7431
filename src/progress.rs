//! Progress reporting without a terminal dependency: library loops call a [`Progress`]
//! and the command line plugs in a progress bar (or nothing). Also the parallel batch
//! runner of the per-frame commands, which reports each bad frame and goes on.

/// Receives progress from long library loops. Implementations must be cheap and
/// thread-safe: `inc` is called from worker threads.
pub trait Progress: Sync {
    /// A loop over `len` items called `what` starts.
    fn start(&self, _len: u64, _what: &str) {}
    /// `n` more items are done.
    fn inc(&self, _n: u64) {}
    /// The loop ended.
    fn finish(&self) {}
}

/// Ignores progress.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {}

/// What a batch over frames did.
#[derive(Debug, Default)]
pub struct BatchReport {
    /// Items processed now.
    pub done: usize,
    /// Items kept from an earlier run (outputs existed).
    pub kept: usize,
    /// Items that failed, with their errors (the others went on).
    pub failed: Vec<crate::Error>,
}

/// Runs `f` on every item in parallel; `f` returns `Ok(true)` when it wrote outputs,
/// `Ok(false)` when it kept existing ones.
pub fn run_batch<T: Sync>(
    items: &[T],
    what: &str,
    progress: &dyn Progress,
    f: impl Fn(&T) -> crate::Result<bool> + Sync,
) -> BatchReport {
    use rayon::prelude::*;
    progress.start(items.len() as u64, what);
    let results: Vec<crate::Result<bool>> = items
        .par_iter()
        .map(|it| {
            let r = f(it);
            progress.inc(1);
            r
        })
        .collect();
    progress.finish();
    let mut rep = BatchReport::default();
    for r in results {
        match r {
            Ok(true) => rep.done += 1,
            Ok(false) => rep.kept += 1,
            Err(e) => rep.failed.push(e),
        }
    }
    rep
}
