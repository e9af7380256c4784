//! Flights of the star with the committed controller files: the figures the controllers issue
//! asks for, robustness, and FOPID at lambda = mu = 1 flying exactly as PID.

use control_pid::Cascade;
use experiments::config::ExperimentConfig;
use experiments::flight::{Flight, Perturbation, fly};
use experiments::trajectory::Path;
use quad_dynamics::Vehicle;

fn flight(controller: &str, p: Perturbation) -> Flight {
    let vehicle = Vehicle::paper();
    let cfg = ExperimentConfig::star();
    let path = Path::new(&cfg.trajectory).unwrap();
    let opts = cfg.sim.options();
    let cascade = Cascade::from_toml(controller, &vehicle, 1.0 / opts.tick_hz).unwrap();
    fly(&cascade, &vehicle, &path, &opts, p).unwrap()
}

const REFERENCE: &str = include_str!("../configs/controllers/pid-reference.toml");
const PID: &str = include_str!("../configs/controllers/pid-tuned.toml");
const PIDFF: &str = include_str!("../configs/controllers/pidff-tuned.toml");
const FOPID_START: &str = include_str!("../configs/controllers/fopid-start.toml");
const FOPID: &str = include_str!("../configs/controllers/fopid-tuned.toml");

fn mae(f: &Flight, axis: usize) -> f64 {
    f.metrics.axes[axis].mae
}

#[test]
fn reference_gains_fly_the_star_coarsely() {
    let f = flight(REFERENCE, Perturbation::default());
    assert_eq!(f.clipped_ticks, 0);
    assert!((0.10..0.20).contains(&mae(&f, 0)) && (0.10..0.20).contains(&mae(&f, 1)), "{:?}", f.metrics);
}

#[test]
fn tuned_pid_meets_its_targets_and_is_robust() {
    for p in [Perturbation::default(), Perturbation::ROBUSTNESS] {
        let f = flight(PID, p);
        assert_eq!(f.clipped_ticks, 0, "{p:?}");
        assert!(mae(&f, 0) <= 2e-2 && mae(&f, 1) <= 2e-2, "{p:?}: {:?}", f.metrics);
        assert!(mae(&f, 3) <= 1.5e-2 && mae(&f, 4) <= 1.5e-2, "{p:?}: {:?}", f.metrics);
        assert!(mae(&f, 2) <= 1e-3, "{p:?}: {:?}", f.metrics);
    }
}

#[test]
fn tuned_pid_ff_meets_its_targets_and_is_robust() {
    for p in [Perturbation::default(), Perturbation::ROBUSTNESS] {
        let f = flight(PIDFF, p);
        assert_eq!(f.clipped_ticks, 0, "{p:?}");
        assert!(mae(&f, 0) <= 5e-3 && mae(&f, 1) <= 5e-3, "{p:?}: {:?}", f.metrics);
        assert!(f.metrics.max_position_axis_error() <= 1e-2, "{p:?}: {:?}", f.metrics);
        assert!(mae(&f, 3) <= 1e-2 && mae(&f, 4) <= 1e-2, "{p:?}: {:?}", f.metrics);
    }
}

#[test]
fn fopid_of_order_one_flies_exactly_as_pid() {
    let (a, b) = (flight(PID, Perturbation::default()), flight(FOPID_START, Perturbation::default()));
    let worst = a
        .record
        .samples
        .iter()
        .zip(&b.record.samples)
        .map(|(x, y)| (x.state - y.state).abs().max())
        .fold(0.0, f64::max);
    assert!(worst <= 1e-12, "largest state difference {worst:e}");
}

#[test]
fn tuned_fopid_meets_the_pid_targets() {
    let f = flight(FOPID, Perturbation::ROBUSTNESS);
    assert_eq!(f.clipped_ticks, 0);
    assert!(mae(&f, 0) <= 2e-2 && mae(&f, 3) <= 1.5e-2, "{:?}", f.metrics);
}
