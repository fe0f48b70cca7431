//! Criterion bench of the per-pixel Spearman of `ra6d correlate` (counting-sort error
//! ranks, radix-sorted attention, one scan). With `RA6D_SPEARMAN_ARRAYS=DIR` it reads the
//! arrays written by `benches/reference/spearman_vs_scipy.py` (att.f32, err.u16) and prints ρ, so
//! that the result and the time can be compared with scipy's on the same data; without
//! it, 10 M synthetic samples.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use ra6d::stats::rank::{pack, spearman_samples, Sample};

fn load() -> (Vec<f32>, Vec<u16>) {
    if let Some(dir) = std::env::var_os("RA6D_SPEARMAN_ARRAYS") {
        let dir = std::path::PathBuf::from(dir);
        let a = std::fs::read(dir.join("att.f32")).expect("att.f32");
        let e = std::fs::read(dir.join("err.u16")).expect("err.u16");
        let att = a
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let err = e
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect();
        return (att, err);
    }
    let n = 10_000_000u64;
    let att = (0..n)
        .map(|i| (ra6d::synth::noise::hash(1, &[i]) % 4096) as f32 / 4095.0)
        .collect();
    let err = (0..n)
        .map(|i| (ra6d::synth::noise::hash(2, &[i]) % 600) as u16)
        .collect();
    (att, err)
}

fn bench(c: &mut Criterion) {
    let (att, err) = load();
    let n = att.len();
    let samples: Vec<u64> = att
        .iter()
        .zip(&err)
        .map(|(a, e)| {
            pack(&Sample {
                attention: *a,
                error: *e,
                frame: 0,
            })
        })
        .collect();
    let (rho, _) = spearman_samples(samples.clone(), 1);
    eprintln!("{n} samples: spearman = {rho:?}");
    let mut g = c.benchmark_group("spearman");
    g.sample_size(10);
    g.throughput(Throughput::Elements(n as u64));
    g.bench_with_input(BenchmarkId::new("counting+radix", n), &samples, |b, s| {
        b.iter(|| spearman_samples(s.clone(), 1))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
