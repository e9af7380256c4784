//! The validated sensor set ([`Sensors`]), its per-flight state ([`SensorState`]) and sampling.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::config::{BaroConfig, GnssConfig, MagConfig, MocapConfig, SensorsConfig};
use super::{
    BaroFix, FaultCounts, GnssFix, ImuDelta, ImuSample, MagFix, Measurement, PoseFix, SensorFaults, rng,
    streams,
};
use crate::error::{DynamicsError, Validator};
use crate::rotation::rotation_matrix;
use crate::state::{StateVector, block, idx};

/// Highest rate accepted for any sensor (and for the IMU), Hz.
pub const MAX_RATE_HZ: f64 = 10_000.0;

/// Tolerance of the due-time test of a fix, s: a fix is due when `t >= next - DUE_EPS_S`.
pub const DUE_EPS_S: f64 = 1e-9;

/// The discrete, per-sample IMU noise figures that follow from the densities and the IMU period
/// `dt = 1 / imu_rate_hz`, for matching an estimator to the sensors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSigmas {
    /// IMU sample interval, s.
    pub dt_s: f64,
    /// White noise of one accelerometer sample per axis, `density / sqrt(dt)`, m/s^2.
    pub accel_white_m_s2: f64,
    /// White noise of one gyro sample per axis, `density / sqrt(dt)`, rad/s.
    pub gyro_white_rad_s: f64,
    /// Standard deviation of the accelerometer turn-on bias per axis, m/s^2.
    pub accel_turn_on_bias_m_s2: f64,
    /// Standard deviation of the gyro turn-on bias per axis, rad/s.
    pub gyro_turn_on_bias_rad_s: f64,
    /// Standard deviation of one accelerometer bias step over `dt`, `walk * sqrt(dt)`, m/s^2.
    pub accel_bias_step_m_s2: f64,
    /// Standard deviation of one gyro bias step over `dt`, `walk * sqrt(dt)`, rad/s.
    pub gyro_bias_step_rad_s: f64,
}

/// A validated sensor set (immutable); the per-flight state is a [`SensorState`].
#[derive(Debug, Clone, PartialEq)]
pub struct Sensors {
    config: SensorsConfig,
    imu_rate_hz: f64,
    imu: ImuSigmas,
    lever_arm: Vector3<f64>,
    faults: SensorFaults,
}

impl Sensors {
    /// Validates `config` for an IMU sampled at `imu_rate_hz` (the controller rate), reporting
    /// every invalid field by its dotted name (`sensors.imu.*`, `sensors.mocap.rate_hz`, ...):
    /// noise figures finite and `>= 0`, the lever arm finite, rates finite in `(0, 10000]` Hz and
    /// the fix rates not above the IMU rate.
    pub fn new(config: &SensorsConfig, imu_rate_hz: f64) -> Result<Self, DynamicsError> {
        let mut v = Validator::new();
        let rate_ok = |r: f64| r.is_finite() && r > 0.0 && r <= MAX_RATE_HZ;
        v.check(
            rate_ok(imu_rate_hz),
            "sensors.imu_rate_hz",
            imu_rate_hz,
            format!("a finite number in (0, {MAX_RATE_HZ}]"),
        );
        let imu = &config.imu;
        v.non_negative(
            "sensors.imu.accel_noise_density_m_s2_per_sqrt_hz",
            imu.accel_noise_density_m_s2_per_sqrt_hz,
        );
        v.non_negative(
            "sensors.imu.gyro_noise_density_rad_s_per_sqrt_hz",
            imu.gyro_noise_density_rad_s_per_sqrt_hz,
        );
        v.non_negative("sensors.imu.accel_bias_sigma_m_s2", imu.accel_bias_sigma_m_s2);
        v.non_negative("sensors.imu.gyro_bias_sigma_rad_s", imu.gyro_bias_sigma_rad_s);
        v.non_negative(
            "sensors.imu.accel_bias_random_walk_m_s3_per_sqrt_hz",
            imu.accel_bias_random_walk_m_s3_per_sqrt_hz,
        );
        v.non_negative(
            "sensors.imu.gyro_bias_random_walk_rad_s2_per_sqrt_hz",
            imu.gyro_bias_random_walk_rad_s2_per_sqrt_hz,
        );
        for (i, r) in imu.lever_arm_m.iter().enumerate() {
            v.finite(&format!("sensors.imu.lever_arm_m[{i}]"), *r);
        }
        let fix_rate = |v: &mut Validator, name: &str, r: f64| {
            let below_imu = !rate_ok(imu_rate_hz) || r <= imu_rate_hz;
            v.check(
                rate_ok(r) && below_imu,
                name,
                r,
                format!("a finite number in (0, {MAX_RATE_HZ}] and <= sensors.imu_rate_hz ({imu_rate_hz}; the IMU samples at the controller's tick_hz)"),
            );
        };
        if let Some(m) = &config.mocap {
            fix_rate(&mut v, "sensors.mocap.rate_hz", m.rate_hz);
            v.non_negative("sensors.mocap.position_sigma_m", m.position_sigma_m);
            v.non_negative("sensors.mocap.attitude_sigma_rad", m.attitude_sigma_rad);
        }
        if let Some(g) = &config.gnss {
            fix_rate(&mut v, "sensors.gnss.rate_hz", g.rate_hz);
            v.non_negative("sensors.gnss.position_sigma_m", g.position_sigma_m);
            v.non_negative("sensors.gnss.velocity_sigma_m_s", g.velocity_sigma_m_s);
        }
        if let Some(b) = &config.baro {
            fix_rate(&mut v, "sensors.baro.rate_hz", b.rate_hz);
            v.non_negative("sensors.baro.sigma_m", b.sigma_m);
            v.non_negative("sensors.baro.bias_random_walk_m_per_sqrt_s", b.bias_random_walk_m_per_sqrt_s);
        }
        if let Some(m) = &config.mag {
            fix_rate(&mut v, "sensors.mag.rate_hz", m.rate_hz);
            let norm = Vector3::from(m.field_world).norm();
            v.check(
                norm.is_finite() && norm > 0.1,
                "sensors.mag.field_world",
                format!("{:?}", m.field_world),
                "a finite field of norm > 0.1 (in units of its strength: about 1)",
            );
            v.non_negative("sensors.mag.sigma", m.sigma);
        }
        v.finish()?;

        let dt = 1.0 / imu_rate_hz;
        let per_sample = (1.0 / dt).sqrt();
        let sigmas = ImuSigmas {
            dt_s: dt,
            accel_white_m_s2: imu.accel_noise_density_m_s2_per_sqrt_hz * per_sample,
            gyro_white_rad_s: imu.gyro_noise_density_rad_s_per_sqrt_hz * per_sample,
            accel_turn_on_bias_m_s2: imu.accel_bias_sigma_m_s2,
            gyro_turn_on_bias_rad_s: imu.gyro_bias_sigma_rad_s,
            accel_bias_step_m_s2: imu.accel_bias_random_walk_m_s3_per_sqrt_hz * dt.sqrt(),
            gyro_bias_step_rad_s: imu.gyro_bias_random_walk_rad_s2_per_sqrt_hz * dt.sqrt(),
        };
        Ok(Self {
            config: config.clone(),
            imu_rate_hz,
            imu: sigmas,
            lever_arm: imu.lever_arm_m.into(),
            faults: SensorFaults::default(),
        })
    }

    /// These sensors with `faults` acting on their fixes ([`SensorFaults`], validated: every bad
    /// field named with its range).
    pub fn with_faults(mut self, faults: &SensorFaults) -> Result<Self, DynamicsError> {
        faults.validate()?;
        self.faults = faults.clone();
        Ok(self)
    }

    /// The faults acting on the fixes.
    pub fn faults(&self) -> &SensorFaults {
        &self.faults
    }

    /// The validated config.
    pub fn config(&self) -> &SensorsConfig {
        &self.config
    }

    /// The IMU rate, Hz.
    pub fn imu_rate_hz(&self) -> f64 {
        self.imu_rate_hz
    }

    /// The per-sample IMU noise figures.
    pub fn imu_sigmas(&self) -> &ImuSigmas {
        &self.imu
    }

    /// The IMU lever arm, body FLU, m.
    pub fn lever_arm(&self) -> Vector3<f64> {
        self.lever_arm
    }

    /// The motion-capture config, if fitted.
    pub fn mocap(&self) -> Option<&MocapConfig> {
        self.config.mocap.as_ref()
    }

    /// The GNSS config, if fitted.
    pub fn gnss(&self) -> Option<&GnssConfig> {
        self.config.gnss.as_ref()
    }

    /// The barometer config, if fitted.
    pub fn baro(&self) -> Option<&BaroConfig> {
        self.config.baro.as_ref()
    }

    /// The most fixes one [`Sensors::measure`] call can push (one per fitted aiding sensor): a
    /// buffer of this capacity never reallocates.
    pub fn max_fixes_per_call(&self) -> usize {
        usize::from(self.config.mocap.is_some())
            + usize::from(self.config.gnss.is_some())
            + usize::from(self.config.baro.is_some())
            + usize::from(self.config.mag.is_some())
    }

    /// The magnetometer, if fitted.
    pub fn mag(&self) -> Option<&MagConfig> {
        self.config.mag.as_ref()
    }

    /// The state of a new flight with `seed`: one ChaCha8 stream per sensor ([`streams`]), the
    /// IMU turn-on biases drawn from the IMU stream (accelerometer x, y, z, then gyro x, y, z).
    pub fn start(&self, seed: u64) -> SensorState {
        let mut imu_rng = rng(seed, streams::IMU);
        let accel_bias = normal3(&mut imu_rng) * self.imu.accel_turn_on_bias_m_s2;
        let gyro_bias = normal3(&mut imu_rng) * self.imu.gyro_turn_on_bias_rad_s;
        SensorState {
            imu_rng,
            mocap_rng: rng(seed, streams::MOCAP),
            gnss_rng: rng(seed, streams::GNSS),
            baro_rng: rng(seed, streams::BARO),
            mag_rng: rng(seed, streams::MAG),
            fault_rng: rng(seed, streams::FAULTS),
            fault_counts: FaultCounts::default(),
            accel_bias,
            gyro_bias,
            baro_bias: 0.0,
            last_imu_t: None,
            imu_prev: None,
            last_baro_t: None,
            mocap_due: DueClock::default(),
            gnss_due: DueClock::default(),
            baro_due: DueClock::default(),
            mag_due: DueClock::default(),
        }
    }

    /// One IMU sample at time `t` of the true state `x` with true derivative `x_dot` (from
    /// [`crate::sim::Tick::derivative`]), gravity `gravity_m_s2` along world -z.
    ///
    /// Specific force, body FLU: `f = R^T (a + g e_z) + omega_dot x r + omega x (omega x r) + b_a + n_a`
    /// with `a = x_dot[3..6]`, `omega = x[9..12]`, `omega_dot = x_dot[9..12]`, `r` the lever arm.
    /// Angular rate: `omega + b_g + n_g`. Before the sample, each bias takes a random-walk step
    /// `walk sqrt(t - t_prev) n` over the time since the previous call (none at the first call).
    /// From the second call on, the sample carries the delta angle and delta velocity since the
    /// previous call ([`super::ImuDelta`]: the true motion's integrals between the two states, with
    /// the new biases over the interval and noise of variance `N^2 dt`). Every call draws eighteen
    /// normals from the IMU stream in a fixed order (accelerometer walk, gyro walk, accelerometer
    /// noise, gyro noise, delta-velocity noise, delta-angle noise; x, y, z each), the delta's also
    /// at the first call (unused), so that the stream does not depend on which call is first.
    pub fn imu(
        &self,
        st: &mut SensorState,
        t: f64,
        x: &StateVector,
        x_dot: &StateVector,
        gravity_m_s2: f64,
    ) -> ImuSample {
        let elapsed = st.last_imu_t.map_or(0.0, |t0| (t - t0).max(0.0));
        st.last_imu_t = Some(t);
        let imu = &self.config.imu;
        let walk = elapsed.sqrt();
        st.accel_bias += normal3(&mut st.imu_rng) * (imu.accel_bias_random_walk_m_s3_per_sqrt_hz * walk);
        st.gyro_bias += normal3(&mut st.imu_rng) * (imu.gyro_bias_random_walk_rad_s2_per_sqrt_hz * walk);
        let accel_noise = normal3(&mut st.imu_rng) * self.imu.accel_white_m_s2;
        let gyro_noise = normal3(&mut st.imu_rng) * self.imu.gyro_white_rad_s;
        let dv_noise = normal3(&mut st.imu_rng) * (imu.accel_noise_density_m_s2_per_sqrt_hz * walk);
        let dtheta_noise = normal3(&mut st.imu_rng) * (imu.gyro_noise_density_rad_s_per_sqrt_hz * walk);

        let r_bw = rotation_matrix(&block(x, idx::EULER));
        let omega = block(x, idx::OMEGA);
        let omega_dot = block(x_dot, idx::OMEGA);
        let a_world = block(x_dot, idx::VEL) + Vector3::new(0.0, 0.0, gravity_m_s2);
        let r = &self.lever_arm;
        let specific_force =
            r_bw.transpose() * a_world + omega_dot.cross(r) + omega.cross(&omega.cross(r)) + st.accel_bias;
        // The IMU's own velocity (at the lever arm), world.
        let v_imu = block(x, idx::VEL) + r_bw * omega.cross(r);
        let delta = st.imu_prev.filter(|_| elapsed > 0.0).map(|(r0, v0)| ImuDelta {
            dt: elapsed,
            angle: (Rotation3::from_matrix_unchecked(r0.transpose() * r_bw)).scaled_axis()
                + st.gyro_bias * elapsed
                + dtheta_noise,
            velocity: r0.transpose() * (v_imu - v0 + Vector3::new(0.0, 0.0, gravity_m_s2 * elapsed))
                + st.accel_bias * elapsed
                + dv_noise,
        });
        st.imu_prev = Some((r_bw, v_imu));
        let sample = ImuSample {
            t,
            specific_force: specific_force + accel_noise,
            angular_rate: omega + st.gyro_bias + gyro_noise,
            delta,
        };
        if self.faults.has_imu() { self.faults.imu(&mut st.fault_counts, sample) } else { sample }
    }

    /// Appends to `out` every aiding fix due at `t`, in the order motion capture, GNSS, barometer,
    /// magnetometer.
    ///
    /// A sensor's first fix is at the first call's time `t0`; the `k`-th is due at
    /// `t0 + k / rate_hz` (due when `t >= next - 1e-9`). At most one fix per sensor per call: a
    /// caller slower than a sensor skips the fixes it missed. Does not allocate when `out` has room
    /// for [`Sensors::max_fixes_per_call`] more; `out` is not cleared.
    pub fn measure(&self, st: &mut SensorState, t: f64, x: &StateVector, out: &mut Vec<Measurement>) {
        let position = block(x, idx::POS);
        if let Some(m) = &self.config.mocap
            && st.mocap_due.take(t, m.rate_hz)
        {
            let p = position + normal3(&mut st.mocap_rng) * m.position_sigma_m;
            let delta = normal3(&mut st.mocap_rng) * m.attitude_sigma_rad;
            let e = block(x, idx::EULER);
            let q_true = UnitQuaternion::from_euler_angles(e.x, e.y, e.z);
            let attitude = q_true * UnitQuaternion::from_scaled_axis(delta);
            let fix = PoseFix { t, position: p, attitude };
            if let Some(fix) = self.faults.mocap(&mut st.fault_rng, &mut st.fault_counts, fix) {
                out.push(Measurement::Pose(fix));
            }
        }
        if let Some(g) = &self.config.gnss
            && st.gnss_due.take(t, g.rate_hz)
        {
            let p = position + normal3(&mut st.gnss_rng) * g.position_sigma_m;
            let vel = block(x, idx::VEL) + normal3(&mut st.gnss_rng) * g.velocity_sigma_m_s;
            if let Some(fix) =
                self.faults.gnss(&mut st.fault_counts, GnssFix { t, position: p, velocity: vel })
            {
                out.push(Measurement::Gnss(fix));
            }
        }
        if let Some(b) = &self.config.baro
            && st.baro_due.take(t, b.rate_hz)
        {
            let elapsed = st.last_baro_t.map_or(0.0, |t0| (t - t0).max(0.0));
            st.last_baro_t = Some(t);
            let step: f64 = st.baro_rng.sample(StandardNormal);
            st.baro_bias += b.bias_random_walk_m_per_sqrt_s * elapsed.sqrt() * step;
            let noise: f64 = st.baro_rng.sample(StandardNormal);
            out.push(Measurement::Baro(BaroFix {
                t,
                altitude: x[idx::POS + 2] + st.baro_bias + noise * b.sigma_m,
            }));
        }
        if let Some(m) = &self.config.mag
            && st.mag_due.take(t, m.rate_hz)
        {
            let r_bw = rotation_matrix(&block(x, idx::EULER));
            let field_body =
                r_bw.transpose() * Vector3::from(m.field_world) + normal3(&mut st.mag_rng) * m.sigma;
            out.push(Measurement::Mag(MagFix { t, field_body }));
        }
    }
}

impl SensorState {
    /// What the faults have done so far in this flight.
    pub fn fault_counts(&self) -> FaultCounts {
        self.fault_counts
    }
}

/// What changes during a flight: the generators, the current biases and the next fix times.
#[derive(Debug, Clone)]
pub struct SensorState {
    imu_rng: ChaCha8Rng,
    mocap_rng: ChaCha8Rng,
    gnss_rng: ChaCha8Rng,
    baro_rng: ChaCha8Rng,
    mag_rng: ChaCha8Rng,
    fault_rng: ChaCha8Rng,
    fault_counts: FaultCounts,
    accel_bias: Vector3<f64>,
    gyro_bias: Vector3<f64>,
    baro_bias: f64,
    last_imu_t: Option<f64>,
    /// The attitude (body to world) and the IMU's velocity (world) at the previous IMU call.
    imu_prev: Option<(Matrix3<f64>, Vector3<f64>)>,
    last_baro_t: Option<f64>,
    mocap_due: DueClock,
    gnss_due: DueClock,
    baro_due: DueClock,
    mag_due: DueClock,
}

impl SensorState {
    /// The true accelerometer bias now, body FLU, m/s^2.
    pub fn accel_bias(&self) -> Vector3<f64> {
        self.accel_bias
    }

    /// The true gyro bias now, body FLU, rad/s.
    pub fn gyro_bias(&self) -> Vector3<f64> {
        self.gyro_bias
    }

    /// The true barometer bias now, m.
    pub fn baro_bias(&self) -> f64 {
        self.baro_bias
    }
}

/// Fix times `t0 + k / rate` counted from the first call (no accumulated rounding).
#[derive(Debug, Clone, Copy, Default)]
struct DueClock {
    t0: Option<f64>,
    k: u64,
}

impl DueClock {
    /// Whether a fix is due at `t`; if so, moves to the next fix time after `t`.
    fn take(&mut self, t: f64, rate_hz: f64) -> bool {
        let t0 = *self.t0.get_or_insert(t);
        let next = |k: u64| t0 + k as f64 / rate_hz;
        if t < next(self.k) - DUE_EPS_S {
            return false;
        }
        self.k += 1;
        while t >= next(self.k) - DUE_EPS_S {
            self.k += 1;
        }
        true
    }
}

/// Three independent standard normals (x, y, z in that order).
fn normal3(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    let x: f64 = rng.sample(StandardNormal);
    let y: f64 = rng.sample(StandardNormal);
    let z: f64 = rng.sample(StandardNormal);
    Vector3::new(x, y, z)
}
