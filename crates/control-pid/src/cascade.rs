//! The quadcopter control cascade in the style of the reference simulator (Quadcopter_SimCon):
//!
//! ```text
//! position P  ->  velocity PID (+ velocity reference)  ->  thrust vector  ->  desired attitude
//!   (tilt limit)  ->  attitude P  ->  body-rate PID  ->  mixer  ->  rotor speed commands
//! ```
//! - position: `v_sp = Kp_p (p_ref - p) + v_ref`, limited in horizontal norm and vertically;
//! - velocity (per world axis, PID or FoPid, output in N): `F = PID(v_sp - v) + m g e3 [+ F_ff]`;
//! - tilt limit: the angle between `F` and `e3` is capped by shortening the horizontal part;
//!   `b3_d = F / |F|`, yaw from the reference, `R_d` as in [`crate::flatness`];
//!   collective thrust `T = F . R e3` (the part along the current body z);
//! - attitude P on `e_R = vee(R_d^T R - R^T R_d) / 2` (Lee, Leok, McClamroch 2010):
//!   `omega_sp = -Kp_att e_R [+ R^T R_d omega_ff]`, limited per axis;
//! - body rate (per axis, PID or FoPid, output in N m): `tau = PID(omega_sp - omega) [+ tau_ff]`;
//! - the mixer turns `(T, tau)` into rotor speeds, clamped to the limits (clipping reported).
//!
//! `[...]` terms are the PID+FF variant: the differential-flatness feedforward of the reference,
//! `F_ff = m a_ref + D(v_ref)` and `omega_ff`, `tau_ff` from [`crate::flatness::flat_state`]. Without
//! them this is the paper's "PID" (the reference simulator's stock cascade adds `m a_ref` in its
//! velocity loop: that is feedforward, so it is off here).

use nalgebra::{Matrix3, Vector3, Vector4};
use quad_dynamics::rotation::rotation_matrix;
use quad_dynamics::state::{StateVector, block, idx};
use quad_dynamics::{Mixer, Vehicle};
use serde::{Deserialize, Serialize};

use crate::controller::{Controller, ControllerKind, LoopController, LoopState, Setpoint};
use crate::error::{Checks, ControlError};
use crate::flatness::{FlatModel, FlatOutput, attitude_from_thrust, flat_state, limit_tilt, thrust_vector};
use crate::fopid::{FoPid, FoPidConfig};
use crate::pid::{AntiWindup, Pid, PidConfig};

/// Which scalar controller a loop uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LoopKind {
    /// Integer-order PID.
    Pid,
    /// Fractional-order PID.
    Fopid,
}

fn clamping() -> AntiWindup {
    AntiWindup::Clamping
}

/// A three-axis loop as written in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct RawLoop {
    pub kind: LoopKind,
    pub kp: [f64; 3],
    #[serde(default)]
    pub ki: [f64; 3],
    #[serde(default)]
    pub kd: [f64; 3],
    #[serde(default)]
    pub derivative_filter_s: f64,
    #[serde(default = "clamping")]
    pub anti_windup: AntiWindup,
    /// Symmetric output limit per axis (none: unlimited).
    #[serde(default)]
    pub output_limit: Option<[f64; 3]>,
    /// FoPid only: integral orders.
    #[serde(default)]
    pub lambda: Option<[f64; 3]>,
    /// FoPid only: derivative orders.
    #[serde(default)]
    pub mu: Option<[f64; 3]>,
    /// FoPid only: memory, s.
    #[serde(default)]
    pub memory_s: Option<f64>,
}

/// A proportional stage as written in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct RawGain {
    pub kp: [f64; 3],
}

/// The limits as written in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct RawLimits {
    pub velocity_xy_m_s: f64,
    pub velocity_z_m_s: f64,
    pub tilt_deg: f64,
    pub rate_deg_s: [f64; 3],
}

/// A controller file (configs/controllers/*.toml) as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct RawCascade {
    /// The file's kind (`"cascade"`, the default when absent).
    #[serde(default, skip_serializing_if = "ControllerKind::is_cascade")]
    pub controller: ControllerKind,
    #[serde(default)]
    pub name: String,
    /// Where the numbers came from (the reference simulator, a tuning run and its command).
    #[serde(default)]
    pub provenance: String,
    /// PID+FF: add the flatness feedforward of the reference.
    #[serde(default)]
    pub feedforward: bool,
    pub position: RawGain,
    pub velocity: RawLoop,
    pub attitude: RawGain,
    pub rate: RawLoop,
    pub limits: RawLimits,
}

/// The reference simulator's starting gains without acceleration feedforward (the paper's "PID").
pub const REFERENCE_PID_TOML: &str = include_str!("../../../configs/controllers/pid-reference.toml");

impl RawCascade {
    /// Parses TOML text.
    pub fn from_toml(text: &str) -> Result<Self, ControlError> {
        Ok(toml::from_str(text)?)
    }
}

fn check_loop(c: &mut Checks, name: &str, l: &RawLoop) {
    for (field, arr) in [("kp", &l.kp), ("ki", &l.ki), ("kd", &l.kd)] {
        for (i, v) in arr.iter().enumerate() {
            c.non_negative(&format!("{name}.{field}[{i}]"), *v);
        }
    }
    c.non_negative(&format!("{name}.derivative_filter_s"), l.derivative_filter_s);
    if let AntiWindup::BackCalculation { tracking_time_s } = l.anti_windup {
        c.positive(&format!("{name}.anti_windup.tracking_time_s"), tracking_time_s);
    }
    if let Some(lim) = l.output_limit {
        for (i, v) in lim.iter().enumerate() {
            c.check(
                *v > 0.0 && !v.is_nan(),
                &format!("{name}.output_limit[{i}]"),
                v,
                "> 0 (the output is limited to +-limit)",
            );
        }
    }
    let fractional = l.kind == LoopKind::Fopid;
    for (field, val) in [("lambda", &l.lambda), ("mu", &l.mu)] {
        match (fractional, val) {
            (true, Some(a)) => {
                for (i, v) in a.iter().enumerate() {
                    c.check(
                        v.is_finite() && *v > 0.0 && *v < 2.0,
                        &format!("{name}.{field}[{i}]"),
                        v,
                        format!("0 < {field} < 2"),
                    );
                }
            }
            (true, None) => c.check(
                false,
                &format!("{name}.{field}"),
                "missing",
                "three orders in (0, 2) for kind = \"fopid\"",
            ),
            (false, Some(_)) => {
                c.check(false, &format!("{name}.{field}"), "set", "only with kind = \"fopid\"")
            }
            (false, None) => {}
        }
    }
    match (fractional, l.memory_s) {
        (true, Some(m)) => c.positive(&format!("{name}.memory_s"), m),
        (true, None) => {
            c.check(false, &format!("{name}.memory_s"), "missing", "a memory in s > 0 for kind = \"fopid\"")
        }
        (false, Some(_)) => c.check(false, &format!("{name}.memory_s"), "set", "only with kind = \"fopid\""),
        (false, None) => {}
    }
}

fn build_loop(name: &str, l: &RawLoop, dt_s: f64) -> Result<[LoopController; 3], ControlError> {
    let mut out = Vec::with_capacity(3);
    for i in 0..3 {
        let lim = l.output_limit.map_or(f64::INFINITY, |v| v[i]);
        let pid = PidConfig {
            kp: l.kp[i],
            ki: l.ki[i],
            kd: l.kd[i],
            derivative_filter_s: l.derivative_filter_s,
            dt_s,
            output_min: -lim,
            output_max: lim,
            anti_windup: l.anti_windup,
        };
        let prefix = format!("{name}[{i}].");
        out.push(match l.kind {
            LoopKind::Pid => LoopController::Pid(Pid::with_prefix(pid, &prefix)?),
            LoopKind::Fopid => LoopController::FoPid(FoPid::with_prefix(
                FoPidConfig {
                    pid,
                    lambda: l.lambda.expect("checked")[i],
                    mu: l.mu.expect("checked")[i],
                    memory_s: l.memory_s.expect("checked"),
                },
                &prefix,
            )?),
        });
    }
    Ok(out.try_into().expect("three loops"))
}

/// The validated cascade for one vehicle and tick rate.
#[derive(Debug, Clone, PartialEq)]
pub struct Cascade {
    raw: RawCascade,
    dt_s: f64,
    kp_pos: Vector3<f64>,
    velocity: [LoopController; 3],
    kp_att: Vector3<f64>,
    rate: [LoopController; 3],
    v_xy_max: f64,
    v_z_max: f64,
    tan_tilt: f64,
    rate_max: Vector3<f64>,
    model: FlatModel,
    mixer: Mixer,
}

/// The cascade's history: the six loops.
#[derive(Debug, Clone, PartialEq)]
pub struct CascadeState {
    /// Velocity loops x, y, z.
    pub velocity: [LoopState; 3],
    /// Rate loops p, q, r.
    pub rate: [LoopState; 3],
}

/// A model feedforward for the cascade: the force beyond gravity compensation for the velocity
/// loops (world, N), the body rates the planned attitude turns at (rad/s) and the body torques
/// (N m). PID+FF computes it from differential flatness ([`Cascade::flatness_feedforward`]); the
/// PINN controller from its network.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Feedforward {
    /// Force added to the velocity loops' output, world ENU, N (without `m g`).
    pub force: Vector3<f64>,
    /// Body rates of the planned attitude, rad/s.
    pub omega: Vector3<f64>,
    /// Body torques, N m.
    pub torque: Vector3<f64>,
}

/// What the cascade commands at one tick, and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CascadeCommand {
    /// Rotor speed commands, rad/s.
    pub rotor_speeds: [f64; 4],
    /// Whether the command is saturated: the mixer clamped a rotor (the cascade), or the
    /// prioritised allocation changed the asked wrench ([`crate::mix_prioritised`]: the SE(3) and
    /// LQR controllers), yaw scaled down included.
    pub clipped: bool,
    /// Collective thrust asked of the mixer, N.
    pub thrust: f64,
    /// Body torques asked of the mixer, N m.
    pub torque: Vector3<f64>,
    /// Desired attitude.
    pub attitude_sp: Matrix3<f64>,
    /// Body-rate setpoint, rad/s.
    pub rate_sp: Vector3<f64>,
}

impl Cascade {
    /// Validates a controller file for `vehicle` at tick period `dt_s`, reporting every invalid field.
    pub fn new(raw: RawCascade, vehicle: &Vehicle, dt_s: f64) -> Result<Self, ControlError> {
        let mut c = Checks::default();
        c.positive("dt_s", dt_s);
        for (i, v) in raw.position.kp.iter().enumerate() {
            c.non_negative(&format!("position.kp[{i}]"), *v);
        }
        for (i, v) in raw.attitude.kp.iter().enumerate() {
            c.non_negative(&format!("attitude.kp[{i}]"), *v);
        }
        check_loop(&mut c, "velocity", &raw.velocity);
        check_loop(&mut c, "rate", &raw.rate);
        let l = &raw.limits;
        c.positive("limits.velocity_xy_m_s", l.velocity_xy_m_s);
        c.positive("limits.velocity_z_m_s", l.velocity_z_m_s);
        c.check(l.tilt_deg > 0.0 && l.tilt_deg < 90.0, "limits.tilt_deg", l.tilt_deg, "0 < tilt_deg < 90");
        for (i, v) in l.rate_deg_s.iter().enumerate() {
            c.positive(&format!("limits.rate_deg_s[{i}]"), *v);
        }
        c.finish()?;
        Ok(Self {
            dt_s,
            kp_pos: raw.position.kp.into(),
            velocity: build_loop("velocity", &raw.velocity, dt_s)?,
            kp_att: raw.attitude.kp.into(),
            rate: build_loop("rate", &raw.rate, dt_s)?,
            v_xy_max: l.velocity_xy_m_s,
            v_z_max: l.velocity_z_m_s,
            tan_tilt: l.tilt_deg.to_radians().tan(),
            rate_max: Vector3::from(l.rate_deg_s).map(f64::to_radians),
            model: FlatModel::of(vehicle),
            mixer: Mixer::new(vehicle),
            raw,
        })
    }

    /// Parses and validates a controller file.
    pub fn from_toml(text: &str, vehicle: &Vehicle, dt_s: f64) -> Result<Self, ControlError> {
        Self::new(RawCascade::from_toml(text)?, vehicle, dt_s)
    }

    /// The file this cascade was built from.
    pub fn raw(&self) -> &RawCascade {
        &self.raw
    }

    /// Tick period, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Whether the flatness feedforward is on (PID+FF).
    pub fn feedforward(&self) -> bool {
        self.raw.feedforward
    }
}

impl Controller for Cascade {
    type Reference = FlatOutput;
    type Measurement = StateVector;
    type Command = CascadeCommand;
    type State = CascadeState;

    fn init(&self, x: &StateVector) -> CascadeState {
        let v = block(x, idx::VEL);
        let w = block(x, idx::OMEGA);
        CascadeState {
            velocity: std::array::from_fn(|i| self.velocity[i].init(&v[i])),
            rate: std::array::from_fn(|i| self.rate[i].init(&w[i])),
        }
    }

    fn update(&self, s: &mut CascadeState, r: &FlatOutput, x: &StateVector) -> CascadeCommand {
        let ff = self.raw.feedforward.then(|| self.flatness_feedforward(r));
        self.update_with(s, r, ff.as_ref(), x)
    }
}

impl Cascade {
    /// The flatness feedforward of a reference (what PID+FF adds).
    pub fn flatness_feedforward(&self, r: &FlatOutput) -> Feedforward {
        let m = &self.model;
        let fs = flat_state(m, r);
        Feedforward {
            force: thrust_vector(m, &r.velocity, &r.acceleration)
                - Vector3::new(0.0, 0.0, m.mass * m.gravity),
            omega: fs.omega,
            torque: fs.torque,
        }
    }

    /// One tick with an explicit feedforward (`None`: pure feedback). The position and velocity
    /// references and the yaw come from `r`; its higher derivatives are not used here.
    pub fn update_with(
        &self,
        s: &mut CascadeState,
        r: &FlatOutput,
        ff: Option<&Feedforward>,
        x: &StateVector,
    ) -> CascadeCommand {
        let (p, v) = (block(x, idx::POS), block(x, idx::VEL));
        let omega = block(x, idx::OMEGA);
        let rot = rotation_matrix(&block(x, idx::EULER));
        let m = &self.model;

        // Position P with the velocity reference as feedforward, then the velocity limits.
        let mut v_sp = self.kp_pos.component_mul(&(r.position - p)) + r.velocity;
        let h = (v_sp.x * v_sp.x + v_sp.y * v_sp.y).sqrt();
        if h > self.v_xy_max {
            v_sp.x *= self.v_xy_max / h;
            v_sp.y *= self.v_xy_max / h;
        }
        v_sp.z = v_sp.z.clamp(-self.v_z_max, self.v_z_max);

        // Velocity loops (N), gravity compensation and the feedforward force.
        let ff_force = ff.map_or(Vector3::zeros(), |f| f.force);
        let mut f = Vector3::zeros();
        for i in 0..3 {
            f[i] = self.velocity[i].update(
                &mut s.velocity[i],
                &Setpoint { value: v_sp[i], feedforward: ff_force[i] },
                &v[i],
            );
        }
        f.z += m.mass * m.gravity;

        // Tilt limit: shorten the horizontal part so that the angle to e3 stays below the limit.
        limit_tilt(&mut f, self.tan_tilt, 1e-3 * m.mass * m.gravity);
        let r_d = attitude_from_thrust(&f, r.yaw);
        let thrust = f.dot(&rot.column(2)).max(0.0);

        // Attitude P on the rotation error, plus the feedforward rates.
        let e = rot.transpose() * r_d;
        let e_r = 0.5 * Vector3::new(e[(1, 2)] - e[(2, 1)], e[(2, 0)] - e[(0, 2)], e[(0, 1)] - e[(1, 0)]);
        let mut w_sp = -self.kp_att.component_mul(&e_r);
        if let Some(f) = ff {
            w_sp += e * f.omega;
        }
        let w_sp = w_sp.zip_map(&self.rate_max, |w, lim| w.clamp(-lim, lim));

        // Rate loops (N m), plus the feedforward torques.
        let tau_ff = ff.map_or(Vector3::zeros(), |f| f.torque);
        let mut tau = Vector3::zeros();
        for i in 0..3 {
            tau[i] = self.rate[i].update(
                &mut s.rate[i],
                &Setpoint { value: w_sp[i], feedforward: tau_ff[i] },
                &omega[i],
            );
        }
        let out = self.mixer.mix(&Vector4::new(thrust, tau.x, tau.y, tau.z));
        CascadeCommand {
            rotor_speeds: out.speeds,
            clipped: out.any_clipped(),
            thrust,
            torque: tau,
            attitude_sp: r_d,
            rate_sp: w_sp,
        }
    }
}
