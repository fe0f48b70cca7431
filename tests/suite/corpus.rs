//! The bad-input corpus (`tests/data/bad/`, written by its `make_corpus.py`): each broken
//! file is put where ra6d reads that kind of file, and the command that reads it must
//! refuse it with exit 2 and one message naming the file — no panic, no output file for
//! it, no temporary file left behind. Plus what cannot be a committed file: a predictions
//! CSV of 10⁶ rows, a symlink loop in a dataset tree, a dataset under a non-UTF-8 path.

use crate::util::{files_below, ra6d, s, sample_copy, Out};
use std::path::{Path, PathBuf};

fn corpus(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/bad")
        .join(rel)
}

/// Exit 2, no panic, and exactly one error line about a file, naming `needle` (a batch
/// command adds its `N frame(s) failed` summary line).
fn refused(o: &Out, case: &str, needle: &str) {
    assert_eq!(o.code, 2, "{case}: exit status\n{}", o.stderr);
    assert!(!o.stderr.contains("panicked"), "{case}: {}", o.stderr);
    let errors: Vec<&str> = o
        .stderr
        .lines()
        .filter(|l| l.starts_with("error"))
        .filter(|l| !l.ends_with("frame(s) failed"))
        .collect();
    assert_eq!(errors.len(), 1, "{case}: one message\n{}", o.stderr);
    assert!(
        errors[0].contains(needle),
        "{case}: the message names {needle}\n{}",
        o.stderr
    );
}

fn no_temporaries(root: &Path, case: &str) {
    for f in files_below(root) {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            !name.starts_with(ra6d::io::TMP_PREFIX),
            "{case}: left {}",
            f.display()
        );
    }
}

/// The tiny paired dataset with its attention maps made (DCP), so that `agp` can run.
fn dataset() -> tempfile::TempDir {
    let d = sample_copy();
    ra6d(&["dehaze", "--dataset", s(d.path()), "--method", "dcp", "-q"]).expect_code(0);
    d
}

/// Replaces `target` (relative to the dataset) by corpus file `bad`, runs `args`
/// (`{ds}` is the dataset) and checks the refusal.
fn case(bad: &str, target: &str, args: &[&str], needle: &str, no_output: &[&str]) {
    let d = dataset();
    let dst = d.path().join(target);
    std::fs::copy(corpus(bad), &dst).unwrap();
    let before = std::fs::read(&dst).unwrap();
    let args: Vec<String> = args
        .iter()
        .map(|a| a.replace("{ds}", s(d.path())))
        .collect();
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = ra6d(&args);
    refused(&o, bad, needle);
    assert_eq!(
        std::fs::read(&dst).unwrap(),
        before,
        "{bad}: input modified"
    );
    for f in no_output {
        assert!(!d.path().join(f).exists(), "{bad}: {f} written");
    }
    no_temporaries(d.path(), bad);
}

const EVAL: &[&str] = &[
    "eval",
    "--dataset",
    "{ds}",
    "--predictions",
    "{ds}/predictions/gt-noise-small.csv",
];

#[test]
fn meshes() {
    for bad in [
        "ply/truncated.ply",
        "ply/huge_vertex_count.ply",
        "ply/empty.ply",
        "ply/not_a_ply.ply",
        "ply/face_index_out_of_range.ply",
        "ply/nan_vertex.ply",
    ] {
        case(bad, "models/obj_000001.ply", EVAL, "obj_000001.ply", &[]);
    }
}

#[test]
fn results_csvs() {
    for bad in [
        "csv/empty.csv",
        "csv/nan_translation.csv",
        "csv/inf_score.csv",
        "csv/not_utf8.csv",
        "csv/truncated_row.csv",
        "csv/negative_ids.csv",
    ] {
        case(
            bad,
            "predictions/bad.csv",
            &[
                "eval",
                "--dataset",
                "{ds}",
                "--predictions",
                "{ds}/predictions/bad.csv",
            ],
            "bad.csv",
            &[],
        );
        // refine reads it the same way, and writes nothing
        case(
            bad,
            "predictions/bad.csv",
            &[
                "refine",
                "--dataset",
                "{ds}",
                "--condition",
                "clean",
                "--predictions",
                "{ds}/predictions/bad.csv",
                "--out",
                "{ds}/refined.csv",
            ],
            "bad.csv",
            &["refined.csv", "refined.csv.json"],
        );
    }
}

#[test]
fn dataset_jsons() {
    for bad in [
        "json/scene_gt_truncated.json",
        "json/scene_gt_nan.json",
        "json/scene_gt_overflow.json",
        "json/scene_gt_wrong_type.json",
        "json/empty.json",
    ] {
        case(bad, "test/000001/scene_gt.json", EVAL, "scene_gt.json", &[]);
    }
    for bad in [
        "json/models_info_negative_diameter.json",
        "json/models_info_not_an_object.json",
        "json/empty.json",
    ] {
        case(
            bad,
            "models/models_info.json",
            EVAL,
            "models_info.json",
            &[],
        );
    }
    for bad in ["json/scene_camera_without_cam_K.json", "json/empty.json"] {
        case(
            bad,
            "test/000001/scene_camera.json",
            &["agp", "--dataset", "{ds}"],
            "scene_camera.json",
            &["test/000001/aerosol/agp"],
        );
    }
}

#[test]
fn images_and_maps() {
    let agp = &["agp", "--dataset", "{ds}", "--objects", "1"];
    let none = &["test/000001/aerosol/agp/000000.ply"];
    for bad in [
        "png/depth_8bit.png",
        "png/depth_wrong_size.png",
        "png/empty.png",
        "png/truncated_rgb.png",
    ] {
        case(
            bad,
            "test/000001/aerosol/depth/000000.png",
            agp,
            "000000.png",
            none,
        );
    }
    for bad in [
        "exr/attention_nan.exr",
        "exr/attention_inf.exr",
        "exr/truncated.exr",
        "exr/attention_wrong_size.exr",
        // found by fuzzing (fuzz/artifacts/exr/oom-8e73190…): a 469-byte file whose
        // header declares a 754,974,641 × 6 window; it took > 2 GiB before the fix
        "exr/huge_window.exr",
    ] {
        case(
            bad,
            "test/000001/aerosol/attention/000000.exr",
            agp,
            "000000.exr",
            none,
        );
    }
    let dehaze = &["dehaze", "--dataset", "{ds}", "--method", "dcp", "--force"];
    for bad in [
        "png/truncated_rgb.png",
        "png/empty.png",
        "png/rgb_16bit_gray.png",
        "png/bad_crc.png",
    ] {
        case(
            bad,
            "test/000001/aerosol/rgb/000000.png",
            dehaze,
            "000000.png",
            &[],
        );
    }
}

#[test]
fn plans() {
    for bad in [
        "plan/not_toml.toml",
        "plan/unknown_command.toml",
        "plan/empty.toml",
        "plan/later_step.toml",
        "plan/bad_utf8.toml",
    ] {
        let t = tempfile::tempdir().unwrap();
        let out = t.path().join("study");
        let o = ra6d(&["experiment", s(&corpus(bad)), "--out", s(&out), "--dry-run"]);
        let name = Path::new(bad).file_name().unwrap().to_string_lossy();
        refused(&o, bad, &name);
        assert!(!out.exists(), "{bad}: wrote {}", out.display());
    }
}

/// 10⁶ rows, the last one broken: refused naming its line, without holding more than a
/// bounded amount of memory (the process runs under a 2 GiB address-space limit).
#[test]
fn a_million_row_predictions_csv() {
    let d = sample_copy();
    let p = d.path().join("predictions/big.csv");
    let mut body = String::with_capacity(80_000_000);
    body.push_str("scene_id,im_id,obj_id,score,R,t,time\n");
    for i in 0..999_999u32 {
        body.push_str(&format!(
            "1,{},1,0.5,1 0 0 0 1 0 0 0 1,0 0 {},0.1\n",
            i % 3,
            400 + i % 100
        ));
    }
    body.push_str("1,0,1,0.5,1 0 0 0 1 0 0 0 1,0 0,0.1\n");
    std::fs::write(&p, body).unwrap();
    let o = crate::util::ra6d_limited(
        2 << 30,
        &["eval", "--dataset", s(d.path()), "--predictions", s(&p)],
    );
    refused(&o, "10⁶ rows", "line 1000001");
}

#[test]
fn a_symlink_loop_in_the_dataset_tree() {
    let d = sample_copy();
    let lp = d.path().join("test/000009");
    std::os::unix::fs::symlink(&lp, &lp).unwrap();
    let o = ra6d(&[
        "eval",
        "--dataset",
        s(d.path()),
        "--predictions",
        s(&d.path().join("predictions/gt-noise-small.csv")),
    ]);
    refused(&o, "symlink loop", "000009");
}

#[test]
fn a_dataset_under_a_non_utf8_path() {
    use std::os::unix::ffi::OsStrExt;
    let t = tempfile::tempdir().unwrap();
    let root = t.path().join(std::ffi::OsStr::from_bytes(b"caps-\xff\xfe"));
    crate::fixture::write_tiny_dataset(&root);
    let predictions = root.join("predictions/gt-noise-small.csv");
    let eval = || {
        crate::util::ra6d_os(&[
            "eval".as_ref(),
            "--dataset".as_ref(),
            root.as_os_str(),
            "--predictions".as_ref(),
            predictions.as_os_str(),
        ])
    };
    // it works (paths are not text), and names the file lossily when it reports one
    eval().expect_code(0);
    std::fs::write(root.join("models/obj_000001.ply"), b"").unwrap();
    let bad = eval();
    refused(&bad, "non-UTF-8 path", "obj_000001.ply");
}
