//! Output-error identification of the rotational model: fitted to what the protocol scores (the
//! body rate over open-loop windows of 0.5 s), not to the one-step angular acceleration.
//!
//! The one-step least squares of [`crate::fit`] regresses the differentiated gyro on the torque
//! of the same row; in closed loop that is biased (the rotor commands are the attitude
//! controller's reaction to the rates, and the differentiated gyro is mostly vibration), and the
//! model it gives diverges open loop (docs/identification.md, "The protocol"). Here each body axis
//! `i` has
//!
//! ```text
//! w_dot_i(t) = g_i u_i(t - d_i) - c_i w_i(t) + b_i
//! ```
//!
//! with `u_i` the torque combination of the (identified, lagged) rotor thrusts (roll and pitch:
//! `l/sqrt2 (-T1 - T2 + T3 + T4)`, `l/sqrt2 (-T1 + T2 + T3 - T4)`, N m; yaw: `-T1 + T2 - T3 + T4`,
//! N), `d_i` a delay of whole grid steps, `c_i` a damping (1/s, the closed-form stand-in for what
//! the rotors' and the airframe's rate damping does) and `b_i` a constant (rad/s^2). Rolled out by
//! the protocol's step (`w_{j+1} = (1 - c dt) w_j + dt (g u_{j-d} + b)`), the body rate after `h`
//! steps from a measured `w_0` is
//!
//! ```text
//! w_h = a^h w_0 + g sum_{j<h} a^(h-1-j) dt u_{k+j-d} + b sum_{j<h} a^(h-1-j) dt,    a = 1 - c dt
//! ```
//!
//! linear in `(g, b)` for a given `(c, d)`. So the fit is exact output-error least squares: for
//! every `(c, d)` of a grid, `(g, b)` minimise the sum over the training windows and every horizon
//! `h = 1..=50` of `(w_h - w_meas)^2` in closed form (2 x 2 normal equations), and the grid point
//! with the smallest sum wins. The windows are the protocol's start points of the training flights
//! (every `stride`-th). The translation is the identified model's ([`Identified`]).
//!
//! Two constraints keep it physics: the gain is not negative (the torque turns the body its own
//! way; a negative optimum is replaced by the best `b` alone), and the delay is at most 80 ms (the
//! data's PWM-to-angular-acceleration delay is 30-40 ms). Without them, on the NanoBench flights,
//! the fit runs to the longest delay tried (150 ms) with negative roll and pitch gains: the
//! delayed commands then predict the rate through the onboard controller's feedback (they are
//! its reaction to earlier rates), which scores a little better (body rate 0.60 against 0.62 of
//! naive at h = 50) and is no model of the vehicle.

use nalgebra::{Matrix2, Vector2, Vector3};

use crate::models::{
    Accel, AccelModel, Identified, State, filtered_thrusts, roll_pitch_torques, yaw_combination,
};
use crate::protocol::{STEPS, start_points};
use crate::signals::Signals;

/// The per-axis rotational model (in a model file, `crate::plant`, as its fields).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisModel {
    /// Input gain `g` (rad/s^2 per N m, yaw per N).
    pub gain: f64,
    /// Damping `c`, 1/s.
    pub damping_1_s: f64,
    /// Constant angular acceleration `b`, rad/s^2.
    pub bias_rad_s2: f64,
    /// Delay of the torque, grid steps.
    pub delay_steps: usize,
    /// The fit's root-mean-square body-rate error over the training windows and horizons, rad/s.
    pub rms_rad_s: f64,
}

/// Options of [`fit_output_error`].
#[derive(Debug, Clone, PartialEq)]
pub struct OutputErrorOptions {
    /// Damping values tried, 1/s.
    pub damping_grid_1_s: Vec<f64>,
    /// Largest delay tried, grid steps (every delay from 0 is tried).
    pub max_delay_steps: usize,
    /// Every `stride`-th start point of the training flights is a window.
    pub stride: usize,
}

impl Default for OutputErrorOptions {
    fn default() -> Self {
        OutputErrorOptions {
            damping_grid_1_s: (0..=40).map(|i| 0.5 * i as f64).collect(),
            max_delay_steps: 8,
            stride: 5,
        }
    }
}

/// The identified translation with the output-error rotation: the row `output-error` of the
/// protocol.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputError {
    /// The identified model (thrust map, drag, motor lag; its rotational part is not used).
    pub base: Identified,
    /// Roll, pitch, yaw.
    pub axes: [AxisModel; 3],
}

/// The torque combination of each axis from rotor thrusts.
fn inputs(thrusts_n: &[f64; 4], arm_length_m: f64) -> [f64; 3] {
    let (tx, ty) = roll_pitch_torques(thrusts_n, arm_length_m);
    [tx, ty, yaw_combination(thrusts_n)]
}

impl AccelModel for OutputError {
    fn name(&self) -> &str {
        "output-error"
    }
    fn rotor_thrusts_n(&self, pwm: &[f64; 4], vbat_v: f64) -> [f64; 4] {
        self.base.rotor_thrusts_n(pwm, vbat_v)
    }
    fn motor_time_constant_s(&self) -> f64 {
        self.base.motor_time_constant_s()
    }
    fn motor_order(&self) -> usize {
        self.base.motor_order()
    }
    /// Without the thrust history the delay cannot be applied: the undelayed accelerations.
    fn accel_from_thrusts(&self, state: &State, thrusts_n: &[f64; 4]) -> Accel {
        self.accel_with_inputs(state, thrusts_n, &inputs(thrusts_n, self.base.arm_length_m))
    }
    fn accel_at(&self, state: &State, thrusts: &[[f64; 4]], row: usize) -> Accel {
        let l = self.base.arm_length_m;
        let u: [f64; 3] =
            std::array::from_fn(|i| inputs(&thrusts[row.saturating_sub(self.axes[i].delay_steps)], l)[i]);
        self.accel_with_inputs(state, &thrusts[row], &u)
    }
}

impl OutputError {
    fn accel_with_inputs(&self, state: &State, thrusts_n: &[f64; 4], u: &[f64; 3]) -> Accel {
        let lin = self.base.accel_from_thrusts(state, thrusts_n).linear_world_m_s2;
        let w = state.body_rate_rad_s;
        let ang = Vector3::from_fn(|i, _| {
            let a = &self.axes[i];
            a.gain * u[i] - a.damping_1_s * w[i] + a.bias_rad_s2
        });
        Accel { linear_world_m_s2: lin, angular_body_rad_s2: ang }
    }
}

/// Fits the per-axis rotational models by output-error least squares over the protocol's windows
/// of `train` (see the module docs), with `base`'s thrust map and motor lag for the inputs.
/// `None` when the training flights have no window (with `opts.max_delay_steps` of history) or
/// the damping grid is empty.
pub fn fit_output_error(
    base: &Identified,
    train: &[Signals],
    opts: &OutputErrorOptions,
) -> Option<OutputError> {
    struct Flight {
        u: Vec<[f64; 3]>,
        w: Vec<Vector3<f64>>,
        starts: Vec<usize>,
        dt: f64,
    }
    let flights: Vec<Flight> = train
        .iter()
        .map(|sig| {
            let thrusts = filtered_thrusts(base, &sig.pwm, &sig.vbat_v, sig.dt_s);
            // The same windows for every delay: those with the longest delay's history.
            let starts: Vec<usize> = start_points(sig)
                .into_iter()
                .filter(|&k| k >= opts.max_delay_steps)
                .step_by(opts.stride.max(1))
                .collect();
            Flight {
                u: thrusts.iter().map(|t| inputs(t, base.arm_length_m)).collect(),
                w: sig.body_rate_rad_s.clone(),
                starts,
                dt: sig.dt_s,
            }
        })
        .collect();
    if flights.iter().all(|f| f.starts.is_empty()) || opts.damping_grid_1_s.is_empty() {
        return None;
    }
    let axes = std::array::from_fn(|axis| {
        let mut best: Option<AxisModel> = None;
        for d in 0..=opts.max_delay_steps {
            for &c in &opts.damping_grid_1_s {
                // Normal equations of (g, b) and the constant terms, accumulated over the windows.
                let (mut ata, mut atb, mut btb, mut n) =
                    (Matrix2::<f64>::zeros(), Vector2::<f64>::zeros(), 0.0, 0usize);
                for f in &flights {
                    let a = 1.0 - c * f.dt;
                    for &k in &f.starts {
                        let (mut base_w, mut phi_g, mut phi_b) = (f.w[k][axis], 0.0, 0.0);
                        for j in 0..STEPS {
                            base_w *= a;
                            phi_g = a * phi_g + f.dt * f.u[k + j - d][axis];
                            phi_b = a * phi_b + f.dt;
                            let r = f.w[k + j + 1][axis] - base_w;
                            let x = Vector2::new(phi_g, phi_b);
                            ata += x * x.transpose();
                            atb += x * r;
                            btb += r * r;
                            n += 1;
                        }
                    }
                }
                let Some(mut theta) = ata.try_inverse().map(|inv| inv * atb) else { continue };
                if theta.x < 0.0 {
                    // A torque that turns the body the wrong way is the feedback's correlation,
                    // not physics: the constrained optimum has no input (b alone).
                    theta = Vector2::new(0.0, atb.y / ata[(1, 1)]);
                }
                let sse = (btb - 2.0 * theta.dot(&atb) + theta.dot(&(ata * theta))).max(0.0);
                let rms = (sse / n.max(1) as f64).sqrt();
                if best.is_none_or(|b| rms < b.rms_rad_s) {
                    best = Some(AxisModel {
                        gain: theta.x,
                        damping_1_s: c,
                        bias_rad_s2: theta.y,
                        delay_steps: d,
                        rms_rad_s: rms,
                    });
                }
            }
        }
        best.unwrap_or(AxisModel {
            gain: 0.0,
            damping_1_s: 0.0,
            bias_rad_s2: 0.0,
            delay_steps: 0,
            rms_rad_s: f64::NAN,
        })
    });
    Some(OutputError { base: base.clone(), axes })
}
