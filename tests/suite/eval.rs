//! `ra6d eval` on a fixture whose errors can be computed by hand.

use crate::util::{ra6d_in, s};
use nalgebra::{Matrix3, Point3, Vector3};
use ra6d::dataset::bop::{self, ContinuousSymmetry, Extra, GtEntry, ModelInfo};
use ra6d::geometry::{Mesh, Pose};
use std::collections::BTreeMap;
use std::path::Path;

fn info(diameter: f64, name: &str, symmetric: bool) -> ModelInfo {
    ModelInfo {
        diameter,
        min_x: 0.0,
        min_y: 0.0,
        min_z: 0.0,
        size_x: 0.0,
        size_y: 0.0,
        size_z: 0.0,
        symmetries_discrete: Vec::new(),
        symmetries_continuous: if symmetric {
            vec![ContinuousSymmetry {
                axis: [0.0, 0.0, 1.0],
                offset: [0.0; 3],
            }]
        } else {
            Vec::new()
        },
        name: Some(name.into()),
        extra: Extra::new(),
    }
}

/// cube (id 1): the 8 corners of ±10 mm, diameter 20·√3; disk (id 2, symmetric about z):
/// (±110, 0, 0), (0, ±110, 0), diameter 220.
pub fn write_eval_fixture(root: &Path) {
    let cube = Mesh {
        vertices: (0..8)
            .map(|i| {
                Point3::new(
                    [-10.0, 10.0][i & 1],
                    [-10.0, 10.0][(i >> 1) & 1],
                    [-10.0, 10.0][(i >> 2) & 1],
                )
            })
            .collect(),
        ..Mesh::default()
    };
    let disk = Mesh {
        vertices: vec![
            Point3::new(110.0, 0.0, 0.0),
            Point3::new(-110.0, 0.0, 0.0),
            Point3::new(0.0, 110.0, 0.0),
            Point3::new(0.0, -110.0, 0.0),
        ],
        ..Mesh::default()
    };
    ra6d::io::mesh::write_mesh_ply(&root.join("models/obj_000001.ply"), &cube, vec![]).unwrap();
    ra6d::io::mesh::write_mesh_ply(&root.join("models/obj_000002.ply"), &disk, vec![]).unwrap();
    let mut models = BTreeMap::new();
    models.insert(1, info(cube.diameter(), "cube", false));
    models.insert(2, info(220.0, "disk", true));
    bop::write_id_map(&root.join("models/models_info.json"), &models).unwrap();
    let at = |z: f64| Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, z));
    let mut g1 = BTreeMap::new();
    for im in 0..3u32 {
        g1.insert(im, vec![GtEntry::new(1, &at(500.0))]);
    }
    bop::write_id_map(&root.join("test/000001/scene_gt.json"), &g1).unwrap();
    let mut g2 = BTreeMap::new();
    g2.insert(0u32, vec![GtEntry::new(2, &at(400.0))]);
    bop::write_id_map(&root.join("test/000002/scene_gt.json"), &g2).unwrap();
    // image 0: the 0.5-score estimate (3 mm off) beats the exact one scored 0.1;
    // image 1: 4 mm off (threshold 2√3 ≈ 3.46 mm); image 2: no estimate;
    // disk: a half turn about z (ADD 221 mm) lifted 21 mm (ADD-S 21 mm < 22 mm).
    let csv = "scene_id,im_id,obj_id,score,R,t,time\n\
        1,0,1,0.5,1 0 0 0 1 0 0 0 1,3 0 500,0.1\n\
        1,0,1,0.1,1 0 0 0 1 0 0 0 1,0 0 500,0.1\n\
        1,1,1,1,1 0 0 0 1 0 0 0 1,0 4 500,0.1\n\
        2,0,2,1,-1 0 0 0 -1 0 0 0 1,0 0 421,0.1\n\
        9,0,1,1,1 0 0 0 1 0 0 0 1,0 0 500,0.1\n";
    std::fs::create_dir_all(root.join("predictions")).unwrap();
    std::fs::write(root.join("predictions/p.csv"), csv).unwrap();
}

#[test]
fn errors_csv_exact_bytes() {
    let t = tempfile::tempdir().unwrap();
    write_eval_fixture(t.path());
    let out = ra6d_in(
        Some(t.path()),
        &["eval", "--errors", "errors.csv", "--format", "csv"],
    );
    out.expect_code(0);
    assert!(
        out.stderr
            .contains("1 estimate(s) for images or objects without GT"),
        "{}",
        out.stderr
    );
    let got = std::fs::read_to_string(t.path().join("errors.csv")).unwrap();
    // threshold_mm: 0.1 × 20√3 and 0.1 × 220, as f64
    let thr = 0.1 * (1200f64).sqrt();
    let expected = format!(
        "scene_id,im_id,obj_id,add_mm,adds_mm,metric,error_mm,threshold_mm,correct,gt_index,score,predictions\n\
         1,0,1,3.0,3.0,add,3.0,{thr},true,0,0.5,./predictions/p.csv\n\
         1,1,1,4.0,4.0,add,4.0,{thr},false,0,1.0,./predictions/p.csv\n\
         1,2,1,,,add,,{thr},false,0,,./predictions/p.csv\n\
         2,0,2,221.0,21.0,adds,21.0,22.0,true,0,1.0,./predictions/p.csv\n"
    );
    assert_eq!(got, expected);
}

#[test]
fn json_summary_exact_bytes() {
    let t = tempfile::tempdir().unwrap();
    write_eval_fixture(t.path());
    let out = ra6d_in(
        Some(t.path()),
        &["eval", "--format", "json", "--objects", "disk,cube"],
    );
    out.expect_code(0);
    // cube: errors 3, 4, missing of n = 3 → accuracy 1/3;
    // AUC (VOCap): (3 − 0)·1/3 + (4 − 3)·2/3 + (100 − 4)·2/3 = 65 2/3 → /100.
    // disk: ADD-S 21 → correct; VOCap credits the interval up to each error with the
    // accuracy reached at it (an upper Riemann sum): 21·1 + 79·1 = 100 → 1.0.
    let cube_auc: f64 = (3.0 * (1.0 / 3.0) + 1.0 * (2.0 / 3.0) + 96.0 * (2.0 / 3.0)) / 100.0;
    let diam = (1200f64).sqrt();
    let expected = format!(
        "{{\"schema_version\":1,\"predictions\":\"./predictions/p.csv\",\"split\":\"test\",\"threshold\":0.1,\
\"targets\":\"visib_fract >= 0.1\",\"ignored_instances\":0,\
\"objects\":[{{\"name\":\"disk\",\"obj_id\":2,\"metric\":\"adds\",\"n\":1,\"correct\":1,\"accuracy\":1.0,\"auc\":1.0,\"missing\":0,\"mean_error_mm\":21.0,\"diameter_mm\":220.0}},\
{{\"name\":\"cube\",\"obj_id\":1,\"metric\":\"add\",\"n\":3,\"correct\":1,\"accuracy\":0.3333333333333333,\"auc\":{cube_auc:?},\"missing\":1,\"mean_error_mm\":3.5,\"diameter_mm\":{diam:?}}}],\
\"mean_accuracy\":0.6666666666666666}}\n"
    );
    assert_eq!(out.stdout, expected);
    assert!((cube_auc - 0.656_666_666_666_666_7).abs() < 1e-12);
}

#[test]
fn symmetric_flag_and_threshold_change_the_verdict() {
    let t = tempfile::tempdir().unwrap();
    write_eval_fixture(t.path());
    // --symmetric cube: ADD-S of the cube cases equals ADD here (pure shifts).
    let out = ra6d_in(
        Some(t.path()),
        &["eval", "--format", "csv", "--symmetric", "cube"],
    );
    out.expect_code(0);
    assert!(
        out.stdout.contains("./predictions/p.csv,cube,1,adds,3,1,"),
        "{}",
        out.stdout
    );
    // threshold 0.2: 4 mm < 6.93 mm, the cube gets 2 of 3
    let out = ra6d_in(
        Some(t.path()),
        &["eval", "--format", "csv", "--threshold", "0.2"],
    );
    assert!(
        out.stdout.contains("./predictions/p.csv,cube,1,add,3,2,"),
        "{}",
        out.stdout
    );
    // markdown and table formats render
    let md = ra6d_in(Some(t.path()), &["eval", "--format", "markdown"]);
    md.expect_code(0);
    assert!(md.stdout.starts_with("| predictions"), "{}", md.stdout);
    let tb = ra6d_in(Some(t.path()), &["eval", "--dataset", s(t.path())]);
    tb.expect_code(0);
    assert!(tb.stdout.contains("mean"), "{}", tb.stdout);
}

#[test]
fn model_points_sample_is_seeded() {
    let t = tempfile::tempdir().unwrap();
    write_eval_fixture(t.path());
    let a = ra6d_in(
        Some(t.path()),
        &[
            "eval",
            "--format",
            "json",
            "--model-points",
            "3",
            "--seed",
            "5",
        ],
    );
    let b = ra6d_in(
        Some(t.path()),
        &[
            "eval",
            "--format",
            "json",
            "--model-points",
            "3",
            "--seed",
            "5",
        ],
    );
    a.expect_code(0);
    assert_eq!(a.stdout, b.stdout);
}

#[test]
fn predictions_for_another_split_or_other_ground_truth_are_refused() {
    let t = tempfile::tempdir().unwrap();
    write_eval_fixture(t.path());
    // a train split with the same scene and image ids (as synth's splits have)
    for scene in ["000001", "000002"] {
        let from = t.path().join("test").join(scene).join("scene_gt.json");
        let to = t.path().join("train").join(scene);
        std::fs::create_dir_all(&to).unwrap();
        std::fs::copy(&from, to.join("scene_gt.json")).unwrap();
    }
    let ds = ra6d::dataset::Dataset::open(t.path()).unwrap();
    let csv = t.path().join("predictions/p.csv");
    let side = ra6d::dataset::results::Sidecar::new("m", "clean", &ds, "test").unwrap();
    side.write(&csv).unwrap();
    let args = |split: &'static str| {
        vec![
            "eval",
            "--predictions",
            "predictions/p.csv",
            "--split",
            split,
            "--format",
            "json",
        ]
    };
    ra6d_in(Some(t.path()), &args("test")).expect_code(0);
    // same ids, other split: exit 2 naming the sidecar's field, nothing on stdout
    let o = ra6d_in(Some(t.path()), &args("train"));
    o.expect_code(2);
    assert!(
        o.stderr.contains("p.csv.json") && o.stderr.contains("split"),
        "{}",
        o.stderr
    );
    assert!(o.stdout.is_empty());
    // the test split's ground truth changed since the estimates were made
    let mut g = BTreeMap::new();
    g.insert(
        0u32,
        vec![GtEntry::new(
            2,
            &Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 401.0)),
        )],
    );
    bop::write_id_map(&t.path().join("test/000002/scene_gt.json"), &g).unwrap();
    let o = ra6d_in(Some(t.path()), &args("test"));
    o.expect_code(2);
    assert!(o.stderr.contains("gt_fingerprint"), "{}", o.stderr);
    // without a sidecar: scored, with a warning that the split cannot be checked
    std::fs::remove_file(t.path().join("predictions/p.csv.json")).unwrap();
    let o = ra6d_in(Some(t.path()), &args("train"));
    o.expect_code(0);
    assert!(o.stderr.contains("no sidecar"), "{}", o.stderr);
}

#[test]
fn the_text_table_has_auc_mean_error_and_missing() {
    let t = tempfile::tempdir().unwrap();
    write_eval_fixture(t.path());
    let out = ra6d_in(Some(t.path()), &["eval", "--objects", "cube,disk"]);
    out.expect_code(0);
    let lines: Vec<&str> = out.stdout.lines().collect();
    let cols = |l: &str| l.split_whitespace().map(str::to_string).collect::<Vec<_>>();
    assert_eq!(
        cols(lines[0])[6..],
        ["accuracy_%", "auc_%", "mean_error_mm", "missing"]
    );
    // cube: errors 3 and 4 mm, one instance without an estimate; disk: 21 mm
    assert_eq!(cols(lines[1])[8..], ["3.5", "1"]);
    assert_eq!(cols(lines[2])[8..], ["21.0", "0"]);
    // the mean row: (3 + 4 + 21) / 3 over the three estimates, 1 missing
    assert_eq!(cols(lines[3])[4..], ["66.7", "82.8", "9.3", "1"]);
}
