//! A trained policy (a feed-forward network of the task's observation, for example the mean of
//! Stable-Baselines3's PPO policy, exported by python/examples/export_policy.py) flown as a
//! controller in the project's flight loop: [`PolicyController`] observes the measured state
//! against the path at its own tick (the one it was trained at), acts, and holds the commands
//! in between, like any controller of `quadpinn fly`.
//!
//! The policy file (TOML):
//!
//! ```toml
//! format = "quadpinn-policy"
//! version = 1
//! activation = "tanh"        # between the layers; the last layer is linear
//! dt_s = 0.01                # the tick it was trained at
//! normalize_obs = true       # the environment's option it was trained with
//! action = "rotor_speeds"    # or "wrench"
//! [[layer]]                  # input to output; weight is (outputs x inputs)
//! weight = [[0.1, ...], ...]
//! bias = [0.0, ...]
//! ```
//!
//! An estimator's state has no rotor speeds (they read zero): the controller then observes its
//! own prediction of them, its commands through a first-order lag of the vehicle's motor time
//! constant.

use control_pid::{CascadeCommand, Controller};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use quad_dynamics::state::idx;
use quad_dynamics::{DynamicsError, FieldError, StateVector, Vehicle};
use serde::Deserialize;

use super::{ActionMode, Actuation, OBS_DIM};
use crate::trajectory::Path;

/// The largest layer a policy file may have (inputs or outputs).
pub const MAX_WIDTH: usize = 4096;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLayer {
    weight: Vec<Vec<f64>>,
    bias: Vec<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPolicy {
    format: String,
    version: u32,
    activation: String,
    dt_s: f64,
    normalize_obs: bool,
    action: String,
    layer: Vec<RawLayer>,
}

/// A feed-forward policy: tanh between its layers, linear at the end.
#[derive(Debug, Clone, PartialEq)]
pub struct Policy {
    layers: Vec<(DMatrix<f64>, DVector<f64>)>,
    /// The tick it acts at, s.
    pub dt_s: f64,
    /// Whether it reads normalised observations.
    pub normalize_obs: bool,
    /// What its actions mean.
    pub action: ActionMode,
}

impl Policy {
    /// Parses and checks a policy file: every bad field named (the first layer must take the
    /// 16 observations, the last give 4 actions, each layer's input the previous one's output).
    pub fn from_toml(text: &str) -> Result<Self, DynamicsError> {
        let raw: RawPolicy = toml::from_str(text).map_err(DynamicsError::Toml)?;
        let mut bad = Vec::new();
        let mut check = |ok: bool, name: String, value: String, expected: String| {
            if !ok {
                bad.push(FieldError { name, value, expected });
            }
        };
        check(
            raw.format == "quadpinn-policy",
            "format".into(),
            raw.format.clone(),
            "\"quadpinn-policy\"".into(),
        );
        check(raw.version == 1, "version".into(), raw.version.to_string(), "1".into());
        check(raw.activation == "tanh", "activation".into(), raw.activation.clone(), "\"tanh\"".into());
        check(
            raw.dt_s.is_finite() && raw.dt_s > 0.0 && raw.dt_s <= 1.0,
            "dt_s".into(),
            raw.dt_s.to_string(),
            "above 0, at most 1 s".into(),
        );
        let action = match raw.action.as_str() {
            "rotor_speeds" => ActionMode::RotorSpeeds,
            "wrench" => ActionMode::Wrench,
            other => {
                check(false, "action".into(), other.into(), "\"rotor_speeds\" or \"wrench\"".into());
                ActionMode::RotorSpeeds
            }
        };
        check(!raw.layer.is_empty(), "layer".into(), "none".into(), "at least one [[layer]]".into());
        let mut inputs = OBS_DIM;
        let mut layers = Vec::new();
        for (l, layer) in raw.layer.iter().enumerate() {
            let rows = layer.weight.len();
            let name = |f: &str| format!("layer[{l}].{f}");
            check(
                (1..=MAX_WIDTH).contains(&rows),
                name("weight"),
                format!("{rows} rows"),
                format!("1 to {MAX_WIDTH}"),
            );
            if let Some((r, row)) = layer.weight.iter().enumerate().find(|(_, row)| row.len() != inputs) {
                check(
                    false,
                    name(&format!("weight[{r}]")),
                    format!("{} values", row.len()),
                    format!("{inputs} (its inputs)"),
                );
            }
            check(
                layer.bias.len() == rows,
                name("bias"),
                format!("{} values", layer.bias.len()),
                format!("{rows} (its outputs)"),
            );
            let finite = layer.weight.iter().flatten().chain(&layer.bias).all(|v| v.is_finite());
            check(finite, name("weight and bias"), "a non-finite value".into(), "finite numbers".into());
            if rows > 0 && layer.weight.iter().all(|row| row.len() == inputs) && layer.bias.len() == rows {
                let w = DMatrix::from_fn(rows, inputs, |r, c| layer.weight[r][c]);
                layers.push((w, DVector::from_column_slice(&layer.bias)));
            }
            inputs = rows;
        }
        check(inputs == 4, "layer".into(), format!("{inputs} outputs of the last"), "4 (the actions)".into());
        if !bad.is_empty() {
            return Err(DynamicsError::InvalidParams(bad));
        }
        Ok(Self { layers, dt_s: raw.dt_s, normalize_obs: raw.normalize_obs, action })
    }

    /// The action of an observation (not yet clipped to [-1, 1]).
    pub fn act(&self, obs: &[f32; OBS_DIM]) -> [f64; 4] {
        let mut h = DVector::from_iterator(OBS_DIM, obs.iter().map(|v| f64::from(*v)));
        for (l, (w, b)) in self.layers.iter().enumerate() {
            h = w * h + b;
            if l + 1 < self.layers.len() {
                h.apply(|v| *v = v.tanh());
            }
        }
        [h[0], h[1], h[2], h[3]]
    }
}

/// A policy flown on `path` by the flight loop (Reference: the time; Measurement: the state the
/// loop gives, true or estimated).
#[derive(Debug, Clone)]
pub struct PolicyController {
    policy: Policy,
    actuation: Actuation,
    path: Path,
}

/// What a [`PolicyController`] keeps between ticks.
#[derive(Debug, Clone)]
pub struct PolicyState {
    /// When it acts next, s.
    next_t: f64,
    /// The commands it holds.
    held: [f64; 4],
    /// Its prediction of the rotor speeds (observed when the measurement has none).
    rotors: [f64; 4],
    /// The last tick's time, s.
    last_t: f64,
}

impl PolicyController {
    /// The controller of `policy` for `vehicle` (the scales it was trained with: the nominal
    /// vehicle's) along `path`.
    pub fn new(policy: Policy, vehicle: &Vehicle, path: Path) -> Self {
        let actuation = Actuation::new(vehicle, policy.action);
        Self { policy, actuation, path }
    }
}

impl Controller for PolicyController {
    type Reference = f64;
    type Measurement = StateVector;
    type Command = CascadeCommand;
    type State = PolicyState;

    fn init(&self, _x: &StateVector) -> PolicyState {
        let h = self.actuation.hover();
        PolicyState { next_t: f64::NEG_INFINITY, held: [h; 4], rotors: [h; 4], last_t: 0.0 }
    }

    fn update(&self, s: &mut PolicyState, t: &f64, x: &StateVector) -> CascadeCommand {
        let t = *t;
        // The predicted rotors follow the held commands over the time since the last tick.
        self.actuation.predict_rotors(&mut s.rotors, &s.held, t - s.last_t);
        s.last_t = t;
        if t >= s.next_t - 1e-9 {
            let measured = [0, 1, 2, 3].map(|i| x[idx::ROTOR + i]);
            let rotors = if measured.iter().all(|w| *w == 0.0) { s.rotors } else { measured };
            let r = self.path.at(t);
            let mut obs = [0f32; OBS_DIM];
            self.actuation.observe(
                x,
                &rotors,
                &r.position,
                &r.velocity,
                r.yaw,
                self.policy.normalize_obs,
                &mut obs,
            );
            let a = self.policy.act(&obs);
            s.held = if a.iter().all(|v| v.is_finite()) {
                self.actuation.commands(&a)
            } else {
                [self.actuation.hover(); 4]
            };
            s.next_t = if s.next_t.is_finite() { s.next_t + self.policy.dt_s } else { t + self.policy.dt_s };
        }
        CascadeCommand {
            rotor_speeds: s.held,
            clipped: false,
            thrust: f64::NAN,
            torque: Vector3::from_element(f64::NAN),
            attitude_sp: Matrix3::identity(),
            rate_sp: Vector3::zeros(),
        }
    }
}
