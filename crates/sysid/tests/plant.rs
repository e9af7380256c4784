//! The identified and learned models as plants (`sysid::plant`): a step is the protocol's step,
//! hover is an equilibrium of the unbiased physics, the model file reloads bit for bit, and a
//! corrupt model file names its field.

use nalgebra::{UnitQuaternion, Vector3};
use quad_dynamics::params::RawVehicle;
use quad_dynamics::state::{QuadState, idx};
use quad_dynamics::{SteppedPlant, simulate_stepped};
use sysid::models::AccelModel;
use sysid::protocol::{Predictor, STEPS, rollout};
use sysid::{
    AxisModel, FlightModel, MultiStepConfig, OutputError, Rotation, Variant, filtered_thrusts,
    train_multistep,
};

mod common;
use common::{flown_by, model};

fn crazyflie() -> RawVehicle {
    toml::from_str(include_str!("../../../configs/vehicles/crazyflie.toml")).unwrap()
}

fn oe(bias: f64) -> OutputError {
    let axis = |gain, damping_1_s, delay_steps| AxisModel {
        gain,
        damping_1_s,
        bias_rad_s2: bias,
        delay_steps,
        rms_rad_s: 0.0,
    };
    OutputError { base: model(), axes: [axis(3.0e4, 6.0, 3), axis(2.5e4, 8.0, 2), axis(400.0, 4.0, 4)] }
}

fn hybrid() -> sysid::MultiStep {
    let flight = flown_by(&oe(0.1), 400, 3.0, 0.0);
    let cfg = MultiStepConfig {
        variant: Variant::Hybrid,
        hidden: vec![6],
        history_steps: 4,
        stride: 7,
        max_epochs: 2,
        validation_flights: vec![],
        ..MultiStepConfig::default()
    };
    train_multistep(&oe(0.1), std::slice::from_ref(&flight), &cfg).unwrap().0
}

/// The plant-order rotor speeds whose thrusts (`b w^2`) are `thrusts` (M1..M4).
fn speeds(thrusts: &[f64; 4], b: f64) -> [f64; 4] {
    let mut w = [0.0; 4];
    for j in 0..4 {
        w[(j + 1) % 4] = (thrusts[j] / b).sqrt();
    }
    w
}

#[test]
fn a_step_of_the_plant_is_a_step_of_the_protocols_rollout() {
    let raw = crazyflie();
    let b = raw.rotors.thrust_coeff;
    for rotation in [Rotation::OutputError(oe(0.1)), Rotation::MultiStep(hybrid())] {
        let plant = FlightModel::new(rotation, raw.clone(), 0.01, "test").unwrap();
        let sig = flown_by(&oe(0.1), 200, 3.0, 0.4);
        // Steady-state thrusts of the logged commands: the plant's commands.
        let ss: Vec<[f64; 4]> =
            sig.pwm.iter().zip(&sig.vbat_v).map(|(p, v)| plant.rotor_thrusts_n(p, *v)).collect();
        let thrusts = filtered_thrusts(&plant, &sig.pwm, &sig.vbat_v, sig.dt_s);
        let want = rollout(&Predictor::Model(&plant), &sig, &thrusts, 0);
        let s0 = sig.state(0);
        let (roll, pitch, yaw) = s0.attitude.euler_angles();
        let x0 = QuadState {
            position: s0.position_m,
            velocity: s0.velocity_m_s,
            euler: Vector3::new(roll, pitch, yaw),
            omega: s0.body_rate_rad_s,
            rotor_speeds: speeds(&ss[0], b),
            rotor_accels: [0.0; 4],
        }
        .to_vector();
        let mut run = plant.start(&x0).unwrap();
        for (j, want) in want.iter().enumerate().take(STEPS) {
            let x = run.step(&speeds(&ss[j], b)).unwrap();
            let e = quad_dynamics::state::block(&x, idx::EULER);
            let q = UnitQuaternion::from_euler_angles(e.x, e.y, e.z);
            let tol = 1e-9;
            assert!((quad_dynamics::state::block(&x, idx::POS) - want.position_m).norm() < tol, "step {j}");
            assert!((quad_dynamics::state::block(&x, idx::VEL) - want.velocity_m_s).norm() < tol, "step {j}");
            assert!(q.angle_to(&want.attitude) < tol, "step {j}");
            assert!(
                (quad_dynamics::state::block(&x, idx::OMEGA) - want.body_rate_rad_s).norm() < tol,
                "step {j}"
            );
            let lagged = speeds(&thrusts[j], b);
            for i in 0..4 {
                assert!((x[idx::ROTOR + i] - lagged[i]).abs() < 1e-9 * lagged[i], "step {j} rotor {i}");
            }
        }
    }
}

#[test]
fn hover_is_an_equilibrium_of_the_unbiased_physics() {
    let plant = FlightModel::new(Rotation::OutputError(oe(0.0)), crazyflie(), 0.01, "test").unwrap();
    let v = plant.vehicle();
    let x0 = QuadState::at_rest(Vector3::new(0.3, -0.2, 1.0), v.hover_speed()).to_vector();
    let opts = quad_dynamics::SimOptions { tick_hz: 100.0, duration_s: 2.0, ..Default::default() };
    let hover = v.hover_speed();
    let rec = simulate_stepped(&plant, &x0, &opts, |_, _| [hover; 4]).unwrap();
    let end = rec.samples.last().unwrap().state;
    assert!((end - x0).fixed_rows::<12>(0).norm() < 1e-9, "drifted: {:?}", (end - x0).fixed_rows::<12>(0));
    // With a bias the body turns: the plant is not the rest state by construction.
    let biased = FlightModel::new(Rotation::OutputError(oe(0.1)), crazyflie(), 0.01, "test").unwrap();
    let rec = simulate_stepped(&biased, &x0, &opts, |_, _| [hover; 4]).unwrap();
    assert!(rec.samples.last().unwrap().state[idx::OMEGA].abs() > 0.01);
}

#[test]
fn a_model_file_reloads_bit_for_bit() {
    for rotation in [Rotation::OutputError(oe(0.1)), Rotation::MultiStep(hybrid())] {
        let plant = FlightModel::new(rotation, crazyflie(), 0.01, "trained on test flights").unwrap();
        let text = plant.to_json();
        let back = FlightModel::from_json(&text).unwrap();
        assert_eq!(back, plant);
        assert_eq!(back.to_json(), text);
        // And it flies the same bits.
        let x0 = QuadState::at_rest(Vector3::new(0.0, 0.0, 1.0), plant.vehicle().hover_speed()).to_vector();
        let opts = quad_dynamics::SimOptions { tick_hz: 100.0, duration_s: 1.0, ..Default::default() };
        let u = |t: f64, _: &quad_dynamics::StateVector| {
            [1500.0 + 30.0 * (7.0 * t).sin(), 1510.0, 1520.0, 1505.0]
        };
        let a = simulate_stepped(&plant, &x0, &opts, u).unwrap();
        let b = simulate_stepped(&back, &x0, &opts, u).unwrap();
        assert_eq!(a, b);
    }
}

fn file_error(text: &str) -> String {
    match FlightModel::from_json(text) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("accepted a corrupt model file"),
    }
}

#[test]
fn a_corrupt_model_file_names_what_is_wrong() {
    let text = FlightModel::new(Rotation::MultiStep(hybrid()), crazyflie(), 0.01, "test").unwrap().to_json();
    let mut json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut j = json.clone();
        f(&mut j);
        serde_json::to_string(&j).unwrap()
    };
    assert!(file_error("{ not json").contains("not a model file"));
    assert!(file_error(&edit(&|j| j["version"] = 2.into())).contains("this build reads version 1"));
    assert!(file_error(&edit(&|j| j["format"] = "weights".into())).contains("quadpinn-flight-model"));
    assert!(file_error(&edit(&|j| j["network"]["x_scale"][0] = (-1.0).into())).contains("network.x_scale"));
    assert!(
        file_error(&edit(&|j| {
            j["network"]["params"].as_array_mut().unwrap().pop();
        }))
        .contains("network.params")
    );
    assert!(
        file_error(&edit(&|j| j["network"]["history_steps"] = 40.into())).contains("network.history_steps")
    );
    assert!(
        file_error(&edit(&|j| j["rotation"][1]["delay_steps"] = 99.into())).contains("rotation.delay_steps")
    );
    assert!(file_error(&edit(&|j| j["step_s"] = 0.0.into())).contains("step_s"));
    assert!(file_error(&edit(&|j| j["translation"]["extra"] = 1.into())).contains("unknown field"));
    assert!(file_error(&edit(&|j| j["vehicle"]["mass_kg"] = (-1.0).into())).contains("mass_kg"));
    assert!(file_error(&edit(&|j| j["vehicle"]["rotors"]["layout"] = "plus".into())).contains("layout"));
    // A valid edit still reads (the checks are not blanket refusals).
    json["provenance"] = "edited".into();
    assert!(FlightModel::from_json(&serde_json::to_string(&json).unwrap()).is_ok());
}
