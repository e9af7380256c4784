//! Flights of the star with the committed controller files: the figures the controllers issue
//! asks for, robustness, FOPID at lambda = mu = 1 flying exactly as PID, and the SE(3) and LQR
//! controllers in the ideal world and on the EKF's estimate.

use control_pid::AnyController;
use flight::conditions::Conditions;
use flight::config::ExperimentConfig;
use flight::trajectory::Path;
use flight::{Flight, Perturbation, fly_in};
use quad_dynamics::Vehicle;

fn flight(controller: &str, p: Perturbation) -> Flight {
    flight_in(controller, &p.into(), 0)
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

/// A flight of any controller file (a cascade, SE(3) or LQR) under `conditions` with `seed`.
fn flight_in(controller: &str, conditions: &Conditions, seed: u64) -> Flight {
    let vehicle = Vehicle::paper();
    let cfg = ExperimentConfig::star();
    let path = Path::new(&cfg.trajectory).unwrap();
    let opts = cfg.sim.options();
    let c = AnyController::from_toml(controller, &vehicle, 1.0 / opts.tick_hz).unwrap();
    fly_in(&c, &vehicle, &path, &opts, conditions, seed).unwrap()
}

const SE3: &str = include_str!("../configs/controllers/se3-tuned.toml");
const LQR: &str = include_str!("../configs/controllers/lqr-tuned.toml");
const SE3_REALISTIC: &str = include_str!("../configs/controllers/se3-realistic.toml");
const LQR_REALISTIC: &str = include_str!("../configs/controllers/lqr-realistic.toml");

#[test]
fn tuned_se3_and_lqr_fly_the_star_within_their_bounds() {
    // docs/controllers.md: nominal x, y MAE 0.24 mm (SE(3)) and 0.48 mm (LQR), roll and pitch
    // 0.9-1.0 mrad; with 2 ms and 1.5x slower motors the attitude errors grow most (SE(3) roll 7.9
    // mrad: `quadpinn fly --controller configs/controllers/se3-tuned.toml --latency-s 0.002
    // --motor-slowdown 1.5`).
    for (name, file, pos) in [("se3-tuned", SE3, 1e-3), ("lqr-tuned", LQR, 1.5e-3)] {
        for (p, att) in [(Perturbation::default(), 2e-3), (Perturbation::ROBUSTNESS, 1.2e-2)] {
            let f = flight_in(file, &p.into(), 0);
            assert_eq!(f.clipped_ticks, 0, "{name} {p:?}");
            assert!(mae(&f, 0) <= pos && mae(&f, 1) <= pos, "{name} {p:?}: {:?}", f.metrics);
            assert!(mae(&f, 2) <= 2e-4, "{name} {p:?}: {:?}", f.metrics);
            assert!(mae(&f, 3) <= att && mae(&f, 4) <= att, "{name} {p:?}: {:?}", f.metrics);
        }
    }
}

#[test]
fn realistic_se3_and_lqr_fly_on_the_ekf_estimate_within_their_bounds() {
    // The star config's [conditions] (motion capture + IMU into the EKF, light Dryden turbulence),
    // seeds 2 and 3 (the tuning flew 0 and 1): measured x, y MAE 1.0-1.8 cm, roll and pitch
    // 26-42 mrad (pidff-realistic: 1.6-2.6 cm, 28-41 mrad) with `quadpinn fly --controller FILE
    // --config-conditions --seed 2` (and 3). docs/robustness.md has 20 seeds.
    let vehicle = Vehicle::paper();
    let cfg = ExperimentConfig::star();
    let world = Conditions::new(cfg.conditions.clone(), &cfg.sim.options(), &vehicle).unwrap();
    for (name, file) in [("se3-realistic", SE3_REALISTIC), ("lqr-realistic", LQR_REALISTIC)] {
        for seed in [2, 3] {
            let f = flight_in(file, &world, seed);
            assert!(f.crash.is_none(), "{name} seed {seed}: {:?}", f.crash);
            assert!(mae(&f, 0) <= 3e-2 && mae(&f, 1) <= 3e-2, "{name} seed {seed}: {:?}", f.metrics);
            assert!(mae(&f, 3) <= 6e-2 && mae(&f, 4) <= 6e-2, "{name} seed {seed}: {:?}", f.metrics);
        }
    }
}

const MPC: &str = include_str!("../configs/controllers/mpc-start.toml");
const MPC_REALISTIC: &str = include_str!("../configs/controllers/mpc-realistic.toml");

fn realistic() -> Conditions {
    let vehicle = Vehicle::paper();
    let cfg = ExperimentConfig::star();
    Conditions::new(cfg.conditions.clone(), &cfg.sim.options(), &vehicle).unwrap()
}

#[test]
fn the_mpc_flies_the_star_within_twice_pid_ff_and_with_motors_twice_slower() {
    let (mpc, pidff) = (flight(MPC, Perturbation::default()), flight(PIDFF, Perturbation::default()));
    let position = |f: &Flight| (0..3).map(|i| mae(f, i)).sum::<f64>() / 3.0;
    assert!(mpc.crash.is_none() && mpc.clipped_ticks == 0, "{:?}", mpc.crash);
    assert!(
        position(&mpc) <= 2.0 * position(&pidff),
        "{} against PID+FF {}",
        position(&mpc),
        position(&pidff)
    );
    // Its model has the motors: twice slower motors are a model error it flies through (the LQR,
    // whose design has none, crashes: docs/robustness.md).
    let slow = flight(MPC, Perturbation { motor_slowdown: 2.0, ..Perturbation::default() });
    assert!(slow.crash.is_none(), "{:?}", slow.crash);
    assert!(position(&slow) < 2e-3, "{:?}", slow.metrics);
}

#[test]
fn the_offset_free_mpc_flies_on_the_ekf_in_turbulence_and_the_same_seed_gives_the_same_flight() {
    let conditions = realistic();
    let a = flight_in(MPC_REALISTIC, &conditions, 3);
    assert!(a.crash.is_none(), "{:?}", a.crash);
    assert!(mae(&a, 0) < 0.02 && mae(&a, 1) < 0.02 && mae(&a, 2) < 0.01, "{:?}", a.metrics);
    let b = flight_in(MPC_REALISTIC, &conditions, 3);
    assert_eq!(a.record.samples, b.record.samples, "the same seed, the same flight");
}

const MPC_OFFSET_FREE: &str = include_str!("../configs/controllers/mpc-offset-free.toml");

#[test]
fn the_whole_offset_estimate_removes_static_model_errors() {
    // Mass +20 %, the centre of mass 1 cm forward and one motor at 85 %, the true state: the
    // acceleration offset alone leaves the torque bias and the thrust-gain error (7.8 cm); with
    // the angular offset and the thrust gain the MPC tracks below the LQR tuned for the EKF, whose
    // integrators take these errors out.
    let cfg = ExperimentConfig::star();
    let conditions = flight::conditions::ConditionsConfig {
        mismatch: flight::conditions::MismatchConfig {
            mass_factor: 1.2,
            com_offset_m: [0.01, 0.0, 0.0],
            motor_efficiency: [0.85, 1.0, 1.0, 1.0],
            ..Default::default()
        },
        ..Default::default()
    };
    let conditions = Conditions::new(conditions, &cfg.sim.options(), &Vehicle::paper()).unwrap();
    let position = |f: &Flight| (0..3).map(|i| mae(f, i)).sum::<f64>() / 3.0;
    let (plain, whole, lqr) = (
        flight_in(MPC_REALISTIC, &conditions, 0),
        flight_in(MPC_OFFSET_FREE, &conditions, 0),
        flight_in(LQR_REALISTIC, &conditions, 0),
    );
    let (p, w, l) = (position(&plain), position(&whole), position(&lqr));
    println!("position MAE: mpc-realistic {p:.4e}, mpc-offset-free {w:.4e}, lqr-realistic {l:.4e} m");
    assert!(whole.crash.is_none() && w < 1e-3 && w < 0.05 * p && w < l, "{w} against {p} and {l}");
}
