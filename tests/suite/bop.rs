//! BOP's VSD, MSSD, MSPD and average recalls against bop_toolkit's own functions, and
//! `ra6d eval --metrics` / `ra6d table --kind bop` on a tiny dataset.
//!
//! The golden fixture is `tests/data/bop/` (made by `make_bop_golden.py`, whose docstring
//! gives the three steps): `scenario.json` (objects, camera, GT with `visib_fract`, BOP
//! targets, estimates), `depths.json` (the test depth of every image and the depth of
//! every object at every GT and estimated pose, rendered by ra6d's rasteriser:
//! [`write_depth_fixture`]) and `golden.json` (bop_toolkit's symmetries, errors, matches,
//! recalls and average recalls). Every value is compared to [`TOL`].

use crate::util::{ra6d, s};
use nalgebra::{Matrix3, Point3, Vector3};
use ra6d::camera::Intrinsics;
use ra6d::dataset::bop::ModelInfo;
use ra6d::dataset::results::Estimate;
use ra6d::geometry::{Mesh, Pose};
use ra6d::image::{DepthMap, Image, ImageSize};
use ra6d::metrics::bop::{self, BopMetric, BopObject, TargetErrors};
use ra6d::metrics::eval::{GtInstance, TestTarget};
use ra6d::metrics::vsd::{self, Depth};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};

/// Agreement asked of ra6d with bop_toolkit on the golden fixture (issue 14): every
/// symmetry entry, error, recall and average recall within 1e-6 (absolute).
const TOL: f64 = 1e-6;

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/bop")
}

// ---- scenario.json -------------------------------------------------------------------

#[derive(Debug, Deserialize)]
struct Scenario {
    width: usize,
    height: usize,
    #[serde(rename = "cam_K")]
    cam_k: Vec<f64>,
    depth_scale: f64,
    background_z: f64,
    objects: BTreeMap<u32, ScObject>,
    images: BTreeMap<u32, ScImage>,
    targets: Vec<TestTarget>,
    estimates: Vec<ScEstimate>,
}

#[derive(Debug, Deserialize)]
struct ScObject {
    name: String,
    vertices: Vec<[f64; 3]>,
    faces: Vec<[u32; 3]>,
    info: ModelInfo,
}

#[derive(Debug, Deserialize)]
struct ScImage {
    gt: Vec<ScGt>,
    #[serde(default)]
    occluders: Vec<Occluder>,
}

#[derive(Debug, Deserialize)]
struct ScGt {
    obj_id: u32,
    #[serde(rename = "R")]
    r: [f64; 9],
    t: [f64; 3],
    visib_fract: f64,
}

/// An axis-aligned cube (camera frame) in front of the objects.
#[derive(Debug, Deserialize)]
struct Occluder {
    size: f64,
    t: [f64; 3],
}

#[derive(Debug, Deserialize)]
struct ScEstimate {
    scene_id: u32,
    im_id: u32,
    obj_id: u32,
    score: f64,
    #[serde(rename = "R")]
    r: [f64; 9],
    t: [f64; 3],
    time: f64,
}

fn pose(r: &[f64; 9], t: &[f64; 3]) -> Pose {
    Pose::new(Matrix3::from_row_slice(r), Vector3::new(t[0], t[1], t[2]))
}

impl Scenario {
    fn read() -> Scenario {
        let text = std::fs::read_to_string(data_dir().join("scenario.json")).unwrap();
        serde_json::from_str(&text).unwrap()
    }

    fn k(&self) -> Intrinsics {
        Intrinsics::from_cam_k(&self.cam_k, Some(self.size())).unwrap()
    }

    fn size(&self) -> ImageSize {
        ImageSize::new(self.width, self.height)
    }

    fn mesh(&self, obj_id: u32) -> Mesh {
        let o = &self.objects[&obj_id];
        Mesh {
            vertices: o
                .vertices
                .iter()
                .map(|v| Point3::new(v[0], v[1], v[2]))
                .collect(),
            faces: o.faces.clone(),
            colors: None,
            normals: None,
        }
    }

    fn estimates(&self) -> Vec<Estimate> {
        self.estimates
            .iter()
            .map(|e| Estimate {
                scene_id: e.scene_id,
                im_id: e.im_id,
                obj_id: e.obj_id,
                score: e.score,
                pose: pose(&e.r, &e.t),
                time: e.time,
            })
            .collect()
    }

    /// Every (object, pose) that VSD may render: each GT instance and each estimate.
    fn render_keys(&self) -> Vec<(u32, Pose)> {
        let mut out: Vec<(u32, Pose)> = Vec::new();
        let mut seen = BTreeSet::new();
        let gts = self
            .images
            .values()
            .flat_map(|im| im.gt.iter().map(|g| (g.obj_id, pose(&g.r, &g.t))));
        let ests = self.estimates.iter().map(|e| (e.obj_id, pose(&e.r, &e.t)));
        for (obj, p) in gts.chain(ests) {
            if seen.insert(key(obj, &p)) {
                out.push((obj, p));
            }
        }
        out
    }

    /// The test depth of image `im` (mm, f32): its GT instances, a background plane at
    /// `background_z` and the occluders, by ra6d's rasteriser.
    fn scene_depth(&self, im: u32) -> Vec<f32> {
        use ra6d::synth::render::{rasterize, Instance, MaterialKind};
        let image = &self.images[&im];
        let meshes: BTreeMap<u32, Mesh> = self
            .objects
            .keys()
            .map(|id| (*id, self.mesh(*id)))
            .collect();
        let half = 2.0 * self.background_z;
        let plane = Mesh {
            vertices: vec![
                Point3::new(-half, -half, 0.0),
                Point3::new(half, -half, 0.0),
                Point3::new(half, half, 0.0),
                Point3::new(-half, half, 0.0),
            ],
            faces: vec![[0, 1, 2], [0, 2, 3]],
            colors: None,
            normals: None,
        };
        let cubes: Vec<Mesh> = image
            .occluders
            .iter()
            .map(|o| crate::fixture::box_mesh([o.size / 2.0; 3], 1))
            .collect();
        let inst = |mesh, pose, id| Instance {
            mesh,
            materials: &[],
            default_material: MaterialKind::Matte,
            pose,
            id,
        };
        let mut list = Vec::new();
        for (i, g) in image.gt.iter().enumerate() {
            list.push(inst(&meshes[&g.obj_id], pose(&g.r, &g.t), i as u16 + 1));
        }
        let bg = Vector3::new(0.0, 0.0, self.background_z);
        list.push(inst(&plane, Pose::new(Matrix3::identity(), bg), 100));
        for (c, o) in cubes.iter().zip(&image.occluders) {
            let t = Vector3::new(o.t[0], o.t[1], o.t[2]);
            list.push(inst(c, Pose::new(Matrix3::identity(), t), 101));
        }
        rasterize(&list, &self.k(), self.size()).depth
    }

    /// [`Self::scene_depth`] quantised as a 16-bit depth PNG at `depth_scale` holds it.
    fn scene_depth_raw(&self, im: u32) -> Vec<u16> {
        self.scene_depth(im)
            .iter()
            .map(|&d| {
                if d > 0.0 {
                    (f64::from(d) / self.depth_scale).round() as u16
                } else {
                    0
                }
            })
            .collect()
    }
}

/// The bits of an (object, pose): how renders are looked up, as the Python side does
/// with the exact floats.
fn key(obj: u32, p: &Pose) -> (u32, [u64; 12]) {
    let mut k = [0u64; 12];
    for i in 0..3 {
        for j in 0..3 {
            k[3 * i + j] = p.r[(i, j)].to_bits();
        }
        k[9 + i] = p.t[i].to_bits();
    }
    (obj, k)
}

// ---- depths.json ---------------------------------------------------------------------

#[derive(Debug, Serialize, Deserialize)]
struct Depths {
    note: String,
    width: usize,
    height: usize,
    depth_scale: f64,
    /// Per image: the raw 16-bit test depth, row-major, as (value, run length) runs.
    test_depth: BTreeMap<u32, TestDepth>,
    renders: Vec<Render>,
}

#[derive(Debug, Serialize, Deserialize)]
struct TestDepth {
    runs: Vec<(u16, usize)>,
}

#[derive(Debug, Serialize, Deserialize)]
struct Render {
    obj_id: u32,
    #[serde(rename = "R")]
    r: [f64; 9],
    t: [f64; 3],
    /// (pixel index `v · width + u`, depth in mm) where the object is seen.
    nonzero: Vec<(usize, f32)>,
}

fn runs_of(raw: &[u16]) -> Vec<(u16, usize)> {
    let mut out: Vec<(u16, usize)> = Vec::new();
    for &v in raw {
        match out.last_mut() {
            Some((w, n)) if *w == v => *n += 1,
            _ => out.push((v, 1)),
        }
    }
    out
}

fn raw_of(runs: &[(u16, usize)]) -> Vec<u16> {
    runs.iter()
        .flat_map(|&(v, n)| std::iter::repeat_n(v, n))
        .collect()
}

fn dense(size: ImageSize, nonzero: &[(usize, f32)]) -> Vec<f32> {
    let mut d = vec![0.0f32; size.area()];
    for &(i, v) in nonzero {
        d[i] = v;
    }
    d
}

fn row_major(p: &Pose) -> ([f64; 9], [f64; 3]) {
    let mut r = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            r[3 * i + j] = p.r[(i, j)];
        }
    }
    (r, [p.t.x, p.t.y, p.t.z])
}

/// Step 2 of `make_bop_golden.py`: writes `tests/data/bop/depths.json`.
/// `cargo test --release --test tests bop::write_depth_fixture -- --ignored`
#[test]
#[ignore = "writes the fixture; run by hand (make_bop_golden.py, step 2)"]
fn write_depth_fixture() {
    let sc = Scenario::read();
    let size = sc.size();
    let k = sc.k();
    let test_depth = sc
        .images
        .keys()
        .map(|im| {
            (
                *im,
                TestDepth {
                    runs: runs_of(&sc.scene_depth_raw(*im)),
                },
            )
        })
        .collect();
    let renders = sc
        .render_keys()
        .into_iter()
        .map(|(obj, p)| {
            let d = vsd::render_depth(&sc.mesh(obj), &p, &k, size);
            let (r, t) = row_major(&p);
            Render {
                obj_id: obj,
                r,
                t,
                nonzero: d
                    .data
                    .iter()
                    .enumerate()
                    .filter(|(_, v)| **v > 0.0)
                    .map(|(i, v)| (i, *v))
                    .collect(),
            }
        })
        .collect();
    let out = Depths {
        note: "made by tests/suite/bop.rs write_depth_fixture (ra6d's z-buffer rasteriser) \
               from scenario.json; read by make_bop_golden.py golden"
            .into(),
        width: sc.width,
        height: sc.height,
        depth_scale: sc.depth_scale,
        test_depth,
        renders,
    };
    let text = serde_json::to_string(&out).unwrap() + "\n";
    ra6d::io::write_bytes_atomic(&data_dir().join("depths.json"), text.as_bytes()).unwrap();
}

// ---- golden.json ---------------------------------------------------------------------

#[derive(Debug, Deserialize)]
struct Golden {
    taus: Vec<f64>,
    thresholds: BTreeMap<String, Vec<f64>>,
    symmetries: BTreeMap<u32, Vec<GoldenSym>>,
    errors: BTreeMap<String, Vec<GoldenErr>>,
    /// Per metric, per error component (τ for VSD), per threshold: the matched
    /// (im_id, gt_id).
    matches: BTreeMap<String, Vec<Vec<Vec<Match>>>>,
    recalls: BTreeMap<String, Vec<Vec<f64>>>,
    obj_recalls: BTreeMap<String, Vec<Vec<BTreeMap<u32, f64>>>>,
    ar: BTreeMap<String, f64>,
    ar_bop19: f64,
}

/// A matched GT instance: (im_id, gt_id).
type Match = (u32, usize);

#[derive(Debug, Deserialize)]
struct GoldenSym {
    #[serde(rename = "R")]
    r: [f64; 9],
    t: [f64; 3],
}

#[derive(Debug, Deserialize)]
struct GoldenErr {
    im_id: u32,
    obj_id: u32,
    score: f64,
    /// Per GT id: the error components; null for ∞.
    errors: BTreeMap<usize, Vec<Option<f64>>>,
}

/// The fixture as ra6d's library sees it, with bop_toolkit's stand-in renderer: the
/// depth maps of `depths.json`.
struct Fixture {
    sc: Scenario,
    golden: Golden,
    test: BTreeMap<u32, Depth>,
    renders: HashMap<(u32, [u64; 12]), Depth>,
    objects: BTreeMap<u32, BopObject>,
    targets: Vec<bop::BopTarget>,
}

impl Fixture {
    fn load() -> Fixture {
        let sc = Scenario::read();
        let depths: Depths =
            serde_json::from_str(&std::fs::read_to_string(data_dir().join("depths.json")).unwrap())
                .unwrap();
        let golden: Golden =
            serde_json::from_str(&std::fs::read_to_string(data_dir().join("golden.json")).unwrap())
                .unwrap();
        let size = sc.size();
        let test = depths
            .test_depth
            .iter()
            .map(|(im, d)| {
                let raw = Image::<u16, 1>::from_vec(size, raw_of(&d.runs)).unwrap();
                (
                    *im,
                    vsd::test_depth(&DepthMap::new(raw, depths.depth_scale)),
                )
            })
            .collect();
        let renders = depths
            .renders
            .iter()
            .map(|r| {
                let p = pose(&r.r, &r.t);
                (
                    key(r.obj_id, &p),
                    Depth {
                        size,
                        data: dense(size, &r.nonzero),
                    },
                )
            })
            .collect();
        let objects = sc
            .objects
            .iter()
            .map(|(id, o)| {
                let mesh = sc.mesh(*id);
                (
                    *id,
                    BopObject {
                        obj_id: *id,
                        name: o.name.clone(),
                        diameter: o.info.diameter,
                        points: mesh.vertices.clone(),
                        mesh: Some(mesh),
                        syms: bop::symmetry_transformations(&o.info, bop::MAX_SYM_DISC_STEP)
                            .unwrap(),
                    },
                )
            })
            .collect();
        // ra6d's own target selection: BOP's targets file, the inst_count most visible
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join(ra6d::metrics::eval::TEST_TARGETS_FILE),
            serde_json::to_string(&sc.targets).unwrap(),
        )
        .unwrap();
        let gts: Vec<GtInstance> = sc
            .images
            .iter()
            .flat_map(|(im, v)| {
                v.gt.iter().enumerate().map(|(k, g)| GtInstance {
                    scene_id: 1,
                    im_id: *im,
                    obj_id: g.obj_id,
                    gt_index: k,
                    pose: pose(&g.r, &g.t),
                    visib_fract: Some(g.visib_fract),
                })
            })
            .collect();
        let t = ra6d::metrics::eval::select_targets(dir.path(), "test", gts, 0.1).unwrap();
        let targets = bop::bop_targets(dir.path(), &t).unwrap();
        Fixture {
            sc,
            golden,
            test,
            renders,
            objects,
            targets,
        }
    }

    fn errors(&self) -> BTreeMap<BopMetric, Vec<TargetErrors>> {
        bop::compute_errors(
            &self.objects,
            &self.targets,
            &self.sc.estimates(),
            &BopMetric::ALL,
            &bop::bop19_fractions(),
            self,
            self,
            &ra6d::progress::NoProgress,
        )
        .unwrap()
    }
}

impl bop::ImageSource for Fixture {
    fn image(&self, _scene: u32, im: u32, depth: bool) -> ra6d::Result<bop::BopImage> {
        Ok(bop::BopImage {
            k: self.sc.k(),
            size: self.sc.size(),
            depth: depth.then(|| self.test[&im].clone()),
        })
    }
}

impl bop::DepthRenderer for Fixture {
    fn render(
        &self,
        obj: &BopObject,
        pose: &Pose,
        _k: &Intrinsics,
        _size: ImageSize,
    ) -> Option<Depth> {
        Some(
            self.renders
                .get(&key(obj.obj_id, pose))
                .expect("every GT and estimate pose is in depths.json")
                .clone(),
        )
    }
}

fn close(what: &str, got: f64, want: f64) {
    let ok = (got == want) || (got - want).abs() <= TOL;
    assert!(ok, "{what}: ra6d {got}, bop_toolkit {want}");
}

fn metric_of(name: &str) -> BopMetric {
    match name {
        "vsd" => BopMetric::Vsd,
        "mssd" => BopMetric::Mssd,
        "mspd" => BopMetric::Mspd,
        other => panic!("metric {other}"),
    }
}

#[test]
fn thresholds_and_taus_are_bop_toolkits() {
    let f = Fixture::load();
    // exactly, bit for bit: np.arange's values through str() and float()
    assert_eq!(f.golden.taus, bop::bop19_fractions());
    assert_eq!(f.golden.thresholds["vsd"], bop::bop19_fractions());
    assert_eq!(f.golden.thresholds["mssd"], bop::bop19_fractions());
    assert_eq!(f.golden.thresholds["mspd"], bop::bop19_mspd_thresholds());
}

#[test]
fn symmetry_transformations_match_bop_toolkit() {
    let f = Fixture::load();
    for (id, want) in &f.golden.symmetries {
        let got = &f.objects[id].syms;
        assert_eq!(got.len(), want.len(), "object {id}: number of symmetries");
        for (n, (g, w)) in got.iter().zip(want).enumerate() {
            for i in 0..3 {
                for j in 0..3 {
                    close(
                        &format!("obj {id} sym {n} R[{i}][{j}]"),
                        g.r[(i, j)],
                        w.r[3 * i + j],
                    );
                }
                close(&format!("obj {id} sym {n} t[{i}]"), g.t[i], w.t[i]);
            }
        }
    }
    // the prism: 315 discretised turns × (identity, flip); the box: 2; the wedge: 1
    assert_eq!(f.objects[&2].syms.len(), 630);
    assert_eq!(f.objects[&1].syms.len(), 2);
    assert_eq!(f.objects[&3].syms.len(), 1);
}

#[test]
fn per_estimate_errors_match_bop_toolkit() {
    let f = Fixture::load();
    let errors = f.errors();
    for (name, golden) in &f.golden.errors {
        let m = metric_of(name);
        let targets = &errors[&m];
        // bop_toolkit's list: per target (targets-file order), its kept estimates in
        // decreasing score; ra6d's: per target (sorted), the same estimates
        let mut by_target: BTreeMap<(u32, u32), Vec<&GoldenErr>> = BTreeMap::new();
        for e in golden {
            by_target.entry((e.im_id, e.obj_id)).or_default().push(e);
        }
        let mut compared = 0;
        for t in targets {
            let want = by_target.remove(&(t.im_id, t.obj_id)).unwrap_or_default();
            assert_eq!(
                t.estimates.len(),
                want.len(),
                "{name}: image {} object {}: estimates kept",
                t.im_id,
                t.obj_id
            );
            for (e, w) in t.estimates.iter().zip(&want) {
                assert_eq!(e.score, w.score, "{name}: estimate order");
                for (g, gt_index) in t.gt_indices.iter().enumerate() {
                    let wv = &w.errors[gt_index];
                    assert_eq!(e.errors[g].len(), wv.len());
                    for (x, y) in e.errors[g].iter().zip(wv) {
                        let y = y.unwrap_or(f64::INFINITY);
                        close(
                            &format!("{name} im {} obj {} gt {gt_index}", t.im_id, t.obj_id),
                            *x,
                            y,
                        );
                        compared += 1;
                    }
                }
            }
        }
        assert!(
            by_target.is_empty(),
            "{name}: targets ra6d did not score: {by_target:?}"
        );
        assert!(compared > 0);
    }
    // the scenario's far-off wedge estimate is there: centres a diameter apart, MSSD ∞
    let mssd = &errors[&BopMetric::Mssd];
    assert!(mssd
        .iter()
        .flat_map(|t| &t.estimates)
        .any(|e| e.errors.iter().any(|v| v[0].is_infinite())));
}

#[test]
fn matching_recalls_and_average_recalls_match_bop_toolkit() {
    let f = Fixture::load();
    let errors = f.errors();
    let order: Vec<(u32, String)> = f
        .objects
        .values()
        .map(|o| (o.obj_id, o.name.clone()))
        .collect();
    let taus = bop::bop19_fractions();
    let scores = bop::score_all(
        &errors,
        &taus,
        &order,
        bop::time_per_image(&f.sc.estimates()),
    );
    for name in ["vsd", "mssd", "mspd"] {
        let m = metric_of(name);
        let ts = &errors[&m];
        let ths = &f.golden.thresholds[name];
        let comps = if m == BopMetric::Vsd { taus.len() } else { 1 };
        for j in 0..comps {
            for (i, &th) in ths.iter().enumerate() {
                // matching: which GT instances are true positives
                let mut got: Vec<Match> = Vec::new();
                for t in ts {
                    for (g, hit) in bop::match_target(t, j, th).into_iter().enumerate() {
                        if hit {
                            got.push((t.im_id, t.gt_indices[g]));
                        }
                    }
                }
                got.sort_unstable();
                let mut want = f.golden.matches[name][j][i].clone();
                want.sort_unstable();
                assert_eq!(got, want, "{name} component {j} threshold {th}: matches");
                // recall over every target and per object
                let (r, per) = bop::recall(ts, j, th);
                close(
                    &format!("{name} recall [{j}][{i}]"),
                    r,
                    f.golden.recalls[name][j][i],
                );
                for (obj, w) in &f.golden.obj_recalls[name][j][i] {
                    let g = per.get(obj).map_or(0.0, |(tp, n)| bop::ratio(*tp, *n));
                    close(&format!("{name} obj {obj} recall [{j}][{i}]"), g, *w);
                }
            }
        }
        let s = scores.metric(m).unwrap();
        close(&format!("AR_{name}"), s.ar, f.golden.ar[name]);
        if m == BopMetric::Vsd {
            for (j, row) in s.recall_per_tau.iter().enumerate() {
                for (i, r) in row.iter().enumerate() {
                    close("VSD recall per tau", *r, f.golden.recalls[name][j][i]);
                }
            }
        } else {
            for (i, r) in s.recall.iter().enumerate() {
                close(&format!("{name} recall"), *r, f.golden.recalls[name][0][i]);
            }
        }
        // per-object AR: the mean of the object's recalls over thresholds (and τ)
        for o in &s.objects {
            let v: Vec<f64> = f.golden.obj_recalls[name]
                .iter()
                .flatten()
                .map(|cell| cell[&o.obj_id])
                .collect();
            close(
                &format!("{name} AR of object {}", o.obj_id),
                o.ar,
                v.iter().sum::<f64>() / v.len() as f64,
            );
        }
    }
    close("AR_BOP19", scores.ar.unwrap(), f.golden.ar_bop19);
    // the fixture is not trivial: some recalls are neither 0 nor 1
    assert!(
        f.golden.ar_bop19 > 0.05 && f.golden.ar_bop19 < 0.95,
        "{}",
        f.golden.ar_bop19
    );
    assert_eq!(
        scores.targets,
        f.targets.iter().map(|t| t.gts.len()).sum::<usize>()
    );
    close("time per image", scores.time_per_image_s, 0.25);
}

#[test]
fn the_rasteriser_still_renders_the_fixture_depths() {
    // depths.json was rendered by ra6d; if this fails the rasteriser changed: rerun
    // steps 2 and 3 of make_bop_golden.py (the golden values then check the new depths)
    let sc = Scenario::read();
    let depths: Depths =
        serde_json::from_str(&std::fs::read_to_string(data_dir().join("depths.json")).unwrap())
            .unwrap();
    let size = sc.size();
    for (im, d) in &depths.test_depth {
        assert!(
            raw_of(&d.runs) == sc.scene_depth_raw(*im),
            "test depth of image {im}"
        );
    }
    for r in &depths.renders {
        let p = pose(&r.r, &r.t);
        let got = vsd::render_depth(&sc.mesh(r.obj_id), &p, &sc.k(), size);
        assert!(
            got.data == dense(size, &r.nonzero),
            "render of object {}",
            r.obj_id
        );
    }
    assert_eq!(depths.renders.len(), sc.render_keys().len());
}

// ---- the command line ----------------------------------------------------------------

/// The tiny dataset with, besides its GT-noise predictions, `predictions/gt.csv`: the
/// ground truth itself (every BOP recall 1).
fn dataset_with_gt_predictions() -> tempfile::TempDir {
    let t = crate::util::sample_copy();
    let ds = ra6d::dataset::Dataset::open(t.path()).unwrap();
    let mut ests = Vec::new();
    for scene in ds.scenes("test").unwrap() {
        for (im, list) in ra6d::dataset::bop::read_scene_gt(&scene.gt_path()).unwrap() {
            for g in list {
                ests.push(Estimate {
                    scene_id: scene.id,
                    im_id: im,
                    obj_id: g.obj_id,
                    score: 1.0,
                    pose: g.pose(),
                    time: 0.5,
                });
            }
        }
    }
    ra6d::dataset::results::write_estimates(&t.path().join("predictions/gt.csv"), &ests).unwrap();
    t
}

#[test]
fn eval_metrics_in_every_format_and_table_kind_bop() {
    let t = dataset_with_gt_predictions();
    let root = s(t.path());
    let metrics = ["--metrics", "add,vsd,mssd,mspd"];
    let j = ra6d(
        &[
            &["eval", "--dataset", root, "--format", "json"][..],
            &metrics[..],
        ]
        .concat(),
    );
    j.expect_code(0);
    let doc: serde_json::Value = serde_json::from_str(&j.stdout).expect("one JSON document");
    let files = doc.as_array().expect("three predictions files");
    assert_eq!(files.len(), 3, "{}", j.stdout);
    let mut ar_of = BTreeMap::new();
    for f in files {
        assert!(f["schema_version"].is_u64(), "{f}");
        let name = f["predictions"].as_str().unwrap().to_string();
        let b = &f["bop"];
        let got: Vec<&str> = b["metrics"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["metric"].as_str().unwrap())
            .collect();
        assert_eq!(got, ["vsd", "mssd", "mspd"]);
        // AR = mean(AR_VSD, AR_MSSD, AR_MSPD)
        let ars: Vec<f64> = b["metrics"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["ar"].as_f64().unwrap())
            .collect();
        let ar = b["ar"].as_f64().unwrap();
        assert!((ar - ars.iter().sum::<f64>() / 3.0).abs() < 1e-12);
        assert!((0.0..=1.0).contains(&ar));
        assert_eq!(b["targets"], 6);
        assert_eq!(b["vsd_delta_mm"], 15.0);
        assert_eq!(b["vsd_taus"].as_array().unwrap().len(), 10);
        // ADD(-S) is still there
        assert_eq!(f["objects"].as_array().unwrap().len(), 2, "{f}");
        ar_of.insert(name, (ar, ars));
    }
    let find = |suffix: &str| {
        ar_of
            .iter()
            .find(|(k, _)| k.ends_with(suffix))
            .map(|(_, v)| v.clone())
            .unwrap()
    };
    // the ground truth scores 1 everywhere (its own depth is the test depth, up to the
    // fixture's renderer and 1 mm quantisation)
    let (gt_ar, gt_ars) = find("gt.csv");
    assert_eq!(gt_ars, vec![1.0; 3], "{}", j.stdout);
    assert_eq!(gt_ar, 1.0);
    let (small, _) = find("gt-noise-small.csv");
    let (large, _) = find("gt-noise-large.csv");
    assert!(small > large, "small noise {small} vs large {large}");

    // table: the ADD(-S) table, a blank line, the BOP table
    let tx = ra6d(&[&["eval", "--dataset", root][..], &metrics[..]].concat());
    tx.expect_code(0);
    let parts: Vec<&str> = tx.stdout.split("\n\n").collect();
    assert_eq!(parts.len(), 2, "{}", tx.stdout);
    let bop_lines: Vec<&str> = parts[1].lines().collect();
    assert!(
        bop_lines[0].contains("metric") && bop_lines[0].contains("ar_%"),
        "{}",
        parts[1]
    );
    // per file: 3 metrics × (2 objects + all) + AR = 10 rows
    assert_eq!(
        bop_lines.iter().filter(|l| l.contains(" AR ")).count(),
        3,
        "{}",
        parts[1]
    );
    assert!(bop_lines
        .iter()
        .any(|l| l.contains("gt.csv") && l.contains("mssd") && l.contains("100.0")));

    // csv: fractions, one header per table
    let c = ra6d(
        &[
            &["eval", "--dataset", root, "--format", "csv"][..],
            &metrics[..],
        ]
        .concat(),
    );
    c.expect_code(0);
    let bop_csv = c.stdout.split("\n\n").nth(1).expect("the BOP table");
    let mut rd = csv::Reader::from_reader(bop_csv.as_bytes());
    let header = rd.headers().unwrap().clone();
    assert_eq!(
        header.iter().collect::<Vec<_>>(),
        [
            "predictions",
            "metric",
            "object",
            "obj_id",
            "targets",
            "ar",
            "recall_at_thresholds"
        ]
    );
    let rows: Vec<csv::StringRecord> = rd.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 30);
    let ar_row = rows
        .iter()
        .find(|r| r[0].ends_with("gt.csv") && &r[1] == "AR")
        .unwrap();
    assert_eq!(&ar_row[5], "1");

    // markdown
    let md = ra6d(
        &[
            &["eval", "--dataset", root, "--format", "markdown"][..],
            &metrics[..],
        ]
        .concat(),
    );
    md.expect_code(0);
    let bop_md = md.stdout.split("\n\n").nth(1).unwrap();
    assert!(
        bop_md
            .lines()
            .all(|l| l.starts_with('|') && l.ends_with('|')),
        "{bop_md}"
    );
    assert!(bop_md.lines().nth(1).unwrap().contains("---"));

    // only BOP metrics: no ADD(-S) table
    let only = ra6d(&[
        "eval",
        "--dataset",
        root,
        "--metrics",
        "bop",
        "--format",
        "csv",
    ]);
    only.expect_code(0);
    assert!(
        only.stdout.starts_with("predictions,metric,object"),
        "{}",
        only.stdout
    );

    // table --kind bop from the JSON summary
    let file = t.path().join("summary.json");
    std::fs::write(&file, &j.stdout).unwrap();
    let tb = ra6d(&["table", "--kind", "bop", "--format", "csv", s(&file)]);
    tb.expect_code(0);
    let mut rd = csv::Reader::from_reader(tb.stdout.as_bytes());
    assert_eq!(
        rd.headers().unwrap().iter().collect::<Vec<_>>(),
        [
            "method",
            "condition",
            "split",
            "AR",
            "AR_VSD",
            "AR_MSSD",
            "AR_MSPD",
            "time_s"
        ]
    );
    let rows: Vec<csv::StringRecord> = rd.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 3);
    let gt_row = rows.iter().find(|r| r[3] == *"1").expect("the GT row");
    assert_eq!(&gt_row[7], "0.5");
    let tm = ra6d(&["table", "--kind", "bop", "--format", "markdown", s(&file)]);
    tm.expect_code(0);
    assert!(tm.stdout.starts_with("| method "), "{}", tm.stdout);
    assert!(tm.stdout.contains("1.000"), "{}", tm.stdout);
}

#[test]
fn eval_refuses_an_unknown_metric() {
    let t = crate::util::sample_copy();
    let o = ra6d(&["eval", "--dataset", s(t.path()), "--metrics", "add,vds"]);
    o.expect_code(2);
    assert!(o.stdout.is_empty(), "{}", o.stdout);
    let lines: Vec<&str> = o.stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{}", o.stderr);
    assert!(
        lines[0].contains("--metrics") && lines[0].contains("\"vds\""),
        "{}",
        o.stderr
    );
}
