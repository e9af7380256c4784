//! The error-state (multiplicative) extended Kalman filter: 15 error states
//! `(dp, dv, dtheta, db_a, db_g)` around the nominal state `(p, v, q, b_a, b_g)`.
//!
//! See docs/estimator.md for the equations; [`crate::nominal`] has the mechanisation and its
//! Jacobian.

use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};
use quad_dynamics::StateVector;
use quad_dynamics::sensors::{BaroFix, GnssFix, ImuDelta, ImuSample, MagFix, Measurement, PoseFix};

use crate::Estimator;
use crate::chi2::chi_square_quantile;
use crate::config::EkfConfig;
use crate::covariance::{
    ProcessNoise, gain, joseph_update, mahalanobis_squared, propagate, select_columns, symmetrise,
};
use crate::error::EstimatorError;
use crate::estimate::{Correction, Estimate, InitialBelief, plant_state};
use crate::nominal::{
    ERROR_DIM, ErrorMatrix, ErrorVector, ImuInput, Nominal, err, log_so3, mechanise_delta_linearised,
    mechanise_linearised, right_jacobian, skew,
};

/// The largest fix dimension (motion capture and GNSS: 6).
const MAX_FIX_DIM: usize = 6;

/// A validated error-state EKF (immutable parameters; the running filter is an [`EkfState`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Ekf {
    config: EkfConfig,
    /// Squared densities and walks.
    accel_psd: f64,
    gyro_psd: f64,
    accel_walk_psd: f64,
    gyro_walk_psd: f64,
    /// Measurement variances.
    mocap_pos_var: f64,
    mocap_att_var: f64,
    gnss_pos_var: f64,
    gnss_vel_var: f64,
    baro_var: f64,
    mag_var: f64,
    mag_field: Vector3<f64>,
    /// The gate thresholds by fix dimension (index = dimension), `+inf` without a gate.
    gate: [f64; MAX_FIX_DIM + 1],
}

/// The running filter: time, nominal state, error covariance and the held IMU sample.
#[derive(Debug, Clone, PartialEq)]
pub struct EkfState {
    t: f64,
    nominal: Nominal,
    covariance: ErrorMatrix,
    held: Option<ImuSample>,
    last_dt: f64,
    /// Per sensor (motion capture, GNSS, barometer, magnetometer): the time of the first of the
    /// fixes refused in a row, if the last was refused.
    refused_since: [Option<f64>; 4],
    /// Gate timeouts so far.
    reopened: usize,
}

impl EkfState {
    /// How many times the gate timed out (`EkfConfig::gate_timeout_s`) and the filter re-opened.
    pub fn gate_reopened(&self) -> usize {
        self.reopened
    }

    /// Time of the state, s.
    pub fn t(&self) -> f64 {
        self.t
    }

    /// The nominal state (the estimate).
    pub fn nominal(&self) -> &Nominal {
        &self.nominal
    }

    /// The 15 x 15 error-state covariance, blocks as in [`crate::nominal::err`].
    pub fn covariance(&self) -> &ErrorMatrix {
        &self.covariance
    }

    /// The position uncertainty, `sqrt(trace P_pp)`: the 1-sigma radius of the position error, m.
    /// It grows while no fix constrains the position (dead reckoning on the IMU).
    pub fn position_sigma_m(&self) -> f64 {
        self.covariance
            .fixed_view::<3, 3>(crate::nominal::err::POS, crate::nominal::err::POS)
            .trace()
            .max(0.0)
            .sqrt()
    }

    /// The IMU sample held over the next interval (the last one given to `predict`).
    pub fn held_imu(&self) -> Option<&ImuSample> {
        self.held.as_ref()
    }

    /// Body rate of the held IMU sample with the estimated gyro bias removed, rad/s (zero before
    /// the first sample), as in [`Estimate::omega`].
    pub fn omega(&self) -> Vector3<f64> {
        self.held.map_or(Vector3::zeros(), |s| s.angular_rate - self.nominal.gyro_bias)
    }

    /// The plant state vector of the estimate, equal to `ekf.estimate(self).to_state_vector()`
    /// without building the covariance of the [`Estimate`] (what a controller reads every tick).
    pub fn state_vector(&self) -> StateVector {
        let n = &self.nominal;
        plant_state(n.position, n.velocity, Estimate::euler_of(&n.attitude), self.omega())
    }

    /// The normalised estimation error squared of a true state, `e^T P^-1 e` with
    /// `e = truth (-) nominal` over the error blocks `[from, from + n)` (for example `(0, 9)` for
    /// position, velocity and attitude, `(0, 15)` for everything). `None` if that block of the
    /// covariance is not positive definite.
    pub fn nees(&self, truth: &Nominal, from: usize, n: usize) -> Option<f64> {
        let e = truth.boxminus(&self.nominal);
        let e = e.rows(from, n).into_owned();
        let p = self.covariance.view((from, from), (n, n)).into_owned();
        let chol = p.cholesky()?;
        Some(e.dot(&chol.solve(&e)))
    }
}

impl TryFrom<EkfConfig> for Ekf {
    type Error = EstimatorError;

    fn try_from(config: EkfConfig) -> Result<Self, Self::Error> {
        Ekf::new(config)
    }
}

impl Ekf {
    /// Whether the estimate `st` is healthy: its position uncertainty
    /// ([`EkfState::position_sigma_m`]) within the config's `max_position_sigma_m` (always, without
    /// a bound).
    pub fn is_healthy(&self, st: &EkfState) -> bool {
        self.config.max_position_sigma_m.is_none_or(|b| st.position_sigma_m() <= b)
    }

    /// Validates `config` (see [`EkfConfig::validate`]).
    pub fn new(config: EkfConfig) -> Result<Self, EstimatorError> {
        config.validate()?;
        let mut gate = [f64::INFINITY; MAX_FIX_DIM + 1];
        if let Some(p) = config.innovation_gate_probability {
            for (dim, g) in gate.iter_mut().enumerate().skip(1) {
                *g = chi_square_quantile(p, dim as f64);
            }
        }
        let sq = |x: f64| x * x;
        Ok(Self {
            accel_psd: sq(config.accel_noise_density_m_s2_per_sqrt_hz),
            gyro_psd: sq(config.gyro_noise_density_rad_s_per_sqrt_hz),
            accel_walk_psd: sq(config.accel_bias_random_walk_m_s3_per_sqrt_hz),
            gyro_walk_psd: sq(config.gyro_bias_random_walk_rad_s2_per_sqrt_hz),
            mocap_pos_var: sq(config.mocap_position_sigma_m),
            mocap_att_var: sq(config.mocap_attitude_sigma_rad),
            gnss_pos_var: sq(config.gnss_position_sigma_m),
            gnss_vel_var: sq(config.gnss_velocity_sigma_m_s),
            baro_var: sq(config.baro_sigma_m),
            mag_var: sq(config.mag_sigma),
            mag_field: Vector3::from(config.mag_field_world),
            gate,
            config,
        })
    }

    /// The validated config (to record beside results).
    pub fn config(&self) -> &EkfConfig {
        &self.config
    }

    /// The NIS threshold of the gate for a fix of dimension `dim` (`+inf` without a gate).
    pub fn gate_threshold(&self, dim: usize) -> f64 {
        self.gate.get(dim).copied().unwrap_or(f64::INFINITY)
    }

    /// The initial covariance: diagonal, from the config's `init_*_sigma` fields.
    pub fn initial_covariance(&self) -> ErrorMatrix {
        let c = &self.config;
        let mut d = ErrorVector::zeros();
        let sigmas = [
            c.init_position_sigma_m,
            c.init_velocity_sigma_m_s,
            c.init_attitude_sigma_rad,
            c.init_accel_bias_sigma_m_s2,
            c.init_gyro_bias_sigma_rad_s,
        ];
        for (k, s) in sigmas.iter().enumerate() {
            for i in 0..3 {
                d[3 * k + i] = s * s;
            }
        }
        ErrorMatrix::from_diagonal(&d)
    }

    /// The discrete process noise over `dt` (the white IMU noise of the held sample through the
    /// input Jacobian, and the bias random walks):
    ///
    /// ```text
    /// Q_pp = N_a^2 dt^3 / 4 I    Q_pv = N_a^2 dt^2 / 2 I    Q_vv = N_a^2 dt I
    /// Q_θθ = N_g^2 dt Jr Jr^T    (Jr = Jr(omega dt))
    /// Q_ba = W_a^2 dt I          Q_bg = W_g^2 dt I
    /// ```
    /// (one sample's white noise has the variance `N^2 / dt`; held over `dt` it enters `v` as
    /// `R n dt`, `p` as `R n dt^2 / 2` and `theta` as `-Jr n dt`).
    pub fn process_noise(&self, omega_dt: &Vector3<f64>, dt: f64) -> ErrorMatrix {
        self.process_noise_blocks(&right_jacobian(omega_dt), dt).to_matrix()
    }

    /// [`Ekf::process_noise`] by its blocks, with `Jr(omega dt)` given.
    fn process_noise_blocks(&self, jr: &Matrix3<f64>, dt: f64) -> ProcessNoise {
        let a = self.accel_psd;
        ProcessNoise {
            pp: a * dt * dt * dt / 4.0,
            pv: a * dt * dt / 2.0,
            vv: a * dt,
            att: jr * jr.transpose() * (self.gyro_psd * dt),
            ba: self.accel_walk_psd * dt,
            bg: self.gyro_walk_psd * dt,
        }
    }

    /// The filter state of a belief with an explicit covariance (for example a saved one).
    pub fn init_with_covariance(&self, belief: &InitialBelief, covariance: ErrorMatrix) -> EkfState {
        EkfState {
            t: belief.t,
            nominal: Nominal {
                position: belief.position,
                velocity: belief.velocity,
                attitude: belief.attitude,
                accel_bias: belief.accel_bias,
                gyro_bias: belief.gyro_bias,
            },
            covariance,
            held: None,
            last_dt: 0.0,
            refused_since: [None; 4],
            reopened: 0,
        }
    }

    /// Motion capture: position and attitude, 6-dimensional.
    fn correct_pose(&self, st: &mut EkfState, m: &PoseFix) -> Correction {
        let mut r = SVector::<f64, 6>::zeros();
        r.fixed_rows_mut::<3>(0).copy_from(&(m.position - st.nominal.position));
        r.fixed_rows_mut::<3>(3).copy_from(&log_so3(&(st.nominal.attitude.inverse() * m.attitude)));
        let (p, a) = (err::POS, err::ATT);
        let h = [p, p + 1, p + 2, a, a + 1, a + 2];
        let v = SVector::<f64, 6>::new(
            self.mocap_pos_var,
            self.mocap_pos_var,
            self.mocap_pos_var,
            self.mocap_att_var,
            self.mocap_att_var,
            self.mocap_att_var,
        );
        self.update(st, &r, &h, &v)
    }

    /// GNSS: position and velocity, 6-dimensional.
    fn correct_gnss(&self, st: &mut EkfState, m: &GnssFix) -> Correction {
        let mut r = SVector::<f64, 6>::zeros();
        r.fixed_rows_mut::<3>(0).copy_from(&(m.position - st.nominal.position));
        r.fixed_rows_mut::<3>(3).copy_from(&(m.velocity - st.nominal.velocity));
        let h = [0, 1, 2, 3, 4, 5].map(|i| err::POS + i);
        let (p, w) = (self.gnss_pos_var, self.gnss_vel_var);
        self.update(st, &r, &h, &SVector::<f64, 6>::new(p, p, p, w, w, w))
    }

    /// Barometer: world z, 1-dimensional.
    fn correct_baro(&self, st: &mut EkfState, m: &BaroFix) -> Correction {
        let r = SVector::<f64, 1>::new(m.altitude - st.nominal.position.z);
        self.update(st, &r, &[err::POS + 2], &SVector::<f64, 1>::new(self.baro_var))
    }

    /// Magnetometer: the field in the body frame, 3-dimensional, `h = R^T m`. With the attitude
    /// error on the right, `R = R_hat Exp(dtheta)`, `R^T m = Exp(-dtheta) R_hat^T m ~
    /// R_hat^T m + [R_hat^T m]x dtheta`: `H = [0 0 [R_hat^T m]x 0 0]`, not a selection, so this fix
    /// takes the dense update ([`Ekf::update_dense`]).
    fn correct_mag(&self, st: &mut EkfState, m: &MagFix) -> Correction {
        let predicted = st.nominal.attitude.inverse() * self.mag_field;
        let r = m.field_body - predicted;
        let mut h = SMatrix::<f64, 3, ERROR_DIM>::zeros();
        h.fixed_view_mut::<3, 3>(0, err::ATT).copy_from(&skew(&predicted));
        self.update_dense(st, &r, &h, &SVector::<f64, 3>::repeat(self.mag_var))
    }

    /// The Kalman update of a linearised fix `r = H dx + n` with a dense `H`: the same steps as
    /// [`Ekf::update`] with full matrix products (Joseph form `(I - K H) P (I - K H)^T + K R K^T`).
    fn update_dense<const M: usize>(
        &self,
        st: &mut EkfState,
        r: &SVector<f64, M>,
        h: &SMatrix<f64, M, ERROR_DIM>,
        noise_var: &SVector<f64, M>,
    ) -> Correction {
        if r.iter().any(|x| !x.is_finite()) || h.iter().any(|x| !x.is_finite()) {
            return Correction::Unusable { dim: M };
        }
        let p = &st.covariance;
        let pht: SMatrix<f64, ERROR_DIM, M> = p * h.transpose();
        let noise = SMatrix::<f64, M, M>::from_diagonal(noise_var);
        let (k, nis) = match self.gated_gain(r, &pht, h * pht + noise) {
            Ok(g) => g,
            Err(refused) => return refused,
        };
        let dx: ErrorVector = k * r;
        let l = ErrorMatrix::identity() - k * h;
        st.covariance = l * p * l.transpose() + k * noise * k.transpose();
        Self::inject(st, &dx);
        Correction::Accepted { nis, dim: M }
    }

    /// The Kalman update of a linearised fix `r = H dx + n`, `n ~ N(0, diag(noise_var))`, whose
    /// `H` selects the error states `h` (row `m` of `H` is `e_h[m]^T`; every fix but the
    /// magnetometer's):
    /// `S = H P H^T + R`, `K = P H^T S^-1`, `dx = K r`, Joseph form
    /// `P = (I - K H) P (I - K H)^T + K R K^T` ([`crate::covariance::joseph_update`]), then the
    /// error is injected into the nominal state and reset ([`Ekf::inject`], which symmetrises).
    fn update<const M: usize>(
        &self,
        st: &mut EkfState,
        r: &SVector<f64, M>,
        h: &[usize; M],
        noise_var: &SVector<f64, M>,
    ) -> Correction {
        if r.iter().any(|x| !x.is_finite()) {
            return Correction::Unusable { dim: M };
        }
        let p = &st.covariance;
        let pht = select_columns(p, h);
        let s =
            SMatrix::<f64, M, M>::from_fn(|i, j| pht[(h[i], j)] + if i == j { noise_var[i] } else { 0.0 });
        let (k, nis) = match self.gated_gain(r, &pht, s) {
            Ok(g) => g,
            Err(refused) => return refused,
        };
        let dx: ErrorVector = k * r;
        st.covariance = joseph_update(p, &pht, &k, h, noise_var);
        Self::inject(st, &dx);
        Correction::Accepted { nis, dim: M }
    }

    /// The gain `K = P H^T S^-1` of a fix with innovation covariance `s` and its normalised
    /// innovation squared, or the refusal: `Unusable` when `s` is not positive definite or the NIS
    /// not finite, `Rejected` beyond the gate.
    fn gated_gain<const M: usize>(
        &self,
        r: &SVector<f64, M>,
        pht: &SMatrix<f64, ERROR_DIM, M>,
        s: SMatrix<f64, M, M>,
    ) -> Result<(SMatrix<f64, ERROR_DIM, M>, f64), Correction> {
        let chol = s.cholesky().ok_or(Correction::Unusable { dim: M })?;
        let nis = mahalanobis_squared(r, chol.l_dirty());
        if !nis.is_finite() {
            return Err(Correction::Unusable { dim: M });
        }
        let threshold = self.gate_threshold(M);
        if nis > threshold {
            return Err(Correction::Rejected { nis, dim: M, threshold });
        }
        Ok((gain(pht, chol.l_dirty()), nis))
    }

    /// The gate's timeout: the filter no longer believes what it believed about the states this
    /// sensor corrects (motion capture: all 15; GNSS: position, velocity, accelerometer bias;
    /// barometer: their z; magnetometer: attitude and gyro bias). Their rows and columns of the
    /// covariance are reset to the initial sigmas with no correlation, so the next fix pulls them
    /// to itself and the correlations are learnt again (a bias step, say, that the filter's
    /// random walk could not follow).
    fn reopen(&self, st: &mut EkfState, sensor: usize) {
        let all: Vec<usize> = (0..ERROR_DIM).collect();
        let xyz = |b: usize| [b, b + 1, b + 2];
        let states: Vec<usize> = match sensor {
            0 => all,
            1 => [xyz(err::POS), xyz(err::VEL), xyz(err::BA)].concat(),
            2 => vec![err::POS + 2, err::VEL + 2, err::BA + 2],
            _ => [xyz(err::ATT), xyz(err::BG)].concat(),
        };
        let init = self.initial_covariance();
        for &i in &states {
            for j in 0..ERROR_DIM {
                st.covariance[(i, j)] = 0.0;
                st.covariance[(j, i)] = 0.0;
            }
            st.covariance[(i, i)] = init[(i, i)];
        }
        st.reopened += 1;
    }

    /// Injects the estimated error into the nominal state, `x = x (+) dx` (attitude
    /// `q Exp(dtheta)`), and resets the error to zero with the reset Jacobian
    /// `G = blockdiag(I, I, I - [dtheta / 2]x, I, I)`: `P = G P G^T`.
    fn inject(st: &mut EkfState, dx: &ErrorVector) {
        let mut nominal = st.nominal.boxplus(dx);
        nominal.attitude.renormalize_fast();
        st.nominal = nominal;
        let g = Matrix3::identity() - skew(&(dx.fixed_rows::<3>(err::ATT) * 0.5));
        let p = &mut st.covariance;
        let rows = g * p.fixed_rows::<3>(err::ATT);
        p.fixed_rows_mut::<3>(err::ATT).copy_from(&rows);
        let cols = p.fixed_columns::<3>(err::ATT) * g.transpose();
        p.fixed_columns_mut::<3>(err::ATT).copy_from(&cols);
        symmetrise(p);
    }
}

impl Estimator for Ekf {
    type State = EkfState;

    /// The belief with the diagonal covariance of the config's initial sigmas.
    fn init(&self, belief: &InitialBelief) -> EkfState {
        self.init_with_covariance(belief, self.initial_covariance())
    }

    /// Propagates from the state's time to `imu.t`. A sample with the IMU's delta angle and delta
    /// velocity (`imu.delta`, what the simulated IMU gives from its second sample on) is integrated
    /// with them ([`crate::nominal::mechanise_delta`]: exact for a constant body rate and specific
    /// force, and its attitude and velocity steps exact for any motion). A sample without one
    /// holds the **previous** sample over the interval (zero-order hold, causal: the interval
    /// `[t, imu.t)` is integrated with the sample taken at `t`, first order in `dt`). Either way
    /// `imu` is then held (its rate is the estimate's body rate). The first call (no held sample)
    /// only sets the time to `imu.t` and holds `imu`; so does a call with `imu.t <= t` (a repeated
    /// or older sample replaces the held one without propagating).
    ///
    /// Covariance: `P = F P F^T + Q` with `F` from [`crate::nominal::StepJacobian`] and `Q` from
    /// [`Ekf::process_noise`], symmetrised (computed on their blocks,
    /// [`crate::covariance::propagate`]).
    fn predict(&self, st: &mut EkfState, imu: &ImuSample) {
        let Some(held) = st.held else {
            st.t = imu.t;
            st.held = Some(*imu);
            return;
        };
        let dt = imu.t - st.t;
        if dt > 0.0 {
            let g = self.config.gravity_m_s2;
            // The deltas cover their own interval: used when it is the filter's step (to
            // rounding); a sample whose deltas cover another interval (a skipped sample, a filter
            // started elsewhere) is held as a sample without deltas is.
            let (next, f) = match &imu.delta {
                Some(d) if (d.dt - dt).abs() <= 1e-9 * dt.max(1.0) => {
                    mechanise_delta_linearised(&st.nominal, &ImuDelta { dt, ..*d }, g)
                }
                _ => {
                    let u = ImuInput { specific_force: held.specific_force, angular_rate: held.angular_rate };
                    mechanise_linearised(&st.nominal, &u, dt, g)
                }
            };
            let q = self.process_noise_blocks(&f.jr, dt);
            st.covariance = propagate(&st.covariance, &f, &q);
            st.nominal = next;
            st.t = imu.t;
            st.last_dt = dt;
        }
        st.held = Some(*imu);
    }

    /// Applies a fix at the state's current time (the caller predicts to the fix's time first;
    /// the fix's own `t` is not used). Motion capture: residual `(p_meas - p, Log(q^-1 q_meas))`,
    /// `H = [I 0 0 0 0; 0 0 I 0 0]`. GNSS: `(p_meas - p, v_meas - v)`, `H = [I 0 0 0 0; 0 I 0 0 0]`.
    /// Barometer: `z_meas - p_z`, `H = e_z^T` on the position.
    /// Applies the fix (see the `correct_*` methods), behind the innovation gate. With a gate
    /// timeout, a fix refused when every fix of its sensor has been refused for longer than the
    /// timeout re-opens the filter (docs/estimator.md, "Gate timeout") and is fused.
    fn correct(&self, st: &mut EkfState, m: &Measurement) -> Correction {
        let sensor = match m {
            Measurement::Pose(_) => 0,
            Measurement::Gnss(_) => 1,
            Measurement::Baro(_) => 2,
            Measurement::Mag(_) => 3,
        };
        let once = |st: &mut EkfState| match m {
            Measurement::Pose(f) => self.correct_pose(st, f),
            Measurement::Gnss(f) => self.correct_gnss(st, f),
            Measurement::Baro(f) => self.correct_baro(st, f),
            Measurement::Mag(f) => self.correct_mag(st, f),
        };
        let c = once(st);
        match (c, self.config.gate_timeout_s) {
            (Correction::Rejected { .. }, Some(timeout)) => {
                let since = *st.refused_since[sensor].get_or_insert(m.t());
                if m.t() - since <= timeout {
                    return c;
                }
                self.reopen(st, sensor);
                st.refused_since[sensor] = None;
                once(st)
            }
            (Correction::Accepted { .. }, _) => {
                st.refused_since[sensor] = None;
                c
            }
            _ => c,
        }
    }

    fn estimate(&self, st: &EkfState) -> Estimate {
        let n = &st.nominal;
        let omega = st.omega();
        let p = &st.covariance;
        let mut c = SMatrix::<f64, 12, 12>::zeros();
        // Blocks (p, v, theta) as they are; omega = w - b_g, so d omega = -d b_g + n_g.
        c.fixed_view_mut::<9, 9>(0, 0).copy_from(&p.fixed_view::<9, 9>(0, 0));
        let cross = -p.fixed_view::<9, 3>(0, err::BG);
        c.fixed_view_mut::<9, 3>(0, 9).copy_from(&cross);
        c.fixed_view_mut::<3, 9>(9, 0).copy_from(&cross.transpose());
        let mut ww = p.fixed_view::<3, 3>(err::BG, err::BG).into_owned();
        if st.last_dt > 0.0 {
            ww += Matrix3::identity() * (self.gyro_psd / st.last_dt);
        }
        c.fixed_view_mut::<3, 3>(9, 9).copy_from(&ww);
        Estimate {
            t: st.t,
            position: n.position,
            velocity: n.velocity,
            attitude: n.attitude,
            euler: Estimate::euler_of(&n.attitude),
            omega,
            accel_bias: n.accel_bias,
            gyro_bias: n.gyro_bias,
            covariance: c,
        }
    }
}

/// The attitude error `Log(q_est^-1 q_true)` as a body-frame rotation vector, rad (the filter's
/// attitude error convention).
pub fn attitude_error(estimate: &UnitQuaternion<f64>, truth: &UnitQuaternion<f64>) -> Vector3<f64> {
    log_so3(&(estimate.inverse() * truth))
}
