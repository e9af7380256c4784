//! The nominal state, its error-state arithmetic and the IMU mechanisation with its exact
//! discrete transition Jacobian.
//!
//! Error state (15): `dx = (dp, dv, dtheta, db_a, db_g)` with the true state
//! `p = p^ + dp`, `v = v^ + dv`, `q = q^ (x) Exp(dtheta)` (multiplicative error, a rotation vector
//! in the **body** frame), `b_a = b_a^ + db_a`, `b_g = b_g^ + db_g`.

use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};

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
/// `Exp(omega dt)` (what [`crate::Ekf`]'s predict uses).
pub fn mechanise_linearised(x: &Nominal, u: &ImuInput, dt: f64, gravity: f64) -> (Nominal, StepJacobian) {
    let r = x.attitude.to_rotation_matrix().into_inner();
    let phi = (u.angular_rate - x.gyro_bias) * dt;
    let exp_phi = exp_so3(&phi);
    let next = advance(x, u, dt, gravity, &r, &exp_phi);
    let jac = StepJacobian {
        dt,
        r_fx: r * skew(&(u.specific_force - x.accel_bias)),
        r,
        exp_phi: exp_phi.to_rotation_matrix().into_inner(),
        jr: right_jacobian(&phi),
    };
    (next, jac)
}

/// The transition Jacobian of one step by its blocks (see [`transition`]): every block of `F` is
/// the identity or zero except
///
/// ```text
/// F_pv = I dt    F_pθ = F_vθ dt / 2    F_p,ba = F_v,ba dt / 2
/// F_vθ = -R [f - b_a]x dt              F_v,ba = -R dt
/// F_θθ = Exp(omega dt)^T               F_θ,bg = -Jr(omega dt) dt
/// ```
/// so these five 3 x 3 matrices and `dt` carry all of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepJacobian {
    /// Step, s.
    pub dt: f64,
    /// `R(q)` at the start of the step.
    pub r: Matrix3<f64>,
    /// `R(q) [f - b_a]x`.
    pub r_fx: Matrix3<f64>,
    /// `Exp(omega dt)` as a rotation matrix (`F_θθ` is its transpose).
    pub exp_phi: Matrix3<f64>,
    /// `Jr(omega dt)` (`F_θ,bg = -Jr dt`; it also carries the gyro noise into the attitude).
    pub jr: Matrix3<f64>,
}

impl StepJacobian {
    /// The blocks of the step at `x` with input `u` over `dt`.
    pub fn new(x: &Nominal, u: &ImuInput, dt: f64) -> Self {
        let r = x.attitude.to_rotation_matrix().into_inner();
        let phi = (u.angular_rate - x.gyro_bias) * dt;
        StepJacobian {
            dt,
            r_fx: r * skew(&(u.specific_force - x.accel_bias)),
            r,
            exp_phi: exp_so3(&phi).to_rotation_matrix().into_inner(),
            jr: right_jacobian(&phi),
        }
    }

    /// The full 15 x 15 matrix.
    pub fn to_matrix(&self) -> ErrorMatrix {
        let dt = self.dt;
        let h = 0.5 * dt * dt;
        let mut f = ErrorMatrix::identity();
        f.fixed_view_mut::<3, 3>(err::POS, err::VEL).copy_from(&(Matrix3::identity() * dt));
        f.fixed_view_mut::<3, 3>(err::POS, err::ATT).copy_from(&(-self.r_fx * h));
        f.fixed_view_mut::<3, 3>(err::POS, err::BA).copy_from(&(-self.r * h));
        f.fixed_view_mut::<3, 3>(err::VEL, err::ATT).copy_from(&(-self.r_fx * dt));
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
