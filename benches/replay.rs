//! Replay speed (`quadpinn simulate`): 600 s of the bundled demo schedule (its last row holds
//! after 4.5 s) from a hover, RK4 at 1 ms substeps and 200 Hz ticks: 600,000 plant steps and
//! 120,001 rows of trajectory CSV. The target: simulate + write the CSV at 2 million
//! plant steps per second or more (600 s of flight in under 0.3 s).
//!
//! `replay_600s`: the simulation alone; `replay_csv` (the rows formatted on a second thread while
//! the plant flies) into a `Vec` and, as `quadpinn simulate --out` does, into a file written
//! atomically (temporary file, fsync, rename); and the same one after the other on one thread
//! (`sequential_*`: the simulation, then `write_trajectory_csv`). `trajectory_csv`: the writing
//! alone, in rows per second.
//!
//! Run: `cargo bench --bench replay` (criterion prints plant steps/s as "elem/s").

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use experiments::replay::{save_replay_csv, save_trajectory_csv};
use flight::replay::{parse_rotor_csv, replay, replay_csv, write_trajectory_csv};
use quad_dynamics::{AnyIntegrator, Rk4, SimOptions, Vehicle};
use std::hint::black_box;
use std::time::Duration;

const DEMO: &str = include_str!("../configs/rotor-speeds/demo.csv");

fn replay_600s(c: &mut Criterion) {
    let vehicle = Vehicle::paper();
    let schedule = parse_rotor_csv(DEMO, "demo.csv").unwrap();
    // The integrator as `quadpinn simulate` picks it (`--integrator rk4`, the default).
    let integrator = AnyIntegrator::Rk4(Rk4);
    let opts = SimOptions { duration_s: 600.0, ..SimOptions::default() };
    let steps = (opts.duration_s / opts.substep_s).round() as u64;
    let fly = || replay(&vehicle, black_box(&schedule), &integrator, &opts).unwrap();
    assert_eq!(fly().samples.len(), opts.ticks() + 1);
    let dir = std::env::temp_dir().join(format!("quadpinn-bench-replay-{}", std::process::id()));
    let path = dir.join("trajectory.csv");

    let mut g = c.benchmark_group("replay_600s");
    g.sample_size(10).measurement_time(Duration::from_secs(8)).warm_up_time(Duration::from_secs(1));
    g.throughput(Throughput::Elements(steps));
    g.bench_function("simulate", |b| b.iter(|| black_box(fly().samples.len())));
    g.bench_function("replay_csv_vec", |b| {
        b.iter(|| {
            let mut out = Vec::new();
            let traj = replay_csv(&vehicle, black_box(&schedule), &integrator, &opts, &mut out).unwrap();
            black_box((traj.samples.len(), out.len()))
        })
    });
    g.bench_function("save_replay_csv_file", |b| {
        b.iter(|| {
            black_box(save_replay_csv(&path, &vehicle, black_box(&schedule), &integrator, &opts).unwrap())
        })
    });
    g.bench_function("sequential_write_sink", |b| {
        b.iter(|| write_trajectory_csv(std::io::sink(), &fly()).unwrap())
    });
    g.bench_function("sequential_write_vec", |b| {
        b.iter(|| {
            let traj = fly();
            let mut out = Vec::new();
            write_trajectory_csv(&mut out, &traj).unwrap();
            black_box(out.len())
        })
    });
    g.bench_function("sequential_save_file", |b| b.iter(|| save_trajectory_csv(&path, &fly()).unwrap()));
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);

    let traj = fly();
    let mut g = c.benchmark_group("trajectory_csv");
    g.sample_size(20);
    g.throughput(Throughput::Elements(traj.samples.len() as u64));
    g.bench_function("write_vec_120001_rows", |b| {
        b.iter(|| {
            let mut out = Vec::new();
            write_trajectory_csv(&mut out, black_box(&traj)).unwrap();
            black_box(out.len())
        })
    });
    // The formatting alone: 64 KiB chunks thrown away.
    g.bench_function("write_sink_120001_rows", |b| {
        b.iter(|| write_trajectory_csv(std::io::sink(), black_box(&traj)).unwrap())
    });
    g.finish();
}

criterion_group!(benches, replay_600s);
criterion_main!(benches);
