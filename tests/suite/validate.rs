//! `ra6d validate` finds each listed problem in a fixture built to have it.

use crate::util::{ra6d, s, sample_copy};
use ra6d::image::{GrayImage, Image, ImageSize};
use std::path::Path;

/// Validates `dir`, expecting exit 1 and a problem line naming `file` and `what`.
fn expect_problem(dir: &Path, file: &str, what: &str) {
    let out = ra6d(&["validate", s(dir)]);
    out.expect_code(1);
    assert!(
        out.stdout
            .lines()
            .any(|l| l.contains(file) && l.contains(what)),
        "no line with {file:?} and {what:?} in:\n{}",
        out.stdout
    );
}

fn edit(path: &Path, from: &str, to: &str) {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.contains(from), "{from:?} not in {}", path.display());
    std::fs::write(path, text.replacen(from, to, 1)).unwrap();
}

#[test]
fn clean_fixture_has_no_problems() {
    let t = sample_copy();
    let out = ra6d(&["validate", s(t.path())]);
    out.expect_code(0);
    assert_eq!(out.stdout, "");
    assert!(out.stderr.contains("no problems"));
    let j = ra6d(&["validate", s(t.path()), "--format", "json"]);
    let v: serde_json::Value = serde_json::from_str(&j.stdout).unwrap();
    assert_eq!(v["problems"].as_array().unwrap().len(), 0);
}

#[test]
fn missing_frame() {
    let t = sample_copy();
    std::fs::remove_file(t.path().join("test/000001/aerosol/depth/000001.png")).unwrap();
    expect_problem(
        t.path(),
        "aerosol/depth/000001.png",
        "missing aerosol depth frame",
    );
}

#[test]
fn size_mismatch() {
    let t = sample_copy();
    let p = t.path().join("test/000001/mask_visib/000002_000000.png");
    ra6d::io::png::write_gray(&p, &GrayImage::new(ImageSize::new(80, 60))).unwrap();
    expect_problem(t.path(), "000002_000000.png", "size 80x60 differs");
}

#[test]
fn depth_not_16_bit() {
    let t = sample_copy();
    let p = t.path().join("test/000002/clean/depth/000000.png");
    ra6d::io::png::write_gray(&p, &GrayImage::filled(ImageSize::new(160, 120), 9)).unwrap();
    expect_problem(
        t.path(),
        "clean/depth/000000.png",
        "is 8-bit gray, expected 16-bit gray",
    );
}

#[test]
fn truncated_png() {
    let t = sample_copy();
    let p = t.path().join("test/000002/aerosol/rgb/000001.png");
    let b = std::fs::read(&p).unwrap();
    std::fs::write(&p, &b[..b.len() / 3]).unwrap();
    expect_problem(t.path(), "aerosol/rgb/000001.png", "");
}

#[test]
fn implausible_cam_k() {
    let t = sample_copy();
    edit(
        &t.path().join("test/000001/scene_camera.json"),
        "153.75,0.0,79.5",
        "-153.75,0.0,79.5",
    );
    expect_problem(
        t.path(),
        "scene_camera.json",
        "cam_K: focal lengths must be positive",
    );
    let t = sample_copy();
    edit(
        &t.path().join("test/000001/scene_camera.json"),
        "0.0,0.0,1.0]",
        "0.0,0.5,1.0]",
    );
    expect_problem(t.path(), "scene_camera.json", "not a pinhole matrix");
    let t = sample_copy();
    edit(
        &t.path().join("test/000001/scene_camera.json"),
        "153.75,0.0,79.5",
        "153.75,0.0,900.5",
    );
    expect_problem(t.path(), "scene_camera.json", "outside the 160x120 image");
}

#[test]
fn rotation_not_orthonormal() {
    let t = sample_copy();
    let p = t.path().join("test/000002/scene_gt.json");
    let text = std::fs::read_to_string(&p).unwrap();
    let start = text.find("\"cam_R_m2c\":[").unwrap() + "\"cam_R_m2c\":[".len();
    let end = start + text[start..].find(',').unwrap();
    let bad = format!("{}{}{}", &text[..start], "0.5", &text[end..]);
    std::fs::write(&p, bad).unwrap();
    expect_problem(
        t.path(),
        "scene_gt.json",
        "\"0\"[0].cam_R_m2c: not a rotation",
    );
}

#[test]
fn unknown_obj_id() {
    let t = sample_copy();
    edit(
        &t.path().join("test/000001/scene_gt.json"),
        "\"obj_id\":1",
        "\"obj_id\":42",
    );
    expect_problem(t.path(), "scene_gt.json", "obj_id: unknown object 42");
}

#[test]
fn mesh_fails_to_load() {
    let t = sample_copy();
    let p = t.path().join("models/obj_000002.ply");
    let text = std::fs::read(&p).unwrap();
    let s2 = String::from_utf8_lossy(&text);
    let i = s2.find("element vertex ").unwrap() + "element vertex ".len();
    let j = i + s2[i..].find('\n').unwrap();
    let n: usize = s2[i..j].parse().unwrap();
    let mut bytes = text[..i].to_vec();
    bytes.extend_from_slice(format!("{}", n + 50).as_bytes());
    bytes.extend_from_slice(&text[j..]);
    std::fs::write(&p, bytes).unwrap();
    expect_problem(t.path(), "obj_000002.ply", "element");
}

#[test]
fn diameter_disagrees_with_mesh() {
    let t = sample_copy();
    let p = t.path().join("models/models_info.json");
    let text = std::fs::read_to_string(&p).unwrap();
    let start = text.find("\"diameter\":").unwrap() + "\"diameter\":".len();
    let end = start + text[start..].find(',').unwrap();
    let d: f64 = text[start..end].parse().unwrap();
    std::fs::write(
        &p,
        format!("{}{}{}", &text[..start], d * 1.02, &text[end..]),
    )
    .unwrap();
    expect_problem(t.path(), "models_info.json", "diameter");
    // within 1 %: fine
    std::fs::write(
        &p,
        format!("{}{}{}", &text[..start], d * 1.005, &text[end..]),
    )
    .unwrap();
    ra6d(&["validate", s(t.path())]).expect_code(0);
}

#[test]
fn scene_gt_not_json_is_a_problem() {
    let t = sample_copy();
    std::fs::write(t.path().join("test/000001/scene_gt.json"), "{oops").unwrap();
    expect_problem(t.path(), "scene_gt.json", "line 1");
}

#[test]
fn plain_bop_layout_loads_as_clean() {
    let t = sample_copy();
    let scene = t.path().join("test/000001");
    std::fs::rename(scene.join("clean/rgb"), scene.join("rgb")).unwrap();
    std::fs::rename(scene.join("clean/depth"), scene.join("depth")).unwrap();
    std::fs::remove_dir_all(scene.join("clean")).unwrap();
    std::fs::remove_dir_all(scene.join("aerosol")).unwrap();
    ra6d(&["validate", s(t.path())]).expect_code(0);
    let sc = ra6d::dataset::Scene::open(&scene).unwrap();
    assert_eq!(sc.layout, ra6d::dataset::SceneLayout::Plain);
    assert_eq!(sc.conditions(), vec![ra6d::dataset::Condition::Clean]);
    let d =
        ra6d::io::png::read_depth(&sc.depth_path(ra6d::dataset::Condition::Clean, 0), 1.0).unwrap();
    assert_eq!(d.size(), ImageSize::new(160, 120));
    let _ = Image::<u16, 1>::new(ImageSize::new(1, 1));
}

#[test]
fn missing_dataset_exits_2() {
    let out = ra6d(&["validate", "/nonexistent/ra6d-dataset"]);
    out.expect_code(2);
    assert!(
        out.stderr.contains("/nonexistent/ra6d-dataset"),
        "{}",
        out.stderr
    );
}

#[test]
fn a_zero_depth_scale_is_reported_once() {
    let t = sample_copy();
    let p = t.path().join("test/000001/scene_camera.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    for (_, cam) in v.as_object_mut().unwrap() {
        cam["depth_scale"] = serde_json::json!(0);
    }
    std::fs::write(&p, v.to_string()).unwrap();
    let out = ra6d(&["validate", s(t.path())]);
    out.expect_code(1);
    let lines: Vec<&str> = out.stdout.lines().collect();
    assert_eq!(lines.len(), 1, "one problem: {}", out.stdout);
    assert!(
        lines[0].contains("depth_scale") && lines[0].contains("positive"),
        "{}",
        out.stdout
    );
}
