//! The metrics of a flight: the paper's MAE, MSE and ISE per axis with the largest error, and what
//! the rotors did (energy, largest speed, time saturated).

use quad_dynamics::{Sample, Vehicle};
use serde::{Deserialize, Serialize};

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

/// What the rotors did during a flight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct RotorUse {
    /// Energy the rotors spent against their aerodynamic torque, `int sum_i eta_i c w_i^3 dt`
    /// (trapezoid over the ticks, the flown vehicle's coefficients), J.
    pub energy_j: f64,
    /// The largest rotor speed, rad/s.
    pub max_speed_rad_s: f64,
    /// Time during which the mixer clamped a rotor command, s.
    pub saturated_s: f64,
}

impl RotorUse {
    /// The rotor use of recorded samples `dt` apart on `flown`, with `clipped_ticks` clamped ticks.
    pub fn of(samples: &[Sample], flown: &Vehicle, dt: f64, clipped_ticks: usize) -> Self {
        let power = |s: &Sample| -> f64 {
            (0..4)
                .map(|i| {
                    flown.motor_efficiency[i] * flown.drag_torque_coeff * s.rotor_speeds[i].abs().powi(3)
                })
                .sum()
        };
        let energy_j = samples.windows(2).map(|w| 0.5 * dt * (power(&w[0]) + power(&w[1]))).sum();
        let max_speed_rad_s =
            samples.iter().flat_map(|s| s.rotor_speeds).fold(0.0, |m: f64, w| m.max(w.abs()));
        Self { energy_j, max_speed_rad_s, saturated_s: clipped_ticks as f64 * dt }
    }
}

/// Errors of x, y, z, roll, pitch, yaw, and the rotors' use.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Metrics {
    /// Per axis: x, y, z (m), roll, pitch, yaw (rad).
    pub axes: [AxisErrors; 6],
    /// Energy, largest speed and saturation of the rotors (zero in records written before they
    /// were measured).
    #[serde(default)]
    pub rotors: RotorUse,
}

/// Names of the axes of [`Metrics`].
pub const AXES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

impl Metrics {
    /// Metrics of error samples `e[k][axis]` taken every `dt` from t = 0 (rotor use zero).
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

    /// The mean of the x, y, z MAEs, m.
    pub fn position_mae(&self) -> f64 {
        self.axes[..3].iter().map(|a| a.mae).sum::<f64>() / 3.0
    }

    /// The mean of the roll, pitch, yaw MAEs, rad.
    pub fn attitude_mae(&self) -> f64 {
        self.axes[3..].iter().map(|a| a.mae).sum::<f64>() / 3.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use quad_dynamics::StateVector;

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

    #[test]
    fn rotor_energy_of_a_hover() {
        // Four rotors at w for 2 s: E = 4 c w^3 * 2 s; saturated 3 ticks of 0.01 s.
        let v = Vehicle::paper();
        let w = v.hover_speed();
        let s = |t| Sample { t, state: StateVector::zeros(), command: [w; 4], rotor_speeds: [w; 4] };
        let samples: Vec<Sample> = (0..=200).map(|k| s(k as f64 * 0.01)).collect();
        let u = RotorUse::of(&samples, &v, 0.01, 3);
        let expect = 4.0 * v.drag_torque_coeff * w.powi(3) * 2.0;
        assert!((u.energy_j - expect).abs() < 1e-9 * expect, "{} vs {expect}", u.energy_j);
        assert_eq!(u.max_speed_rad_s, w);
        assert!((u.saturated_s - 0.03).abs() < 1e-15);
    }
}
