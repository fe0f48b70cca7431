//! Bad inputs: exit 2, one message naming the file (and field), no output file.

use crate::util::{ra6d, ra6d_in, s};
use std::path::Path;

fn eval_fixture() -> tempfile::TempDir {
    let t = tempfile::tempdir().unwrap();
    crate::eval::write_eval_fixture(t.path());
    t
}

/// Runs eval with `--errors out.csv` in `dir` and checks exit 2, the message, and that
/// no output file appeared.
fn expect_eval_error(dir: &Path, extra: &[&str], needles: &[&str]) {
    let mut args = vec!["eval", "--errors", "out.csv"];
    args.extend_from_slice(extra);
    let out = ra6d_in(Some(dir), &args);
    out.expect_code(2);
    assert_eq!(out.stdout, "", "no data on stdout after an error");
    assert_eq!(out.stderr.lines().count(), 1, "one message: {}", out.stderr);
    for n in needles {
        assert!(out.stderr.contains(n), "{n:?} not in {}", out.stderr);
    }
    assert!(!out.stderr.contains("panicked"));
    assert!(!dir.join("out.csv").exists(), "partial output written");
}

fn write_predictions(dir: &Path, body: &str) {
    std::fs::write(dir.join("predictions/p.csv"), body).unwrap();
}

const HEADER: &str = "scene_id,im_id,obj_id,score,R,t,time\n";

#[test]
fn predictions_missing_column() {
    let t = eval_fixture();
    write_predictions(
        t.path(),
        "scene_id,im_id,obj_id,score,R,time\n1,0,1,1,1 0 0 0 1 0 0 0 1,-1\n",
    );
    expect_eval_error(
        t.path(),
        &[],
        &["predictions/p.csv", "missing column \"t\""],
    );
}

#[test]
fn predictions_non_numeric_field() {
    let t = eval_fixture();
    write_predictions(
        t.path(),
        &format!("{HEADER}1,0,1,high,1 0 0 0 1 0 0 0 1,0 0 500,-1\n"),
    );
    expect_eval_error(
        t.path(),
        &[],
        &["predictions/p.csv", "line 2, column score", "\"high\""],
    );
}

#[test]
fn predictions_r_with_8_values() {
    let t = eval_fixture();
    write_predictions(
        t.path(),
        &format!("{HEADER}1,0,1,1,1 0 0 0 1 0 0 0,0 0 500,-1\n"),
    );
    expect_eval_error(
        t.path(),
        &[],
        &["predictions/p.csv", "column R", "expected 9"],
    );
}

#[test]
fn predictions_non_orthonormal_r() {
    let t = eval_fixture();
    write_predictions(
        t.path(),
        &format!("{HEADER}1,0,1,1,1 0 0 0 1.2 0 0 0 1,0 0 500,-1\n"),
    );
    expect_eval_error(
        t.path(),
        &[],
        &[
            "predictions/p.csv",
            "line 2, column R",
            "not a rotation",
            "--fix-rotations",
        ],
    );
    // with --fix-rotations: a warning, and the run goes on
    let out = ra6d_in(Some(t.path()), &["eval", "--fix-rotations"]);
    out.expect_code(0);
    assert!(
        out.stderr.contains("warning") && out.stderr.contains("nearest rotation"),
        "{}",
        out.stderr
    );
}

#[test]
fn unknown_object_name() {
    let t = eval_fixture();
    expect_eval_error(
        t.path(),
        &["--objects", "cube,dog"],
        &[
            "models_info.json",
            "--objects",
            "unknown object \"dog\"",
            "cube (1)",
        ],
    );
}

#[test]
fn scene_gt_not_json() {
    let t = eval_fixture();
    std::fs::write(t.path().join("test/000001/scene_gt.json"), "[1, 2").unwrap();
    expect_eval_error(t.path(), &[], &["test/000001/scene_gt.json"]);
}

#[test]
fn ply_with_wrong_vertex_count() {
    let t = eval_fixture();
    let p = t.path().join("models/obj_000001.ply");
    let bytes = std::fs::read(&p).unwrap();
    let text = String::from_utf8_lossy(&bytes).into_owned();
    let fixed = text.replacen("element vertex 8", "element vertex 9", 1);
    let header_len = text.find("end_header\n").unwrap() + "end_header\n".len();
    let mut out = fixed.as_bytes()[..header_len].to_vec();
    out.extend_from_slice(&bytes[header_len..]);
    std::fs::write(&p, out).unwrap();
    expect_eval_error(t.path(), &[], &["obj_000001.ply", "element"]);
    let i = ra6d(&["inspect", s(&p)]);
    i.expect_code(2);
    assert!(i.stderr.contains("obj_000001.ply"), "{}", i.stderr);
}

#[test]
fn no_predictions_found() {
    let t = eval_fixture();
    std::fs::remove_file(t.path().join("predictions/p.csv")).unwrap();
    expect_eval_error(t.path(), &[], &["predictions", "--predictions"]);
}

#[test]
fn truncated_png() {
    let t = tempfile::tempdir().unwrap();
    let p = t.path().join("000000.png");
    ra6d::io::png::write_rgb(
        &p,
        &ra6d::image::RgbImage::filled(ra6d::image::ImageSize::new(40, 30), 7),
    )
    .unwrap();
    let b = std::fs::read(&p).unwrap();
    std::fs::write(&p, &b[..b.len() / 2]).unwrap();
    let out = ra6d(&["inspect", "--as", "rgb", s(&p)]);
    out.expect_code(2);
    assert!(
        out.stderr.contains("000000.png") && out.stdout.is_empty(),
        "{}",
        out.stderr
    );
}

#[test]
fn eight_bit_depth_png() {
    let t = tempfile::tempdir().unwrap();
    let p = t.path().join("depth.png");
    ra6d::io::png::write_gray(
        &p,
        &ra6d::image::GrayImage::filled(ra6d::image::ImageSize::new(4, 4), 1),
    )
    .unwrap();
    let out = ra6d(&["inspect", "--as", "depth", s(&p)]);
    out.expect_code(2);
    assert!(
        out.stderr.contains("depth.png") && out.stderr.contains("16-bit"),
        "{}",
        out.stderr
    );
}

#[test]
fn exr_with_two_channels() {
    use exr::prelude::*;
    let t = tempfile::tempdir().unwrap();
    let p = t.path().join("attention.exr");
    let a = AnyChannel::new("A", FlatSamples::F32(vec![0.0; 4]));
    let b = AnyChannel::new("Y", FlatSamples::F32(vec![1.0; 4]));
    let layer = Layer::new(
        (2, 2),
        LayerAttributes::default(),
        Encoding::default(),
        AnyChannels::sort(SmallVec::from_vec(vec![a, b])),
    );
    Image::from_layer(layer).write().to_file(&p).unwrap();
    let out = ra6d(&["inspect", s(&p)]);
    out.expect_code(2);
    assert!(
        out.stderr.contains("attention.exr") && out.stderr.contains("channels"),
        "{}",
        out.stderr
    );
}

#[test]
fn inspect_describes_good_files() {
    let t = crate::util::sample_copy();
    let d = t.path().join("test/000001/clean/depth/000000.png");
    let m = t.path().join("models/obj_000001.ply");
    let out = ra6d(&["inspect", "--format", "json", s(&d), s(&m)]);
    out.expect_code(0);
    let lines: Vec<serde_json::Value> = out
        .stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines[0]["kind"], "depth");
    assert_eq!(lines[0]["size"], "160x120");
    assert_eq!(lines[1]["kind"], "ply");
}

#[test]
fn usage_errors_exit_2() {
    let out = ra6d(&["eval", "--threshold", "abc"]);
    out.expect_code(2);
    let out = ra6d(&["frobnicate"]);
    out.expect_code(2);
    ra6d(&["--help"]).expect_code(0);
}

#[test]
fn gt_rotation_not_orthonormal_is_refused_like_an_estimate() {
    let t = eval_fixture();
    let p = t.path().join("test/000001/scene_gt.json");
    let text = std::fs::read_to_string(&p).unwrap();
    // image 1's identity rotation, one entry stretched
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["1"][0]["cam_R_m2c"][4] = serde_json::json!(1.2);
    std::fs::write(&p, serde_json::to_string(&v).unwrap()).unwrap();
    expect_eval_error(
        t.path(),
        &[],
        &[
            "test/000001/scene_gt.json",
            "image 1, instance 0",
            "not a rotation",
            "--fix-rotations",
        ],
    );
    // --fix-rotations applies to the ground truth too: a warning, and the run goes on
    let out = ra6d_in(Some(t.path()), &["eval", "--fix-rotations"]);
    out.expect_code(0);
    assert!(
        out.stderr.contains("scene_gt.json: image 1, instance 0")
            && out.stderr.contains("nearest rotation"),
        "{}",
        out.stderr
    );
}

#[test]
fn predictions_nan_score_is_refused_like_a_nan_translation() {
    let t = eval_fixture();
    write_predictions(
        t.path(),
        &format!("{HEADER}1,0,1,nan,1 0 0 0 1 0 0 0 1,0 0 500,-1\n"),
    );
    expect_eval_error(
        t.path(),
        &[],
        &["predictions/p.csv", "line 2, column score", "finite"],
    );
    write_predictions(
        t.path(),
        &format!("{HEADER}1,0,1,1,1 0 0 0 1 0 0 0 1,0 nan 500,-1\n"),
    );
    expect_eval_error(
        t.path(),
        &[],
        &["predictions/p.csv", "line 2, column t", "finite"],
    );
}

#[test]
fn inspect_as_mask_refuses_an_rgb_image() {
    let t = tempfile::tempdir().unwrap();
    let p = t.path().join("rgb.png");
    let img =
        ra6d::image::RgbImage::from_vec(ra6d::image::ImageSize::new(4, 3), vec![7u8; 36]).unwrap();
    ra6d::io::png::write_rgb(&p, &img).unwrap();
    let out = ra6d(&["inspect", "--as", "mask", s(&p)]);
    out.expect_code(2);
    assert_eq!(out.stderr.lines().count(), 1, "{}", out.stderr);
    assert!(
        out.stderr.contains("rgb.png") && out.stderr.contains("single-channel"),
        "{}",
        out.stderr
    );
    // a grey mask is fine
    let m = t.path().join("m.png");
    let g = ra6d::image::GrayImage::from_vec(ra6d::image::ImageSize::new(4, 3), vec![255u8; 12])
        .unwrap();
    ra6d::io::png::write_gray(&m, &g).unwrap();
    ra6d(&["inspect", "--as", "mask", s(&m)]).expect_code(0);
}

#[test]
fn negative_and_out_of_range_values_get_one_kind_of_message() {
    let cases: [(&[&str], &str, &str); 10] = [
        (
            &["synth", "--out", "x", "--frames", "-1"],
            "--frames",
            "≥ 1",
        ),
        (
            &["sheet", "--frames", "-1", "--out", "x.png"],
            "--frames",
            "≥ 1",
        ),
        (&["eval", "--threshold", "-0.1"], "--threshold", "> 0"),
        (&["eval", "--min-visib", "1.5"], "--min-visib", "[0, 1]"),
        (&["agp", "--points", "0"], "--points", "≥ 1"),
        (&["correlate", "--bins", "1"], "--bins", "≥ 2"),
        (&["correlate", "--bootstrap", "-5"], "--bootstrap", "≥ 0"),
        (
            &["train", "--role", "teacher", "--out", "x", "--epochs", "0"],
            "--epochs",
            "≥ 1",
        ),
        (
            &["train", "--role", "teacher", "--out", "x", "--lr", "-1"],
            "--lr",
            "> 0",
        ),
        (
            &["render", "--predictions", "p.csv", "--im-ids", "-3"],
            "--im-ids",
            "≥ 0",
        ),
    ];
    let t = tempfile::tempdir().unwrap();
    for (args, flag, range) in cases {
        let out = ra6d_in(Some(t.path()), args);
        out.expect_code(2);
        let first = out.stderr.lines().next().unwrap_or("");
        assert!(
            first.contains("invalid value")
                && first.contains(flag)
                && first.contains("expected")
                && first.contains(range),
            "{args:?}: {}",
            out.stderr
        );
    }
    assert!(
        std::fs::read_dir(t.path()).unwrap().next().is_none(),
        "nothing written"
    );
}

#[test]
fn the_same_format_names_and_dataset_flag_everywhere() {
    let sample = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_data");
    // the human-readable format is `table` everywhere (`text` still accepted)
    for f in ["table", "text"] {
        ra6d(&["validate", "--dataset", s(&sample), "--format", f]).expect_code(0);
        let mask = sample.join("test/000006/mask_visib/000000_000000.png");
        ra6d(&["inspect", "--format", f, s(&mask)]).expect_code(0);
    }
    // `validate DIR` stays a shorthand of `validate --dataset DIR`
    ra6d(&["validate", s(&sample)]).expect_code(0);
    // every command that reads a dataset takes --dataset (default: the working directory)
    for cmd in [
        "validate",
        "eval",
        "render",
        "sheet",
        "dehaze",
        "agp",
        "correlate",
        "quality",
        "train",
        "train-dehaze",
        "infer",
        "refine",
        "fog",
        "composite",
    ] {
        let help = ra6d(&[cmd, "--help"]);
        help.expect_code(0);
        assert!(help.stdout.contains("--dataset"), "{cmd} has no --dataset");
    }
}

#[test]
fn an_unknown_symmetric_object_blames_symmetric() {
    let t = eval_fixture();
    expect_eval_error(
        t.path(),
        &["--symmetric", "duck"],
        &["--symmetric", "unknown object \"duck\""],
    );
}

#[test]
fn predictions_row_with_a_missing_column_names_the_layout() {
    let t = eval_fixture();
    write_predictions(
        t.path(),
        &format!("{HEADER}1,0,1,1,1 0 0 0 1 0 0 0 1,0 0 500\n"),
    );
    expect_eval_error(
        t.path(),
        &[],
        &[
            "predictions/p.csv",
            "line 2",
            "6 columns, expected 7",
            "scene_id,im_id,obj_id,score,R,t,time",
        ],
    );
}

#[test]
fn validate_verbose_says_what_it_checked_and_inspect_rounds_for_people() {
    let sample = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_data");
    let v = ra6d(&["-v", "validate", s(&sample)]);
    v.expect_code(0);
    assert!(
        v.stderr.contains("checked 8 scenes, 8 frames and 77 files"),
        "{}",
        v.stderr
    );
    let depth = sample.join("test/000006/clean/depth/000000.png");
    let text = ra6d(&["inspect", s(&depth)]);
    text.expect_code(0);
    // 4 decimals at most in the text; the JSON keeps every digit
    for tok in text
        .stdout
        .split(|c: char| !(c.is_ascii_digit() || c == '.'))
    {
        if let Some((_, frac)) = tok.split_once('.') {
            assert!(frac.len() <= 4, "{tok} in {}", text.stdout);
        }
    }
    let json = ra6d(&["inspect", "--format", "json", s(&depth)]);
    let v: serde_json::Value = serde_json::from_str(json.stdout.trim()).unwrap();
    let mean = v["depth_mm"]["mean"].as_f64().unwrap();
    assert!(
        (mean * 1e4).fract().abs() > 0.0,
        "full precision in JSON: {mean}"
    );
}
