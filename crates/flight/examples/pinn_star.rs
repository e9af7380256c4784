//! Trains the PINN of the spec on the star with the named options and prints the plan's errors
//! against the reference. With Adam the rate decays exponentially from `LR` to `LR / 10`; the
//! other optimizers keep the paper's settings (momentum 0.99, order 1.5) at a constant `LR`.
//!
//! Then it flies the PINN controller (the cascade of configs/controllers/pid-tuned.toml around the
//! planned states, with the network's thrust, rates and torques as feedforward) and, beside it,
//! the tuned PID and PID+FF, and prints the flights' MAE per axis against the star.
//!
//! Run: `cargo run --release -p experiments --example pinn_star -- [EPOCHS] [POINTS] [SEED] [OPTIMIZER] [LR]`
//! (defaults 10000 256 0 adam 1e-3; OPTIMIZER one of adam, sgd, rlfgd, cfgd, glfgd).

use control_pid::Cascade;
use flight::config::ExperimentConfig;
use flight::config::RunOptimizer;
use flight::pinn::{PinnOptions, Plan, build, plan_errors};
use flight::training::{optimizer, schedule};
use flight::trajectory::Path;
use flight::{AXES, Flight, Perturbation, fly, fly_with};
use pinn_core::{TrainConfig, train};
use quad_dynamics::Vehicle;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let int =
        |i: usize, d: usize| args.get(i).map_or(d, |a| a.parse().expect("EPOCHS POINTS SEED are integers"));
    let (epochs, points, seed) = (int(0, 10_000), int(1, 256), int(2, 0) as u64);
    let name = args.get(3).map_or("adam", String::as_str);
    let lr: f64 = args.get(4).map_or(1e-3, |a| a.parse().expect("LR is a number"));
    let vehicle = Vehicle::paper();
    let path = Path::new(&ExperimentConfig::star().trajectory).expect("valid star");
    let opts = PinnOptions { points, ..PinnOptions::tuned() };
    let mut pinn = build::<f32>(&vehicle, &path, &opts).expect("valid network");
    let kind = RunOptimizer::from_name(name).unwrap_or_else(|| {
        panic!(
            "unknown optimizer `{name}`: expected one of {}",
            RunOptimizer::ALL.map(|o| o.name()).join(", ")
        )
    });
    let opt = optimizer(kind, lr, 1.5).unwrap_or_else(|e| panic!("{e}"));
    let schedule = schedule(kind);
    let cfg = TrainConfig { epochs, schedule, keep_best: true, ..TrainConfig::default() };
    let params = pinn.mlp().init(seed);
    let t0 = Instant::now();
    let out = train(&mut pinn, &opt, params, &cfg, |e, t, _| {
        if (e + 1) % 1000 == 0 {
            eprintln!("epoch {:>6}: loss {:.4e}  ({:.1} s)", e + 1, t.total, t0.elapsed().as_secs_f64());
        }
    });
    let wall = t0.elapsed().as_secs_f64();
    let err = plan_errors(&pinn, &out.params, &vehicle, &path, 0.005);
    println!(
        "{name} at lr {lr:e}, {epochs} epochs, N = {points}, seed {seed}: {} in {wall:.1} s; best loss {:.4e} at epoch {}; position MAE {:.3} cm (max {:.3} cm), roll/pitch MAE {:.2} mrad",
        out.stop,
        out.best.0,
        out.best.1,
        err.position_mae * 100.0,
        err.position_max * 100.0,
        err.attitude_mae * 1e3
    );

    let cfg = ExperimentConfig::star();
    let opts = cfg.sim.options();
    let dt = 1.0 / opts.tick_hz;
    let pid = Cascade::from_toml(include_str!("../../../configs/controllers/pid-tuned.toml"), &vehicle, dt)
        .expect("valid");
    let pidff =
        Cascade::from_toml(include_str!("../../../configs/controllers/pidff-tuned.toml"), &vehicle, dt)
            .expect("valid");
    let plan = Plan::sample(&pinn, &out.params, &vehicle, &path, opts.tick_hz);
    let show = |name: &str, f: &Flight| {
        let m: Vec<String> = f.metrics.axes.iter().map(|a| format!("{:.3e}", a.mae)).collect();
        println!("| {name} | {} | {} |", m.join(" | "), f.clipped_ticks);
    };
    println!("| flight | {} | clipped ticks |", AXES.map(|a| format!("MAE {a}")).join(" | "));
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    let p = Perturbation::default();
    match fly_with(&pid, &vehicle, &path, &opts, p, |t| plan.guide(t)) {
        Ok(f) => show(&format!("PINN ({name}) + pid-tuned cascade"), &f),
        Err(e) => println!("| PINN ({name}) | diverged: {e} |"),
    }
    show("pid-tuned", &fly(&pid, &vehicle, &path, &opts, p).expect("flies"));
    show("pidff-tuned", &fly(&pidff, &vehicle, &path, &opts, p).expect("flies"));
}
