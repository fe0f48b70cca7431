//! `ra6d dehaze`, `correlate` and `agp` on a small synthetic dataset, and their bad inputs.

use crate::util::{ra6d, s};

fn small_dataset() -> tempfile::TempDir {
    let t = tempfile::tempdir().unwrap();
    ra6d(&[
        "-q",
        "synth",
        "--out",
        s(t.path()),
        "--objects",
        "cat,globevalve",
        "--frames",
        "2",
        "--size",
        "160x120",
        "--splits",
        "test",
    ])
    .expect_code(0);
    t
}

#[test]
fn dehaze_correlate_agp_pipeline() {
    let t = small_dataset();
    let d = t.path();
    // correlate before dehaze: a clear message
    let r = ra6d(&["correlate", "--dataset", s(d)]);
    r.expect_code(2);
    assert!(
        r.stderr.contains("attention") && r.stderr.contains("ra6d dehaze"),
        "{}",
        r.stderr
    );
    assert!(r.stdout.is_empty());
    // target attention needs no files
    let r = ra6d(&[
        "correlate",
        "--dataset",
        s(d),
        "--attention",
        "target",
        "--format",
        "json",
        "--bootstrap",
        "50",
    ]);
    r.expect_code(0);
    let j: serde_json::Value = serde_json::from_str(&r.stdout).unwrap();
    assert_eq!(j["schema_version"], 1);
    let rows = j["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 6); // scene: cat, globevalve, all; object: the same
    assert_eq!(rows[2]["object"], "all");
    assert_eq!(rows[2]["frames"], 4);
    assert_eq!(rows[0]["bins"].as_array().unwrap().len(), 11);
    let rho = rows[2]["spearman"].as_f64().unwrap();
    let ci = rows[2]["ci95"].as_array().unwrap();
    assert!(ci[0].as_f64().unwrap() <= rho && rho <= ci[1].as_f64().unwrap());
    // dehaze, then correlate on the DCP maps, then the AGP
    ra6d(&["-q", "dehaze", "--dataset", s(d), "--method", "dcp"]).expect_code(0);
    assert!(d.join("test/000006/aerosol/attention/000001.exr").exists());
    assert!(d.join("test/000017/aerosol/restored/000000.png").exists());
    let r = ra6d(&[
        "correlate",
        "--dataset",
        s(d),
        "--format",
        "csv",
        "--bootstrap",
        "20",
        "--bins",
        "5",
    ]);
    r.expect_code(0);
    assert!(
        r.stdout.starts_with(
            "scope,object,frames,pixels,spearman,ci95_low,ci95_high,spearman_binned\n"
        ),
        "{}",
        r.stdout
    );
    // the figure, as PNG and SVG
    let png = d.join("corr.png");
    let svg = d.join("corr.svg");
    ra6d(&[
        "-q",
        "correlate",
        "--dataset",
        s(d),
        "--bootstrap",
        "10",
        "--plot",
        s(&png),
    ])
    .expect_code(0);
    ra6d(&[
        "-q",
        "correlate",
        "--dataset",
        s(d),
        "--bootstrap",
        "10",
        "--plot",
        s(&svg),
    ])
    .expect_code(0);
    assert_eq!(
        ra6d::io::png::read_rgb(&png).unwrap().size(),
        ra6d::image::ImageSize::new(1120, 480)
    );
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    let r = ra6d(&[
        "correlate",
        "--dataset",
        s(d),
        "--plot",
        s(&d.join("corr.gif")),
    ]);
    r.expect_code(2);
    assert!(r.stderr.contains("--plot") && r.stdout.is_empty());
    ra6d(&["-q", "agp", "--dataset", s(d), "--points", "500"]).expect_code(0);
    let agp = d.join("test/000006/agp/000000.ply");
    let clean = d.join("test/000006/clean/cloud/000000.ply");
    let a = ra6d::agp::from_ply(&ra6d::io::ply::read_ply(&agp).unwrap(), &agp).unwrap();
    let c = ra6d::agp::from_ply(&ra6d::io::ply::read_ply(&clean).unwrap(), &clean).unwrap();
    assert_eq!(a.points.len(), 500);
    // the PLY says nx ny nz: unit normals, or zero where none was estimated (the 3×3
    // median used to leave |n| between 0.82 and 1.05)
    for p in a.points.iter().chain(&c.points) {
        let n = p.normal;
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        assert!(
            n == [0.0; 3] || (len - 1.0).abs() < 1e-5,
            "|n| = {len} at ({}, {})",
            p.u,
            p.v
        );
    }
    let with_normal = a.points.iter().filter(|p| p.normal != [0.0; 3]).count();
    assert!(with_normal > 0, "{with_normal} of 500 points with a normal");
    assert!(
        a.points.iter().all(|p| p.attention.is_some())
            && c.points.iter().all(|p| p.attention.is_none())
    );
    // the same pixels in both clouds, and each AGP point carries the EXR's attention
    let att =
        ra6d::io::exr::read_float_map(&d.join("test/000006/aerosol/attention/000000.exr")).unwrap();
    for (p, q) in a.points.iter().zip(&c.points) {
        assert_eq!((p.u, p.v), (q.u, q.v));
        assert_eq!(p.attention, Some(att.get(p.u as usize, p.v as usize)));
    }
    // resumable: a second run keeps everything
    let r = ra6d(&["agp", "--dataset", s(d), "--points", "500"]);
    assert!(
        r.stderr.contains("0 clouds written, 4 kept"),
        "{}",
        r.stderr
    );
    // sharded: two halves write the same files as one run
    let before = std::fs::read(&agp).unwrap();
    ra6d(&[
        "-q",
        "agp",
        "--dataset",
        s(d),
        "--points",
        "500",
        "--force",
        "--shard",
        "0/2",
    ])
    .expect_code(0);
    ra6d(&[
        "-q",
        "agp",
        "--dataset",
        s(d),
        "--points",
        "500",
        "--force",
        "--shard",
        "1/2",
    ])
    .expect_code(0);
    assert_eq!(std::fs::read(&agp).unwrap(), before);
    expect_error(&["agp", "--dataset", s(d), "--shard", "2/2"], &["--shard"]);
    // --rgb raw for the no-dehaze ablation
    ra6d(&[
        "-q",
        "agp",
        "--dataset",
        s(d),
        "--points",
        "100",
        "--rgb",
        "raw",
        "--force",
    ])
    .expect_code(0);
    // cap and target write too
    ra6d(&[
        "-q",
        "dehaze",
        "--dataset",
        s(d),
        "--method",
        "cap",
        "--force",
        "--objects",
        "cat",
    ])
    .expect_code(0);
    ra6d(&[
        "-q",
        "dehaze",
        "--dataset",
        s(d),
        "--method",
        "target",
        "--force",
    ])
    .expect_code(0);
}

fn expect_error(args: &[&str], needles: &[&str]) {
    let r = ra6d(args);
    r.expect_code(2);
    assert!(r.stdout.is_empty());
    for n in needles {
        assert!(r.stderr.contains(n), "{n:?} not in {}", r.stderr);
    }
    assert!(!r.stderr.contains("panicked"));
}

#[test]
fn bad_inputs() {
    let t = small_dataset();
    let d = t.path();
    ra6d(&["-q", "dehaze", "--dataset", s(d), "--method", "dcp"]).expect_code(0);
    expect_error(
        &["correlate", "--dataset", s(d), "--bins", "0"],
        &["--bins"],
    );
    expect_error(&["agp", "--dataset", s(d), "--points", "0"], &["--points"]);
    assert!(!d.join("test/000006/agp").exists());
    // an attention map of the wrong size
    let bad = d.join("test/000006/aerosol/attention/000001.exr");
    ra6d::io::exr::write_float_map(
        &bad,
        &ra6d::image::FloatMap::new(ra6d::image::ImageSize::new(80, 60)),
    )
    .unwrap();
    expect_error(
        &["correlate", "--dataset", s(d)],
        &["000001.exr", "size", "80x60"],
    );
    let r = ra6d(&["agp", "--dataset", s(d), "--points", "50"]);
    r.expect_code(2);
    assert!(
        r.stderr.contains("000001.exr") && r.stderr.contains("80x60"),
        "{}",
        r.stderr
    );
    assert!(
        !d.join("test/000006/agp/000001.ply").exists(),
        "no output for the bad frame"
    );
    assert!(
        d.join("test/000006/agp/000000.ply").exists(),
        "the good frames go on"
    );
    // a non-16-bit depth
    let depth = d.join("test/000017/aerosol/depth/000000.png");
    ra6d::io::png::write_gray(
        &depth,
        &ra6d::image::GrayImage::new(ra6d::image::ImageSize::new(160, 120)),
    )
    .unwrap();
    expect_error(
        &[
            "correlate",
            "--dataset",
            s(d),
            "--objects",
            "globevalve",
            "--attention",
            "target",
        ],
        &["000000.png", "16-bit"],
    );
    // a missing clean half
    std::fs::remove_dir_all(d.join("test/000017/clean")).unwrap();
    expect_error(
        &[
            "correlate",
            "--dataset",
            s(d),
            "--objects",
            "globevalve",
            "--attention",
            "target",
        ],
        &["clean"],
    );
}

#[test]
fn train_dehaze_then_dehaze_with_the_network() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path().join("d");
    ra6d(&[
        "-q",
        "synth",
        "--out",
        s(&d),
        "--objects",
        "glue",
        "--frames",
        "1",
        "--size",
        "160x120",
    ])
    .expect_code(0);
    let m = t.path().join("model");
    let r = ra6d(&[
        "train-dehaze",
        "--dataset",
        s(&d),
        "--epochs",
        "2",
        "--steps",
        "2",
        "--batch",
        "2",
        "--crop",
        "32",
        "--out",
        s(&m),
    ]);
    r.expect_code(0);
    assert!(r.stderr.contains("epoch 2/2: loss"), "{}", r.stderr);
    let log = std::fs::read_to_string(m.join("train_log.csv")).unwrap();
    assert_eq!(log.lines().count(), 3, "{log}");
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(m.join("config.json")).unwrap()).unwrap();
    assert_eq!(info["epochs_done"], 2);
    // the saved weights reload and give what `ra6d dehaze --method net` writes
    ra6d(&[
        "-q",
        "dehaze",
        "--dataset",
        s(&d),
        "--method",
        "net",
        "--model",
        s(&m),
    ])
    .expect_code(0);
    let net = ra6d::attention::net::Dehazer::load(&m).unwrap();
    let hazy = ra6d::io::png::read_rgb(&d.join("test/000011/aerosol/rgb/000000.png")).unwrap();
    let out = net.run(&hazy);
    assert_eq!(
        out.restored,
        ra6d::io::png::read_rgb(&d.join("test/000011/aerosol/restored/000000.png")).unwrap()
    );
    assert_eq!(
        out.attention,
        ra6d::io::exr::read_float_map(&d.join("test/000011/aerosol/attention/000000.exr")).unwrap()
    );
    // --method net without --model, and a missing model
    expect_error(
        &["dehaze", "--dataset", s(&d), "--method", "net"],
        &["--model"],
    );
    expect_error(
        &[
            "dehaze",
            "--dataset",
            s(&d),
            "--method",
            "net",
            "--model",
            s(&t.path().join("nope")),
        ],
        &["config.json"],
    );
}

#[test]
fn train_dehaze_learns_from_several_datasets_and_their_optical_depth() {
    let t = tempfile::tempdir().unwrap();
    let (a, b) = (t.path().join("a"), t.path().join("b"));
    for (d, extra) in [(&a, "--write-optical-depth"), (&b, "-q")] {
        ra6d(&[
            "-q",
            "synth",
            "--out",
            s(d),
            "--objects",
            "glue",
            "--frames",
            "1",
            "--size",
            "160x120",
            extra,
        ])
        .expect_code(0);
    }
    let m = t.path().join("model");
    let train = |extra: &[&str]| {
        let mut args = vec![
            "train-dehaze",
            "--dataset",
            s(&a),
            "--dataset",
            s(&b),
            "--split",
            "test",
            "--epochs",
            "1",
            "--steps",
            "2",
            "--batch",
            "2",
            "--crop",
            "32",
            "--out",
            s(&m),
        ];
        args.extend_from_slice(extra);
        ra6d(&args)
    };
    train(&[]).expect_code(0);
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(m.join("config.json")).unwrap()).unwrap();
    // both datasets, the physics output with the dark channel's airlight, augmentation on
    let data = info["data"].as_str().unwrap();
    assert!(data.contains(s(&a)) && data.contains(s(&b)), "{data}");
    assert_eq!(info["net"]["output"], "physics");
    assert_eq!(info["net"]["airlight"], "dark-channel");
    assert_eq!(info["train"]["transmission_weight"], 0.5);
    assert_eq!(info["train"]["augment"]["min_scale"], 0.25);
    // the optical depth is read: a wrong-sized one is an error naming it
    let tau = a.join("test/000011/aerosol/optical_depth/000000.exr");
    let small =
        ra6d::image::FloatMap::from_vec(ra6d::image::ImageSize::new(8, 8), vec![0.5; 64]).unwrap();
    ra6d::io::exr::write_float_map(&tau, &small).unwrap();
    expect_error(
        &[
            "train-dehaze",
            "--dataset",
            s(&a),
            "--split",
            "test",
            "--epochs",
            "1",
            "--steps",
            "1",
            "--crop",
            "32",
            "--out",
            s(&m),
        ],
        &["optical_depth/000000.exr", "size"],
    );
    // one split per dataset, or one for all
    expect_error(
        &[
            "train-dehaze",
            "--dataset",
            s(&a),
            "--dataset",
            s(&b),
            "--split",
            "test",
            "--split",
            "test",
            "--split",
            "train",
            "--out",
            s(&m),
        ],
        &["--split"],
    );
}

/// A resumed (or any later) run removes the temporary files a killed run left beside its
/// outputs, and leaves those of a run still going (another shard on the same folder).
#[test]
fn a_later_run_removes_the_temporary_files_of_a_killed_one() {
    let t = small_dataset();
    let d = t.path();
    let dir = d.join("test/000006/aerosol/restored");
    std::fs::create_dir_all(&dir).unwrap();
    // a process id above every running one (Linux's pid_max is at most 2²²)
    let dead = dir.join(".ra6d-tmp-4194304-a1b2c3");
    // no process id (ra6d before it was in the name): removed once a day old
    let legacy_old = dir.join(".ra6d-tmp-Ab12Cd");
    let legacy_new = dir.join(".ra6d-tmp-Zz99Yy");
    // a live process (this test): kept
    let live = dir.join(format!(".ra6d-tmp-{}-x9y8z7", std::process::id()));
    for f in [&dead, &legacy_old, &legacy_new, &live] {
        std::fs::write(f, b"partial").unwrap();
    }
    let two_days = std::time::SystemTime::now() - std::time::Duration::from_secs(2 * 86_400);
    std::fs::File::options()
        .write(true)
        .open(&legacy_old)
        .unwrap()
        .set_modified(two_days)
        .unwrap();
    ra6d(&[
        "-q",
        "dehaze",
        "--dataset",
        s(d),
        "--method",
        "dcp",
        "--force",
    ])
    .expect_code(0);
    if cfg!(target_os = "linux") {
        assert!(!dead.exists(), "the killed run's file is still there");
    }
    assert!(!legacy_old.exists());
    assert!(legacy_new.exists() && live.exists());
    // and the run's own outputs have no temporary files left
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".ra6d-tmp-"))
        .collect();
    assert_eq!(left.len(), 2, "{left:?}");
}
