//! Flying a controller along a reference: the closed loop of the controller and the plant under
//! the flight's [`Conditions`] (the true state or an EKF's estimate, the wind, the flown vehicle),
//! the desired attitude from flatness, the paper's error metrics and what ends a flight early.

mod in_loop;
mod metrics;

pub use in_loop::{EstimationErrors, InLoopState};
pub use metrics::{AXES, AxisErrors, Metrics, RotorUse};

use control_pid::{Cascade, CascadeCommand, Controller, FlatModel, FlatOutput, flat_state};
use quad_dynamics::error::Validator;
use quad_dynamics::rotation::{euler_from_rotation, wrap_angle};
use quad_dynamics::state::{block, idx};
use quad_dynamics::{
    DynamicsError, Quadcopter, Rk4, SimOptions, StateVector, SteppedPlant, Trajectory, Vehicle,
    VehicleFaults, WindConfig, simulate_observed, simulate_stepped,
};
use serde::{Deserialize, Serialize};

use crate::conditions::{Conditions, MismatchConfig};
use crate::trajectory::Path;

/// Perturbations of a flight, to check that gains do not rely on a perfect simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Perturbation {
    /// Extra command latency, s.
    pub latency_s: f64,
    /// Factor on the motor time constant (1.5: motors 1.5x slower).
    pub motor_slowdown: f64,
}

impl Default for Perturbation {
    fn default() -> Self {
        Self { latency_s: 0.0, motor_slowdown: 1.0 }
    }
}

impl From<Perturbation> for Conditions {
    fn from(p: Perturbation) -> Self {
        Conditions::perturbed(p.latency_s, p.motor_slowdown)
    }
}

impl Perturbation {
    /// The perturbation the tuning requires gains to survive: 2 ms latency, 1.5x slower motors.
    pub const ROBUSTNESS: Perturbation = Perturbation { latency_s: 2e-3, motor_slowdown: 1.5 };
    /// 3 ms of latency with 1.5x slower motors, where the reference simulator's own gains already
    /// limit-cycle: the tuning drives the clipping there to zero before it looks at accuracy, so
    /// that tuned gains keep a margin beyond [`Perturbation::ROBUSTNESS`].
    pub const MARGIN: Perturbation = Perturbation { latency_s: 3e-3, motor_slowdown: 1.5 };
}

/// Why a flight counts as crashed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CrashReason {
    /// The vehicle went below the ground plane.
    Ground,
    /// Roll or pitch beyond the tilt limit.
    Tilt,
    /// A position error beyond the error limit.
    Error,
    /// The state stopped being finite.
    NonFinite,
}

/// When and why a flight crashed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Crash {
    /// Time of the first violation, s.
    pub t_s: f64,
    /// Which limit.
    pub reason: CrashReason,
}

/// The limits beyond which a flight is a crash (an outcome, not an error).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CrashLimits {
    /// The ground plane, world z, m (contact: z below it).
    pub ground_z_m: f64,
    /// Largest |roll| or |pitch|, degrees.
    pub max_tilt_deg: f64,
    /// Largest position error on any axis, m.
    pub max_error_m: f64,
}

impl Default for CrashLimits {
    fn default() -> Self {
        Self { ground_z_m: 0.0, max_tilt_deg: 90.0, max_error_m: 5.0 }
    }
}

impl CrashLimits {
    /// The first field out of its range, as `(field, value, allowed)`, or `None`.
    pub fn invalid_field(&self) -> Option<(&'static str, f64, &'static str)> {
        if !self.ground_z_m.is_finite() {
            Some(("ground_z_m", self.ground_z_m, "a finite height"))
        } else if !(self.max_tilt_deg > 0.0 && self.max_tilt_deg <= 180.0) {
            Some(("max_tilt_deg", self.max_tilt_deg, "in (0, 180]"))
        } else if !(self.max_error_m.is_finite() && self.max_error_m > 0.0) {
            Some(("max_error_m", self.max_error_m, "a finite distance > 0"))
        } else {
            None
        }
    }

    /// The first tick that breaks a limit. From `abandoned_s` on (a failsafe's take-over: the
    /// flight no longer follows the reference) the distance to the reference is no limit.
    pub fn first_crash(
        &self,
        record: &Trajectory,
        errors: &[[f64; 6]],
        abandoned_s: Option<f64>,
    ) -> Option<Crash> {
        let tilt = self.max_tilt_deg.to_radians();
        let followed = |t: f64| abandoned_s.is_none_or(|t0| t < t0);
        record.samples.iter().zip(errors).find_map(|(s, e)| {
            let x = &s.state;
            let reason = if x[idx::POS + 2] < self.ground_z_m {
                CrashReason::Ground
            } else if x[idx::EULER].abs() > tilt || x[idx::EULER + 1].abs() > tilt {
                CrashReason::Tilt
            } else if followed(s.t) && e[..3].iter().any(|v| v.abs() > self.max_error_m) {
                CrashReason::Error
            } else {
                return None;
            };
            Some(Crash { t_s: s.t, reason })
        })
    }
}

/// The result of one flight.
#[derive(Debug, Clone)]
pub struct Flight {
    /// Every tick of the flight.
    pub record: Trajectory,
    /// Desired position and attitude at every tick: x, y, z, roll, pitch, yaw.
    pub desired: Vec<[f64; 6]>,
    /// Error (desired - obtained, true state) at every tick, yaw wrapped to (-pi, pi].
    pub errors: Vec<[f64; 6]>,
    /// Ticks at which the mixer clamped a rotor.
    pub clipped_ticks: usize,
    /// The metrics of the errors and the rotors' use.
    pub metrics: Metrics,
    /// The first violation of the conditions' crash limits, if any (the flight is still flown to
    /// the end; its metrics then mean little).
    pub crash: Option<Crash>,
    /// How far the estimate the controller flew on was from the truth (`None`: it read the truth).
    pub estimation: Option<EstimationErrors>,
    /// When the failsafe took over (the estimate turned unhealthy), s; `None`: it did not (or
    /// there is none).
    pub failsafe_s: Option<f64>,
    /// When the failsafe's landing touched down slower than its limit, s: the flight ended
    /// landed (then `crash` is `None` unless a limit broke before, and the metrics end there).
    pub landed_s: Option<f64>,
}

/// Height above the crash limits' ground at which a failsafe landing has touched down, m.
pub const TOUCHDOWN_HEIGHT_M: f64 = 0.05;

/// The desired (x, y, z, roll, pitch, yaw) of a path at `t`: the reference position and the
/// flatness attitude with the vehicle's drag model.
pub fn desired_at(model: &FlatModel, path: &Path, t: f64) -> [f64; 6] {
    let r = path.at(t);
    let e = euler_from_rotation(&flat_state(model, &r).rotation);
    [r.position.x, r.position.y, r.position.z, e.x, e.y, r.yaw]
}

/// A controller that flies a flat reference (the cascade, the geometric controller, the LQR, the
/// MPC, or any of them as [`control_pid::AnyController`]).
pub trait Tracker:
    Controller<Reference = FlatOutput, Measurement = StateVector, Command = CascadeCommand>
{
    /// One tick at time `t` along `path`: the reference at `t` ([`Controller::update`]), or for a
    /// controller that looks ahead (the MPC) the path over its horizon.
    fn track(&self, state: &mut Self::State, path: &Path, t: f64, x: &StateVector) -> CascadeCommand {
        self.update(state, &path.at(t), x)
    }
}

impl Tracker for control_pid::Cascade {}
impl Tracker for control_pid::Geometric {}
impl Tracker for control_pid::Lqr {}

impl Tracker for control_pid::Mpc {
    fn track(&self, state: &mut Self::State, path: &Path, t: f64, x: &StateVector) -> CascadeCommand {
        self.update_ahead(state, &|ahead| path.at(t + ahead), x)
    }
}

impl Tracker for control_pid::AnyController {
    fn track(&self, state: &mut Self::State, path: &Path, t: f64, x: &StateVector) -> CascadeCommand {
        self.update_ahead(state, &|ahead| path.at(t + ahead), x)
    }
}

/// Flies `controller` along `path` on `vehicle` from a hover at the path's start, with RK4 at the
/// given substep and tick rate of `opts` (its duration is the path's) and the perturbation, the
/// controller reading the true state in still air. The controller's own feedforward setting
/// applies (PID+FF: flatness).
pub fn fly(
    controller: &impl Tracker,
    vehicle: &Vehicle,
    path: &Path,
    opts: &SimOptions,
    perturbation: Perturbation,
) -> Result<Flight, DynamicsError> {
    fly_in(controller, vehicle, path, opts, &perturbation.into(), 0)
}

/// As [`fly`], under `conditions` with the flight's `seed` (sensor noise, turbulence).
pub fn fly_in(
    controller: &impl Tracker,
    vehicle: &Vehicle,
    path: &Path,
    opts: &SimOptions,
    conditions: &Conditions,
    seed: u64,
) -> Result<Flight, DynamicsError> {
    fly_loop(vehicle, path, opts, conditions, seed, |x0| {
        let mut state = controller.init(x0);
        move |t, x| controller.track(&mut state, path, t, x)
    })
}

/// As [`fly`], with the cascade's reference and feedforward at each tick from `guide(t)` (for
/// example a PINN's plan). The errors are always against `path`.
pub fn fly_with(
    cascade: &Cascade,
    vehicle: &Vehicle,
    path: &Path,
    opts: &SimOptions,
    perturbation: Perturbation,
    mut guide: impl FnMut(f64) -> (FlatOutput, Option<control_pid::Feedforward>),
) -> Result<Flight, DynamicsError> {
    fly_loop(vehicle, path, opts, &perturbation.into(), 0, |x0| {
        let mut state = cascade.init(x0);
        move |t, x| {
            let (r, ff) = guide(t);
            cascade.update_with(&mut state, &r, ff.as_ref(), x)
        }
    })
}

/// Flies a controller whose reference is the time (such as [`crate::pinn::PinnController`])
/// from a hover at the start of `path`; the errors are against `path`.
pub fn fly_controller<C>(
    controller: &C,
    vehicle: &Vehicle,
    path: &Path,
    opts: &SimOptions,
    perturbation: Perturbation,
) -> Result<Flight, DynamicsError>
where
    C: Controller<Reference = f64, Measurement = StateVector, Command = CascadeCommand>,
{
    fly_controller_in(controller, vehicle, path, opts, &perturbation.into(), 0)
}

/// As [`fly_controller`], under `conditions` with the flight's `seed`.
pub fn fly_controller_in<C>(
    controller: &C,
    vehicle: &Vehicle,
    path: &Path,
    opts: &SimOptions,
    conditions: &Conditions,
    seed: u64,
) -> Result<Flight, DynamicsError>
where
    C: Controller<Reference = f64, Measurement = StateVector, Command = CascadeCommand>,
{
    fly_loop(vehicle, path, opts, conditions, seed, |x0| {
        let mut state = controller.init(x0);
        move |t, x| controller.update(&mut state, &t, x)
    })
}

/// Flies `controller` (built for `plant.vehicle()`) along `path` on a stepped plant (an
/// identified or learned model, `quad_dynamics::stepped`) from a hover at the path's start, one
/// tick per model step (`opts.tick_hz` must be the model's rate). The model is the vehicle and
/// has no wind input, so `conditions` may only add latency (rounded up to whole steps) and their
/// crash limits; the errors are against the flatness reference of `plant.vehicle()`.
///
/// # Errors
/// Conditions the model cannot fly (an estimator, wind, a mismatch, vehicle faults), each named;
/// a tick rate other than the model's; [`DynamicsError::NonFinite`] when the model diverges.
pub fn fly_stepped(
    controller: &impl Tracker,
    plant: &dyn SteppedPlant,
    path: &Path,
    opts: &SimOptions,
    conditions: &Conditions,
) -> Result<Flight, DynamicsError> {
    let c = &conditions.config;
    let mut v = Validator::new();
    let why =
        "the ideal world: a stepped (identified or learned) plant is the vehicle, in still air, read exactly";
    v.check(conditions.in_loop.is_none(), "conditions.estimator", "ekf", format!("\"truth\" ({why})"));
    v.check(c.wind == WindConfig::None, "conditions.wind", "set", format!("none ({why})"));
    let latency_only = MismatchConfig { latency_s: c.mismatch.latency_s, ..MismatchConfig::default() };
    v.check(c.mismatch == latency_only, "conditions.mismatch", "set", format!("latency_s only ({why})"));
    v.check(
        c.vehicle_faults == VehicleFaults::default(),
        "conditions.vehicle_faults",
        "set",
        format!("none ({why})"),
    );
    v.finish()?;
    let vehicle = plant.vehicle();
    let x0 = quad_dynamics::QuadState::at_rest(path.start(), vehicle.hover_speed()).to_vector();
    let opts = SimOptions { duration_s: path.duration(), latency_s: c.mismatch.latency_s, ..*opts };
    let mut state = controller.init(&x0);
    let mut clipped_ticks = 0;
    let record = simulate_stepped(plant, &x0, &opts, |t, x| {
        finish(controller.track(&mut state, path, t, x), &mut clipped_ticks)
    })?;
    let ticks = Ticks { clipped_ticks, failsafe_s: None, estimation: None };
    Ok(assemble(record, vehicle, vehicle, path, &opts, conditions, None, ticks))
}

/// The closed loop: `start(x0)` makes the per-tick step `(t, measured state) -> command` from the
/// first state. The plant flies `conditions`' flown vehicle; every controller was built for
/// `vehicle`, and the errors are against the flatness reference of `vehicle`.
fn fly_loop<S: FnMut(f64, &StateVector) -> CascadeCommand>(
    vehicle: &Vehicle,
    path: &Path,
    opts: &SimOptions,
    conditions: &Conditions,
    seed: u64,
    start: impl FnOnce(&StateVector) -> S,
) -> Result<Flight, DynamicsError> {
    let flown = conditions.config.mismatch.apply(vehicle);
    let plant = Quadcopter::new(flown).with_faults(conditions.config.vehicle_faults.clone())?;
    let x0 = plant.hover_state(path.start());
    let latency_s = conditions.config.mismatch.latency_s;
    let opts = SimOptions { duration_s: path.duration(), latency_s, ..*opts };
    let wind = conditions.wind(seed, opts.duration_s)?;
    let mut step = start(&x0);
    let mut clipped_ticks = 0;
    let sensing = conditions.in_loop.as_ref();
    let mut estimator = sensing.map(|l| (l, l.start(seed, &x0, plant.vehicle().gravity)));
    let failsafe = sensing.and_then(|l| l.failsafe.as_ref());
    // Once the failsafe takes over it keeps the flight: the time and the heading it holds. It is
    // armed by the first healthy tick (the filter's prior is not a lost fix; a bound the sensors
    // never meet leaves it disarmed).
    let mut taken_over: Option<(f64, f64)> = None;
    let mut armed = false;
    let record = simulate_observed(&plant, &Rk4, &wind, &x0, &opts, |tick| {
        let cmd = match &mut estimator {
            None => step(tick.t, tick.state),
            Some((l, e)) => {
                let est = e.tick(l, tick);
                if let Some((landing, _)) = failsafe {
                    let healthy = e.is_healthy();
                    armed |= healthy;
                    if armed && !healthy && taken_over.is_none() {
                        taken_over = Some((tick.t, est[idx::EULER + 2]));
                    }
                    if let Some((_, yaw)) = taken_over {
                        return finish(landing.command(&est, yaw), &mut clipped_ticks);
                    }
                }
                step(tick.t, &est)
            }
        };
        finish(cmd, &mut clipped_ticks)
    })?;
    let estimation = estimator.map(|(_, e)| e.errors());
    let ticks = Ticks { clipped_ticks, failsafe_s: taken_over.map(|(t, _)| t), estimation };
    Ok(assemble(record, vehicle, plant.vehicle(), path, &opts, conditions, failsafe, ticks))
}

/// What the loop counted besides the record.
struct Ticks {
    clipped_ticks: usize,
    failsafe_s: Option<f64>,
    estimation: Option<EstimationErrors>,
}

/// The flight of a recorded loop: the errors against the flatness reference of `vehicle` (the
/// controllers' vehicle), the crash and landing judged by `conditions`, the metrics (the rotors'
/// use against `flown`'s limits).
#[allow(clippy::too_many_arguments)]
fn assemble(
    record: Trajectory,
    vehicle: &Vehicle,
    flown: &Vehicle,
    path: &Path,
    opts: &SimOptions,
    conditions: &Conditions,
    failsafe: Option<&(control_pid::Landing, f64)>,
    ticks: Ticks,
) -> Flight {
    let Ticks { clipped_ticks, failsafe_s, estimation } = ticks;
    let model = FlatModel::of(vehicle);
    let desired: Vec<[f64; 6]> = record.samples.iter().map(|s| desired_at(&model, path, s.t)).collect();
    let errors: Vec<[f64; 6]> = record
        .samples
        .iter()
        .zip(&desired)
        .map(|(s, d)| {
            let (p, e) = (block(&s.state, idx::POS), block(&s.state, idx::EULER));
            let got = [p.x, p.y, p.z, e.x, e.y, e.z];
            std::array::from_fn(|a| if a >= 3 { wrap_angle(d[a] - got[a]) } else { d[a] - got[a] })
        })
        .collect();
    // A landing abandons the reference: from the take-over on, the distance to it is no crash
    // limit (ground contact is judged by the touchdown below, the tilt as always).
    let mut crash = conditions.crash.first_crash(&record, &errors, failsafe_s);
    let mut landed_s = None;
    if let (Some(t0), Some((_, max_speed))) = (failsafe_s, failsafe) {
        let ground = conditions.crash.ground_z_m + TOUCHDOWN_HEIGHT_M;
        let touchdown = record.samples.iter().find(|s| s.t >= t0 && s.state[idx::POS + 2] <= ground);
        if let Some(s) = touchdown
            && s.state[idx::VEL + 2].abs() <= *max_speed
            && crash.is_none_or(|c| c.t_s >= s.t)
        {
            // What the plant does after touchdown (it has no ground) is not part of the flight.
            landed_s = Some(s.t);
            crash = None;
        }
    }
    // The metrics end at a touchdown: what the groundless plant does after it is no flight.
    let end =
        landed_s.map_or(record.samples.len(), |t| record.samples.iter().take_while(|s| s.t <= t).count());
    let dt = 1.0 / opts.tick_hz;
    let mut metrics = Metrics::from_errors(&errors[..end], dt);
    metrics.rotors = RotorUse::of(&record.samples[..end], flown, dt, clipped_ticks);
    Flight { record, desired, errors, clipped_ticks, metrics, crash, estimation, failsafe_s, landed_s }
}

/// A tick's command to the plant, counting the clipped ticks.
fn finish(cmd: CascadeCommand, clipped_ticks: &mut usize) -> [f64; 4] {
    *clipped_ticks += usize::from(cmd.clipped);
    cmd.rotor_speeds
}

/// Whether a flight is "clean": no rotor clipping and bounded errors (position within `max_pos_m`).
pub fn is_clean(f: &Flight, max_pos_m: f64) -> bool {
    f.clipped_ticks == 0
        && f.metrics.max_position_axis_error() < max_pos_m
        && f.metrics.axes.iter().all(|a| a.mae.is_finite())
}
