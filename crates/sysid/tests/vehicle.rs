//! The identified vehicle file: what the simulator's plant does with it must be what was
//! identified (hover, maximum thrust, linear drag).

use nalgebra::{UnitQuaternion, Vector3};
use quad_dynamics::params::{PAPER_VEHICLE_TOML, RawVehicle};
use quad_dynamics::state::{QuadState, idx};
use quad_dynamics::{Plant, Quadcopter, Vehicle, Wind};
use sysid::{
    FitOptions, Signals, SysIdError, ThrustForm, VehicleOptions, fit_options_for, identify, to_vehicle,
};

const GUESS: &str = include_str!("../../../configs/vehicles/crazyflie.toml");
const G: f64 = 9.80665;
const A: f64 = 0.01;
const B: f64 = -0.005;
const C: f64 = 0.006;
const D_H: f64 = 0.012;

/// A synthetic flight of the guessed vehicle: thrust a + b x + c x^2, horizontal drag d_h.
fn flight(m: f64) -> Signals {
    let n = 600;
    let mut sig = Signals::synthetic_empty("synthetic", 0.01, n);
    for k in 0..n {
        let s = k as f64;
        let pwm: [f64; 4] = std::array::from_fn(|i| 48_000.0 + 5000.0 * (0.07 * s + i as f64).sin());
        let v_bat = 3.9 - 0.3 * s / n as f64;
        let q = UnitQuaternion::from_euler_angles(0.1 * (0.05 * s).sin(), 0.1 * (0.03 * s).cos(), 0.2);
        let total: f64 = pwm
            .iter()
            .map(|u| {
                let x = u / 65535.0 * v_bat;
                A + B * x + C * x * x
            })
            .sum();
        let vel = Vector3::new(0.8 * (0.02 * s).sin(), 0.5 * (0.015 * s).cos(), 0.2 * (0.01 * s).sin());
        let vb = q.inverse_transform_vector(&vel);
        let force_b = Vector3::new(-D_H * vb.x, -D_H * vb.y, total);
        sig.pwm[k] = pwm;
        sig.vbat_v[k] = v_bat;
        sig.attitude[k] = q;
        sig.velocity_m_s[k] = vel;
        sig.accel_world_m_s2[k] = q * force_b / m - Vector3::new(0.0, 0.0, G);
        sig.body_rate_rad_s[k] = Vector3::new((0.11 * s).sin(), (0.13 * s).cos(), (0.05 * s).sin()) * 0.2;
    }
    sig
}

fn guess() -> RawVehicle {
    toml::from_str(GUESS).unwrap()
}

fn fitted(guess: &RawVehicle) -> (sysid::Identification, Signals) {
    let sig = flight(guess.mass_kg);
    let opts =
        FitOptions { form: ThrustForm::Polynomial, motor_tau_grid_s: vec![0.0], ..fit_options_for(guess) };
    (identify(std::slice::from_ref(&sig), &opts).unwrap(), sig)
}

#[test]
fn the_plant_of_the_identified_vehicle_has_the_identified_thrust_and_drag() {
    let guess = guess();
    let (id, sig) = fitted(&guess);
    let fit = to_vehicle(&id, std::slice::from_ref(&sig), &guess, &VehicleOptions::default()).unwrap();
    let vehicle = Vehicle::try_from(fit.vehicle.clone()).expect("a valid vehicle file");
    // The median voltage of the flight, and the thrust map at full command.
    assert!((fit.vbat_ref_v - 3.75).abs() < 1e-3, "{}", fit.vbat_ref_v);
    let x = fit.vbat_ref_v;
    let t_max = A + B * x + C * x * x;
    assert!((fit.thrust_max_n - t_max).abs() < 1e-9, "{} vs {t_max}", fit.thrust_max_n);
    assert!((vehicle.thrust_coeff * vehicle.speed_max.powi(2) - t_max).abs() < 1e-9);
    // The guess's rotor constant is kept (the rotor speed is not logged), the body drag is off.
    assert_eq!(vehicle.thrust_coeff, guess.rotors.thrust_coeff);
    assert_eq!(vehicle.drag_coeff, Vector3::zeros());

    // Hovering with a horizontal velocity: the plant's rotor drag is the identified -d_h v, and
    // the thrust carries the weight exactly.
    let plant = Quadcopter::new(vehicle.clone());
    let w_h = vehicle.hover_speed();
    let v = Vector3::new(1.5, -0.7, 0.0);
    let state = QuadState { velocity: v, rotor_speeds: [w_h; 4], ..QuadState::default() }.to_vector();
    let dx = plant.deriv(0.0, &state, &[w_h; 4], &Wind::default());
    let acc = Vector3::new(dx[idx::VEL], dx[idx::VEL + 1], dx[idx::VEL + 2]);
    let expected = -D_H * v / guess.mass_kg;
    assert!((acc - expected).norm() < 1e-9 * expected.norm(), "{acc:?} vs {expected:?}");
}

#[test]
fn a_guess_of_another_mass_or_a_vehicle_that_cannot_hover_is_refused() {
    let guess = guess();
    let (id, sig) = fitted(&guess);
    let mut heavier = guess.clone();
    heavier.mass_kg *= 1.5;
    let err = to_vehicle(&id, std::slice::from_ref(&sig), &heavier, &VehicleOptions::default()).unwrap_err();
    assert!(matches!(err, SysIdError::InvalidOption { field: "mass_kg", .. }), "{err}");
    // At 1.5 V the identified rotors give less than the hover thrust.
    let low = VehicleOptions { vbat_v: Some(1.5), ..VehicleOptions::default() };
    let err = to_vehicle(&id, std::slice::from_ref(&sig), &guess, &low).unwrap_err().to_string();
    assert!(err.contains("thrust map") && err.contains("hover"), "{err}");
    // The paper's vehicle has another arm.
    let paper: RawVehicle = toml::from_str(PAPER_VEHICLE_TOML).unwrap();
    let mut paper = paper;
    paper.mass_kg = guess.mass_kg;
    let err = to_vehicle(&id, std::slice::from_ref(&sig), &paper, &VehicleOptions::default()).unwrap_err();
    assert!(matches!(err, SysIdError::InvalidOption { field: "rotors.motor_offset_m", .. }), "{err}");
}

#[test]
fn with_a_rotor_speed_command_the_thrust_coefficient_and_motor_are_identified() {
    // The logged command is the rotor speed, PWM = 65535 w / w_full: the hover command's speed
    // carries the weight, the limit is w_full, and the motor is the identified lag.
    let guess = guess();
    let (mut id, sig) = fitted(&guess);
    id.model.motor_tau_s = 0.03;
    id.model.motor_order = 2;
    let w_full = 2500.0;
    let opts =
        VehicleOptions { vbat_v: Some(3.7), speed_full_rad_s: Some(w_full), ..VehicleOptions::default() };
    let fit = to_vehicle(&id, std::slice::from_ref(&sig), &guess, &opts).unwrap();
    let vehicle = Vehicle::try_from(fit.vehicle.clone()).unwrap();
    assert_eq!(vehicle.speed_max, w_full);
    let w_h = vehicle.hover_speed();
    let x = w_h / w_full * 3.7;
    let thrust = A + B * x + C * x * x;
    assert!((thrust - guess.mass_kg * guess.gravity_m_s2 / 4.0).abs() < 1e-9, "{thrust}");
    assert_eq!(vehicle.motor, quad_dynamics::MotorModel::SecondOrder { tau_s: 0.03, zeta: 1.0 });
    let source = fit.sources.iter().find(|s| s.field == "rotors.thrust_coeff").unwrap();
    assert_eq!(source.source, sysid::vehicle::Source::Identified);
    let bad = VehicleOptions { speed_full_rad_s: Some(f64::NAN), ..opts };
    let err = to_vehicle(&id, std::slice::from_ref(&sig), &guess, &bad).unwrap_err();
    assert!(matches!(err, SysIdError::InvalidOption { field: "speed_full_rad_s", .. }), "{err}");
}
