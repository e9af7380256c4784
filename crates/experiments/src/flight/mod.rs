//! Flying a controller along a reference: the closed loop of the cascade and the plant, the
//! desired attitude from flatness, and the paper's error metrics.

use control_pid::{Cascade, CascadeCommand, Controller, FlatModel, flat_state};
use quad_dynamics::rotation::{euler_from_rotation, wrap_angle};
use quad_dynamics::state::{block, idx};
use quad_dynamics::{
    DynamicsError, MotorModel, Quadcopter, Rk4, SimOptions, StateVector, Trajectory, Vehicle, Wind, simulate,
};
use serde::{Deserialize, Serialize};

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

impl Perturbation {
    /// The perturbation the tuning requires gains to survive: 2 ms latency, 1.5x slower motors.
    pub const ROBUSTNESS: Perturbation = Perturbation { latency_s: 2e-3, motor_slowdown: 1.5 };
    /// 3 ms of latency with 1.5x slower motors, where the reference simulator's own gains already
    /// limit-cycle: the tuning drives the clipping there to zero before it looks at accuracy, so
    /// that tuned gains keep a margin beyond [`Perturbation::ROBUSTNESS`].
    pub const MARGIN: Perturbation = Perturbation { latency_s: 3e-3, motor_slowdown: 1.5 };
}

/// Mean absolute error, mean squared error and integral squared error of one axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct AxisErrors {
    /// `mean |e|`.
    pub mae: f64,
    /// `mean e^2`.
    pub mse: f64,
    /// `int e^2 dt` (trapezoid).
    pub ise: f64,
    /// `max |e|`.
    pub max: f64,
}

/// Errors of x, y, z, roll, pitch, yaw.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Metrics {
    /// Per axis: x, y, z (m), roll, pitch, yaw (rad).
    pub axes: [AxisErrors; 6],
}

/// Names of the axes of [`Metrics`].
pub const AXES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

impl Metrics {
    /// Metrics of error samples `e[k][axis]` taken every `dt` from t = 0.
    pub fn from_errors(errors: &[[f64; 6]], dt: f64) -> Self {
        let n = errors.len() as f64;
        let mut m = Metrics::default();
        for (a, out) in m.axes.iter_mut().enumerate() {
            let col = errors.iter().map(|e| e[a]);
            out.mae = col.clone().map(f64::abs).sum::<f64>() / n;
            out.mse = col.clone().map(|e| e * e).sum::<f64>() / n;
            out.max = col.clone().map(f64::abs).fold(0.0, f64::max);
            out.ise = errors.windows(2).map(|w| 0.5 * dt * (w[0][a].powi(2) + w[1][a].powi(2))).sum();
        }
        m
    }

    /// The largest absolute error of x, y or z over the flight, m.
    pub fn max_position_axis_error(&self) -> f64 {
        self.axes[..3].iter().map(|a| a.max).fold(0.0, f64::max)
    }
}

/// The result of one flight.
#[derive(Debug, Clone)]
pub struct Flight {
    /// Every tick of the flight.
    pub record: Trajectory,
    /// Desired position and attitude at every tick: x, y, z, roll, pitch, yaw.
    pub desired: Vec<[f64; 6]>,
    /// Error (desired - obtained) at every tick, yaw wrapped to (-pi, pi].
    pub errors: Vec<[f64; 6]>,
    /// Ticks at which the mixer clamped a rotor.
    pub clipped_ticks: usize,
    /// The metrics of the errors.
    pub metrics: Metrics,
}

/// The vehicle with its motors slowed by `factor` (time constant times `factor`).
pub fn slowed(vehicle: &Vehicle, factor: f64) -> Vehicle {
    let mut v = vehicle.clone();
    v.motor = match v.motor {
        MotorModel::None => MotorModel::None,
        MotorModel::FirstOrder { tau_s } => MotorModel::FirstOrder { tau_s: tau_s * factor },
        MotorModel::SecondOrder { tau_s, zeta } => MotorModel::SecondOrder { tau_s: tau_s * factor, zeta },
    };
    v
}

/// The desired (x, y, z, roll, pitch, yaw) of a path at `t`: the reference position and the
/// flatness attitude with the vehicle's drag model.
pub fn desired_at(model: &FlatModel, path: &Path, t: f64) -> [f64; 6] {
    let r = path.at(t);
    let e = euler_from_rotation(&flat_state(model, &r).rotation);
    [r.position.x, r.position.y, r.position.z, e.x, e.y, r.yaw]
}

/// Flies `cascade` along `path` on `vehicle` from a hover at the path's start, with RK4 at the
/// given substep and tick rate of `opts` (its duration is the path's) and the perturbation. The
/// cascade's own feedforward setting applies (PID+FF: flatness).
pub fn fly(
    cascade: &Cascade,
    vehicle: &Vehicle,
    path: &Path,
    opts: &SimOptions,
    perturbation: Perturbation,
) -> Result<Flight, DynamicsError> {
    let ff = cascade.feedforward();
    fly_with(cascade, vehicle, path, opts, perturbation, |t| {
        let r = path.at(t);
        let f = ff.then(|| cascade.flatness_feedforward(&r));
        (r, f)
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
    mut guide: impl FnMut(f64) -> (control_pid::FlatOutput, Option<control_pid::Feedforward>),
) -> Result<Flight, DynamicsError> {
    fly_loop(vehicle, path, opts, perturbation, |x0| {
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
    fly_loop(vehicle, path, opts, perturbation, |x0| {
        let mut state = controller.init(x0);
        move |t, x| controller.update(&mut state, &t, x)
    })
}

/// The closed loop: `start(x0)` makes the per-tick step `(t, x) -> command` from the first state.
fn fly_loop<S: FnMut(f64, &StateVector) -> CascadeCommand>(
    vehicle: &Vehicle,
    path: &Path,
    opts: &SimOptions,
    perturbation: Perturbation,
    start: impl FnOnce(&StateVector) -> S,
) -> Result<Flight, DynamicsError> {
    let plant = Quadcopter::new(slowed(vehicle, perturbation.motor_slowdown));
    let x0 = plant.hover_state(path.start());
    let opts = SimOptions { duration_s: path.duration(), latency_s: perturbation.latency_s, ..*opts };
    let mut step = start(&x0);
    let mut clipped_ticks = 0;
    let record = simulate(&plant, &Rk4, &Wind::None, &x0, &opts, |t, x| {
        let cmd = step(t, x);
        clipped_ticks += usize::from(cmd.clipped);
        cmd.rotor_speeds
    })?;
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
    let metrics = Metrics::from_errors(&errors, 1.0 / opts.tick_hz);
    Ok(Flight { record, desired, errors, clipped_ticks, metrics })
}

/// Whether a flight is "clean": no rotor clipping and bounded errors (position within `max_pos_m`).
pub fn is_clean(f: &Flight, max_pos_m: f64) -> bool {
    f.clipped_ticks == 0
        && f.metrics.max_position_axis_error() < max_pos_m
        && f.metrics.axes.iter().all(|a| a.mae.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_of_a_known_signal() {
        // e = 1 on every axis for 11 samples 0.1 s apart: MAE = MSE = 1, ISE = 1 (one second).
        let e = vec![[1.0; 6]; 11];
        let m = Metrics::from_errors(&e, 0.1);
        for a in m.axes {
            assert!(
                (a.mae - 1.0).abs() < 1e-15 && (a.mse - 1.0).abs() < 1e-15 && (a.ise - 1.0).abs() < 1e-12
            );
        }
    }
}
