//! What the targets share: the readers that take a path get the input as a file.

use std::path::PathBuf;
use std::sync::OnceLock;

/// Writes `data` to `name` in a temporary folder made once per fuzzing process (and so
/// left behind when libFuzzer exits), returning the file's path.
pub fn file_with(name: &str, data: &[u8]) -> PathBuf {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    let dir = DIR.get_or_init(|| {
        tempfile::Builder::new()
            .prefix("ra6d-fuzz-")
            .tempdir()
            .expect("a temporary folder")
    });
    let p = dir.path().join(name);
    std::fs::write(&p, data).expect("writing the input");
    p
}
