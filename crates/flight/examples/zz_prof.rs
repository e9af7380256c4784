use std::sync::atomic::AtomicBool;
use std::time::Instant;
use flight::config::{ExperimentConfig, RunOptimizer};
use flight::pinn::PinnOptions;
use flight::training::{Training, train_pinn};
use flight::trajectory::Path;
use pinn_core::{Activation, Schedule};
use quad_dynamics::Vehicle;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args.get(1).map_or(0, |s| s.parse().unwrap());
    let opt = match args.get(2).map_or("cfgd", |s| s.as_str()) { "adam" => RunOptimizer::Adam, "sgd" => RunOptimizer::Sgd, "rlfgd" => RunOptimizer::Rlfgd, "glfgd" => RunOptimizer::Glfgd, _ => RunOptimizer::Cfgd };
    let lr: f64 = args.get(3).map_or(3.1622776601683795e-05, |s| s.parse().unwrap());
    let epochs: usize = args.get(4).map_or(10000, |s| s.parse().unwrap());
    let cfg: ExperimentConfig = toml::from_str(include_str!("../../../configs/ablation.toml").split("[grid]").next().unwrap()).unwrap();
    let path = Path::new(&cfg.trajectory).unwrap();
    let v = Vehicle::paper();
    let mut r = cfg.run.clone(); r.epochs = epochs;
    let opts = PinnOptions { hidden: vec![128; 4], activation: Activation::Sigmoid, points: r.points, ..PinnOptions::tuned() };
    let t = Training { schedule: Schedule::Constant, ..Training::tuned(opt, lr, &r, seed) };
    let t0 = Instant::now();
    let mut last = Instant::now();
    let stop = AtomicBool::new(false);
    let out = train_pinn(&v, &path, &opts, &t, &stop, &mut |e, loss| {
        if e % 500 == 0 { eprintln!("epoch {e}: loss {loss:.4e}, {:.2} ms/epoch", last.elapsed().as_secs_f64() * 2.0); last = Instant::now(); }
    }).unwrap();
    eprintln!("total {:.1} s, stop {}, backoffs {:?}", t0.elapsed().as_secs_f64(), out.first.stop, out.first.backoffs.iter().map(|b| b.epoch).collect::<Vec<_>>());
    let sim = cfg.sim.options();
    let cascade = flight::controllers::resolve_cascade("pid-tuned", &v, 1.0 / sim.tick_hz, &|_| None).unwrap();
    let t1 = Instant::now();
    let plan = flight::pinn::Plan::sample(&out.pinn, &out.first.params, &v, &path, sim.tick_hz);
    let pe = flight::pinn::plan_errors(&out.pinn, &out.first.params, &v, &path, 1.0 / sim.tick_hz);
    eprintln!("plan {:.2} s; plan errors pos {:.3e} motion {:.3}", t1.elapsed().as_secs_f64(), pe.position_mae, pe.motion_ratio);
    let c = flight::pinn::PinnController { plan, cascade };
    let t2 = Instant::now();
    let f = flight::fly_controller_in(&c, &v, &path, &sim, &Default::default(), seed);
    match f {
        Ok(f) => eprintln!("flight {:.2} s; mae x {:.3e}, crash {:?}, evals {}", t2.elapsed().as_secs_f64(), f.metrics.axes[0].mae, f.crash, f.record.stats.evaluations),
        Err(e) => eprintln!("flight {:.2} s: {e}", t2.elapsed().as_secs_f64()),
    }
}
