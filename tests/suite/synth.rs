//! `ra6d synth`: exact ground truth, determinism, resumption, and the physics trends.

use crate::util::{assert_same_tree, s};
use nalgebra::{Point3, Vector3};
use ra6d::camera::Intrinsics;
use ra6d::geometry::{Mesh, Pose};
use ra6d::image::ImageSize;
use ra6d::synth::aerosol::{self, AerosolParams};
use ra6d::synth::appearance::AppearanceRanges;
use ra6d::synth::scene::SplitKind;
use ra6d::synth::{builtin_asset, frame_seed, render_frame, Planes, RenderedFrame};
use std::process::Command;

/// Independent ground truth: cast a ray through every pixel (u, v) and intersect the
/// posed mesh in 3-D (Möller–Trumbore); camera z of the nearest hit, 0 for none.
fn raycast(mesh: &Mesh, pose: &Pose, k: &Intrinsics, size: ImageSize) -> Vec<f64> {
    let pts: Vec<Point3<f64>> = mesh.vertices.iter().map(|p| pose.transform(p)).collect();
    let tile = 16usize;
    let (tw, th) = (size.width.div_ceil(tile), size.height.div_ceil(tile));
    let mut bins: Vec<Vec<usize>> = vec![Vec::new(); tw * th];
    for (fi, f) in mesh.faces.iter().enumerate() {
        let q: Vec<(f64, f64)> = f
            .iter()
            .filter_map(|&i| k.project(&pts[i as usize]))
            .collect();
        if q.len() < 3 {
            continue;
        }
        let (u0, u1) = q.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
            (a.0.min(p.0), a.1.max(p.0))
        });
        let (v0, v1) = q.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
            (a.0.min(p.1), a.1.max(p.1))
        });
        if u1 < 0.0 || v1 < 0.0 || u0 > size.width as f64 || v0 > size.height as f64 {
            continue;
        }
        let (a, b) = (
            (u0.max(0.0) as usize) / tile,
            (u1.min(size.width as f64 - 1.0).max(0.0) as usize) / tile,
        );
        let (c, d) = (
            (v0.max(0.0) as usize) / tile,
            (v1.min(size.height as f64 - 1.0).max(0.0) as usize) / tile,
        );
        for ty in c..=d {
            for tx in a..=b {
                bins[ty * tw + tx].push(fi);
            }
        }
    }
    let mut out = vec![0.0; size.area()];
    for v in 0..size.height {
        for u in 0..size.width {
            let dir = Vector3::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0);
            let mut best = f64::INFINITY;
            for &fi in &bins[(v / tile) * tw + u / tile] {
                let f = mesh.faces[fi];
                let (p0, p1, p2) = (pts[f[0] as usize], pts[f[1] as usize], pts[f[2] as usize]);
                let (e1, e2) = (p1 - p0, p2 - p0);
                let h = dir.cross(&e2);
                let det = e1.dot(&h);
                if det.abs() < 1e-12 {
                    continue;
                }
                let sv = -p0.coords;
                let bu = sv.dot(&h) / det;
                let q = sv.cross(&e1);
                let bv = dir.dot(&q) / det;
                if bu < 0.0 || bv < 0.0 || bu + bv > 1.0 {
                    continue;
                }
                let t = e2.dot(&q) / det;
                if t > 0.0 && t < best {
                    best = t;
                }
            }
            if best.is_finite() {
                out[v * size.width + u] = best;
            }
        }
    }
    out
}

const SIZE: ImageSize = ImageSize {
    width: 320,
    height: 240,
};

/// A frame with the default (varied) appearance.
fn frame(name: &str, kind: SplitKind, im: u32, params: &AerosolParams) -> RenderedFrame {
    frame_with(name, kind, im, params, &AppearanceRanges::default())
}

/// A frame with one fixed look: the physics tests below measure the aerosol model, not
/// the camera (pooling pixels of frames with different gammas and exposures would mix
/// the aerosol's contrast loss with the tone curves').
fn fixed_frame(name: &str, kind: SplitKind, im: u32, params: &AerosolParams) -> RenderedFrame {
    let fixed = AppearanceRanges {
        enabled: false,
        ..AppearanceRanges::default()
    };
    frame_with(name, kind, im, params, &fixed)
}

fn frame_with(
    name: &str,
    kind: SplitKind,
    im: u32,
    params: &AerosolParams,
    looks: &AppearanceRanges,
) -> RenderedFrame {
    let target = builtin_asset(name).unwrap();
    let others: Vec<_> = ["cat", "glue", "ballvalve", "globevalve"]
        .iter()
        .filter(|n| **n != name)
        .map(|n| builtin_asset(n).unwrap())
        .collect();
    let refs: Vec<&_> = others.iter().collect();
    let split = if kind == SplitKind::Train {
        "train"
    } else {
        "test"
    };
    render_frame(
        &target,
        &refs,
        &Planes::new(),
        kind,
        SIZE,
        params,
        looks,
        frame_seed(0, split, target.obj_id, im),
    )
}

#[test]
fn ground_truth_is_exact() {
    let params = AerosolParams::default();
    for name in ["cat", "glue", "ballvalve", "globevalve"] {
        let r = frame(name, SplitKind::Train, 3, &params);
        let mesh = builtin_asset(name).unwrap().mesh;
        let z = raycast(&mesh, &r.frame.target_pose, &r.frame.k, SIZE);
        let (mut inter, mut uni) = (0usize, 0usize);
        let (mut n, mut sum, mut sum2, mut var_model, mut outliers) =
            (0usize, 0.0, 0.0, 0.0, 0usize);
        for (i, &zi) in z.iter().enumerate() {
            let m = r.mask_visib.data()[i] > 0;
            let g = zi > 0.0;
            inter += usize::from(m && g);
            uni += usize::from(m || g);
            if m && g {
                // the renderer's depth is the ray's
                assert!(
                    (f64::from(r.true_depth[i]) - zi).abs() < 0.05,
                    "{name}: {} vs {}",
                    r.true_depth[i],
                    zi
                );
                let d = r.clean_depth.data()[i];
                if d > 0 {
                    // back-projected clean depth on the posed mesh, within the noise model
                    let res = f64::from(d) - zi;
                    let sigma = aerosol::stereo_sigma_mm(zi, r.frame.k.fx, &params);
                    n += 1;
                    sum += res;
                    sum2 += res * res;
                    var_model += sigma * sigma + 1.0 / 12.0;
                    if res.abs() > 3.5 * sigma + 0.5 {
                        outliers += 1;
                    }
                }
            }
        }
        let iou = inter as f64 / uni as f64;
        assert!(iou >= 0.99, "{name}: mask IoU {iou}");
        assert!(n > 500, "{name}: only {n} object pixels with depth");
        let (mean, var) = (sum / n as f64, sum2 / n as f64);
        let ratio = (var / (var_model / n as f64)).sqrt();
        assert!(mean.abs() < 0.15, "{name}: mean depth residual {mean} mm");
        assert!(
            (0.85..1.15).contains(&ratio),
            "{name}: residual std / model std = {ratio}"
        );
        assert_eq!(
            outliers, 0,
            "{name}: residuals beyond 3.5σ (Irwin–Hall noise is bounded there)"
        );
    }
}

#[test]
fn every_target_object_in_view_is_annotated_once() {
    let params = AerosolParams::default();
    let mut annotated = 0;
    for name in ["cat", "ballvalve"] {
        for im in 0..6 {
            let r = frame(name, SplitKind::Test, im, &params);
            let target = builtin_asset(name).unwrap().obj_id;
            let mut ids: Vec<u32> = r.others.iter().map(|o| o.obj_id).collect();
            ids.push(target);
            let n = ids.len();
            ids.sort_unstable();
            ids.dedup();
            assert_eq!(ids.len(), n, "{name} frame {im}: an object twice");
            let mut owner = vec![0usize; SIZE.area()];
            for (k, m) in std::iter::once(&r.mask_visib)
                .chain(r.others.iter().map(|o| &o.mask_visib))
                .enumerate()
            {
                for (i, v) in m.data().iter().enumerate() {
                    if *v > 0 {
                        assert_eq!(owner[i], 0, "{name} frame {im}: masks overlap");
                        owner[i] = k + 1;
                    }
                }
            }
            for o in &r.others {
                annotated += 1;
                let asset = ["cat", "glue", "ballvalve", "globevalve"]
                    .iter()
                    .map(|n| builtin_asset(n).unwrap())
                    .find(|a| a.obj_id == o.obj_id)
                    .unwrap();
                // the full silhouette is the posed mesh's, by an independent ray cast
                let z = raycast(&asset.mesh, &o.pose, &r.frame.k, SIZE);
                let (mut inter, mut uni) = (0usize, 0usize);
                for (i, zi) in z.iter().enumerate() {
                    let (m, g) = (o.mask_full.data()[i] > 0, *zi > 0.0);
                    inter += usize::from(m && g);
                    uni += usize::from(m || g);
                    assert!(
                        o.mask_visib.data()[i] == 0 || m,
                        "visible pixel outside the silhouette"
                    );
                    // visible where nothing else is nearer
                    if o.mask_visib.data()[i] > 0 {
                        assert!((f64::from(r.true_depth[i]) - zi).abs() < 0.05);
                    }
                }
                assert!(inter as f64 >= 0.99 * uni as f64, "silhouette IoU");
            }
        }
    }
    assert!(
        annotated >= 3,
        "only {annotated} other target instances in 12 frames"
    );
}

#[test]
fn aerosol_trends_over_optical_depth_bins() {
    let params = AerosolParams::default();
    let (mut taus, mut rows) = (Vec::new(), Vec::new());
    for (name, im) in [
        ("cat", 0),
        ("glue", 1),
        ("ballvalve", 2),
        ("globevalve", 3),
        ("cat", 4),
        ("glue", 5),
    ] {
        let r = fixed_frame(name, SplitKind::Test, im, &params);
        let y = |img: &ra6d::image::RgbImage, i: usize| {
            let p = &img.data()[3 * i..3 * i + 3];
            0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2])
        };
        for i in 0..SIZE.area() {
            let dc = r.clean_depth.data()[i];
            if dc == 0 {
                continue;
            }
            taus.push(f64::from(r.tau[i]));
            rows.push((
                f64::from(r.tau[i]),
                dc,
                r.aerosol_depth.data()[i],
                y(&r.clean_rgb, i),
                y(&r.aerosol_rgb, i),
            ));
        }
    }
    taus.sort_by(f64::total_cmp);
    let bins = 5;
    let edges: Vec<f64> = (1..bins).map(|b| taus[b * taus.len() / bins]).collect();
    let bin_of = |t: f64| edges.iter().filter(|e| t >= **e).count();
    let mut drop = vec![(0usize, 0usize); bins];
    let mut err = vec![(0.0, 0usize); bins];
    let mut lum: Vec<Vec<(f64, f64)>> = vec![Vec::new(); bins];
    for &(t, dc, da, yc, ya) in &rows {
        let b = bin_of(t);
        drop[b].1 += 1;
        if da == 0 {
            drop[b].0 += 1;
        } else {
            err[b].0 += (f64::from(da) - f64::from(dc)).abs();
            err[b].1 += 1;
        }
        lum[b].push((yc, ya));
    }
    let dropout: Vec<f64> = drop.iter().map(|(d, n)| *d as f64 / *n as f64).collect();
    let error: Vec<f64> = err.iter().map(|(s, n)| s / *n as f64).collect();
    // contrast kept: the slope of aerosol against clean luminance (I = J·t + A·(1 − t)
    // has dI/dJ = t), which pooling pixels of several frames does not disturb
    let contrast: Vec<f64> = lum
        .iter()
        .map(|l| {
            let n = l.len() as f64;
            let (mc, ma) = (
                l.iter().map(|p| p.0).sum::<f64>() / n,
                l.iter().map(|p| p.1).sum::<f64>() / n,
            );
            let cov: f64 = l.iter().map(|p| (p.0 - mc) * (p.1 - ma)).sum();
            let var: f64 = l.iter().map(|p| (p.0 - mc).powi(2)).sum();
            cov / var
        })
        .collect();
    for b in 1..bins {
        assert!(
            dropout[b] > dropout[b - 1],
            "dropout by τ bin {dropout:?} (edges {edges:?})"
        );
        assert!(error[b] > error[b - 1], "|Da − Dc| by τ bin {error:?}");
        assert!(
            contrast[b] < contrast[b - 1],
            "contrast by τ bin {contrast:?}"
        );
    }
}

#[test]
fn optical_depth_predicts_luminance_deviation() {
    // I = J·t + A·(1 − t) with t = e^(−τ): for a surface darker than the airlight the
    // luminance deviation Y_aerosol − Y_clean is (A − J)(1 − t), so it grows with τ and
    // is ≥ 0. Over the pixels of 12 frames whose clean luminance is well below the
    // airlight's (Y < 150 of 255; the default airlight is ≈ 240), binned by τ into
    // deciles, the mean normalised deviation ΔY / (Y_A − Y_clean) must rise from decile
    // to decile (up to 0.01 for the blur and the 8-bit rounding), and stay within [0, 1].
    let params = AerosolParams::default();
    let y = |img: &ra6d::image::RgbImage| -> Vec<f64> {
        img.data()
            .chunks(3)
            .map(|p| 0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2]))
            .collect()
    };
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for im in 0..12u32 {
        let r = fixed_frame("ballvalve", SplitKind::Test, im, &params);
        let (yc, ya) = (y(&r.clean_rgb), y(&r.aerosol_rgb));
        // the airlight's luminance in this frame: the brightest aerosol pixels, where
        // the medium is densest
        let mut by_tau: Vec<usize> = (0..yc.len()).collect();
        by_tau.sort_by(|&a, &b| r.tau[b].total_cmp(&r.tau[a]));
        let top = &by_tau[..by_tau.len() / 100];
        let y_a = top.iter().map(|&i| ya[i]).sum::<f64>() / top.len() as f64;
        for i in 0..yc.len() {
            if yc[i] < 150.0 && y_a - yc[i] > 40.0 {
                pts.push((f64::from(r.tau[i]), (ya[i] - yc[i]) / (y_a - yc[i])));
            }
        }
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let n = pts.len();
    assert!(n > 10_000, "only {n} dark pixels");
    let means: Vec<f64> = (0..10)
        .map(|d| {
            let bin = &pts[d * n / 10..(d + 1) * n / 10];
            bin.iter().map(|p| p.1).sum::<f64>() / bin.len() as f64
        })
        .collect();
    eprintln!("mean normalised deviation per τ decile: {means:?}");
    assert!(means.windows(2).all(|w| w[1] >= w[0] - 0.01), "{means:?}");
    assert!(
        means.iter().all(|m| (-0.05..=1.05).contains(m)),
        "{means:?}"
    );
    assert!(means[9] - means[0] > 0.2, "{means:?}");
}

fn synth(out: &std::path::Path, threads: &str, extra: &[&str]) -> String {
    let mut args = vec![
        "synth",
        "--out",
        s(out),
        "--objects",
        "cat,ballvalve",
        "--frames",
        "2",
        "--size",
        "160x120",
        "--write-optical-depth",
    ];
    args.extend_from_slice(extra);
    let o = Command::new(env!("CARGO_BIN_EXE_ra6d"))
        .args(&args)
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn same_arguments_same_bytes_whatever_threads_and_resumption() {
    let t = tempfile::tempdir().unwrap();
    let (a, b) = (t.path().join("a"), t.path().join("b"));
    synth(&a, "2", &[]);
    synth(&b, "1", &[]);
    assert_same_tree(&a, &b);
    // a killed run: one frame without its record, one without an image
    std::fs::remove_file(b.join("test/000006/.ra6d/000001.json")).unwrap();
    std::fs::remove_file(b.join("train/000016/aerosol/rgb/000000.png")).unwrap();
    let log = synth(&b, "2", &[]);
    assert!(log.contains("2 frame pairs rendered, 6 kept"), "{log}");
    assert_same_tree(&a, &b);
    // the output validates
    let v = crate::util::ra6d(&["validate", s(&a)]);
    v.expect_code(0);
    // two shards and a completing run give the same bytes too
    let sh = t.path().join("sh");
    synth(&sh, "2", &["--shard", "0/2"]);
    synth(&sh, "1", &["--shard", "1/2"]);
    let log = synth(&sh, "2", &[]);
    assert!(log.contains("0 frame pairs rendered, 8 kept"), "{log}");
    assert_same_tree(&a, &sh);
    // another seed gives other frames
    let c = t.path().join("c");
    synth(&c, "2", &["--seed", "1"]);
    assert_ne!(
        std::fs::read(a.join("test/000006/aerosol/rgb/000000.png")).unwrap(),
        std::fs::read(c.join("test/000006/aerosol/rgb/000000.png")).unwrap()
    );
}

#[test]
fn bad_synth_arguments_exit_2() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("x");
    let r = crate::util::ra6d(&["synth", "--out", s(&out), "--objects", "dog"]);
    r.expect_code(2);
    // the library names the setting, the command line its flag
    assert!(
        r.stderr
            .contains("--objects: unknown built-in object \"dog\""),
        "{}",
        r.stderr
    );
    let r = crate::util::ra6d(&["synth", "--out", s(&out), "--objects", "cat,cat"]);
    r.expect_code(2);
    assert!(
        r.stderr.contains("--objects: \"cat\" is listed twice"),
        "{}",
        r.stderr
    );
    let p = t.path().join("p.json");
    std::fs::write(&p, "{\"noise_amount\": 3}").unwrap();
    let r = crate::util::ra6d(&["synth", "--out", s(&out), "--params", s(&p)]);
    r.expect_code(2);
    assert!(r.stderr.contains("noise_amount"), "{}", r.stderr);
    std::fs::write(&p, "{\"densty\": 3}").unwrap();
    let r = crate::util::ra6d(&["synth", "--out", s(&out), "--params", s(&p)]);
    r.expect_code(2);
    assert!(
        r.stderr.contains("p.json") && r.stderr.contains("densty"),
        "{}",
        r.stderr
    );
    let r = crate::util::ra6d(&["synth", "--out", s(&out), "--size", "64"]);
    r.expect_code(2);
    assert!(!out.join("train").exists());
    // no frames: refused before anything is written (it used to fail halfway, exit 0,
    // and leave models/ behind)
    let r = crate::util::ra6d(&["synth", "--out", s(&out), "--frames", "0"]);
    r.expect_code(2);
    assert!(r.stderr.contains("--frames"), "{}", r.stderr);
    assert!(!out.exists(), "synth --frames 0 wrote {}", out.display());
}

#[test]
fn user_mesh_is_added() {
    let t = tempfile::tempdir().unwrap();
    let obj = t.path().join("wedge.obj");
    std::fs::write(
        &obj,
        "v 0 0 0\nv 0.1 0 0\nv 0 0.08 0\nv 0 0 0.06\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
    )
    .unwrap();
    let out = t.path().join("d");
    let r = crate::util::ra6d(&[
        "synth",
        "--out",
        s(&out),
        "--objects",
        "none",
        "--mesh",
        s(&obj),
        "--name",
        "wedge",
        "--mesh-scale",
        "1000",
        "--frames",
        "1",
        "--size",
        "160x120",
    ]);
    r.expect_code(0);
    let info = std::fs::read_to_string(out.join("models/models_info.json")).unwrap();
    assert!(info.contains("\"name\":\"wedge\""), "{info}");
    crate::util::ra6d(&["validate", s(&out)]).expect_code(0);
}

#[test]
fn appearance_varies_per_frame_and_leaves_geometry_alone() {
    let params = AerosolParams::default();
    let (mut means, mut warm) = (Vec::new(), Vec::new());
    for im in 0..12u32 {
        let v = frame("cat", SplitKind::Test, im, &params);
        let f = fixed_frame("cat", SplitKind::Test, im, &params);
        // the look is drawn apart from the scene: same pose, masks, depth and steam
        assert_eq!(v.frame.target_pose.r, f.frame.target_pose.r);
        assert_eq!(v.frame.target_pose.t, f.frame.target_pose.t);
        assert!(v.mask_visib == f.mask_visib);
        assert!(v.clean_depth == f.clean_depth && v.aerosol_depth == f.aerosol_depth);
        assert!(v.tau == f.tau);
        let d = v.clean_rgb.data();
        let n = (d.len() / 3) as f64;
        let ch = |c: usize| {
            d.iter()
                .skip(c)
                .step_by(3)
                .map(|x| f64::from(*x))
                .sum::<f64>()
                / n
        };
        means.push(0.299 * ch(0) + 0.587 * ch(1) + 0.114 * ch(2));
        warm.push(ch(0) / ch(2).max(1.0));
    }
    let spread = |v: &[f64]| {
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            / v.iter().copied().fold(f64::INFINITY, f64::min)
    };
    // auto-exposure aims at 0.3–0.6 of white; casts tilt red against blue by ±15–20 %
    assert!(spread(&means) > 1.3, "mean luminance {means:?}");
    assert!(spread(&warm) > 1.15, "R/B {warm:?}");
    assert!(means.iter().all(|m| (40.0..200.0).contains(m)), "{means:?}");
}

#[test]
fn cluttered_train_scenes_are_a_second_protocol() {
    let t = tempfile::tempdir().unwrap();
    let (plain, clut) = (t.path().join("plain"), t.path().join("clut"));
    synth(&plain, "2", &["--splits", "train,test"]);
    synth(
        &clut,
        "2",
        &["--splits", "train,test", "--train-scenes", "cluttered"],
    );
    let protocol = |d: &std::path::Path| {
        std::fs::read_to_string(d.join("scene_protocol.json"))
            .unwrap()
            .replace(char::is_whitespace, "")
    };
    assert_eq!(protocol(&plain), r#"{"train_scenes":"plain"}"#);
    assert_eq!(protocol(&clut), r#"{"train_scenes":"cluttered"}"#);
    let read = |d: &std::path::Path, split: &str| {
        std::fs::read(d.join(split).join("000006/clean/rgb/000000.png")).unwrap()
    };
    // same test frames; train frames of the same seed, but now cluttered
    assert_eq!(read(&plain, "test"), read(&clut, "test"));
    assert_ne!(read(&plain, "train"), read(&clut, "train"));
    // a cluttered table: the plain table's texture is near-uniform, the cluttered ones
    // (wood, tiles, cloth) and the distractors are not
    let spread = |d: &std::path::Path| {
        let img = ra6d::io::png::read_rgb(&d.join("train/000006/clean/rgb/000001.png")).unwrap();
        let y: Vec<f64> = img
            .data()
            .chunks(3)
            .map(|c| f64::from(c[0]) + f64::from(c[1]) + f64::from(c[2]))
            .collect();
        let w = img.width();
        y.chunks(w)
            .flat_map(|r| r.windows(2).map(|p| (p[1] - p[0]).abs()))
            .sum::<f64>()
            / y.len() as f64
    };
    assert!(spread(&clut) > spread(&plain));
    // resuming a dataset with the other protocol is refused before anything is written
    let o = crate::util::ra6d(&[
        "synth",
        "--out",
        s(&plain),
        "--objects",
        "cat,ballvalve",
        "--frames",
        "3",
        "--size",
        "160x120",
        "--train-scenes",
        "cluttered",
    ]);
    o.expect_code(2);
    assert!(o.stderr.contains("scene_protocol.json"), "{}", o.stderr);
    assert!(!plain.join("train/000006/clean/rgb/000002.png").exists());
}
