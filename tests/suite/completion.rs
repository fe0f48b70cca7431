//! `ra6d complete-depth` and `ra6d quality --depth`: the restoration-first baseline's
//! depth step, on a synthesised pair.

use crate::util::{ra6d, s};
use ra6d::io::png;

#[test]
fn complete_depth_fills_holes_records_its_method_and_quality_scores_it() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    ra6d(&[
        "synth",
        "--out",
        s(d),
        "--objects",
        "cat",
        "--frames",
        "1",
        "--splits",
        "test",
        "-q",
    ])
    .expect_code(0);
    let scene = d.join("test/000006");
    let aerosol_depth = scene.join("aerosol/depth/000000.png");
    let before = std::fs::read(&aerosol_depth).unwrap();
    // the guided fill needs the restored RGB: refused, naming the file, nothing written
    let r = ra6d(&[
        "complete-depth",
        "--dataset",
        s(d),
        "--method",
        "guided",
        "-q",
    ]);
    assert_eq!(r.code, 2);
    assert!(r.stderr.contains("restored/000000.png"), "{}", r.stderr);
    assert!(!scene.join("aerosol/completed").exists());
    assert!(!scene.join(".ra6d/completed.json").exists());
    ra6d(&[
        "complete-depth",
        "--dataset",
        s(d),
        "--method",
        "ipbasic",
        "-q",
    ])
    .expect_code(0);
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(scene.join(".ra6d/completed.json")).unwrap())
            .unwrap();
    assert_eq!(rec["method"], "ipbasic");
    // another method is refused unless forced; the input is never touched
    ra6d(&["dehaze", "--dataset", s(d), "--method", "dcp", "-q"]).expect_code(0);
    let r = ra6d(&[
        "complete-depth",
        "--dataset",
        s(d),
        "--method",
        "guided",
        "-q",
    ]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("ipbasic"), "{}", r.stderr);
    ra6d(&[
        "complete-depth",
        "--dataset",
        s(d),
        "--method",
        "guided",
        "--force",
        "-q",
    ])
    .expect_code(0);
    assert_eq!(std::fs::read(&aerosol_depth).unwrap(), before);
    // the guided fill keeps every measured pixel and fills holes
    let raw = png::read_depth(&aerosol_depth, 1.0).unwrap();
    let done = png::read_depth(&scene.join("aerosol/completed/000000.png"), 1.0).unwrap();
    let (mut holes, mut filled) = (0, 0);
    for (a, b) in raw.raw.data().iter().zip(done.raw.data()) {
        if *a > 0 {
            assert_eq!(a, b);
        } else {
            holes += 1;
            filled += usize::from(*b > 0);
        }
    }
    assert!(
        holes > 0 && filled * 10 >= holes * 9,
        "{filled} of {holes} holes filled"
    );
    // quality --depth: JSON with the clean depth's pixels, coverage and errors; the
    // guided map covers at least what the raw aerosol depth does
    let q = |which: &str| -> serde_json::Value {
        let o = ra6d(&[
            "quality",
            "--dataset",
            s(d),
            "--depth",
            which,
            "--format",
            "json",
        ]);
        o.expect_code(0);
        serde_json::from_str(&o.stdout).unwrap()
    };
    let (c, a) = (q("completed"), q("aerosol"));
    assert_eq!(c["schema_version"], 1);
    assert_eq!(c["completed_by"][0]["made_by"]["method"], "guided", "{c}");
    let all = |v: &serde_json::Value, k: &str| v["rows"][1][k].as_f64().unwrap();
    assert_eq!(c["rows"][1]["object"], "all");
    assert!(all(&c, "coverage") >= all(&a, "coverage"));
    assert!(all(&c, "coverage") > 0.99);
    for v in [&c, &a] {
        assert!(all(v, "mae_mm") >= 0.0 && all(v, "rmse_mm") >= all(v, "mae_mm"));
        let w = all(v, "within_10mm");
        assert!((0.0..=all(v, "coverage")).contains(&w));
    }
}
