//! Helpers: run the binary, capture its output, compare files.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Output of one run of `ra6d`.
#[derive(Debug)]
pub struct Out {
    pub code: i32,
    pub stdout: String,
    pub stderr: String,
}

impl Out {
    /// The exit status and output of a finished process.
    pub fn of(o: std::process::Output) -> Out {
        Out {
            code: o.status.code().unwrap_or(-1),
            stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
        }
    }

    /// Asserts the exit status, showing the output when it differs.
    pub fn expect_code(&self, code: i32) -> &Self {
        assert_eq!(
            self.code, code,
            "exit status\nstdout:\n{}\nstderr:\n{}",
            self.stdout, self.stderr
        );
        self
    }
}

/// Runs `ra6d args…` in `cwd` (default: the crate root).
pub fn ra6d_in(cwd: Option<&Path>, args: &[&str]) -> Out {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_ra6d"));
    cmd.args(args);
    if let Some(d) = cwd {
        cmd.current_dir(d);
    }
    let o = cmd.output().expect("run ra6d");
    Out::of(o)
}

/// Runs `ra6d args…`.
pub fn ra6d(args: &[&str]) -> Out {
    ra6d_in(None, args)
}

/// Every file below `dir`, relative, sorted.
pub fn files_below(dir: &Path) -> Vec<PathBuf> {
    fn walk(base: &Path, d: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                out.push(p.strip_prefix(base).unwrap().to_path_buf());
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

/// A fresh tiny dataset in a temp dir (see `fixture::write_tiny_dataset`).
pub fn sample_copy() -> tempfile::TempDir {
    let t = tempfile::tempdir().unwrap();
    crate::fixture::write_tiny_dataset(t.path());
    t
}

/// `p` as &str.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Asserts that two trees hold the same files with the same bytes.
pub fn assert_same_tree(a: &Path, b: &Path) {
    let fa = files_below(a);
    assert_eq!(fa, files_below(b));
    for f in &fa {
        assert!(
            std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
            "{} differs",
            f.display()
        );
    }
}

/// Runs `ra6d args…` (arguments that need not be text).
pub fn ra6d_os(args: &[&std::ffi::OsStr]) -> Out {
    let o = Command::new(env!("CARGO_BIN_EXE_ra6d"))
        .args(args)
        .output()
        .expect("run ra6d");
    Out::of(o)
}

/// Runs `ra6d args…` under an address-space limit of `bytes` (`ulimit -v`), so that a
/// reader that allocates by a declared count fails the test instead of the machine.
pub fn ra6d_limited(bytes: u64, args: &[&str]) -> Out {
    let quoted: Vec<String> = args
        .iter()
        .map(|a| format!("'{}'", a.replace('\'', "'\\''")))
        .collect();
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -v {}; exec '{}' {}",
            bytes / 1024,
            env!("CARGO_BIN_EXE_ra6d"),
            quoted.join(" ")
        ))
        .output()
        .expect("run ra6d under ulimit");
    Out::of(o)
}
