//! Geometric tracking control on SE(3) (Lee, Leok and McClamroch, "Geometric tracking control of a
//! quadrotor UAV on SE(3)", CDC 2010), with the differential-flatness feedforward of the
//! reference, an optional position integral and prioritised rotor allocation.
//!
//! With position `p`, velocity `v`, attitude `R` (body to world; built from the measured state once,
//! no Euler angles inside the law) and body rates `w`, for a reference `p_r, v_r, a_r` (and its jerk
//! and snap through [`crate::flatness`]):
//!
//! ```text
//! e_p = p - p_r,   e_v = v - v_r,   I' = clip(e_p, +-band)   (each |Ki I| <= limit)
//! F   = m (-Kp e_p - Kv e_v - Ki I + a_r + g e3) + D(v_r)       (gains per unit mass)
//! b3d = F / |F| (tilt limited),  R_d from b3d and the reference yaw,  T = F . R e3
//! e_R = vee(R_d^T R - R^T R_d) / 2,   e_w = w - R^T R_d w_d
//! tau = J (-K_R e_R - K_w e_w) + w x J w - J (hat(w) R^T R_d w_d - R^T R_d w_d')
//! ```
//! `K_R`, `K_w` are per unit inertia (rad/s^2 per rad and per rad/s), so one file suits vehicles of
//! different size. `w_d` and `w_d'` are the body rates and angular acceleration of the reference's
//! flat attitude (from its jerk and snap); with `feedforward = false` the law is pure feedback
//! (`a_r`, `D(v_r)`, `w_d`, `w_d'` left out). `(T, tau)` go to the rotors through
//! [`crate::saturation::mix_prioritised`] (yaw given up first, then thrust).
//!
//! `e_R` is the attitude error of the configuration error function `Psi = tr(I - R_d^T R) / 2`
//! (`e_R` is its left-trivialised derivative); `Psi < 2` everywhere except at a rotation of exactly
//! pi, hence the almost-global attraction of the attitude loop.

use nalgebra::{Matrix3, Vector3};
use quad_dynamics::rotation::rotation_matrix;
use quad_dynamics::state::{StateVector, block, idx};
use quad_dynamics::{Mixer, Vehicle};
use serde::{Deserialize, Serialize};

use crate::cascade::CascadeCommand;
use crate::controller::{Controller, ControllerKind};
use crate::error::{Checks, ControlError};
use crate::flatness::{FlatModel, FlatOutput, attitude_from_thrust, flat_state, limit_tilt, vee};
use crate::saturation::mix_prioritised;

/// The translational gains as written (per unit mass: m/s^2 per m, per m/s, per m s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSe3Position {
    /// Position gain, 1/s^2.
    pub kp: [f64; 3],
    /// Velocity gain, 1/s.
    pub kv: [f64; 3],
    /// Integral gain, 1/s^3 (zero: none).
    #[serde(default)]
    pub ki: [f64; 3],
    /// The largest acceleration the integral may command per axis, m/s^2.
    #[serde(default = "default_integral_limit")]
    pub integral_limit_m_s2: f64,
    /// The position error fed to the integral is clipped to +- this per axis, m, so that a large
    /// excursion (a fall, a far setpoint) does not wind it up.
    #[serde(default = "default_integral_error")]
    pub integral_error_m: f64,
}

fn default_integral_limit() -> f64 {
    2.0
}

fn default_integral_error() -> f64 {
    0.1
}

/// The rotational gains as written (per unit inertia: rad/s^2 per rad and per rad/s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSe3Attitude {
    /// Attitude gain `K_R`, 1/s^2.
    pub kr: [f64; 3],
    /// Body-rate gain `K_w`, 1/s.
    pub kw: [f64; 3],
}

/// The limits as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSe3Limits {
    /// Largest angle between the commanded thrust and the vertical, degrees.
    pub tilt_deg: f64,
}

/// A geometric controller file (`controller = "se3"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawGeometric {
    /// Must be `"se3"`.
    pub controller: ControllerKind,
    /// Name.
    #[serde(default)]
    pub name: String,
    /// Where the numbers came from.
    #[serde(default)]
    pub provenance: String,
    /// Add the flatness feedforward (`a_r`, `D(v_r)`, `w_d`, `w_d'`).
    #[serde(default)]
    pub feedforward: bool,
    /// Translational gains.
    pub position: RawSe3Position,
    /// Rotational gains.
    pub attitude: RawSe3Attitude,
    /// Limits.
    pub limits: RawSe3Limits,
}

impl RawGeometric {
    /// Parses TOML text.
    pub fn from_toml(text: &str) -> Result<Self, ControlError> {
        Ok(toml::from_str(text)?)
    }
}

/// The validated geometric controller for one vehicle and tick rate.
#[derive(Debug, Clone, PartialEq)]
pub struct Geometric {
    raw: RawGeometric,
    dt_s: f64,
    kp: Vector3<f64>,
    kv: Vector3<f64>,
    ki: Vector3<f64>,
    kr: Vector3<f64>,
    kw: Vector3<f64>,
    tan_tilt: f64,
    model: FlatModel,
    mixer: Mixer,
}

/// The geometric controller's history: the position-error integral, m s.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Se3State {
    /// Integral of the position error, m s.
    pub integral: Vector3<f64>,
}

/// The attitude error `e_R = vee(R_d^T R - R^T R_d) / 2` of `R` to `R_d` (turned by `theta`
/// about the unit axis `a`: `e_R = sin(theta) a`).
pub fn attitude_error(r: &Matrix3<f64>, r_d: &Matrix3<f64>) -> Vector3<f64> {
    vee(&(r_d.transpose() * r))
}

/// The configuration error `Psi = tr(I - R_d^T R) / 2` in [0, 2] (0: aligned, 2: turned by pi).
pub fn attitude_error_function(r: &Matrix3<f64>, r_d: &Matrix3<f64>) -> f64 {
    0.5 * (3.0 - (r_d.transpose() * r).trace())
}

impl Geometric {
    /// Validates a controller file for `vehicle` at tick period `dt_s`, reporting every invalid field.
    pub fn new(raw: RawGeometric, vehicle: &Vehicle, dt_s: f64) -> Result<Self, ControlError> {
        let mut c = Checks::default();
        c.positive("dt_s", dt_s);
        c.check(raw.controller == ControllerKind::Se3, "controller", raw.controller.as_str(), "\"se3\"");
        let p = &raw.position;
        for (field, arr) in [("kp", &p.kp), ("kv", &p.kv), ("ki", &p.ki)] {
            for (i, v) in arr.iter().enumerate() {
                let name = format!("position.{field}[{i}]");
                if field == "ki" { c.non_negative(&name, *v) } else { c.positive(&name, *v) }
            }
        }
        c.positive("position.integral_limit_m_s2", p.integral_limit_m_s2);
        c.positive("position.integral_error_m", p.integral_error_m);
        for (field, arr) in [("kr", &raw.attitude.kr), ("kw", &raw.attitude.kw)] {
            for (i, v) in arr.iter().enumerate() {
                c.positive(&format!("attitude.{field}[{i}]"), *v);
            }
        }
        let tilt = raw.limits.tilt_deg;
        c.check(tilt > 0.0 && tilt < 90.0, "limits.tilt_deg", tilt, "0 < tilt_deg < 90");
        c.finish()?;
        Ok(Self {
            dt_s,
            kp: p.kp.into(),
            kv: p.kv.into(),
            ki: p.ki.into(),
            kr: raw.attitude.kr.into(),
            kw: raw.attitude.kw.into(),
            tan_tilt: tilt.to_radians().tan(),
            model: FlatModel::of(vehicle),
            mixer: Mixer::new(vehicle),
            raw,
        })
    }

    /// Parses and validates a controller file.
    pub fn from_toml(text: &str, vehicle: &Vehicle, dt_s: f64) -> Result<Self, ControlError> {
        Self::new(RawGeometric::from_toml(text)?, vehicle, dt_s)
    }

    /// The file this controller was built from.
    pub fn raw(&self) -> &RawGeometric {
        &self.raw
    }

    /// Whether the flatness feedforward is on.
    pub fn feedforward(&self) -> bool {
        self.raw.feedforward
    }
}

impl Controller for Geometric {
    type Reference = FlatOutput;
    type Measurement = StateVector;
    type Command = CascadeCommand;
    type State = Se3State;

    fn init(&self, _x: &StateVector) -> Se3State {
        Se3State::default()
    }

    fn update(&self, s: &mut Se3State, r: &FlatOutput, x: &StateVector) -> CascadeCommand {
        let m = &self.model;
        let (p, v, w) = (block(x, idx::POS), block(x, idx::VEL), block(x, idx::OMEGA));
        let rot = rotation_matrix(&block(x, idx::EULER));
        let ff = self.raw.feedforward;

        // Translation: PD (+ I) per unit mass, gravity and the reference's acceleration and drag.
        let (e_p, e_v) = (p - r.position, v - r.velocity);
        let (limit, band) = (self.raw.position.integral_limit_m_s2, self.raw.position.integral_error_m);
        for i in 0..3 {
            if self.ki[i] > 0.0 {
                let cap = limit / self.ki[i];
                s.integral[i] = (s.integral[i] + self.dt_s * e_p[i].clamp(-band, band)).clamp(-cap, cap);
            }
        }
        let mut acc =
            -self.kp.component_mul(&e_p) - self.kv.component_mul(&e_v) - self.ki.component_mul(&s.integral);
        acc.z += m.gravity;
        let mut f = m.mass * acc;
        if ff {
            f += m.mass * r.acceleration + m.drag.component_mul(&r.velocity.abs()).component_mul(&r.velocity);
        }

        // Tilt limit (as the cascade's), then the desired attitude.
        limit_tilt(&mut f, self.tan_tilt, 1e-3 * m.mass * m.gravity);
        let r_d = attitude_from_thrust(&f, r.yaw);
        let thrust = f.dot(&rot.column(2)).max(0.0);

        // Rotation on SO(3), with the flat attitude's rates and angular acceleration.
        let (w_d, w_d_dot) = if ff {
            let fs = flat_state(m, r);
            (fs.omega, fs.omega_dot)
        } else {
            (Vector3::zeros(), Vector3::zeros())
        };
        let e = rot.transpose() * r_d;
        let e_r = attitude_error(&rot, &r_d);
        let w_ref = e * w_d;
        let e_w = w - w_ref;
        let j = m.inertia;
        let tau = j.component_mul(&(-self.kr.component_mul(&e_r) - self.kw.component_mul(&e_w)))
            + w.cross(&j.component_mul(&w))
            - j.component_mul(&(w.cross(&w_ref) - e * w_d_dot));

        let a = mix_prioritised(&self.mixer, thrust, &tau);
        CascadeCommand {
            rotor_speeds: a.output.speeds,
            clipped: a.saturated,
            thrust: a.thrust,
            torque: a.torque,
            attitude_sp: r_d,
            rate_sp: w_ref,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn error_function_and_its_derivative_match_finite_differences() {
        // d/de Psi(R exp(hat(eta) e)) at e = 0 is e_R . eta (e_R the left-trivialised gradient).
        let r = Rotation3::from_euler_angles(0.4, -0.7, 2.1).into_inner();
        let r_d = Rotation3::from_euler_angles(-0.2, 0.3, -0.5).into_inner();
        let e_r = attitude_error(&r, &r_d);
        let h = 1e-6;
        for axis in [Vector3::x(), Vector3::y(), Vector3::z(), Vector3::new(0.3, -0.5, 0.8).normalize()] {
            let turn = |s: f64| Rotation3::new(axis * s).into_inner();
            let fd = (attitude_error_function(&(r * turn(h)), &r_d)
                - attitude_error_function(&(r * turn(-h)), &r_d))
                / (2.0 * h);
            assert!((fd - e_r.dot(&axis)).abs() < 1e-9, "axis {axis}: {fd} vs {}", e_r.dot(&axis));
        }
    }

    #[test]
    fn error_function_is_zero_aligned_and_two_upside_down() {
        let r = Rotation3::from_euler_angles(0.1, 0.2, 0.3).into_inner();
        assert!(attitude_error_function(&r, &r).abs() < 1e-15 && attitude_error(&r, &r).norm() < 1e-15);
        let flip = r * Rotation3::from_euler_angles(std::f64::consts::PI, 0.0, 0.0).into_inner();
        assert!((attitude_error_function(&flip, &r) - 2.0).abs() < 1e-12);
        // Turned by theta about a unit axis: Psi = 1 - cos(theta), |e_R| = sin(theta).
        let theta = 2.9f64;
        let tilted = r * Rotation3::new(Vector3::new(0.6, 0.0, 0.8) * theta).into_inner();
        assert!((attitude_error_function(&tilted, &r) - (1.0 - theta.cos())).abs() < 1e-12);
        assert!((attitude_error(&tilted, &r).norm() - theta.sin()).abs() < 1e-12);
    }
}
