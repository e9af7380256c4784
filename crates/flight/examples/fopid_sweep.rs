//! What the fractional orders and the memory of FOPID do on the star: the tuned FOPID file
//! (whose orders the tuning left at 1) with the velocity and rate derivative orders and the memory
//! changed one at a time, flown nominally, with 2 ms latency and 1.5x slower motors, and with 3 ms.
//!
//! Run: `cargo run --release -p experiments --example fopid_sweep`

use control_pid::{Cascade, RawCascade};
use flight::config::ExperimentConfig;
use flight::trajectory::Path;
use flight::{Perturbation, fly};
use quad_dynamics::Vehicle;

fn main() {
    let text = include_str!("../../../configs/controllers/fopid-tuned.toml");
    let base = RawCascade::from_toml(text).expect("the bundled file parses");
    let vehicle = Vehicle::paper();
    let cfg = ExperimentConfig::star();
    let path = Path::new(&cfg.trajectory).expect("valid star");
    let opts = cfg.sim.options();
    let perturbations = [
        ("nominal", Perturbation::default()),
        ("2 ms, 1.5x", Perturbation::ROBUSTNESS),
        ("3 ms, 1.5x", Perturbation::MARGIN),
    ];
    println!(
        "| velocity mu (x, y) | rate mu (p, q) | memory s | flight | MAE x m | MAE roll rad | clipped ticks |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    let cases = [
        (1.0, 1.0, 1.0),
        (0.9, 1.0, 1.0),
        (0.8, 1.0, 1.0),
        (1.1, 1.0, 1.0),
        (1.0, 0.9, 1.0),
        (1.0, 1.1, 1.0),
        (0.9, 0.9, 1.0),
        (0.9, 0.9, 0.2),
        (0.9, 0.9, 5.0),
    ];
    for (vmu, rmu, memory) in cases {
        let mut raw = base.clone();
        raw.velocity.mu = Some([vmu, vmu, 1.0]);
        raw.rate.mu = Some([rmu, rmu, 1.0]);
        raw.velocity.memory_s = Some(memory);
        raw.rate.memory_s = Some(memory);
        let cascade = Cascade::new(raw, &vehicle, 1.0 / opts.tick_hz).expect("valid orders");
        for (name, p) in perturbations {
            match fly(&cascade, &vehicle, &path, &opts, p) {
                Ok(f) => println!(
                    "| {vmu} | {rmu} | {memory} | {name} | {:.4e} | {:.4e} | {} |",
                    f.metrics.axes[0].mae, f.metrics.axes[3].mae, f.clipped_ticks
                ),
                Err(e) => println!("| {vmu} | {rmu} | {memory} | {name} | diverged: {e} | | |"),
            }
        }
    }
}
