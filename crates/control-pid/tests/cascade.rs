//! The cascade on the plant: it holds a hover and rejects a step in position.

use control_pid::{Cascade, Controller, FlatOutput};
use nalgebra::Vector3;
use quad_dynamics::state::{block, idx};
use quad_dynamics::{Quadcopter, Rk4, SimOptions, Vehicle, Wind, simulate};

const REFERENCE: &str = include_str!("../../../configs/controllers/pid-reference.toml");

fn hold(target: Vector3<f64>, start: Vector3<f64>, duration: f64) -> quad_dynamics::Trajectory {
    let vehicle = Vehicle::paper();
    let plant = Quadcopter::new(vehicle.clone());
    let cascade = Cascade::from_toml(REFERENCE, &vehicle, 0.005).unwrap();
    let x0 = plant.hover_state(start);
    let mut s = cascade.init(&x0);
    let reference = FlatOutput { position: target, ..FlatOutput::default() };
    let opts = SimOptions { duration_s: duration, ..SimOptions::default() };
    simulate(&plant, &Rk4, &Wind::None, &x0, &opts, |_, x| cascade.update(&mut s, &reference, x).rotor_speeds)
        .unwrap()
}

#[test]
fn holds_a_hover() {
    let p = Vector3::new(0.5, -1.0, 1.5);
    let traj = hold(p, p, 5.0);
    for s in &traj.samples {
        assert!((block(&s.state, idx::POS) - p).norm() < 1e-9, "drifted at {}", s.t);
    }
}

#[test]
fn rejects_a_step_in_position() {
    let target = Vector3::new(1.0, 0.5, 2.0);
    let traj = hold(target, Vector3::new(0.0, 0.0, 1.5), 12.0);
    let last = traj.samples.last().unwrap();
    let err = (block(&last.state, idx::POS) - target).norm();
    assert!(err < 1e-3, "still {err} m away after 12 s");
    assert!(block(&last.state, idx::VEL).norm() < 1e-3);
    // It moved toward the target at once and stayed within a sane envelope.
    let max_tilt = traj
        .samples
        .iter()
        .map(|s| s.state[idx::EULER].abs().max(s.state[idx::EULER + 1].abs()))
        .fold(0.0, f64::max);
    assert!(max_tilt < 50f64.to_radians(), "tilt {max_tilt}");
}

#[test]
fn bad_controller_files_name_the_field() {
    let vehicle = Vehicle::paper();
    let cases: [(&str, &str, &[&str]); 5] = [
        ("kp = [5.0, 5.0, 4.0]", "kp = [5.0, -5.0, 4.0]", &["velocity.kp[1]", ">= 0"]),
        (
            "[rate]\nkind = \"pid\"",
            "[rate]\nkind = \"fopid\"\nlambda = [1.0, 2.5, 1.0]\nmu = [0.0, 1.0, 1.0]\nmemory_s = 0.0",
            &["rate.lambda[1]", "0 < lambda < 2", "rate.mu[0]", "rate.memory_s"],
        ),
        (
            "[velocity]\nkind = \"pid\"",
            "[velocity]\nkind = \"fopid\"",
            &["velocity.lambda", "missing", "velocity.memory_s"],
        ),
        ("tilt_deg = 50.0", "tilt_deg = 95.0", &["limits.tilt_deg", "0 < tilt_deg < 90"]),
        ("tilt_deg = 50.0", "tilt_deg = 50.0\nyaw_deg = 1.0", &["unknown field", "yaw_deg"]),
    ];
    for (from, to, needles) in cases {
        let text = REFERENCE.replacen(from, to, 1);
        assert_ne!(text, REFERENCE, "replacement of {from:?} did not apply");
        let e = Cascade::from_toml(&text, &vehicle, 0.005).unwrap_err().to_string();
        for n in needles {
            assert!(e.contains(n), "missing `{n}` in: {e}");
        }
    }
}
