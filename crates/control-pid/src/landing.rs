//! A failsafe landing: level attitude and a constant descent rate, on whatever state estimate is
//! left when the position is no longer known.
//!
//! When a vehicle loses its position fix (a motion-capture occlusion, a GNSS outage), the attitude
//! and the vertical velocity are still estimated well from the IMU for a while, the position is
//! not. PX4's and the Crazyflie's failsafes answer so: hold the vehicle level, hold the heading, and
//! descend at a safe rate until touchdown. The law, with `eta = (roll, pitch, yaw)`:
//!
//! ```text
//! a_z   = k_v (-v_descent - v_z)                         (vertical velocity loop, 1/s)
//! T     = m (g + a_z) / max(cos roll cos pitch, 0.5)      (clamped to [0.2, 1.8] m g)
//! tau   = J (-w_n^2 e - 2 zeta w_n omega),  e = (roll, pitch, wrap(yaw - yaw_hold))
//! ```
//!
//! allocated with yaw, then thrust, given up first ([`crate::mix_prioritised`]). It needs no
//! position and no reference; the horizontal velocity is left to drift (a level vehicle keeps
//! what it had, less its drag).

use nalgebra::{Matrix3, Vector3};
use quad_dynamics::rotation::wrap_angle;
use quad_dynamics::state::{block, idx};
use quad_dynamics::{Mixer, StateVector, Vehicle};
use serde::{Deserialize, Serialize};

use crate::cascade::CascadeCommand;
use crate::error::{Checks, ControlError};
use crate::saturation::mix_prioritised;

/// The landing's settings (`[conditions.failsafe]` in a flight's conditions; every field
/// optional).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LandingConfig {
    /// Descent rate, m/s (default 0.5: a touchdown a quadrotor's legs take).
    pub descent_rate_m_s: f64,
    /// Vertical velocity gain, 1/s (default 3).
    pub vertical_gain_1_s: f64,
    /// Attitude loop natural frequency, rad/s (default 10).
    pub attitude_bandwidth_rad_s: f64,
    /// Attitude loop damping ratio (default 0.9).
    pub attitude_damping: f64,
}

impl Default for LandingConfig {
    fn default() -> Self {
        Self {
            descent_rate_m_s: 0.5,
            vertical_gain_1_s: 3.0,
            attitude_bandwidth_rad_s: 10.0,
            attitude_damping: 0.9,
        }
    }
}

/// The validated landing controller of one vehicle.
#[derive(Debug, Clone)]
pub struct Landing {
    config: LandingConfig,
    mass_kg: f64,
    gravity: f64,
    inertia: Matrix3<f64>,
    mixer: Mixer,
}

impl Landing {
    /// Checks every field (named, with its range) and builds the landing for `vehicle`.
    pub fn new(config: &LandingConfig, vehicle: &Vehicle) -> Result<Self, ControlError> {
        let mut c = Checks::default();
        c.positive("failsafe.descent_rate_m_s", config.descent_rate_m_s);
        c.positive("failsafe.vertical_gain_1_s", config.vertical_gain_1_s);
        c.positive("failsafe.attitude_bandwidth_rad_s", config.attitude_bandwidth_rad_s);
        c.positive("failsafe.attitude_damping", config.attitude_damping);
        c.finish()?;
        Ok(Self {
            config: config.clone(),
            mass_kg: vehicle.mass_kg,
            gravity: vehicle.gravity,
            inertia: vehicle.inertia_matrix(),
            mixer: Mixer::new(vehicle),
        })
    }

    /// The settings.
    pub fn config(&self) -> &LandingConfig {
        &self.config
    }

    /// The rotor commands for the (estimated) state `x`, holding the heading `yaw_hold`.
    pub fn command(&self, x: &StateVector, yaw_hold: f64) -> CascadeCommand {
        let c = &self.config;
        let eta = block(x, idx::EULER);
        let omega = block(x, idx::OMEGA);
        let vz = x[idx::VEL + 2];
        let a_z = c.vertical_gain_1_s * (-c.descent_rate_m_s - vz);
        let weight = self.mass_kg * self.gravity;
        let tilt = (eta.x.cos() * eta.y.cos()).max(0.5);
        let thrust = (self.mass_kg * (self.gravity + a_z) / tilt).clamp(0.2 * weight, 1.8 * weight);
        let (wn, zeta) = (c.attitude_bandwidth_rad_s, c.attitude_damping);
        let e = Vector3::new(eta.x, eta.y, wrap_angle(eta.z - yaw_hold));
        let torque = self.inertia * (-(wn * wn) * e - 2.0 * zeta * wn * omega);
        let a = mix_prioritised(&self.mixer, thrust, &torque);
        CascadeCommand {
            rotor_speeds: a.output.speeds,
            clipped: a.saturated,
            thrust: a.thrust,
            torque: a.torque,
            attitude_sp: nalgebra::Rotation3::from_euler_angles(0.0, 0.0, yaw_hold).into_inner(),
            rate_sp: Vector3::zeros(),
        }
    }
}
