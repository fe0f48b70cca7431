//! `ra6d refine`: estimates a few mm and degrees off come back onto the depth; the CSV
//! keeps its rows, adds the image's refinement time, and gets a sidecar; bad usage exits 2.

use crate::util::{ra6d, s};
use nalgebra::{Rotation3, Vector3};
use ra6d::dataset::results::{self, Estimate, Sidecar};
use ra6d::geometry::Pose;
use std::path::Path;

/// A small synthetic test split and start poses 4–6 mm and 3° off the ground truth.
fn fixture(root: &Path) -> Vec<Estimate> {
    ra6d(&[
        "synth",
        "--out",
        s(root),
        "--objects",
        "cat,ballvalve",
        "--frames",
        "2",
        "--splits",
        "test",
        "--seed",
        "5",
        "-q",
    ])
    .expect_code(0);
    let ds = ra6d::dataset::Dataset::open(root).unwrap();
    let mut out = Vec::new();
    for scene in ds.scenes("test").unwrap() {
        let gt = ra6d::dataset::bop::read_scene_gt(&scene.gt_path()).unwrap();
        let info = ra6d::dataset::bop::read_scene_gt_info(&scene.gt_info_path()).unwrap();
        for (im, list) in gt {
            for (k, g) in list.iter().enumerate() {
                if info[&im][k].visib_fract.unwrap_or(0.0) < 0.5 {
                    continue;
                }
                let p = g.pose();
                let i = out.len() as f64;
                let r = Rotation3::from_axis_angle(
                    &nalgebra::Unit::new_normalize(Vector3::new(1.0, i, 0.5)),
                    3f64.to_radians(),
                );
                let dir = Vector3::new(i.cos(), i.sin(), 0.3).normalize();
                out.push(Estimate {
                    scene_id: scene.id,
                    im_id: im,
                    obj_id: g.obj_id,
                    score: 1.0,
                    pose: Pose::new(r.matrix() * p.r, p.t + dir * (4.0 + (i % 3.0))),
                    time: 0.25,
                });
            }
        }
    }
    let csv = root.join("start.csv");
    results::write_estimates(&csv, &out).unwrap();
    Sidecar::new("start", "clean", &ds, "test")
        .unwrap()
        .write(&csv)
        .unwrap();
    out
}

fn mean_add(root: &Path, csv: &str) -> f64 {
    let errs = root.join("errors.csv");
    ra6d(&[
        "eval",
        "--dataset",
        s(root),
        "--predictions",
        s(&root.join(csv)),
        "--errors",
        s(&errs),
        "--min-visib",
        "0.5",
        "-q",
    ])
    .expect_code(0);
    let mut r = csv::Reader::from_path(&errs).unwrap();
    let v: Vec<f64> = r
        .deserialize::<ra6d::metrics::eval::InstanceResult>()
        .map(|x| x.unwrap().error_mm.unwrap())
        .collect();
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn refine_pulls_estimates_onto_the_depth() {
    let t = tempfile::tempdir().unwrap();
    let start = fixture(t.path());
    assert!(start.len() >= 3);
    let out = t.path().join("refined.csv");
    let start_csv = t.path().join("start.csv");
    let refine = |extra: &[&str], out: &Path| {
        let mut a = vec![
            "refine",
            "--dataset",
            s(t.path()),
            "--predictions",
            s(&start_csv),
        ];
        a.extend_from_slice(extra);
        a.extend_from_slice(&["--out", s(out)]);
        ra6d(&a)
    };
    let w = t.path().join("w.csv");
    refine(&["-q"], &out).expect_code(0);
    let got = results::read_estimates(&out, results::RotationCheck::Strict)
        .unwrap()
        .estimates;
    assert_eq!(got.len(), start.len());
    // same rows in the same order; time = input time + one value per image
    let mut per_image = std::collections::HashMap::new();
    for (a, b) in start.iter().zip(&got) {
        assert_eq!(
            (a.scene_id, a.im_id, a.obj_id),
            (b.scene_id, b.im_id, b.obj_id)
        );
        assert!(b.time > a.time);
        let d = per_image.entry((b.scene_id, b.im_id)).or_insert(b.time);
        assert_eq!(*d, b.time);
    }
    let side = Sidecar::read(&out).unwrap().unwrap();
    assert_eq!(side.method, "start + refine");
    assert_eq!(side.condition, "clean");
    assert_eq!(side.split.as_deref(), Some("test"));
    assert!(side.extra.contains_key("refine"));
    // the clean depth is exact up to the sensor model: errors shrink
    let (before, after) = (
        mean_add(t.path(), "start.csv"),
        mean_add(t.path(), "refined.csv"),
    );
    assert!(
        after < 0.5 * before,
        "mean ADD(-S) {before:.2} → {after:.2} mm"
    );
    // aerosol depth without attention maps: explicit weighting is an error naming them
    let o = refine(&["--condition", "aerosol", "--weight", "attention"], &w);
    o.expect_code(2);
    assert!(o.stderr.contains("attention"), "{}", o.stderr);
    assert!(!w.exists());
    // the global search from 12 starts: as good here, and recorded in the sidecar
    refine(
        &["--hypotheses", "12", "-q"],
        &t.path().join("searched.csv"),
    )
    .expect_code(0);
    let searched = mean_add(t.path(), "searched.csv");
    assert!(searched < 0.5 * before, "{before:.2} → {searched:.2} mm");
    let side = Sidecar::read(&t.path().join("searched.csv"))
        .unwrap()
        .unwrap();
    assert_eq!(side.extra["refine"]["config"]["hypotheses"], 12, "{side:?}");
    for bad in ["7", "-1", "x"] {
        let o = refine(&["--hypotheses", bad], &w);
        o.expect_code(2);
        assert!(o.stderr.contains("--hypotheses"), "{}", o.stderr);
        assert!(!w.exists());
    }
    // bad levels
    let o = refine(&["--levels", "0.1,-2"], &w);
    o.expect_code(2);
    assert!(o.stderr.contains("--levels"), "{}", o.stderr);
}
