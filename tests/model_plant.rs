//! The model as a plant, end to end (#21): a `sysid::FlightModel` whose rotation is the vehicle's
//! own rigid body (gains 1/J and kappa/Jzz, no damping, bias or delay) flies the Crazyflie's
//! controllers as the continuous quadcopter does. What this checks is the plant's conventions
//! (motor order, torque signs, units, the step): a swapped motor or a sign flip crashes it.

use flight::conditions::Conditions;
use flight::trajectory::{Path, TrajectoryConfig};
use flight::{fly_in, fly_stepped};
use nalgebra::Vector3;
use quad_dynamics::params::RawVehicle;
use quad_dynamics::{SimOptions, Vehicle};
use sysid::{AxisModel, FlightModel, Identified, OutputError, Rotation, RotationalCoefficients, ThrustMap};

const VEHICLE: &str = include_str!("../configs/vehicles/crazyflie-identified.toml");

/// The vehicle's rigid body as an output-error model on its own translation.
fn rigid(v: &Vehicle) -> OutputError {
    let kappa = v.drag_torque_coeff / v.thrust_coeff;
    let w_hover = v.hover_speed();
    let axis =
        |gain: f64| AxisModel { gain, damping_1_s: 0.0, bias_rad_s2: 0.0, delay_steps: 0, rms_rad_s: 0.0 };
    let base = Identified {
        mass_kg: v.mass_kg,
        // Unused by the plant (it takes rotor speeds): a map that is valid.
        thrust: ThrustMap::Quadratic { k_t: 0.0075 },
        // The rotor drag at hover as linear body drag (sysid::vehicle's relation, inverted).
        drag_h_kg_s: 4.0 * v.rotor_drag_coeff * w_hover,
        drag_z_kg_s: 4.0 * v.induced_drag_coeff * w_hover,
        motor_tau_s: match v.motor {
            quad_dynamics::MotorModel::FirstOrder { tau_s } => tau_s,
            _ => 0.0,
        },
        motor_order: 1,
        arm_length_m: v.motor_offset_m * std::f64::consts::SQRT_2,
        rotational: RotationalCoefficients {
            gain: Vector3::zeros(),
            gyro: Vector3::zeros(),
            bias_rad_s2: Vector3::zeros(),
        },
        pwm_full: 65535.0,
    };
    OutputError { base, axes: [axis(1.0 / v.inertia.x), axis(1.0 / v.inertia.y), axis(kappa / v.inertia.z)] }
}

#[test]
fn the_rigid_body_as_a_model_flies_like_the_vehicle() {
    let raw: RawVehicle = toml::from_str(VEHICLE).unwrap();
    let vehicle = Vehicle::try_from(raw.clone()).unwrap();
    let model = FlightModel::new(Rotation::OutputError(rigid(&vehicle)), raw, 0.01, "test").unwrap();
    let opts = SimOptions { tick_hz: 100.0, substep_s: 1e-3, ..SimOptions::default() };
    // A 1 m circle at 1 m/s with a turn of the heading: every axis and the yaw torque are used.
    let path = Path::new(&TrajectoryConfig::Circle {
        radius_m: 1.0,
        altitude_m: 1.0,
        period_s: std::f64::consts::TAU,
        laps: 1.0,
        ramp_s: 1.0,
    })
    .unwrap();
    for name in ["cf-se3-tuned", "cf-lqr-tuned", "cf-pidff-tuned"] {
        let text = std::fs::read_to_string(format!("configs/controllers/crazyflie/{name}.toml")).unwrap();
        let c = control_pid::AnyController::from_toml(&text, &vehicle, 1.0 / opts.tick_hz).unwrap();
        let truth = fly_in(&c, &vehicle, &path, &opts, &Conditions::default(), 0).unwrap();
        let stepped = fly_stepped(&c, &model, &path, &opts, &Conditions::default()).unwrap();
        let (a, b) = (truth.metrics.position_mae(), stepped.metrics.position_mae());
        println!("{name}: position MAE {a:.3e} m on the vehicle, {b:.3e} m on the model");
        assert!(truth.crash.is_none() && stepped.crash.is_none(), "{name}");
        // The step is semi-implicit Euler at 100 Hz against RK4: close, not equal.
        assert!(b < 5e-3 && b < 30.0 * a.max(1e-4), "{name}: {b} against {a}");
        // A flipped yaw torque flies the position but turns away: 1.4 rad of yaw error on the star.
        assert!(
            stepped.metrics.attitude_mae() < 0.01,
            "{name}: attitude MAE {}",
            stepped.metrics.attitude_mae()
        );
        let end = stepped.record.samples.last().unwrap().state;
        assert!((end[2] - 1.0).abs() < 0.01, "{name} ends at z = {}", end[2]);
    }
}
