//! `ra6d render`: pose overlays over frames, with the attention map or depth beside them.

use crate::util::{ra6d, s, sample_copy};
use nalgebra::{Matrix3, Point3, Vector3};
use ra6d::camera::Intrinsics;
use ra6d::dataset::bop;
use ra6d::geometry::mesh::Aabb;
use ra6d::geometry::Pose;
use ra6d::image::{FloatMap, ImageSize, RgbImage};
use ra6d::io::{mesh as mesh_io, png};
use ra6d::report::render::{self as draw, ESTIMATE_COLOR, GT_COLOR};
use std::path::{Path, PathBuf};

fn sample_data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_data")
}

/// Pixels of colour `c` in the columns `u0..u1`, rows `v0..v1` of `img` (clamped).
fn count_in(img: &RgbImage, c: [u8; 3], (u0, v0, u1, v1): (i64, i64, i64, i64)) -> usize {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let mut n = 0;
    for v in v0.max(0)..v1.min(h) {
        for u in u0.max(0)..u1.min(w) {
            if img.pixel(u as usize, v as usize) == c {
                n += 1;
            }
        }
    }
    n
}

/// `ra6d [extra] render` of sample_data's predictions `file` into `out`; exit 0.
fn render_sample_data(file: &str, out: &Path, extra: &[&str]) -> crate::util::Out {
    let ds_dir = sample_data();
    let pred = ds_dir.join("predictions").join(file);
    let mut args: Vec<&str> = extra.iter().copied().filter(|a| *a == "-v").collect();
    args.push("render");
    args.extend(extra.iter().copied().filter(|a| *a != "-v"));
    args.extend([
        "--dataset",
        s(&ds_dir),
        "--predictions",
        s(&pred),
        "--out",
        s(out),
    ]);
    let r = ra6d(&args);
    r.expect_code(0);
    r
}

#[test]
fn sample_data_one_png_per_scene_with_gt_and_estimates() {
    let ds_dir = sample_data();
    let out = tempfile::tempdir().unwrap();
    let r = render_sample_data("gt-noise-small.csv", out.path(), &["--plain"]);
    let ds = ra6d::dataset::Dataset::open(&ds_dir).unwrap();
    let scenes = ds.scenes("test").unwrap();
    assert_eq!(scenes.len(), 4);
    let printed: Vec<&str> = r.stdout.lines().collect();
    assert_eq!(printed.len(), scenes.len(), "stdout: {}", r.stdout);
    assert!(r.stderr.contains("wrote 4 image(s)"), "{}", r.stderr);
    for scene in &scenes {
        let cams = bop::read_scene_camera(&scene.camera_path()).unwrap();
        let (&im, cam) = cams.iter().next().unwrap();
        let path = out.path().join(format!("{:06}_{im:06}.png", scene.id));
        assert!(
            printed.contains(&s(&path)),
            "{} not printed",
            path.display()
        );
        let img = png::read_rgb(&path).unwrap();
        let frame = png::read_rgb(&scene.rgb_path(ra6d::dataset::Condition::Aerosol, im)).unwrap();
        assert_eq!(img.width(), 2 * frame.width(), "RGB + depth panel");
        assert_eq!(img.height(), frame.height());

        // GT-colour pixels in the projected GT box, estimate-colour pixels in the RGB half.
        let k = cam.intrinsics().unwrap();
        let gt = bop::read_scene_gt(&scene.gt_path()).unwrap();
        for g in &gt[&im] {
            let bb = mesh_io::load_mesh(&ds.mesh_path(g.obj_id))
                .unwrap()
                .aabb()
                .unwrap();
            let pose = g.pose();
            let pts: Vec<(f64, f64)> = draw::box_corners(&bb)
                .iter()
                .map(|p| draw::project_point(&k, &pose, p).unwrap())
                .collect();
            let umin = pts.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
            let umax = pts.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
            let vmin = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
            let vmax = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
            let region = (
                umin as i64 - 3,
                vmin as i64 - 3,
                (umax as i64 + 4).min(frame.width() as i64),
                vmax as i64 + 4,
            );
            let n_gt = count_in(&img, GT_COLOR, region);
            assert!(
                n_gt > 100,
                "scene {}: {n_gt} GT pixels in the box",
                scene.id
            );
            let n_est = count_in(&img, ESTIMATE_COLOR, region);
            assert!(n_est > 100, "scene {}: {n_est} estimate pixels", scene.id);
        }
        // nothing drawn on the depth panel
        let right = (
            frame.width() as i64,
            0,
            img.width() as i64,
            img.height() as i64,
        );
        assert_eq!(count_in(&img, GT_COLOR, right), 0);
        assert_eq!(count_in(&img, ESTIMATE_COLOR, right), 0);
    }
}

/// The default picture explains itself: a legend with the two pose colours, a colour
/// bar beside the side panel, and per instance its name and the error `eval` gives it
/// (the same numbers, on all model vertices), or "no estimate".
#[test]
fn labels_carry_the_errors_eval_scores() {
    let ds_dir = sample_data();
    let out = tempfile::tempdir().unwrap();
    let pred = ds_dir.join("predictions/gt-noise-large.csv");
    let r = render_sample_data("gt-noise-large.csv", out.path(), &["-v"]);
    let errors = out.path().join("errors.csv");
    ra6d(&[
        "eval",
        "--dataset",
        s(&ds_dir),
        "--predictions",
        s(&pred),
        "--errors",
        s(&errors),
    ])
    .expect_code(0);
    let ds = ra6d::dataset::Dataset::open(&ds_dir).unwrap();
    let csv = std::fs::read_to_string(&errors).unwrap();
    let mut rows = std::collections::BTreeMap::new();
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let key = (
            f[0].to_string(),
            f[1].to_string(),
            f[2].parse::<u32>().unwrap(),
        );
        rows.insert(key, (f[6].parse::<f64>().ok(), f[8] == "true"));
    }
    // "scene 16 image 0: cat: ADD 29.5 mm = 0.19 d, wrong"
    let mut scored = 0;
    let mut missing = 0;
    for line in r
        .stderr
        .lines()
        .filter(|l| l.contains(" mm = ") || l.ends_with(": no estimate"))
    {
        let rest = line.trim_start_matches("scene ");
        let (scene, rest) = rest.split_once(" image ").unwrap();
        let (im, rest) = rest.split_once(": ").unwrap();
        let (name, verdict) = rest.split_once(": ").unwrap();
        let obj = ds.resolve_objects(name).unwrap()[0];
        let (error, correct) = rows[&(scene.to_string(), im.to_string(), obj)];
        if verdict == "no estimate" {
            assert_eq!(error, None, "{line}");
            missing += 1;
            continue;
        }
        let mm: f64 = verdict.split(' ').nth(1).unwrap().parse().unwrap();
        let error = error.unwrap();
        assert!(
            (mm - error).abs() <= 0.05 + 1e-9,
            "{line}: eval says {error}"
        );
        assert_eq!(verdict.ends_with(", correct"), correct, "{line}");
        assert!(verdict.starts_with("ADD"), "{line}");
        scored += 1;
    }
    assert_eq!(
        scored + missing,
        rows.len(),
        "every GT instance labelled: {}",
        r.stderr
    );
    assert!(
        scored > 0 && missing > 0,
        "{scored} scored, {missing} without an estimate"
    );

    let scene = &ds.scenes("test").unwrap()[0];
    let img = png::read_rgb(&out.path().join(format!("{:06}_000000.png", scene.id))).unwrap();
    let frame = png::read_rgb(&scene.rgb_path(ra6d::dataset::Condition::Aerosol, 0)).unwrap();
    assert_eq!(img.height(), frame.height());
    assert!(
        img.width() > 2 * frame.width(),
        "a colour bar beside the panel"
    );
    // the legend's swatches in the top-left corner
    assert!(count_in(&img, GT_COLOR, (0, 0, 40, 60)) > 20);
    assert!(count_in(&img, ESTIMATE_COLOR, (0, 0, 40, 60)) > 20);
    // the colour bar: the ramp's ends in one column right of the panel
    let bar: Vec<[u8; 3]> = (0..img.height())
        .map(|v| {
            let p = img.pixel(2 * frame.width() + 12, v);
            [p[0], p[1], p[2]]
        })
        .collect();
    assert!(
        bar.contains(&ra6d::report::sheet::ramp(0.0)),
        "far end of the bar"
    );
    assert!(
        bar.contains(&ra6d::report::sheet::ramp(1.0)),
        "near end of the bar"
    );
}

/// A cube of side 2 at z = 10 in front of fx = fy = 100, cx = cy = 50: the front face
/// (z = 9) projects to 50 ± 100/9 = [38.9, 61.1], the back face (z = 11) to
/// 50 ± 100/11 = [40.9, 59.1]; the nearest pixels are 39/61 and 41/59.
#[test]
fn projected_box_colours_the_hand_computed_pixels() {
    let k = Intrinsics::new(100.0, 100.0, 50.0, 50.0);
    let pose = Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 10.0));
    let bb = Aabb {
        min: Point3::new(-1.0, -1.0, -1.0),
        max: Point3::new(1.0, 1.0, 1.0),
    };
    let c = [1, 2, 3];
    let mut img = RgbImage::new(ImageSize::new(100, 100));
    draw::draw_box(&mut img, &k, &pose, &bb, c, 1);
    for (u, v) in [
        (39, 39),
        (61, 39),
        (39, 61),
        (61, 61),
        (41, 41),
        (59, 41),
        (41, 59),
        (59, 59),
    ] {
        assert_eq!(img.pixel(u, v), &c, "corner ({u}, {v})");
    }
    // on the edges of both squares, and the diagonal edges between their corners
    for (u, v) in [
        (50, 39),
        (50, 61),
        (39, 50),
        (61, 50),
        (50, 41),
        (41, 50),
        (40, 40),
    ] {
        assert_eq!(img.pixel(u, v), &c, "edge pixel ({u}, {v})");
    }
    // between and inside the squares, nothing
    for (u, v) in [
        (50, 50),
        (50, 40),
        (40, 50),
        (45, 45),
        (60, 50),
        (38, 38),
        (62, 62),
    ] {
        assert_eq!(img.pixel(u, v), &[0, 0, 0], "pixel ({u}, {v})");
    }
    // the coloured pixels span exactly the front square
    let coloured: Vec<(usize, usize)> = (0..100)
        .flat_map(|v| (0..100).map(move |u| (u, v)))
        .filter(|&(u, v)| img.pixel(u, v) == c)
        .collect();
    assert_eq!(coloured.iter().map(|p| p.0).min(), Some(39));
    assert_eq!(coloured.iter().map(|p| p.0).max(), Some(61));
    assert_eq!(coloured.iter().map(|p| p.1).min(), Some(39));
    assert_eq!(coloured.iter().map(|p| p.1).max(), Some(61));
    // 4 sides of 23 px (front) and 19 px (back), corners shared, and 4 diagonals with
    // one pixel strictly between the squares' corners
    assert_eq!(coloured.len(), 4 * 22 + 4 * 18 + 4);

    // 2 px lines add the pixels right of and below each one.
    let mut thick = RgbImage::new(ImageSize::new(100, 100));
    draw::draw_box(&mut thick, &k, &pose, &bb, c, 2);
    assert_eq!(thick.pixel(62, 62), &c);
    assert_eq!(thick.pixel(38, 38), &[0, 0, 0]);

    // Axes: half the smallest side (1) from the origin (50, 50): x to (60, 50), y to
    // (50, 60); z points away from the camera and lands on the origin pixel.
    assert_eq!(draw::axis_length(&bb), 1.0);
    let mut axes = RgbImage::new(ImageSize::new(100, 100));
    draw::draw_axes(&mut axes, &k, &pose, 1.0, 1);
    for u in 51..=60 {
        assert_eq!(axes.pixel(u, 50), &draw::AXIS_COLORS[0]);
    }
    for v in 51..=60 {
        assert_eq!(axes.pixel(50, v), &draw::AXIS_COLORS[1]);
    }
    assert_eq!(axes.pixel(50, 50), &draw::AXIS_COLORS[2]);
    assert_eq!(axes.pixel(61, 50), &[0, 0, 0]);
}

#[test]
fn attention_panel_and_frames_without_estimates() {
    let t = sample_copy();
    let ds = ra6d::dataset::Dataset::open(t.path()).unwrap();
    let scene = &ds.scenes("test").unwrap()[1];
    // an attention map of ones for scene 2, image 0 (the tiny dataset has none)
    ra6d::io::exr::write_float_map(
        &scene.attention_path(0),
        &FloatMap::filled(ImageSize::new(160, 120), 1.0),
    )
    .unwrap();
    let out = t.path().join("vis");
    // gt-noise-large has no estimate for scene 2, image 0
    let r = ra6d(&[
        "-v",
        "render",
        "--plain",
        "--dataset",
        s(t.path()),
        "--predictions",
        s(&t.path().join("predictions/gt-noise-large.csv")),
        "--im-ids",
        "0",
        "--out",
        s(&out),
    ]);
    r.expect_code(0);
    assert_eq!(r.stdout.lines().count(), 2);
    assert!(
        r.stderr.contains("scene 2 image 0: no estimate; GT only"),
        "{}",
        r.stderr
    );
    let with_att = png::read_rgb(&out.join("000002_000000.png")).unwrap();
    assert_eq!(with_att.size(), ImageSize::new(320, 120));
    let right = (160, 0, 320, 120);
    assert_eq!(
        count_in(&with_att, ra6d::report::sheet::ramp(1.0), right),
        160 * 120,
        "heat map of ones"
    );
    assert!(count_in(&with_att, GT_COLOR, (0, 0, 160, 120)) > 0);
    assert_eq!(count_in(&with_att, ESTIMATE_COLOR, (0, 0, 160, 120)), 0);
    let with_est = png::read_rgb(&out.join("000001_000000.png")).unwrap();
    assert!(count_in(&with_est, ESTIMATE_COLOR, (0, 0, 160, 120)) > 0);

    // --scale 2 halves the picture; --frames all draws every frame
    let r = ra6d(&[
        "-q",
        "render",
        "--plain",
        "--dataset",
        s(t.path()),
        "--predictions",
        s(&t.path().join("predictions/gt-noise-small.csv")),
        "--im-ids",
        "all",
        "--scale",
        "2",
        "--out",
        s(&out),
    ]);
    r.expect_code(0);
    assert_eq!(r.stdout.lines().count(), 6);
    assert_eq!(r.stderr, "");
    let small = png::read_rgb(&out.join("000001_000002.png")).unwrap();
    assert_eq!(small.size(), ImageSize::new(160, 60));
}

/// Runs render with `extra` and checks exit 2, one message with every needle, and no output.
fn expect_render_error(dataset: &Path, extra: &[&str], needles: &[&str]) {
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().join("vis");
    let mut args = vec!["render", "--dataset", s(dataset), "--out", s(&dir)];
    args.extend_from_slice(extra);
    let r = ra6d(&args);
    r.expect_code(2);
    assert_eq!(r.stdout, "", "no data on stdout after an error");
    assert_eq!(r.stderr.lines().count(), 1, "one message: {}", r.stderr);
    for n in needles {
        assert!(r.stderr.contains(n), "{n:?} not in {}", r.stderr);
    }
    assert!(!r.stderr.contains("panicked"));
    assert!(!dir.exists(), "output written after an error");
}

#[test]
fn bad_input_exits_2_naming_the_file() {
    let ds = sample_data();
    let pred = ds.join("predictions/gt-noise-small.csv");
    expect_render_error(
        &ds,
        &["--predictions", "no-such-predictions.csv"],
        &["no-such-predictions.csv"],
    );
    expect_render_error(
        &ds,
        &["--predictions", s(&pred), "--im-ids", "999"],
        &["--im-ids", "image id 999", "test"],
    );
    // a malformed --frames is a usage error (clap's message)
    let r = ra6d(&[
        "render",
        "--dataset",
        s(&ds),
        "--predictions",
        s(&pred),
        "--im-ids",
        "a-b",
    ]);
    r.expect_code(2);
    assert!(r.stderr.contains("--im-ids") && r.stderr.contains("expected an image id"));
    let t = tempfile::tempdir().unwrap();
    let bad = t.path().join("bad.csv");
    std::fs::write(
        &bad,
        "scene_id,im_id,obj_id,score,R,t,time\n6,0,6,1,1 0 0 0 1 0 0 0,0 0 500,-1\n",
    )
    .unwrap();
    expect_render_error(
        &ds,
        &["--predictions", s(&bad)],
        &["bad.csv", "line 2, column R"],
    );
}

/// `ra6d sheet`: the same columns in every row, whatever is on disk. The tiny dataset
/// has no attention maps; one frame gets one, and its column appears with a grey
/// "missing" tile in the rows of the other frames, and a colour bar per map at the right.
#[test]
fn sheet_columns_stay_the_same_whatever_is_on_disk() {
    let t = sample_copy();
    let ds = ra6d::dataset::Dataset::open(t.path()).unwrap();
    let scenes = ds.scenes("test").unwrap();
    let out = t.path().join("sheet.png");
    let args = [
        "-q",
        "sheet",
        "--dataset",
        s(t.path()),
        "--scale",
        "1",
        "--out",
        s(&out),
    ];
    ra6d(&args).expect_code(0);
    let without = png::read_rgb(&out).unwrap();
    ra6d::io::exr::write_float_map(
        &scenes[1].attention_path(0),
        &FloatMap::filled(ImageSize::new(160, 120), 1.0),
    )
    .unwrap();
    ra6d(&args).expect_code(0);
    let with = png::read_rgb(&out).unwrap();
    // one more column of 160 px (+ a 4 px gap) and one more colour bar
    assert_eq!(with.height(), without.height());
    assert!(
        with.width() > without.width() + 164,
        "{} vs {}",
        with.width(),
        without.width()
    );
    // the heat map of ones in scene 2's row, grey "missing" tiles in the other rows
    let ones = ra6d::report::sheet::ramp(1.0);
    assert!(
        count_in(
            &with,
            ones,
            (0, 0, with.width() as i64, with.height() as i64)
        ) >= 160 * 120
    );
    let grey = |img: &RgbImage| {
        count_in(
            img,
            [200, 200, 200],
            (0, 0, img.width() as i64, img.height() as i64),
        )
    };
    // (anti-aliased text leaves a few grey pixels in both)
    assert!(grey(&with) > grey(&without) + 160 * 100);
}
