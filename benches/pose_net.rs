//! Criterion bench of the pose network: the forward pass (batch 1, inference mode, Flex
//! backend) of the `cpu` preset (160×120 image, N = 2,048) and of the `paper` preset
//! (640×480, N = 12,800, FFB6D's widths; random weights), and the input preparation
//! (point draw, normals, features, index pyramids) of each, on a synthetic 640×480
//! frame (a textured plane with a box).
//!
//! `cargo bench --bench pose_net`; the per-stage timing of the whole `ra6d infer` is in
//! docs/benchmarks.md.

use burn::tensor::Device;
use criterion::{criterion_group, criterion_main, Criterion};
use ra6d::camera::Intrinsics;
use ra6d::image::{DepthMap, Image, ImageSize, RgbImage};
use ra6d::nn::config::PoseNetConfig;
use ra6d::nn::data::{self, View};
use ra6d::nn::net::PoseNet;

fn frame(cfg: &PoseNetConfig) -> (View, Intrinsics) {
    let size = ImageSize::new(640, 480);
    let k = Intrinsics::new(615.0, 615.0, 320.0, 240.0);
    let mut depth = Image::<u16, 1>::new(size);
    let mut rgb = RgbImage::new(size);
    for v in 0..480 {
        for u in 0..640 {
            let on_box = (260..380).contains(&u) && (180..300).contains(&v);
            depth.set(u, v, if on_box { 650 } else { 800 + (v as u16) / 8 });
            let c = [
                (u % 200) as u8,
                (v % 150) as u8,
                if on_box { 220 } else { 60 },
            ];
            rgb.pixel_mut(u, v).copy_from_slice(&c);
        }
    }
    let view = View {
        depth: DepthMap::new(depth, 1.0),
        image: data::network_image(&rgb, cfg.image_scale),
        attention: Some(ra6d::image::FloatMap::filled(
            data::network_size(size, cfg.image_scale),
            0.3,
        )),
    };
    (view, k)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("pose_net");
    g.sample_size(10);
    for cfg in [PoseNetConfig::cpu(), PoseNetConfig::paper()] {
        let dev = Device::flex();
        dev.seed(0);
        let net = PoseNet::new(&cfg, 10, 5, &dev);
        let (view, k) = frame(&cfg);
        let mut rng = data::rng_for(0, 0, 0);
        let px = data::choose_pixels(&view.depth, None, cfg.points, &mut rng).unwrap();
        g.bench_function(format!("{}/inputs", cfg.preset), |b| {
            b.iter(|| data::build_sample(&cfg, &view, &k, &px, &[], true, [0.0; 3]))
        });
        let sample = data::build_sample(&cfg, &view, &k, &px, &[], true, [0.0; 3]);
        g.bench_function(format!("{}/forward", cfg.preset), |b| {
            b.iter(|| {
                let out = net.forward(&data::batch(&[&sample], &dev));
                out.kp.into_data()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
