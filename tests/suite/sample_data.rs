//! `sample_data/` is exactly what `ra6d synth` and the GT-noise predictions write.
//!
//! Regenerate with `RA6D_WRITE_SAMPLE_DATA=1 cargo test --release --test tests sample_data`.

use crate::util::{files_below, ra6d};
use std::path::Path;

/// The trained models shipped under `sample_data/models/` (made by `ra6d train` and
/// `ra6d train-dehaze`, see sample_data/README.md): not regenerated here.
pub const TRAINED_MODELS: [&str; 4] = ["teacher", "ra6d", "ffb6d-aerosol", "dehaze"];

fn is_trained_model(rel: &Path) -> bool {
    TRAINED_MODELS
        .iter()
        .any(|m| rel.starts_with(Path::new("models").join(m)))
}

/// The arguments that made `sample_data/` (after `--out DIR`).
pub const SAMPLE_SYNTH_ARGS: [&str; 2] = ["--frames", "1"];

fn write_sample(dir: &Path) {
    let mut args = vec!["-q", "synth", "--out", dir.to_str().unwrap()];
    args.extend_from_slice(&SAMPLE_SYNTH_ARGS);
    ra6d(&args).expect_code(0);
    crate::fixture::write_gt_noise_predictions(dir, "test");
}

#[test]
fn sample_data_regenerates_byte_identical() {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_data");
    if std::env::var_os("RA6D_WRITE_SAMPLE_DATA").is_some() {
        for rel in files_below(&shipped) {
            if rel != Path::new("README.md") && !is_trained_model(&rel) {
                std::fs::remove_file(shipped.join(rel)).unwrap();
            }
        }
        write_sample(&shipped);
    }
    let fresh = tempfile::tempdir().unwrap();
    write_sample(fresh.path());
    let generated = files_below(fresh.path());
    let mut on_disk = files_below(&shipped);
    on_disk.retain(|p| p != Path::new("README.md") && !is_trained_model(p));
    assert_eq!(
        generated, on_disk,
        "sample_data/ holds other files than the generator writes"
    );
    for f in &generated {
        let a = std::fs::read(fresh.path().join(f)).unwrap();
        let b = std::fs::read(shipped.join(f)).unwrap();
        assert!(a == b, "{} differs from a fresh generation", f.display());
    }
}

#[test]
fn shipped_sample_data_validates_and_scores() {
    if std::env::var_os("RA6D_WRITE_SAMPLE_DATA").is_some() {
        return; // the other test is rewriting sample_data/ right now
    }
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
    let doc: serde_json::Value = serde_json::from_str(&e.stdout).unwrap();
    let all = doc.as_array().unwrap();
    assert_eq!(all.len(), 2);
    for j in all {
        assert_eq!(j["schema_version"], 1);
        assert_eq!(j["objects"].as_array().unwrap().len(), 4);
    }
}
