//! The task of the reinforcement-learning environments (the Python package's `quadpinn/Hover-v0`
//! and `quadpinn/Track-v0`, docs/python.md): a vehicle follows a sampled reference, an action in
//! [-1, 1]^4 becomes rotor speed commands held for one tick, and each tick gives an observation,
//! a reward and whether the episode ended. No IO and no threads: a [`Task`] is shared, read-only,
//! by any number of [`Episode`]s (one per vehicle), which a caller steps on one thread or many.
//!
//! The definitions (the same as the module docstring of python/quadpinn/envs.py):
//! - observation ([`OBS_DIM`] = 16): `p - p_ref` (m), `v - v_ref` (m/s), roll and pitch (rad),
//!   `yaw - yaw_ref` wrapped to (-pi, pi], body rates (rad/s), `(w - w_hover) / dw`; a
//!   non-finite entry reads 0; optionally divided by [`OBS_SCALE`] and clipped to +-[`OBS_CLIP`];
//! - action: rotor speeds `w_hover + a dw`, `dw = min(w_max - w_hover, w_hover - w_min)`, or a
//!   wrench (thrust `m g (1 + a_0)`, torques `a_1..3` times `(d m g / 8, d m g / 8, (c / b) m g / 8)`)
//!   mixed by [`quad_dynamics::Mixer`];
//! - reward: `1 - 0.5 min(|e_p|, 1) - 0.2 min(|e_v| / 2, 1) - 0.1 min(|omega| / 5, 1)
//!   - 0.05 |a|^2 / 4 - w_yaw min(|e_yaw| / pi, 1)` per tick in the air (`w_yaw` =
//!   [`TaskOptions::yaw_weight`], 0 by default), `-`[`CRASH_PENALTY`] on the tick that crashes;
//! - realism ([`TaskOptions`]): wind with a realisation per episode, the vehicle drawn per episode
//!   ([`Randomization`]), a latency of whole ticks, and the observation made of an estimate
//!   instead of the true state: the project's sensors ([`SensorProfile`]: IMU at the tick with
//!   motion capture, or GNSS, barometer and magnetometer) into its error-state EKF, as the
//!   controllers fly in the realistic conditions (the rotor entries then the task's prediction
//!   of the rotors from its own commands, [`Actuation::predict_rotors`]); the reward and the ends
//!   stay of the true state;
//! - terminated: below the ground, roll or pitch beyond the tilt limit, a position error beyond
//!   the error limit on an axis, or a non-finite state ([`CrashReason`]); truncated: the
//!   reference's last sample reached without a crash.
//!
//! ```
//! use flight::rl::{Reference, Task, TaskOptions};
//! use nalgebra::Vector3;
//! use quad_dynamics::Vehicle;
//!
//! let target = Reference::hover(Vector3::new(0.0, 0.0, 1.5), 100);
//! let task = Task::new(Vehicle::paper(), target, TaskOptions::default()).unwrap();
//! let mut ep = task.episode(task.start(), 0);
//! let mut ret = 0.0;
//! loop {
//!     let s = task.step(&mut ep, &[0.0; 4]); // a = 0: hover speeds
//!     ret += s.reward;
//!     if s.terminated || s.truncated {
//!         break;
//!     }
//! }
//! assert!(ret > 99.0, "hovering at the target earns almost 1 a tick: {ret}");
//! ```

use std::collections::VecDeque;

use nalgebra::{Vector3, Vector4};
use quad_dynamics::rotation::wrap_angle;
use quad_dynamics::state::idx;
use quad_dynamics::{
    DynamicsError, FieldError, IntegratorMemory, Mixer, MotorModel, Quadcopter, Rk4, SimOptions, StateVector,
    Tick, Vehicle, Wind, WindConfig, integrate_held,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::conditions::{InLoop, MismatchConfig, SensorProfile, wind_of};
use crate::fly::InLoopState;

pub mod policy;

/// Length of an observation.
pub const OBS_DIM: usize = 16;
/// Penalty on the tick that crashes.
pub const CRASH_PENALTY: f64 = 10.0;
/// The scales of a normalised observation: position error 1 m, velocity error 2 m/s, roll and
/// pitch 0.5 rad, yaw error pi rad, body rates 5 rad/s, rotors 1 (already normalised).
pub const OBS_SCALE: [f64; OBS_DIM] =
    [1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 0.5, 0.5, std::f64::consts::PI, 5.0, 5.0, 5.0, 1.0, 1.0, 1.0, 1.0];
/// The bound of a normalised observation.
pub const OBS_CLIP: f64 = 10.0;

/// What an action means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ActionMode {
    /// Rotor speed commands about hover.
    #[default]
    RotorSpeeds,
    /// Collective thrust and body torques, mixed into rotor speeds.
    Wrench,
}

/// Why an episode was terminated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CrashReason {
    /// Below the ground (z < 0).
    Ground,
    /// Roll or pitch beyond the tilt limit.
    Tilt,
    /// A position error beyond the error limit on an axis.
    Error,
    /// The state stopped being finite.
    NonFinite,
}

impl CrashReason {
    /// `ground`, `tilt`, `error`, `non_finite`.
    pub fn name(self) -> &'static str {
        match self {
            CrashReason::Ground => "ground",
            CrashReason::Tilt => "tilt",
            CrashReason::Error => "error",
            CrashReason::NonFinite => "non_finite",
        }
    }
}

/// The reference sampled at the ticks `0, dt, ..., steps dt`: position (m), velocity (m/s), yaw (rad).
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Positions, one per tick and one more.
    pub position: Vec<Vector3<f64>>,
    /// Velocities.
    pub velocity: Vec<Vector3<f64>>,
    /// Yaw angles.
    pub yaw: Vec<f64>,
}

impl Reference {
    /// Holding `target` at yaw 0 for `steps` ticks.
    pub fn hover(target: Vector3<f64>, steps: usize) -> Self {
        Self {
            position: vec![target; steps + 1],
            velocity: vec![Vector3::zeros(); steps + 1],
            yaw: vec![0.0; steps + 1],
        }
    }

    /// Ticks of an episode: the samples less one.
    pub fn steps(&self) -> usize {
        self.position.len().saturating_sub(1)
    }
}

/// What varies from episode to episode (domain randomisation, as sim-to-real work uses it): each
/// factor drawn uniformly in `[1 - r, 1 + r]` at the episode's start from its seed (the inertia's
/// three axes independently), the flown vehicle the nominal one times them
/// ([`MismatchConfig::apply`]); the actions and observations keep the nominal vehicle's scales
/// (the policy does not know the draw). All zero: the nominal vehicle in every episode.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Randomization {
    /// Mass, in [0, 0.5].
    pub mass: f64,
    /// Each principal inertia, in [0, 0.5].
    pub inertia: f64,
    /// Thrust (and drag-torque) coefficient, in [0, 0.5].
    pub thrust: f64,
    /// Motor time constant, in [0, 0.9].
    pub motor_time: f64,
}

impl Randomization {
    /// Every fraction out of its range, named `randomize.FIELD`.
    pub fn check(&self) -> Vec<FieldError> {
        [
            ("mass", self.mass, 0.5),
            ("inertia", self.inertia, 0.5),
            ("thrust", self.thrust, 0.5),
            ("motor_time", self.motor_time, 0.9),
        ]
        .into_iter()
        .filter(|(_, v, hi)| !(0.0..=*hi).contains(v))
        .map(|(name, v, hi)| FieldError {
            name: format!("randomize.{name}"),
            value: v.to_string(),
            expected: format!("0 to {hi}"),
        })
        .collect()
    }

    /// The vehicle of one draw from `seed` (None when nothing is randomised).
    pub fn draw(&self, nominal: &Vehicle, seed: u64) -> Option<Vehicle> {
        if *self == Self::default() {
            return None;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut draw = |r: f64| 1.0 + r * (2.0 * rng.random::<f64>() - 1.0);
        let mismatch = MismatchConfig {
            mass_factor: draw(self.mass),
            inertia_factor: [draw(self.inertia), draw(self.inertia), draw(self.inertia)],
            thrust_coeff_factor: draw(self.thrust),
            motor_time_factor: draw(self.motor_time),
            ..MismatchConfig::default()
        };
        Some(mismatch.apply(nominal))
    }
}

/// The options of a task.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskOptions {
    /// Tick, s.
    pub dt: f64,
    /// Largest RK4 sub-step, s.
    pub substep_s: f64,
    /// What an action means.
    pub action: ActionMode,
    /// Roll or pitch beyond this ends the episode, rad.
    pub max_tilt_rad: f64,
    /// A position error beyond this on an axis ends the episode, m.
    pub max_error_m: f64,
    /// Observations divided by [`OBS_SCALE`] and clipped to +-[`OBS_CLIP`].
    pub normalize_obs: bool,
    /// The wind, a realisation of its own per episode (its seed moved by the episode's).
    pub wind: WindConfig,
    /// What varies per episode.
    pub randomize: Randomization,
    /// Whole ticks between an action and the tick whose commands it sets (hover commands before).
    pub latency_ticks: usize,
    /// Weight of the yaw error's cost in the reward, `w_yaw min(|e_yaw| / pi, 1)`, in [0, 0.15]
    /// (at most 0.15: a tick in the air still earns at least 0, so staying up beats crashing).
    pub yaw_weight: f64,
    /// The observation's source: `None` the true state; a sensor suite, the estimate of the
    /// error-state EKF matched to it (IMU at the tick; the sensors' noise from the episode's seed).
    pub sensors: Option<SensorProfile>,
}

impl Default for TaskOptions {
    /// The environments' defaults: 10 ms ticks in 1 ms sub-steps, rotor speeds, 90 degrees, 5 m.
    fn default() -> Self {
        Self {
            dt: 0.01,
            substep_s: 1e-3,
            action: ActionMode::RotorSpeeds,
            max_tilt_rad: std::f64::consts::FRAC_PI_2,
            max_error_m: 5.0,
            normalize_obs: false,
            wind: WindConfig::None,
            randomize: Randomization::default(),
            latency_ticks: 0,
            yaw_weight: 0.0,
            sensors: None,
        }
    }
}

/// One vehicle's episode: its state and what the task keeps of it.
#[derive(Debug, Clone)]
pub struct Episode {
    /// The plant state.
    pub x: StateVector,
    /// Ticks since the reset.
    pub k: usize,
    memory: IntegratorMemory,
    /// Why the plant stopped (its state stopped being finite), once it did: it is frozen then.
    pub failed: Option<String>,
    /// Why the last tick ended the episode, if it crashed.
    pub crash: Option<CrashReason>,
    /// The randomised vehicle of this episode (None: the task's nominal one).
    plant: Option<Box<Quadcopter>>,
    /// This episode's wind realisation (None: the task's, still air by default).
    wind: Option<Wind>,
    /// Commands waiting for their tick (the latency).
    queue: VecDeque<[f64; 4]>,
    /// The estimator and what it observed, when the task observes an estimate.
    sensing: Option<Box<Sensing>>,
}

/// An episode's estimator (the sensors' and filter's state) and the predicted rotor speeds.
#[derive(Debug, Clone)]
struct Sensing {
    estimator: InLoopState,
    rotors: [f64; 4],
}

impl Episode {
    /// An episode of the nominal vehicle in the task's still air from `x` at t = 0, without
    /// latency ([`Task::episode`] draws what a task randomises).
    pub fn new(x: StateVector) -> Self {
        Self {
            x,
            k: 0,
            memory: IntegratorMemory::default(),
            failed: None,
            crash: None,
            plant: None,
            wind: None,
            queue: VecDeque::new(),
            sensing: None,
        }
    }

    /// The estimate the observation is made of at the episode's tick, when the task observes one.
    pub fn estimate(&self) -> Option<StateVector> {
        self.sensing.as_ref().map(|s| s.estimator.estimate())
    }

    /// The vehicle this episode flies, if it was randomised.
    pub fn vehicle(&self) -> Option<&Vehicle> {
        self.plant.as_ref().map(|p| p.vehicle())
    }
}

/// What one tick gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// The tick's reward.
    pub reward: f64,
    /// It crashed ([`Episode::crash`] says why).
    pub terminated: bool,
    /// The reference's end reached without a crash.
    pub truncated: bool,
}

/// How an action in [-1, 1]^4 becomes rotor speed commands on a vehicle (its nominal scales), and
/// how an observation is made of a state: shared by the task and a trained policy flown as a
/// controller ([`policy::PolicyController`]).
#[derive(Debug, Clone)]
pub struct Actuation {
    action: ActionMode,
    hover: f64,
    dw: f64,
    mg: f64,
    torque_scale: Vector3<f64>,
    mixer: Mixer,
    /// The time constant of the rotor prediction (the vehicle's motor's), s.
    motor_tau_s: f64,
}

impl Actuation {
    /// The scales of `vehicle` for `action`.
    pub fn new(vehicle: &Vehicle, action: ActionMode) -> Self {
        let hover = vehicle.hover_speed();
        let dw = (vehicle.speed_max - hover).min(hover - vehicle.speed_min);
        let mg = vehicle.mass_kg * vehicle.gravity;
        let torque_scale = Vector3::new(
            0.125 * vehicle.motor_offset_m * mg,
            0.125 * vehicle.motor_offset_m * mg,
            0.125 * vehicle.drag_torque_coeff / vehicle.thrust_coeff * mg,
        );
        let motor_tau_s = match vehicle.motor {
            MotorModel::None => 0.0,
            MotorModel::FirstOrder { tau_s } | MotorModel::SecondOrder { tau_s, .. } => tau_s,
        };
        Self { action, hover, dw, mg, torque_scale, mixer: Mixer::new(vehicle), motor_tau_s }
    }

    /// The rotor speeds predicted `elapsed_s` after `rotors` with `commands` held: a first-order
    /// lag of the vehicle's motor time constant (what an estimator's state, which has no rotor
    /// speeds, is observed with).
    pub fn predict_rotors(&self, rotors: &mut [f64; 4], commands: &[f64; 4], elapsed_s: f64) {
        let alpha =
            if self.motor_tau_s > 0.0 { 1.0 - (-elapsed_s.max(0.0) / self.motor_tau_s).exp() } else { 1.0 };
        for (w, c) in rotors.iter_mut().zip(commands) {
            *w += alpha * (c - *w);
        }
    }

    /// The rotor speed commands of an action (each entry clamped to [-1, 1] first).
    pub fn commands(&self, a: &[f64; 4]) -> [f64; 4] {
        let a = a.map(|a| a.clamp(-1.0, 1.0));
        match self.action {
            ActionMode::RotorSpeeds => a.map(|a| self.hover + self.dw * a),
            ActionMode::Wrench => {
                let wrench = Vector4::new(
                    self.mg * (1.0 + a[0]),
                    a[1] * self.torque_scale.x,
                    a[2] * self.torque_scale.y,
                    a[3] * self.torque_scale.z,
                );
                self.mixer.mix(&wrench).speeds
            }
        }
    }

    /// The observation of state `x` against the reference `(p, v, yaw)` with `rotors` as the
    /// rotor speeds (the state's own, or a prediction where an estimate has none).
    #[allow(clippy::too_many_arguments)]
    pub fn observe(
        &self,
        x: &StateVector,
        rotors: &[f64; 4],
        p: &Vector3<f64>,
        v: &Vector3<f64>,
        yaw: f64,
        normalize: bool,
        out: &mut [f32; OBS_DIM],
    ) {
        let pi = std::f64::consts::PI;
        let mut o = [0.0f64; OBS_DIM];
        for i in 0..3 {
            o[i] = x[idx::POS + i] - p[i];
            o[3 + i] = x[idx::VEL + i] - v[i];
            o[9 + i] = x[idx::OMEGA + i];
        }
        o[6] = x[idx::EULER];
        o[7] = x[idx::EULER + 1];
        o[8] = pi - (pi - (x[idx::EULER + 2] - yaw)).rem_euclid(2.0 * pi);
        for i in 0..4 {
            o[12 + i] = (rotors[i] - self.hover) / self.dw;
        }
        for (i, (o, out)) in o.iter().zip(out.iter_mut()).enumerate() {
            let o = if o.is_finite() { *o } else { 0.0 };
            let o = if normalize { (o / OBS_SCALE[i]).clamp(-OBS_CLIP, OBS_CLIP) } else { o };
            *out = o as f32;
        }
    }

    /// The hover speed of the vehicle the scales are of, rad/s.
    pub fn hover(&self) -> f64 {
        self.hover
    }
}

/// A task: the plant, the reference and the options, shared by every episode.
#[derive(Debug, Clone)]
pub struct Task {
    plant: Quadcopter,
    reference: Reference,
    opts: TaskOptions,
    actuation: Actuation,
    /// The sensors and filter of an estimated observation.
    in_loop: Option<InLoop>,
}

impl Task {
    /// Checks the tick and sub-step (as the simulator does), the limits, the randomisation, the
    /// latency and the wind.
    pub fn new(vehicle: Vehicle, reference: Reference, opts: TaskOptions) -> Result<Self, DynamicsError> {
        SimOptions { tick_hz: 1.0 / opts.dt, substep_s: opts.substep_s, duration_s: opts.dt, latency_s: 0.0 }
            .validate()?;
        let mut bad = Vec::new();
        let mut check = |ok: bool, name: &str, value: String, expected: &str| {
            if !ok {
                bad.push(FieldError { name: name.into(), value, expected: expected.into() });
            }
        };
        check(opts.max_tilt_rad > 0.0, "max_tilt_rad", opts.max_tilt_rad.to_string(), "> 0");
        check(opts.max_error_m > 0.0, "max_error_m", opts.max_error_m.to_string(), "> 0");
        let n = reference.position.len();
        check(n >= 2, "reference", format!("{n} samples"), "at least 2 (one tick)");
        check(
            reference.velocity.len() == n && reference.yaw.len() == n,
            "reference",
            format!("{n} positions, {} velocities, {} yaws", reference.velocity.len(), reference.yaw.len()),
            "as many of each",
        );
        check(opts.latency_ticks <= 100, "latency_ticks", opts.latency_ticks.to_string(), "0 to 100");
        check(
            (0.0..=0.15).contains(&opts.yaw_weight),
            "yaw_weight",
            opts.yaw_weight.to_string(),
            "0 to 0.15",
        );
        bad.extend(opts.randomize.check());
        if !bad.is_empty() {
            return Err(DynamicsError::InvalidParams(bad));
        }
        // The wind's own checks, on one realisation.
        wind_of(&opts.wind, 0, opts.dt)?;
        let actuation = Actuation::new(&vehicle, opts.action);
        let in_loop = opts.sensors.map(|p| InLoop::matched(p, 1.0 / opts.dt, vehicle.gravity)).transpose()?;
        Ok(Self { plant: Quadcopter::new(vehicle), reference, opts, actuation, in_loop })
    }

    /// The nominal plant.
    pub fn plant(&self) -> &Quadcopter {
        &self.plant
    }

    /// The reference.
    pub fn reference(&self) -> &Reference {
        &self.reference
    }

    /// The options.
    pub fn options(&self) -> &TaskOptions {
        &self.opts
    }

    /// The hover state at the reference's start (rotors at hover speed, yaw the reference's).
    pub fn start(&self) -> StateVector {
        let mut x = self.plant.hover_state(self.reference.position[0]);
        x[idx::EULER + 2] = self.reference.yaw[0];
        x
    }

    /// An episode from `x` at t = 0 with what the task randomises drawn from `seed`: the vehicle
    /// ([`Randomization`]), the wind realisation (covering the reference), the latency's queue
    /// (hover commands) and the sensors' noise (the filter started at `x`, its first IMU sample
    /// and fixes at t = 0, the rotors predicted at hover). The same seed gives the same episode.
    pub fn episode(&self, x: StateVector, seed: u64) -> Episode {
        let mut ep = Episode::new(x);
        ep.plant = self.opts.randomize.draw(self.plant.vehicle(), seed).map(|v| Box::new(Quadcopter::new(v)));
        if self.opts.wind != WindConfig::None {
            let duration = self.reference.steps() as f64 * self.opts.dt;
            // Checked in `new` for this config: a realisation of another seed or length is valid too.
            ep.wind = Some(wind_of(&self.opts.wind, seed, duration).expect("checked in Task::new"));
        }
        ep.queue = std::iter::repeat_n([self.actuation.hover; 4], self.opts.latency_ticks).collect();
        if let Some(il) = &self.in_loop {
            let plant = ep.plant.as_deref().unwrap_or(&self.plant);
            let estimator = il.start_at(seed, 0.0, &x, plant, ep.wind.as_ref().unwrap_or(&Wind::None));
            ep.sensing = Some(Box::new(Sensing { estimator, rotors: [self.actuation.hover; 4] }));
        }
        ep
    }

    /// The rotor speed commands of an action (clamped to [-1, 1]).
    pub fn commands(&self, a: &[f64; 4]) -> [f64; 4] {
        self.actuation.commands(a)
    }

    /// The actions' and observations' scales.
    pub fn actuation(&self) -> &Actuation {
        &self.actuation
    }

    /// One tick of `ep` with `action` (each entry clipped to [-1, 1]; the caller checks that they
    /// are finite): the plant integrated with the commands held, then the reward and the ends.
    pub fn step(&self, ep: &mut Episode, action: &[f64; 4]) -> StepOutcome {
        let a = action.map(|a| a.clamp(-1.0, 1.0));
        if ep.failed.is_none() {
            let sent = self.commands(&a);
            let mut u = sent;
            if self.opts.latency_ticks > 0 {
                ep.queue.push_back(u);
                u = ep.queue.pop_front().expect("latency_ticks commands queued");
            }
            // Tick k starts at k / hz, the simulators' tick times (quadpinn.Sim's, quad_dynamics::simulate's).
            let hz = 1.0 / self.opts.dt;
            let (t0, t1) = (ep.k as f64 / hz, (ep.k + 1) as f64 / hz);
            let plant = ep.plant.as_deref().unwrap_or(&self.plant);
            let r = integrate_held(
                plant,
                &Rk4,
                ep.wind.as_ref().unwrap_or(&Wind::None),
                &mut ep.x,
                t0,
                t1,
                self.opts.substep_s,
                &u,
                &mut ep.memory,
            );
            match r {
                Err(e) => ep.failed = Some(e.to_string()),
                Ok(()) => {
                    if let (Some(il), Some(s)) = (&self.in_loop, ep.sensing.as_deref_mut()) {
                        let wind = ep.wind.as_ref().unwrap_or(&Wind::None);
                        s.estimator.tick(il, &Tick::new(t1, &ep.x, plant, wind, &u));
                        self.actuation.predict_rotors(&mut s.rotors, &sent, t1 - t0);
                    }
                }
            }
        }
        ep.k += 1;
        let x = &ep.x;
        let (p, v, yaw_ref) = self.reference_at(ep);
        let failed = ep.failed.is_some() || x.iter().any(|v| !v.is_finite());
        let e_p = x.fixed_rows::<3>(idx::POS) - p;
        let e_v = x.fixed_rows::<3>(idx::VEL) - v;
        let tilt =
            x[idx::EULER].abs() > self.opts.max_tilt_rad || x[idx::EULER + 1].abs() > self.opts.max_tilt_rad;
        let far = e_p.iter().map(|e| e.abs()).fold(f64::NAN, f64::max) > self.opts.max_error_m;
        ep.crash = if failed {
            Some(CrashReason::NonFinite)
        } else if x[idx::POS + 2] < 0.0 {
            Some(CrashReason::Ground)
        } else if tilt {
            Some(CrashReason::Tilt)
        } else if far {
            Some(CrashReason::Error)
        } else {
            None
        };
        let crashed = ep.crash.is_some();
        let reward = if crashed {
            -CRASH_PENALTY
        } else {
            let w = x.fixed_rows::<3>(idx::OMEGA).norm();
            let a2: f64 = a.iter().map(|a| a * a).sum();
            let e_yaw = wrap_angle(x[idx::EULER + 2] - yaw_ref);
            1.0 - 0.5 * e_p.norm().min(1.0)
                - 0.2 * (e_v.norm() / 2.0).min(1.0)
                - 0.1 * (w / 5.0).min(1.0)
                - 0.05 * a2 / 4.0
                - self.opts.yaw_weight * (e_yaw.abs() / std::f64::consts::PI).min(1.0)
        };
        StepOutcome { reward, terminated: crashed, truncated: ep.k >= self.reference.steps() && !crashed }
    }

    /// The observation of `ep` (see the module's definitions): of its true state, or of its
    /// estimate with the predicted rotors when the task observes one.
    pub fn observe(&self, ep: &Episode, out: &mut [f32; OBS_DIM]) {
        let (p, v, yaw) = self.reference_at(ep);
        match &ep.sensing {
            Some(s) => self.actuation.observe(
                &s.estimator.estimate(),
                &s.rotors,
                &p,
                &v,
                yaw,
                self.opts.normalize_obs,
                out,
            ),
            None => {
                let rotors = [0, 1, 2, 3].map(|i| ep.x[idx::ROTOR + i]);
                self.actuation.observe(&ep.x, &rotors, &p, &v, yaw, self.opts.normalize_obs, out)
            }
        }
    }

    /// The distance of `ep` from the reference at its tick, m (infinite when not finite).
    pub fn position_error(&self, ep: &Episode) -> f64 {
        let e = (ep.x.fixed_rows::<3>(idx::POS) - self.reference_at(ep).0).norm();
        if e.is_finite() { e } else { f64::INFINITY }
    }

    /// The reference at `ep`'s tick: position, velocity, yaw.
    pub fn reference_at(&self, ep: &Episode) -> (Vector3<f64>, Vector3<f64>, f64) {
        let k = ep.k.min(self.reference.steps());
        (self.reference.position[k], self.reference.velocity[k], self.reference.yaw[k])
    }
}
