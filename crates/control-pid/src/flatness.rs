//! Differential flatness of the quadcopter: from a reference (position and its derivatives, yaw)
//! to the thrust, attitude, body rates, angular accelerations and torques that fly it exactly.
//!
//! With the vehicle's drag `D_i(v) = k_i |v_i| v_i + d_i v_i`, `m p'' = T b3 - m g e3 - D(p')`, so
//! `F = m (a + g e3) + D(v)`, `T = |F|` and `b3 = F / |F|`. The linear part `d` is the `[aero]`
//! rotor drag at hover, `d = 4 w_hover (k_h, k_h, k_z)`, taken along the world axes: exact for a
//! level vehicle at hover speed, an approximation when it tilts (the plant applies it in the body
//! axes, at each rotor's own speed). The attitude is completed by the yaw
//! `psi` so that the ZYX yaw of the attitude is `psi` (see [`attitude_from_thrust`]). Body rates and their derivatives follow from `omega^ = R^T R'`; they are computed
//! from the local Taylor polynomial of the reference at `t` (value, velocity, acceleration, jerk,
//! snap), differentiated by central differences of step `H` inside it, so a segment boundary
//! at `t` is never straddled. Torques: `tau = J omega' + omega x J omega`.

use nalgebra::{Matrix3, Vector3};

/// The reference and its derivatives at one time (world ENU).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FlatOutput {
    /// Position, m.
    pub position: Vector3<f64>,
    /// Velocity, m/s.
    pub velocity: Vector3<f64>,
    /// Acceleration, m/s^2.
    pub acceleration: Vector3<f64>,
    /// Jerk, m/s^3.
    pub jerk: Vector3<f64>,
    /// Snap, m/s^4.
    pub snap: Vector3<f64>,
    /// Yaw, rad.
    pub yaw: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
    /// Yaw acceleration, rad/s^2.
    pub yaw_accel: f64,
}

/// What flatness needs of the vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlatModel {
    /// Mass, kg.
    pub mass: f64,
    /// Gravity, m/s^2.
    pub gravity: f64,
    /// Quadratic drag coefficients per world axis, N/(m/s)^2 (zero: no drag).
    pub drag: Vector3<f64>,
    /// Linear drag coefficients per world axis, N/(m/s): the rotor drag at hover (zero without
    /// `[aero]`).
    pub linear_drag: Vector3<f64>,
    /// Diagonal inertia, kg m^2.
    pub inertia: Vector3<f64>,
}

impl FlatModel {
    /// The model of a plant's vehicle.
    pub fn of(vehicle: &quad_dynamics::Vehicle) -> Self {
        Self {
            mass: vehicle.mass_kg,
            gravity: vehicle.gravity,
            drag: vehicle.drag_coeff,
            linear_drag: 4.0
                * vehicle.hover_speed()
                * Vector3::new(
                    vehicle.rotor_drag_coeff,
                    vehicle.rotor_drag_coeff,
                    vehicle.induced_drag_coeff,
                ),
            inertia: vehicle.inertia,
        }
    }
}

/// The flat state: what a perfect tracker does at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlatState {
    /// Collective thrust, N.
    pub thrust: f64,
    /// Attitude (body to world).
    pub rotation: Matrix3<f64>,
    /// Body rates, rad/s (body FLU).
    pub omega: Vector3<f64>,
    /// Body angular acceleration, rad/s^2.
    pub omega_dot: Vector3<f64>,
    /// Body torques, N m.
    pub torque: Vector3<f64>,
}

/// Central-difference step inside the local polynomial, s.
const H: f64 = 1e-3;

/// The thrust vector `F = m (a + g e3) + D(v)` of a flat output (quadratic and linear drag).
pub fn thrust_vector(
    model: &FlatModel,
    velocity: &Vector3<f64>,
    acceleration: &Vector3<f64>,
) -> Vector3<f64> {
    let f = model.mass * (acceleration + Vector3::new(0.0, 0.0, model.gravity))
        + model.drag.component_mul(&velocity.abs()).component_mul(velocity);
    // Skipped when zero, so that a vehicle without [aero] keeps its bits (signed zeros included).
    if model.linear_drag == Vector3::zeros() { f } else { f + model.linear_drag.component_mul(velocity) }
}

/// The attitude with body z along `f` and ZYX yaw `yaw`.
///
/// For `R = Rz(psi) Ry(theta) Rx(phi)` the body x axis `(c_theta c_psi, c_theta s_psi, -s_theta)`
/// lies in the vertical plane of heading `psi`, so it is perpendicular to `y_c = (-sin psi, cos psi, 0)`:
/// `b1 = y_c x b3 / |y_c x b3|`, `b2 = b3 x b1`. (The construction from `x_c = (cos psi, sin psi, 0)`,
/// `b2 = b3 x x_c`, common in the literature, gives ZXY yaw instead: its ZYX yaw differs from `psi`
/// when roll and pitch are both non-zero.)
pub fn attitude_from_thrust(f: &Vector3<f64>, yaw: f64) -> Matrix3<f64> {
    let b3 = f.normalize();
    let yc = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
    let b1 = yc.cross(&b3).normalize();
    let b2 = b3.cross(&b1);
    Matrix3::from_columns(&[b1, b2, b3])
}

/// Limits the angle between a thrust vector `f` and the vertical to `atan(tan_tilt)` by shortening
/// its horizontal part, after raising its vertical part to at least `min_z` (N).
pub fn limit_tilt(f: &mut Vector3<f64>, tan_tilt: f64, min_z: f64) {
    f.z = f.z.max(min_z);
    let fh = (f.x * f.x + f.y * f.y).sqrt();
    if fh > f.z * tan_tilt {
        let k = f.z * tan_tilt / fh;
        f.x *= k;
        f.y *= k;
    }
}

/// `vee` of a skew matrix (its antisymmetric part).
pub(crate) fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    0.5 * Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)])
}

/// The flat state of `flat` for `model`.
pub fn flat_state(model: &FlatModel, flat: &FlatOutput) -> FlatState {
    let rot_at = |tau: f64| {
        let v = flat.velocity
            + flat.acceleration * tau
            + flat.jerk * (tau * tau / 2.0)
            + flat.snap * (tau.powi(3) / 6.0);
        let a = flat.acceleration + flat.jerk * tau + flat.snap * (tau * tau / 2.0);
        let yaw = flat.yaw + flat.yaw_rate * tau + flat.yaw_accel * tau * tau / 2.0;
        attitude_from_thrust(&thrust_vector(model, &v, &a), yaw)
    };
    let omega_at = |tau: f64| {
        let r = rot_at(tau);
        vee(&(r.transpose() * (rot_at(tau + H) - rot_at(tau - H)))) / (2.0 * H)
    };
    let f = thrust_vector(model, &flat.velocity, &flat.acceleration);
    let omega = omega_at(0.0);
    let omega_dot = (omega_at(H) - omega_at(-H)) / (2.0 * H);
    let torque = model.inertia.component_mul(&omega_dot) + omega.cross(&model.inertia.component_mul(&omega));
    FlatState { thrust: f.norm(), rotation: rot_at(0.0), omega, omega_dot, torque }
}

#[cfg(test)]
mod tests {
    use super::*;
    use quad_dynamics::rotation::euler_from_rotation;

    fn model() -> FlatModel {
        FlatModel::of(&quad_dynamics::Vehicle::paper())
    }

    #[test]
    fn attitude_has_the_requested_zyx_yaw() {
        for (f, yaw) in [((0.3, -0.4, 1.0), 0.0), ((-0.5, 0.2, 0.8), 0.7), ((0.1, 0.6, 1.2), -2.5)] {
            let f = Vector3::new(f.0, f.1, f.2);
            let r = attitude_from_thrust(&f, yaw);
            let e = euler_from_rotation(&r);
            assert!((e.z - yaw).abs() < 1e-14, "{} vs {yaw}", e.z);
            assert!((r.column(2) - f.normalize()).norm() < 1e-14);
            assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-14 && r.determinant() > 0.0);
        }
    }

    #[test]
    fn hover_is_level_with_weight_thrust() {
        let s = flat_state(&model(), &FlatOutput { yaw: 0.4, ..FlatOutput::default() });
        assert!((s.thrust - 1.2 * 9.81).abs() < 1e-12);
        let e = euler_from_rotation(&s.rotation);
        assert!(e.x.abs() < 1e-14 && e.y.abs() < 1e-14 && (e.z - 0.4).abs() < 1e-14);
        assert!(s.omega.norm() < 1e-12 && s.torque.norm() < 1e-9);
    }

    #[test]
    fn constant_yaw_rate_and_tilt() {
        // Constant horizontal acceleration: b3 is fixed in the world, so the yawing body spins about
        // b3 itself (the world angular velocity is parallel to b3).
        let flat =
            FlatOutput { acceleration: Vector3::new(1.0, 0.0, 0.0), yaw_rate: 0.3, ..FlatOutput::default() };
        let m = FlatModel { drag: Vector3::zeros(), ..model() };
        let s = flat_state(&m, &flat);
        let e = euler_from_rotation(&s.rotation);
        assert!((e.y - (1.0f64 / 9.81).atan()).abs() < 1e-12, "pitch {}", e.y);
        let world = s.rotation * s.omega;
        let b3 = s.rotation.column(2).into_owned();
        assert!(world.cross(&b3).norm() < 1e-6 && world.norm() > 0.29, "{world}");
        assert!(s.omega.x.abs() < 1e-6 && s.omega.y.abs() < 1e-6, "spin about body z only: {}", s.omega);
    }

    #[test]
    fn the_rotor_drag_enters_the_thrust_as_the_plant_feels_it_at_hover() {
        use quad_dynamics::state::{QuadState, idx};
        use quad_dynamics::{Plant, Quadcopter, Wind};
        let mut v = quad_dynamics::Vehicle::paper();
        v.drag_coeff = Vector3::zeros();
        v.rotor_drag_coeff = 1e-4;
        v.induced_drag_coeff = 5e-5;
        let m = FlatModel::of(&v);
        // Level, at hover speed, moving: the plant's acceleration is what flatness must cancel.
        let vel = Vector3::new(1.0, -2.0, 0.5);
        let w = v.hover_speed();
        let x = QuadState { velocity: vel, rotor_speeds: [w; 4], ..QuadState::default() }.to_vector();
        let dx = Quadcopter::new(v.clone()).deriv(0.0, &x, &[w; 4], &Wind::default());
        let drag_accel = Vector3::new(dx[idx::VEL], dx[idx::VEL + 1], dx[idx::VEL + 2]);
        let f = thrust_vector(&m, &vel, &Vector3::zeros());
        // F - m g e3 is the force that cancels the drag: -m times the plant's drag acceleration.
        let cancel = f - Vector3::new(0.0, 0.0, v.mass_kg * v.gravity);
        assert!((cancel + v.mass_kg * drag_accel).norm() < 1e-12, "{cancel} vs {}", -v.mass_kg * drag_accel);
        // Without [aero] nothing changes.
        assert_eq!(model().linear_drag, Vector3::zeros());
    }
}
