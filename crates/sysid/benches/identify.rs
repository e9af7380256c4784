//! Identification speed: `sysid::identify` (thrust-form cross-validation, the motor-lag scan, drag
//! and rotation) on the NanoBench training flights, reported per minute of flight (the issue's
//! budget: under 5 s per minute on one core), and the signal extraction (`Signals::from_log`:
//! resampling, lag estimation, differentiation) of the same logs.
//!
//! Run: `cargo bench -p sysid --bench identify`. The logs are read from `$NANOBENCH_DIR`, default
//! the repository's data/nanobench; without them the bench uses the slice in
//! crates/flightlog/tests/data (5.7 s of one flight) and says so.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use sysid::{FitOptions, SignalOptions, Signals, TRAIN_FLIGHTS, identify};

#[path = "../examples/common/mod.rs"]
mod common;

fn logs() -> (String, Vec<(String, flightlog::FlightLog)>) {
    let dir = std::env::var("NANOBENCH_DIR").map_or_else(|_| common::default_dir(), PathBuf::from);
    let read = |path: &PathBuf| {
        let file = std::fs::File::open(path).ok()?;
        flightlog::read(std::io::BufReader::new(file), &flightlog::ReadOptions::default()).ok()
    };
    let found: Option<Vec<_>> =
        TRAIN_FLIGHTS.iter().map(|n| read(&common::log_path(&dir, n)).map(|l| (n.to_string(), l))).collect();
    match found {
        Some(v) => (format!("the {} training flights in {}", v.len(), dir.display()), v),
        None => {
            let slice = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("../flightlog/tests/data/nanobench_B2_circle_medium_rep1_lines176-745.csv");
            let log = read(&slice).expect("the shipped slice reads");
            (format!("the shipped slice only ({} not found)", dir.display()), vec![("slice".into(), log)])
        }
    }
}

fn bench(c: &mut Criterion) {
    let (what, logs) = logs();
    let sopts = SignalOptions::default();
    let signals: Vec<Signals> =
        logs.iter().map(|(n, l)| Signals::from_log(n, l, &sopts).expect("signals")).collect();
    let minutes: f64 = signals.iter().map(|s| s.len() as f64 * s.dt_s).sum::<f64>() / 60.0;
    let fopts = FitOptions::default();
    // The per-minute figure the issue asks for, from one timed fit, before criterion's samples.
    let t0 = std::time::Instant::now();
    black_box(identify(&signals, &fopts).expect("identify"));
    let s = t0.elapsed().as_secs_f64();
    eprintln!(
        "identify on {what}: {minutes:.2} min of flight, {s:.3} s, {:.3} s per minute of flight",
        s / minutes
    );

    let mut g = c.benchmark_group("sysid");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    g.bench_function(format!("identify ({minutes:.2} min of flight)"), |b| {
        b.iter(|| black_box(identify(black_box(&signals), &fopts).expect("identify")))
    });
    g.bench_function(format!("signals from logs ({minutes:.2} min of flight)"), |b| {
        b.iter(|| {
            for (n, l) in &logs {
                black_box(Signals::from_log(n, l, &sopts).expect("signals"));
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
