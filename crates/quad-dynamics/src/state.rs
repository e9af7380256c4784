//! The plant state vector and named views of it.
//!
//! Layout of the 20 components (SI units):
//! | index | quantity | frame |
//! | --- | --- | --- |
//! | 0..3 | position x, y, z (m) | world ENU |
//! | 3..6 | velocity (m/s) | world ENU |
//! | 6..9 | ZYX Euler angles phi, theta, psi (rad) | |
//! | 9..12 | body rates p, q, r (rad/s) | body FLU |
//! | 12..16 | rotor speeds w1..w4 (rad/s) | |
//! | 16..20 | rotor accelerations (rad/s^2, second-order motors only) | |

use nalgebra::{SVector, Vector3};

/// Number of state components.
pub const STATE_DIM: usize = 20;

/// The flat state vector the integrators advance.
pub type StateVector = SVector<f64, STATE_DIM>;

/// Offsets of the blocks in [`StateVector`].
pub mod idx {
    /// Position block.
    pub const POS: usize = 0;
    /// Velocity block.
    pub const VEL: usize = 3;
    /// Euler-angle block.
    pub const EULER: usize = 6;
    /// Body-rate block.
    pub const OMEGA: usize = 9;
    /// Rotor-speed block.
    pub const ROTOR: usize = 12;
    /// Rotor-acceleration block.
    pub const ROTOR_RATE: usize = 16;
}

/// The state with named parts, for building and reading a [`StateVector`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct QuadState {
    /// Position, world ENU, m.
    pub position: Vector3<f64>,
    /// Velocity, world ENU, m/s.
    pub velocity: Vector3<f64>,
    /// ZYX Euler angles (roll, pitch, yaw), rad.
    pub euler: Vector3<f64>,
    /// Body rates (p, q, r), body FLU, rad/s.
    pub omega: Vector3<f64>,
    /// Rotor speeds, rad/s.
    pub rotor_speeds: [f64; 4],
    /// Rotor accelerations, rad/s^2.
    pub rotor_accels: [f64; 4],
}

impl QuadState {
    /// At rest at `position`, level, every rotor at `rotor_speed` (for example the hover speed).
    pub fn at_rest(position: Vector3<f64>, rotor_speed: f64) -> Self {
        Self { position, rotor_speeds: [rotor_speed; 4], ..Self::default() }
    }

    /// The flat vector.
    pub fn to_vector(&self) -> StateVector {
        let mut x = StateVector::zeros();
        x.fixed_rows_mut::<3>(idx::POS).copy_from(&self.position);
        x.fixed_rows_mut::<3>(idx::VEL).copy_from(&self.velocity);
        x.fixed_rows_mut::<3>(idx::EULER).copy_from(&self.euler);
        x.fixed_rows_mut::<3>(idx::OMEGA).copy_from(&self.omega);
        for i in 0..4 {
            x[idx::ROTOR + i] = self.rotor_speeds[i];
            x[idx::ROTOR_RATE + i] = self.rotor_accels[i];
        }
        x
    }

    /// Reads the named parts of a flat vector.
    pub fn from_vector(x: &StateVector) -> Self {
        Self {
            position: block(x, idx::POS),
            velocity: block(x, idx::VEL),
            euler: block(x, idx::EULER),
            omega: block(x, idx::OMEGA),
            rotor_speeds: std::array::from_fn(|i| x[idx::ROTOR + i]),
            rotor_accels: std::array::from_fn(|i| x[idx::ROTOR_RATE + i]),
        }
    }
}

/// The 3-vector block of `x` starting at `offset` (one of [`idx`]).
pub fn block(x: &StateVector, offset: usize) -> Vector3<f64> {
    x.fixed_rows::<3>(offset).into_owned()
}
