//! Time to a star plan within a target accuracy: trains the PINN of the spec's tuned options on
//! the star with a recipe (Adam in f32, then optionally L-BFGS in f64), checks the plan's errors
//! every few epochs with the clock stopped, and prints the training time at which the plan first
//! met the target (position MAE at most 1 mm and roll/pitch MAE at most 4.5 mrad by default), as
//! one row of a Markdown table and one JSON line.
//!
//! Run (one core; `key=value` arguments, defaults shown):
//!
//!     RAYON_NUM_THREADS=1 cargo run --release -p flight --example time_to_accuracy -- \
//!         depth=6 width=128 points=256 adam=10000 lr=1e-3 lbfgs=0 memory=10 check=250 seed=0 \
//!         pos_mm=1 att_mrad=4.5 stop=1
//!
//! `adam` epochs of Adam decaying exponentially from `lr` to `lr / 10`, keeping the lowest-loss
//! weights; then `lbfgs` L-BFGS iterations in f64 from them; `check` is the number of epochs (or
//! L-BFGS evaluations) between checks; `stop=1` skips the L-BFGS stage when Adam already met the
//! target (the checks stop at the first success either way; the stage then runs to its end).
//! `ci/time-to-accuracy.sh` runs the recipes of docs/pinn.md beside the JAX reference.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use flight::config::{ExperimentConfig, RunOptimizer};
use flight::pinn::{PinnOptions, PlanErrors, build, plan_errors};
use flight::training::{optimizer, schedule};
use flight::trajectory::Path;
use pinn_core::{LbfgsConfig, TrainConfig, refine, train};
use quad_dynamics::Vehicle;

/// A clock that runs only while training.
struct Stopwatch {
    total: Duration,
    since: Option<Instant>,
}

impl Stopwatch {
    fn start() -> Self {
        Self { total: Duration::ZERO, since: Some(Instant::now()) }
    }
    fn pause(&mut self) {
        if let Some(s) = self.since.take() {
            self.total += s.elapsed();
        }
    }
    fn resume(&mut self) {
        self.since = Some(Instant::now());
    }
    fn seconds(&self) -> f64 {
        (self.total + self.since.map_or(Duration::ZERO, |s| s.elapsed())).as_secs_f64()
    }
}

fn main() {
    let args: HashMap<String, String> = std::env::args()
        .skip(1)
        .map(|a| {
            let (k, v) = a.split_once('=').unwrap_or_else(|| panic!("`{a}`: expected key=value"));
            (k.to_string(), v.to_string())
        })
        .collect();
    let get = |k: &str, d: f64| -> f64 {
        args.get(k).map_or(d, |v| v.parse().unwrap_or_else(|_| panic!("`{k}={v}`: expected a number")))
    };
    let (depth, width, points) =
        (get("depth", 6.0) as usize, get("width", 128.0) as usize, get("points", 256.0) as usize);
    let (adam_epochs, lr, lbfgs) =
        (get("adam", 10_000.0) as usize, get("lr", 1e-3), get("lbfgs", 0.0) as usize);
    let (memory, check, seed) =
        (get("memory", 10.0) as usize, get("check", 250.0) as usize, get("seed", 0.0) as u64);
    let (pos_target, att_target, stop_early) =
        (get("pos_mm", 1.0) * 1e-3, get("att_mrad", 4.5) * 1e-3, get("stop", 1.0) != 0.0);

    let vehicle = Vehicle::paper();
    let path = Path::new(&ExperimentConfig::star().trajectory).expect("valid star");
    let opts = PinnOptions { points, hidden: vec![width; depth], ..PinnOptions::tuned() };
    let mut pinn = build::<f32>(&vehicle, &path, &opts).expect("valid network");
    let eval64 = build::<f64>(&vehicle, &path, &opts).expect("valid network");
    let met = |e: &PlanErrors| e.position_mae <= pos_target && e.attitude_mae <= att_target;

    let mut clock = Stopwatch::start();
    let mut reached: Option<(f64, &str, usize, PlanErrors)> = None;
    let mut last = None;
    let adam = optimizer(RunOptimizer::Adam, lr, 1.5).expect("valid rate");
    let cfg = TrainConfig {
        epochs: adam_epochs,
        schedule: schedule(RunOptimizer::Adam),
        keep_best: true,
        ..TrainConfig::default()
    };
    let mut params = pinn.mlp().init::<f32>(seed);
    let mut adam_s = 0.0;
    if adam_epochs > 0 {
        let eval32 = pinn.clone();
        let mut best = f64::INFINITY;
        let out = train(&mut pinn, &adam, params, &cfg, |epoch, terms, p| {
            best = best.min(terms.total);
            // The weights after this epoch's step; checked when the loss before it was the best.
            if (epoch + 1) % check == 0 && reached.is_none() && terms.total <= best {
                clock.pause();
                let e = plan_errors(&eval32, p, &vehicle, &path, 0.005);
                if met(&e) {
                    reached = Some((clock.seconds(), "adam", epoch + 1, e));
                }
                clock.resume();
            }
        });
        adam_s = clock.seconds();
        params = out.params;
        clock.pause();
        let e = plan_errors(&pinn, &params, &vehicle, &path, 0.005);
        if reached.is_none() && met(&e) {
            reached = Some((adam_s, "adam", adam_epochs, e));
        }
        last = Some(e);
        clock.resume();
    }
    let mut lbfgs_evals = 0;
    if lbfgs > 0 && !(stop_early && reached.is_some()) {
        let mut pinn64 = build::<f64>(&vehicle, &path, &opts).expect("valid network");
        let init: Vec<f64> = params.iter().map(|&p| p as f64).collect();
        let mut best = f64::INFINITY;
        let lcfg = LbfgsConfig { iterations: lbfgs, memory, ..LbfgsConfig::default() };
        let out = refine(&mut pinn64, init, &lcfg, |n, loss, p| {
            best = best.min(loss);
            if n % check == 0 && reached.is_none() && loss <= best {
                clock.pause();
                let e = plan_errors(&eval64, p, &vehicle, &path, 0.005);
                if met(&e) {
                    reached = Some((clock.seconds(), "lbfgs", n, e));
                }
                clock.resume();
            }
        })
        .unwrap_or_else(|e| panic!("{e}"));
        lbfgs_evals = out.evaluations;
        clock.pause();
        let e = plan_errors(&eval64, &out.params, &vehicle, &path, 0.005);
        if reached.is_none() && met(&e) {
            reached = Some((clock.seconds(), "lbfgs", out.evaluations, e));
        }
        eprintln!(
            "L-BFGS: {} iterations, {} evaluations, loss {:.4e}, {}",
            out.iterations, out.evaluations, out.loss, out.stop
        );
        last = Some(e);
    }
    clock.pause();
    let total = clock.seconds();
    let last = last.expect("at least one stage");
    let recipe =
        format!("{depth}x{width} N={points} adam {adam_epochs} lr {lr:e} + lbfgs {lbfgs} (m {memory})");
    let hit = reached.map_or("not reached".to_string(), |(t, stage, k, _)| format!("{t:.2} s ({stage} {k})"));
    println!(
        "| {recipe} | seed {seed} | {hit} | {total:.2} s (adam {adam_s:.2} s, {lbfgs_evals} lbfgs evals) | {:.3} mm | {:.2} mrad |",
        last.position_mae * 1e3,
        last.attitude_mae * 1e3
    );
    println!(
        "{{\"recipe\":\"{recipe}\",\"seed\":{seed},\"reached_s\":{},\"reached_at\":{},\"total_s\":{total:.3},\"adam_s\":{adam_s:.3},\"lbfgs_evals\":{lbfgs_evals},\"pos_mae_mm\":{:.4},\"att_mae_mrad\":{:.3}}}",
        reached.map_or("null".to_string(), |r| format!("{:.3}", r.0)),
        reached.map_or("null".to_string(), |r| format!("{{\"stage\":\"{}\",\"k\":{}}}", r.1, r.2)),
        last.position_mae * 1e3,
        last.attitude_mae * 1e3
    );
}
