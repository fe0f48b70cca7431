//! `ra6d fog`: a plain BOP dataset made in the test becomes a paired one that `validate`
//! accepts and `dehaze`, `correlate`, `agp`, `train` and `infer` run on; same bytes for
//! any thread count, shards or resumption; bad inputs exit 2.

use crate::util::{assert_same_tree, files_below, ra6d, s};
use std::path::Path;
use std::process::Command;

/// A plain BOP dataset (rgb/, depth/ directly in the scenes): the clean halves of a small
/// `synth` run with its ground truth, masks and models.
fn plain_dataset(root: &Path) {
    let paired = root.join("paired-src");
    ra6d(&[
        "synth",
        "--out",
        s(&paired),
        "--objects",
        "cat,ballvalve",
        "--frames",
        "2",
        "-q",
    ])
    .expect_code(0);
    let plain = root.join("plain");
    fn copy_dir(from: &Path, to: &Path) {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap() {
            let p = e.unwrap().path();
            if p.is_file() {
                std::fs::copy(&p, to.join(p.file_name().unwrap())).unwrap();
            }
        }
    }
    copy_dir(&paired.join("models"), &plain.join("models"));
    for split in ["train", "test"] {
        for scene in ["000006", "000016"] {
            let from = paired.join(split).join(scene);
            let to = plain.join(split).join(scene);
            copy_dir(&from, &to);
            copy_dir(&from.join("clean/rgb"), &to.join("rgb"));
            copy_dir(&from.join("clean/depth"), &to.join("depth"));
            copy_dir(&from.join("mask_visib"), &to.join("mask_visib"));
        }
    }
    std::fs::remove_dir_all(&paired).unwrap();
}

fn fog(data: &Path, out: &Path, threads: &str, extra: &[&str]) {
    let mut args = vec!["fog", "--dataset", s(data), "--out", s(out), "-q"];
    args.extend_from_slice(extra);
    let o = Command::new(env!("CARGO_BIN_EXE_ra6d"))
        .args(&args)
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn fogged_real_dataset_runs_through_the_pipeline() {
    let t = tempfile::tempdir().unwrap();
    plain_dataset(t.path());
    let plain = t.path().join("plain");
    let before: Vec<(std::path::PathBuf, Vec<u8>)> = files_below(&plain)
        .into_iter()
        .map(|f| (f.clone(), std::fs::read(plain.join(&f)).unwrap()))
        .collect();
    let n_before = before.len();
    let out = t.path().join("fogged");
    fog(&plain, &out, "2", &["--write-optical-depth"]);
    // the paired layout, with the real frame as the clean half, byte for byte
    for split in ["train", "test"] {
        for scene in ["000006", "000016"] {
            let d = out.join(split).join(scene);
            for f in ["scene_camera.json", "scene_gt.json", "scene_gt_info.json"] {
                assert_eq!(
                    std::fs::read(d.join(f)).unwrap(),
                    std::fs::read(plain.join(split).join(scene).join(f)).unwrap()
                );
            }
            for im in ["000000", "000001"] {
                for kind in ["rgb", "depth"] {
                    assert_eq!(
                        std::fs::read(d.join(format!("clean/{kind}/{im}.png"))).unwrap(),
                        std::fs::read(
                            plain
                                .join(split)
                                .join(scene)
                                .join(format!("{kind}/{im}.png"))
                        )
                        .unwrap()
                    );
                    assert!(d.join(format!("aerosol/{kind}/{im}.png")).is_file());
                }
            }
        }
    }
    ra6d(&["validate", s(&out)]).expect_code(0);
    // the aerosol only degrades: fogged depth readings are a subset of the real ones
    // (medium returns aside, which are nearer), and the RGB is washed out (lower contrast)
    let k = "test/000016";
    let real = ra6d::io::png::read_depth(&out.join(k).join("clean/depth/000000.png"), 1.0).unwrap();
    let fogd =
        ra6d::io::png::read_depth(&out.join(k).join("aerosol/depth/000000.png"), 1.0).unwrap();
    let (mut holes_added, mut new_readings, mut far) = (0, 0, 0);
    for (r, f) in real.raw.data().iter().zip(fogd.raw.data()) {
        match (*r, *f) {
            (0, 0) => {}
            (0, _) => new_readings += 1,
            (_, 0) => holes_added += 1,
            (r, f) if f > r + 60 => far += 1,
            _ => {}
        }
    }
    assert_eq!(new_readings, 0, "a hole of the real depth got a reading");
    assert!(holes_added > 0);
    assert!(
        far < real.raw.data().len() / 200,
        "{far} readings pushed far"
    );
    // local contrast (mean |horizontal luminance step|) over the test frames: the haze
    // scales the scene's texture by t, the plume's own edges are smooth
    let contrast = |half: &str| {
        let mut sum = 0.0;
        for scene in ["000006", "000016"] {
            for im in ["000000", "000001"] {
                let p = out.join(format!("test/{scene}/{half}/rgb/{im}.png"));
                let img = ra6d::io::png::read_rgb(&p).unwrap();
                let y: Vec<f64> = img
                    .data()
                    .chunks(3)
                    .map(|c| {
                        0.299 * f64::from(c[0]) + 0.587 * f64::from(c[1]) + 0.114 * f64::from(c[2])
                    })
                    .collect();
                let w = img.width();
                sum += y
                    .chunks(w)
                    .flat_map(|row| row.windows(2).map(|p| (p[1] - p[0]).abs()))
                    .sum::<f64>()
                    / y.len() as f64;
            }
        }
        sum
    };
    let (hazy, clean) = (contrast("aerosol"), contrast("clean"));
    assert!(hazy < clean, "contrast {hazy} (aerosol) vs {clean} (clean)");
    // every other command runs on it
    ra6d(&[
        "dehaze",
        "--dataset",
        s(&out),
        "--method",
        "dcp",
        "--split",
        "test",
        "-q",
    ])
    .expect_code(0);
    ra6d(&[
        "dehaze",
        "--dataset",
        s(&out),
        "--method",
        "dcp",
        "--split",
        "train",
        "-q",
    ])
    .expect_code(0);
    let o = ra6d(&["correlate", "--dataset", s(&out), "--format", "json"]);
    o.expect_code(0);
    let c: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    assert_eq!(c["schema_version"], 1, "{}", o.stdout);
    ra6d(&["agp", "--dataset", s(&out), "--points", "500", "-q"]).expect_code(0);
    assert!(out.join("test/000006/agp/000000.ply").is_file());
    let teacher = t.path().join("m/teacher");
    let student = t.path().join("m/student");
    for (role, dir, extra) in [
        ("teacher", &teacher, vec![]),
        (
            "student",
            &student,
            vec!["--teacher", s(&teacher), "--dehaze", "dcp"],
        ),
    ] {
        let mut a = vec![
            "train",
            "--dataset",
            s(&out),
            "--preset",
            "tiny",
            "--batch",
            "2",
            "--epochs",
            "1",
            "--role",
            role,
            "--out",
            s(dir),
            "-q",
        ];
        a.extend_from_slice(&extra);
        ra6d(&a).expect_code(0);
    }
    let pred = t.path().join("p/student.csv");
    ra6d(&[
        "infer",
        "--dataset",
        s(&out),
        "--model",
        s(&student),
        "--out",
        s(&pred),
        "-q",
    ])
    .expect_code(0);
    ra6d(&["eval", "--dataset", s(&out), "--predictions", s(&pred)]).expect_code(0);
    // the input is untouched
    for (f, bytes) in before {
        assert!(
            std::fs::read(plain.join(&f)).unwrap() == bytes,
            "{} changed",
            f.display()
        );
    }
    let names: Vec<_> = files_below(&plain);
    assert_eq!(names.len(), n_before, "files appeared in the input");
}

#[test]
fn fog_is_deterministic_across_threads_shards_and_resumption() {
    let t = tempfile::tempdir().unwrap();
    plain_dataset(t.path());
    let plain = t.path().join("plain");
    let a = t.path().join("a");
    fog(&plain, &a, "1", &["--splits", "test"]);
    let b = t.path().join("b");
    fog(&plain, &b, "2", &["--splits", "test", "--shard", "1/2"]);
    fog(&plain, &b, "2", &["--splits", "test", "--shard", "0/2"]);
    assert_same_tree(&a, &b);
    // a killed run: one frame's record and image gone; the rerun redoes exactly it
    std::fs::remove_file(b.join("test/000006/.ra6d/fog_000001.json")).unwrap();
    std::fs::remove_file(b.join("test/000006/aerosol/rgb/000001.png")).unwrap();
    fog(&plain, &b, "2", &["--splits", "test"]);
    assert_same_tree(&a, &b);
    // another seed, other steam
    let c = t.path().join("c");
    fog(&plain, &c, "2", &["--splits", "test", "--seed", "5"]);
    assert_ne!(
        std::fs::read(a.join("test/000006/aerosol/rgb/000000.png")).unwrap(),
        std::fs::read(c.join("test/000006/aerosol/rgb/000000.png")).unwrap()
    );
}

#[test]
fn fog_refuses_paired_data_and_an_output_inside_its_input() {
    let t = tempfile::tempdir().unwrap();
    plain_dataset(t.path());
    let plain = t.path().join("plain");
    let out = t.path().join("fogged");
    fog(&plain, &out, "2", &["--splits", "test"]);
    // a paired dataset: exit 2 naming the scene folder, nothing written
    let again = t.path().join("again");
    let o = ra6d(&["fog", "--dataset", s(&out), "--out", s(&again)]);
    o.expect_code(2);
    assert!(o.stderr.contains("already paired"), "{}", o.stderr);
    assert!(o.stderr.contains("000006"), "{}", o.stderr);
    assert!(!again.exists());
    // an output inside the input
    let inside = plain.join("fogged");
    let o = ra6d(&["fog", "--dataset", s(&plain), "--out", s(&inside)]);
    o.expect_code(2);
    assert!(o.stderr.contains("--out"), "{}", o.stderr);
    assert!(!inside.exists());
    // a bad parameter names its field
    let bad = t.path().join("bad.json");
    std::fs::write(&bad, "{\"noise_amount\": 3}").unwrap();
    let o = ra6d(&[
        "fog",
        "--dataset",
        s(&plain),
        "--out",
        s(&again),
        "--params",
        s(&bad),
    ]);
    o.expect_code(2);
    assert!(o.stderr.contains("noise_amount"), "{}", o.stderr);
}

#[test]
fn paired_only_commands_refuse_a_plain_dataset() {
    let t = tempfile::tempdir().unwrap();
    plain_dataset(t.path());
    let plain = t.path().join("plain");
    let out = t.path().join("out");
    let d = s(&plain);
    let o = s(&out);
    let runs: [&[&str]; 4] = [
        &[
            "quality",
            "--dataset",
            d,
            "--images",
            "aerosol",
            "--split",
            "test",
        ],
        &[
            "correlate",
            "--dataset",
            d,
            "--attention",
            "target",
            "--split",
            "test",
        ],
        &["train-dehaze", "--dataset", d, "--out", o, "--epochs", "1"],
        &[
            "train",
            "--dataset",
            d,
            "--role",
            "student",
            "--no-distill",
            "--from-scratch",
            "--preset",
            "tiny",
            "--dehaze",
            "dcp",
            "--epochs",
            "1",
            "--out",
            o,
        ],
    ];
    for args in runs {
        let r = ra6d(args);
        r.expect_code(2);
        assert_eq!(r.stdout, "", "{args:?}: no data after an error");
        assert_eq!(r.stderr.lines().count(), 1, "{args:?}: {}", r.stderr);
        assert!(
            r.stderr.contains("000006") && r.stderr.contains("paired layout"),
            "{args:?}: {}",
            r.stderr
        );
        assert!(!out.exists(), "{args:?}: output left behind");
    }
}

#[test]
fn sensor_frame_commands_run_on_a_plain_dataset_and_record_the_condition() {
    let t = tempfile::tempdir().unwrap();
    plain_dataset(t.path());
    let plain = t.path().join("plain");
    let d = s(&plain);
    ra6d(&[
        "dehaze",
        "--dataset",
        d,
        "--method",
        "dcp",
        "--split",
        "test",
        "-q",
    ])
    .expect_code(0);
    ra6d(&["agp", "--dataset", d, "--split", "test", "-q"]).expect_code(0);
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_data/models");
    let model = shipped.join("ra6d");
    // the shipped models know all four objects: their keypoints and models
    for f in ["keypoints.json", "models_info.json"] {
        std::fs::copy(shipped.join(f), plain.join("models").join(f)).unwrap();
    }
    let pred = t.path().join("p.csv");
    let run = |extra: &[&str]| {
        let mut a = vec![
            "infer",
            "--dataset",
            d,
            "--split",
            "test",
            "--model",
            s(&model),
            "--objects",
            "cat,ballvalve",
            "--out",
            s(&pred),
        ];
        a.extend_from_slice(extra);
        let r = ra6d(&a);
        r.expect_code(0);
        let side: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(t.path().join("p.csv.json")).unwrap())
                .unwrap();
        (
            r.stderr.clone(),
            side["condition"].as_str().unwrap().to_string(),
        )
    };
    // a student on plain frames: recorded as clean, with a warning saying how to say otherwise
    let (err, cond) = run(&[]);
    assert_eq!(cond, "clean");
    assert!(err.contains("--condition aerosol"), "{err}");
    // real aerosol captures: said so, and recorded so
    let (err, cond) = run(&["--condition", "aerosol"]);
    assert_eq!(cond, "aerosol");
    assert!(!err.contains("warning"), "{err}");
    // --label names the method in the sidecar
    run(&["--condition", "aerosol", "--label", "RA6D on real steam"]);
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(t.path().join("p.csv.json")).unwrap())
            .unwrap();
    assert_eq!(side["method"], "RA6D on real steam");
    // the two stages share one pass of the dehazing network unless told otherwise
    assert_eq!(side["dehaze_once"], true);
    run(&["--condition", "aerosol", "--dehaze-per-stage"]);
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(t.path().join("p.csv.json")).unwrap())
            .unwrap();
    assert_eq!(side["dehaze_once"], false);
}
