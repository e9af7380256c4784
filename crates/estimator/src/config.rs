//! The raw EKF configuration (TOML/JSON via serde; units in the names; every field optional with
//! a documented default) and its validation.
//!
//! ```toml
//! [estimator]                       # every field has a default (see `EkfConfig::default`)
//! accel_noise_density_m_s2_per_sqrt_hz = 4e-3
//! mocap_position_sigma_m = 3.5e-3
//! innovation_gate_probability = 0.9999   # absent = no gate
//! gate_timeout_s = 0.5                    # absent = refused however long
//! ```

use quad_dynamics::sensors::SensorsConfig;
use serde::{Deserialize, Serialize};

use crate::error::{Checks, EstimatorError};

/// The assumed sensor noises and the initial uncertainty of an [`crate::Ekf`].
///
/// Defaults: the IMU figures are the sensor models' defaults (ADIS16448 as in RotorS, see
/// `quad_dynamics::sensors::ImuConfig`), the fix sigmas the defaults of their motion capture, GNSS
/// and barometer, so that `EkfConfig::default()` equals
/// `EkfConfig::matched(&SensorsConfig::indoor(), 9.81)` in every measurement and IMU field.
/// White-noise densities `N` are continuous: over an IMU interval `dt` one sample has the variance
/// `N^2 / dt`; a bias random walk `W` adds `W^2 dt` to its bias' variance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EkfConfig {
    /// Accelerometer white-noise density, m/s^2/sqrt(Hz) (default 4e-3).
    pub accel_noise_density_m_s2_per_sqrt_hz: f64,
    /// Gyro white-noise density, rad/s/sqrt(Hz) (default 3.394e-4).
    pub gyro_noise_density_rad_s_per_sqrt_hz: f64,
    /// Accelerometer bias random walk, m/s^3/sqrt(Hz) (default 6e-3).
    pub accel_bias_random_walk_m_s3_per_sqrt_hz: f64,
    /// Gyro bias random walk, rad/s^2/sqrt(Hz) (default 3.8785e-5).
    pub gyro_bias_random_walk_rad_s2_per_sqrt_hz: f64,
    /// Initial position standard deviation per axis, m (default 1).
    pub init_position_sigma_m: f64,
    /// Initial velocity standard deviation per axis, m/s (default 0.5).
    pub init_velocity_sigma_m_s: f64,
    /// Initial attitude standard deviation per body axis (rotation vector), rad (default 0.1).
    pub init_attitude_sigma_rad: f64,
    /// Initial accelerometer bias standard deviation per axis, m/s^2 (default 0.196, the sensor's
    /// turn-on bias).
    pub init_accel_bias_sigma_m_s2: f64,
    /// Initial gyro bias standard deviation per axis, rad/s (default 8.7e-3, the sensor's turn-on
    /// bias).
    pub init_gyro_bias_sigma_rad_s: f64,
    /// Motion-capture position noise per world axis, m (default 3.5e-3).
    pub mocap_position_sigma_m: f64,
    /// Motion-capture attitude noise per body axis (rotation vector), rad (default 3.5e-3).
    pub mocap_attitude_sigma_rad: f64,
    /// GNSS position noise per world axis, m (default 0.5).
    pub gnss_position_sigma_m: f64,
    /// GNSS velocity noise per world axis, m/s (default 0.1).
    pub gnss_velocity_sigma_m_s: f64,
    /// Barometer altitude noise, m (default 0.1).
    pub baro_sigma_m: f64,
    /// Magnetometer noise per body axis, in units of the field (default 0.01).
    pub mag_sigma: f64,
    /// The Earth's field the magnetometer sees, world ENU, in units of its strength (default
    /// `[0, 0.5, -0.866]`: 60 degrees of inclination, pointing north and down).
    pub mag_field_world: [f64; 3],
    /// Gravity along world -z, m/s^2 (default 9.81).
    pub gravity_m_s2: f64,
    /// Innovation gate: reject a fix whose normalised innovation squared exceeds the chi-square
    /// quantile of this probability for the fix's dimension (Wilson–Hilferty). Absent (the
    /// default): no gate, every usable fix is applied.
    pub innovation_gate_probability: Option<f64>,
    /// Gate timeout, s: once every fix of one sensor has been refused for longer than this, the
    /// filter re-opens its belief in what that sensor corrects (those states' covariance back to
    /// the initial sigmas, their cross-covariances zeroed: see docs/estimator.md, "Gate
    /// timeout") and fuses the fix. PX4's EKF2 resets its states to a measurement refused for
    /// longer than its timeouts likewise. Absent (the default): refused however long.
    pub gate_timeout_s: Option<f64>,
    /// Health bound: the estimate is unhealthy while its position uncertainty
    /// `sqrt(trace P_pp)` (m, the 1-sigma radius) is above this (`EkfState::is_healthy`; what a
    /// failsafe watches when fixes stop). Absent (the default): always healthy.
    pub max_position_sigma_m: Option<f64>,
}

impl Default for EkfConfig {
    fn default() -> Self {
        Self {
            accel_noise_density_m_s2_per_sqrt_hz: 4.0e-3,
            gyro_noise_density_rad_s_per_sqrt_hz: 3.394e-4,
            accel_bias_random_walk_m_s3_per_sqrt_hz: 6.0e-3,
            gyro_bias_random_walk_rad_s2_per_sqrt_hz: 3.8785e-5,
            init_position_sigma_m: 1.0,
            init_velocity_sigma_m_s: 0.5,
            init_attitude_sigma_rad: 0.1,
            init_accel_bias_sigma_m_s2: 0.196,
            init_gyro_bias_sigma_rad_s: 8.7e-3,
            mocap_position_sigma_m: 3.5e-3,
            mocap_attitude_sigma_rad: 3.5e-3,
            gnss_position_sigma_m: 0.5,
            gnss_velocity_sigma_m_s: 0.1,
            baro_sigma_m: 0.1,
            mag_sigma: 0.01,
            mag_field_world: quad_dynamics::sensors::MagConfig::default().field_world,
            gravity_m_s2: 9.81,
            innovation_gate_probability: None,
            gate_timeout_s: None,
            max_position_sigma_m: None,
        }
    }
}

impl EkfConfig {
    /// The filter matched to a sensor set: the IMU densities and random walks, the turn-on bias
    /// sigmas as the initial bias sigmas, and the sigmas of every fitted fix sensor (the defaults
    /// for those not fitted). The initial position, velocity and attitude sigmas and the gate are
    /// the defaults; set them for the flight's initial belief. The barometer's bias random walk is
    /// not modelled by the filter (it has no baro-bias state): with a walking baro bias, raise
    /// `baro_sigma_m` by hand.
    pub fn matched(sensors: &SensorsConfig, gravity_m_s2: f64) -> Self {
        let imu = &sensors.imu;
        let mut c = Self {
            accel_noise_density_m_s2_per_sqrt_hz: imu.accel_noise_density_m_s2_per_sqrt_hz,
            gyro_noise_density_rad_s_per_sqrt_hz: imu.gyro_noise_density_rad_s_per_sqrt_hz,
            accel_bias_random_walk_m_s3_per_sqrt_hz: imu.accel_bias_random_walk_m_s3_per_sqrt_hz,
            gyro_bias_random_walk_rad_s2_per_sqrt_hz: imu.gyro_bias_random_walk_rad_s2_per_sqrt_hz,
            init_accel_bias_sigma_m_s2: imu.accel_bias_sigma_m_s2,
            init_gyro_bias_sigma_rad_s: imu.gyro_bias_sigma_rad_s,
            gravity_m_s2,
            ..Self::default()
        };
        if let Some(m) = &sensors.mocap {
            c.mocap_position_sigma_m = m.position_sigma_m;
            c.mocap_attitude_sigma_rad = m.attitude_sigma_rad;
        }
        if let Some(g) = &sensors.gnss {
            c.gnss_position_sigma_m = g.position_sigma_m;
            c.gnss_velocity_sigma_m_s = g.velocity_sigma_m_s;
        }
        if let Some(b) = &sensors.baro {
            c.baro_sigma_m = b.sigma_m;
        }
        if let Some(m) = &sensors.mag {
            c.mag_sigma = m.sigma;
            c.mag_field_world = m.field_world;
        }
        c
    }

    /// Checks every field, reporting every invalid one by name, value and allowed range: the
    /// noise densities, random walks and initial bias sigmas finite and `>= 0` (zero: a perfect
    /// IMU), the other initial sigmas, the measurement sigmas and gravity finite and `> 0` (a zero
    /// measurement sigma would make the innovation covariance singular once the prior is certain),
    /// the gate probability in `(0, 1)`.
    pub fn validate(&self) -> Result<(), EstimatorError> {
        let mut c = Checks::default();
        c.non_negative("accel_noise_density_m_s2_per_sqrt_hz", self.accel_noise_density_m_s2_per_sqrt_hz);
        c.non_negative("gyro_noise_density_rad_s_per_sqrt_hz", self.gyro_noise_density_rad_s_per_sqrt_hz);
        c.non_negative(
            "accel_bias_random_walk_m_s3_per_sqrt_hz",
            self.accel_bias_random_walk_m_s3_per_sqrt_hz,
        );
        c.non_negative(
            "gyro_bias_random_walk_rad_s2_per_sqrt_hz",
            self.gyro_bias_random_walk_rad_s2_per_sqrt_hz,
        );
        c.positive("init_position_sigma_m", self.init_position_sigma_m);
        c.positive("init_velocity_sigma_m_s", self.init_velocity_sigma_m_s);
        c.positive("init_attitude_sigma_rad", self.init_attitude_sigma_rad);
        c.non_negative("init_accel_bias_sigma_m_s2", self.init_accel_bias_sigma_m_s2);
        c.non_negative("init_gyro_bias_sigma_rad_s", self.init_gyro_bias_sigma_rad_s);
        c.positive("mocap_position_sigma_m", self.mocap_position_sigma_m);
        c.positive("mocap_attitude_sigma_rad", self.mocap_attitude_sigma_rad);
        c.positive("gnss_position_sigma_m", self.gnss_position_sigma_m);
        c.positive("gnss_velocity_sigma_m_s", self.gnss_velocity_sigma_m_s);
        c.positive("baro_sigma_m", self.baro_sigma_m);
        c.positive("mag_sigma", self.mag_sigma);
        let norm = nalgebra::Vector3::from(self.mag_field_world).norm();
        c.check(
            norm.is_finite() && norm > 0.1,
            "mag_field_world",
            format!("{:?}", self.mag_field_world),
            "a finite field of norm > 0.1 (in units of its strength: about 1)",
        );
        c.positive("gravity_m_s2", self.gravity_m_s2);
        if let Some(p) = self.innovation_gate_probability {
            c.check(p > 0.0 && p < 1.0, "innovation_gate_probability", p, "a probability in (0, 1)");
        }
        if let Some(s) = self.max_position_sigma_m {
            c.positive("max_position_sigma_m", s);
        }
        if let Some(s) = self.gate_timeout_s {
            c.positive("gate_timeout_s", s);
            c.check(
                self.innovation_gate_probability.is_some(),
                "gate_timeout_s",
                s,
                "absent without innovation_gate_probability (nothing is refused without a gate)",
            );
        }
        c.finish()
    }
}
