//! Discrete PID with derivative on the measurement, a first-order derivative filter,
//! anti-windup (clamping or back-calculation) and output limits.
//!
//! With sample time `Ts`, error `e_k = r_k - y_k` and feedforward `f_k`:
//!
//! ```text
//! I_k = I_(k-1) + Ts e_k                                     (running integral of the error)
//! D_k = a D_(k-1) - (1 - a) Kd (y_k - y_(k-1)) / Ts,   a = Tf / (Tf + Ts)
//! v_k = Kp e_k + Ki I_k + D_k + f_k,     u_k = clamp(v_k, u_min, u_max)
//! ```
//! The derivative acts on the measurement, so a setpoint step gives no derivative kick;
//! `D(s) = -Kd s / (1 + Tf s) Y(s)` discretised by backward Euler.
//! Anti-windup: *clamping* keeps `I` when the output is saturated and the error pushes further
//! into the saturation; *back-calculation* adds `Ts (u_k - v_k) / (Ki Tt)` to `I` (Astrom and
//! Hagglund 2006, sec. 3.5).

use serde::{Deserialize, Serialize};

use crate::controller::{Controller, Setpoint};
use crate::error::{Checks, ControlError};

/// How the integrator is kept from winding up while the output saturates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum AntiWindup {
    /// No protection.
    None,
    /// Conditional integration.
    Clamping,
    /// Back-calculation with tracking time constant `tracking_time_s`.
    BackCalculation {
        /// Tracking time constant Tt, s.
        tracking_time_s: f64,
    },
}

/// PID parameters (units of the loop: output per unit of error).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidConfig {
    /// Proportional gain, >= 0.
    pub kp: f64,
    /// Integral gain, >= 0 (per second).
    pub ki: f64,
    /// Derivative gain, >= 0 (seconds).
    pub kd: f64,
    /// Derivative filter time constant Tf, >= 0 s (0: a plain backward difference).
    pub derivative_filter_s: f64,
    /// Sample time Ts, > 0 s.
    pub dt_s: f64,
    /// Output limits, `min < max` (infinite allowed).
    pub output_min: f64,
    /// Output limits, `min < max` (infinite allowed).
    pub output_max: f64,
    /// Anti-windup scheme.
    pub anti_windup: AntiWindup,
}

impl Default for PidConfig {
    fn default() -> Self {
        Self {
            kp: 0.0,
            ki: 0.0,
            kd: 0.0,
            derivative_filter_s: 0.0,
            dt_s: 0.005,
            output_min: f64::NEG_INFINITY,
            output_max: f64::INFINITY,
            anti_windup: AntiWindup::Clamping,
        }
    }
}

/// Checks what PID and FoPid share.
pub(crate) fn check_common(c: &mut Checks, cfg: &PidConfig) {
    c.non_negative("kp", cfg.kp);
    c.non_negative("ki", cfg.ki);
    c.non_negative("kd", cfg.kd);
    c.non_negative("derivative_filter_s", cfg.derivative_filter_s);
    c.positive("dt_s", cfg.dt_s);
    c.check(!cfg.output_min.is_nan(), "output_min", cfg.output_min, "a number (may be -inf)");
    c.check(
        cfg.output_min < cfg.output_max,
        "output_max",
        cfg.output_max,
        format!("> output_min ({})", cfg.output_min),
    );
    if let AntiWindup::BackCalculation { tracking_time_s } = cfg.anti_windup {
        c.positive("anti_windup.tracking_time_s", tracking_time_s);
    }
}

/// A validated PID.
#[derive(Debug, Clone, PartialEq)]
pub struct Pid {
    cfg: PidConfig,
    inv_dt: f64,
    filter_a: f64,
}

/// A PID's history.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidState {
    /// Running integral of the error, `sum Ts e`.
    pub integral: f64,
    /// Previous measurement.
    pub prev_y: f64,
    /// Filtered derivative term.
    pub derivative: f64,
    /// Whether the last output was saturated.
    pub saturated: bool,
}

impl Pid {
    /// Validates `cfg`, reporting every invalid field (names prefixed by `prefix`).
    pub fn new(cfg: PidConfig) -> Result<Self, ControlError> {
        Self::with_prefix(cfg, "")
    }

    /// As [`Pid::new`], with field names prefixed (for example `rate.x.`).
    pub fn with_prefix(cfg: PidConfig, prefix: &str) -> Result<Self, ControlError> {
        let mut c = Checks::with_prefix(prefix);
        check_common(&mut c, &cfg);
        c.finish()?;
        Ok(Self { cfg, inv_dt: 1.0 / cfg.dt_s, filter_a: filter_coefficient(&cfg) })
    }

    /// The parameters.
    pub fn config(&self) -> &PidConfig {
        &self.cfg
    }

    /// A state at `y` whose integral makes the output equal `u0` for zero error (bumpless transfer
    /// from a manual or other controller's output `u0`).
    pub fn init_bumpless(&self, y: f64, u0: f64) -> PidState {
        let integral = if self.cfg.ki > 0.0 { u0 / self.cfg.ki } else { 0.0 };
        PidState { integral, prev_y: y, derivative: 0.0, saturated: false }
    }
}

/// `a = Tf / (Tf + Ts)`.
pub(crate) fn filter_coefficient(cfg: &PidConfig) -> f64 {
    cfg.derivative_filter_s / (cfg.derivative_filter_s + cfg.dt_s)
}

/// The common output and anti-windup logic: given the error, the derivative term, the
/// feedforward and a map from a candidate integral to the integral term, returns the output and
/// the integral to keep.
#[inline]
pub(crate) fn output_and_integral(
    cfg: &PidConfig,
    e: f64,
    d: f64,
    ff: f64,
    integral: f64,
    integral_term: impl Fn(f64) -> f64,
) -> (f64, f64, bool) {
    let i_new = integral + cfg.dt_s * e;
    let v = cfg.kp * e + cfg.ki * integral_term(i_new) + d + ff;
    let u = v.clamp(cfg.output_min, cfg.output_max);
    let saturated = u != v;
    match cfg.anti_windup {
        AntiWindup::None => (u, i_new, saturated),
        AntiWindup::Clamping => {
            // Integrating would push further into the saturation: keep the old integral.
            if saturated && (v - u) * e > 0.0 {
                let v_old = cfg.kp * e + cfg.ki * integral_term(integral) + d + ff;
                (v_old.clamp(cfg.output_min, cfg.output_max), integral, true)
            } else {
                (u, i_new, saturated)
            }
        }
        AntiWindup::BackCalculation { tracking_time_s } => {
            let back = if cfg.ki > 0.0 { cfg.dt_s * (u - v) / (cfg.ki * tracking_time_s) } else { 0.0 };
            (u, i_new + back, saturated)
        }
    }
}

impl Controller for Pid {
    type Reference = Setpoint;
    type Measurement = f64;
    type Command = f64;
    type State = PidState;

    fn init(&self, y: &f64) -> PidState {
        self.init_bumpless(*y, 0.0)
    }

    fn update(&self, s: &mut PidState, r: &Setpoint, y: &f64) -> f64 {
        let e = r.value - y;
        let dy = self.inv_dt * (y - s.prev_y);
        s.derivative = self.filter_a * s.derivative - (1.0 - self.filter_a) * self.cfg.kd * dy;
        s.prev_y = *y;
        let (u, integral, saturated) =
            output_and_integral(&self.cfg, e, s.derivative, r.feedforward, s.integral, |i| i);
        s.integral = integral;
        s.saturated = saturated;
        u
    }
}
