//! Sensors: what a flight controller measures of the plant's state.
//!
//! An IMU (specific force and angular rate in the body frame, with white noise, turn-on bias and
//! bias random walk, optional lever arm) sampled at the controller rate, and position fixes at
//! their own rates: motion capture (position and attitude), GNSS-like position and velocity, a
//! barometer-like altitude and a magnetometer (the Earth's field in the body frame). Every sensor draws from its own ChaCha8 stream of the flight's seed,
//! so adding or removing one sensor never changes another's samples.
//!
//! Raw configs ([`SensorsConfig`] and its parts) are validated into [`Sensors`] for an IMU rate
//! (the controller rate); what changes during a flight lives in a [`SensorState`] from
//! [`Sensors::start`]. See docs/sensors.md.
//!
//! # Models
//!
//! Frames: world ENU (z up), body FLU, `R` the body-to-world rotation of the ZYX Euler angles.
//!
//! - **IMU**, every call at `t` (IMU period `dt = 1 / imu_rate_hz`):
//!   `f = R^T (a + g e_z) + omega_dot x r + omega x (omega x r) + b_a + n_a` and
//!   `w = omega + b_g + n_g`, with `a` the true acceleration (world), `omega` and `omega_dot` the
//!   body rates and their derivative, `r` the lever arm (body) — the acceleration of a point of a
//!   rigid body; and from the second call on the delta angle and delta velocity since the previous
//!   call ([`ImuDelta`]: the integrals of the true motion between the two calls, plus the biases
//!   and the integrated noise). The white noise per sample is `n ~ N(0, (N_d / sqrt(dt))^2)` per
//!   axis, `N_d` the noise density: a density `N_d` (unit/sqrt(Hz)) is a continuous white noise
//!   with autocorrelation `N_d^2 delta(tau)`, and its average over `dt` has variance `N_d^2 / dt`
//!   (its integral over `dt`, in a delta, `N_d^2 dt`). The biases start at
//!   `b(0) ~ N(0, sigma_turn_on^2)` per axis and walk as `b += sigma_rw sqrt(dt) n` (a Wiener
//!   process sampled at the calls: variance grows as `sigma_rw^2 t`). This is the model and
//!   discretization of RotorS / Kalibr (RotorS uses a Gauss-Markov bias with correlation times of
//!   300 s and 1000 s; a flight of tens of seconds cannot tell it from a random walk).
//! - **Motion capture**: `p + n_p`, `q_true exp(delta)` with `delta ~ N(0, sigma^2 I)` a rotation
//!   vector in the body frame (`exp` the rotation-vector exponential).
//! - **GNSS**: `p + n_p`, `v + n_v`, white, world ENU.
//! - **Barometer**: `z + b + n`, `b(0) = 0` and `b += sigma_rw sqrt(t - t_prev) n` between fixes.
//!
//! # Randomness
//!
//! Each sensor has its own ChaCha8 stream of the flight's seed ([`rng`], [`streams`]), and every
//! sample draws a fixed number of normals whatever its sigmas, so samples depend only on the seed,
//! the sensor's own config and the times it is sampled.

mod config;
mod faults;
mod model;

pub use config::{BaroConfig, GnssConfig, ImuConfig, MagConfig, MocapConfig, SensorsConfig};
pub use faults::{FaultCounts, FaultWindow, GnssJump, ImuBiasStep, SensorFaults};
pub use model::{DUE_EPS_S, ImuSigmas, MAX_RATE_HZ, SensorState, Sensors};

use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The ChaCha8 stream numbers of the random sources of a flight (see [`rng`]).
pub mod streams {
    /// The IMU: turn-on biases, bias walk and white noise.
    pub const IMU: u64 = 1;
    /// Motion capture.
    pub const MOCAP: u64 = 2;
    /// GNSS.
    pub const GNSS: u64 = 3;
    /// Barometer.
    pub const BARO: u64 = 4;
    /// Magnetometer.
    pub const MAG: u64 = 5;
    /// Sensor faults (dropped and glitched motion-capture fixes).
    pub const FAULTS: u64 = 6;
    /// Reserved for turbulence (the Dryden wind model).
    pub const TURBULENCE: u64 = 16;
}

/// The generator of one random source of a flight: `ChaCha8Rng::seed_from_u64(seed)` switched to
/// `stream` (one of [`streams`]). Streams of one seed are independent and never overlap.
pub fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// One IMU sample, body FLU frame: the readings at its time, and what the IMU integrated since
/// its previous sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Time of the sample, s.
    pub t: f64,
    /// Specific force (acceleration minus gravity, as an accelerometer reads it) at `t`, m/s^2.
    pub specific_force: Vector3<f64>,
    /// Angular rate at `t`, rad/s.
    pub angular_rate: Vector3<f64>,
    /// The delta angle and delta velocity since the previous sample (`None` for the first sample
    /// of a flight, or a sample made by hand): what an estimator integrates.
    pub delta: Option<ImuDelta>,
}

/// What an IMU integrates over the interval `(t - dt, t]` of a sample, in the body frame at the
/// interval's start (coning and sculling included: the integrals of the true motion, as a real
/// IMU approximates them from its internal samples, and as PX4's EKF2 consumes them):
///
/// ```text
/// angle    = Log(R(t - dt)^T R(t)) + b_g dt + n_theta,        n_theta ~ N(0, N_g^2 dt)
/// velocity = R(t - dt)^T (v_imu(t) - v_imu(t - dt) + g e_z dt) + b_a dt + n_v,   n_v ~ N(0, N_a^2 dt)
/// ```
/// with `v_imu = v + R (omega x r)` the velocity of the IMU at the lever arm `r`, `N_g`, `N_a` the
/// noise densities and `b` the biases of the interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuDelta {
    /// The interval, s.
    pub dt: f64,
    /// Delta angle (a rotation vector), rad.
    pub angle: Vector3<f64>,
    /// Delta velocity (the integral of the specific force), m/s.
    pub velocity: Vector3<f64>,
}

/// A motion-capture fix: position (world ENU) and attitude (body FLU to world ENU).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseFix {
    /// Time, s.
    pub t: f64,
    /// Position, m.
    pub position: Vector3<f64>,
    /// Attitude, body to world.
    pub attitude: UnitQuaternion<f64>,
}

/// A GNSS-like fix: position and velocity, world ENU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssFix {
    /// Time, s.
    pub t: f64,
    /// Position, m.
    pub position: Vector3<f64>,
    /// Velocity, m/s.
    pub velocity: Vector3<f64>,
}

/// A barometer-like altitude (world z), m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaroFix {
    /// Time, s.
    pub t: f64,
    /// Altitude, m.
    pub altitude: f64,
}

/// A magnetometer fix: the Earth's field in the body frame, in units of the field's strength
/// (calibrated: hard and soft iron removed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagFix {
    /// Time, s.
    pub t: f64,
    /// Field, body FLU.
    pub field_body: Vector3<f64>,
}

/// Any aiding measurement (everything but the IMU).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Measurement {
    /// Motion capture.
    Pose(PoseFix),
    /// GNSS.
    Gnss(GnssFix),
    /// Barometer.
    Baro(BaroFix),
    /// Magnetometer.
    Mag(MagFix),
}

impl Measurement {
    /// Time of the measurement, s.
    pub fn t(&self) -> f64 {
        match self {
            Measurement::Pose(m) => m.t,
            Measurement::Gnss(m) => m.t,
            Measurement::Baro(m) => m.t,
            Measurement::Mag(m) => m.t,
        }
    }
}
