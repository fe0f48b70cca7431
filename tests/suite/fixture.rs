//! Test fixtures made by code: small meshes, a tiny z-buffer renderer, a tiny paired
//! dataset of two simple objects, and GT-noise predictions (also used for the shipped
//! `sample_data/`).

use nalgebra::{Matrix3, Point3, Rotation3, Vector3};
use ra6d::camera::Intrinsics;
use ra6d::dataset::bop::{
    self, CameraEntry, ContinuousSymmetry, Extra, GtEntry, GtInfoEntry, ModelInfo,
};
use ra6d::dataset::results::{self, Estimate};
use ra6d::geometry::{Mesh, Pose};
use ra6d::image::{DepthMap, GrayImage, Image, ImageSize, RgbImage};
use ra6d::io::{mesh as mesh_io, png};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::path::Path;

/// A box of half-extents `h` (mm) with each face split into `n`×`n` quads, coloured per face.
pub fn box_mesh(h: [f64; 3], n: usize) -> Mesh {
    let mut m = Mesh {
        colors: Some(Vec::new()),
        ..Mesh::default()
    };
    let face_colors = [
        [200, 60, 40],
        [60, 160, 70],
        [50, 80, 200],
        [220, 200, 60],
        [150, 70, 170],
        [80, 190, 200],
    ];
    for axis in 0..3 {
        for (s, sign) in [-1.0f64, 1.0].iter().enumerate() {
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            let base = m.vertices.len() as u32;
            for i in 0..=n {
                for j in 0..=n {
                    let mut p = [0.0; 3];
                    p[axis] = sign * h[axis];
                    p[a] = -h[a] + 2.0 * h[a] * i as f64 / n as f64;
                    p[b] = -h[b] + 2.0 * h[b] * j as f64 / n as f64;
                    m.vertices.push(Point3::new(p[0], p[1], p[2]));
                    m.colors.as_mut().unwrap().push(face_colors[axis * 2 + s]);
                }
            }
            let id = |i: usize, j: usize| base + (i * (n + 1) + j) as u32;
            for i in 0..n {
                for j in 0..n {
                    if *sign > 0.0 {
                        m.faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                        m.faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
                    } else {
                        m.faces.push([id(i, j), id(i + 1, j + 1), id(i + 1, j)]);
                        m.faces.push([id(i, j), id(i, j + 1), id(i + 1, j + 1)]);
                    }
                }
            }
        }
    }
    m
}

/// A closed cylinder about z (radius `r`, height `h`, mm) with `seg` segments and `rings`
/// rings, striped in two colours along z.
pub fn cylinder_mesh(r: f64, h: f64, seg: usize, rings: usize) -> Mesh {
    let mut m = Mesh {
        colors: Some(Vec::new()),
        ..Mesh::default()
    };
    for k in 0..=rings {
        let z = -h / 2.0 + h * k as f64 / rings as f64;
        for s in 0..seg {
            let a = 2.0 * std::f64::consts::PI * s as f64 / seg as f64;
            m.vertices.push(Point3::new(r * a.cos(), r * a.sin(), z));
            let c = if (k * 4 / rings.max(1)) % 2 == 0 {
                [230, 230, 240]
            } else {
                [40, 90, 200]
            };
            m.colors.as_mut().unwrap().push(c);
        }
    }
    let id = |k: usize, s: usize| (k * seg + s % seg) as u32;
    for k in 0..rings {
        for s in 0..seg {
            m.faces.push([id(k, s), id(k, s + 1), id(k + 1, s + 1)]);
            m.faces.push([id(k, s), id(k + 1, s + 1), id(k + 1, s)]);
        }
    }
    for (k, z) in [(0usize, -h / 2.0), (rings, h / 2.0)] {
        let c = m.vertices.len() as u32;
        m.vertices.push(Point3::new(0.0, 0.0, z));
        m.colors.as_mut().unwrap().push([200, 40, 40]);
        for s in 0..seg {
            if k == 0 {
                m.faces.push([c, id(k, s + 1), id(k, s)]);
            } else {
                m.faces.push([c, id(k, s), id(k, s + 1)]);
            }
        }
    }
    m
}

/// A rendered view: depth (mm, 0 = background), object mask and shaded colour.
pub struct View {
    pub depth: Vec<f64>,
    pub mask: Vec<bool>,
    pub color: Vec<[f64; 3]>,
}

/// Renders `mesh` at `pose` with a z-buffer (affine interpolation of colour in screen
/// space is good enough for a fixture), Lambert shading from a light at the camera.
pub fn render(mesh: &Mesh, pose: &Pose, k: &Intrinsics, size: ImageSize) -> View {
    let (w, h) = (size.width, size.height);
    let mut depth = vec![0.0f64; w * h];
    let mut mask = vec![false; w * h];
    let mut color = vec![[0.0; 3]; w * h];
    let cam: Vec<Point3<f64>> = mesh.vertices.iter().map(|p| pose.transform(p)).collect();
    let cols = mesh.colors.as_ref();
    for f in &mesh.faces {
        let p = [cam[f[0] as usize], cam[f[1] as usize], cam[f[2] as usize]];
        let Some(q0) = k.project(&p[0]) else { continue };
        let Some(q1) = k.project(&p[1]) else { continue };
        let Some(q2) = k.project(&p[2]) else { continue };
        let q = [q0, q1, q2];
        let nrm = (p[1] - p[0]).cross(&(p[2] - p[0]));
        let centre = Point3::from((p[0].coords + p[1].coords + p[2].coords) / 3.0);
        let shade = (nrm.normalize().dot(&(-centre.coords.normalize()))).abs() * 0.8 + 0.2;
        let area = (q[1].0 - q[0].0) * (q[2].1 - q[0].1) - (q[2].0 - q[0].0) * (q[1].1 - q[0].1);
        if area.abs() < 1e-12 {
            continue;
        }
        let umin = q
            .iter()
            .map(|p| p.0)
            .fold(f64::INFINITY, f64::min)
            .floor()
            .max(0.0) as usize;
        let umax = q
            .iter()
            .map(|p| p.0)
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil()
            .min(w as f64 - 1.0);
        let vmin = q
            .iter()
            .map(|p| p.1)
            .fold(f64::INFINITY, f64::min)
            .floor()
            .max(0.0) as usize;
        let vmax = q
            .iter()
            .map(|p| p.1)
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil()
            .min(h as f64 - 1.0);
        if umax < 0.0 || vmax < 0.0 {
            continue;
        }
        for v in vmin..=vmax as usize {
            for u in umin..=umax as usize {
                let (x, y) = (u as f64 + 0.5, v as f64 + 0.5);
                let l0 = ((q[1].0 - x) * (q[2].1 - y) - (q[2].0 - x) * (q[1].1 - y)) / area;
                let l1 = ((q[2].0 - x) * (q[0].1 - y) - (q[0].0 - x) * (q[2].1 - y)) / area;
                let l2 = 1.0 - l0 - l1;
                if l0 < 0.0 || l1 < 0.0 || l2 < 0.0 {
                    continue;
                }
                // perspective-correct depth: 1/z interpolates linearly in screen space
                let z = 1.0 / (l0 / p[0].z + l1 / p[1].z + l2 / p[2].z);
                let i = v * w + u;
                if depth[i] == 0.0 || z < depth[i] {
                    depth[i] = z;
                    mask[i] = true;
                    let c = |vi: u32| cols.map_or([180.0; 3], |c| c[vi as usize].map(f64::from));
                    let (c0, c1, c2) = (c(f[0]), c(f[1]), c(f[2]));
                    color[i] =
                        [0, 1, 2].map(|ch| shade * (l0 * c0[ch] + l1 * c1[ch] + l2 * c2[ch]));
                }
            }
        }
    }
    View { depth, mask, color }
}

/// Size of the sample frames.
pub const SAMPLE_SIZE: ImageSize = ImageSize {
    width: 160,
    height: 120,
};

/// D435-like intrinsics scaled to 160×120.
pub fn sample_intrinsics() -> Intrinsics {
    Intrinsics::new(153.75, 153.75, 79.5, 59.5)
}

/// A pose looking at the model origin from `dist` mm, at elevation `elev` and azimuth
/// `azim` (radians), with in-plane roll.
pub fn look_at_pose(dist: f64, elev: f64, azim: f64, roll: f64) -> Pose {
    let eye = Vector3::new(elev.cos() * azim.cos(), elev.cos() * azim.sin(), elev.sin()) * dist;
    let z = (-eye).normalize(); // camera z towards the object
    let up = Vector3::z();
    let x = z.cross(&up).normalize();
    let y = z.cross(&x);
    // rows of R_c2m^T: camera axes in model frame
    let r_m2c = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
    let roll = Rotation3::from_axis_angle(&Vector3::z_axis(), roll);
    let r = roll.matrix() * r_m2c;
    Pose::new(r, -(r * eye))
}

fn small_rotation(rng: &mut ChaCha8Rng, sigma_deg: f64) -> Matrix3<f64> {
    let axis = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    );
    let axis = nalgebra::Unit::new_normalize(axis + Vector3::new(1e-9, 0.0, 0.0));
    let angle = rng.random_range(-1.0..1.0) * sigma_deg.to_radians();
    *Rotation3::from_axis_angle(&axis, angle).matrix()
}

/// Object of the sample dataset.
struct SampleObject {
    id: u32,
    name: &'static str,
    mesh: Mesh,
    symmetric: bool,
}

fn sample_objects() -> Vec<SampleObject> {
    vec![
        SampleObject {
            id: 1,
            name: "block",
            mesh: box_mesh([40.0, 25.0, 15.0], 6),
            symmetric: false,
        },
        SampleObject {
            id: 2,
            name: "bottle",
            mesh: cylinder_mesh(25.0, 90.0, 32, 12),
            symmetric: true,
        },
    ]
}

/// Writes a tiny test dataset (two simple objects, 160×120, a stand-in aerosol) into
/// `root`, with GT-noise predictions. Deterministic; fast enough for every test.
pub fn write_tiny_dataset(root: &Path) {
    let objects = sample_objects();
    let k = sample_intrinsics();
    let size = SAMPLE_SIZE;
    let mut info = BTreeMap::new();
    for o in &objects {
        let bb = o.mesh.aabb().unwrap();
        info.insert(
            o.id,
            ModelInfo {
                diameter: o.mesh.diameter(),
                min_x: bb.min.x,
                min_y: bb.min.y,
                min_z: bb.min.z,
                size_x: bb.size().x,
                size_y: bb.size().y,
                size_z: bb.size().z,
                symmetries_discrete: Vec::new(),
                symmetries_continuous: if o.symmetric {
                    vec![ContinuousSymmetry {
                        axis: [0.0, 0.0, 1.0],
                        offset: [0.0, 0.0, 0.0],
                    }]
                } else {
                    Vec::new()
                },
                name: Some(o.name.to_string()),
                extra: Extra::new(),
            },
        );
        mesh_io::write_mesh_ply(
            &root.join(format!("models/obj_{:06}.ply", o.id)),
            &o.mesh,
            vec![format!("ra6d sample object {}", o.name)],
        )
        .unwrap();
    }
    bop::write_id_map(&root.join("models/models_info.json"), &info).unwrap();

    for (si, o) in objects.iter().enumerate() {
        let scene_id = si as u32 + 1;
        let dir = root.join(format!("test/{scene_id:06}"));
        let (mut cams, mut gts, mut infos) = (BTreeMap::new(), BTreeMap::new(), BTreeMap::new());
        for im in 0..3u32 {
            let mut rng = ChaCha8Rng::seed_from_u64(1000 * u64::from(scene_id) + u64::from(im));
            let pose = look_at_pose(
                rng.random_range(380.0..520.0),
                rng.random_range(0.3..0.9),
                rng.random_range(0.0..std::f64::consts::TAU),
                rng.random_range(-0.3..0.3),
            );
            let view = render(&o.mesh, &pose, &k, size);
            let mut clean_rgb = RgbImage::new(size);
            let mut clean_d = Image::<u16, 1>::new(size);
            let mut hazy_rgb = RgbImage::new(size);
            let mut hazy_d = Image::<u16, 1>::new(size);
            let mut mask = GrayImage::new(size);
            let airlight = 225.0;
            for v in 0..size.height {
                for u in 0..size.width {
                    let i = v * size.width + u;
                    let (z, c) = if view.mask[i] {
                        mask.set(u, v, 255);
                        (view.depth[i], view.color[i])
                    } else {
                        let z = 700.0 + 1.5 * v as f64;
                        let g = 90.0 + 40.0 * ((u / 16 + v / 16) % 2) as f64;
                        (z, [g, g * 0.9, g * 0.8])
                    };
                    let noise = rng.random_range(-1.0..1.0) * 1e-6 * z * z;
                    let zc = (z + noise).round().clamp(0.0, 65535.0) as u16;
                    clean_d.set(u, v, zc);
                    let t = (-1.6 * z / 1000.0).exp();
                    let px = clean_rgb.pixel_mut(u, v);
                    let hz = hazy_rgb.pixel_mut(u, v);
                    for ch in 0..3 {
                        px[ch] = c[ch].round().clamp(0.0, 255.0) as u8;
                        hz[ch] = (c[ch] * t + airlight * (1.0 - t) + rng.random_range(-2.0..2.0))
                            .round()
                            .clamp(0.0, 255.0) as u8;
                    }
                    // coherent dropout in 8×8 blocks, more likely where t is small
                    let mut hsh = ((u / 8) as u64 * 73_856_093)
                        ^ ((v / 8) as u64 * 19_349_663)
                        ^ (u64::from(im) * 83_492_791);
                    hsh = hsh.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40;
                    let dropped = ((hsh % 1000) as f64 / 1000.0) < (1.0 - t) * 0.6;
                    let extra = rng.random_range(-1.0..1.0) * 20.0 * (1.0 - t);
                    hazy_d.set(
                        u,
                        v,
                        if dropped {
                            0
                        } else {
                            (z + extra).round().clamp(1.0, 65535.0) as u16
                        },
                    );
                }
            }
            let write_frame = |cond: &str, rgb: &RgbImage, d: Image<u16, 1>| {
                png::write_rgb(&dir.join(format!("{cond}/rgb/{im:06}.png")), rgb).unwrap();
                png::write_depth(
                    &dir.join(format!("{cond}/depth/{im:06}.png")),
                    &DepthMap::new(d, 1.0),
                )
                .unwrap();
            };
            write_frame("clean", &clean_rgb, clean_d);
            write_frame("aerosol", &hazy_rgb, hazy_d);
            png::write_gray(&dir.join(format!("mask_visib/{im:06}_000000.png")), &mask).unwrap();
            let px = mask.data().iter().filter(|v| **v > 0).count() as u64;
            cams.insert(
                im,
                CameraEntry {
                    cam_k: k.to_cam_k().to_vec(),
                    depth_scale: 1.0,
                    extra: Extra::new(),
                },
            );
            gts.insert(im, vec![GtEntry::new(o.id, &pose)]);
            infos.insert(
                im,
                vec![GtInfoEntry {
                    px_count_all: Some(px),
                    px_count_visib: Some(px),
                    visib_fract: Some(1.0),
                    ..GtInfoEntry::default()
                }],
            );
        }
        bop::write_id_map(&dir.join("scene_camera.json"), &cams).unwrap();
        bop::write_id_map(&dir.join("scene_gt.json"), &gts).unwrap();
        bop::write_id_map(&dir.join("scene_gt_info.json"), &infos).unwrap();
    }
    write_gt_noise_predictions(root, "test");
}

/// Writes `predictions/gt-noise-{small,large}.csv` (+ sidecars) for `split`: the ground
/// truth perturbed by seeded noise (small: up to 2° / 3 mm; large: up to 12° / 25 mm, and
/// about a third of the instances without an estimate). Not the output of any model.
pub fn write_gt_noise_predictions(root: &Path, split: &str) {
    let ds = ra6d::dataset::Dataset::open(root).unwrap();
    let mut small = Vec::new();
    let mut large = Vec::new();
    for scene in ds.scenes(split).unwrap() {
        let gt = bop::read_scene_gt(&scene.gt_path()).unwrap();
        for (im, list) in gt {
            for (k, g) in list.iter().enumerate() {
                let pose = g.pose();
                let mut prng = ChaCha8Rng::seed_from_u64(
                    77 + 1000 * u64::from(scene.id) + 10 * u64::from(im) + k as u64,
                );
                for (large_noise, sig_deg, sig_mm) in [(false, 2.0, 3.0), (true, 12.0, 25.0)] {
                    if large_noise && (scene.id + im) % 3 == 2 {
                        continue;
                    }
                    let r = small_rotation(&mut prng, sig_deg) * pose.r;
                    let t = pose.t
                        + Vector3::new(
                            prng.random_range(-1.0..1.0),
                            prng.random_range(-1.0..1.0),
                            prng.random_range(-1.0..1.0),
                        ) * sig_mm;
                    let e = Estimate {
                        scene_id: scene.id,
                        im_id: im,
                        obj_id: g.obj_id,
                        score: 0.9,
                        pose: Pose::new(r, t),
                        time: 0.05,
                    };
                    if large_noise {
                        large.push(e);
                    } else {
                        small.push(e);
                    }
                }
            }
        }
    }
    results::write_estimates(&root.join("predictions/gt-noise-small.csv"), &small).unwrap();
    results::write_estimates(&root.join("predictions/gt-noise-large.csv"), &large).unwrap();
    for (file, method, sig) in [
        (
            "gt-noise-small.csv",
            "GT + small noise",
            "up to 2 deg / 3 mm",
        ),
        (
            "gt-noise-large.csv",
            "GT + large noise",
            "up to 12 deg / 25 mm, about a third of the instances missing",
        ),
    ] {
        let mut side = results::Sidecar::new(method, "aerosol", &ds, split).unwrap();
        // the folder as the dataset's own name, not this run's path
        side.dataset = Some(".".into());
        side.extra.insert(
            "note".into(),
            format!(
                "synthetic estimates: ground truth perturbed by {sig}; not the output of a model"
            )
            .into(),
        );
        side.write(&root.join("predictions").join(file)).unwrap();
    }
}
