//! Adam in the grid's tuned cells: its fixed schedule (1e-3 decaying exponentially to 1e-4)
//! against the rate the stability sweep would give it, as the grid runs the other optimizers (the
//! largest stable rate of the sweep, constant, the lowest-loss weights). The tuned tanh 6 x 128
//! cell at N = 256, 10,000 epochs, flown in the tuned PID cascade.
//!
//! Run: `cargo run --release -p experiments --example adam_sweep -- [SEEDS...]` (default 0 1 2;
//! the runs go side by side on rayon's pool).

use experiments::bench::Bench;
use flight::conditions::Conditions;
use flight::config::prepare;
use flight::config::{ExperimentConfig, RunOptimizer};
use flight::pinn::PinnOptions;
use flight::training::{SweepSettings, Training, sweep};
use pinn_core::Schedule;
use quad_dynamics::Vehicle;
use rayon::prelude::*;

fn main() {
    let seeds: Vec<u64> = std::env::args().skip(1).map(|a| a.parse().expect("seeds are integers")).collect();
    let seeds = if seeds.is_empty() { vec![0, 1, 2] } else { seeds };
    let vehicle = Vehicle::paper();
    let cfg: ExperimentConfig =
        toml::from_str(experiments::grid::ABLATION_TOML.split("[grid]").next().expect("a [run] section"))
            .expect("the ablation file's trajectory, sim and run");
    let prepared = prepare(&cfg, &vehicle, &|_| None).expect("valid");
    let (sim, ideal) = (cfg.sim.options(), Conditions::default());
    let bench = Bench {
        vehicle: &vehicle,
        path: &prepared.path,
        sim: &sim,
        pinn_cascade: &prepared.pinn_cascade,
        conditions: &ideal,
    };
    let r = &cfg.run;
    let opts = PinnOptions { hidden: vec![128; 6], points: r.points, ..PinnOptions::tuned() };
    let sweep = sweep(
        &vehicle,
        &prepared.path,
        &opts,
        RunOptimizer::Adam,
        r.frac_order,
        r.seed,
        &SweepSettings::of(r),
    )
    .expect("sweep");
    for p in &sweep.points {
        println!(
            "sweep lr {:.1e}: {} ({} -> {:.4e})",
            p.lr,
            if p.stable() { "stable" } else { "unstable" },
            p.losses.0,
            p.losses.1
        );
    }
    let swept = sweep.largest_stable.expect("Adam has a stable rate");
    let fixed = Training::tuned(RunOptimizer::Adam, r.adam_lr, r, 0);
    let variants = [
        (format!("fixed schedule {:.0e} -> {:.0e}", r.adam_lr, r.adam_lr / 10.0), fixed),
        (
            format!("swept rate {swept:.1e}, constant"),
            Training { lr: swept, schedule: Schedule::Constant, ..fixed },
        ),
    ];
    let jobs: Vec<(usize, u64)> =
        (0..variants.len()).flat_map(|v| seeds.iter().map(move |&s| (v, s))).collect();
    let rows: Vec<String> = jobs
        .par_iter()
        .map(|&(v, seed)| {
            let (name, t) = &variants[v];
            let row = bench.pinn(&opts, &Training { seed, ..*t }, &mut |_, _| {}).expect("a row");
            let m = row.metrics.as_ref().map(|m| m.axes.map(|a| a.mae));
            let plan = row.plan.expect("trained");
            format!(
                "| {name} | {seed} | {} | {:.4e} | {:.3} | {:.2} | {} | {} | {:.1} |",
                row.status,
                row.best_loss.map_or(f64::NAN, |b| b.0),
                plan.position_mae * 1e3,
                plan.attitude_mae * 1e3,
                m.map_or("-".into(), |m| format!("{:.4}", m[0] * 100.0)),
                m.map_or("-".into(), |m| format!("{:.4}", m[3] * 100.0)),
                row.timing.train_s
            )
        })
        .collect();
    println!(
        "\n| Adam | seed | status | best loss | plan position MAE (mm) | plan roll/pitch MAE (mrad) | flight x MAE (x1e-2 m) | flight roll MAE (x1e-2 rad) | train s |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for row in rows {
        println!("{row}");
    }
}
