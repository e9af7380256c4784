//! The nominal state, its error-state arithmetic and the IMU mechanisation (with a held sample, or
//! with the IMU's delta angle and delta velocity) with its discrete transition Jacobian.
//!
//! Error state (15): `dx = (dp, dv, dtheta, db_a, db_g)` with the true state
//! `p = p^ + dp`, `v = v^ + dv`, `q = q^ (x) Exp(dtheta)` (multiplicative error, a rotation vector
//! in the **body** frame), `b_a = b_a^ + db_a`, `b_g = b_g^ + db_g`.

use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};
use quad_dynamics::sensors::ImuDelta;

/// Dimension of the error state.
pub const ERROR_DIM: usize = 15;

/// A 15-vector of the error state.
pub type ErrorVector = SVector<f64, ERROR_DIM>;

/// A 15 x 15 matrix on the error state (covariance, transition).
pub type ErrorMatrix = SMatrix<f64, ERROR_DIM, ERROR_DIM>;

/// Offsets of the blocks of the error state.
pub mod err {
    /// Position error, world, m.
    pub const POS: usize = 0;
    /// Velocity error, world, m/s.
    pub const VEL: usize = 3;
    /// Attitude error, body-frame rotation vector, rad.
    pub const ATT: usize = 6;
    /// Accelerometer bias error, body, m/s^2.
    pub const BA: usize = 9;
    /// Gyro bias error, body, rad/s.
    pub const BG: usize = 12;
}

/// The nominal (estimated or true) navigation state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nominal {
    /// Position, world ENU, m.
    pub position: Vector3<f64>,
    /// Velocity, world ENU, m/s.
    pub velocity: Vector3<f64>,
    /// Attitude, body FLU to world ENU.
    pub attitude: UnitQuaternion<f64>,
    /// Accelerometer bias, body, m/s^2 (the accelerometer reads specific force + bias).
    pub accel_bias: Vector3<f64>,
    /// Gyro bias, body, rad/s (the gyro reads rate + bias).
    pub gyro_bias: Vector3<f64>,
}

impl Nominal {
    /// `self (+) dx`: the state reached by applying the error `dx` (attitude on the right,
    /// `q Exp(dtheta)`).
    pub fn boxplus(&self, dx: &ErrorVector) -> Nominal {
        Nominal {
            position: self.position + dx.fixed_rows::<3>(err::POS),
            velocity: self.velocity + dx.fixed_rows::<3>(err::VEL),
            attitude: self.attitude * exp_so3(&dx.fixed_rows::<3>(err::ATT).into_owned()),
            accel_bias: self.accel_bias + dx.fixed_rows::<3>(err::BA),
            gyro_bias: self.gyro_bias + dx.fixed_rows::<3>(err::BG),
        }
    }

    /// `self (-) base`: the error `dx` with `self = base (+) dx` (attitude
    /// `Log(q_base^-1 q_self)`, the shortest rotation).
    pub fn boxminus(&self, base: &Nominal) -> ErrorVector {
        let mut dx = ErrorVector::zeros();
        dx.fixed_rows_mut::<3>(err::POS).copy_from(&(self.position - base.position));
        dx.fixed_rows_mut::<3>(err::VEL).copy_from(&(self.velocity - base.velocity));
        dx.fixed_rows_mut::<3>(err::ATT).copy_from(&log_so3(&(base.attitude.inverse() * self.attitude)));
        dx.fixed_rows_mut::<3>(err::BA).copy_from(&(self.accel_bias - base.accel_bias));
        dx.fixed_rows_mut::<3>(err::BG).copy_from(&(self.gyro_bias - base.gyro_bias));
        dx
    }
}

/// The exponential map of SO(3): the unit quaternion of the rotation vector `phi` (exact).
pub fn exp_so3(phi: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*phi)
}

/// The logarithm of SO(3): the rotation vector of `q`, angle in `[0, pi]` (either sign of the
/// quaternion gives the same vector).
pub fn log_so3(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    q.scaled_axis()
}

/// The skew-symmetric matrix `[v]x` with `[v]x w = v x w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    v.cross_matrix()
}

/// The right Jacobian of SO(3), `Jr(phi) = I - (1 - cos a)/a^2 [phi]x + (a - sin a)/a^3 [phi]x^2`,
/// `a = |phi|`, with `Exp(phi + d) ~ Exp(phi) Exp(Jr(phi) d)` (series below `a = 1e-4`).
pub fn right_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let a2 = phi.norm_squared();
    let k = skew(phi);
    let (c1, c2) = if a2 < 1e-8 {
        (0.5 - a2 / 24.0, 1.0 / 6.0 - a2 / 120.0)
    } else {
        let a = a2.sqrt();
        ((1.0 - a.cos()) / a2, (a - a.sin()) / (a2 * a))
    };
    Matrix3::identity() - k * c1 + k * k * c2
}

/// The IMU input of one mechanisation step: the held specific force and angular rate, body, as
/// measured (biases not removed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuInput {
    /// Measured specific force, m/s^2.
    pub specific_force: Vector3<f64>,
    /// Measured angular rate, rad/s.
    pub angular_rate: Vector3<f64>,
}

/// One step of the IMU mechanisation over `dt` with the input held constant:
///
/// ```text
/// a      = R(q) (f - b_a) - g e_z,       omega = w - b_g
/// p(+)   = p + v dt + a dt^2 / 2
/// v(+)   = v + a dt
/// q(+)   = q (x) Exp(omega dt)           (exact for a constant body rate)
/// b(+)   = b
/// ```
/// `R(q)` is held at the start of the step, so the step is exact for a constant world
/// acceleration and a constant body rate, first order in `dt` otherwise.
pub fn mechanise(x: &Nominal, u: &ImuInput, dt: f64, gravity: f64) -> Nominal {
    let omega = u.angular_rate - x.gyro_bias;
    advance(x, u, dt, gravity, &x.attitude.to_rotation_matrix().into_inner(), &exp_so3(&(omega * dt)))
}

/// [`mechanise`] with `R(q)` and `Exp(omega dt)` given.
fn advance(
    x: &Nominal,
    u: &ImuInput,
    dt: f64,
    gravity: f64,
    r: &Matrix3<f64>,
    exp_phi: &UnitQuaternion<f64>,
) -> Nominal {
    let a = r * (u.specific_force - x.accel_bias) - Vector3::new(0.0, 0.0, gravity);
    let mut attitude = x.attitude * exp_phi;
    attitude.renormalize_fast();
    Nominal {
        position: x.position + x.velocity * dt + a * (0.5 * dt * dt),
        velocity: x.velocity + a * dt,
        attitude,
        accel_bias: x.accel_bias,
        gyro_bias: x.gyro_bias,
    }
}

/// [`mechanise`] and its Jacobian ([`StepJacobian`]) in one pass, sharing `R(q)` and
/// `Exp(omega dt)`.
pub fn mechanise_linearised(x: &Nominal, u: &ImuInput, dt: f64, gravity: f64) -> (Nominal, StepJacobian) {
    let r = x.attitude.to_rotation_matrix().into_inner();
    let phi = (u.angular_rate - x.gyro_bias) * dt;
    let exp_phi = exp_so3(&phi);
    let next = advance(x, u, dt, gravity, &r, &exp_phi);
    (next, StepJacobian::held(&r, &(u.specific_force - x.accel_bias), &exp_phi, &phi, dt))
}

/// `Gamma_1(phi) = sum_n [phi]x^n / (n + 1)!`, the left Jacobian of SO(3):
/// `int_0^1 Exp(s phi) ds`, so that a constant body rate `omega` and specific force `f` over `dt`
/// give the delta velocity `Gamma_1(omega dt) f dt`. It is the right Jacobian at `-phi`.
pub fn gamma1(phi: &Vector3<f64>) -> Matrix3<f64> {
    right_jacobian(&-phi)
}

/// `Gamma_2(phi) = sum_n [phi]x^n / (n + 2)!`: `int_0^1 int_0^s Exp(u phi) du ds`, so that a
/// constant body rate and specific force over `dt` move the position by `R Gamma_2(omega dt) f dt^2`
/// (beside `v dt` and gravity's).
pub fn gamma2(phi: &Vector3<f64>) -> Matrix3<f64> {
    let a2 = phi.norm_squared();
    let k = skew(phi);
    let (c2, c3) = if a2 < 1e-6 {
        (1.0 / 6.0 - a2 / 120.0, 1.0 / 24.0 - a2 / 720.0)
    } else {
        let a = a2.sqrt();
        ((a - a.sin()) / (a2 * a), (0.5 * a2 + a.cos() - 1.0) / (a2 * a2))
    };
    Matrix3::identity() * 0.5 + k * c2 + k * k * c3
}

/// One step with the IMU's delta angle and delta velocity over `d.dt` ([`ImuDelta`], biases not
/// removed), exact when the body rate and the specific force are constant over the step:
///
/// ```text
/// phi = dtheta - b_g dt,        dv_c = dv - b_a dt              (the bias-corrected deltas)
/// q(+) = q (x) Exp(phi)
/// v(+) = v + R(q) dv_c - g e_z dt
/// p(+) = p + v dt - g e_z dt^2 / 2 + R(q) Gamma_2(phi) Gamma_1(phi)^-1 dv_c dt
/// ```
/// For a constant body rate `omega` and specific force `f`, `phi = omega dt`,
/// `dv_c = Gamma_1(phi) f dt`, and these are the exact integrals ([`gamma1`], [`gamma2`]); for
/// any motion the attitude and velocity steps are exact integrals of what the IMU integrated.
pub fn mechanise_delta(x: &Nominal, d: &ImuDelta, gravity: f64) -> Nominal {
    mechanise_delta_linearised(x, d, gravity).0
}

/// [`mechanise_delta`] and its Jacobian ([`StepJacobian`]) in one pass (what [`crate::Ekf`]'s
/// predict uses for samples with a delta).
pub fn mechanise_delta_linearised(x: &Nominal, d: &ImuDelta, gravity: f64) -> (Nominal, StepJacobian) {
    let dt = d.dt;
    let r = x.attitude.to_rotation_matrix().into_inner();
    let phi = d.angle - x.gyro_bias * dt;
    let dv = d.velocity - x.accel_bias * dt;
    let exp_phi = exp_so3(&phi);
    let g1_inv = gamma1(&phi).try_inverse().unwrap_or_else(Matrix3::identity);
    let m = gamma2(&phi) * g1_inv;
    let m_dv = m * dv;
    let g = Vector3::new(0.0, 0.0, gravity);
    let mut attitude = x.attitude * exp_phi;
    attitude.renormalize_fast();
    let next = Nominal {
        position: x.position + x.velocity * dt - g * (0.5 * dt * dt) + r * m_dv * dt,
        velocity: x.velocity + r * dv - g * dt,
        attitude,
        accel_bias: x.accel_bias,
        gyro_bias: x.gyro_bias,
    };
    let jac = StepJacobian {
        dt,
        r,
        r_dvx: r * skew(&dv),
        r_m: r * m,
        r_mdvx: r * skew(&m_dv),
        exp_phi: exp_phi.to_rotation_matrix().into_inner(),
        jr: right_jacobian(&phi),
    };
    (next, jac)
}

/// The transition Jacobian of one step by its blocks (see [`transition`]): every block of `F` is
/// the identity or zero except
///
/// ```text
/// F_pv = I dt        F_pθ = -R [M dv]x dt     F_p,ba = -R M dt^2
/// F_vθ = -R [dv]x    F_v,ba = -R dt
/// F_θθ = Exp(phi)^T  F_θ,bg = -Jr(phi) dt
/// ```
/// with `dv` the bias-corrected velocity increment and `phi` the rotation of the step: for a held
/// sample `dv = (f - b_a) dt`, `phi = omega dt` and `M = I / 2`; for a delta sample `M =
/// Gamma_2(phi) Gamma_1(phi)^-1` ([`mechanise_delta`]; its dependence on the gyro bias, a term
/// `F_p,bg = -R [dv]x dt^2 / 12` to first order in `phi`, about 1e-7 at 200 Hz and 8e-7 at
/// 100 Hz, is left out). These 3 x 3 matrices and `dt` carry all of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepJacobian {
    /// Step, s.
    pub dt: f64,
    /// `R(q)` at the start of the step.
    pub r: Matrix3<f64>,
    /// `R [dv]x`.
    pub r_dvx: Matrix3<f64>,
    /// `R M`.
    pub r_m: Matrix3<f64>,
    /// `R [M dv]x`.
    pub r_mdvx: Matrix3<f64>,
    /// `Exp(phi)` as a rotation matrix (`F_θθ` is its transpose).
    pub exp_phi: Matrix3<f64>,
    /// `Jr(phi)` (`F_θ,bg = -Jr dt`; it also carries the gyro noise into the attitude).
    pub jr: Matrix3<f64>,
}

impl StepJacobian {
    /// The blocks of a held-sample step at `x` with input `u` over `dt` ([`mechanise`]).
    pub fn new(x: &Nominal, u: &ImuInput, dt: f64) -> Self {
        let r = x.attitude.to_rotation_matrix().into_inner();
        let phi = (u.angular_rate - x.gyro_bias) * dt;
        Self::held(&r, &(u.specific_force - x.accel_bias), &exp_so3(&phi), &phi, dt)
    }

    /// The blocks of a held-sample step: `f` the bias-corrected specific force, `phi = omega dt`.
    fn held(
        r: &Matrix3<f64>,
        f: &Vector3<f64>,
        exp_phi: &UnitQuaternion<f64>,
        phi: &Vector3<f64>,
        dt: f64,
    ) -> Self {
        let r_dvx = r * skew(f) * dt;
        StepJacobian {
            dt,
            r: *r,
            r_dvx,
            r_m: r * 0.5,
            r_mdvx: r_dvx * 0.5,
            exp_phi: exp_phi.to_rotation_matrix().into_inner(),
            jr: right_jacobian(phi),
        }
    }

    /// The full 15 x 15 matrix.
    pub fn to_matrix(&self) -> ErrorMatrix {
        let dt = self.dt;
        let mut f = ErrorMatrix::identity();
        f.fixed_view_mut::<3, 3>(err::POS, err::VEL).copy_from(&(Matrix3::identity() * dt));
        f.fixed_view_mut::<3, 3>(err::POS, err::ATT).copy_from(&(-self.r_mdvx * dt));
        f.fixed_view_mut::<3, 3>(err::POS, err::BA).copy_from(&(-self.r_m * (dt * dt)));
        f.fixed_view_mut::<3, 3>(err::VEL, err::ATT).copy_from(&(-self.r_dvx));
        f.fixed_view_mut::<3, 3>(err::VEL, err::BA).copy_from(&(-self.r * dt));
        f.fixed_view_mut::<3, 3>(err::ATT, err::ATT).copy_from(&self.exp_phi.transpose());
        f.fixed_view_mut::<3, 3>(err::ATT, err::BG).copy_from(&(-self.jr * dt));
        f
    }
}

/// The exact Jacobian `F = d dx(+) / d dx` of [`mechanise`] at `x` (to first order in the error,
/// every order in `dt`):
///
/// ```text
/// F = I  except   F_pv = I dt
///                 F_pθ = -R [f - b_a]x dt^2 / 2      F_p,ba = -R dt^2 / 2
///                 F_vθ = -R [f - b_a]x dt            F_v,ba = -R dt
///                 F_θθ = Exp(omega dt)^T             F_θ,bg = -Jr(omega dt) dt
/// ```
/// (`F_θθ` and `F_θ,bg` from `Exp(dθ) Exp((omega - db_g) dt) = Exp(omega dt)
/// Exp(Exp(omega dt)^T dθ - Jr(omega dt) dt db_g)` to first order.)
pub fn transition(x: &Nominal, u: &ImuInput, dt: f64) -> ErrorMatrix {
    StepJacobian::new(x, u, dt).to_matrix()
}

/// The Jacobian of [`mechanise_delta`] at `x` (see [`StepJacobian`]).
pub fn transition_delta(x: &Nominal, d: &ImuDelta, gravity: f64) -> ErrorMatrix {
    mechanise_delta_linearised(x, d, gravity).1.to_matrix()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn right_jacobian_first_order() {
        let phi = Vector3::new(0.4, -0.7, 0.2);
        let d = Vector3::new(1e-6, 2e-6, -1.5e-6);
        let lhs = exp_so3(&(phi + d));
        let rhs = exp_so3(&phi) * exp_so3(&(right_jacobian(&phi) * d));
        assert!(log_so3(&(lhs.inverse() * rhs)).norm() < 1e-11);
        assert_relative_eq!(right_jacobian(&Vector3::zeros()), Matrix3::identity());
        let small = Vector3::new(1e-5, 0.0, 0.0);
        assert_relative_eq!(right_jacobian(&small), right_jacobian(&(small * 1.0001)), epsilon = 1e-9);
    }

    #[test]
    fn boxplus_boxminus_inverse() {
        let x = Nominal {
            position: Vector3::new(1.0, 2.0, 3.0),
            velocity: Vector3::new(-1.0, 0.5, 0.0),
            attitude: UnitQuaternion::from_euler_angles(2.9, 0.3, -1.0),
            accel_bias: Vector3::new(0.1, 0.0, -0.1),
            gyro_bias: Vector3::new(0.01, 0.02, 0.03),
        };
        let dx = ErrorVector::from_fn(|i, _| 0.01 * (i as f64 - 7.0));
        assert_relative_eq!(x.boxplus(&dx).boxminus(&x), dx, epsilon = 1e-12);
    }
}
