//! The robustness study (`quadpinn robust`): every controller flown under a list of conditions
//! (sensors and an EKF in the loop, turbulence, model mismatch) times M seeds, plus sweeps of one
//! parameter (turbulence intensity, mass error).
//!
//! A study file (configs/robust.toml, compiled in) is an experiment config (`[trajectory]`,
//! `[sim]`, `[run]`: the baselines, the PINN optimizers and their training) plus `[study]` (seeds,
//! crash limits), a list of `[[condition]]` tables (each a `[conditions]` section with a `name`)
//! and `[[sweep]]` tables (a base condition, a parameter and its values; each value becomes a
//! condition named `SWEEP=VALUE`).
//!
//! The PINN controllers are trained once, on the nominal vehicle in the ideal world, and then flown
//! in every condition without retraining: the paper's claim that the PINN controller is "more
//! adaptive" than model-based ones, tested. Seed `k` of every condition and controller is the
//! flight seed `study.base_seed + k` (common random numbers: the controllers meet the same noise
//! and the same gusts, so their differences are paired).
//!
//! Results go to one directory: `study.toml` (the resolved study), `pinns/OPT.json` (the training
//! row) and `weights/OPT.txt`, and `flights/ID.json` ([`FlightRecord`]), each written atomically;
//! an existing record means a finished flight (checked to be its unit's on resume), so a study
//! stopped at any point continues with `resume`. Flights run in parallel on a rayon pool, each on
//! one thread; flight records hold no wall times, so any `jobs` gives byte-identical flight files. A crash (ground contact, tilt beyond the
//! limit, position error beyond the limit, a non-finite state) is the outcome of a flight, not an
//! error of the program. (The flight records are byte-identical for any `jobs`; the PINN's
//! training record keeps its wall time, and each invocation writes `invocation-T.json` with its
//! git revision, jobs and wall time.)

mod config;
mod run;
mod study;

pub mod report;

pub use config::{ROBUST_TOML, RobustConfig, StudyConfig, SweepConfig, SweepParameter};
pub use run::{PinnRecord, RobustOptions, StudyEvent, load, run_study};
pub use study::{ControllerId, FlightOutcome, FlightRecord, FlightUnit, Study, StudyCondition};

use std::path::PathBuf;

use quad_dynamics::DynamicsError;

use flight::RunError;
use flight::conditions::ConditionsError;

use crate::store::ReadError;

/// What can stop a study (a crashed flight or a diverged training does not: it is a result).
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The study file is not valid TOML or has an unknown key or a wrong type.
    #[error("study file: {0}")]
    Toml(String),
    /// A value out of range.
    #[error("`{name}` = {value} is invalid: expected {expected}")]
    Invalid {
        /// Field.
        name: String,
        /// Value.
        value: String,
        /// Allowed.
        expected: String,
    },
    /// A condition is invalid.
    #[error("condition `{name}`: {source}")]
    Condition {
        /// Its name.
        name: String,
        /// Why.
        source: ConditionsError,
    },
    /// The trajectory, controllers or PINN settings are invalid.
    #[error(transparent)]
    Run(#[from] RunError),
    /// A flight could not be set up.
    #[error(transparent)]
    Dynamics(#[from] DynamicsError),
    /// The directory holds another study.
    #[error("{dir} holds a different study (study.toml differs); use another --out")]
    DifferentStudy {
        /// The directory.
        dir: PathBuf,
    },
    /// Finished flights exist and `resume` was not asked for.
    #[error("{dir} already holds {count} finished flights; pass --resume to keep them and run the rest")]
    WouldOverwrite {
        /// The directory.
        dir: PathBuf,
        /// How many.
        count: usize,
    },
    /// A record does not parse or does not belong to its file name.
    #[error("{file}: {message}")]
    Corrupt {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Reading or writing failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

impl From<ReadError> for StudyError {
    fn from(e: ReadError) -> Self {
        match e {
            ReadError::Io(e) => Self::Io(e),
            ReadError::Corrupt { file, message } => Self::Corrupt { file, message },
        }
    }
}

fn invalid(name: impl Into<String>, value: impl ToString, expected: impl Into<String>) -> StudyError {
    StudyError::Invalid { name: name.into(), value: value.to_string(), expected: expected.into() }
}
