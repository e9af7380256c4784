//! Raw sensor configs as written in TOML: units in the field names, every field optional with a
//! documented default, unknown keys refused.
//!
//! ```toml
//! [sensors.imu]                 # every field has a default (ADIS16448 as in RotorS)
//! accel_noise_density_m_s2_per_sqrt_hz = 4e-3
//! lever_arm_m = [0.02, 0.0, 0.01]
//!
//! [sensors.mocap]               # present = fitted; absent = no motion capture
//! rate_hz = 100.0
//!
//! [sensors.baro]
//! sigma_m = 0.2
//! ```

use serde::{Deserialize, Serialize};

/// IMU noise model: white noise, turn-on bias and bias random walk per axis, and the lever arm.
///
/// Defaults: the ADIS16448 values that the RotorS simulator uses as its IMU defaults
/// (ethz-asl/rotors_simulator, `rotors_gazebo_plugins/include/rotors_gazebo_plugins/gazebo_imu_plugin.h`,
/// `kDefaultAdis*`). At a 200 Hz IMU they give a per-sample white noise of
/// `4e-3 sqrt(200) = 0.057 m/s^2` and `3.394e-4 sqrt(200) = 4.8e-3 rad/s`, about five (accel) and
/// seven (gyro) times the "for scale" figures of a common research simulator
/// (0.01 m/s^2 and 7e-4 rad/s at 100 Hz, i.e. densities of 1e-3 and 7e-5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuConfig {
    /// Accelerometer white-noise density, m/s^2/sqrt(Hz) (default 4e-3, ADIS16448 in RotorS).
    #[serde(default = "default_accel_noise_density")]
    pub accel_noise_density_m_s2_per_sqrt_hz: f64,
    /// Gyro white-noise density, rad/s/sqrt(Hz) (default 3.394e-4 = 2 * 35 deg/h/sqrt(Hz), RotorS).
    #[serde(default = "default_gyro_noise_density")]
    pub gyro_noise_density_rad_s_per_sqrt_hz: f64,
    /// Standard deviation of the accelerometer turn-on bias, drawn once per flight and axis, m/s^2
    /// (default 0.196 = 20 mg, RotorS).
    #[serde(default = "default_accel_bias_sigma")]
    pub accel_bias_sigma_m_s2: f64,
    /// Standard deviation of the gyro turn-on bias, drawn once per flight and axis, rad/s
    /// (default 8.7e-3 = 0.5 deg/s, RotorS).
    #[serde(default = "default_gyro_bias_sigma")]
    pub gyro_bias_sigma_rad_s: f64,
    /// Accelerometer bias random walk, m/s^3/sqrt(Hz) (default 6e-3, RotorS).
    #[serde(default = "default_accel_bias_random_walk")]
    pub accel_bias_random_walk_m_s3_per_sqrt_hz: f64,
    /// Gyro bias random walk, rad/s^2/sqrt(Hz) (default 3.8785e-5 = 2 * 4 deg/h/sqrt(Hz), RotorS).
    #[serde(default = "default_gyro_bias_random_walk")]
    pub gyro_bias_random_walk_rad_s2_per_sqrt_hz: f64,
    /// Position of the IMU relative to the centre of mass, body FLU, m (default 0).
    #[serde(default)]
    pub lever_arm_m: [f64; 3],
}

fn default_accel_noise_density() -> f64 {
    4.0e-3
}
fn default_gyro_noise_density() -> f64 {
    3.394e-4
}
fn default_accel_bias_sigma() -> f64 {
    0.196
}
fn default_gyro_bias_sigma() -> f64 {
    8.7e-3
}
fn default_accel_bias_random_walk() -> f64 {
    6.0e-3
}
fn default_gyro_bias_random_walk() -> f64 {
    3.8785e-5
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            accel_noise_density_m_s2_per_sqrt_hz: default_accel_noise_density(),
            gyro_noise_density_rad_s_per_sqrt_hz: default_gyro_noise_density(),
            accel_bias_sigma_m_s2: default_accel_bias_sigma(),
            gyro_bias_sigma_rad_s: default_gyro_bias_sigma(),
            accel_bias_random_walk_m_s3_per_sqrt_hz: default_accel_bias_random_walk(),
            gyro_bias_random_walk_rad_s2_per_sqrt_hz: default_gyro_bias_random_walk(),
            lever_arm_m: [0.0; 3],
        }
    }
}

impl ImuConfig {
    /// A perfect IMU at the centre of mass: no noise, no bias.
    pub fn noiseless() -> Self {
        Self {
            accel_noise_density_m_s2_per_sqrt_hz: 0.0,
            gyro_noise_density_rad_s_per_sqrt_hz: 0.0,
            accel_bias_sigma_m_s2: 0.0,
            gyro_bias_sigma_rad_s: 0.0,
            accel_bias_random_walk_m_s3_per_sqrt_hz: 0.0,
            gyro_bias_random_walk_rad_s2_per_sqrt_hz: 0.0,
            lever_arm_m: [0.0; 3],
        }
    }
}

/// Motion capture: position and attitude fixes with white noise.
///
/// Defaults: 100 Hz, 3.5 mm and 3.5e-3 rad per axis (the scale the issue gives; conservative for a
/// Vicon-class system, whose errors are sub-millimetre in practice).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MocapConfig {
    /// Fix rate, Hz (default 100).
    #[serde(default = "default_mocap_rate")]
    pub rate_hz: f64,
    /// Position noise per world axis, m (default 3.5e-3).
    #[serde(default = "default_mocap_sigma")]
    pub position_sigma_m: f64,
    /// Attitude noise: the standard deviation per body axis of the rotation vector `delta` in
    /// `q_meas = q_true exp(delta)`, rad (default 3.5e-3).
    #[serde(default = "default_mocap_sigma")]
    pub attitude_sigma_rad: f64,
}

fn default_mocap_rate() -> f64 {
    100.0
}
fn default_mocap_sigma() -> f64 {
    3.5e-3
}

impl Default for MocapConfig {
    fn default() -> Self {
        Self {
            rate_hz: default_mocap_rate(),
            position_sigma_m: default_mocap_sigma(),
            attitude_sigma_rad: default_mocap_sigma(),
        }
    }
}

/// GNSS-like position and velocity fixes with white noise (no multipath, no correlated error).
///
/// Defaults: 10 Hz, 0.5 m and 0.1 m/s per axis (a typical consumer receiver's scale).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssConfig {
    /// Fix rate, Hz (default 10).
    #[serde(default = "default_gnss_rate")]
    pub rate_hz: f64,
    /// Position noise per world axis, m (default 0.5).
    #[serde(default = "default_gnss_position_sigma")]
    pub position_sigma_m: f64,
    /// Velocity noise per world axis, m/s (default 0.1).
    #[serde(default = "default_gnss_velocity_sigma")]
    pub velocity_sigma_m_s: f64,
}

fn default_gnss_rate() -> f64 {
    10.0
}
fn default_gnss_position_sigma() -> f64 {
    0.5
}
fn default_gnss_velocity_sigma() -> f64 {
    0.1
}

impl Default for GnssConfig {
    fn default() -> Self {
        Self {
            rate_hz: default_gnss_rate(),
            position_sigma_m: default_gnss_position_sigma(),
            velocity_sigma_m_s: default_gnss_velocity_sigma(),
        }
    }
}

/// Barometer-like altitude: true z plus white noise plus an optional bias random walk.
///
/// Defaults: 50 Hz, 0.1 m, no bias walk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaroConfig {
    /// Fix rate, Hz (default 50).
    #[serde(default = "default_baro_rate")]
    pub rate_hz: f64,
    /// White noise, m (default 0.1).
    #[serde(default = "default_baro_sigma")]
    pub sigma_m: f64,
    /// Bias random walk, m/sqrt(s) (default 0): the bias starts at 0 and gains variance
    /// `walk^2 dt` over `dt`.
    #[serde(default)]
    pub bias_random_walk_m_per_sqrt_s: f64,
}

fn default_baro_rate() -> f64 {
    50.0
}
fn default_baro_sigma() -> f64 {
    0.1
}

impl Default for BaroConfig {
    fn default() -> Self {
        Self {
            rate_hz: default_baro_rate(),
            sigma_m: default_baro_sigma(),
            bias_random_walk_m_per_sqrt_s: 0.0,
        }
    }
}

/// A calibrated magnetometer: the Earth's field `m` (world ENU, in units of its strength) seen in
/// the body frame, `R^T m + n`, at its own rate. Outdoors it is what makes the heading observable
/// in a hover (GNSS and a barometer see no yaw).
///
/// Defaults: 50 Hz; the field of a 60 degree inclination pointing north and down,
/// `(0, cos 60, -sin 60)`; white noise 0.01 per axis, about 1.1 degrees of heading with the
/// horizontal component 0.5 (the scale of a calibrated MEMS magnetometer's heading accuracy).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagConfig {
    /// Fix rate, Hz (default 50).
    #[serde(default = "default_mag_rate")]
    pub rate_hz: f64,
    /// The field, world ENU, in units of its strength (default `[0, 0.5, -0.866]`).
    #[serde(default = "default_mag_field")]
    pub field_world: [f64; 3],
    /// White noise per axis, in the field's units (default 0.01).
    #[serde(default = "default_mag_sigma")]
    pub sigma: f64,
}

fn default_mag_rate() -> f64 {
    50.0
}
fn default_mag_field() -> [f64; 3] {
    let i = 60f64.to_radians();
    [0.0, i.cos(), -i.sin()]
}
fn default_mag_sigma() -> f64 {
    0.01
}

impl Default for MagConfig {
    fn default() -> Self {
        Self { rate_hz: default_mag_rate(), field_world: default_mag_field(), sigma: default_mag_sigma() }
    }
}

/// The sensors of a flight: always an IMU, optionally motion capture, GNSS and a barometer.
///
/// The default (and an empty `[sensors]` table) is the default IMU alone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SensorsConfig {
    /// The IMU.
    #[serde(default)]
    pub imu: ImuConfig,
    /// Motion capture, if fitted.
    #[serde(default)]
    pub mocap: Option<MocapConfig>,
    /// GNSS, if fitted.
    #[serde(default)]
    pub gnss: Option<GnssConfig>,
    /// Barometer, if fitted.
    #[serde(default)]
    pub baro: Option<BaroConfig>,
    /// Magnetometer, if fitted.
    #[serde(default)]
    pub mag: Option<MagConfig>,
}

impl SensorsConfig {
    /// Indoor flight: the default IMU and motion capture.
    pub fn indoor() -> Self {
        Self {
            imu: ImuConfig::default(),
            mocap: Some(MocapConfig::default()),
            gnss: None,
            baro: None,
            mag: None,
        }
    }

    /// Outdoor flight: the default IMU, GNSS, barometer and magnetometer.
    pub fn outdoor() -> Self {
        Self {
            imu: ImuConfig::default(),
            mocap: None,
            gnss: Some(GnssConfig::default()),
            baro: Some(BaroConfig::default()),
            mag: Some(MagConfig::default()),
        }
    }

    /// A perfect IMU and nothing else (for tests).
    pub fn noiseless_imu_only() -> Self {
        Self { imu: ImuConfig::noiseless(), mocap: None, gnss: None, baro: None, mag: None }
    }
}
