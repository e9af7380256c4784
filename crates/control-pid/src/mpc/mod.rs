//! Nonlinear model-predictive control by real-time iteration on any model of the vehicle.
//!
//! ## The problem
//!
//! Over a horizon of `N` node intervals of `step_s` (the `[horizon]` section; 20 x 25 ms = 0.5 s
//! in the bundled files), with the full plant state `x_k` (position, velocity, ZYX Euler angles,
//! body rates, rotor speeds and, for second-order motors, their rates: the state of
//! [`quad_dynamics::state`]) and rotor speed commands `u_k` as inputs:
//!
//! ```text
//! minimise   sum_{k=1..N} 1/2 |x_k - x_ref,k|^2_W_k + sum_{k=0..N-1} 1/2 |u_k - u_ref,k|^2_R
//! subject to x_0 = the measured state,  x_{k+1} = F(x_k, u_k)   (multiple shooting),
//!            w_min <= u_k <= w_max,      |phi_k|, |theta_k| <= tilt (soft, below)
//! ```
//! `F` is the model ([`Model`]: any [`quad_dynamics::Plant`] of the state layout, the nominal or
//! identified vehicle's [`quad_dynamics::Quadcopter`] or a learned model) integrated over one
//! interval by `substeps` RK4 steps with the command held. The reference `x_ref,k`, `u_ref,k` is
//! the differential-flatness state of the reference at `t + k step_s` ([`flat_state`]: position,
//! velocity, attitude, body rates, and the rotor speeds that give its thrust and torques through
//! the mixer, clamped to the limits). `W_k = diag(position, velocity, attitude, rate, rotor_speed)`
//! of `[weights]` (rotor rates unweighted), times `terminal` at `k = N`; `R = input I`.
//!
//! ## Real-time iteration (one Gauss-Newton QP per tick)
//!
//! Each tick starts from the previous tick's solution shifted by the tick period (node values
//! interpolated in time; the last node held), linearises the model at every node,
//! `F(x_k + dx, u_k + du) ~ F(x_k, u_k) + A_k dx + B_k du` ([`model::Stepper::linearise`]:
//! finite differences of the same RK4 map), keeps the shooting gaps `c_k = F(x_k, u_k) -
//! x_{k+1}`, condenses the states out (`dx_k = h_k + sum_{j<k} Gamma_kj du_j` with
//! `h_0 = x_measured - x_0`, `h_{k+1} = A_k h_k + c_k`) and solves the dense QP in the `4 N`
//! input increments with their bounds ([`qp::BoxQp`], an active-set method warm-started with the
//! previous working set). The condensed Hessian is built by the backward recursion
//! `S_N = W_N`, `S_k = W_k + A_k^T S_{k+1} A_k`: `H_jj = R + B_j^T S_{j+1} B_j` and
//! `H_ij = Gamma_{j+1,i}^T S_{j+1} B_j` (`i < j`), in `O(N^2)` block operations. The first input
//! of the updated trajectory is the command; the updated states and inputs are the next tick's
//! start. One Gauss-Newton step per tick (Diehl, Bock and Schloeder 2005) tracks the optimum as it
//! moves; it is not iterated to convergence within a tick.
//!
//! ## The tilt limit
//!
//! Roll and pitch beyond `tilt_deg` are penalised, not forbidden: at a node whose linearisation
//! point is beyond the limit, the angle's residual gains the term `tilt_weight (angle -
//! +-tilt)^2` (a quadratic penalty, exact for a large weight), so the QP keeps only input bounds
//! and is always feasible. A box on roll and pitch is slightly looser than a cone on the tilt
//! (`cos tilt = cos phi cos theta`).
//!
//! ## Offset-free option
//!
//! With `[offset_free]`, a world-frame acceleration offset `d` is added to the model's velocity
//! derivative and estimated each tick from the velocity the model predicted for the previous
//! tick's state and command: `d <- d + gain (v_measured - v_predicted) / dt`, its norm clamped to
//! `max_m_s2`. A mass or thrust error is a constant acceleration offset to first order, which this
//! removes in steady state. With `angular_gain`, a body-frame angular acceleration offset is
//! estimated the same way from the body rates, `d_w <- d_w + angular_gain (w_measured -
//! w_predicted) / dt` (norm within `max_rad_s2`) and added to the model's body-rate derivative: a
//! torque bias (a centre-of-mass offset, a weak motor) that the translational offset can only
//! answer with a tilt it does not predict. With `thrust_gain`, the velocity innovation's part
//! along the model's specific force `f = v_dot + g e_z` goes into a relative thrust-gain error
//! `k <- k + thrust_gain (e . f) / |f|^2` (within +-0.5; the model's `f` is taken `1 + k` times)
//! and only the rest into the offset: a mass or thrust-coefficient error scales with the thrust
//! in motion, which a constant offset follows only with a lag.
//!
//! ## The rotor state
//!
//! An estimator need not know the rotor speeds (the project's EKF gives zeros there). With
//! `rotor_state = "predicted"` (the default) the start state's rotor block is the last plan's at
//! this tick: the motors driven by the MPC's own commands; `"measured"` reads it from the state.
//!
//! ## Safety
//!
//! A far reference is brought to `position_error_m` of the vehicle (every node moved by the same
//! vector) so that the linearisation stays local. A QP that does not converge within
//! `[solver] max_iterations` still returns a feasible point, which is flown; a non-finite
//! measurement, linearisation or solution falls back to the reference's rotor speeds at node 0
//! (hover at rest) and restarts the warm start: the controller never panics and never commands a
//! non-finite or out-of-range speed. [`MpcState::stats`] counts both.
//!
//! ```
//! use control_pid::{Controller, FlatOutput, Mpc};
//! use quad_dynamics::Vehicle;
//!
//! let vehicle = Vehicle::paper();
//! let mpc = Mpc::from_toml(control_pid::mpc::REFERENCE_MPC_TOML, &vehicle, 0.005)?;
//! let hover = quad_dynamics::Quadcopter::new(vehicle.clone()).hover_state(nalgebra::Vector3::new(0.0, 0.0, 1.0));
//! let mut state = mpc.init(&hover);
//! let r = FlatOutput { position: nalgebra::Vector3::new(0.0, 0.0, 1.0), ..FlatOutput::default() };
//! let command = mpc.update(&mut state, &r, &hover);
//! // Hover is an equilibrium: the command is the hover speed.
//! assert!(command.rotor_speeds.iter().all(|w| (w - vehicle.hover_speed()).abs() < 1e-6));
//! # Ok::<(), control_pid::ControlError>(())
//! ```

pub mod model;
pub mod qp;

use std::sync::Arc;

use nalgebra::{DMatrix, DVector, SVector, Vector3, Vector4};
use quad_dynamics::plant::RotorCommand;
use quad_dynamics::rotation::{euler_from_rotation, rotation_matrix, wrap_angle};
use quad_dynamics::state::{STATE_DIM, StateVector, block, idx};
use quad_dynamics::{Mixer, Quadcopter, Vehicle};
use serde::{Deserialize, Serialize};

use crate::cascade::CascadeCommand;
use crate::controller::{Controller, ControllerKind};
use crate::error::{Checks, ControlError};
use crate::flatness::{FlatModel, FlatOutput, flat_state};
use model::{InputJacobian, StateJacobian};
pub use model::{Model, Offset, Stepper};
pub use qp::{Bound, BoxQp};

/// The bundled starting file, configs/controllers/mpc-start.toml.
pub const REFERENCE_MPC_TOML: &str = include_str!("../../../../configs/controllers/mpc-start.toml");

/// The `[horizon]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawHorizon {
    /// Node intervals `N`, `1..=100`.
    pub steps: usize,
    /// Node interval, s, `> 0` (and at least the tick period).
    pub step_s: f64,
    /// RK4 substeps per interval, `1..=50`.
    pub substeps: usize,
}

/// The `[weights]` section: diagonals of `W` and `R` (per unit squared of each quantity).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawMpcWeights {
    /// Position error x, y, z, 1/m^2, `>= 0`.
    pub position: [f64; 3],
    /// Velocity error, (s/m)^2, `>= 0`.
    pub velocity: [f64; 3],
    /// Euler-angle error roll, pitch, yaw, 1/rad^2, `>= 0`.
    pub attitude: [f64; 3],
    /// Body-rate error, (s/rad)^2, `>= 0`.
    pub rate: [f64; 3],
    /// Rotor-speed error, (s/rad)^2, `>= 0`.
    pub rotor_speed: f64,
    /// Rotor-speed command deviation from the reference's, (s/rad)^2, `> 0`.
    pub input: f64,
    /// Factor on the state weights at the last node, `>= 1`.
    pub terminal: f64,
}

/// The `[limits]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawMpcLimits {
    /// Roll and pitch limit, deg, `0 < tilt_deg < 90`.
    pub tilt_deg: f64,
    /// Penalty weight beyond it, 1/rad^2, `> 0`.
    pub tilt_weight: f64,
    /// The reference is brought within this distance of the vehicle, m, `> 0`.
    pub position_error_m: f64,
}

/// The optional `[offset_free]` section: the acceleration-offset estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawOffsetFree {
    /// Fraction of the velocity innovation taken per tick, `0 < gain <= 1`.
    pub gain: f64,
    /// Largest offset, m/s^2, `> 0`.
    pub max_m_s2: f64,
    /// Fraction of the body-rate innovation taken per tick into the angular offset (a torque
    /// bias), `0 < angular_gain <= 1`; absent: no angular offset.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angular_gain: Option<f64>,
    /// Largest angular offset, rad/s^2, `> 0` (default [`DEFAULT_MAX_ANGULAR_OFFSET`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_rad_s2: Option<f64>,
    /// Fraction of the innovation along the model's specific force taken per tick into the
    /// thrust-gain estimate ([`Offset::thrust_gain`], within +-0.5), `0 < thrust_gain <= 1`;
    /// then the acceleration offset takes only the innovation across it. Absent: none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thrust_gain: Option<f64>,
}

/// The default largest angular offset, rad/s^2 (a 2 cm centre-of-mass offset of the paper's
/// vehicle at hover is about 20).
pub const DEFAULT_MAX_ANGULAR_OFFSET: f64 = 100.0;

/// The optional `[solver]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSolver {
    /// Active-set iterations per tick, `>= 1`.
    pub max_iterations: usize,
}

impl Default for RawSolver {
    fn default() -> Self {
        Self { max_iterations: 200 }
    }
}

/// An MPC controller file (configs/controllers/mpc-*.toml) as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawMpc {
    /// Must be `"mpc"`.
    #[serde(default)]
    pub controller: ControllerKind,
    /// Name (informational).
    #[serde(default)]
    pub name: String,
    /// Where the numbers came from.
    #[serde(default)]
    pub provenance: String,
    /// The horizon.
    pub horizon: RawHorizon,
    /// The cost.
    pub weights: RawMpcWeights,
    /// Limits.
    pub limits: RawMpcLimits,
    /// Offset-free tracking (absent: off).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_free: Option<RawOffsetFree>,
    /// The QP solver's settings.
    #[serde(default)]
    pub solver: RawSolver,
    /// Where the rotor speeds of the start state come from (absent: predicted).
    #[serde(default)]
    pub rotor_state: RotorState,
}

/// Where the MPC takes the rotor speeds (and rotor rates) of the start state from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RotorState {
    /// From its own plan: the motors driven by its own commands, as the last solution predicted
    /// them for now (at the first tick: the reference's). An estimator that does not estimate the
    /// rotor speeds (the project's EKF gives zeros) needs this.
    #[default]
    Predicted,
    /// From the measured state (a vehicle with rotor-speed telemetry; the ideal world).
    Measured,
}

impl RawMpc {
    /// Parses TOML text (no validation: see [`Mpc::new`]).
    pub fn from_toml(text: &str) -> Result<Self, ControlError> {
        Ok(toml::from_str(text)?)
    }
}

/// The validated MPC for one vehicle, model and tick rate.
#[derive(Debug, Clone)]
pub struct Mpc {
    raw: RawMpc,
    dt_s: f64,
    stepper: Stepper,
    flat: FlatModel,
    mixer: Mixer,
    /// Stage state weights (the diagonal of `W_k`, `k < N`).
    weights: StateVector,
    tilt_max: f64,
}

/// What the MPC did over a flight.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MpcStats {
    /// Ticks solved.
    pub ticks: u64,
    /// Active-set iterations, summed.
    pub qp_iterations: u64,
    /// Ticks whose QP hit the iteration cap (its feasible point flown).
    pub not_converged: u64,
    /// Ticks that fell back to the reference's rotor speeds.
    pub fallbacks: u64,
}

/// The MPC's history: the trajectory of the last solution (the warm start), its working set and
/// the offset estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcState {
    /// Node states of the last solution, `N + 1` (empty before the first tick or after a fallback).
    pub states: Vec<StateVector>,
    /// Node inputs of the last solution, `N`.
    pub inputs: Vec<RotorCommand>,
    working: Vec<Bound>,
    /// The offset estimate (zero without `[offset_free]`).
    pub offset: Offset,
    last: Option<(StateVector, RotorCommand)>,
    /// Counters.
    pub stats: MpcStats,
}

/// One tick's linearisation, condensed.
struct Condensed {
    qp: BoxQp,
    a: Vec<StateJacobian>,
    b: Vec<InputJacobian>,
    gaps: Vec<StateVector>,
    dx0: StateVector,
}

/// Reference of the horizon: node states and inputs.
struct Horizon {
    states: Vec<StateVector>,
    inputs: Vec<RotorCommand>,
}

impl Mpc {
    /// Validates a file for `vehicle` at tick period `dt_s`, predicting with the nominal vehicle.
    pub fn new(raw: RawMpc, vehicle: &Vehicle, dt_s: f64) -> Result<Self, ControlError> {
        Self::with_model(raw, vehicle, Arc::new(Quadcopter::new(vehicle.clone())), dt_s)
    }

    /// As [`Mpc::new`], predicting with `model` (for example an identified vehicle or a learned
    /// model); `vehicle` gives the flatness reference, the mixer and the rotor speed limits.
    pub fn with_model(raw: RawMpc, vehicle: &Vehicle, model: Model, dt_s: f64) -> Result<Self, ControlError> {
        let mut c = Checks::default();
        c.positive("dt_s", dt_s);
        c.check(raw.controller == ControllerKind::Mpc, "controller", raw.controller.as_str(), "\"mpc\"");
        let h = &raw.horizon;
        c.check((1..=100).contains(&h.steps), "horizon.steps", h.steps, "1..=100");
        c.check(
            h.step_s.is_finite() && h.step_s > 0.0 && h.step_s >= dt_s * (1.0 - 1e-9),
            "horizon.step_s",
            h.step_s,
            format!("a finite number >= the tick period ({dt_s} s = 1 / tick_hz: a slower tick needs a longer horizon step)"),
        );
        c.check((1..=50).contains(&h.substeps), "horizon.substeps", h.substeps, "1..=50");
        let w = &raw.weights;
        for (field, arr) in [
            ("position", &w.position),
            ("velocity", &w.velocity),
            ("attitude", &w.attitude),
            ("rate", &w.rate),
        ] {
            for (i, v) in arr.iter().enumerate() {
                c.non_negative(&format!("weights.{field}[{i}]"), *v);
            }
        }
        c.non_negative("weights.rotor_speed", w.rotor_speed);
        c.positive("weights.input", w.input);
        c.check(
            w.terminal.is_finite() && w.terminal >= 1.0,
            "weights.terminal",
            w.terminal,
            "a finite number >= 1",
        );
        let l = &raw.limits;
        c.check(l.tilt_deg > 0.0 && l.tilt_deg < 90.0, "limits.tilt_deg", l.tilt_deg, "0 < tilt_deg < 90");
        c.positive("limits.tilt_weight", l.tilt_weight);
        c.positive("limits.position_error_m", l.position_error_m);
        if let Some(o) = &raw.offset_free {
            c.check(o.gain > 0.0 && o.gain <= 1.0, "offset_free.gain", o.gain, "0 < gain <= 1");
            c.positive("offset_free.max_m_s2", o.max_m_s2);
            if let Some(g) = o.angular_gain {
                c.check(g > 0.0 && g <= 1.0, "offset_free.angular_gain", g, "0 < angular_gain <= 1");
            }
            if let Some(m) = o.max_rad_s2 {
                c.positive("offset_free.max_rad_s2", m);
            }
            if let Some(g) = o.thrust_gain {
                c.check(g > 0.0 && g <= 1.0, "offset_free.thrust_gain", g, "0 < thrust_gain <= 1");
            }
        }
        c.check(raw.solver.max_iterations >= 1, "solver.max_iterations", raw.solver.max_iterations, ">= 1");
        c.finish()?;

        let mut weights = StateVector::zeros();
        for i in 0..3 {
            weights[idx::POS + i] = w.position[i];
            weights[idx::VEL + i] = w.velocity[i];
            weights[idx::EULER + i] = w.attitude[i];
            weights[idx::OMEGA + i] = w.rate[i];
        }
        for i in 0..4 {
            weights[idx::ROTOR + i] = w.rotor_speed;
        }
        Ok(Self {
            dt_s,
            stepper: Stepper::new(
                model,
                h.step_s,
                h.substeps,
                (vehicle.speed_min, vehicle.speed_max),
                vehicle.gravity,
            ),
            flat: FlatModel::of(vehicle),
            mixer: Mixer::new(vehicle),
            weights,
            tilt_max: l.tilt_deg.to_radians(),
            raw,
        })
    }

    /// Parses and validates a controller file (the nominal model).
    pub fn from_toml(text: &str, vehicle: &Vehicle, dt_s: f64) -> Result<Self, ControlError> {
        Self::new(RawMpc::from_toml(text)?, vehicle, dt_s)
    }

    /// The file this controller was built from.
    pub fn raw(&self) -> &RawMpc {
        &self.raw
    }

    /// The prediction model, stepped.
    pub fn stepper(&self) -> &Stepper {
        &self.stepper
    }

    /// Node intervals `N`.
    pub fn steps(&self) -> usize {
        self.raw.horizon.steps
    }

    /// The reference at the nodes: `ahead(s)` is the flat output `s` seconds ahead of now, moved
    /// within `position_error_m` of the measured position.
    fn horizon(&self, ahead: &dyn Fn(f64) -> FlatOutput, x: &StateVector, thrust_gain: f64) -> Horizon {
        let n = self.steps();
        let mut outputs: Vec<FlatOutput> = (0..=n).map(|k| ahead(k as f64 * self.stepper.step_s)).collect();
        let error = block(x, idx::POS) - outputs[0].position;
        let (norm, max) = (error.norm(), self.raw.limits.position_error_m);
        if norm > max {
            let shift = error * (1.0 - max / norm);
            for r in &mut outputs {
                r.position += shift;
            }
        }
        let (w2_min, w2_max) = self.mixer.squared_speed_range();
        let mut states = Vec::with_capacity(n + 1);
        let mut inputs = Vec::with_capacity(n + 1);
        for r in &outputs {
            let fs = flat_state(&self.flat, r);
            let w2 =
                // A thrust-gain estimate: the model's thrust is 1 + k times the vehicle's.
                self.mixer.squared_speeds(&Vector4::new(
                    fs.thrust / (1.0 + thrust_gain),
                    fs.torque.x,
                    fs.torque.y,
                    fs.torque.z,
                ));
            let speeds: RotorCommand = std::array::from_fn(|i| w2[i].clamp(w2_min, w2_max).sqrt());
            let mut s = StateVector::zeros();
            s.fixed_rows_mut::<3>(idx::POS).copy_from(&r.position);
            s.fixed_rows_mut::<3>(idx::VEL).copy_from(&r.velocity);
            s.fixed_rows_mut::<3>(idx::EULER).copy_from(&euler_from_rotation(&fs.rotation));
            s.fixed_rows_mut::<3>(idx::OMEGA).copy_from(&fs.omega);
            for i in 0..4 {
                s[idx::ROTOR + i] = speeds[i];
            }
            states.push(s);
            inputs.push(speeds);
        }
        inputs.pop();
        Horizon { states, inputs }
    }

    /// The state difference `a - b` with the yaw wrapped.
    fn difference(a: &StateVector, b: &StateVector) -> StateVector {
        let mut d = a - b;
        d[idx::EULER + 2] = wrap_angle(d[idx::EULER + 2]);
        d
    }

    /// The warm start: the last solution shifted by one tick, or (first tick, after a fallback)
    /// the reference inputs simulated from the start state. Returns the start state: the measured
    /// one with the rotor block of [`RotorState`] (measured, or the shifted plan's at this tick,
    /// the reference's at the first).
    fn warm_start(&self, s: &mut MpcState, reference: &Horizon, x: &StateVector) -> StateVector {
        let n = self.steps();
        let mut start = *x;
        let mut take_rotors = |from: &StateVector| {
            if self.raw.rotor_state == RotorState::Predicted {
                for i in idx::ROTOR..STATE_DIM {
                    start[i] = from[i];
                }
            }
        };
        if s.states.len() == n + 1 && s.inputs.len() == n {
            let shift = self.dt_s / self.stepper.step_s;
            let old_states = std::mem::take(&mut s.states);
            let old_inputs = std::mem::take(&mut s.inputs);
            let old_working = std::mem::take(&mut s.working);
            for k in 0..=n {
                let at = k as f64 + shift;
                let j = (at.floor() as usize).min(n);
                let f = if j < n { at - j as f64 } else { 0.0 };
                let mut xk = old_states[j];
                if f > 0.0 {
                    xk += Self::difference(&old_states[j + 1], &old_states[j]) * f;
                }
                s.states.push(xk);
                if k < n {
                    let ju = j.min(n - 1);
                    s.inputs.push(old_inputs[ju]);
                    if old_working.len() == 4 * n {
                        s.working.extend_from_slice(&old_working[4 * ju..4 * ju + 4]);
                    }
                }
            }
            take_rotors(&s.states[0]);
            s.states[0] = start;
        } else {
            take_rotors(&reference.states[0]);
            s.working.clear();
            s.states = self.predict(&start, &reference.inputs, &s.offset);
            s.inputs.clone_from(&reference.inputs);
        }
        start
    }

    /// Updates the offset estimate from the previous tick's prediction.
    fn estimate_offset(&self, s: &mut MpcState, x: &StateVector) {
        let (Some(o), Some((x_prev, u_prev))) = (&self.raw.offset_free, s.last) else { return };
        let substeps = (self.dt_s / 0.005).ceil().max(1.0) as usize;
        let predicted = self.stepper.advance(&x_prev, &u_prev, &s.offset, self.dt_s, substeps);
        let clamped = |v: Vector3<f64>, max: f64| if v.norm() > max { v * (max / v.norm()) } else { v };
        let mut innovation = (block(x, idx::VEL) - block(&predicted, idx::VEL)) / self.dt_s;
        if let Some(g) = o.thrust_gain {
            // The part along the model's specific force is a thrust-gain error.
            let mut force = block(&self.stepper.deriv(&x_prev, &u_prev, &Offset::default()), idx::VEL);
            force.z += self.stepper.gravity;
            let norm2 = force.norm_squared();
            let along = innovation.dot(&force) / norm2;
            if along.is_finite() && norm2 > 1e-6 {
                s.offset.thrust_gain = (s.offset.thrust_gain + g * along).clamp(-0.5, 0.5);
                innovation -= force * along;
            }
        }
        if innovation.iter().all(|v| v.is_finite()) {
            s.offset.linear_m_s2 = clamped(s.offset.linear_m_s2 + innovation * o.gain, o.max_m_s2);
        }
        if let Some(g) = o.angular_gain {
            let innovation = (block(x, idx::OMEGA) - block(&predicted, idx::OMEGA)) / self.dt_s;
            if innovation.iter().all(|v| v.is_finite()) {
                let max = o.max_rad_s2.unwrap_or(DEFAULT_MAX_ANGULAR_OFFSET);
                s.offset.angular_rad_s2 = clamped(s.offset.angular_rad_s2 + innovation * g, max);
            }
        }
    }

    /// One tick: the command for the reference `ahead(s)` (`s` seconds from now) given the state
    /// `x`. [`Controller::update`] calls this with the reference extrapolated by its derivatives;
    /// a flight loop that knows the path passes it instead.
    pub fn update_ahead(
        &self,
        s: &mut MpcState,
        ahead: &dyn Fn(f64) -> FlatOutput,
        x: &StateVector,
    ) -> CascadeCommand {
        s.stats.ticks += 1;
        let reference = self.horizon(ahead, x, s.offset.thrust_gain);
        if !x.iter().all(|v| v.is_finite()) {
            return self.fall_back(s, &reference, x);
        }
        self.estimate_offset(s, x);
        let x = &self.warm_start(s, &reference, x);
        match self.iterate(s, &reference, x) {
            Some(u) => {
                s.last = Some((*x, u));
                self.command(s, &u)
            }
            None => self.fall_back(s, &reference, x),
        }
    }

    /// The reference's rotor speeds at node 0, and a cold start next tick.
    fn fall_back(&self, s: &mut MpcState, reference: &Horizon, x: &StateVector) -> CascadeCommand {
        s.stats.fallbacks += 1;
        s.states.clear();
        s.inputs.clear();
        s.working.clear();
        let u = reference.inputs[0].map(|w| if w.is_finite() { w } else { self.stepper.speed_range.0 });
        s.last = x.iter().all(|v| v.is_finite()).then_some((*x, u));
        self.command(s, &u)
    }

    fn command(&self, s: &MpcState, u: &RotorCommand) -> CascadeCommand {
        let u = u.map(|w| w.clamp(self.stepper.speed_range.0, self.stepper.speed_range.1));
        let wrench = self.mixer.wrench(&u);
        let plan = s.states.get(1);
        CascadeCommand {
            rotor_speeds: u,
            clipped: s.working.iter().take(4).any(|b| *b != Bound::Free),
            thrust: wrench[0],
            torque: Vector3::new(wrench[1], wrench[2], wrench[3]),
            attitude_sp: plan
                .map(|p| rotation_matrix(&block(p, idx::EULER)))
                .unwrap_or_else(nalgebra::Matrix3::identity),
            rate_sp: plan.map(|p| block(p, idx::OMEGA)).unwrap_or_default(),
        }
    }

    /// The weight and residual of node `k` (`x_k - x_ref,k`, the yaw wrapped, the tilt penalty
    /// folded in).
    fn node_cost(&self, k: usize, xk: &StateVector, xref: &StateVector) -> (StateVector, StateVector) {
        let mut w = self.weights;
        if k == self.steps() {
            w *= self.raw.weights.terminal;
        }
        let mut e = Self::difference(xk, xref);
        let (tilt, tw) = (self.tilt_max, self.raw.limits.tilt_weight);
        for i in [idx::EULER, idx::EULER + 1] {
            let angle = xk[i];
            if angle.abs() > tilt {
                // a (x - r1)^2 + b (x - r2)^2 = (a + b) (x - (a r1 + b r2) / (a + b))^2 + const, in
                // the residual's terms: r1 = x - e, r2 = +-tilt.
                let limit_residual = angle - tilt.copysign(angle);
                let total = w[i] + tw;
                e[i] = (w[i] * e[i] + tw * limit_residual) / total;
                w[i] = total;
            }
        }
        (w, e)
    }

    /// Linearises at the warm start and condenses: the tick's QP in the input increments.
    fn condense(&self, s: &MpcState, reference: &Horizon, x: &StateVector) -> Condensed {
        let n = self.steps();
        let nu = 4 * n;
        // Linearisation and gaps.
        let mut a: Vec<StateJacobian> = Vec::with_capacity(n);
        let mut b: Vec<InputJacobian> = Vec::with_capacity(n);
        let mut gaps: Vec<StateVector> = Vec::with_capacity(n);
        for k in 0..n {
            let (f, ak, bk) = self.stepper.linearise(&s.states[k], &s.inputs[k], &s.offset);
            gaps.push(Self::difference(&f, &s.states[k + 1]));
            a.push(ak);
            b.push(bk);
        }
        // Free response h_k and the node costs.
        let mut free = Vec::with_capacity(n + 1);
        free.push(Self::difference(x, &s.states[0]));
        for k in 0..n {
            let next = a[k] * free[k] + gaps[k];
            free.push(next);
        }
        // Backward recursion: S_k, s_k (k = N .. 1).
        let mut big_s: Vec<StateJacobian> = vec![StateJacobian::zeros(); n + 1];
        let mut small_s: Vec<StateVector> = vec![StateVector::zeros(); n + 1];
        for k in (1..=n).rev() {
            let (w, e) = self.node_cost(k, &s.states[k], &reference.states[k]);
            let mut sk = StateJacobian::from_diagonal(&w);
            let mut vk = w.component_mul(&(e + free[k]));
            if k < n {
                let as_next = big_s[k + 1] * a[k];
                sk += a[k].transpose() * as_next;
                vk += a[k].transpose() * small_s[k + 1];
            }
            big_s[k] = sk;
            small_s[k] = vk;
        }
        // The condensed Hessian and gradient.
        let r = self.raw.weights.input;
        let mut h = DMatrix::zeros(nu, nu);
        let mut g = DVector::zeros(nu);
        let mut lb = DVector::zeros(nu);
        let mut ub = DVector::zeros(nu);
        // gamma holds Gamma_{j+1, i} for i <= j as j advances: Gamma_{j+1,i} = A_j Gamma_{j,i}.
        let mut gamma: Vec<InputJacobian> = Vec::with_capacity(n);
        for j in 0..n {
            for gi in gamma.iter_mut() {
                *gi = a[j] * *gi;
            }
            gamma.push(b[j]);
            let sb: InputJacobian = big_s[j + 1] * b[j];
            for (i, gi) in gamma.iter().enumerate() {
                let block = gi.transpose() * sb;
                for p in 0..4 {
                    for q in 0..4 {
                        h[(4 * i + p, 4 * j + q)] = block[(p, q)];
                        h[(4 * j + q, 4 * i + p)] = block[(p, q)];
                    }
                }
            }
            let gj: SVector<f64, 4> = b[j].transpose() * small_s[j + 1];
            for p in 0..4 {
                h[(4 * j + p, 4 * j + p)] += r;
                g[4 * j + p] = gj[p] + r * (s.inputs[j][p] - reference.inputs[j][p]);
                lb[4 * j + p] = self.stepper.speed_range.0 - s.inputs[j][p];
                ub[4 * j + p] = self.stepper.speed_range.1 - s.inputs[j][p];
            }
        }
        Condensed { qp: BoxQp { h, g, lb, ub }, a, b, gaps, dx0: free[0] }
    }

    /// Condenses, solves and updates the trajectory; the new first input, or `None` when anything
    /// is not finite.
    fn iterate(&self, s: &mut MpcState, reference: &Horizon, x: &StateVector) -> Option<RotorCommand> {
        let n = self.steps();
        let c = self.condense(s, reference, x);
        let sol = c.qp.solve(&s.working, self.raw.solver.max_iterations);
        s.stats.qp_iterations += sol.iterations as u64;
        if !sol.z.iter().all(|v| v.is_finite()) {
            return None;
        }
        if !sol.converged {
            s.stats.not_converged += 1;
        }
        // The new trajectory: u_k + du_k, x_k + dx_k.
        let mut dx = c.dx0;
        for k in 0..n {
            let du = Vector4::new(sol.z[4 * k], sol.z[4 * k + 1], sol.z[4 * k + 2], sol.z[4 * k + 3]);
            for p in 0..4 {
                s.inputs[k][p] =
                    (s.inputs[k][p] + du[p]).clamp(self.stepper.speed_range.0, self.stepper.speed_range.1);
            }
            s.states[k] += dx;
            dx = c.a[k] * dx + c.b[k] * du + c.gaps[k];
        }
        s.states[n] += dx;
        s.working = sol.working;
        let ok = s.states.iter().all(|v| v.iter().all(|x| x.is_finite()));
        ok.then_some(s.inputs[0])
    }

    /// The QP the next [`Mpc::update_ahead`] from `s` would solve (for tests and benchmarks).
    pub fn next_qp(&self, s: &MpcState, ahead: &dyn Fn(f64) -> FlatOutput, x: &StateVector) -> BoxQp {
        let mut s = s.clone();
        let reference = self.horizon(ahead, x, s.offset.thrust_gain);
        self.estimate_offset(&mut s, x);
        let x = self.warm_start(&mut s, &reference, x);
        self.condense(&s, &reference, &x).qp
    }

    /// The open-loop prediction of `inputs` from `x` on the model (node states, `inputs.len() + 1`).
    pub fn predict(&self, x: &StateVector, inputs: &[RotorCommand], offset: &Offset) -> Vec<StateVector> {
        let mut out = vec![*x];
        for u in inputs {
            let next = self.stepper.step(out.last().expect("starts with x"), u, offset);
            out.push(next);
        }
        out
    }
}

/// The flat output `tau` seconds after `r`, by its Taylor polynomial to the snap (the yaw to its
/// acceleration): the preview [`Controller::update`] uses.
pub fn extrapolate(r: &FlatOutput, tau: f64) -> FlatOutput {
    let (t2, t3, t4) = (tau * tau / 2.0, tau * tau * tau / 6.0, tau.powi(4) / 24.0);
    FlatOutput {
        position: r.position + r.velocity * tau + r.acceleration * t2 + r.jerk * t3 + r.snap * t4,
        velocity: r.velocity + r.acceleration * tau + r.jerk * t2 + r.snap * t3,
        acceleration: r.acceleration + r.jerk * tau + r.snap * t2,
        jerk: r.jerk + r.snap * tau,
        snap: r.snap,
        yaw: r.yaw + r.yaw_rate * tau + r.yaw_accel * t2,
        yaw_rate: r.yaw_rate + r.yaw_accel * tau,
        yaw_accel: r.yaw_accel,
    }
}

impl Controller for Mpc {
    type Reference = FlatOutput;
    type Measurement = StateVector;
    type Command = CascadeCommand;
    type State = MpcState;

    fn init(&self, _x: &StateVector) -> MpcState {
        MpcState {
            states: Vec::new(),
            inputs: Vec::new(),
            working: Vec::new(),
            offset: Offset::default(),
            last: None,
            stats: MpcStats::default(),
        }
    }

    fn update(&self, s: &mut MpcState, r: &FlatOutput, x: &StateVector) -> CascadeCommand {
        self.update_ahead(s, &|tau| extrapolate(r, tau), x)
    }
}
