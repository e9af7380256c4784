//! The MPC's cost per tick (issue #22's speed goal: one core, nominal model, N = 20, median
//! <= 0.5 ms and p99 <= 2 ms per tick) and the star's real-time factor.
//!
//! The star is flown once by configs/controllers/mpc-start.toml in the ideal world; its recorded
//! states are then replayed tick by tick through a fresh controller (the same warm starts as in
//! the flight) and every `update` is timed alone. Printed: a table of the tick's median, p90,
//! p99 and largest time and the active-set iterations per tick for N = 10, 20 and 40, then a
//! criterion measurement of one tick at a mid-star state.
//!
//! Then the tick's cost on each model of the loop from logs to better flight (the nominal, the
//! identified vehicle file, the identified physics and the learned hybrid; `model_ticks`).
//!
//! Run: `cargo bench --bench mpc` (pin it to one core with `taskset -c 0` for the issue's
//! figure; the default build uses one thread: the MPC does not use rayon).

use std::hint::black_box;
use std::time::Instant;

#[path = "../tests/support/clarabel_qp.rs"]
mod clarabel_qp;

use control_pid::{Controller, Mpc, RawMpc};
use criterion::{Criterion, criterion_group, criterion_main};
use flight::config::ExperimentConfig;
use flight::trajectory::Path;
use flight::{Perturbation, fly};
use quad_dynamics::Vehicle;
use quad_dynamics::state::StateVector;

fn controller(steps: usize, vehicle: &Vehicle, dt: f64) -> Mpc {
    let mut raw = RawMpc::from_toml(control_pid::mpc::REFERENCE_MPC_TOML).unwrap();
    // The same horizon and RK4 substep length as the file.
    let horizon_s = raw.horizon.steps as f64 * raw.horizon.step_s;
    let substep_s = raw.horizon.step_s / raw.horizon.substeps as f64;
    raw.horizon.steps = steps;
    raw.horizon.step_s = horizon_s / steps as f64;
    raw.horizon.substeps = (raw.horizon.step_s / substep_s - 1e-9).ceil() as usize;
    Mpc::new(raw, vehicle, dt).unwrap()
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// The recorded tick states of the star flown by `mpc`, and the flight's wall time.
fn star_states(
    mpc: &Mpc,
    vehicle: &Vehicle,
    path: &Path,
    cfg: &ExperimentConfig,
) -> (Vec<(f64, StateVector)>, f64) {
    let opts = cfg.sim.options();
    let t0 = Instant::now();
    let f = fly(mpc, vehicle, path, &opts, Perturbation::default()).unwrap();
    let wall = t0.elapsed().as_secs_f64();
    assert!(f.crash.is_none(), "the benchmark flight crashed");
    (f.record.samples.iter().map(|s| (s.t, s.state)).collect(), wall)
}

fn ticks(c: &mut Criterion) {
    let vehicle = Vehicle::paper();
    let cfg = ExperimentConfig::star();
    let path = Path::new(&cfg.trajectory).unwrap();
    let dt = 1.0 / cfg.sim.tick_hz;
    println!(
        "| N | node s | substeps | ticks | median ms | p90 ms | p99 ms | max ms | QP iterations / tick | star flown in s | real-time factor |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let mut mid = None;
    for steps in [10, 20, 40] {
        let mpc = controller(steps, &vehicle, dt);
        let (states, wall) = star_states(&mpc, &vehicle, &path, &cfg);
        let mut s = mpc.init(&states[0].1);
        let mut times = Vec::with_capacity(states.len());
        for (t, x) in &states {
            let ahead = |a: f64| path.at(t + a);
            let t0 = Instant::now();
            black_box(mpc.update_ahead(&mut s, &ahead, black_box(x)));
            times.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        let iterations = s.stats.qp_iterations as f64 / s.stats.ticks as f64;
        times.sort_by(f64::total_cmp);
        println!(
            "| {steps} | {:.4} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {iterations:.2} | {wall:.2} | {:.1} |",
            mpc.raw().horizon.step_s,
            mpc.raw().horizon.substeps,
            times.len(),
            percentile(&times, 0.5),
            percentile(&times, 0.9),
            percentile(&times, 0.99),
            times.last().unwrap(),
            path.duration() / wall,
        );
        if steps == 20 {
            let k = states.len() / 2;
            let mut s = mpc.init(&states[0].1);
            for (t, x) in &states[..k] {
                mpc.update_ahead(&mut s, &|a| path.at(t + a), x);
            }
            mid = Some((mpc, s, states[k]));
        }
    }
    let (mpc, s, (t, x)) = mid.unwrap();
    qp_solvers(&mpc, &s, &path, t, &x);
    c.bench_function("mpc_tick_n20_mid_star", |b| {
        b.iter(|| {
            let mut s = s.clone();
            black_box(mpc.update_ahead(&mut s, &|a| path.at(t + a), black_box(&x)))
        })
    });
}

/// The median of `repeats` timed calls of `f`, ms.
fn median_ms(repeats: usize, mut f: impl FnMut()) -> f64 {
    let mut times: Vec<f64> = (0..repeats)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    percentile(&times, 0.5)
}

/// The tick's QP solved by the project's active-set method (cold, and warm from the working set
/// of the answer, as a flight's tick is) and by Clarabel: a mid-star QP (no bound active) and the
/// first QP of a 1.2 m step from hover (rotors at their limits).
fn qp_solvers(mpc: &Mpc, s: &control_pid::MpcState, path: &Path, t: f64, x: &StateVector) {
    let mid = mpc.next_qp(s, &|a| path.at(t + a), x);
    let hover =
        quad_dynamics::Quadcopter::new(Vehicle::paper()).hover_state(nalgebra::Vector3::new(0.0, 0.0, 1.0));
    let step =
        control_pid::FlatOutput { position: nalgebra::Vector3::new(1.0, -0.5, 1.5), ..Default::default() };
    let saturated = mpc.next_qp(&mpc.init(&hover), &|a| control_pid::mpc::extrapolate(&step, a), &hover);
    println!();
    println!(
        "| QP (4 N = 80 inputs) | solver | median ms | iterations | bounds active | objective | max abs difference from active-set |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for (name, qp) in [("mid-star tick", &mid), ("1.2 m step, first tick", &saturated)] {
        let cold = qp.solve(&[], 1000);
        assert!(cold.converged);
        let active = cold.working.iter().filter(|b| **b != control_pid::mpc::Bound::Free).count();
        let cold_ms = median_ms(200, || {
            black_box(qp.solve(&[], 1000));
        });
        let warm = qp.solve(&cold.working, 1000);
        let warm_ms = median_ms(200, || {
            black_box(qp.solve(&cold.working, 1000));
        });
        let (z, iterations) = clarabel_qp::solve(qp).expect("Clarabel solves the tick's QP");
        let clarabel_ms = median_ms(50, || {
            black_box(clarabel_qp::solve(qp));
        });
        let z = nalgebra::DVector::from_vec(z);
        let f = |z: &nalgebra::DVector<f64>| qp.objective(z);
        println!(
            "| {name} | active set, cold | {cold_ms:.4} | {} | {active} | {:.6e} | 0 |",
            cold.iterations,
            f(&cold.z)
        );
        println!(
            "| {name} | active set, warm | {warm_ms:.4} | {} | {active} | {:.6e} | {:.1e} |",
            warm.iterations,
            f(&warm.z),
            (&warm.z - &cold.z).amax()
        );
        println!(
            "| {name} | Clarabel 0.11 | {clarabel_ms:.4} | {iterations} | | {:.6e} | {:.1e} |",
            f(&z),
            (&z - &cold.z).amax()
        );
    }
    println!();
}

/// The tick's cost on each model of the loop from logs to better flight (configs/learned-mpc.toml:
/// its training logs flown and its models fitted into a scratch directory): mpc-start flies the
/// star on the true vehicle with the true state, and its ticks are replayed and timed as above.
fn model_ticks(_: &mut Criterion) {
    use experiments::learned::{
        LEARNED_MPC_TOML, LearnedConfig, LearnedOptions, LearnedStudy, logs_and_models,
    };
    let raw: quad_dynamics::params::RawVehicle =
        toml::from_str(quad_dynamics::params::PAPER_VEHICLE_TOML).unwrap();
    let study =
        LearnedStudy::new(LearnedConfig::from_toml(LEARNED_MPC_TOML).unwrap(), &raw, &|_| None).unwrap();
    let out = std::env::temp_dir().join(format!("quadpinn-bench-mpc-models-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let models =
        logs_and_models(&study, &LearnedOptions { jobs: 1, resume: false, out: out.clone() }, &|_| {})
            .expect("the loop's logs and models");
    let cfg = ExperimentConfig::star();
    let path = Path::new(&cfg.trajectory).unwrap();
    let opts = cfg.sim.options();
    let truth = &study.conditions()[0].conditions;
    println!("mpc-start on the true vehicle of configs/learned-mpc.toml (star, the true state), per model:");
    println!("| model | ticks | median ms | p90 ms | p99 ms | max ms | star flown in s | real-time factor |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    for (id, c) in study.build_controllers(&models).unwrap() {
        let control_pid::AnyController::Mpc(mpc) = c else { continue };
        if !matches!(&id, experiments::learned::LoopController::Mpc { file, .. } if file == "mpc-start") {
            continue;
        }
        let t0 = Instant::now();
        let f = flight::fly_in(&mpc, study.nominal(), &path, &opts, truth, 0).unwrap();
        let wall = t0.elapsed().as_secs_f64();
        let mut s = mpc.init(&f.record.samples[0].state);
        let mut times = Vec::with_capacity(f.record.samples.len());
        for sample in &f.record.samples {
            let t = sample.t;
            let t0 = Instant::now();
            black_box(mpc.update_ahead(&mut s, &|a| path.at(t + a), black_box(&sample.state)));
            times.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        times.sort_by(f64::total_cmp);
        println!(
            "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {wall:.2} | {:.1} |",
            id.name(),
            times.len(),
            percentile(&times, 0.5),
            percentile(&times, 0.9),
            percentile(&times, 0.99),
            times.last().unwrap(),
            path.duration() / wall,
        );
    }
    println!();
    let _ = std::fs::remove_dir_all(&out);
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(50);
    targets = ticks, model_ticks
}
criterion_main!(benches);
