//! # estimator
//!
//! State estimation for the quadcopter: an error-state extended Kalman filter ([`Ekf`]) that
//! fuses an IMU with motion capture, GNSS, a barometer and a magnetometer (the measurement types
//! of `quad_dynamics::sensors`), behind the [`Estimator`] trait. It knows no controller: it gives
//! an estimate (and `EkfState::state_vector`, the plant's state layout that the controllers read).
//!
//! Frames: world ENU (z up), body FLU, attitude a unit quaternion body -> world, ZYX Euler angles
//! for the plant's state vector. The filter has 15 error states
//! `(dp, dv, dtheta, db_a, db_g)` with a multiplicative, body-frame attitude error
//! `q = q^ Exp(dtheta)` (see [`nominal`] and docs/estimator.md).
//!
//! - [`Estimator`]: `init` from an [`InitialBelief`], `predict` with an IMU sample, `correct`
//!   with a fix (returns a [`Correction`]), `estimate` (an [`Estimate`], whose
//!   [`Estimate::to_state_vector`] is what a controller reads). Parameters immutable after
//!   validation, the running filter in an explicit state value; `predict` and `correct` do not
//!   allocate (fixed-size matrices).
//! - [`EkfConfig`] (serde, `deny_unknown_fields`, units in the names) validated into [`Ekf`];
//!   [`EkfConfig::matched`] takes the noises of a `SensorsConfig`.
//! - [`chi2`]: normal and chi-square quantiles (Wilson–Hilferty) for gates and NEES bounds.
//! - [`covariance`]: the covariance products on the structure of `F`, `Q` and `H` (block
//!   prediction, selection-`H` Joseph update); [`EkfState::state_vector`] is the controller's
//!   state without the covariance of an [`Estimate`].
//!
//! ```
//! use estimator::{Ekf, EkfConfig, Estimator, InitialBelief};
//! use nalgebra::{UnitQuaternion, Vector3};
//! use quad_dynamics::sensors::{ImuSample, Measurement, PoseFix};
//!
//! let ekf = Ekf::new(EkfConfig::default())?;
//! let mut state = ekf.init(&InitialBelief::at_rest(0.0, Vector3::new(0.0, 0.0, 1.0), 0.0));
//! // Hovering: the accelerometer reads +g along body z, the gyro nothing.
//! let hover = |t| ImuSample {
//!     t,
//!     specific_force: Vector3::new(0.0, 0.0, 9.81),
//!     angular_rate: Vector3::zeros(),
//!     delta: None, // a sample made by hand: the filter holds it over the next interval
//! };
//! ekf.predict(&mut state, &hover(0.0)); // the first sample only sets the time
//! ekf.predict(&mut state, &hover(0.005)); // integrates [0, 5 ms) with the first sample
//! let fix = PoseFix {
//!     t: 0.005,
//!     position: Vector3::new(0.01, 0.0, 1.0),
//!     attitude: UnitQuaternion::identity(),
//! };
//! let c = ekf.correct(&mut state, &Measurement::Pose(fix));
//! assert!(c.is_accepted());
//! let est = ekf.estimate(&state);
//! assert!((est.position.x - 0.01).abs() < 1e-4); // mocap is far more certain than the prior
//! let x = est.to_state_vector(); // position, velocity, Euler angles, rates; rotors zero
//! assert_eq!(x[12], 0.0);
//! # Ok::<(), estimator::EstimatorError>(())
//! ```
//!
//! The crate does no IO.

pub mod chi2;
pub mod config;
pub mod covariance;
pub mod ekf;
pub mod error;
pub mod estimate;
pub mod nominal;

pub use config::EkfConfig;
pub use ekf::{Ekf, EkfState};
pub use error::{EstimatorError, FieldError};
pub use estimate::{Correction, Estimate, InitialBelief};
pub use nominal::{ErrorMatrix, ErrorVector, ImuInput, Nominal, StepJacobian};

use quad_dynamics::sensors::{ImuSample, Measurement};

/// A state estimator: parameters in `self` (immutable), the running estimate in [`Self::State`].
pub trait Estimator: Clone + Send {
    /// What changes during a run (estimate, covariance, held IMU sample).
    type State: Clone + Send;

    /// The state of a new run from an initial belief (its uncertainty from the estimator's
    /// parameters).
    fn init(&self, belief: &InitialBelief) -> Self::State;

    /// Propagates the state from its time to `imu.t` with the IMU; the first call only sets the
    /// time. How the interval is integrated is the implementation's to document ([`Ekf`] uses the
    /// sample's delta angle and delta velocity when it has them, else holds the previous sample).
    fn predict(&self, state: &mut Self::State, imu: &ImuSample);

    /// Corrects the state with an aiding fix, at the state's time; returns what was done.
    fn correct(&self, state: &mut Self::State, m: &Measurement) -> Correction;

    /// The current estimate.
    fn estimate(&self, state: &Self::State) -> Estimate;
}
