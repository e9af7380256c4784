//! Errors of the flight crate: of a run's set-up (its `[run]` section, controllers, trajectory and
//! conditions) and of rotor-command replay.

use control_pid::{ControlError, ControllerKind};
use thiserror::Error;

use crate::conditions::ConditionsError;
use crate::trajectory::TrajectoryError;

/// What can go wrong replaying rotor commands: the CSV, the plant, the output.
#[derive(Debug, Error)]
pub enum ReplayError {
    /// A CSV input is malformed; `line` is 1-based, as an editor shows it.
    #[error("{file}, line {line}: {message}")]
    Csv {
        /// The file (or the name given to the text).
        file: String,
        /// 1-based line number.
        line: u64,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// An error of the plant or its parameters.
    #[error(transparent)]
    Dynamics(#[from] quad_dynamics::DynamicsError),
    /// Writing output failed.
    #[error("writing output: {0}")]
    Io(#[from] std::io::Error),
}

/// Errors before or during a run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A controller name that is neither bundled nor a readable `.toml` file.
    #[error("controller `{name}` is not a bundled file ({known}) nor a readable .toml path")]
    UnknownController {
        /// The name given.
        name: String,
        /// The bundled names.
        known: String,
    },
    /// A controller file is invalid.
    #[error("controller `{name}`: {source}")]
    Controller {
        /// Its name.
        name: String,
        /// Why.
        source: ControlError,
    },
    /// The PINN controller's cascade file is of another kind.
    #[error(
        "controller `{name}` is a `{}` controller: the PINN controller closes a cascade (a PID, FOPID or PID+FF file)", kind.as_str()
    )]
    NotACascade {
        /// Its name.
        name: String,
        /// Its kind.
        kind: ControllerKind,
    },
    /// The trajectory is invalid.
    #[error(transparent)]
    Trajectory(#[from] TrajectoryError),
    /// The `[sim]` rates are valid but too fine for a flight as long as the trajectory.
    #[error(
        "the trajectory lasts {duration_s} s (set by its [trajectory] fields), too long a flight for [sim]: {source}"
    )]
    FlightTooLong {
        /// The trajectory's length, s.
        duration_s: f64,
        /// The limit it breaks.
        source: quad_dynamics::DynamicsError,
    },
    /// A `[run]` value is out of range.
    #[error("`run.{name}` = {value} is invalid: expected {expected}")]
    InvalidRun {
        /// Field.
        name: &'static str,
        /// Value.
        value: String,
        /// Allowed.
        expected: String,
    },
    /// The network could not be built.
    #[error(transparent)]
    Pinn(#[from] pinn_core::PinnError),
    /// A baseline flight failed.
    #[error(transparent)]
    Dynamics(#[from] quad_dynamics::DynamicsError),
    /// An optimizer's settings are out of range.
    #[error(transparent)]
    Optimizer(#[from] fracgrad::FracError),
    /// A trained network's weights do not load.
    #[error("weights: {0}")]
    Weights(#[from] pinn_core::weights::WeightsError),
    /// The `[conditions]` section is invalid.
    #[error("[conditions]: {0}")]
    Conditions(#[from] ConditionsError),
}
