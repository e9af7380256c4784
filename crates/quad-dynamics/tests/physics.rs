//! Physics checks of the plant: equilibria, conservation laws, kinematics and integrator orders.

use nalgebra::{Matrix3, SVector, Vector3};
use proptest::prelude::*;
use quad_dynamics::integrate::IntegratorMemory;
use quad_dynamics::rotation::{euler_rates_matrix, rotation_matrix};
use quad_dynamics::sim::integrate_open_loop;
use quad_dynamics::state::{QuadState, block, idx};
use quad_dynamics::{
    DormandPrince, DynamicsError, Integrator, MotorModel, Plant, Quadcopter, Rk4, SimOptions, StateVector,
    Vehicle, Wind, simulate,
};

/// The paper's vehicle with the rotors free to stop (speed limit 0) and, optionally, no drag.
fn unpowered(drag: bool, gyro: bool) -> Vehicle {
    let mut v = Vehicle::paper();
    v.speed_min = 0.0;
    v.gyroscopic = gyro;
    if !drag {
        v.drag_coeff = Vector3::zeros();
    }
    v.validate().unwrap();
    v
}

#[test]
fn hover_is_an_equilibrium() {
    let plant = Quadcopter::new(Vehicle::paper());
    let x0 = plant.hover_state(Vector3::new(0.0, 0.0, 1.5));
    let w = plant.vehicle().hover_speed();
    let opts = SimOptions { duration_s: 10.0, ..SimOptions::default() };
    let traj = simulate(&plant, &Rk4, &Wind::None, &x0, &opts, |_, _| [w; 4]).unwrap();
    let last = traj.samples.last().unwrap();
    assert_eq!(last.t, 10.0);
    let diff = (last.state - x0).abs().max();
    assert!(diff < 1e-12, "drifted {diff:e} from hover in 10 s");
}

#[test]
fn free_fall_matches_closed_form() {
    let plant = Quadcopter::new(unpowered(false, true));
    let mut x0 = QuadState::at_rest(Vector3::new(0.3, -0.2, 100.0), 0.0);
    x0.velocity = Vector3::new(1.0, 2.0, 0.5);
    let t = 3.0;
    let x = integrate_open_loop(&plant, &Rk4, &x0.to_vector(), &[0.0; 4], &Wind::None, t, 1e-3).unwrap();
    let g = plant.vehicle().gravity;
    let expect = Vector3::new(0.3 + 1.0 * t, -0.2 + 2.0 * t, 100.0 + 0.5 * t - 0.5 * g * t * t);
    assert!((block(&x, idx::POS) - expect).norm() < 1e-9, "{:?} vs {expect:?}", block(&x, idx::POS));
    assert!((x[idx::VEL + 2] - (0.5 - g * t)).abs() < 1e-10);
}

#[test]
fn drag_gives_the_terminal_velocity() {
    // m g = k v^2 at the terminal velocity of a falling vehicle with its rotors stopped.
    let plant = Quadcopter::new(unpowered(true, true));
    let v = plant.vehicle();
    let v_term = (v.mass_kg * v.gravity / v.drag_coeff.z).sqrt();
    let x0 = QuadState::at_rest(Vector3::new(0.0, 0.0, 1000.0), 0.0).to_vector();
    let x = integrate_open_loop(&plant, &Rk4, &x0, &[0.0; 4], &Wind::None, 30.0, 1e-3).unwrap();
    assert!((x[idx::VEL + 2] + v_term).abs() < 1e-6, "{} vs {}", x[idx::VEL + 2], -v_term);
}

/// World angular momentum R J omega and rotational energy of a state.
fn momentum_energy(plant: &Quadcopter, x: &StateVector) -> (Vector3<f64>, f64) {
    let j = plant.vehicle().inertia;
    let omega = block(x, idx::OMEGA);
    let r = rotation_matrix(&block(x, idx::EULER));
    (r * j.component_mul(&omega), 0.5 * omega.dot(&j.component_mul(&omega)))
}

#[test]
fn torque_free_body_conserves_momentum_and_energy() {
    let mut vehicle = unpowered(false, false);
    vehicle.inertia = Vector3::new(0.011, 0.017, 0.029); // three distinct moments: real coupling
    let plant = Quadcopter::new(vehicle);
    let mut x0 = QuadState::at_rest(Vector3::zeros(), 0.0);
    x0.euler = Vector3::new(0.1, -0.05, 0.3);
    x0.omega = Vector3::new(0.4, -0.3, 5.0);
    let x0 = x0.to_vector();
    let (l0, e0) = momentum_energy(&plant, &x0);
    let mut x = x0;
    let mut m = IntegratorMemory::default();
    let (mut dl, mut de) = (0.0f64, 0.0f64);
    for k in 0..10_000 {
        x = Rk4.advance(&plant, k as f64 * 1e-3, &x, 1e-3, &[0.0; 4], &Wind::None, &mut m).unwrap();
        let (l, e) = momentum_energy(&plant, &x);
        dl = dl.max((l - l0).norm() / l0.norm());
        de = de.max((e - e0).abs() / e0);
    }
    assert!(block(&x, idx::OMEGA).x != x0[idx::OMEGA], "the body rates must change (coupling)");
    assert!(dl < 1e-9, "angular momentum drift {dl:e}");
    assert!(de < 1e-9, "energy drift {de:e}");
}

/// Euler angles and the rotation matrix integrated side by side under prescribed body rates.
struct Attitude;
impl Plant for Attitude {
    type State = SVector<f64, 12>;
    type Input = ();
    type Disturbance = ();
    fn deriv(&self, t: f64, x: &SVector<f64, 12>, _: &(), _: &()) -> SVector<f64, 12> {
        let omega = Vector3::new(0.6 * t.sin(), 0.4 * (2.0 * t).cos(), 0.5 + 0.2 * t);
        let eta = Vector3::new(x[0], x[1], x[2]);
        let r = Matrix3::from_column_slice(&x.as_slice()[3..12]);
        let r_dot = r * omega.cross_matrix();
        let mut dx = SVector::<f64, 12>::zeros();
        dx.fixed_rows_mut::<3>(0).copy_from(&(euler_rates_matrix(&eta) * omega));
        dx.as_mut_slice()[3..12].copy_from_slice(r_dot.as_slice());
        dx
    }
}

#[test]
fn euler_kinematics_agree_with_rotation_matrix_integration() {
    let eta0 = Vector3::new(0.2, -0.1, 0.4);
    let mut x0 = SVector::<f64, 12>::zeros();
    x0.fixed_rows_mut::<3>(0).copy_from(&eta0);
    x0.as_mut_slice()[3..12].copy_from_slice(rotation_matrix(&eta0).as_slice());
    let x = integrate_open_loop(&Attitude, &Rk4, &x0, &(), &(), 3.0, 1e-3).unwrap();
    let r_euler = rotation_matrix(&Vector3::new(x[0], x[1], x[2]));
    let r_direct = Matrix3::from_column_slice(&x.as_slice()[3..12]);
    assert!((r_euler - r_direct).abs().max() < 1e-10, "{}", (r_euler - r_direct).abs().max());
}

/// A smooth manoeuvre: unequal constant commands from hover (climb, roll, yaw) through the motors.
fn manoeuvre(integrator: &impl Integrator, h: f64) -> StateVector {
    let plant = Quadcopter::new(Vehicle::paper());
    let x0 = plant.hover_state(Vector3::zeros());
    let w = plant.vehicle().hover_speed();
    integrate_open_loop(&plant, integrator, &x0, &[w + 8.0, w - 4.0, w + 2.0, w + 6.0], &Wind::None, 1.5, h)
        .unwrap()
}

#[test]
fn rk4_converges_at_order_four() {
    let reference = manoeuvre(&DormandPrince { atol: 1e-13, rtol: 1e-13, h_min: 1e-14 }, 0.01);
    let err = |h: f64| (manoeuvre(&Rk4, h) - reference).fixed_rows::<12>(0).abs().max();
    let (e1, e2, e3) = (err(0.003), err(0.0015), err(0.00075));
    let (o1, o2) = ((e1 / e2).log2(), (e2 / e3).log2());
    assert!(
        (3.8..4.3).contains(&o1) && (3.8..4.3).contains(&o2),
        "observed orders {o1:.3}, {o2:.3} (errors {e1:e}, {e2:e}, {e3:e})"
    );
}

#[test]
fn dopri_meets_its_tolerance_on_a_manoeuvre() {
    let reference = manoeuvre(&Rk4, 1e-4);
    for tol in [1e-6, 1e-8] {
        let dp = DormandPrince { atol: tol, rtol: tol, h_min: 1e-12 };
        let e = (manoeuvre(&dp, 0.005) - reference).fixed_rows::<12>(0).abs().max();
        assert!(e < 10.0 * tol, "tol {tol:e}: error {e:e}");
    }
}

#[test]
fn non_finite_state_stops_with_the_time() {
    let plant = Quadcopter::new(Vehicle::paper());
    let x0 = plant.hover_state(Vector3::zeros());
    let w = plant.vehicle().hover_speed();
    let opts = SimOptions { duration_s: 1.0, ..SimOptions::default() };
    let err =
        simulate(&plant, &Rk4, &Wind::None, &x0, &opts, |t, _| if t > 0.5 { [f64::NAN; 4] } else { [w; 4] })
            .unwrap_err();
    match err {
        DynamicsError::NonFinite { t_s, .. } => assert!((0.5..0.52).contains(&t_s), "{t_s}"),
        e => panic!("unexpected {e}"),
    }
}

#[test]
fn wind_pushes_through_drag() {
    // A constant wind from the west with the vehicle held at hover thrust accelerates it east.
    let plant = Quadcopter::new(Vehicle::paper());
    let x0 = plant.hover_state(Vector3::zeros());
    let w = plant.vehicle().hover_speed();
    let wind = Wind::Constant(Vector3::new(3.0, 0.0, 0.0));
    let dx = plant.deriv(0.0, &x0, &[w; 4], &wind);
    let expect = plant.vehicle().drag_coeff.x * 9.0 / plant.vehicle().mass_kg;
    assert!((dx[idx::VEL] - expect).abs() < 1e-12);
}

fn any_state() -> impl Strategy<Value = (QuadState, [f64; 4])> {
    (
        prop::array::uniform3(-5.0..5.0f64),
        prop::array::uniform3(-5.0..5.0f64),
        (-1.0..1.0f64, -1.2..1.2f64, -3.0..3.0f64),
        prop::array::uniform3(-4.0..4.0f64),
        prop::array::uniform4(75.0..925.0f64),
        prop::array::uniform4(0.0..1200.0f64),
    )
        .prop_map(|(p, v, (phi, th, psi), w, rotor, cmd)| {
            let s = QuadState {
                position: p.into(),
                velocity: v.into(),
                euler: Vector3::new(phi, th, psi),
                omega: w.into(),
                rotor_speeds: rotor,
                rotor_accels: [0.0; 4],
            };
            (s, cmd)
        })
}

proptest! {
    #[test]
    fn thrust_acts_along_body_z((s, cmd) in any_state()) {
        let plant = Quadcopter::new(Vehicle::paper());
        let x = s.to_vector();
        let dx = plant.deriv(0.0, &x, &cmd, &Wind::None);
        prop_assert!(dx.iter().all(|v| v.is_finite()));
        let m = plant.vehicle().mass_kg;
        let specific = block(&dx, idx::VEL) + Vector3::new(0.0, 0.0, plant.vehicle().gravity)
            - plant.drag_force(&s.velocity) / m;
        let z_body = rotation_matrix(&s.euler).column(2).into_owned();
        prop_assert!(specific.cross(&z_body).norm() < 1e-9 * (1.0 + specific.norm()));
        let thrust: f64 = plant.rotor_speeds(&x, &cmd).iter().map(|w| plant.vehicle().thrust_coeff * w * w).sum();
        prop_assert!((specific.dot(&z_body) - thrust / m).abs() < 1e-9);
    }

    #[test]
    fn yaw_rotation_equivariance((s, cmd) in any_state(), dpsi in -3.0..3.0f64) {
        // Rotating the world about z rotates positions, velocities and accelerations with it
        // (drag is isotropic here), and leaves the body-frame quantities unchanged.
        let plant = Quadcopter::new(Vehicle::paper());
        let rz = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), dpsi);
        let mut s2 = s;
        s2.position = rz * s.position;
        s2.velocity = rz * s.velocity;
        s2.euler.z += dpsi;
        let d1 = plant.deriv(0.0, &s.to_vector(), &cmd, &Wind::None);
        let d2 = plant.deriv(0.0, &s2.to_vector(), &cmd, &Wind::None);
        let a1 = rz * block(&d1, idx::VEL);
        // Quadratic drag per world axis is not isotropic: compare without it.
        let drag1 = rz * plant.drag_force(&s.velocity) / plant.vehicle().mass_kg;
        let drag2 = plant.drag_force(&s2.velocity) / plant.vehicle().mass_kg;
        prop_assert!(((a1 - drag1) - (block(&d2, idx::VEL) - drag2)).norm() < 1e-9);
        prop_assert!((block(&d1, idx::OMEGA) - block(&d2, idx::OMEGA)).norm() < 1e-9);
        prop_assert!((block(&d1, idx::EULER) - block(&d2, idx::EULER)).norm() < 1e-9);
    }

    #[test]
    fn motors_move_toward_their_command((s, cmd) in any_state()) {
        let mut v = Vehicle::paper();
        v.motor = MotorModel::FirstOrder { tau_s: 0.02 };
        let plant = Quadcopter::new(v);
        let dx = plant.deriv(0.0, &s.to_vector(), &cmd, &Wind::None);
        let c = plant.clamp_command(&cmd);
        for i in 0..4 {
            prop_assert!(dx[idx::ROTOR + i] * (c[i] - s.rotor_speeds[i]) >= 0.0);
        }
    }
}

/// The paper's vehicle with rotor drag coefficients (RotorS-like magnitudes).
fn with_rotor_aero(kh: f64, kz: f64) -> Vehicle {
    let mut v = Vehicle::paper();
    v.rotor_drag_coeff = kh;
    v.induced_drag_coeff = kz;
    v.validate().unwrap();
    v
}

#[test]
fn zero_extensions_in_the_file_are_bit_identical() {
    // An [aero] section of zeros, a zero centre-of-mass offset and unit efficiencies, written out:
    // the same vehicle, the same derivatives and the same flight, bit for bit.
    let text = quad_dynamics::params::PAPER_VEHICLE_TOML
        .replace("gravity_m_s2 = 9.81", "gravity_m_s2 = 9.81\ncom_offset_m = [0.0, 0.0, 0.0]")
        .replace("speed_max_rad_s = 925.0", "speed_max_rad_s = 925.0\nefficiency = [1.0, 1.0, 1.0, 1.0]")
        + "\n[aero]\nrotor_drag_coeff = 0.0\ninduced_drag_coeff = 0.0\n";
    let explicit = Vehicle::from_toml(&text).unwrap();
    assert_eq!(explicit, Vehicle::paper());
    assert!(!explicit.has_rotor_aero());
    let (a, b) = (Quadcopter::new(Vehicle::paper()), Quadcopter::new(explicit));
    let wind = Wind::Constant(Vector3::new(2.0, -1.0, 0.3));
    let mut s = QuadState::at_rest(Vector3::new(0.1, 0.2, 1.5), 500.0);
    s.velocity = Vector3::new(0.5, -0.4, 0.2);
    s.euler = Vector3::new(0.1, -0.2, 0.7);
    s.omega = Vector3::new(0.3, -0.5, 0.8);
    let (da, db) = (a.deriv(0.3, &s.to_vector(), &[480.0, 510.0, 530.0, 505.0], &wind), {
        b.deriv(0.3, &s.to_vector(), &[480.0, 510.0, 530.0, 505.0], &wind)
    });
    assert!(da.iter().zip(db.iter()).all(|(x, y)| x.to_bits() == y.to_bits()));
    let w = a.vehicle().hover_speed();
    let opts = SimOptions { duration_s: 2.0, ..SimOptions::default() };
    let law = |t: f64, _: &StateVector| [w + 5.0 * t.sin(), w - 3.0, w + 2.0 * t, w];
    let ta = simulate(&a, &Rk4, &wind, &a.hover_state(Vector3::zeros()), &opts, law).unwrap();
    let tb = simulate(&b, &Rk4, &wind, &b.hover_state(Vector3::zeros()), &opts, law).unwrap();
    let bits = |t: &quad_dynamics::Trajectory| {
        t.samples
            .iter()
            .flat_map(|s| s.state.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&ta), bits(&tb));
    // A non-zero coefficient is wired in: the same flight then differs.
    let c = Quadcopter::new(with_rotor_aero(1e-5, 0.0));
    let tc = simulate(&c, &Rk4, &wind, &c.hover_state(Vector3::zeros()), &opts, law).unwrap();
    assert_ne!(bits(&ta), bits(&tc));
}

#[test]
fn rotor_drag_is_zero_at_hover_in_still_air() {
    let plant = Quadcopter::new(with_rotor_aero(8e-5, 4e-5));
    let nominal = Quadcopter::new(Vehicle::paper());
    let x0 = plant.hover_state(Vector3::new(0.0, 0.0, 1.5));
    let w = plant.vehicle().hover_speed();
    let dx = plant.deriv(0.0, &x0, &[w; 4], &Wind::None);
    assert_eq!(dx, nominal.deriv(0.0, &x0, &[w; 4], &Wind::None));
    assert!(block(&dx, idx::VEL).norm() < 1e-12 && block(&dx, idx::OMEGA).norm() == 0.0);
}

#[test]
fn rotor_drag_opposes_in_plane_airspeed_with_the_hand_magnitude_and_moment() {
    let (kh, kz) = (8e-5, 4e-5);
    let plant = Quadcopter::new(with_rotor_aero(kh, kz));
    let nominal = Quadcopter::new(Vehicle::paper());
    let veh = plant.vehicle();
    let (m, h, w) = (veh.mass_kg, veh.motor_height_m, veh.hover_speed());
    // Level hover, yawed by 0.7 rad, in a 3 m/s wind from the west: the air moves past the rotors
    // at (-3, 0, 0) relative to the vehicle, each rotor feels k_h w 3 N along +x world.
    let mut s = QuadState::at_rest(Vector3::zeros(), w);
    s.euler.z = 0.7;
    let x = s.to_vector();
    let wind = Wind::Constant(Vector3::new(3.0, 0.0, 0.0));
    let d_aero = plant.deriv(0.0, &x, &[w; 4], &wind) - nominal.deriv(0.0, &x, &[w; 4], &wind);
    let accel = block(&d_aero, idx::VEL);
    let expect = 4.0 * kh * w * 3.0 / m;
    assert!((accel - Vector3::new(expect, 0.0, 0.0)).norm() < 1e-12 * expect, "{accel:?} vs {expect}");
    // The moment: every rotor pushes at height h above the centre of mass, so sum r_i x F_i =
    // (0, 0, 4 h) x (F, 0, 0) in body axes = (0, 4 h F, 0) with F = k_h w 3 along the body's
    // in-plane airflow, rotated by the yaw: the nose pitches down-wind.
    let f_body =
        nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), -0.7) * Vector3::new(kh * w * 3.0, 0.0, 0.0);
    let tau = Vector3::new(0.0, 0.0, 4.0 * h).cross(&f_body);
    let omega_dot = block(&d_aero, idx::OMEGA);
    let want = tau.component_div(&veh.inertia);
    assert!((omega_dot - want).norm() < 1e-12 * want.norm(), "{omega_dot:?} vs {want:?}");
    // Yaw 0 and a tail wind: a positive (nose-down) pitch acceleration.
    let x0 = plant.hover_state(Vector3::zeros());
    let d = plant.deriv(0.0, &x0, &[w; 4], &wind) - nominal.deriv(0.0, &x0, &[w; 4], &wind);
    assert!(d[idx::OMEGA + 1] > 0.0 && d[idx::OMEGA].abs() < 1e-15);

    // A downdraft of 2 m/s: the air moves up through the rotors at 2 m/s relative to the vehicle
    // ... v_rel = v - v_wind = (0, 0, 2): the axial drag pulls down, -4 k_z w 2 / m, no moment.
    let down = Wind::Constant(Vector3::new(0.0, 0.0, -2.0));
    let d = plant.deriv(0.0, &x0, &[w; 4], &down) - nominal.deriv(0.0, &x0, &[w; 4], &down);
    let expect = -4.0 * kz * w * 2.0 / m;
    assert!((d[idx::VEL + 2] - expect).abs() < 1e-12 * expect.abs(), "{} vs {expect}", d[idx::VEL + 2]);
    assert!(block(&d, idx::OMEGA).norm() < 1e-15 && d[idx::VEL].abs() < 1e-15);
}

#[test]
fn rotor_drag_damps_yaw_rate_by_the_hand_moment() {
    // Spinning at r about body z in still air, rotor i moves at r (-y_i, x_i, 0); the in-plane drag
    // gives tau_z = -k_h sum_i w_i r (x_i^2 + y_i^2) = -8 k_h w r d^2 (X layout), and no roll or pitch.
    let kh = 8e-5;
    let plant = Quadcopter::new(with_rotor_aero(kh, 0.0));
    let veh = plant.vehicle();
    let (w, d, r) = (veh.hover_speed(), veh.motor_offset_m, 2.0);
    let (f, moment) = plant.rotor_aero(&Vector3::zeros(), &Vector3::new(0.0, 0.0, r), &[w; 4]);
    let want = -8.0 * kh * w * r * d * d;
    assert!(f.norm() < 1e-15, "{f:?}");
    assert!((moment - Vector3::new(0.0, 0.0, want)).norm() < 1e-14, "{moment:?} vs {want}");
    // With unequal speeds and a body velocity: against an explicit sum over the four rotors.
    let speeds = [400.0, 450.0, 500.0, 550.0];
    let (vb, om) = (Vector3::new(1.0, -2.0, 0.5), Vector3::new(0.3, -0.2, 1.0));
    let plant = Quadcopter::new(with_rotor_aero(kh, 3e-5));
    let (f, moment) = plant.rotor_aero(&vb, &om, &speeds);
    let (mut f_want, mut m_want) = (Vector3::zeros(), Vector3::zeros());
    for (i, motor) in plant.vehicle().motors.iter().enumerate() {
        let arm = motor.position_m + Vector3::new(0.0, 0.0, plant.vehicle().motor_height_m);
        assert_eq!(plant.rotor_arms()[i], arm);
        let vi = vb + om.cross(&arm);
        let fi = Vector3::new(-kh * speeds[i] * vi.x, -kh * speeds[i] * vi.y, -3e-5 * speeds[i] * vi.z);
        f_want += fi;
        m_want += arm.cross(&fi);
    }
    assert!((f - f_want).norm() < 1e-14 && (moment - m_want).norm() < 1e-14);
}

#[test]
fn com_offset_tips_the_hovering_body_as_predicted() {
    // Centre of mass 1 cm forward and 5 mm left of the geometric centre: at equal (hover) speeds
    // the thrust T = m g acts at arms (x_i - o_x, y_i - o_y), so tau = (-o_y T, o_x T, 0): the nose
    // drops (q' > 0) and the left side dips (p' < 0).
    let mut v = Vehicle::paper();
    v.com_offset_m = Vector3::new(0.01, 0.005, 0.002);
    v.validate().unwrap();
    let plant = Quadcopter::new(v);
    let veh = plant.vehicle();
    let w = veh.hover_speed();
    let x0 = plant.hover_state(Vector3::zeros());
    let dx = plant.deriv(0.0, &x0, &[w; 4], &Wind::None);
    let t = veh.mass_kg * veh.gravity;
    let want = Vector3::new(-0.005 * t / veh.inertia.x, 0.01 * t / veh.inertia.y, 0.0);
    let got = block(&dx, idx::OMEGA);
    assert!((got - want).norm() < 1e-9 * want.norm(), "{got:?} vs {want:?}");
    assert!(block(&dx, idx::VEL).norm() < 1e-12, "the total thrust still balances the weight");
    let x = integrate_open_loop(&plant, &Rk4, &x0, &[w; 4], &Wind::None, 0.1, 1e-3).unwrap();
    let (phi, theta) = (x[idx::EULER], x[idx::EULER + 1]);
    assert!(theta > 0.0 && phi < 0.0, "phi {phi}, theta {theta}");
    assert!((theta - 0.5 * want.y * 0.01).abs() < 0.05 * 0.5 * want.y * 0.01, "{theta}");
}

#[test]
fn weak_motor_gives_the_predicted_wrench() {
    // Motor 1 (front-left, clockwise) at 85 %: at equal speeds its thrust and drag torque lose
    // 15 %: T = 3.85 b w^2, tau_x = -0.15 b d w^2, tau_y = +0.15 b d w^2, tau_z = -0.15 c w^2.
    let mut v = Vehicle::paper();
    v.motor_efficiency = [0.85, 1.0, 1.0, 1.0];
    v.validate().unwrap();
    let plant = Quadcopter::new(v);
    let veh = plant.vehicle();
    let (b, c, d, w) = (veh.thrust_coeff, veh.drag_torque_coeff, veh.motor_offset_m, 500.0f64);
    let wrench = plant.mixer().wrench(&[w; 4]);
    let want = [3.85 * b * w * w, -0.15 * b * d * w * w, 0.15 * b * d * w * w, -0.15 * c * w * w];
    for (got, want) in wrench.iter().zip(want) {
        assert!((got - want).abs() < 1e-12 * want.abs(), "{wrench:?} vs {want}");
    }
    let s = QuadState::at_rest(Vector3::zeros(), w);
    let dx = plant.deriv(0.0, &s.to_vector(), &[w; 4], &Wind::None);
    let omega_dot = block(&dx, idx::OMEGA);
    let expect = Vector3::new(want[1], want[2], want[3]).component_div(&veh.inertia);
    assert!((omega_dot - expect).norm() < 1e-12 * expect.norm(), "{omega_dot:?} vs {expect:?}");
    // The nominal mixer (what a controller builds) does not know.
    let nominal = quad_dynamics::Mixer::new(&Vehicle::paper());
    assert_eq!(nominal.wrench(&[w; 4])[1], 0.0);
}

#[test]
fn mismatch_and_aero_fields_are_validated_by_name() {
    let mut v = Vehicle::paper();
    v.com_offset_m = Vector3::new(0.2, 0.0, 0.0);
    v.motor_efficiency = [0.0, 1.6, f64::NAN, 1.5];
    v.rotor_drag_coeff = -1.0;
    v.induced_drag_coeff = f64::INFINITY;
    let err = v.validate().unwrap_err().to_string();
    for f in [
        "`com_offset_m`",
        "< rotors.motor_offset_m (0.16)",
        "rotors.efficiency[0]",
        "rotors.efficiency[1]",
        "rotors.efficiency[2]",
        "(0, 1.5]",
        "aero.rotor_drag_coeff",
        "aero.induced_drag_coeff",
    ] {
        assert!(err.contains(f), "{f} missing from: {err}");
    }
    assert!(!err.contains("rotors.efficiency[3]"), "1.5 is allowed: {err}");
    v.com_offset_m = Vector3::new(f64::NAN, 0.0, 0.0);
    assert!(v.validate().unwrap_err().to_string().contains("com_offset_m[0]"));
    // And from TOML, including an unknown key of the new section.
    let text = quad_dynamics::params::PAPER_VEHICLE_TOML.to_string() + "\n[aero]\nrotor_drag = 1.0\n";
    let err = Vehicle::from_toml(&text).unwrap_err().to_string();
    assert!(err.contains("rotor_drag"), "{err}");
}
