//! Trains the PINN of the spec on the star with the named options and Adam (1e-3 decaying
//! exponentially to 1e-4) and prints the plan's errors against the reference.
//!
//! Run: `cargo run --release -p experiments --example pinn_star -- [EPOCHS] [POINTS] [SEED]`
//! (defaults 10000 256 0).

use experiments::config::ExperimentConfig;
use experiments::pinn::{PinnOptions, build, plan_errors};
use experiments::trajectory::Path;
use fracgrad::{Adam, AdamConfig};
use pinn_core::{Schedule, TrainConfig, train};
use quad_dynamics::Vehicle;
use std::time::Instant;

fn main() {
    let args: Vec<usize> =
        std::env::args().skip(1).map(|a| a.parse().expect("EPOCHS POINTS SEED are integers")).collect();
    let epochs = args.first().copied().unwrap_or(10_000);
    let points = args.get(1).copied().unwrap_or(256);
    let seed = args.get(2).copied().unwrap_or(0) as u64;
    let vehicle = Vehicle::paper();
    let path = Path::new(&ExperimentConfig::star().trajectory).expect("valid star");
    let opts = PinnOptions { points, ..PinnOptions::tuned() };
    let mut pinn = build::<f32>(&vehicle, &path, &opts).expect("valid network");
    let adam = Adam::new(AdamConfig { lr: 1e-3, ..AdamConfig::default() }).expect("valid");
    let cfg = TrainConfig {
        epochs,
        schedule: Schedule::Exponential { final_factor: 0.1 },
        keep_best: true,
        ..TrainConfig::default()
    };
    let params = pinn.mlp().init(seed);
    let t0 = Instant::now();
    let out = train(&mut pinn, &adam, params, &cfg, |e, t| {
        if (e + 1) % 1000 == 0 {
            eprintln!("epoch {:>6}: loss {:.4e}  ({:.1} s)", e + 1, t.total, t0.elapsed().as_secs_f64());
        }
    });
    let wall = t0.elapsed().as_secs_f64();
    let err = plan_errors(&pinn, &out.params, &vehicle, &path, 0.005);
    println!(
        "{} epochs, N = {points}, seed {seed}: {} in {wall:.1} s; best loss {:.4e} at epoch {}; position MAE {:.3} cm (max {:.3} cm), roll/pitch MAE {:.2} mrad",
        epochs,
        out.stop,
        out.best.0,
        out.best.1,
        err.position_mae * 100.0,
        err.position_max * 100.0,
        err.attitude_mae * 1e3
    );
}
