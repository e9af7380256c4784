//! Signals for fitting, extracted from a [`FlightLog`] resampled at a uniform rate (100 Hz by
//! default).
//!
//! * **World acceleration** `a_world[k] = (v[k+1] - v[k-1]) / (2 dt)` from the Vicon velocity
//!   (central difference, no further filter: the dataset's velocity is already Savitzky-Golay
//!   differentiated); invalid unless rows `k-1..=k+1` are all valid in the resampling mask (which
//!   is false within `gap_margin_s` of a dropped frame).
//! * **Onboard time shift**: the onboard streams lag the Vicon clock, and are logged in separate
//!   blocks (IMU, motors, power), so two lags are estimated per flight, each by maximising a
//!   normalised cross-correlation (means removed) over a grid of lags (1 ms steps by default,
//!   linear interpolation between samples, valid airborne rows): the **IMU lag** (gyro and
//!   specific force) from the gyro against the body rate differentiated from the Vicon attitude,
//!   `w_vicon[k] = log(q[k-1]^-1 q[k+1]) / (2 dt)` (summed over the three axes), and the **motor
//!   lag** (PWM and voltage) from the collective thrust proxy `sum_i (PWM_i V)^2` against the
//!   Vicon body-z specific force `(R^T (a_world + g e_z))_z`. The motor lag is an *effective*
//!   delay: it includes the motors' response, so the motor time constant fitted later
//!   ([`crate::fit`]) is what remains on top of it. The onboard signals are re-interpolated at
//!   `t + lag` so that row `k` of every signal describes the same instant. [`LagOption::Fixed`]
//!   uses given lags (0 = no shift). An estimate whose correlation is below
//!   `min_lag_correlation` (default 0.5: slow flights with little rotation) is not trusted and
//!   the lag is set to 0 (the correlation is still reported).
//! * **Angular acceleration** `w_dot[k] = (w[k+h] - w[k-h]) / (2 h dt)` of the shifted gyro with
//!   `h = angular_diff_half_width` (default 2: a central difference over 40 ms, which is the
//!   "light filter": it averages the gyro noise over 5 samples; `h = 1` doubles the noise).
//! * **Specific force** (IMU, body), shifted, minus the bias measured at rest before take-off
//!   (`f_imu - R^T g e_z` averaged over the rows with all motors off and the vehicle within 1 cm of
//!   its start height), if `imu_bias_from_rest` and such rows exist.
//! * **Usable rows** ([`Signals::usable`]): valid accelerations, airborne (`z > z_start +
//!   min_height_m`, `z_start` = the first row's height), every PWM > 0 and none above
//!   `saturation_fraction * pwm_full` (saturated rows say nothing about the thrust map).

use flightlog::{FlightLog, ResampleOptions, STANDARD_GRAVITY_M_S2, resample_with};
use nalgebra::{UnitQuaternion, Vector3};

use crate::error::SysIdError;

/// How to time-align the onboard signals with Vicon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LagOption {
    /// Estimate both lags per flight over `[min_s, max_s]` in steps of `step_s`.
    Estimate {
        /// Smallest lag tried, s.
        min_s: f64,
        /// Largest lag tried, s.
        max_s: f64,
        /// Step, s.
        step_s: f64,
    },
    /// Shift by these lags (s; positive: the onboard signals are late).
    Fixed {
        /// Lag of the gyro and specific force, s.
        imu_s: f64,
        /// Lag of the PWM and voltage, s.
        motor_s: f64,
    },
    /// One clock, and each logged command held from its row to the next (a simulator's
    /// zero-order hold): the gyro is not shifted, and the PWM of a grid row is the command held
    /// over the grid step that ends there, as the models' lag filters take it
    /// ([`crate::filtered_thrusts`]). With commands logged every `p` (the log's median sample
    /// period) and a grid step `dt`, that is the mean of the commands of the step, which the
    /// linear interpolation gives at `-(dt + p) / 2`: the PWM's lag.
    HeldCommands,
}

/// Options of [`Signals::from_log`].
#[derive(Debug, Clone, PartialEq)]
pub struct SignalOptions {
    /// Grid rate, Hz (default 100).
    pub rate_hz: f64,
    /// Rows within this time of a Vicon gap are invalid, s (default 0.03).
    pub gap_margin_s: f64,
    /// Time alignment of the onboard signals (default: estimate in [-0.10, 0.10] s by 1 ms).
    pub lag: LagOption,
    /// Lag estimates with a lower correlation fall back to 0 (default 0.5).
    pub min_lag_correlation: f64,
    /// Airborne: height above the first row's height, m (default 0.05).
    pub min_height_m: f64,
    /// Full-scale PWM (default 65535).
    pub pwm_full: f64,
    /// Rows with a PWM above this fraction of full scale are not usable (default 0.98).
    pub saturation_fraction: f64,
    /// Half-width `h` of the gyro central difference, samples (default 2).
    pub angular_diff_half_width: usize,
    /// Remove the at-rest bias of the IMU specific force (default true).
    pub imu_bias_from_rest: bool,
}

impl Default for SignalOptions {
    fn default() -> Self {
        SignalOptions {
            rate_hz: 100.0,
            gap_margin_s: 0.03,
            lag: LagOption::Estimate { min_s: -0.10, max_s: 0.10, step_s: 0.001 },
            min_lag_correlation: 0.5,
            min_height_m: 0.05,
            pwm_full: 65535.0,
            saturation_fraction: 0.98,
            angular_diff_half_width: 2,
            imu_bias_from_rest: true,
        }
    }
}

impl SignalOptions {
    /// The options of a simulator's logs (as `quadpinn learned-mpc` writes them): the defaults
    /// except three. The logs start in the air (no take-off to measure the ground from), so every
    /// row is airborne; the streams share one clock with the commands held between rows
    /// ([`LagOption::HeldCommands`]), so there is no lag to estimate (on the real logs the
    /// estimated PWM lead absorbs the motor response, which a model a controller integrates must
    /// hold as its motor lag instead); and the logged rates are exact, so the angular
    /// acceleration is the narrowest central difference (`h = 1`: a wider window averages the
    /// target but not the regressors, and biases the inertia up where the commands move fast).
    pub fn simulated() -> Self {
        SignalOptions {
            min_height_m: -1e3,
            lag: LagOption::HeldCommands,
            angular_diff_half_width: 1,
            ..SignalOptions::default()
        }
    }
}

/// Per-row signals of one flight on a uniform grid (all vectors of the same length). Fields are
/// public so that synthetic data can be built directly.
#[derive(Debug, Clone, PartialEq)]
pub struct Signals {
    /// Flight name (for messages and tables).
    pub name: String,
    /// Grid step, s.
    pub dt_s: f64,
    /// Time from the first row, s.
    pub t_s: Vec<f64>,
    /// Vicon position, world, m.
    pub position_m: Vec<Vector3<f64>>,
    /// Vicon velocity, world, m/s.
    pub velocity_m_s: Vec<Vector3<f64>>,
    /// Vicon attitude, body -> world.
    pub attitude: Vec<UnitQuaternion<f64>>,
    /// IMU gyro (time-shifted), body, rad/s.
    pub body_rate_rad_s: Vec<Vector3<f64>>,
    /// World acceleration from the Vicon velocity, m/s^2 (meaningful where `accel_valid`).
    pub accel_world_m_s2: Vec<Vector3<f64>>,
    /// Angular acceleration from the gyro, body, rad/s^2 (meaningful where `accel_valid`).
    pub ang_accel_rad_s2: Vec<Vector3<f64>>,
    /// IMU specific force (shifted, bias removed), body, m/s^2, if the log has it.
    pub specific_force_m_s2: Option<Vec<Vector3<f64>>>,
    /// PWM of M1..M4 (shifted), 0..pwm_full.
    pub pwm: Vec<[f64; 4]>,
    /// Battery voltage (shifted), V.
    pub vbat_v: Vec<f64>,
    /// Both accelerations are valid (inside the grid, away from gaps, shift in range).
    pub accel_valid: Vec<bool>,
    /// Rows usable for fitting (valid, airborne, not saturated).
    pub usable: Vec<bool>,
    /// Rows for evaluation: valid and airborne, saturated or not (the models are given the
    /// commands as they were, so they must predict saturated rows too).
    pub evaluable: Vec<bool>,
    /// The lag applied to the gyro and specific force, s.
    pub imu_lag_s: f64,
    /// Correlation (normalised, 1 = perfect) of gyro and Vicon rate at that lag; NaN if fixed.
    pub imu_lag_correlation: f64,
    /// The lag applied to the PWM and voltage, s.
    pub motor_lag_s: f64,
    /// Correlation of the thrust proxy and the Vicon body-z specific force at that lag; NaN if
    /// fixed.
    pub motor_lag_correlation: f64,
    /// The IMU bias removed, body, m/s^2.
    pub imu_bias_m_s2: Vector3<f64>,
}

impl Signals {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// True if there is no row.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// `n` rows at step `dt_s`, all usable and evaluable, at rest (zero vectors, identity
    /// attitude, zero commands, 4 V, no IMU): a canvas for synthetic data.
    pub fn synthetic_empty(name: &str, dt_s: f64, n: usize) -> Signals {
        let z = vec![Vector3::zeros(); n];
        Signals {
            name: name.to_string(),
            dt_s,
            t_s: (0..n).map(|k| k as f64 * dt_s).collect(),
            position_m: z.clone(),
            velocity_m_s: z.clone(),
            attitude: vec![UnitQuaternion::identity(); n],
            body_rate_rad_s: z.clone(),
            accel_world_m_s2: z.clone(),
            ang_accel_rad_s2: z,
            specific_force_m_s2: None,
            pwm: vec![[0.0; 4]; n],
            vbat_v: vec![4.0; n],
            accel_valid: vec![true; n],
            usable: vec![true; n],
            evaluable: vec![true; n],
            imu_lag_s: 0.0,
            imu_lag_correlation: f64::NAN,
            motor_lag_s: 0.0,
            motor_lag_correlation: f64::NAN,
            imu_bias_m_s2: Vector3::zeros(),
        }
    }

    /// The measured state at row `k` (Vicon position, velocity and attitude, the gyro's rate).
    pub fn state(&self, k: usize) -> crate::models::State {
        crate::models::State {
            position_m: self.position_m[k],
            velocity_m_s: self.velocity_m_s[k],
            attitude: self.attitude[k],
            body_rate_rad_s: self.body_rate_rad_s[k],
        }
    }

    /// Number of usable rows.
    pub fn usable_rows(&self) -> usize {
        self.usable.iter().filter(|&&u| u).count()
    }

    /// Reads a flight log in any format [`flightlog::read()`] knows (default read options) and
    /// extracts its signals with [`Signals::from_log`]: what the examples and commands do for
    /// every file they are given (they open it; this crate does no file IO).
    ///
    /// # Errors
    /// A read error of the log ([`SysIdError::FlightLog`], with its line and column), or any
    /// error of [`Signals::from_log`].
    pub fn read(name: &str, reader: impl std::io::Read, opts: &SignalOptions) -> Result<Signals, SysIdError> {
        let log = flightlog::read(reader, &flightlog::ReadOptions::default())?;
        Signals::from_log(name, &log, opts)
    }

    /// Extracts the fitting signals of `log` (see the module docs).
    ///
    /// # Errors
    /// Invalid options ([`SysIdError::InvalidOption`]), a resampling error, or fewer than 10
    /// usable rows ([`SysIdError::TooFewRows`]).
    pub fn from_log(name: &str, log: &FlightLog, opts: &SignalOptions) -> Result<Signals, SysIdError> {
        check(
            opts.rate_hz.is_finite() && opts.rate_hz > 0.0,
            "rate_hz",
            opts.rate_hz,
            "a finite number > 0",
        )?;
        check(opts.min_height_m.is_finite(), "min_height_m", opts.min_height_m, "a finite number")?;
        check(opts.pwm_full > 0.0, "pwm_full", opts.pwm_full, "a number > 0")?;
        check(
            opts.saturation_fraction > 0.0 && opts.saturation_fraction <= 1.0,
            "saturation_fraction",
            opts.saturation_fraction,
            "a number in (0, 1]",
        )?;
        check(
            opts.angular_diff_half_width >= 1,
            "angular_diff_half_width",
            opts.angular_diff_half_width,
            "an integer >= 1",
        )?;
        let ro = ResampleOptions { gap_margin_s: opts.gap_margin_s, ..Default::default() };
        let grid = resample_with(log, opts.rate_hz, &ro)?;
        let dt = grid.dt_s();
        let (ch, valid) = grid.into_parts();
        let n = ch.len();
        let z0 = ch.position_m.first().map_or(0.0, |p| p.z);

        // Vicon body rate from the attitude, for the lag estimate.
        let mut w_vicon = vec![Vector3::zeros(); n];
        let mut w_ok = vec![false; n];
        for k in 1..n.saturating_sub(1) {
            if valid[k - 1] && valid[k] && valid[k + 1] && ch.position_m[k].z > z0 + opts.min_height_m {
                let dq = ch.attitude[k - 1].inverse() * ch.attitude[k + 1];
                w_vicon[k] = dq.scaled_axis() / (2.0 * dt);
                w_ok[k] = true;
            }
        }
        // Vicon body-z specific force and the thrust proxy, for the motor lag.
        let gz = Vector3::new(0.0, 0.0, STANDARD_GRAVITY_M_S2);
        let fz_vicon: Vec<Vector3<f64>> = (0..n)
            .map(|k| {
                if w_ok[k] {
                    let a = (ch.velocity_m_s[k + 1] - ch.velocity_m_s[k - 1]) / (2.0 * dt);
                    Vector3::new(ch.attitude[k].inverse_transform_vector(&(a + gz)).z, 0.0, 0.0)
                } else {
                    Vector3::zeros()
                }
            })
            .collect();
        let proxy: Vec<Vector3<f64>> = (0..n)
            .map(|k| {
                let x2: f64 =
                    ch.rotor_cmd[k].iter().map(|u| (u / opts.pwm_full * ch.vbat_v[k]).powi(2)).sum();
                Vector3::new(x2, 0.0, 0.0)
            })
            .collect();
        let ((imu_lag_s, imu_lag_correlation), (motor_lag_s, motor_lag_correlation)) = match opts.lag {
            LagOption::Fixed { imu_s, motor_s } => ((imu_s, f64::NAN), (motor_s, f64::NAN)),
            LagOption::HeldCommands => ((0.0, f64::NAN), (-0.5 * (dt + log.median_dt_s()), f64::NAN)),
            LagOption::Estimate { min_s, max_s, step_s } => {
                check(step_s > 0.0 && max_s >= min_s, "lag.step_s", step_s, "> 0 with max_s >= min_s")?;
                let trust =
                    |(l, c): (f64, f64)| if c >= opts.min_lag_correlation { (l, c) } else { (0.0, c) };
                (
                    trust(estimate_lag(&ch.body_rate_rad_s, &w_vicon, &w_ok, dt, min_s, max_s, step_s)),
                    trust(estimate_lag(&proxy, &fz_vicon, &w_ok, dt, min_s, max_s, step_s)),
                )
            }
        };

        // Shifted onboard signals: value at t + lag.
        let shift = imu_lag_s / dt;
        let mshift = motor_lag_s / dt;
        let in_range = |k: usize| {
            let lo = k as f64 + shift.min(mshift);
            let hi = k as f64 + shift.max(mshift);
            lo >= 0.0 && hi <= (n - 1) as f64
        };
        let gyro: Vec<Vector3<f64>> =
            (0..n).map(|k| interp_vec(&ch.body_rate_rad_s, k as f64 + shift)).collect();
        let pwm: Vec<[f64; 4]> = (0..n)
            .map(|k| {
                let (i, s) = split(k as f64 + mshift, n);
                let (a, b) = (ch.rotor_cmd[i], ch.rotor_cmd[(i + 1).min(n - 1)]);
                std::array::from_fn(|m| a[m] + (b[m] - a[m]) * s)
            })
            .collect();
        let vbat: Vec<f64> = (0..n)
            .map(|k| {
                let (i, s) = split(k as f64 + mshift, n);
                ch.vbat_v[i] + (ch.vbat_v[(i + 1).min(n - 1)] - ch.vbat_v[i]) * s
            })
            .collect();
        let mut imu_bias = Vector3::zeros();
        let specific_force = ch.specific_force_m_s2.as_ref().map(|f| {
            let mut sf: Vec<Vector3<f64>> = (0..n).map(|k| interp_vec(f, k as f64 + shift)).collect();
            if opts.imu_bias_from_rest {
                let g = Vector3::new(0.0, 0.0, STANDARD_GRAVITY_M_S2);
                let mut sum = Vector3::zeros();
                let mut cnt = 0usize;
                let first_cmd = ch.rotor_cmd.iter().position(|u| u.iter().any(|&x| x > 0.0)).unwrap_or(n);
                for k in 0..first_cmd {
                    let rest = (ch.position_m[k].z - z0).abs() < 0.01 && valid[k];
                    if rest && in_range(k) {
                        sum += sf[k] - ch.attitude[k].inverse_transform_vector(&g);
                        cnt += 1;
                    }
                }
                if cnt >= 5 {
                    imu_bias = sum / cnt as f64;
                    for v in &mut sf {
                        *v -= imu_bias;
                    }
                }
            }
            sf
        });

        let h = opts.angular_diff_half_width;
        let mut acc = vec![Vector3::zeros(); n];
        let mut wdot = vec![Vector3::zeros(); n];
        let mut accel_valid = vec![false; n];
        let mut usable = vec![false; n];
        let mut evaluable = vec![false; n];
        let sat = opts.saturation_fraction * opts.pwm_full;
        for k in h.max(1)..n.saturating_sub(h.max(1)) {
            let ok = valid[k - 1..=k + 1].iter().all(|&v| v) && in_range(k - h) && in_range(k + h);
            if !ok {
                continue;
            }
            acc[k] = (ch.velocity_m_s[k + 1] - ch.velocity_m_s[k - 1]) / (2.0 * dt);
            wdot[k] = (gyro[k + h] - gyro[k - h]) / (2.0 * h as f64 * dt);
            accel_valid[k] = true;
            let airborne = ch.position_m[k].z > z0 + opts.min_height_m;
            let cmd_ok = pwm[k].iter().all(|&u| u > 0.0 && u <= sat);
            usable[k] = airborne && cmd_ok;
            evaluable[k] = airborne && pwm[k].iter().all(|&u| u > 0.0);
        }
        let airborne_count = evaluable.iter().filter(|&&u| u).count();
        if airborne_count < 10 {
            return Err(SysIdError::TooFewRows {
                what: format!("airborne rows of flight `{name}`"),
                rows: airborne_count,
                needed: 10,
            });
        }
        Ok(Signals {
            name: name.to_string(),
            dt_s: dt,
            t_s: ch.t_s,
            position_m: ch.position_m,
            velocity_m_s: ch.velocity_m_s,
            attitude: ch.attitude,
            body_rate_rad_s: gyro,
            accel_world_m_s2: acc,
            ang_accel_rad_s2: wdot,
            specific_force_m_s2: specific_force,
            pwm,
            vbat_v: vbat,
            accel_valid,
            usable,
            evaluable,
            imu_lag_s,
            imu_lag_correlation,
            motor_lag_s,
            motor_lag_correlation,
            imu_bias_m_s2: imu_bias,
        })
    }
}

fn check(
    ok: bool,
    field: &'static str,
    value: impl std::fmt::Display,
    expected: &'static str,
) -> Result<(), SysIdError> {
    if ok { Ok(()) } else { Err(SysIdError::InvalidOption { field, value: value.to_string(), expected }) }
}

/// Index and fraction of the fractional position `x`, clamped to the grid.
fn split(x: f64, n: usize) -> (usize, f64) {
    let x = x.clamp(0.0, (n - 1) as f64);
    let i = (x.floor() as usize).min(n.saturating_sub(2));
    (i, (x - i as f64).clamp(0.0, 1.0))
}

fn interp_vec(v: &[Vector3<f64>], x: f64) -> Vector3<f64> {
    let n = v.len();
    if n == 1 {
        return v[0];
    }
    let (i, s) = split(x, n);
    v[i].lerp(&v[i + 1], s)
}

/// The lag maximising the normalised cross-correlation (means over the `ok` rows removed) of
/// `onboard(t + lag)` with `vicon(t)`, summed over the three components.
fn estimate_lag(
    onboard: &[Vector3<f64>],
    vicon: &[Vector3<f64>],
    ok: &[bool],
    dt: f64,
    min_s: f64,
    max_s: f64,
    step_s: f64,
) -> (f64, f64) {
    let n = onboard.len();
    let cnt = ok.iter().filter(|&&o| o).count().max(1) as f64;
    let mo: Vector3<f64> = (0..n).filter(|&k| ok[k]).map(|k| onboard[k]).sum::<Vector3<f64>>() / cnt;
    let mv: Vector3<f64> = (0..n).filter(|&k| ok[k]).map(|k| vicon[k]).sum::<Vector3<f64>>() / cnt;
    let steps = ((max_s - min_s) / step_s).round() as usize;
    let mut best = (0.0, f64::NEG_INFINITY);
    for s in 0..=steps {
        let lag = min_s + s as f64 * step_s;
        let shift = lag / dt;
        let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
        for k in 0..n {
            let x = k as f64 + shift;
            if !ok[k] || x < 0.0 || x > (n - 1) as f64 {
                continue;
            }
            let g = interp_vec(onboard, x) - mo;
            let v = vicon[k] - mv;
            sxy += g.dot(&v);
            sxx += g.norm_squared();
            syy += v.norm_squared();
        }
        let c = if sxx > 0.0 && syy > 0.0 { sxy / (sxx * syy).sqrt() } else { f64::NEG_INFINITY };
        if c > best.1 {
            best = (lag, c);
        }
    }
    if best.1.is_finite() { best } else { (0.0, f64::NAN) }
}
