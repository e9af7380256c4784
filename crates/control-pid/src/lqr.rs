//! An LQR about hover that flies a flat reference, with optional integral action (LQI) and the
//! flatness feedforward.
//!
//! ## Error state and input
//!
//! With the reference heading `Rz = Rz(psi_ref)` (the attitude of yaw `psi_ref` with body z up),
//! the reference attitude `R_ref` and body rates `omega_ref` (see *Reference and feedforward*),
//! the measured attitude `R` (built from the state's ZYX Euler angles; no Euler angle is used
//! otherwise) and body rates `omega`:
//!
//! ```text
//! e_p   = Rz^T (p - p_ref)                  position error in the heading frame, m (norm clipped)
//! e_v   = Rz^T (v - v_ref)                  velocity error in the heading frame, m/s
//! xi    = vee(R_ref^T R - R^T R_ref) / 2    attitude error, = sin(angle) * axis in R_ref's frame
//! e_w   = omega - R^T R_ref omega_ref       body rate error, rad/s (omega_ref seen from the body)
//! q     = integral of e_p dt                optional (LQI), m s
//! x     = [e_p, e_v, xi, e_w (, q)]         12 (15) states
//! u     = [dT, tau_x, tau_y, tau_z]         thrust beyond the feedforward thrust (N), torques (N m)
//! ```
//!
//! ## The hover model
//!
//! Linearised at hover (`R_ref = Rz`, `T = m g`, `omega = 0`, `v = 0`), world ENU, body FLU: with
//! `R = R_ref (I + xi^)`, the thrust direction is `R e3 = Rz (e3 + xi x e3) = Rz (xi_y, -xi_x, 1)`
//! (a positive roll about body x tilts the thrust toward -y), so
//!
//! ```text
//! e_p' = e_v
//! e_v' = g (xi_y, -xi_x, 0) + (dT / m) e3 - (d / m) e_v
//! xi'  = e_w
//! J e_w' = tau
//! q'   = e_p
//! ```
//! ([`Lqr::hover_model`]). The design neglects the motor lag (rotor speeds are taken to follow
//! their commands at once), the quadratic airframe drag (zero slope at `v = 0`; `d` is the linear
//! `[aero]` rotor drag at hover, [`FlatModel::linear_drag`], zero without it) and the
//! gyroscopic and `omega x J omega` torques (both second order at hover, where the rotors' spins
//! cancel). The model splits into two fourth-order chains (x, pitch) and (y, roll), and two double
//! integrators, z (thrust) and yaw (`tau_z`), each with its integral when `q` is on.
//!
//! ## Weights (Bryson's rule)
//!
//! `Q = diag(position, velocity, attitude, rate [, integral])`, `R = diag(thrust, torque)`, the
//! `[weights]` section of the file. Bryson's rule takes each weight as one over the square of the
//! largest acceptable value of its state or input: 5 cm of position error gives `1 / 0.05^2 = 400`
//! in 1/m^2, 0.2 m/s gives 25 (s/m)^2, 3 deg of attitude `1 / 0.0524^2 = 365` 1/rad^2, 30 deg/s of
//! rate 3.65 (s/rad)^2, 0.05 m s of integral 400 1/(m s)^2, 2 N of thrust deviation 0.25 1/N^2,
//! 0.1 N m of torque 100 1/(N m)^2. The state weights may be zero (the CARE then says whether the
//! weights still make the model detectable); the input weights and the integral weights, when
//! present, must be positive. The gain `K = R^-1 B^T P` comes from [`crate::riccati::solve_care`]
//! on the hover model, once, at construction.
//!
//! ## Reference and feedforward
//!
//! With `feedforward = true`, `R_ref`, `omega_ref` and the feedforward wrench `(T_ff, tau_ff)`
//! come from [`flat_state`] of the reference (the attitude, body rates, thrust and torques that
//! fly it exactly); with `false`, `R_ref = Rz`, `omega_ref = 0` and `(T_ff, tau_ff) = (m g, 0)`.
//! Either way `p_ref` and `v_ref` come from the reference (as in the cascade). The command is
//!
//! ```text
//! (T, tau) = (T_ff, tau_ff) - K x
//! ```
//! (`T >= 0`), allocated through [`mix_prioritised`] (yaw, then collective thrust, given up first).
//!
//! ## Limits
//!
//! - `position_error_m`: `e_p` is clipped to this norm before the gain (and the integral), so a far
//!   setpoint asks for the same tilt as one at that distance.
//! - `tilt_deg`: the tilt is limited on the attitude the gain implies. Writing the torque command
//!   as `tau = tau_ff - K_xi (xi - xi_sp) - K_w e_w` (`K_xi`, `K_w` the torque rows' attitude and
//!   rate blocks), the outer states (`e_p`, `e_v`, `q`) ask for the attitude error set-point
//!   `xi_sp = -K_xi^-1 K_outer x_outer` (torque rows), that is the attitude `R_ref exp(xi_sp^)`. Its
//!   horizontal part `(xi_sp,x, xi_sp,y)` is the sine of its tilt from `R_ref`; it is scaled down to
//!   `sin(tilt_max - tilt(R_ref))` (zero when the reference is already tilted beyond the limit),
//!   so the commanded attitude's thrust direction stays within `tilt_deg` of `e3`, as in the
//!   cascade. Without clipping the command is `u_ff - K x` bit for bit (the set-point is only
//!   recomputed when it is scaled). The actual attitude may overshoot the commanded one in a
//!   transient.
//! - `integral_m_s`: each integral state is clamped to `+-integral_m_s`; it advances by
//!   `dt_s e_p` per tick (`q_k = q_(k-1) + dt_s e_p,k`, used at once, as the PID's integral) and
//!   keeps its old value on a tick whose allocation saturates (conditional integration). The
//!   integral lives in the heading frame: it turns with the reference yaw.

use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, SVector, Vector3};
use quad_dynamics::rotation::rotation_matrix;
use quad_dynamics::state::{StateVector, block, idx};
use quad_dynamics::{FieldError, Mixer, Vehicle};
use serde::{Deserialize, Serialize};

use crate::cascade::CascadeCommand;
use crate::controller::{Controller, ControllerKind};
use crate::error::{Checks, ControlError};
use crate::flatness::{FlatModel, FlatOutput, attitude_from_thrust, flat_state};
use crate::riccati::lqr_gain;
use crate::saturation::mix_prioritised;
use crate::se3::attitude_error;

/// Error states with the integral (the largest model).
const N_MAX: usize = 15;

/// The `[weights]` section: the diagonals of `Q` (per state) and `R` (per input), Bryson's rule in
/// the module docs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLqrWeights {
    /// Position error x, y, z (heading frame), 1/m^2, `>= 0`.
    pub position: [f64; 3],
    /// Velocity error, (s/m)^2, `>= 0`.
    pub velocity: [f64; 3],
    /// Attitude error roll, pitch, yaw axes, 1/rad^2, `>= 0`.
    pub attitude: [f64; 3],
    /// Body rate error p, q, r, (s/rad)^2, `>= 0`.
    pub rate: [f64; 3],
    /// Position-error integral states (LQI), 1/(m s)^2, each `> 0`; absent: no integral action.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub integral: Option<[f64; 3]>,
    /// Thrust deviation, 1/N^2, `> 0`.
    pub thrust: f64,
    /// Body torques x, y, z, 1/(N m)^2, each `> 0`.
    pub torque: [f64; 3],
}

/// The `[limits]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLqrLimits {
    /// The position error fed to the gain is clipped to this norm, m, `> 0`.
    pub position_error_m: f64,
    /// Largest tilt of the commanded thrust direction from vertical, deg, `0 < tilt < 90`.
    pub tilt_deg: f64,
    /// Clamp of each integral state, m s, `> 0`.
    pub integral_m_s: f64,
}

/// An LQR controller file (configs/controllers/lqr-*.toml) as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLqr {
    /// The file's kind: must be `"lqr"` (absent: a cascade, which [`Lqr::new`] refuses).
    #[serde(default)]
    pub controller: ControllerKind,
    /// Name (informational).
    #[serde(default)]
    pub name: String,
    /// Where the numbers came from.
    #[serde(default)]
    pub provenance: String,
    /// Take the reference attitude, rates and wrench from differential flatness.
    #[serde(default)]
    pub feedforward: bool,
    /// `Q` and `R`.
    pub weights: RawLqrWeights,
    /// Limits.
    pub limits: RawLqrLimits,
}

impl RawLqr {
    /// Parses TOML text (no validation: see [`Lqr::new`]).
    pub fn from_toml(text: &str) -> Result<Self, ControlError> {
        Ok(toml::from_str(text)?)
    }
}

/// The validated LQR for one vehicle and tick rate.
#[derive(Debug, Clone, PartialEq)]
pub struct Lqr {
    raw: RawLqr,
    dt_s: f64,
    /// The CARE gain, 4 x n.
    gain: DMatrix<f64>,
    /// The same, with zero integral columns when the integral is off.
    k: SMatrix<f64, 4, N_MAX>,
    /// Torque rows, attitude columns of `k`.
    k_xi: Matrix3<f64>,
    k_xi_inv: Matrix3<f64>,
    integral: bool,
    position_error_max: f64,
    tilt_max: f64,
    integral_max: f64,
    model: FlatModel,
    mixer: Mixer,
}

/// The LQR's history: the integral states.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LqrState {
    /// Integral of the (clipped) heading-frame position error, m s (zero without integral action).
    pub integral: Vector3<f64>,
}

fn weights_error(reason: impl std::fmt::Display) -> ControlError {
    ControlError::InvalidParams(vec![FieldError {
        name: "weights".into(),
        value: reason.to_string(),
        expected: "weights for which the hover model is stabilisable and detectable".into(),
    }])
}

impl Lqr {
    /// Validates a controller file for `vehicle` at tick period `dt_s` (every invalid field
    /// reported), then solves the CARE on the hover model.
    pub fn new(raw: RawLqr, vehicle: &Vehicle, dt_s: f64) -> Result<Self, ControlError> {
        let mut c = Checks::default();
        c.positive("dt_s", dt_s);
        c.check(raw.controller == ControllerKind::Lqr, "controller", raw.controller.as_str(), "\"lqr\"");
        let w = &raw.weights;
        for (field, arr) in [
            ("position", &w.position),
            ("velocity", &w.velocity),
            ("attitude", &w.attitude),
            ("rate", &w.rate),
        ] {
            for (i, v) in arr.iter().enumerate() {
                c.non_negative(&format!("weights.{field}[{i}]"), *v);
            }
        }
        if let Some(q) = &w.integral {
            for (i, v) in q.iter().enumerate() {
                c.positive(&format!("weights.integral[{i}]"), *v);
            }
        }
        c.positive("weights.thrust", w.thrust);
        for (i, v) in w.torque.iter().enumerate() {
            c.positive(&format!("weights.torque[{i}]"), *v);
        }
        let l = &raw.limits;
        c.positive("limits.position_error_m", l.position_error_m);
        c.check(l.tilt_deg > 0.0 && l.tilt_deg < 90.0, "limits.tilt_deg", l.tilt_deg, "0 < tilt_deg < 90");
        c.positive("limits.integral_m_s", l.integral_m_s);
        c.finish()?;

        let integral = w.integral.is_some();
        let (a, b) = Self::hover_model(vehicle, integral);
        let mut q_diag: Vec<f64> = [w.position, w.velocity, w.attitude, w.rate].concat();
        if let Some(qi) = w.integral {
            q_diag.extend_from_slice(&qi);
        }
        let q = DMatrix::from_diagonal(&DVector::from_vec(q_diag));
        let r =
            DMatrix::from_diagonal(&DVector::from_vec(vec![w.thrust, w.torque[0], w.torque[1], w.torque[2]]));
        let gain = lqr_gain(&a, &b, &q, &r).map_err(weights_error)?;
        let mut k = SMatrix::<f64, 4, N_MAX>::zeros();
        k.view_mut((0, 0), (4, gain.ncols())).copy_from(&gain);
        let k_xi: Matrix3<f64> = k.fixed_view::<3, 3>(1, 6).into_owned();
        let k_xi_inv = k_xi
            .try_inverse()
            .filter(|m| m.iter().all(|v| v.is_finite()))
            .ok_or_else(|| weights_error("the attitude block of the gain is singular"))?;
        Ok(Self {
            dt_s,
            gain,
            k,
            k_xi,
            k_xi_inv,
            integral,
            position_error_max: l.position_error_m,
            tilt_max: l.tilt_deg.to_radians(),
            integral_max: l.integral_m_s,
            model: FlatModel::of(vehicle),
            mixer: Mixer::new(vehicle),
            raw,
        })
    }

    /// Parses and validates a controller file.
    pub fn from_toml(text: &str, vehicle: &Vehicle, dt_s: f64) -> Result<Self, ControlError> {
        Self::new(RawLqr::from_toml(text)?, vehicle, dt_s)
    }

    /// The hover linearisation `(A, B)` of the module docs: `A` n x n, `B` n x 4, n = 12, or 15 with
    /// the integral states. State order `[e_p, e_v, xi, e_w (, q)]`, input `[dT, tau]`.
    pub fn hover_model(vehicle: &Vehicle, integral: bool) -> (DMatrix<f64>, DMatrix<f64>) {
        let n = if integral { 15 } else { 12 };
        let g = vehicle.gravity;
        let mut a = DMatrix::zeros(n, n);
        let mut b = DMatrix::zeros(n, 4);
        for i in 0..3 {
            a[(i, 3 + i)] = 1.0; // e_p' = e_v
            a[(6 + i, 9 + i)] = 1.0; // xi' = e_w
            b[(9 + i, 1 + i)] = 1.0 / vehicle.inertia[i]; // J e_w' = tau
            if integral {
                a[(12 + i, i)] = 1.0; // q' = e_p
            }
        }
        a[(3, 7)] = g; // e_v,x' = g xi_y
        a[(4, 6)] = -g; // e_v,y' = -g xi_x
        b[(5, 0)] = 1.0 / vehicle.mass_kg; // e_v,z' = dT / m
        // The [aero] rotor drag at hover is linear in the velocity: e_v' gains -d e_v / m.
        let d = FlatModel::of(vehicle).linear_drag;
        for i in 0..3 {
            if d[i] != 0.0 {
                a[(3 + i, 3 + i)] = -d[i] / vehicle.mass_kg;
            }
        }
        (a, b)
    }

    /// The file this controller was built from.
    pub fn raw(&self) -> &RawLqr {
        &self.raw
    }

    /// Whether the flatness feedforward is on.
    pub fn feedforward(&self) -> bool {
        self.raw.feedforward
    }

    /// Whether the integral states are on (LQI).
    pub fn integral(&self) -> bool {
        self.integral
    }

    /// The gain `K` (4 x n, n = 12 or 15; rows `[dT, tau_x, tau_y, tau_z]`, columns
    /// `[e_p, e_v, xi, e_w (, q)]`): the command is `u_ff - K x`.
    pub fn gain(&self) -> &DMatrix<f64> {
        &self.gain
    }
}

impl Controller for Lqr {
    type Reference = FlatOutput;
    type Measurement = StateVector;
    type Command = CascadeCommand;
    type State = LqrState;

    fn init(&self, _x: &StateVector) -> LqrState {
        LqrState::default()
    }

    fn update(&self, s: &mut LqrState, r: &FlatOutput, x: &StateVector) -> CascadeCommand {
        let m = &self.model;
        let rot = rotation_matrix(&block(x, idx::EULER));
        let omega = block(x, idx::OMEGA);
        let heading = attitude_from_thrust(&Vector3::z(), r.yaw);
        let (r_ref, omega_ref, thrust_ff, torque_ff) = if self.raw.feedforward {
            let fs = flat_state(m, r);
            (fs.rotation, fs.omega, fs.thrust, fs.torque)
        } else {
            (heading, Vector3::zeros(), m.mass * m.gravity, Vector3::zeros())
        };

        // The error state.
        let mut e_p = heading.tr_mul(&(block(x, idx::POS) - r.position));
        let norm = e_p.norm();
        if norm > self.position_error_max {
            e_p *= self.position_error_max / norm;
        }
        let e_v = heading.tr_mul(&(block(x, idx::VEL) - r.velocity));
        let e = r_ref.tr_mul(&rot);
        let xi = attitude_error(&rot, &r_ref);
        let rate_sp = e.tr_mul(&omega_ref);
        let e_w = omega - rate_sp;
        let previous = s.integral;
        if self.integral {
            let lim = self.integral_max;
            s.integral = (s.integral + self.dt_s * e_p).map(|q| q.clamp(-lim, lim));
        }

        // u = u_ff - K x, split into the outer (position, velocity, integral) and inner parts.
        let k = &self.k;
        let outer: SVector<f64, 4> = k.fixed_columns::<3>(0) * e_p
            + k.fixed_columns::<3>(3) * e_v
            + k.fixed_columns::<3>(12) * s.integral;
        let inner: SVector<f64, 4> = k.fixed_columns::<3>(6) * xi + k.fixed_columns::<3>(9) * e_w;

        // Tilt limit on the attitude the outer states ask for (module docs).
        let mut outer_tau: Vector3<f64> = outer.fixed_rows::<3>(1).into_owned();
        let xi_sp = -(self.k_xi_inv * outer_tau);
        let horizontal = xi_sp.x.hypot(xi_sp.y);
        let room = (self.tilt_max - r_ref[(2, 2)].clamp(-1.0, 1.0).acos()).max(0.0);
        let horizontal_max = room.sin();
        if horizontal > horizontal_max {
            let scale = horizontal_max / horizontal;
            outer_tau = -(self.k_xi * Vector3::new(scale * xi_sp.x, scale * xi_sp.y, xi_sp.z));
        }

        let thrust = (thrust_ff - outer[0] - inner[0]).max(0.0);
        let torque = torque_ff - outer_tau - inner.fixed_rows::<3>(1);
        let alloc = mix_prioritised(&self.mixer, thrust, &torque);
        if alloc.saturated {
            s.integral = previous;
        }
        CascadeCommand {
            rotor_speeds: alloc.output.speeds,
            clipped: alloc.saturated,
            thrust: alloc.thrust,
            torque: alloc.torque,
            attitude_sp: r_ref,
            rate_sp,
        }
    }
}
