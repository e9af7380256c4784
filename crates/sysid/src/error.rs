//! Errors of the identification: each names the quantity or field at fault.

use thiserror::Error;

/// Everything that can go wrong while extracting signals, fitting or evaluating.
#[derive(Debug, Error)]
pub enum SysIdError {
    /// An option is out of range.
    #[error("invalid option `{field}` = {value}: expected {expected}")]
    InvalidOption {
        /// Name of the option field.
        field: &'static str,
        /// The offending value, as written.
        value: String,
        /// The allowed range.
        expected: &'static str,
    },
    /// Several options are out of range (every one is listed).
    #[error("invalid options:\n{}", .0.iter().map(|e| format!("  - {e}")).collect::<Vec<_>>().join("\n"))]
    InvalidOptions(Vec<SysIdError>),
    /// Too few usable rows for a fit or a metric.
    #[error("too few usable rows for {what}: {rows} (need at least {needed})")]
    TooFewRows {
        /// What was being fitted or computed, e.g. `thrust map` or `airborne rows of B2_circle_slow_rep1`.
        what: String,
        /// Rows available.
        rows: usize,
        /// Rows needed.
        needed: usize,
    },
    /// The least-squares problem is (numerically) singular: the regressors do not excite a parameter.
    #[error("singular least-squares fit for {what}: condition number {condition:.3e} (columns: {columns})")]
    SingularFit {
        /// What was being fitted.
        what: String,
        /// Ratio of the largest to the smallest singular value of the column-scaled design.
        condition: f64,
        /// The column names of the design matrix.
        columns: String,
    },
    /// A signal the chosen option needs is missing from the log (e.g. the IMU specific force).
    #[error("signal `{signal}` is missing from flight `{flight}`")]
    MissingSignal {
        /// The missing signal.
        signal: &'static str,
        /// The flight's name.
        flight: String,
    },
    /// The hybrid model's network is invalid.
    #[error(transparent)]
    Network(#[from] pinn_core::PinnError),
    /// The hybrid model's training met a non-finite gradient.
    #[error("hybrid training {0}")]
    Diverged(fracgrad::Divergence),
    /// A model file that cannot be read (syntax, format, version or structure).
    #[error("model file: {0}")]
    ModelFile(String),
    /// Resampling the log failed.
    #[error(transparent)]
    FlightLog(#[from] flightlog::FlightLogError),
}
