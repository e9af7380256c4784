//! What goes into and comes out of an estimator: the initial belief, the estimate the controllers
//! fly on, and the outcome of a correction.

use nalgebra::{SMatrix, UnitQuaternion, Vector3};
use quad_dynamics::StateVector;
use quad_dynamics::rotation::euler_from_rotation;
use quad_dynamics::state::QuadState;

/// The initial belief: the state at `t` that the filter starts from. Its uncertainty comes from
/// the filter's config (the `init_*_sigma` fields).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialBelief {
    /// Time, s.
    pub t: f64,
    /// Position, world ENU, m.
    pub position: Vector3<f64>,
    /// Velocity, world ENU, m/s.
    pub velocity: Vector3<f64>,
    /// Attitude, body FLU to world ENU.
    pub attitude: UnitQuaternion<f64>,
    /// Accelerometer bias, body, m/s^2.
    pub accel_bias: Vector3<f64>,
    /// Gyro bias, body, rad/s.
    pub gyro_bias: Vector3<f64>,
}

impl InitialBelief {
    /// At rest at `position`, level, heading `yaw` (rad), zero biases.
    pub fn at_rest(t: f64, position: Vector3<f64>, yaw: f64) -> Self {
        Self {
            t,
            position,
            velocity: Vector3::zeros(),
            attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            accel_bias: Vector3::zeros(),
            gyro_bias: Vector3::zeros(),
        }
    }

    /// The belief of a plant state vector (position, velocity, ZYX Euler angles) with zero biases.
    pub fn from_state_vector(t: f64, x: &StateVector) -> Self {
        let s = QuadState::from_vector(x);
        Self {
            t,
            position: s.position,
            velocity: s.velocity,
            attitude: UnitQuaternion::from_euler_angles(s.euler.x, s.euler.y, s.euler.z),
            accel_bias: Vector3::zeros(),
            gyro_bias: Vector3::zeros(),
        }
    }
}

/// The estimate at a time: what a controller flies on, with its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Time of the estimate (of the last IMU sample), s.
    pub t: f64,
    /// Position, world ENU, m.
    pub position: Vector3<f64>,
    /// Velocity, world ENU, m/s.
    pub velocity: Vector3<f64>,
    /// Attitude, body FLU to world ENU.
    pub attitude: UnitQuaternion<f64>,
    /// ZYX Euler angles (roll, pitch, yaw) of `attitude`, rad, by
    /// `quad_dynamics::rotation::euler_from_rotation` (pitch in `[-pi/2, pi/2]`, roll and yaw in
    /// `(-pi, pi]`).
    pub euler: Vector3<f64>,
    /// Body rate of the last IMU sample with the estimated gyro bias removed, body FLU, rad/s
    /// (zero before the first IMU sample).
    pub omega: Vector3<f64>,
    /// Estimated accelerometer bias, body, m/s^2.
    pub accel_bias: Vector3<f64>,
    /// Estimated gyro bias, body, rad/s.
    pub gyro_bias: Vector3<f64>,
    /// Covariance of (position, velocity, attitude error as a body-frame rotation vector, body
    /// rate). The rate block is the gyro-bias covariance plus the white noise of one gyro sample
    /// (`N_g^2 / dt` of the last IMU interval), its cross terms those of `-db_g`.
    pub covariance: SMatrix<f64, 12, 12>,
}

impl Estimate {
    /// The plant state vector of the estimate: position, velocity, ZYX Euler angles
    /// ([`Estimate::euler`]) and body rates ([`Estimate::omega`]); the rotor speeds and
    /// accelerations (indices 12..20), which the filter does not estimate, are zero.
    pub fn to_state_vector(&self) -> StateVector {
        plant_state(self.position, self.velocity, self.euler, self.omega)
    }

    /// ZYX Euler angles of an attitude (as in [`Estimate::euler`]).
    pub fn euler_of(attitude: &UnitQuaternion<f64>) -> Vector3<f64> {
        euler_from_rotation(attitude.to_rotation_matrix().matrix())
    }
}

/// What a correction did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Correction {
    /// The fix was applied.
    Accepted {
        /// Normalised innovation squared `r^T S^-1 r` (chi-square with `dim` degrees of freedom
        /// when the filter is consistent).
        nis: f64,
        /// Dimension of the fix (6 motion capture, 6 GNSS, 1 barometer).
        dim: usize,
    },
    /// The innovation gate refused the fix; the state is unchanged.
    Rejected {
        /// Normalised innovation squared.
        nis: f64,
        /// Dimension of the fix.
        dim: usize,
        /// The gate's threshold on the NIS.
        threshold: f64,
    },
    /// The fix held a non-finite number, or its innovation covariance was not positive definite;
    /// the state is unchanged.
    Unusable {
        /// Dimension of the fix.
        dim: usize,
    },
}

impl Correction {
    /// Whether the fix was applied.
    pub fn is_accepted(&self) -> bool {
        matches!(self, Correction::Accepted { .. })
    }

    /// The normalised innovation squared, if it was computed.
    pub fn nis(&self) -> Option<f64> {
        match self {
            Correction::Accepted { nis, .. } | Correction::Rejected { nis, .. } => Some(*nis),
            Correction::Unusable { .. } => None,
        }
    }
}

/// The plant's state vector of an estimate: position, velocity, ZYX Euler angles and body rates;
/// the rotor entries, which the filter does not estimate, zero.
pub(crate) fn plant_state(
    position: Vector3<f64>,
    velocity: Vector3<f64>,
    euler: Vector3<f64>,
    omega: Vector3<f64>,
) -> StateVector {
    QuadState { position, velocity, euler, omega, rotor_speeds: [0.0; 4], rotor_accels: [0.0; 4] }.to_vector()
}
