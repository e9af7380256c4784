//! The LQR about hover: its model against the plant, closed forms of its gain, hover as an
//! equilibrium, a recovery flight on the plant, and validation.

use control_pid::{Controller, FlatOutput, Lqr, RawLqr};
use nalgebra::{DMatrix, Matrix3, Vector3, Vector4};
use quad_dynamics::rotation::rotation_matrix;
use quad_dynamics::state::{QuadState, StateVector, block, idx};
use quad_dynamics::{Mixer, Plant, Quadcopter, Rk4, SimOptions, Vehicle, Wind, simulate};

const START: &str = include_str!("../../../configs/controllers/lqr-start.toml");
const DT: f64 = 0.005;

fn close(got: f64, want: f64, rel: f64) -> bool {
    (got - want).abs() <= rel * want.abs().max(1.0)
}

/// The plant's Jacobian in (p, v, euler, omega) at the level hover with yaw `yaw`, by central
/// differences, with the inputs the wrench (hover thrust + dT, tau) set through the rotor speed
/// states.
fn plant_jacobians(vehicle: &Vehicle, yaw: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let mixer = Mixer::new(vehicle);
    let plant = Quadcopter::new(vehicle.clone());
    let weight = vehicle.mass_kg * vehicle.gravity;
    let with_wrench = |x: &StateVector, dw: &Vector4<f64>| {
        let w2 = mixer.squared_speeds(&(Vector4::new(weight, 0.0, 0.0, 0.0) + dw));
        let mut x = *x;
        for i in 0..4 {
            x[idx::ROTOR + i] = w2[i].sqrt();
        }
        x
    };
    let hover = with_wrench(
        &QuadState { euler: Vector3::new(0.0, 0.0, yaw), ..QuadState::default() }.to_vector(),
        &Vector4::zeros(),
    );
    let f = |x: &StateVector| plant.deriv(0.0, x, &[0.0; 4], &Wind::None);
    let h = 1e-6;
    let mut a = DMatrix::zeros(12, 12);
    for j in 0..12 {
        let (mut xp, mut xm) = (hover, hover);
        xp[j] += h;
        xm[j] -= h;
        let d = (f(&xp) - f(&xm)) / (2.0 * h);
        a.column_mut(j).copy_from(&d.fixed_rows::<12>(0));
    }
    let mut b = DMatrix::zeros(12, 4);
    for j in 0..4 {
        let mut dw = Vector4::zeros();
        dw[j] = h;
        let d = (f(&with_wrench(&hover, &dw)) - f(&with_wrench(&hover, &-dw))) / (2.0 * h);
        b.column_mut(j).copy_from(&d.fixed_rows::<12>(0));
    }
    (a, b)
}

#[test]
fn hover_model_matches_the_plant() {
    let vehicle = Vehicle::paper();
    let (a, b) = Lqr::hover_model(&vehicle, false);
    for yaw in [0.0, 0.7] {
        // Error coordinates: positions and velocities in the heading frame; at a level attitude
        // with yaw psi0, xi = (phi, theta, psi - psi0) and e_w = omega to first order.
        let rz = rotation_matrix(&Vector3::new(0.0, 0.0, yaw));
        let mut t = DMatrix::<f64>::identity(12, 12);
        for k in [0, 3] {
            t.view_mut((k, k), (3, 3)).copy_from(&rz.transpose());
        }
        let (ap, bp) = plant_jacobians(&vehicle, yaw);
        let (a_fd, b_fd) = (&t * ap * t.transpose(), &t * bp);
        for (got, want) in a_fd.iter().zip(a.iter()).chain(b_fd.iter().zip(b.iter())) {
            assert!(close(*got, *want, 1e-6), "yaw {yaw}: A\n{a_fd}vs\n{a}B\n{b_fd}vs\n{b}");
        }
    }
    // With [aero] rotor drag the velocity rows gain the linear drag at hover (the rotor drag's
    // moments, the yaw damping among them, are left out of the design: compared are the e_v rows).
    let mut aero = vehicle.clone();
    aero.rotor_drag_coeff = 2e-4;
    aero.induced_drag_coeff = 1e-4;
    aero.motor_height_m = 0.0;
    let (a_aero, _) = Lqr::hover_model(&aero, false);
    assert!(a_aero[(3, 3)] < 0.0 && a_aero[(5, 5)] < 0.0, "{a_aero}");
    let (ap, _) = plant_jacobians(&aero, 0.0);
    for i in 3..6 {
        for j in 0..12 {
            assert!(
                close(ap[(i, j)], a_aero[(i, j)], 1e-6),
                "row {i} col {j}: {} vs {}",
                ap[(i, j)],
                a_aero[(i, j)]
            );
        }
    }
    let (ai, bi) = Lqr::hover_model(&vehicle, true);
    assert_eq!((ai.shape(), bi.shape()), ((15, 15), (15, 4)));
    assert_eq!(ai.view((0, 0), (12, 12)), a);
    assert_eq!(ai.view((12, 0), (3, 3)), DMatrix::<f64>::identity(3, 3));
}

#[test]
fn z_and_yaw_chains_are_double_integrators() {
    let vehicle = Vehicle::paper();
    let mut raw = RawLqr::from_toml(START).unwrap();
    raw.weights.integral = None;
    raw.weights.position[2] = 300.0;
    raw.weights.velocity[2] = 12.0;
    raw.weights.attitude[2] = 150.0;
    raw.weights.rate[2] = 2.0;
    raw.weights.thrust = 0.4;
    raw.weights.torque[2] = 80.0;
    let lqr = Lqr::new(raw.clone(), &vehicle, DT).unwrap();
    let k = lqr.gain();
    assert_eq!(k.shape(), (4, 12));
    // x1' = x2, x2' = b u: the closed form of B = [0; 1] with u scaled by b gives
    // K = [sqrt(q1 / r), sqrt(q2 / r + 2 sqrt(q1 / r) / b)].
    let w = &raw.weights;
    let chain = |q1: f64, q2: f64, r: f64, b: f64| {
        let k1 = (q1 / r).sqrt();
        (k1, (q2 / r + 2.0 * k1 / b).sqrt())
    };
    let (kz1, kz2) = chain(w.position[2], w.velocity[2], w.thrust, 1.0 / vehicle.mass_kg);
    assert!(
        close(k[(0, 2)], kz1, 1e-9) && close(k[(0, 5)], kz2, 1e-9),
        "z: {} {} vs {kz1} {kz2}",
        k[(0, 2)],
        k[(0, 5)]
    );
    let (ky1, ky2) = chain(w.attitude[2], w.rate[2], w.torque[2], 1.0 / vehicle.inertia.z);
    assert!(
        close(k[(3, 8)], ky1, 1e-9) && close(k[(3, 11)], ky2, 1e-9),
        "yaw: {} {} vs {ky1} {ky2}",
        k[(3, 8)],
        k[(3, 11)]
    );
    // The chains are decoupled: the thrust row sees only z, the yaw row only yaw.
    for j in 0..12 {
        if ![2, 5].contains(&j) {
            assert!(k[(0, j)].abs() < 1e-9, "thrust row, column {j}: {}", k[(0, j)]);
        }
        if ![8, 11].contains(&j) {
            assert!(k[(3, j)].abs() < 1e-9, "yaw row, column {j}: {}", k[(3, j)]);
        }
    }
}

#[test]
fn hover_is_an_equilibrium() {
    let vehicle = Vehicle::paper();
    let plant = Quadcopter::new(vehicle.clone());
    let p = Vector3::new(0.3, -0.2, 1.5);
    let yaw = 0.4;
    let mut x = plant.hover_state(p);
    x[idx::EULER + 2] = yaw;
    let r = FlatOutput { position: p, yaw, ..FlatOutput::default() };
    for feedforward in [true, false] {
        let mut raw = RawLqr::from_toml(START).unwrap();
        raw.feedforward = feedforward;
        let lqr = Lqr::new(raw, &vehicle, DT).unwrap();
        let mut s = lqr.init(&x);
        for _ in 0..3 {
            let c = lqr.update(&mut s, &r, &x);
            assert!(!c.clipped);
            for w in c.rotor_speeds {
                assert!(
                    (w - vehicle.hover_speed()).abs() < 1e-9,
                    "{:?} vs {}",
                    c.rotor_speeds,
                    vehicle.hover_speed()
                );
            }
            assert!(s.integral.norm() < 1e-12);
        }
    }
}

#[test]
fn recovers_from_an_offset_and_a_roll() {
    let vehicle = Vehicle::paper();
    let plant = Quadcopter::new(vehicle.clone());
    let lqr = Lqr::from_toml(START, &vehicle, DT).unwrap();
    assert!(lqr.feedforward() && lqr.integral());
    let target = Vector3::new(1.0, -1.0, 2.0);
    let yaw = 0.5;
    let mut x0 = plant.hover_state(target + Vector3::new(0.3, 0.0, -0.4)); // 0.5 m away
    x0[idx::EULER] = 20f64.to_radians();
    x0[idx::EULER + 2] = yaw;
    let r = FlatOutput { position: target, yaw, ..FlatOutput::default() };
    let mut s = lqr.init(&x0);
    let opts = SimOptions { duration_s: 5.0, ..SimOptions::default() };
    let traj = simulate(&plant, &Rk4, &Wind::None, &x0, &opts, |_, x| lqr.update(&mut s, &r, x).rotor_speeds)
        .unwrap();
    let last = traj.samples.last().unwrap();
    let err = (block(&last.state, idx::POS) - target).norm();
    let euler = block(&last.state, idx::EULER) - Vector3::new(0.0, 0.0, yaw);
    assert!(err < 0.01, "still {err} m away after 5 s");
    assert!(euler.amax() < 0.01, "attitude error {euler} after 5 s");
    let max_tilt = traj
        .samples
        .iter()
        .map(|s| rotation_matrix(&block(&s.state, idx::EULER))[(2, 2)].acos())
        .fold(0.0, f64::max);
    assert!(max_tilt < 50f64.to_radians(), "tilt {max_tilt}");
}

#[test]
fn the_tilt_is_limited_for_a_far_setpoint() {
    let vehicle = Vehicle::paper();
    let mut raw = RawLqr::from_toml(START).unwrap();
    raw.limits.position_error_m = 100.0; // let the tilt limit do the work
    raw.limits.tilt_deg = 20.0;
    let lqr = Lqr::new(raw, &vehicle, DT).unwrap();
    let plant = Quadcopter::new(vehicle.clone());
    let x = plant.hover_state(Vector3::zeros());
    let r = FlatOutput { position: Vector3::new(30.0, 0.0, 0.0), ..FlatOutput::default() };
    let mut s = lqr.init(&x);
    let c = lqr.update(&mut s, &r, &x);
    // Level and at rest, the torque asked is the attitude loop's pull toward the commanded
    // attitude: K_xi xi_sp. The limit bounds |xi_sp| by sin(20 deg).
    let k = lqr.gain();
    let k_xi = Matrix3::from_fn(|i, j| k[(1 + i, 6 + j)]);
    let xi_sp = k_xi.try_inverse().unwrap() * c.torque;
    assert!(xi_sp.x.hypot(xi_sp.y) <= 20f64.to_radians().sin() * (1.0 + 1e-12), "{xi_sp}");
    assert!(xi_sp.x.hypot(xi_sp.y) >= 20f64.to_radians().sin() * (1.0 - 1e-9), "{xi_sp}");
    // Toward +x: a positive pitch (nose down in FLU tilts the thrust toward +x).
    assert!(xi_sp.y > 0.0, "{xi_sp}");
}

#[test]
fn bad_files_list_every_field() {
    let vehicle = Vehicle::paper();
    let mut text = START.to_string();
    for (from, to) in [
        ("position = [400.0, 400.0, 400.0]", "position = [400.0, -1.0, 400.0]"),
        ("integral = [400.0, 400.0, 400.0]", "integral = [400.0, 0.0, 400.0]"),
        ("thrust = 0.25", "thrust = 0.0"),
        ("tilt_deg = 50.0", "tilt_deg = 95.0"),
        ("position_error_m = 1.0", "position_error_m = nan"),
        ("integral_m_s = 1.0", "integral_m_s = -1.0"),
        ("controller = \"lqr\"", "controller = \"se3\""),
    ] {
        let changed = text.replacen(from, to, 1);
        assert_ne!(changed, text, "replacement of {from:?} did not apply");
        text = changed;
    }
    let e = Lqr::from_toml(&text, &vehicle, 0.0).unwrap_err().to_string();
    for needle in [
        "`dt_s` = 0",
        "`controller` = se3",
        "\"lqr\"",
        "`weights.position[1]` = -1",
        ">= 0",
        "`weights.integral[1]` = 0",
        "`weights.thrust` = 0",
        "`limits.tilt_deg` = 95",
        "0 < tilt_deg < 90",
        "`limits.position_error_m` = NaN",
        "`limits.integral_m_s` = -1",
    ] {
        assert!(e.contains(needle), "missing `{needle}` in: {e}");
    }
    // Unknown keys are refused with their name.
    let e =
        Lqr::from_toml(&START.replacen("tilt_deg = 50.0", "tilt_deg = 50.0\nyaw_deg = 1.0", 1), &vehicle, DT)
            .unwrap_err()
            .to_string();
    assert!(e.contains("unknown field") && e.contains("yaw_deg"), "{e}");
    // Weights that leave the hover model undetectable (z unweighted, no integral): named as the weights.
    let mut raw = RawLqr::from_toml(START).unwrap();
    raw.weights.position[2] = 0.0;
    raw.weights.integral = None;
    let e = Lqr::new(raw, &vehicle, DT).unwrap_err().to_string();
    assert!(e.contains("`weights`") && e.contains("stabilisable and detectable"), "{e}");
}

#[test]
fn raw_round_trips_through_toml() {
    let raw = RawLqr::from_toml(START).unwrap();
    let text = toml::to_string(&raw).unwrap();
    assert_eq!(RawLqr::from_toml(&text).unwrap(), raw);
}
