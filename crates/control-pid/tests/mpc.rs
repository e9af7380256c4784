//! The MPC: hover is an equilibrium, the QP is solved, the prediction is the plant's integration,
//! a hopeless start does not panic, a flight along a step converges.

use control_pid::mpc::{REFERENCE_MPC_TOML, extrapolate};
use control_pid::{Controller, FlatOutput, Mpc};
use nalgebra::Vector3;
use quad_dynamics::integrate::{Integrator, IntegratorMemory, Rk4};
use quad_dynamics::state::{QuadState, StateVector, idx};
use quad_dynamics::{Quadcopter, Vehicle, Wind};

const DT: f64 = 0.005;

fn setup() -> (Vehicle, Mpc, Quadcopter) {
    let vehicle = Vehicle::paper();
    let mpc = Mpc::from_toml(REFERENCE_MPC_TOML, &vehicle, DT).unwrap();
    (vehicle.clone(), mpc, Quadcopter::new(vehicle))
}

fn at(p: [f64; 3]) -> FlatOutput {
    FlatOutput { position: Vector3::from(p), ..FlatOutput::default() }
}

/// Flies `ticks` ticks on the plant (RK4 at 1 ms, no latency); the final state.
fn fly(
    mpc: &Mpc,
    plant: &Quadcopter,
    x0: StateVector,
    r: &FlatOutput,
    ticks: usize,
) -> (StateVector, control_pid::MpcState) {
    let mut s = mpc.init(&x0);
    let mut x = x0;
    let mut memory = IntegratorMemory::default();
    for _ in 0..ticks {
        let u = mpc.update(&mut s, r, &x).rotor_speeds;
        for _ in 0..5 {
            x = Rk4.advance(plant, 0.0, &x, 0.001, &u, &Wind::None, &mut memory).unwrap();
        }
    }
    (x, s)
}

#[test]
fn hover_is_an_equilibrium() {
    let (vehicle, mpc, plant) = setup();
    let x0 = plant.hover_state(Vector3::new(0.5, -1.0, 1.5));
    let r = at([0.5, -1.0, 1.5]);
    let mut s = mpc.init(&x0);
    for _ in 0..5 {
        let cmd = mpc.update(&mut s, &r, &x0);
        for w in cmd.rotor_speeds {
            assert!((w - vehicle.hover_speed()).abs() < 1e-6, "{w} against {}", vehicle.hover_speed());
        }
        assert!(!cmd.clipped);
    }
    assert_eq!(s.stats.fallbacks, 0);
    assert_eq!(s.stats.qp_iterations, 5, "one factorisation per tick at an equilibrium");
}

#[test]
fn the_qp_is_solved_to_its_kkt_conditions() {
    let (_, mpc, plant) = setup();
    let x0 = plant.hover_state(Vector3::new(0.0, 0.0, 1.0));
    let r = at([0.8, -0.5, 1.4]);
    let s = mpc.init(&x0);
    let qp = mpc.next_qp(&s, &|tau| extrapolate(&r, tau), &x0);
    assert_eq!(qp.len(), 4 * mpc.steps());
    let sol = qp.solve(&[], 1000);
    assert!(sol.converged);
    let scale = qp.g.amax();
    assert!(qp.kkt_residual(&sol.z) < 1e-9 * scale.max(1.0), "{}", qp.kkt_residual(&sol.z));
    assert!(
        sol.working.iter().any(|b| *b != control_pid::mpc::Bound::Free),
        "a step this size saturates a rotor"
    );
    // Any feasible perturbation costs more.
    let f = qp.objective(&sol.z);
    for i in 0..qp.len() {
        for d in [-1.0, 1.0] {
            let mut z = sol.z.clone();
            z[i] = (z[i] + d).clamp(qp.lb[i], qp.ub[i]);
            assert!(qp.objective(&z) >= f - 1e-9 * f.abs());
        }
    }
}

#[test]
fn the_prediction_is_the_plants_integration() {
    let (vehicle, mpc, plant) = setup();
    let mut x0 = QuadState::at_rest(Vector3::new(0.0, 0.0, 1.0), vehicle.hover_speed()).to_vector();
    x0[idx::VEL] = 0.7;
    x0[idx::EULER + 1] = 0.2;
    x0[idx::OMEGA] = -0.4;
    let w = vehicle.hover_speed();
    let inputs: Vec<[f64; 4]> =
        (0..mpc.steps()).map(|k| [w + 30.0, w - 20.0 * (k % 3) as f64, w, w + 5.0]).collect();
    let predicted = mpc.predict(&x0, &inputs, &control_pid::mpc::Offset::default());
    let stepper = mpc.stepper();
    let h = stepper.step_s / stepper.substeps as f64;
    let (mut x, mut fine) = (x0, x0);
    let mut memory = IntegratorMemory::default();
    let mut worst = (0.0f64, 0.0f64);
    for (k, u) in inputs.iter().enumerate() {
        for _ in 0..stepper.substeps {
            x = Rk4.advance(&plant, 0.0, &x, h, u, &Wind::None, &mut memory).unwrap();
        }
        for _ in 0..25 {
            fine =
                Rk4.advance(&plant, 0.0, &fine, stepper.step_s / 25.0, u, &Wind::None, &mut memory).unwrap();
        }
        let same = (predicted[k + 1] - x).amax();
        assert!(same < 1e-9, "node {}: {same}", k + 1);
        let d = predicted[k + 1] - fine;
        worst.0 = worst.0.max(d.fixed_rows::<3>(idx::POS).amax());
        worst.1 = worst.1.max(d.fixed_rows::<3>(idx::EULER).amax());
    }
    // The bundled file's substep (one RK4 step of 25 ms) against a 25x finer integration over the
    // 0.5 s horizon, with commands that jump by up to 40 rad/s between nodes: 0.77 mm and 3.8 mrad.
    eprintln!("prediction against a 25x finer integration: {:.2e} m, {:.2e} rad", worst.0, worst.1);
    assert!(worst.0 < 2e-3 && worst.1 < 6e-3, "{worst:?}");
}

#[test]
fn a_hopeless_start_does_not_panic_and_commands_speeds_in_range() {
    let (vehicle, mpc, _) = setup();
    let mut x = QuadState::at_rest(Vector3::new(40.0, -30.0, 0.2), 0.0).to_vector();
    x[idx::EULER] = 1.4;
    x[idx::EULER + 1] = -1.2;
    x[idx::OMEGA + 2] = 25.0;
    x[idx::VEL + 2] = -12.0;
    let mut s = mpc.init(&x);
    let r = at([0.0, 0.0, 1.0]);
    for _ in 0..3 {
        let cmd = mpc.update(&mut s, &r, &x);
        assert!(
            cmd.rotor_speeds
                .iter()
                .all(|w| w.is_finite() && *w >= vehicle.speed_min && *w <= vehicle.speed_max)
        );
    }
    let mut broken = x;
    broken[idx::POS] = f64::NAN;
    let cmd = mpc.update(&mut s, &r, &broken);
    assert!(cmd.rotor_speeds.iter().all(|w| w.is_finite()));
    assert_eq!(s.stats.fallbacks, 1, "a non-finite measurement falls back to the reference's speeds");
}

#[test]
fn a_step_is_flown_to_the_setpoint() {
    let (_, mpc, plant) = setup();
    let x0 = plant.hover_state(Vector3::new(0.0, 0.0, 1.0));
    let r = at([1.0, -0.5, 1.5]);
    let (x, s) = fly(&mpc, &plant, x0, &r, 800);
    let e = (x.fixed_rows::<3>(idx::POS) - r.position).norm();
    assert!(e < 0.01, "4 s after a 1.2 m step: {e} m off");
    assert_eq!(s.stats.fallbacks, 0);
}

#[test]
fn bad_fields_are_named_with_their_ranges() {
    let text = REFERENCE_MPC_TOML.replace("steps = 20", "steps = 0").replace("input = 1e-4", "input = -1.0");
    let err = Mpc::from_toml(&text, &Vehicle::paper(), DT).unwrap_err().to_string();
    assert!(err.contains("horizon.steps") && err.contains("1..=100"), "{err}");
    assert!(err.contains("weights.input") && err.contains("> 0"), "{err}");
    let short = REFERENCE_MPC_TOML.replace("step_s = 0.025", "step_s = 0.001");
    let err = Mpc::from_toml(&short, &Vehicle::paper(), DT).unwrap_err().to_string();
    assert!(err.contains("horizon.step_s") && err.contains("tick period"), "{err}");
    let offsets = format!(
        "{REFERENCE_MPC_TOML}\n[offset_free]\ngain = 0.1\nmax_m_s2 = 3.0\nangular_gain = 0.0\nthrust_gain = 2.0\nmax_rad_s2 = -1.0\n"
    );
    let err = Mpc::from_toml(&offsets, &Vehicle::paper(), DT).unwrap_err().to_string();
    for field in ["offset_free.angular_gain", "offset_free.thrust_gain", "offset_free.max_rad_s2"] {
        assert!(err.contains(field), "{field} not in {err}");
    }
}
