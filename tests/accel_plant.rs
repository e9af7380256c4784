//! A memoryless acceleration model as the MPC's continuous-time plant (`sysid::AccelPlant`, #22):
//! the vehicle's own rigid body written as an identified model has the plant's vector field
//! (motor order, torque signs, units, the motor lag), hover is its equilibrium, and the MPC flies
//! on it as on the plant.

use std::sync::Arc;

use control_pid::AnyController;
use control_pid::mpc::{Mpc, RawMpc};
use flight::conditions::Conditions;
use flight::fly_in;
use flight::trajectory::{Path, TrajectoryConfig};
use nalgebra::Vector3;
use quad_dynamics::params::{DragModelKind, MotorModelKind, RawVehicle};
use quad_dynamics::state::{StateVector, idx};
use quad_dynamics::{Plant, Quadcopter, SimOptions, Vehicle, Wind};
use sysid::{AccelPlant, CommandMap, GRAVITY_M_S2, Identified, RotationalCoefficients, ThrustMap};

const VBAT_V: f64 = 4.0;

/// The paper's vehicle without what the identified model has no term for (body drag, the rotors'
/// gyroscopic torque), at sysid's gravity, with a motor of `order`.
fn vehicle(order: usize) -> (RawVehicle, Vehicle) {
    let mut raw: RawVehicle = toml::from_str(quad_dynamics::params::PAPER_VEHICLE_TOML).unwrap();
    raw.gravity_m_s2 = GRAVITY_M_S2;
    raw.drag.model = DragModelKind::None;
    raw.rotors.gyroscopic = false;
    raw.motor.model = if order == 2 { MotorModelKind::SecondOrder } else { MotorModelKind::FirstOrder };
    raw.motor.time_constant_s = 0.02;
    raw.motor.damping = 1.0;
    let v = Vehicle::try_from(raw.clone()).unwrap();
    (raw, v)
}

fn map(v: &Vehicle) -> CommandMap {
    CommandMap { speed_full_rad_s: v.speed_max, pwm_full: 65535.0, vbat_v: VBAT_V }
}

/// The vehicle's rigid body as an identified model with commands through `map`.
fn rigid(v: &Vehicle, order: usize) -> Identified {
    let j = v.inertia;
    let kappa = v.drag_torque_coeff / v.thrust_coeff;
    let k_t = v.thrust_coeff * (v.speed_max / VBAT_V).powi(2);
    Identified {
        mass_kg: v.mass_kg,
        thrust: ThrustMap::Quadratic { k_t },
        drag_h_kg_s: 0.0,
        drag_z_kg_s: 0.0,
        motor_tau_s: 0.02,
        motor_order: order,
        arm_length_m: v.motor_offset_m * std::f64::consts::SQRT_2,
        rotational: RotationalCoefficients {
            gain: Vector3::new(1.0 / j.x, 1.0 / j.y, kappa / j.z),
            gyro: Vector3::new((j.y - j.z) / j.x, (j.z - j.x) / j.y, (j.x - j.y) / j.z),
            bias_rad_s2: Vector3::zeros(),
        },
        pwm_full: 65535.0,
    }
}

/// A state away from hover: tilted, turning, moving, the rotors at different speeds.
fn state(v: &Vehicle, k: f64) -> StateVector {
    let mut x = StateVector::zeros();
    let vals = [0.3, -1.0, 1.5, 0.8, -0.4, 0.2, 0.2 * k, -0.15, 1.0 + k, 0.7, -1.1, 0.4 * k];
    for (i, val) in vals.iter().enumerate() {
        x[i] = *val;
    }
    for i in 0..4 {
        x[idx::ROTOR + i] = v.hover_speed() * (0.8 + 0.1 * i as f64 + 0.05 * k);
        x[idx::ROTOR_RATE + i] = 300.0 * (i as f64 - 1.5) * k;
    }
    x
}

#[test]
fn the_rigid_body_as_a_model_has_the_plants_vector_field() {
    let (_, v) = vehicle(2);
    let plant = Quadcopter::new(v.clone());
    let model = AccelPlant::new(rigid(&v, 2), v.clone(), map(&v));
    for k in [0.0, 1.0, -2.0] {
        let x = state(&v, k);
        let u = [700.0, 420.0 + 50.0 * k, 600.0, 530.0];
        let (a, b) = (plant.deriv(0.0, &x, &u, &Wind::None), model.deriv(0.0, &x, &u, &Wind::None));
        for i in 0..quad_dynamics::state::STATE_DIM {
            assert!(
                (a[i] - b[i]).abs() <= 1e-9 * (1.0 + a[i].abs()),
                "component {i} at k = {k}: plant {} model {}",
                a[i],
                b[i]
            );
        }
    }
}

#[test]
fn hover_is_the_models_equilibrium() {
    for order in [1, 2] {
        let (_, v) = vehicle(order);
        let model = AccelPlant::new(rigid(&v, order), v.clone(), map(&v));
        let x = Quadcopter::new(v.clone()).hover_state(Vector3::new(0.5, -1.0, 2.0));
        let dx = model.deriv(0.0, &x, &[v.hover_speed(); 4], &Wind::None);
        assert!(dx.amax() < 1e-9, "order {order}: {dx}");
    }
}

#[test]
fn the_first_order_lag_is_of_the_thrust() {
    let (_, v) = vehicle(1);
    let model = AccelPlant::new(rigid(&v, 1), v.clone(), map(&v));
    let x = state(&v, 1.0);
    let u = [800.0, 300.0, 650.0, 500.0];
    let dx = model.deriv(0.0, &x, &u, &Wind::None);
    let speeds: [f64; 4] = std::array::from_fn(|i| x[idx::ROTOR + i]);
    let (t0, target) = (model.thrusts(&speeds), model.thrusts(&u));
    let h = 1e-6;
    let t1 = model.thrusts(&std::array::from_fn(|i| speeds[i] + h * dx[idx::ROTOR + i]));
    for j in 0..4 {
        let rate = (t1[j] - t0[j]) / h;
        let want = (target[j] - t0[j]) / 0.02;
        assert!((rate - want).abs() < 1e-4 * want.abs().max(1.0), "motor M{}: {rate} against {want}", j + 1);
    }
}

#[test]
fn the_mpc_flies_on_the_rigid_body_model_as_on_the_plant() {
    let (_, v) = vehicle(2);
    let opts = SimOptions { tick_hz: 200.0, substep_s: 1e-3, ..SimOptions::default() };
    let path = Path::new(&TrajectoryConfig::Circle {
        radius_m: 1.0,
        altitude_m: 1.0,
        period_s: 4.0,
        laps: 1.0,
        ramp_s: 1.0,
    })
    .unwrap();
    let raw = RawMpc::from_toml(flight::controllers::bundled_controller("mpc-start").unwrap()).unwrap();
    let dt = 1.0 / opts.tick_hz;
    let on_plant = AnyController::Mpc(Mpc::new(raw.clone(), &v, dt).unwrap());
    let model = Arc::new(AccelPlant::new(rigid(&v, 2), v.clone(), map(&v)));
    let on_model = AnyController::Mpc(Mpc::with_model(raw, &v, model, dt).unwrap());
    let a = fly_in(&on_plant, &v, &path, &opts, &Conditions::default(), 0).unwrap();
    let b = fly_in(&on_model, &v, &path, &opts, &Conditions::default(), 0).unwrap();
    let (ea, eb) = (a.metrics.position_mae(), b.metrics.position_mae());
    println!("position MAE {ea:.3e} m on the plant's model, {eb:.3e} m on the rigid-body AccelPlant");
    assert!(a.crash.is_none() && b.crash.is_none());
    assert!((eb - ea).abs() < 1e-6, "{eb} against {ea}");
}
