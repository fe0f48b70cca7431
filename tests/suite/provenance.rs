//! Derived maps record who made them: a run with another method is refused unless
//! forced, and consumers say whose maps they used. `correlate`'s shards merge exactly.

use crate::util::{ra6d, s};
use std::path::Path;

fn small_paired(root: &Path) {
    ra6d(&[
        "synth",
        "--out",
        s(root),
        "--objects",
        "cat",
        "--frames",
        "1",
        "--splits",
        "test",
        "-q",
    ])
    .expect_code(0);
}

fn record(root: &Path, name: &str) -> serde_json::Value {
    let p = root.join(format!("test/000006/.ra6d/{name}.json"));
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn another_dehazing_method_is_refused_unless_forced_and_consumers_name_the_maker() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    small_paired(d);
    ra6d(&[
        "dehaze",
        "--dataset",
        s(d),
        "--method",
        "dcp",
        "--split",
        "test",
        "-q",
    ])
    .expect_code(0);
    assert_eq!(record(d, "restored")["method"], "dcp");
    assert_eq!(record(d, "attention")["method"], "dcp");
    let before = std::fs::read(d.join("test/000006/aerosol/attention/000000.exr")).unwrap();
    // the same method again: nothing to do, fine
    ra6d(&[
        "dehaze",
        "--dataset",
        s(d),
        "--method",
        "dcp",
        "--split",
        "test",
        "-q",
    ])
    .expect_code(0);
    // another method: refused, one message naming the record and both makers, maps kept
    let r = ra6d(&[
        "dehaze",
        "--dataset",
        s(d),
        "--method",
        "cap",
        "--split",
        "test",
    ]);
    r.expect_code(2);
    assert_eq!(r.stderr.lines().count(), 1, "{}", r.stderr);
    for n in [".ra6d/restored.json", "dcp", "cap", "--force"] {
        assert!(r.stderr.contains(n), "{n:?} not in {}", r.stderr);
    }
    assert_eq!(
        std::fs::read(d.join("test/000006/aerosol/attention/000000.exr")).unwrap(),
        before
    );
    // consumers say whose maps they used, on stderr and in their JSON
    let q = ra6d(&[
        "quality",
        "--dataset",
        s(d),
        "--split",
        "test",
        "--format",
        "json",
    ]);
    q.expect_code(0);
    assert!(
        q.stderr.contains("restored maps: dcp (1 scene)"),
        "{}",
        q.stderr
    );
    let v: serde_json::Value = serde_json::from_str(&q.stdout).unwrap();
    assert_eq!(v["restored_by"][0]["made_by"]["method"], "dcp");
    let c = ra6d(&[
        "correlate",
        "--dataset",
        s(d),
        "--split",
        "test",
        "--format",
        "json",
        "--bootstrap",
        "0",
    ]);
    c.expect_code(0);
    assert!(
        c.stderr.contains("attention maps: dcp (1 scene)"),
        "{}",
        c.stderr
    );
    let v: serde_json::Value = serde_json::from_str(&c.stdout).unwrap();
    assert_eq!(v["settings"]["attention"], "files");
    assert_eq!(v["settings"]["attention_by"][0]["made_by"]["method"], "dcp");
    assert_eq!(v["settings"]["missing"], "literal");
    assert_eq!(v["settings"]["split"], "test");
    // AGPs record the maps they were built from
    let a = ra6d(&["agp", "--dataset", s(d), "--split", "test"]);
    a.expect_code(0);
    assert!(a.stderr.contains("attention maps: dcp"), "{}", a.stderr);
    assert_eq!(record(d, "agp")["inputs"]["attention"]["method"], "dcp");
    // --force replaces the maps, and the AGPs built from the old ones are refused next
    ra6d(&[
        "dehaze",
        "--dataset",
        s(d),
        "--method",
        "cap",
        "--split",
        "test",
        "--force",
        "-q",
    ])
    .expect_code(0);
    assert_eq!(record(d, "restored")["method"], "cap");
    let a = ra6d(&["agp", "--dataset", s(d), "--split", "test"]);
    a.expect_code(2);
    assert!(a.stderr.contains(".ra6d/agp.json"), "{}", a.stderr);
    ra6d(&["agp", "--dataset", s(d), "--split", "test", "--force", "-q"]).expect_code(0);
    assert_eq!(record(d, "agp")["inputs"]["restored"]["method"], "cap");
}

#[test]
fn maps_without_a_record_are_not_taken_for_a_method() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    small_paired(d);
    ra6d(&[
        "dehaze",
        "--dataset",
        s(d),
        "--method",
        "dcp",
        "--split",
        "test",
        "-q",
    ])
    .expect_code(0);
    // maps of an older ra6d: no record
    for n in ["restored", "attention"] {
        std::fs::remove_file(d.join(format!("test/000006/.ra6d/{n}.json"))).unwrap();
    }
    let r = ra6d(&[
        "dehaze",
        "--dataset",
        s(d),
        "--method",
        "dcp",
        "--split",
        "test",
    ]);
    r.expect_code(2);
    assert!(r.stderr.contains("no record"), "{}", r.stderr);
    let q = ra6d(&["quality", "--dataset", s(d), "--split", "test"]);
    q.expect_code(0);
    assert!(
        q.stderr.contains("restored maps: no record (1 scene)"),
        "{}",
        q.stderr
    );
}

#[test]
fn correlate_shards_merge_into_the_one_run_report_bit_for_bit() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    ra6d(&[
        "synth",
        "--out",
        s(d),
        "--objects",
        "cat,glue",
        "--frames",
        "3",
        "--splits",
        "test",
        "-q",
    ])
    .expect_code(0);
    let base = [
        "correlate",
        "--dataset",
        s(d),
        "--attention",
        "target",
        "--format",
        "json",
        "--bootstrap",
        "50",
    ];
    let one = ra6d(&base);
    one.expect_code(0);
    let parts: Vec<std::path::PathBuf> = (0..3).map(|i| d.join(format!("part{i}.bin"))).collect();
    let part = |i: usize| parts[i].as_path();
    for i in 0..3 {
        let shard = format!("{i}/3");
        let mut a = base.to_vec();
        a.extend(["--shard", &shard, "--partial", s(part(i)), "-q"]);
        let r = ra6d(&a);
        r.expect_code(0);
        assert_eq!(r.stdout, "", "a partial run prints no report");
    }
    // any order
    let mut a = base.to_vec();
    a.extend(["--merge", s(part(2)), s(part(0)), s(part(1))]);
    let merged = ra6d(&a);
    merged.expect_code(0);
    assert_eq!(merged.stdout, one.stdout);
    // a missing shard, an overlap, or a shard without --partial: refused
    let mut a = base.to_vec();
    a.extend(["--merge", s(part(0)), s(part(1))]);
    let r = ra6d(&a);
    r.expect_code(2);
    assert!(r.stderr.contains("a shard is missing"), "{}", r.stderr);
    let mut a = base.to_vec();
    a.extend(["--merge", s(part(0)), s(part(0)), s(part(1)), s(part(2))]);
    let r = ra6d(&a);
    r.expect_code(2);
    assert!(r.stderr.contains("overlap"), "{}", r.stderr);
    let mut a = base.to_vec();
    a.extend(["--shard", "1/3"]);
    ra6d(&a).expect_code(2);
    // other settings than the shards': refused, naming the file
    let mut a = vec![
        "correlate",
        "--dataset",
        s(d),
        "--attention",
        "target",
        "--missing",
        "exclude",
    ];
    a.extend(["--merge", s(part(0)), s(part(1)), s(part(2))]);
    let r = ra6d(&a);
    r.expect_code(2);
    assert!(
        r.stderr.contains("part0.bin") && r.stderr.contains("another analysis"),
        "{}",
        r.stderr
    );
    // not a partial file
    std::fs::write(part(1), b"hello").unwrap();
    let mut a = base.to_vec();
    a.extend(["--merge", s(part(0)), s(part(1)), s(part(2))]);
    let r = ra6d(&a);
    r.expect_code(2);
    assert!(r.stderr.contains("part1.bin"), "{}", r.stderr);
}

#[test]
fn keypoints_for_a_dataset_without_them() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    small_paired(d);
    let kp = d.join("models/keypoints.json");
    let synth_made = std::fs::read(&kp).unwrap();
    std::fs::remove_file(&kp).unwrap();
    // train points to the command
    let r = ra6d(&[
        "train",
        "--dataset",
        s(d),
        "--split",
        "test",
        "--role",
        "teacher",
        "--preset",
        "tiny",
        "--epochs",
        "1",
        "--out",
        s(&d.join("m")),
    ]);
    r.expect_code(2);
    assert!(
        r.stderr.contains("keypoints.json") && r.stderr.contains("ra6d keypoints"),
        "{}",
        r.stderr
    );
    // the command makes what synth wrote (the same farthest-point sampling, on the PLY's
    // float32 vertices instead of synth's f64 mesh: equal within 1e-4 mm)
    ra6d(&["keypoints", "--dataset", s(d), "-q"]).expect_code(0);
    let nums = |b: &[u8]| -> Vec<f64> {
        let v: serde_json::Value = serde_json::from_slice(b).unwrap();
        let mut out = Vec::new();
        for (_, o) in v.as_object().unwrap() {
            for p in o["keypoints"]
                .as_array()
                .unwrap()
                .iter()
                .chain([&o["center"]])
            {
                out.extend(p.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()));
            }
        }
        out
    };
    let (a, b) = (nums(&std::fs::read(&kp).unwrap()), nums(&synth_made));
    assert_eq!(a.len(), b.len());
    assert_eq!(a.len(), 27, "8 keypoints + centre of one object");
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-4, "{x} vs {y}");
    }
    // and keeps it unless forced
    let r = ra6d(&["keypoints", "--dataset", s(d), "--count", "4"]);
    r.expect_code(2);
    assert!(r.stderr.contains("--force"), "{}", r.stderr);
    ra6d(&[
        "keypoints",
        "--dataset",
        s(d),
        "--count",
        "4",
        "--force",
        "-q",
    ])
    .expect_code(0);
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&kp).unwrap()).unwrap();
    assert_eq!(v["6"]["keypoints"].as_array().unwrap().len(), 4);
}
