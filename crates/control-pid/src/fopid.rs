//! Fractional-order PID `C(s) = Kp + Ki s^-lambda + Kd s^mu`, Grunwald-Letnikov with a short
//! memory.
//!
//! ```text
//! I_k   = I_(k-1) + Ts e_k                                   (exact running integral, as in PID)
//! J_k   = Ts^(lambda-1) sum_(j=0..L) w_j^(1-lambda) I_(k-j)   (order 1 - lambda: s^-lambda = s^(1-lambda) s^-1)
//! Dy_k  = Ts^-mu        sum_(j=0..L) w_j^(mu) y_(k-j)          (order mu, on the measurement)
//! D_k   = a D_(k-1) - (1 - a) Kd Dy_k,   a = Tf / (Tf + Ts)
//! u_k   = clamp(Kp e_k + Ki J_k + D_k + f_k)
//! ```
//! with Grunwald-Letnikov weights `w_0 = 1`, `w_j = w_(j-1) (1 - (gamma + 1) / j)` and memory
//! `L = round(memory / Ts)` samples. Truncating `s^-lambda` directly would be inaccurate (its
//! weights decay like `j^(lambda-1)`); the running integral is exact and only the order
//! `1 - lambda` part (weights decaying like `j^(lambda-2)`) is truncated. At `lambda = mu = 1` the
//! weights are `(1, 0, ...)` and `(1, -1, 0, ...)` and the controller is, to the bit, the PID of
//! [`crate::pid`], whatever the memory. Before the first sample the signals are taken as constant
//! (the history is filled with the first measurement and a zero integral).

use crate::controller::{Controller, Setpoint};
use crate::error::{Checks, ControlError};
use crate::pid::{PidConfig, check_common, filter_coefficient, output_and_integral};

/// FoPid parameters: a PID's plus the orders and the memory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FoPidConfig {
    /// Gains, filter, sample time, limits and anti-windup, as for PID.
    pub pid: PidConfig,
    /// Integral order lambda in (0, 2).
    pub lambda: f64,
    /// Derivative order mu in (0, 2).
    pub mu: f64,
    /// Memory of the Grunwald-Letnikov sums, s (> 0; at least one sample).
    pub memory_s: f64,
}

/// A validated FoPid with its weights.
#[derive(Debug, Clone, PartialEq)]
pub struct FoPid {
    cfg: FoPidConfig,
    w_int: Vec<f64>,
    w_der: Vec<f64>,
    scale_int: f64,
    scale_der: f64,
    filter_a: f64,
}

/// A FoPid's history: rings of the last `L + 1` integrals and measurements.
#[derive(Debug, Clone, PartialEq)]
pub struct FoPidState {
    /// Running integral of the error.
    pub integral: f64,
    /// Filtered derivative term.
    pub derivative: f64,
    /// Ring of past integrals (newest at `head`).
    i_hist: Vec<f64>,
    /// Ring of past measurements (newest at `head`).
    y_hist: Vec<f64>,
    head: usize,
    /// Whether the last output was saturated.
    pub saturated: bool,
}

impl FoPid {
    /// Validates `cfg`, reporting every invalid field.
    pub fn new(cfg: FoPidConfig) -> Result<Self, ControlError> {
        Self::with_prefix(cfg, "")
    }

    /// As [`FoPid::new`], with field names prefixed.
    pub fn with_prefix(cfg: FoPidConfig, prefix: &str) -> Result<Self, ControlError> {
        let mut c = Checks::with_prefix(prefix);
        check_common(&mut c, &cfg.pid);
        let open = |x: f64| x.is_finite() && x > 0.0 && x < 2.0;
        c.check(open(cfg.lambda), "lambda", cfg.lambda, "0 < lambda < 2");
        c.check(open(cfg.mu), "mu", cfg.mu, "0 < mu < 2");
        c.check(
            cfg.memory_s.is_finite() && cfg.memory_s >= cfg.pid.dt_s,
            "memory_s",
            cfg.memory_s,
            format!("a finite memory >= one sample ({} s)", cfg.pid.dt_s),
        );
        c.finish()?;
        let len = (cfg.memory_s / cfg.pid.dt_s).round() as usize + 1;
        let dt = cfg.pid.dt_s;
        Ok(Self {
            w_int: fracgrad::grid::gl_weights(1.0 - cfg.lambda, len),
            w_der: fracgrad::grid::gl_weights(cfg.mu, len),
            scale_int: dt.powf(cfg.lambda - 1.0),
            scale_der: if cfg.mu == 1.0 { 1.0 / dt } else { dt.powf(-cfg.mu) },
            filter_a: filter_coefficient(&cfg.pid),
            cfg,
        })
    }

    /// The parameters.
    pub fn config(&self) -> &FoPidConfig {
        &self.cfg
    }

    /// Samples of memory, `L + 1`.
    pub fn memory_len(&self) -> usize {
        self.w_int.len()
    }

    /// `sum_j w_j x_(k-j)` over a ring whose newest entry (at `head`) is replaced by `newest`.
    #[inline]
    fn gl_sum(w: &[f64], ring: &[f64], head: usize, newest: f64) -> f64 {
        let n = ring.len();
        let mut s = w[0] * newest;
        // Walk back from head - 1 without a modulo per term: two straight slices.
        let (recent, older) = ring.split_at(head);
        let back = recent.iter().rev().chain(older.iter().rev());
        for (wj, x) in w[1..].iter().zip(back.take(n - 1)) {
            s += wj * x;
        }
        s
    }
}

impl Controller for FoPid {
    type Reference = Setpoint;
    type Measurement = f64;
    type Command = f64;
    type State = FoPidState;

    fn init(&self, y: &f64) -> FoPidState {
        let n = self.memory_len();
        FoPidState {
            integral: 0.0,
            derivative: 0.0,
            i_hist: vec![0.0; n],
            y_hist: vec![*y; n],
            head: 0,
            saturated: false,
        }
    }

    fn update(&self, s: &mut FoPidState, r: &Setpoint, y: &f64) -> f64 {
        let n = self.memory_len();
        let head = (s.head + 1) % n;
        let e = r.value - y;
        let dy = self.scale_der * Self::gl_sum(&self.w_der, &s.y_hist, head, *y);
        s.derivative = self.filter_a * s.derivative - (1.0 - self.filter_a) * self.cfg.pid.kd * dy;
        let (i_hist, scale, w) = (&s.i_hist, self.scale_int, &self.w_int);
        let term = |i: f64| scale * Self::gl_sum(w, i_hist, head, i);
        let (u, integral, saturated) =
            output_and_integral(&self.cfg.pid, e, s.derivative, r.feedforward, s.integral, term);
        s.integral = integral;
        s.saturated = saturated;
        s.y_hist[head] = *y;
        s.i_hist[head] = integral;
        s.head = head;
        u
    }
}
