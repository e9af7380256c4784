//! Closed-loop flight speed: the 25.2 s star flown by pid-realistic (the PID tuned with the EKF in
//! the loop, which flies every one of these to the end) in the ideal world, with the EKF on indoor
//! sensors in the loop, and with the EKF plus light Dryden turbulence (the realistic
//! condition of configs/star.toml). The target: a flight with sensors and EKF in the loop
//! at least 1,000x faster than real time on one core (25.2 s of flight in under 25 ms).
//!
//! Run: `cargo bench --bench flight` (criterion prints flown seconds per wall second as "elem/s").

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use flight::conditions::{Conditions, ConditionsConfig, EstimatorKind};
use flight::config::ExperimentConfig;
use flight::fly_in;
use flight::trajectory::Path;
use quad_dynamics::Vehicle;
use std::hint::black_box;

fn flight(c: &mut Criterion) {
    let vehicle = Vehicle::paper();
    let cfg = ExperimentConfig::star();
    let path = Path::new(&cfg.trajectory).unwrap();
    let opts = cfg.sim.options();
    let text = flight::controllers::bundled_controller("pid-realistic").unwrap();
    let pid = control_pid::Cascade::from_toml(text, &vehicle, 1.0 / opts.tick_hz).unwrap();
    let ekf = ConditionsConfig { estimator: EstimatorKind::Ekf, ..ConditionsConfig::default() };
    let worlds = [
        ("ideal", ConditionsConfig::default()),
        ("indoor_ekf", ekf),
        ("indoor_ekf_light_turbulence", cfg.conditions.clone()),
    ];
    let mut g = c.benchmark_group("star_flight");
    // Throughput in flown milliseconds: "elem/s" / 1000 is the real-time factor.
    g.throughput(Throughput::Elements((path.duration() * 1000.0).round() as u64));
    for (name, world) in worlds {
        let conditions = Conditions::new(world, &opts, &vehicle).unwrap();
        g.bench_function(name, |b| {
            b.iter(|| {
                let f = fly_in(&pid, &vehicle, &path, &opts, &conditions, black_box(1)).unwrap();
                assert!(f.crash.is_none(), "a benchmark flight crashed");
                black_box(f.metrics.axes[0].mae)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, flight);
criterion_main!(benches);
