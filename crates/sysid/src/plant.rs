//! The identified and learned Crazyflie models as plants a controller flies, and their model file.
//!
//! A [`FlightModel`] is a rotational model of this crate (the output-error physics,
//! [`OutputError`], or a network trained on the multi-step loss, [`MultiStep`]) on the identified
//! translation, with the vehicle file it was identified as ([`crate::to_vehicle`]): the vehicle
//! gives the controllers their mass, geometry and rotor limits, and turns their rotor speed
//! commands into thrusts. It implements [`quad_dynamics::SteppedPlant`], not
//! [`quad_dynamics::Plant`]: the models were fitted on the log's grid with the protocol's
//! discretisation and read a history of commands (the delays, the network's input), so they are
//! stepped on that grid only.
//!
//! ## One step (the protocol's, [`crate::protocol`])
//!
//! With the rotor speed commands `w_cmd` (the plant's motor order) held over the step `dt`:
//!
//! ```text
//! T_ss,i = b clamp(w_cmd,i, w_min, w_max)^2             steady-state thrust (b: the vehicle's)
//! T_i   += alpha (T_ss,i - T_i),  alpha = 1 - exp(-dt / tau_m)   the model's motor lag
//! (a, w_dot) = the model's accelerations at the new row (its delays read earlier rows)
//! w += dt w_dot,  q = q Exp(w dt),  v += dt a,  p += dt v
//! ```
//!
//! The motors are numbered as the plant's X layout (0 front left, 1 front right, 2 rear right,
//! 3 rear left) and mapped to this crate's M1..M4 (front right, rear right, rear left, front left):
//! `M(j+1)` is plant motor `(j + 1) mod 4`, the spin directions agree. The state returned is the
//! plant's layout: ZYX Euler angles from the quaternion the step carries, the rotor speeds
//! `sqrt(T_i / b)` of the lagged thrusts. The memory starts in steady state: every earlier row
//! holds the thrusts of the start state's rotor speeds.
//!
//! There is no wind: the identified drag acts on the ground velocity, as in the logs' still air.
//!
//! ## The model file
//!
//! [`FlightModel::to_json`] writes, and [`FlightModel::from_json`] reads, a JSON document
//! `{"format": "quadpinn-flight-model", "version": 1, "name", "provenance", "step_s", "vehicle",
//! "translation", "rotation", "network"}` (`network` null for the output-error model). Every
//! number is written in the shortest form that reads back to the same bits, so a model reloads
//! bit for bit; reading validates every field and names the one at fault.

use nalgebra::{UnitQuaternion, Vector3};
use pinn_core::{Activation, Dense, DenseConfig};
use quad_dynamics::integrate::OdeState;
use quad_dynamics::params::{Layout, RawVehicle};
use quad_dynamics::rotation::euler_from_rotation;
use quad_dynamics::state::QuadState;
use quad_dynamics::{DynamicsError, PlantRun, RotorCommand, StateVector, SteppedPlant, Vehicle};
use serde::{Deserialize, Serialize};

use crate::error::SysIdError;
use crate::models::{Accel, AccelModel, Identified, RotationalCoefficients, State, ThrustMap, lag_alpha};
use crate::multistep::{MAX_HISTORY, MultiStep, Variant};
use crate::output_error::{AxisModel, OutputError};

/// The `format` of a model file.
pub const MODEL_FORMAT: &str = "quadpinn-flight-model";
/// The model file version this build writes and reads.
pub const MODEL_VERSION: u32 = 1;
/// Largest model file this build reads, bytes (a 256 x 8 network is about 10 MB of JSON).
pub const MAX_MODEL_BYTES: usize = 64 << 20;
/// Rows of thrust history a flight keeps (at least the longest delay or history).
const KEEP_ROWS: usize = 2 * MAX_HISTORY;

/// The rotational part of a [`FlightModel`].
// One per model, never in a collection: the size difference costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Rotation {
    /// The output-error physics (the row `output-error`).
    OutputError(OutputError),
    /// A network trained on the multi-step loss (`hybrid-ms`, `network-ms`, `physics-loss-ms`).
    MultiStep(MultiStep),
}

impl Rotation {
    fn model(&self) -> &dyn AccelModel {
        match self {
            Rotation::OutputError(m) => m,
            Rotation::MultiStep(m) => m,
        }
    }

    fn output_error(&self) -> &OutputError {
        match self {
            Rotation::OutputError(m) => m,
            Rotation::MultiStep(m) => m.base(),
        }
    }
}

/// An identified or learned model with its vehicle: a plant (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct FlightModel {
    name: String,
    provenance: String,
    step_s: f64,
    raw_vehicle: RawVehicle,
    vehicle: Vehicle,
    rotation: Rotation,
}

/// A field error of a model file.
fn bad(field: &'static str, value: impl ToString, expected: &'static str) -> SysIdError {
    SysIdError::InvalidOption { field, value: value.to_string(), expected }
}

impl FlightModel {
    /// The model `rotation` on the vehicle `raw_vehicle` (the identified vehicle file), stepped
    /// every `step_s` (the grid it was fitted on); `provenance` is written into its file.
    ///
    /// # Errors
    /// An invalid vehicle, a layout other than X (the models' torques are the X layout's), a step
    /// outside `[1e-4, 1]` s, or a model whose numbers are not finite.
    pub fn new(
        rotation: Rotation,
        raw_vehicle: RawVehicle,
        step_s: f64,
        provenance: &str,
    ) -> Result<Self, SysIdError> {
        let vehicle = Vehicle::try_from(raw_vehicle.clone())
            .map_err(|e| SysIdError::ModelFile(format!("vehicle: {e}")))?;
        if vehicle.layout != Layout::X {
            return Err(bad(
                "vehicle.rotors.layout",
                "plus",
                "\"x\": the models' torques are those of the X layout",
            ));
        }
        if !(step_s.is_finite() && (1e-4..=1.0).contains(&step_s)) {
            return Err(bad("step_s", step_s, "a step in [1e-4, 1] s"));
        }
        if rotation.model().motor_order() != 1 {
            return Err(bad(
                "motor_order",
                rotation.model().motor_order(),
                "1: the model file (version 1) and its stepping hold a first-order lag of the thrust",
            ));
        }
        let name = rotation.model().name().to_string();
        let model =
            FlightModel { name, provenance: provenance.to_string(), step_s, raw_vehicle, vehicle, rotation };
        model.to_file().check()?;
        Ok(model)
    }

    /// The model's name (its protocol row).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Where the model came from, as written into its file.
    pub fn provenance(&self) -> &str {
        &self.provenance
    }

    /// The rotational model.
    pub fn rotation(&self) -> &Rotation {
        &self.rotation
    }

    /// The vehicle file the model flies as.
    pub fn raw_vehicle(&self) -> &RawVehicle {
        &self.raw_vehicle
    }

    /// The model file (see the module docs).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(&self.to_file()).expect("a model file serialises")
    }

    /// Reads a model file written by [`FlightModel::to_json`].
    ///
    /// # Errors
    /// [`SysIdError::ModelFile`] for a document that is not a model file of this version (JSON
    /// syntax with its line and column, another format or version, a missing or unknown field),
    /// the field at fault for a value out of range.
    pub fn from_json(text: &str) -> Result<Self, SysIdError> {
        if text.len() > MAX_MODEL_BYTES {
            return Err(SysIdError::ModelFile(format!(
                "{} bytes: larger than any model this build writes (at most {MAX_MODEL_BYTES})",
                text.len()
            )));
        }
        #[derive(Deserialize)]
        struct Header {
            format: Option<String>,
            version: Option<u32>,
        }
        let header: Header = serde_json::from_str(text)
            .map_err(|e| SysIdError::ModelFile(format!("not a model file: {e}")))?;
        if header.format.as_deref() != Some(MODEL_FORMAT) {
            return Err(SysIdError::ModelFile(format!(
                "`format` is {:?}: expected \"{MODEL_FORMAT}\" (a file written by `quadpinn identify --model-out`)",
                header.format
            )));
        }
        if header.version != Some(MODEL_VERSION) {
            return Err(SysIdError::ModelFile(format!(
                "`version` is {:?}: this build reads version {MODEL_VERSION}",
                header.version
            )));
        }
        let file: ModelFileV1 =
            serde_json::from_str(text).map_err(|e| SysIdError::ModelFile(e.to_string()))?;
        file.check()?;
        let rotation = file.rotation()?;
        FlightModel::new(rotation, file.vehicle, file.step_s, &file.provenance)
    }

    fn to_file(&self) -> ModelFileV1 {
        let oe = self.rotation.output_error();
        let id = &oe.base;
        let network = match &self.rotation {
            Rotation::OutputError(_) => None,
            Rotation::MultiStep(m) => Some(NetworkFile {
                variant: m.variant.name().to_string(),
                hidden: m.net.config().hidden.clone(),
                activation: m.net.config().activation.name().to_string(),
                history_steps: m.history,
                x_mean: m.x_mean.clone(),
                x_scale: m.x_scale.clone(),
                params: m.params.clone(),
            }),
        };
        ModelFileV1 {
            format: MODEL_FORMAT.to_string(),
            version: MODEL_VERSION,
            name: self.name.clone(),
            provenance: self.provenance.clone(),
            step_s: self.step_s,
            vehicle: self.raw_vehicle.clone(),
            translation: TranslationFile {
                mass_kg: id.mass_kg,
                thrust: id.thrust,
                drag_h_kg_s: id.drag_h_kg_s,
                drag_z_kg_s: id.drag_z_kg_s,
                motor_tau_s: id.motor_tau_s,
                arm_length_m: id.arm_length_m,
                pwm_full: id.pwm_full,
                one_step_gain: id.rotational.gain.into(),
                one_step_gyro: id.rotational.gyro.into(),
                one_step_bias_rad_s2: id.rotational.bias_rad_s2.into(),
            },
            rotation: oe.axes,
            network,
        }
    }

    /// Rotor thrusts (this crate's order M1..M4) of plant-order rotor speeds.
    fn thrusts(&self, speeds: &RotorCommand) -> [f64; 4] {
        let v = &self.vehicle;
        std::array::from_fn(|j| v.thrust_coeff * speeds[(j + 1) % 4].clamp(v.speed_min, v.speed_max).powi(2))
    }
}

impl AccelModel for FlightModel {
    fn name(&self) -> &str {
        &self.name
    }
    fn rotor_thrusts_n(&self, pwm: &[f64; 4], vbat_v: f64) -> [f64; 4] {
        self.rotation.model().rotor_thrusts_n(pwm, vbat_v)
    }
    fn motor_time_constant_s(&self) -> f64 {
        self.rotation.model().motor_time_constant_s()
    }
    fn motor_order(&self) -> usize {
        self.rotation.model().motor_order()
    }
    fn accel_from_thrusts(&self, state: &State, thrusts_n: &[f64; 4]) -> Accel {
        self.rotation.model().accel_from_thrusts(state, thrusts_n)
    }
    fn accel_at(&self, state: &State, thrusts: &[[f64; 4]], row: usize) -> Accel {
        self.rotation.model().accel_at(state, thrusts, row)
    }
}

impl SteppedPlant for FlightModel {
    fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    fn step_s(&self) -> f64 {
        self.step_s
    }

    fn start(&self, x0: &StateVector) -> Result<Box<dyn PlantRun + '_>, DynamicsError> {
        if let Some(component) = x0.first_non_finite() {
            return Err(DynamicsError::NonFinite { t_s: 0.0, component });
        }
        let q = QuadState::from_vector(x0);
        let state = State {
            position_m: q.position,
            velocity_m_s: q.velocity,
            attitude: UnitQuaternion::from_euler_angles(q.euler.x, q.euler.y, q.euler.z),
            body_rate_rad_s: q.omega,
        };
        let alpha = lag_alpha(self.motor_time_constant_s(), self.step_s);
        let mut thrusts = Vec::with_capacity(2 * KEEP_ROWS);
        thrusts.push(self.thrusts(&q.rotor_speeds));
        Ok(Box::new(ModelRun { model: self, state, thrusts, alpha }))
    }
}

/// One flight of a [`FlightModel`].
struct ModelRun<'a> {
    model: &'a FlightModel,
    state: State,
    /// The lagged thrusts of the last rows (M1..M4), the newest last.
    thrusts: Vec<[f64; 4]>,
    alpha: f64,
}

impl PlantRun for ModelRun<'_> {
    fn step(&mut self, u: &RotorCommand) -> Result<StateVector, DynamicsError> {
        let m = self.model;
        let ss = m.thrusts(u);
        let last = *self.thrusts.last().expect("a row");
        self.thrusts.push(std::array::from_fn(|i| last[i] + self.alpha * (ss[i] - last[i])));
        if self.thrusts.len() > 2 * KEEP_ROWS {
            // The oldest rows no delay reads (rows before the first read the first).
            self.thrusts.drain(..self.thrusts.len() - KEEP_ROWS);
        }
        let row = self.thrusts.len() - 1;
        let s = &mut self.state;
        let a = m.accel_at(s, &self.thrusts, row);
        crate::protocol::step(s, &a, m.step_s, true);
        let b = m.vehicle.thrust_coeff;
        let t = &self.thrusts[row];
        let mut rotor_speeds = [0.0; 4];
        for j in 0..4 {
            rotor_speeds[(j + 1) % 4] = (t[j].max(0.0) / b).sqrt();
        }
        Ok(QuadState {
            position: s.position_m,
            velocity: s.velocity_m_s,
            euler: euler_from_rotation(s.attitude.to_rotation_matrix().matrix()),
            omega: s.body_rate_rad_s,
            rotor_speeds,
            rotor_accels: [0.0; 4],
        }
        .to_vector())
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFileV1 {
    format: String,
    version: u32,
    name: String,
    provenance: String,
    step_s: f64,
    vehicle: RawVehicle,
    translation: TranslationFile,
    rotation: [AxisModel; 3],
    network: Option<NetworkFile>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TranslationFile {
    mass_kg: f64,
    thrust: ThrustMap,
    drag_h_kg_s: f64,
    drag_z_kg_s: f64,
    motor_tau_s: f64,
    arm_length_m: f64,
    pwm_full: f64,
    /// The one-step rotational fit (not flown: the rotation is the output-error model's).
    one_step_gain: [f64; 3],
    one_step_gyro: [f64; 3],
    one_step_bias_rad_s2: [f64; 3],
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct NetworkFile {
    variant: String,
    hidden: Vec<usize>,
    activation: String,
    history_steps: usize,
    x_mean: Vec<f64>,
    x_scale: Vec<f64>,
    params: Vec<f64>,
}

impl ModelFileV1 {
    /// Every number in range (the structure is checked by serde, the vehicle by its own type).
    fn check(&self) -> Result<(), SysIdError> {
        let tr = &self.translation;
        let finite = [
            ("translation.drag_h_kg_s", tr.drag_h_kg_s),
            ("translation.drag_z_kg_s", tr.drag_z_kg_s),
            ("translation.one_step_gain", tr.one_step_gain.iter().sum()),
            ("translation.one_step_gyro", tr.one_step_gyro.iter().sum()),
            ("translation.one_step_bias_rad_s2", tr.one_step_bias_rad_s2.iter().sum()),
        ];
        for (field, v) in finite {
            if !v.is_finite() {
                return Err(bad(field, v, "finite numbers"));
            }
        }
        let thrust = match tr.thrust {
            ThrustMap::Quadratic { k_t } => [k_t, 0.0, 0.0],
            ThrustMap::Polynomial { a, b, c } | ThrustMap::PwmPolynomial { a, b, c } => [a, b, c],
        };
        if thrust.iter().any(|v| !v.is_finite()) {
            return Err(bad("translation.thrust", format!("{thrust:?}"), "finite coefficients"));
        }
        for (field, v) in [
            ("translation.mass_kg", tr.mass_kg),
            ("translation.arm_length_m", tr.arm_length_m),
            ("translation.pwm_full", tr.pwm_full),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(field, v, "a finite number > 0"));
            }
        }
        if !(tr.motor_tau_s.is_finite() && (0.0..=1.0).contains(&tr.motor_tau_s)) {
            return Err(bad("translation.motor_tau_s", tr.motor_tau_s, "a time constant in [0, 1] s"));
        }
        for a in &self.rotation {
            if ![a.gain, a.damping_1_s, a.bias_rad_s2, a.rms_rad_s].iter().all(|v| v.is_finite()) {
                return Err(bad(
                    "rotation",
                    format!("{:?}", [a.gain, a.damping_1_s, a.bias_rad_s2]),
                    "finite numbers",
                ));
            }
            if a.delay_steps > MAX_HISTORY {
                return Err(bad("rotation.delay_steps", a.delay_steps, "at most 32 steps"));
            }
        }
        if let Some(n) = &self.network {
            if Variant::ALL.iter().all(|v| v.name() != n.variant) {
                return Err(bad("network.variant", &n.variant, "hybrid-ms, network-ms or physics-loss-ms"));
            }
            if Activation::from_name(&n.activation).is_none() {
                return Err(bad("network.activation", &n.activation, "tanh, sigmoid, sin or softplus"));
            }
            if !(1..=MAX_HISTORY).contains(&n.history_steps) {
                return Err(bad("network.history_steps", n.history_steps, "in 1..=32"));
            }
            if n.hidden.is_empty() || n.hidden.len() > 8 || n.hidden.iter().any(|w| !(1..=256).contains(w)) {
                return Err(bad(
                    "network.hidden",
                    format!("{:?}", n.hidden),
                    "1 to 8 widths, each in 1..=256",
                ));
            }
            let inputs = 3 + 3 * n.history_steps + 1;
            if n.x_mean.len() != inputs || n.x_scale.len() != inputs {
                return Err(bad(
                    "network.x_mean",
                    format!("{} and {} values", n.x_mean.len(), n.x_scale.len()),
                    "3 + 3 history_steps + 1 values each in x_mean and x_scale",
                ));
            }
            if n.x_mean.iter().any(|v| !v.is_finite()) {
                return Err(bad("network.x_mean", "a non-finite value", "finite numbers"));
            }
            if n.x_scale.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(bad("network.x_scale", "a value not finite and > 0", "finite numbers > 0"));
            }
            if n.params.iter().any(|v| !v.is_finite()) {
                return Err(bad("network.params", "a non-finite value", "finite numbers"));
            }
        }
        Ok(())
    }

    /// The rotational model of a checked file.
    fn rotation(&self) -> Result<Rotation, SysIdError> {
        let tr = &self.translation;
        let base = Identified {
            mass_kg: tr.mass_kg,
            thrust: tr.thrust,
            drag_h_kg_s: tr.drag_h_kg_s,
            drag_z_kg_s: tr.drag_z_kg_s,
            motor_tau_s: tr.motor_tau_s,
            motor_order: 1,
            arm_length_m: tr.arm_length_m,
            rotational: RotationalCoefficients {
                gain: Vector3::from(tr.one_step_gain),
                gyro: Vector3::from(tr.one_step_gyro),
                bias_rad_s2: Vector3::from(tr.one_step_bias_rad_s2),
            },
            pwm_full: tr.pwm_full,
        };
        let oe = OutputError { base, axes: self.rotation };
        let Some(n) = &self.network else { return Ok(Rotation::OutputError(oe)) };
        let variant = *Variant::ALL.iter().find(|v| v.name() == n.variant).expect("checked");
        let net = Dense::new(DenseConfig {
            inputs: 3 + 3 * n.history_steps + 1,
            hidden: n.hidden.clone(),
            outputs: 3,
            activation: Activation::from_name(&n.activation).expect("checked"),
        })?;
        if n.params.len() != net.n_params() {
            return Err(bad(
                "network.params",
                format!("{} values", n.params.len()),
                "as many weights as the network has (hidden, history_steps)",
            ));
        }
        Ok(Rotation::MultiStep(MultiStep {
            name: self.name.clone(),
            variant,
            base: oe,
            net,
            params: n.params.clone(),
            history: n.history_steps,
            x_mean: n.x_mean.clone(),
            x_scale: n.x_scale.clone(),
        }))
    }
}
