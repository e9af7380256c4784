//! Evaluation of [`AccelModel`]s on held-out flights.
//!
//! * **One-step**: at every evaluable row (valid accelerations, airborne; saturated rows
//!   included), the model's accelerations at the measured state and (lagged) commands against
//!   the measured ones (Vicon central difference, gyro central difference): RMSE of the vector
//!   error norm, `sqrt(mean |a_pred - a_meas|^2)`, m/s^2 and rad/s^2.
//! * **k-step**: from every evaluable row whose next `H` rows are evaluable too, the model is
//!   integrated open loop with the measured commands by semi-implicit Euler at the grid step
//!   (`v += dt a(s)`, `p += dt v`), and the velocity and position errors at the horizon are
//!   pooled as RMSE of the norms. [`AttitudeMode::Measured`]: attitude and body rate are replayed
//!   from the measurement (Vicon attitude, gyro) at every step, which isolates the translational
//!   model; [`AttitudeMode::Predicted`]: they are integrated from the model's angular
//!   acceleration (`w += dt w_dot`, `q = q exp(w dt)`, body rates), which an open-loop quadcopter
//!   without its controller diverges from quickly.
//!
//! All metrics pool the rows of all test flights.

use nalgebra::UnitQuaternion;

use crate::models::{AccelModel, filtered_thrusts};
use crate::signals::Signals;

/// Flights fitted on. Every trajectory type with two or more flights has some in each set: circle
/// (slow, medium, fast rep 1), figure eight (slow, medium), helix (slow) and the only oval flight.
pub const TRAIN_FLIGHTS: [&str; 7] = [
    "B2_circle_slow_rep1",
    "B2_circle_medium_rep1",
    "B2_circle_fast_rep1",
    "B3_figure8_slow_rep1",
    "B3_figure8_medium_rep1",
    "B5_helix_slow_rep1",
    "B7_oval_fast_rep1",
];

/// Held-out flights: the fast repeat of the circle, the fast figure eight and helix (harder than
/// most of training), and the linear ramp B6, kept out of fitting because it sits at full PWM
/// near the ground (at most 0.2 m, 2.9-3.1 V): its few unsaturated rows would add little, and it
/// tests extrapolation to a low battery and saturation.
pub const TEST_FLIGHTS: [&str; 4] =
    ["B2_circle_fast_rep2", "B3_figure8_fast_rep1", "B5_helix_fast_rep1", "B6_linear_ramp_rep1"];

/// How attitude is obtained during k-step prediction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AttitudeMode {
    /// Replayed from the measurement.
    Measured,
    /// Integrated from the model.
    Predicted,
}

/// Metrics of one model.
#[derive(Debug, Clone, PartialEq)]
pub struct Metrics {
    /// Model name.
    pub model: String,
    /// One-step linear acceleration RMSE, m/s^2.
    pub lin_rmse_m_s2: f64,
    /// One-step angular acceleration RMSE, rad/s^2.
    pub ang_rmse_rad_s2: f64,
    /// Rows of the one-step metrics.
    pub rows: usize,
    /// Per horizon (s): velocity RMSE (m/s), position RMSE (m), windows.
    pub k_step: Vec<(f64, f64, f64, usize)>,
}

struct Acc {
    sse: f64,
    n: usize,
}

impl Acc {
    fn add(&mut self, e2: f64) {
        self.sse += e2;
        self.n += 1;
    }
    fn rmse(&self) -> f64 {
        if self.n == 0 { f64::NAN } else { (self.sse / self.n as f64).sqrt() }
    }
}

/// One-step and k-step metrics of `model` pooled over `test`, for horizons in seconds (rounded to
/// whole grid steps).
pub fn evaluate(model: &dyn AccelModel, test: &[Signals], horizons_s: &[f64], mode: AttitudeMode) -> Metrics {
    let (mut lin, mut ang) = (Acc { sse: 0.0, n: 0 }, Acc { sse: 0.0, n: 0 });
    let mut kv: Vec<(Acc, Acc)> =
        horizons_s.iter().map(|_| (Acc { sse: 0.0, n: 0 }, Acc { sse: 0.0, n: 0 })).collect();
    for sig in test {
        let thrusts = filtered_thrusts(model, &sig.pwm, &sig.vbat_v, sig.dt_s);
        let n = sig.len();
        for k in 0..n {
            if !sig.evaluable[k] {
                continue;
            }
            let a = model.accel_from_thrusts(&sig.state(k), &thrusts[k]);
            lin.add((a.linear_world_m_s2 - sig.accel_world_m_s2[k]).norm_squared());
            ang.add((a.angular_body_rad_s2 - sig.ang_accel_rad_s2[k]).norm_squared());
        }
        // Run lengths of consecutive evaluable rows, to find the windows quickly.
        let mut run = vec![0usize; n + 1];
        for k in (0..n).rev() {
            run[k] = if sig.evaluable[k] { run[k + 1] + 1 } else { 0 };
        }
        for (h_i, &h_s) in horizons_s.iter().enumerate() {
            let h = (h_s / sig.dt_s).round().max(1.0) as usize;
            for k in 0..n {
                if run[k] < h + 1 {
                    continue;
                }
                let mut s = sig.state(k);
                for j in 0..h {
                    let a = model.accel_from_thrusts(&s, &thrusts[k + j]);
                    s.velocity_m_s += sig.dt_s * a.linear_world_m_s2;
                    s.position_m += sig.dt_s * s.velocity_m_s;
                    match mode {
                        AttitudeMode::Measured => {
                            s.attitude = sig.attitude[k + j + 1];
                            s.body_rate_rad_s = sig.body_rate_rad_s[k + j + 1];
                        }
                        AttitudeMode::Predicted => {
                            s.body_rate_rad_s += sig.dt_s * a.angular_body_rad_s2;
                            s.attitude *= UnitQuaternion::from_scaled_axis(s.body_rate_rad_s * sig.dt_s);
                        }
                    }
                }
                kv[h_i].0.add((s.velocity_m_s - sig.velocity_m_s[k + h]).norm_squared());
                kv[h_i].1.add((s.position_m - sig.position_m[k + h]).norm_squared());
            }
        }
    }
    Metrics {
        model: model.name().to_string(),
        lin_rmse_m_s2: lin.rmse(),
        ang_rmse_rad_s2: ang.rmse(),
        rows: lin.n,
        k_step: horizons_s.iter().zip(&kv).map(|(&h, (v, p))| (h, v.rmse(), p.rmse(), v.n)).collect(),
    }
}

/// Formats metrics as a plain-text table.
pub fn table(metrics: &[Metrics]) -> String {
    let mut s = String::new();
    let mut header = format!("{:<24} {:>7} {:>12} {:>14}", "model", "rows", "lin m/s^2", "ang rad/s^2");
    if let Some(m) = metrics.first() {
        for (h, ..) in &m.k_step {
            header += &format!(" {:>11} {:>11}", format!("v@{h}s m/s"), format!("p@{h}s m"));
        }
    }
    s += &header;
    s.push('\n');
    for m in metrics {
        s += &format!("{:<24} {:>7} {:>12.3} {:>14.2}", m.model, m.rows, m.lin_rmse_m_s2, m.ang_rmse_rad_s2);
        for (_, v, p, _) in &m.k_step {
            s += &format!(" {v:>11.4} {p:>11.4}");
        }
        s.push('\n');
    }
    s
}
