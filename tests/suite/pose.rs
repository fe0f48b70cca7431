//! `ra6d train` and `ra6d infer` end to end on sample_data with the tiny preset, their
//! determinism, and their bad inputs.

use crate::util::{ra6d, s};
use std::path::{Path, PathBuf};

fn sample_data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_data")
}

/// A copy of sample_data (its models/ files, train and test splits) in a temp dir.
fn data_copy() -> tempfile::TempDir {
    let t = tempfile::tempdir().unwrap();
    fn copy(from: &Path, to: &Path) {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap() {
            let e = e.unwrap();
            let dest = to.join(e.file_name());
            if e.file_type().unwrap().is_dir() {
                copy(&e.path(), &dest);
            } else {
                std::fs::copy(e.path(), dest).unwrap();
            }
        }
    }
    let src = sample_data();
    for sub in ["train", "test"] {
        copy(&src.join(sub), &t.path().join(sub));
    }
    std::fs::create_dir_all(t.path().join("models")).unwrap();
    for e in std::fs::read_dir(src.join("models")).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() {
            std::fs::copy(e.path(), t.path().join("models").join(e.file_name())).unwrap();
        }
    }
    t
}

fn train_tiny(data: &Path, out: &Path, extra: &[&str]) -> crate::util::Out {
    let mut a = vec![
        "train",
        "--dataset",
        s(data),
        "--batch",
        "2",
        "--out",
        s(out),
    ];
    if !extra.contains(&"--preset") {
        a.extend_from_slice(&["--preset", "tiny"]);
    }
    if !extra.contains(&"--epochs") {
        a.extend_from_slice(&["--epochs", "2"]);
    }
    a.extend_from_slice(extra);
    ra6d(&a)
}

#[test]
fn teacher_and_student_train_infer_and_score() {
    let d = data_copy();
    let teacher = d.path().join("m/teacher");
    let o = train_tiny(d.path(), &teacher, &["--role", "teacher"]);
    o.expect_code(0);
    assert!(o.stderr.contains("epoch   2/2"), "{}", o.stderr);
    for f in ["config.json", "model.safetensors", "train_log.csv"] {
        assert!(teacher.join(f).is_file(), "{f}");
    }
    let log = std::fs::read_to_string(teacher.join("train_log.csv")).unwrap();
    assert_eq!(log.lines().count(), 3, "{log}");
    let student = d.path().join("m/student");
    train_tiny(
        d.path(),
        &student,
        &[
            "--role",
            "student",
            "--teacher",
            s(&teacher),
            "--dehaze",
            "dcp",
        ],
    )
    .expect_code(0);
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(student.join("config.json")).unwrap())
            .unwrap();
    assert_eq!(cfg["in_dim"], 10);
    assert_eq!(cfg["dehaze"]["method"], "dcp");
    assert!(cfg["history"][0]["distill"].as_f64().unwrap() > 0.0);
    // infer on the test split: CSV + sidecar with the stages, then eval reads it
    let out = d.path().join("p/student.csv");
    let o = ra6d(&[
        "infer",
        "--dataset",
        s(d.path()),
        "--model",
        s(&student),
        "--out",
        s(&out),
        "--jobs",
        "1",
    ]);
    o.expect_code(0);
    assert_eq!(o.stdout.trim(), s(&out));
    let side: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.path().join("p/student.csv.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(side["condition"], "aerosol");
    assert_eq!(side["variant"]["attention"], true);
    assert_eq!(side["frames"], 4);
    for st in ["read", "dehaze", "agp", "network", "voting", "fit", "total"] {
        assert!(side["timing_ms"][st].as_f64().unwrap() >= 0.0, "{st}");
    }
    assert!(side["timing_ms"]["total"].as_f64().unwrap() > 0.0);
    ra6d(&["eval", "--dataset", s(d.path()), "--predictions", s(&out)]).expect_code(0);
    // one scene; the default output path is <dataset>/predictions/<model name>.csv
    let scene = d.path().join("test/000006");
    let o = ra6d(&[
        "infer",
        "--scene",
        s(&scene),
        "--model",
        s(&teacher),
        "--refine",
    ]);
    o.expect_code(0);
    assert!(d.path().join("predictions/teacher.csv").is_file());
    let side: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.path().join("predictions/teacher.csv.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(side["condition"], "clean");
    assert_eq!(side["frames"], 1);
    assert_eq!(side["split"], "test");
    // --refine ran, unweighted on clean depth
    assert_eq!(side["refine"]["reliability_weighting"], false);
}

#[test]
fn training_is_deterministic_for_a_seed_on_one_thread() {
    let d = data_copy();
    let run = |name: &str| {
        let out = d.path().join(name);
        let o = ra6d_in_threads(&[
            "train",
            "--dataset",
            s(d.path()),
            "--preset",
            "tiny",
            "--epochs",
            "2",
            "--batch",
            "2",
            "--role",
            "teacher",
            "--seed",
            "3",
            "--out",
            s(&out),
        ]);
        o.expect_code(0);
        tensors(&std::fs::read(out.join("model.safetensors")).unwrap())
    };
    let (a, b) = (run("a"), run("b"));
    assert!(a.len() > 100, "{} tensors", a.len());
    for (name, bytes) in &a {
        assert!(
            b.get(name) == Some(bytes),
            "tensor {name} differs between two runs"
        );
    }
}

#[test]
fn a_dehaze_cache_is_read_back_and_trains_the_same_weights() {
    let d = data_copy();
    let teacher = d.path().join("teacher");
    let tiny = |out: &Path, extra: &[&str]| {
        let mut a = vec![
            "train",
            "--dataset",
            s(d.path()),
            "--preset",
            "tiny",
            "--epochs",
            "1",
            "--batch",
            "2",
            "--seed",
            "5",
            "--out",
            s(out),
        ];
        a.extend_from_slice(extra);
        let o = ra6d_in_threads(&a);
        o.expect_code(0);
        o
    };
    tiny(&teacher, &["--role", "teacher"]);
    let dehaze = sample_data().join("models/dehaze");
    let cache = d.path().join("cache");
    let student = |name: &str, cached: bool| {
        let out = d.path().join(name);
        let mut a = vec![
            "--role",
            "student",
            "--teacher",
            s(&teacher),
            "--dehaze",
            "net",
            "--dehaze-model",
            s(&dehaze),
        ];
        if cached {
            a.extend_from_slice(&["--dehaze-cache", s(&cache)]);
        }
        let o = tiny(&out, &a);
        let w = tensors(&std::fs::read(out.join("model.safetensors")).unwrap());
        (o.stderr, w)
    };
    let (_, plain) = student("plain", false);
    let (first, computed) = student("first", true);
    let (second, read) = student("second", true);
    assert!(first.contains("(0 restorations read from"), "{first}");
    assert!(!first.contains(", 0 computed"), "{first}");
    assert!(second.contains(", 0 computed"), "{second}");
    assert!(!second.contains("(0 restorations read"), "{second}");
    // one folder for the one dehazer, one entry per training frame
    let dirs: Vec<_> = std::fs::read_dir(&cache).unwrap().collect();
    assert_eq!(dirs.len(), 1);
    assert!(plain.len() > 10);
    assert!(
        computed == plain,
        "the first cached run trains other weights"
    );
    assert!(
        read == plain,
        "the run that read the cache trains other weights"
    );
}

/// The tensors of a safetensors file by name (the header's key order may vary).
fn tensors(file: &[u8]) -> std::collections::BTreeMap<String, Vec<u8>> {
    let n = u64::from_le_bytes(file[..8].try_into().unwrap()) as usize;
    let head: serde_json::Value = serde_json::from_slice(&file[8..8 + n]).unwrap();
    let data = &file[8 + n..];
    head.as_object()
        .unwrap()
        .iter()
        .filter(|(k, _)| *k != "__metadata__")
        .map(|(k, v)| {
            let o = &v["data_offsets"];
            let (a, b) = (
                o[0].as_u64().unwrap() as usize,
                o[1].as_u64().unwrap() as usize,
            );
            (k.clone(), data[a..b].to_vec())
        })
        .collect()
}

fn ra6d_in_threads(args: &[&str]) -> crate::util::Out {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ra6d"))
        .args(args)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    crate::util::Out {
        code: o.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
    }
}

#[test]
fn bad_models_and_frames_exit_2_naming_the_file() {
    let d = data_copy();
    let ds = d.path();
    // a model directory without config.json
    let empty = ds.join("empty_model");
    std::fs::create_dir_all(&empty).unwrap();
    let o = ra6d(&["infer", "--dataset", s(ds), "--model", s(&empty)]);
    o.expect_code(2);
    assert!(o.stderr.contains("config.json"), "{}", o.stderr);
    // a teacher for cat only
    let cat = ds.join("cat_teacher");
    train_tiny(ds, &cat, &["--role", "teacher", "--objects", "cat"]).expect_code(0);
    let o = ra6d(&[
        "infer",
        "--dataset",
        s(ds),
        "--model",
        s(&cat),
        "--objects",
        "glue",
    ]);
    o.expect_code(2);
    assert!(
        o.stderr.contains("config.json") && o.stderr.contains("trained for objects [6]"),
        "{}",
        o.stderr
    );
    // one kind of model given for the other: a message that says so (it used to be
    // "missing field `preset`")
    let dehaze_model = Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_data/models/dehaze");
    let o = ra6d(&["infer", "--dataset", s(ds), "--model", s(&dehaze_model)]);
    o.expect_code(2);
    assert!(
        o.stderr.contains("this is a dehazing model") && o.stderr.contains("not a pose model"),
        "{}",
        o.stderr
    );
    let o = ra6d(&[
        "dehaze",
        "--dataset",
        s(ds),
        "--method",
        "net",
        "--model",
        s(&cat),
    ]);
    o.expect_code(2);
    assert!(
        o.stderr.contains("this is a pose model") && o.stderr.contains("not a dehazing model"),
        "{}",
        o.stderr
    );
    // config.json whose widths do not match the weights
    let bad = ds.join("bad_shapes");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::copy(cat.join("model.safetensors"), bad.join("model.safetensors")).unwrap();
    let mut cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cat.join("config.json")).unwrap()).unwrap();
    cfg["net"]["head_width"] = serde_json::json!(32);
    std::fs::write(bad.join("config.json"), cfg.to_string()).unwrap();
    let o = ra6d(&["infer", "--dataset", s(ds), "--model", s(&bad)]);
    o.expect_code(2);
    assert!(
        o.stderr.contains("model.safetensors") && o.stderr.contains("do not match"),
        "{}",
        o.stderr
    );
    assert_eq!(o.stderr.lines().count(), 1, "{}", o.stderr);
    // a student on a scene without aerosol frames
    let student = ds.join("cat_student");
    train_tiny(
        ds,
        &student,
        &[
            "--role",
            "student",
            "--teacher",
            s(&cat),
            "--dehaze",
            "dcp",
            "--epochs",
            "1",
        ],
    )
    .expect_code(0);
    std::fs::remove_dir_all(ds.join("test/000006/aerosol")).unwrap();
    let o = ra6d(&[
        "infer",
        "--scene",
        s(&ds.join("test/000006")),
        "--model",
        s(&student),
    ]);
    o.expect_code(2);
    assert!(o.stderr.contains("aerosol"), "{}", o.stderr);
    assert!(!ds.join("predictions/cat_student.csv").exists());
    // a student without a teacher
    let o = train_tiny(ds, &ds.join("x"), &["--role", "student", "--dehaze", "dcp"]);
    o.expect_code(2);
    assert!(o.stderr.contains("--teacher"), "{}", o.stderr);
}

#[test]
fn demo_runs_the_pipeline_without_writing_into_the_sample_data() {
    let data = sample_data();
    let before: Vec<(PathBuf, Vec<u8>)> = crate::util::files_below(&data)
        .into_iter()
        .map(|p| {
            let b = std::fs::read(data.join(&p)).unwrap();
            (p, b)
        })
        .collect();
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("demo");
    // from a directory without sample_data/: the source tree's is found; one rendered
    // test frame per object (the default renders 4)
    let o = crate::util::ra6d_in(Some(t.path()), &["demo", "--out", "demo", "--frames", "1"]);
    o.expect_code(0);
    // the summary and comparison tables (teacher on clean frames, the students on
    // aerosol frames) and the timing table
    for want in [
        "| clean",
        "| aerosol",
        "teacher",
        "ra6d",
        "ffb6d-aerosol",
        "AUC",
        "mean_error_mm",
        "network_ms",
        "rendered with seed 1218",
    ] {
        assert!(o.stdout.contains(want), "{want} missing from\n{}", o.stdout);
    }
    for f in [
        "report.md",
        "eval.json",
        "predictions/teacher.csv",
        "predictions/ra6d.csv.json",
        "predictions/ffb6d-aerosol.csv",
        "data/test/000006/aerosol/attention/000000.exr",
        "data/test/000006/aerosol/restored/000000.png",
        "data/test/000006/agp/000000.ply",
        "render/000006_000000.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let after: Vec<(PathBuf, Vec<u8>)> = crate::util::files_below(&data)
        .into_iter()
        .map(|p| {
            let b = std::fs::read(data.join(&p)).unwrap();
            (p, b)
        })
        .collect();
    assert!(before == after, "ra6d demo changed sample_data/");
}

#[test]
fn a_restoration_first_student_completes_its_depth_in_training_and_inference() {
    let d = data_copy();
    let m = d.path().join("m/son");
    let o = train_tiny(
        d.path(),
        &m,
        &[
            "--role",
            "student",
            "--no-attention",
            "--no-distill",
            "--from-scratch",
            "--dehaze",
            "dcp",
            "--depth-completion",
            "ipbasic",
            "--epochs",
            "1",
        ],
    );
    o.expect_code(0);
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(m.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["train"]["variant"]["depth_completion"], "ipbasic");
    assert_eq!(cfg["in_dim"], 9);
    let out = d.path().join("p/son.csv");
    let o = ra6d(&[
        "infer",
        "--dataset",
        s(d.path()),
        "--model",
        s(&m),
        "--out",
        s(&out),
        "--jobs",
        "1",
    ]);
    o.expect_code(0);
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{}.json", s(&out))).unwrap())
            .unwrap();
    assert_eq!(side["method"], "restoration-first (ipbasic)");
    assert_eq!(side["variant"]["depth_completion"], "ipbasic");
    assert!(
        side["timing_ms"]["complete"].as_f64().unwrap() > 0.0,
        "{side}"
    );
    // Table 2 shows the completion as a stage of its own
    let e = ra6d(&[
        "eval",
        "--dataset",
        s(d.path()),
        "--predictions",
        s(&out),
        "--format",
        "json",
    ]);
    e.expect_code(0);
    let ev = d.path().join("p/son.json");
    std::fs::write(&ev, &e.stdout).unwrap();
    let t = ra6d(&["table", "--kind", "timing", s(&ev)]);
    t.expect_code(0);
    assert!(
        t.stdout.lines().next().unwrap().contains("| complete_ms |"),
        "{}",
        t.stdout
    );
    // a teacher takes no completion
    let o = train_tiny(
        d.path(),
        &d.path().join("m/t"),
        &["--role", "teacher", "--depth-completion", "guided"],
    );
    o.expect_code(2);
    assert!(o.stderr.contains("--depth-completion"), "{}", o.stderr);
}

#[test]
fn a_two_stage_student_with_a_learned_dehazer_shares_it_between_its_stages() {
    let d = data_copy();
    let m = |n: &str| d.path().join("m").join(n);
    let dehaze = sample_data().join("models/dehaze");
    let crop = |out: &Path, extra: &[&str]| {
        let mut a = vec![
            "train",
            "--dataset",
            s(d.path()),
            "--preset",
            "tiny-crop",
            "--batch",
            "2",
            "--epochs",
            "1",
            "--out",
            s(out),
        ];
        a.extend_from_slice(extra);
        ra6d(&a)
    };
    let (tl, tm, sl, sm) = (m("tl"), m("tm"), m("sl"), m("sm"));
    train_tiny(d.path(), &tl, &["--role", "teacher", "--epochs", "1"]).expect_code(0);
    crop(&tm, &["--role", "teacher", "--localiser", s(&tl)]).expect_code(0);
    let student = [
        "--role",
        "student",
        "--dehaze",
        "net",
        "--dehaze-model",
        s(&dehaze),
    ];
    let mut a = student.to_vec();
    // the localiser smooths the whole frame's aerosol depth (config.json records it)
    a.extend_from_slice(&["--teacher", s(&tl), "--epochs", "1", "--smooth-frame-depth"]);
    train_tiny(d.path(), &sl, &a).expect_code(0);
    assert!(sl.join("dehaze/config.json").is_file());
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sl.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["train"]["variant"]["frame_smooth"], true, "{cfg}");
    let mut a = student.to_vec();
    a.extend_from_slice(&["--teacher", s(&tm), "--localiser", s(&sl)]);
    crop(&sm, &a).expect_code(0);
    // a crop model smooths its crops, not the whole frame: refused, naming the setting
    let mut bad = a.clone();
    bad.push("--smooth-frame-depth");
    let o = crop(&m("bad"), &bad);
    o.expect_code(2);
    assert!(
        o.stderr.contains("--smooth-frame-depth") && o.stderr.contains("whole-frame"),
        "{}",
        o.stderr
    );
    assert!(!m("bad").exists());
    // a refusal after the dehazer's copy writes nothing either
    let mut bad = student.to_vec();
    bad.extend_from_slice(&["--teacher", s(&tm), "--points", "256"]);
    let o = crop(&m("bad2"), &bad);
    o.expect_code(2);
    assert!(o.stderr.contains("--points"), "{}", o.stderr);
    assert!(!m("bad2").exists());
    // one copy of the one dehazer: MODEL_DIR/dehaze/, which the localiser's relative
    // `dehaze` is found in (it used to fail with "dehaze/config.json: No such file")
    assert!(sm.join("dehaze/model.safetensors").is_file());
    assert!(!sm.join("localiser/dehaze").exists());
    let out = d.path().join("p/s.csv");
    let o = ra6d(&[
        "infer",
        "--dataset",
        s(d.path()),
        "--model",
        s(&sm),
        "--condition",
        "aerosol",
        "--jobs",
        "1",
        "--out",
        s(&out),
    ]);
    o.expect_code(0);
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{}.json", s(&out))).unwrap())
            .unwrap();
    assert!(
        side["timing_ms"]["dehaze"].as_f64().unwrap() > 0.0,
        "{side}"
    );
    // without the shared dehazer: an error naming where it was looked for, exit 2
    std::fs::remove_dir_all(sm.join("dehaze")).unwrap();
    let o = ra6d(&[
        "infer",
        "--dataset",
        s(d.path()),
        "--model",
        s(&sm),
        "--out",
        s(&d.path().join("p/t.csv")),
    ]);
    o.expect_code(2);
    assert!(
        o.stderr.contains("dehaze.model") && o.stderr.contains("no dehazing model at"),
        "{}",
        o.stderr
    );
}

#[test]
fn a_two_stage_teacher_localises_crops_and_reports_its_stages() {
    let d = data_copy();
    let m = d.path().join("m/two");
    let loc = d.path().join("m/loc");
    train_tiny(d.path(), &loc, &["--role", "teacher", "--epochs", "1"]).expect_code(0);
    // the second stage: crops around the GT centres, jittered; `--localiser` puts the
    // first stage into the model directory when the training ends
    let mut a = vec![
        "train",
        "--dataset",
        s(d.path()),
        "--preset",
        "tiny-crop",
        "--batch",
        "2",
        "--epochs",
        "1",
        "--role",
        "teacher",
        "--localiser",
        s(&loc),
        "--out",
        s(&m),
    ];
    let o = ra6d(&a);
    o.expect_code(0);
    assert!(o.stderr.contains("object crops per epoch"), "{}", o.stderr);
    for f in ["config.json", "model.safetensors"] {
        assert_eq!(
            std::fs::read(m.join("localiser").join(f)).unwrap(),
            std::fs::read(loc.join(f)).unwrap(),
            "{f}"
        );
    }
    // a crop model is refused as a localiser, and a whole-frame model has no first stage
    let mut bad = a.clone();
    let n = bad.len();
    bad[n - 3] = s(&m);
    let bad_out = d.path().join("m/bad");
    bad[n - 1] = s(&bad_out);
    let o = ra6d(&bad);
    o.expect_code(2);
    assert!(
        o.stderr
            .contains("the localiser must be a whole-frame model"),
        "{}",
        o.stderr
    );
    let o = train_tiny(
        d.path(),
        &d.path().join("m/bad2"),
        &["--role", "teacher", "--epochs", "1", "--localiser", s(&loc)],
    );
    o.expect_code(2);
    assert!(o.stderr.contains("only a crop model"), "{}", o.stderr);
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(m.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["net"]["crop"]["size"], 32);
    assert_eq!(cfg["net"]["offset_skip"], true);
    let out = d.path().join("p/two.csv");
    let report = d.path().join("p/stages.json");
    let o = ra6d(&[
        "infer",
        "--dataset",
        s(d.path()),
        "--model",
        s(&m),
        "--out",
        s(&out),
        "--stage-report",
        s(&report),
        "--jobs",
        "1",
        "--candidates",
        "1",
    ]);
    o.expect_code(0);
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{}.json", s(&out))).unwrap())
            .unwrap();
    assert!(side["timing_ms"]["localise"].as_f64().unwrap() > 0.0);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(r["schema_version"], 1);
    let inst = r["overall"]["instances"].as_u64().unwrap();
    assert!(inst >= 4, "{r}");
    let rec = r["overall"]["recall"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&rec));
    // what the localiser's segmentation did, and the recall it would have with the GT's
    for k in ["seg_precision", "seg_recall", "recall_with_gt_segmentation"] {
        let v = r["overall"][k].as_f64().unwrap_or(-1.0);
        assert!((0.0..=1.0).contains(&v), "{k}: {r}");
    }
    // several localisations per object: every candidate's estimate is written; with
    // --refine the best-fitting one of each object and image alone; the recall of any
    // candidate is at least the best one's
    let rows = |p: &Path| {
        let e = ra6d::dataset::results::read_estimates(p, Default::default())
            .unwrap()
            .estimates;
        let keys: std::collections::BTreeSet<_> =
            e.iter().map(|e| (e.scene_id, e.im_id, e.obj_id)).collect();
        (e.len(), keys.len())
    };
    let (one, _) = rows(&out);
    // several passes of the crop network keep one estimate (their medoid) of every
    // localisation that any pass gave one for
    let plain = d.path().join("p/passes.csv");
    let o = ra6d(&[
        "infer",
        "--dataset",
        s(d.path()),
        "--model",
        s(&m),
        "--out",
        s(&plain),
        "--passes",
        "3",
        "--jobs",
        "1",
        "--candidates",
        "1",
    ]);
    o.expect_code(0);
    let (n3, keys3) = rows(&plain);
    assert!(
        n3 == keys3 && n3 >= one,
        "{n3} rows, {keys3} objects, {one} with one pass"
    );
    let side3: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{}.json", s(&plain))).unwrap())
            .unwrap();
    assert_eq!(
        (side["passes"].clone(), side3["passes"].clone()),
        (1.into(), 3.into())
    );
    // a whole-frame model has no localiser to ask, and 0 candidates or passes is no
    // setting
    let refused = |flag: &str| {
        for (model, k) in [(&loc, "2"), (&m, "0")] {
            let o = ra6d(&[
                "infer",
                "--dataset",
                s(d.path()),
                "--model",
                s(model),
                flag,
                k,
            ]);
            o.expect_code(2);
            assert!(o.stderr.contains(&flag[2..]), "{}", o.stderr);
        }
    };
    refused("--passes");
    // a second zoom-in keeps one estimate per object, at most one per localisation
    // that gave one; the sidecar says so; a whole-frame model and 5 are refused
    let again = d.path().join("p/recrop.csv");
    let o = ra6d(&[
        "infer",
        "--dataset",
        s(d.path()),
        "--model",
        s(&m),
        "--out",
        s(&again),
        "--recrop",
        "1",
        "--jobs",
        "1",
        "--candidates",
        "1",
    ]);
    o.expect_code(0);
    let (nr, keysr) = rows(&again);
    assert!(
        nr == keysr && nr <= one,
        "{nr} rows, {keysr} objects, {one} before"
    );
    let sider: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{}.json", s(&again))).unwrap())
            .unwrap();
    assert_eq!(sider["recrop"], 1);
    for (model, k) in [(&loc, "1"), (&m, "5")] {
        let o = ra6d(&[
            "infer",
            "--dataset",
            s(d.path()),
            "--model",
            s(model),
            "--recrop",
            k,
        ]);
        o.expect_code(2);
        assert!(o.stderr.contains("recrop"), "{}", o.stderr);
    }
    // `infer` with the two-stage model, one thread, into `out`
    let infer_into = |out: &Path, extra: &[&str]| {
        let mut a = vec![
            "infer",
            "--dataset",
            s(d.path()),
            "--model",
            s(&m),
            "--out",
            s(out),
            "--jobs",
            "1",
        ];
        a.extend_from_slice(extra);
        ra6d(&a)
    };
    let many = d.path().join("p/many.csv");
    let infer_many = |extra: &[&str]| {
        let mut a = vec!["--candidates", "3"];
        a.extend_from_slice(extra);
        infer_into(&many, &a)
    };
    infer_many(&["--stage-report", s(&report), "--all-candidates"]).expect_code(0);
    let (n, keys) = rows(&many);
    assert!(
        n >= one && keys <= n,
        "{n} rows, {keys} objects, {one} with one candidate"
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let any = r["overall"]["recall_any_candidate"].as_f64().unwrap();
    assert!(any >= r["overall"]["recall"].as_f64().unwrap(), "{r}");
    // verifying (the default with several candidates) keeps one of each object's
    // candidates, its pose unmoved
    let all_rows = std::fs::read_to_string(&many).unwrap();
    infer_many(&[]).expect_code(0);
    let (n_verified, keys_verified) = rows(&many);
    assert_eq!(
        n_verified, keys_verified,
        "one estimate per object and image"
    );
    assert_eq!(keys_verified, keys);
    let pose_of = |line: &str| {
        line.split(',')
            .skip(4)
            .take(2)
            .collect::<Vec<_>>()
            .join(",")
    };
    let candidates: std::collections::HashSet<String> =
        all_rows.lines().skip(1).map(pose_of).collect();
    for line in std::fs::read_to_string(&many).unwrap().lines().skip(1) {
        assert!(candidates.contains(&pose_of(line)), "moved: {line}");
    }
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{}.json", s(&many))).unwrap())
            .unwrap();
    assert_eq!(side["verify"], true, "{side}");
    let verified = std::fs::read_to_string(&many).unwrap();
    infer_many(&["--verify"]).expect_code(0);
    assert_eq!(std::fs::read_to_string(&many).unwrap(), verified);
    for clash in [["--verify", "--refine"], ["--verify", "--all-candidates"]] {
        let o = infer_many(&clash);
        o.expect_code(2);
        assert!(o.stderr.contains("verify"), "{}", o.stderr);
    }
    let o = ra6d(&[
        "infer",
        "--dataset",
        s(d.path()),
        "--model",
        s(&m),
        "--verify",
        "--candidates",
        "1",
    ]);
    o.expect_code(2);
    assert!(o.stderr.contains("--candidates"), "{}", o.stderr);
    // the default for a two-stage model: four candidates, verified, colours checked
    let dflt = d.path().join("p/default.csv");
    let infer_default = |extra: &[&str]| {
        infer_into(&dflt, extra).expect_code(0);
        let side: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(format!("{}.json", s(&dflt))).unwrap())
                .unwrap();
        side
    };
    let side = infer_default(&[]);
    let (nd, keysd) = rows(&dflt);
    assert_eq!(nd, keysd, "one estimate per object and image");
    assert_eq!(
        (side["candidates"].clone(), side["verify"].clone()),
        (4.into(), true.into()),
        "{side}"
    );
    assert_eq!(side["colour_check"], true, "{side}");
    let side = infer_default(&["--no-colour-check"]);
    assert_eq!(side["colour_check"], false, "{side}");
    infer_many(&["--refine", "--refine-hypotheses", "0"]).expect_code(0);
    let (n_refined, keys_refined) = rows(&many);
    assert_eq!(n_refined, keys_refined, "one estimate per object and image");
    assert_eq!(keys_refined, keys);
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{}.json", s(&many))).unwrap())
            .unwrap();
    assert_eq!(side["candidates"], 3, "{side}");
    refused("--candidates");
    // on the GT centres every instance gets a crop, so every object of a frame an estimate
    let o = ra6d(&[
        "infer",
        "--dataset",
        s(d.path()),
        "--model",
        s(&m),
        "--out",
        s(&out),
        "--oracle-centres",
        "--jobs",
        "1",
    ]);
    o.expect_code(0);
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{}.json", s(&out))).unwrap())
            .unwrap();
    assert!(
        side["method"].as_str().unwrap().contains("GT centres"),
        "{side}"
    );
    ra6d(&["eval", "--dataset", s(d.path()), "--predictions", s(&out)]).expect_code(0);
    // without its localiser a two-stage model is refused, naming the folder
    std::fs::remove_dir_all(m.join("localiser")).unwrap();
    a.clear();
    let o = ra6d(&["infer", "--dataset", s(d.path()), "--model", s(&m)]);
    o.expect_code(2);
    assert!(o.stderr.contains("localiser"), "{}", o.stderr);
}

#[test]
fn composites_keep_the_pose_and_annotate_every_target() {
    let d = data_copy();
    let out = d.path().join("comp");
    // train objects pasted onto the (cluttered) test frames
    let o = ra6d(&[
        "composite",
        "--dataset",
        s(d.path()),
        "--split",
        "train",
        "--bg-split",
        "test",
        "--min-visib",
        "0.05",
        "--out",
        s(&out),
    ]);
    o.expect_code(0);
    let rep: serde_json::Value = serde_json::from_str(o.stdout.trim()).unwrap();
    let written = rep["written"].as_u64().unwrap();
    assert!(written >= 1, "{rep}");
    ra6d(&["validate", s(&out)]).expect_code(0);
    // the pasted instance comes first with the training frame's pose; the background's
    // targets follow, and no target twice
    let mut seen = 0;
    for scene in ["000006", "000011", "000016", "000017"] {
        let p = out.join("train").join(scene).join("scene_gt.json");
        if !p.exists() {
            continue;
        }
        let src: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(d.path().join("train").join(scene).join("scene_gt.json"))
                .unwrap(),
        )
        .unwrap();
        let gt: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
        let (_, first) = gt.as_object().unwrap().iter().next().unwrap();
        assert_eq!(first[0], src["0"][0]);
        let mut ids: Vec<u64> = first
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["obj_id"].as_u64().unwrap())
            .collect();
        let n = ids.len();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), n, "{ids:?}");
        seen += 1;
    }
    assert_eq!(seen as u64, written);
    // a second run into the same split is refused
    ra6d(&[
        "composite",
        "--dataset",
        s(d.path()),
        "--bg-split",
        "test",
        "--out",
        s(&out),
    ])
    .expect_code(2);
}

/// [`train_tiny`] of a `tiny-crop` teacher for `epochs`, resumed or not.
fn train_crop_teacher(
    data: &Path,
    out: &Path,
    epochs: &str,
    resume: bool,
    extra: &[&str],
) -> crate::util::Out {
    let mut a = vec![
        "--preset",
        "tiny-crop",
        "--role",
        "teacher",
        "--epochs",
        epochs,
    ];
    if resume {
        a.push("--resume");
    }
    a.extend_from_slice(extra);
    train_tiny(data, out, &a)
}

/// `--init` starts a crop teacher from another model's weights in a new run: the heads
/// that model lacks (here the coordinate and fragment heads `tiny-crop` has not) start
/// afresh, the image scale may differ, and the fragment head trains and is what
/// `infer --fit fragments` (and `auto`) uses; a model without one is refused.
#[test]
fn init_adds_a_fragment_head_that_trains_and_fits() {
    let d = data_copy();
    let loc = d.path().join("m/loc");
    train_tiny(d.path(), &loc, &["--role", "teacher", "--epochs", "1"]).expect_code(0);
    let a = d.path().join("m/a");
    train_crop_teacher(d.path(), &a, "1", false, &["--localiser", s(&loc)]).expect_code(0);
    let b = d.path().join("m/b");
    let o = train_crop_teacher(
        d.path(),
        &b,
        "1",
        false,
        &[
            "--init",
            s(&a),
            "--fragments",
            "8",
            "--image-scale",
            "0.5",
            "--localiser",
            s(&loc),
        ],
    );
    o.expect_code(0);
    for want in [
        "starting from the weights of",
        "new heads start afresh: coord, frag",
        "fragment loss",
    ] {
        assert!(o.stderr.contains(want), "{want}: {}", o.stderr);
    }
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["net"]["fragments"], 8);
    assert_eq!(cfg["net"]["coord_head"], true);
    assert_eq!(cfg["net"]["image_scale"], 0.5);
    assert_eq!(cfg["epochs_done"], 1);
    assert_eq!(cfg["init"], format!("{} (1 epochs)", s(&a)));
    let infer = |m: &Path, out: &Path| {
        ra6d(&[
            "infer",
            "--dataset",
            s(d.path()),
            "--model",
            s(m),
            "--fit",
            "fragments",
            "--jobs",
            "1",
            "--out",
            s(out),
        ])
    };
    let out = d.path().join("p/frag.csv");
    infer(&b, &out).expect_code(0);
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{}.json", s(&out))).unwrap())
            .unwrap();
    assert!(side.to_string().contains(r#""fit":"fragments""#), "{side}");
    let o = infer(&a, &d.path().join("p/none.csv"));
    o.expect_code(2);
    assert!(o.stderr.contains("no fragment head"), "{}", o.stderr);
    assert!(!d.path().join("p/none.csv").exists());
    // a new run, not a resumed one
    train_crop_teacher(d.path(), &b, "2", true, &["--init", s(&a)]).expect_code(2);
}

/// N is a sampling setting, not a weight's shape: a run resumed with another `--points`
/// goes on from the checkpoint's weights with the new N (and says so), and the model it
/// ends with records that N; resumed without `--points` it keeps the checkpoint's. The
/// same for `--image-scale`.
#[test]
fn resume_may_change_the_points_per_cloud() {
    let d = data_copy();
    let out = d.path().join("m/n");
    let train = |epochs: &str, points: Option<&str>, resume: bool| {
        let mut a = Vec::new();
        if let Some(n) = points {
            a.extend(["--points", n]);
        }
        train_crop_teacher(d.path(), &out, epochs, resume, &a)
    };
    train("1", Some("256"), false).expect_code(0);
    let o = train("2", Some("512"), true);
    o.expect_code(0);
    assert!(
        o.stderr.contains(
            "resuming with N = 512 points per cloud (the checkpoint was trained with 256)"
        ),
        "{}",
        o.stderr
    );
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["net"]["points"], 512);
    assert_eq!(cfg["epochs_done"], 2);
    assert_eq!(cfg["history"].as_array().unwrap().len(), 2);
    // without --points a resumed run keeps the checkpoint's N (not the preset's)
    let o = train("3", None, true);
    o.expect_code(0);
    assert!(!o.stderr.contains("resuming with N ="), "{}", o.stderr);
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["net"]["points"], 512);
    assert_eq!(cfg["epochs_done"], 3);
    // nor is the image scale (what a crop's RGB is resampled from)
    let o = train_crop_teacher(d.path(), &out, "4", true, &["--image-scale", "0.5"]);
    o.expect_code(0);
    assert!(
        o.stderr
            .contains("resuming with image scale 0.5 (the checkpoint was trained at 1)"),
        "{}",
        o.stderr
    );
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["net"]["image_scale"], 0.5);
    assert_eq!(cfg["net"]["points"], 512);
}

/// A checkpoint whose head scale is not the preset's (made before `head_scale`, when it
/// was 1) resumes with its own scale; any other difference is still refused.
#[test]
fn resume_keeps_the_checkpoints_head_scale() {
    let d = data_copy();
    let out = d.path().join("m/resumed");
    let train =
        |epochs: &str, resume: bool| train_crop_teacher(d.path(), &out, epochs, resume, &[]);
    train("1", false).expect_code(0);
    let cfg_path = out.join("config.json");
    let mut cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cfg_path).unwrap()).unwrap();
    cfg["net"]["head_scale"] = serde_json::json!(0.5);
    std::fs::write(&cfg_path, serde_json::to_string(&cfg).unwrap()).unwrap();
    let o = train("2", true);
    o.expect_code(0);
    let after: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cfg_path).unwrap()).unwrap();
    assert_eq!(after["net"]["head_scale"], 0.5);
    assert_eq!(after["epochs_done"], 2);
    // the finished run's batch-norm statistics are of epoch 1's weights: re-estimated
    // after epoch 2 (a finished run given more epochs used to keep them)
    assert!(
        o.stderr.contains("batch-norm statistics re-estimated"),
        "{}",
        o.stderr
    );
    assert_eq!(after["precise_bn"], true);
    // another head width is another network: refused, naming the checkpoint
    let mut cfg = after.clone();
    cfg["net"]["head_width"] = serde_json::json!(16);
    std::fs::write(&cfg_path, serde_json::to_string(&cfg).unwrap()).unwrap();
    let o = train("3", true);
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(o.stderr.contains("config.json"), "{}", o.stderr);
}
