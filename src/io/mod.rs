//! File formats: PNG images (8-bit RGB, 16-bit depth, masks), single-channel float EXR
//! maps, PLY and OBJ meshes and clouds, and atomic writes.
//!
//! Every writer in ra6d goes through [`write_atomic`]: the bytes go to a temporary file
//! in the destination's directory, which is renamed over the destination only when
//! everything was written, so that a killed run never leaves a partial output.

pub mod exr;
pub mod mesh;
pub mod ply;
pub mod png;

use crate::error::{Error, Result};
use std::io::{BufWriter, Write};
use std::path::Path;

/// Writes a file atomically: `fill` writes into a temporary file beside `path`, which
/// then replaces `path`. Parent directories are created. On any error the temporary
/// file is removed and `path` is left as it was.
pub fn write_atomic<F>(path: &Path, fill: F) -> Result<()>
where
    F: FnOnce(&mut dyn Write) -> Result<()>,
{
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    sweep_stale_once(&dir);
    let tmp = tempfile::Builder::new()
        .prefix(&format!("{TMP_PREFIX}{}-", std::process::id()))
        .tempfile_in(&dir)
        .map_err(|e| Error::io(&dir, e))?;
    {
        let mut w = BufWriter::new(tmp.as_file());
        fill(&mut w)?;
        w.flush().map_err(|e| Error::io(path, e))?;
    }
    // tempfile creates 0600 files; outputs are ordinary data files
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))
            .map_err(|e| Error::io(path, e))?;
    }
    tmp.persist(path).map_err(|e| Error::io(path, e.error))?;
    Ok(())
}

/// FNV-1a, 64 bits: a fingerprint of bytes (model weights, an experiment step's command).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Prefix of [`write_atomic`]'s temporary files; the writer's process id follows.
pub const TMP_PREFIX: &str = ".ra6d-tmp-";

/// Whether process `pid` is running (Linux: `/proc`; elsewhere assumed running).
fn process_alive(pid: u32) -> bool {
    if cfg!(target_os = "linux") {
        Path::new("/proc").join(pid.to_string()).exists()
    } else {
        true
    }
}

/// Removes the temporary files that killed runs left in `dir`, once per directory and
/// process: those of a process that no longer runs, and — on systems where that cannot
/// be checked, or for names without a process id (older ra6d) — those more than a day
/// old. A concurrent run's files (another shard writing the same folder) stay.
fn sweep_stale_once(dir: &Path) {
    use std::collections::HashSet;
    use std::sync::{Mutex, OnceLock};
    static SWEPT: OnceLock<Mutex<HashSet<std::path::PathBuf>>> = OnceLock::new();
    // called on every write: look up before allocating the folder's path
    let first = SWEPT
        .get_or_init(|| Mutex::new(HashSet::new()))
        .lock()
        .map(|mut s| !s.contains(dir) && s.insert(dir.to_path_buf()))
        .unwrap_or(false);
    if first {
        sweep_stale(dir);
    }
}

/// See [`sweep_stale_once`]; returns how many files were removed.
pub fn sweep_stale(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let me = std::process::id();
    let day = std::time::Duration::from_secs(24 * 3600);
    let mut removed = 0;
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(rest) = name.to_str().and_then(|n| n.strip_prefix(TMP_PREFIX)) else {
            continue;
        };
        let old = || {
            e.metadata()
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| t.elapsed().ok())
                .is_some_and(|age| age > day)
        };
        let stale = match rest
            .split_once('-')
            .and_then(|(p, _)| p.parse::<u32>().ok())
        {
            Some(pid) if pid == me => false,
            Some(pid) if cfg!(target_os = "linux") => !process_alive(pid),
            _ => old(),
        };
        if stale && std::fs::remove_file(e.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// Writes `bytes` to `path` atomically (see [`write_atomic`]).
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic(path, |w| w.write_all(bytes).map_err(|e| Error::io(path, e)))
}

/// The `kind` of a model directory's `config.json` (`ra6d-pose-net`,
/// `ra6d-dehaze-net`), when the file is JSON with one; read before the typed parse so
/// that one kind of model given for another gets a message that says so.
pub fn model_kind(config: &Path) -> Option<String> {
    let bytes = std::fs::read(config).ok()?;
    let v: serde_json::Value = serde_json::from_slice(&bytes).ok()?;
    v.get("kind")?.as_str().map(str::to_string)
}

/// The error for a model directory of the wrong kind, or `None`.
pub fn wrong_model_kind(config: &Path, want: &str) -> Option<Error> {
    let what = |k: &str| match k {
        "ra6d-pose-net" => Some("a pose model (`ra6d train`)"),
        "ra6d-dehaze-net" => Some("a dehazing model (`ra6d train-dehaze`)"),
        _ => None,
    };
    let got = model_kind(config)?;
    if got == want {
        return None;
    }
    let (Some(g), Some(w)) = (what(&got), what(want)) else {
        return None;
    };
    Some(Error::invalid(
        config,
        "kind",
        format!("this is {g}, not {w}"),
    ))
}

/// Reads a whole file, naming it in the error.
pub fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// Rewrites a safetensors file's JSON header with its keys in order: burn writes the
/// `__metadata__` map in a hash order that changes from run to run, so that the same
/// weights gave other bytes. The tensors and their offsets are untouched.
fn canonical_safetensors_header(path: &Path) -> std::io::Result<()> {
    fn sorted(v: serde_json::Value) -> serde_json::Value {
        match v {
            serde_json::Value::Object(m) => {
                let b: std::collections::BTreeMap<String, serde_json::Value> =
                    m.into_iter().map(|(k, v)| (k, sorted(v))).collect();
                serde_json::to_value(b).unwrap_or_default()
            }
            other => other,
        }
    }
    let bad = |m: &str| std::io::Error::new(std::io::ErrorKind::InvalidData, m.to_string());
    let bytes = std::fs::read(path)?;
    let n = bytes
        .get(..8)
        .map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as usize)
        .ok_or_else(|| bad("safetensors: no header length"))?;
    let header = bytes
        .get(8..8 + n)
        .ok_or_else(|| bad("safetensors: header past the end"))?;
    let v: serde_json::Value =
        serde_json::from_slice(header).map_err(|e| bad(&format!("safetensors header: {e}")))?;
    // serialise a BTreeMap: sorted whatever serde_json's Map keeps
    let b: std::collections::BTreeMap<String, serde_json::Value> = match sorted(v) {
        serde_json::Value::Object(m) => m.into_iter().collect(),
        _ => return Err(bad("safetensors header: not an object")),
    };
    let mut h = serde_json::to_vec(&b).map_err(|e| bad(&e.to_string()))?;
    while h.len() % 8 != 0 {
        h.push(b' ');
    }
    let mut out = Vec::with_capacity(bytes.len());
    out.extend((h.len() as u64).to_le_bytes());
    out.extend(h);
    out.extend(&bytes[8 + n..]);
    std::fs::write(path, out)
}

/// Reads a burn module's weights from the safetensors file `path` into `module`: every
/// tensor must be there and fit (an error names the file and the field `weights`).
pub fn read_safetensors_into<M: burn::store::ModuleSnapshot>(
    path: &Path,
    module: &mut M,
) -> Result<()> {
    use burn::store::SafetensorsStore;
    if !path.exists() {
        return Err(Error::io(
            path,
            std::io::Error::new(std::io::ErrorKind::NotFound, "model weights not found"),
        ));
    }
    let res = module
        .load_from(&mut SafetensorsStore::from_file(path))
        .map_err(|e| Error::malformed(path, "weights", e))?;
    if !res.missing.is_empty() || !res.errors.is_empty() {
        return Err(Error::invalid(
            path,
            "weights",
            format!("missing {:?}, errors {:?}", res.missing, res.errors),
        ));
    }
    Ok(())
}

/// Writes a burn module's weights as safetensors to `path` atomically (a temporary file
/// beside it, mode 0644, then a rename), its header in key order.
pub fn write_safetensors_atomic<M: burn::store::ModuleSnapshot>(
    path: &Path,
    module: &M,
) -> Result<()> {
    use burn::store::SafetensorsStore;
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    // the writer's prefix and process id, so that a kill during burn's own write (which
    // goes through a further temporary, `TMP.PID-N.tmp`) leaves names the sweep knows
    sweep_stale_once(dir);
    let tmp = dir.join(format!("{TMP_PREFIX}{}-{name}", std::process::id()));
    module
        .save_into(&mut SafetensorsStore::from_file(&tmp).overwrite(true))
        .map_err(|e| Error::malformed(path, "weights", e))?;
    canonical_safetensors_header(&tmp).map_err(|e| Error::io(path, e))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(0o644));
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sweep_removes_what_a_killed_weights_write_left() {
        // a kill during burn's write of our temporary leaves `TMP.PID-N.tmp` beside it;
        // 4294967294 is no process (Linux pids stay below 2^22)
        let d = tempfile::tempdir().unwrap();
        let dead = format!("{TMP_PREFIX}4294967294-model.safetensors.4294967294-2.tmp");
        let mine = format!("{TMP_PREFIX}{}-model.safetensors", std::process::id());
        for n in [&dead, &mine, &"model.safetensors".to_string()] {
            std::fs::write(d.path().join(n), b"x").unwrap();
        }
        let removed = sweep_stale(d.path());
        let left = |n: &str| d.path().join(n).exists();
        if cfg!(target_os = "linux") {
            assert_eq!(removed, 1);
            assert!(!left(&dead));
        }
        assert!(left(&mine), "a running writer's temporary stays");
        assert!(left("model.safetensors"));
    }
}
