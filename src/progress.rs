//! Progress reporting without a terminal dependency: library loops call a [`Progress`]
//! and the command line plugs in a progress bar (or nothing).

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
