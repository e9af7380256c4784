//! One step of each optimizer on 1e5 and 1e6 parameters, next to a STREAM-style triad that
//! measures the memory bandwidth the steps are bounded by (at the same sizes, and at 1e7
//! elements for main memory).
//!
//! Run: `cargo bench -p fracgrad --bench optimizers`. Criterion's "thrpt" is in bytes per second,
//! counting each array element read or written once per step (the gradient is read twice: the
//! finiteness scan, then the update):
//! SGD, RLFGD, GLFGD with momentum: 6 accesses per parameter; CFGD and Adam: 8; triad: 3.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use fracgrad::{
    Adam, AdamConfig, AnyOptimizer, FracConfig, FracGd, FracKind, Optimizer, Real, Sgd, SgdConfig,
};
use std::hint::black_box;
use std::time::Duration;

fn optimizers() -> Vec<(AnyOptimizer, u64)> {
    let frac =
        |kind| AnyOptimizer::Frac(FracGd::new(FracConfig { lr: 1e-6, ..FracConfig::of_kind(kind) }).unwrap());
    vec![
        (
            AnyOptimizer::Sgd(
                Sgd::new(SgdConfig { lr: 1e-6, momentum: 0.99, ..SgdConfig::default() }).unwrap(),
            ),
            6,
        ),
        (AnyOptimizer::Adam(Adam::new(AdamConfig { lr: 1e-6, ..AdamConfig::default() }).unwrap()), 8),
        (frac(FracKind::RiemannLiouville), 6),
        (frac(FracKind::Caputo), 8),
        (frac(FracKind::GrunwaldLetnikov), 6),
    ]
}

fn bench_precision<F: Real>(c: &mut Criterion, label: &str) {
    let mut g = c.benchmark_group(format!("step_{label}"));
    g.measurement_time(Duration::from_secs(2)).warm_up_time(Duration::from_millis(500));
    let bytes = std::mem::size_of::<F>() as u64;
    for n in [100_000usize, 1_000_000] {
        let mut params: Vec<F> = (0..n).map(|i| F::of(((i % 97) as f64 - 48.0) * 0.01)).collect();
        let grad: Vec<F> = (0..n).map(|i| F::of(((i % 89) as f64 - 44.0) * 1e-3)).collect();
        for (opt, accesses) in optimizers() {
            let mut state = opt.init(n);
            g.throughput(Throughput::Bytes(accesses * bytes * n as u64));
            g.bench_function(BenchmarkId::new(opt.name(), n), |b| {
                b.iter(|| opt.step(1e-6, black_box(&mut params), black_box(&grad), &mut state).unwrap())
            });
        }
        triad::<F>(&mut g, n);
    }
    // Main-memory bandwidth: a working set far beyond the caches.
    triad::<F>(&mut g, 10_000_000);
    g.finish();
}

/// STREAM triad `a = b + s c` on `n` elements.
fn triad<F: Real>(g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>, n: usize) {
    let (mut a, bv, cv) = (vec![F::zero(); n], vec![F::one(); n], vec![F::of(0.25); n]);
    let s = F::of(0.5);
    g.throughput(Throughput::Bytes(3 * std::mem::size_of::<F>() as u64 * n as u64));
    g.bench_function(BenchmarkId::new("triad", n), |b| {
        b.iter(|| {
            for ((x, y), z) in a.iter_mut().zip(&bv).zip(&cv) {
                *x = *y + s * *z;
            }
            black_box(&mut a);
        })
    });
}

fn benches(c: &mut Criterion) {
    bench_precision::<f32>(c, "f32");
    bench_precision::<f64>(c, "f64");
}

criterion_group!(group, benches);
criterion_main!(group);
