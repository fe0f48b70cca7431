//! Criterion bench of the scoring core: ADD and ADD-S of 10,000 estimates against an
//! ~8,000-vertex mesh (the numbers in docs/benchmarks.md). The side-by-side comparison
//! with numpy + scipy's cKDTree (bop_toolkit's method) is `benches/reference/eval_vs_numpy.py`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::{Point3, Rotation3, Unit, Vector3};
use ra6d::dataset::results::Estimate;
use ra6d::geometry::Pose;
use ra6d::metrics::eval::{evaluate, EvalConfig, GtInstance, ObjectModel};
use ra6d::metrics::{Metric, ModelPoints};
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;

/// The same lumpy sphere as benches/reference/eval_vs_numpy.py: 90 × 90 = 8,100 vertices.
fn lumpy_sphere() -> Vec<Point3<f64>> {
    let mut v = Vec::new();
    for i in 0..90 {
        let th = std::f64::consts::PI * (i as f64 + 0.5) / 90.0;
        for j in 0..90 {
            let ph = 2.0 * std::f64::consts::PI * j as f64 / 90.0;
            let rr =
                80.0 * (1.0 + 0.15 * (3.0 * th).sin() * (4.0 * ph).cos() + 0.05 * (7.0 * ph).cos());
            v.push(Point3::new(
                rr * th.sin() * ph.cos(),
                rr * th.sin() * ph.sin(),
                1.3 * rr * th.cos(),
            ));
        }
    }
    v
}

fn random_rotation(rng: &mut impl Rng, max_angle: f64) -> Rotation3<f64> {
    let axis = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    );
    Rotation3::from_axis_angle(
        &Unit::new_normalize(axis + Vector3::new(1e-9, 0.0, 0.0)),
        rng.random_range(0.0..max_angle),
    )
}

fn setup(n: usize, metric: Metric) -> (BTreeMap<u32, ObjectModel>, Vec<GtInstance>, Vec<Estimate>) {
    let pts = lumpy_sphere();
    let diameter = ra6d::geometry::mesh::diameter(&pts);
    let mut objects = BTreeMap::new();
    objects.insert(
        1,
        ObjectModel {
            obj_id: 1,
            name: "lumpy".into(),
            diameter,
            metric,
            points: ModelPoints::new(pts),
        },
    );
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let (mut gts, mut ests) = (Vec::new(), Vec::new());
    for i in 0..n {
        let r = random_rotation(&mut rng, std::f64::consts::PI);
        let t = Vector3::new(
            rng.random_range(-100.0..100.0),
            rng.random_range(-100.0..100.0),
            rng.random_range(500.0..1000.0),
        );
        let gt = Pose::new(*r.matrix(), t);
        let re = random_rotation(&mut rng, 8f64.to_radians()) * r;
        let te = t + Vector3::new(
            rng.random_range(-6.0..6.0),
            rng.random_range(-6.0..6.0),
            rng.random_range(-6.0..6.0),
        );
        let (scene_id, im_id) = (1 + (i / 100) as u32, (i % 100) as u32);
        gts.push(GtInstance {
            scene_id,
            im_id,
            obj_id: 1,
            gt_index: 0,
            pose: gt,
            visib_fract: None,
        });
        ests.push(Estimate {
            scene_id,
            im_id,
            obj_id: 1,
            score: 1.0,
            pose: Pose::new(*re.matrix(), te),
            time: -1.0,
        });
    }
    (objects, gts, ests)
}

fn bench_eval(c: &mut Criterion) {
    let n = 10_000;
    let mut g = c.benchmark_group("eval");
    g.sample_size(10);
    g.throughput(Throughput::Elements(n as u64));
    for (name, metric, both) in [
        ("add", Metric::Add, false),
        ("adds", Metric::Adds, false),
        ("add+adds", Metric::Adds, true),
    ] {
        let (objects, gts, ests) = setup(n, metric);
        let cfg = EvalConfig {
            threshold: 0.1,
            both_metrics: both,
        };
        g.bench_with_input(
            BenchmarkId::new(name, format!("{n}est_8100v")),
            &cfg,
            |b, cfg| b.iter(|| evaluate(&objects, &gts, &ests, cfg, &ra6d::progress::NoProgress)),
        );
    }
    g.finish();
}

criterion_group!(benches, bench_eval);
criterion_main!(benches);
