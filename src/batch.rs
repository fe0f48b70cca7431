//! The parallel batch runner of the per-frame commands, which reports each bad frame and
//! goes on, and the shards (`--shard I/N`) that spread a batch over machines.

use crate::progress::Progress;

/// One of `count` disjoint parts of a batch (`--shard I/N`): item `i` belongs to it when
/// `i % count == index`, so that a cluster array job spreads a dataset over machines and
/// the outputs merge by file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This part, `0..count`.
    pub index: usize,
    /// Number of parts (≥ 1).
    pub count: usize,
}

impl Shard {
    /// The whole batch.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Whether item `i` is in this part.
    pub fn keeps(&self, i: usize) -> bool {
        i % self.count == self.index
    }
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("expected I/N (e.g. 0/4), got \"{s}\""))?;
        let index: usize = i
            .trim()
            .parse()
            .map_err(|_| format!("bad shard index \"{i}\""))?;
        let count: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("bad shard count \"{n}\""))?;
        if count == 0 || index >= count {
            return Err(format!("expected 0 ≤ I < N, got {index}/{count}"));
        }
        Ok(Shard { index, count })
    }
}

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

/// Runs `f` in parallel on the items of `shard`; `f` returns `Ok(true)` when it wrote
/// outputs, `Ok(false)` when it kept existing ones.
pub fn run_batch<T: Sync>(
    items: &[T],
    shard: Shard,
    what: &str,
    progress: &dyn Progress,
    f: impl Fn(&T) -> crate::Result<bool> + Sync,
) -> BatchReport {
    use rayon::prelude::*;
    let mine: Vec<&T> = items
        .iter()
        .enumerate()
        .filter(|(i, _)| shard.keeps(*i))
        .map(|(_, t)| t)
        .collect();
    progress.start(mine.len() as u64, what);
    let results: Vec<crate::Result<bool>> = mine
        .par_iter()
        .map(|it| {
            let r = f(*it);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::NoProgress;

    #[test]
    fn shards_partition_a_batch() {
        let s: Shard = "1/3".parse().unwrap();
        assert_eq!(s, Shard { index: 1, count: 3 });
        assert!(
            "3/3".parse::<Shard>().is_err()
                && "0/0".parse::<Shard>().is_err()
                && "x".parse::<Shard>().is_err()
        );
        let items: Vec<usize> = (0..10).collect();
        let mut seen = 0;
        for i in 0..3 {
            let r = run_batch(
                &items,
                Shard { index: i, count: 3 },
                "x",
                &NoProgress,
                |_| Ok(true),
            );
            seen += r.done;
        }
        assert_eq!(seen, 10);
    }
}
