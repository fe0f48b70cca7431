//! `sample_data/` is exactly what the fixture generator writes.
//!
//! Regenerate with `RA6D_WRITE_SAMPLE_DATA=1 cargo test --release --test tests sample_data`.

use crate::util::{files_below, ra6d};
use std::path::Path;

#[test]
fn sample_data_regenerates_byte_identical() {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_data");
    if std::env::var_os("RA6D_WRITE_SAMPLE_DATA").is_some() {
        for sub in ["models", "test", "predictions"] {
            let _ = std::fs::remove_dir_all(shipped.join(sub));
        }
        crate::fixture::write_sample_dataset(&shipped);
    }
    let fresh = tempfile::tempdir().unwrap();
    crate::fixture::write_sample_dataset(fresh.path());
    let generated = files_below(fresh.path());
    let mut on_disk = files_below(&shipped);
    on_disk.retain(|p| p != Path::new("README.md"));
    assert_eq!(
        generated, on_disk,
        "sample_data/ holds other files than the generator writes"
    );
    for f in &generated {
        let a = std::fs::read(fresh.path().join(f)).unwrap();
        let b = std::fs::read(shipped.join(f)).unwrap();
        assert!(a == b, "{} differs from a fresh generation", f.display());
    }
    // writing twice gives the same bytes (no time stamps, no unseeded randomness)
    let again = tempfile::tempdir().unwrap();
    crate::fixture::write_sample_dataset(again.path());
    for f in &generated {
        assert_eq!(
            std::fs::read(fresh.path().join(f)).unwrap(),
            std::fs::read(again.path().join(f)).unwrap()
        );
    }
}

#[test]
fn shipped_sample_data_validates_and_scores() {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_data");
    let v = ra6d(&["validate", shipped.to_str().unwrap()]);
    v.expect_code(0);
    assert_eq!(v.stdout, "");
    let e = ra6d(&[
        "eval",
        "--dataset",
        shipped.to_str().unwrap(),
        "--format",
        "json",
    ]);
    e.expect_code(0);
    assert_eq!(e.stdout.lines().count(), 2);
    for line in e.stdout.lines() {
        let j: serde_json::Value = serde_json::from_str(line).unwrap();
        assert_eq!(j["schema_version"], 1);
        assert_eq!(j["objects"].as_array().unwrap().len(), 2);
    }
}
