//! Errors of the experiments crate.

use thiserror::Error;

/// Everything that can go wrong in an experiment.
#[derive(Debug, Error)]
pub enum ExperimentError {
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
