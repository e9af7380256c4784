//! The geometric SE(3) controller on the plant: hover is an equilibrium, it recovers from a body
//! turned almost upside down, and its files are validated field by field.

use control_pid::se3::attitude_error_function;
use control_pid::{Cascade, Controller, FlatOutput, Geometric};
use nalgebra::{Matrix3, Vector3};
use quad_dynamics::rotation::rotation_matrix;
use quad_dynamics::state::{block, idx};
use quad_dynamics::{Quadcopter, Rk4, SimOptions, StateVector, Trajectory, Vehicle, Wind, simulate};

const SE3: &str = include_str!("../../../configs/controllers/se3-start.toml");
const PID: &str = include_str!("../../../configs/controllers/pid-tuned.toml");

/// Flies `controller` from a hover at `p` with the attitude replaced by `euler`, holding `p`.
fn recover<C>(controller: &C, euler: Vector3<f64>, duration_s: f64) -> Trajectory
where
    C: Controller<Reference = FlatOutput, Measurement = StateVector, Command = control_pid::CascadeCommand>,
{
    let plant = Quadcopter::new(Vehicle::paper());
    let p = Vector3::new(0.0, 0.0, 100.0); // high enough that the fall does not matter
    let mut x0 = plant.hover_state(p);
    x0.fixed_rows_mut::<3>(idx::EULER).copy_from(&euler);
    let reference = FlatOutput { position: p, ..FlatOutput::default() };
    let mut s = controller.init(&x0);
    let opts = SimOptions { duration_s, tick_hz: 200.0, ..SimOptions::default() };
    simulate(&plant, &Rk4, &Wind::None, &x0, &opts, |_, x| {
        controller.update(&mut s, &reference, x).rotor_speeds
    })
    .unwrap()
}

fn psi_to_level(x: &StateVector) -> f64 {
    attitude_error_function(&rotation_matrix(&block(x, idx::EULER)), &Matrix3::identity())
}

#[test]
fn hover_is_an_equilibrium() {
    let v = Vehicle::paper();
    let se3 = Geometric::from_toml(SE3, &v, 0.005).unwrap();
    let traj = recover(&se3, Vector3::zeros(), 3.0);
    for s in &traj.samples {
        assert!(
            (block(&s.state, idx::POS) - Vector3::new(0.0, 0.0, 100.0)).norm() < 1e-9,
            "drifted at {}",
            s.t
        );
    }
}

#[test]
fn recovers_from_170_degrees_of_roll() {
    let v = Vehicle::paper();
    let se3 = Geometric::from_toml(SE3, &v, 0.005).unwrap();
    let upside_down = Vector3::new(170f64.to_radians(), 0.0, 0.0);
    let traj = recover(&se3, upside_down, 8.0);
    let first = traj.samples.first().unwrap();
    assert!(psi_to_level(&first.state) > 1.98, "starts almost inverted: {}", psi_to_level(&first.state));
    // Upright within 1.5 s; level (Psi < 1e-6: 0.08 degrees) with the position back within 5 cm by 8 s
    // (the weak integral, wound during the fall within its clipped input, decays slowly).
    let upright = traj.samples.iter().find(|s| psi_to_level(&s.state) < 0.5).expect("turns upright").t;
    assert!(upright < 1.5, "upright after {upright} s");
    let last = traj.samples.last().unwrap();
    assert!(psi_to_level(&last.state) < 1e-6, "Psi {}", psi_to_level(&last.state));
    let err = (block(&last.state, idx::POS) - Vector3::new(0.0, 0.0, 100.0)).norm();
    assert!(err < 5e-2, "position error {err} m after 8 s");
}

/// The cascade's attitude loop is a P on the same SO(3) error (not on Euler angles), behind a
/// body-rate limit and a PID on the rates: it turns upright from 170 degrees too. The times are in
/// docs/controllers.md.
#[test]
fn the_cascade_recovers_too_its_attitude_loop_is_on_so3() {
    let v = Vehicle::paper();
    let se3 = Geometric::from_toml(SE3, &v, 0.005).unwrap();
    let pid = Cascade::from_toml(PID, &v, 0.005).unwrap();
    let upside_down = Vector3::new(170f64.to_radians(), 0.0, 0.0);
    let time_upright = |traj: &Trajectory| {
        traj.samples.iter().find(|s| psi_to_level(&s.state) < 0.5).map_or(f64::INFINITY, |s| s.t)
    };
    let (a, b) =
        (time_upright(&recover(&se3, upside_down, 3.0)), time_upright(&recover(&pid, upside_down, 3.0)));
    eprintln!("upright (Psi < 0.5) from 170 deg roll: SE(3) {a} s, PID cascade {b} s");
    assert!(a < 1.5 && b < 1.5, "SE(3) {a} s, cascade {b} s");
}

#[test]
fn bad_files_name_every_field() {
    let v = Vehicle::paper();
    let bad = SE3
        .replace("kp = [6.0, 6.0, 10.0]", "kp = [6.0, -1.0, 10.0]")
        .replace("kw = [24.0, 24.0, 14.0]", "kw = [24.0, 0.0, 14.0]")
        .replace("tilt_deg = 50.0", "tilt_deg = 95.0");
    let err = Geometric::from_toml(&bad, &v, 0.005).unwrap_err().to_string();
    for want in ["position.kp[1]", "attitude.kw[1]", "limits.tilt_deg", "0 < tilt_deg < 90"] {
        assert!(err.contains(want), "missing {want}: {err}");
    }
    let unknown = SE3.replace("[limits]", "[limits]\nrate_deg_s = 200.0");
    let err = Geometric::from_toml(&unknown, &v, 0.005).unwrap_err().to_string();
    assert!(err.contains("rate_deg_s"), "{err}");
}
