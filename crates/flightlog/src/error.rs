//! Errors of the flight-log crate: every one names the file line (1-based, the header is line 1),
//! the column or option field, and what was expected.

use thiserror::Error;

use crate::Format;

/// One invalid option field: name, value and the allowed range.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldError {
    /// Name of the field, for example `gap_factor` or `rate_hz`.
    pub name: String,
    /// The offending value, as written.
    pub value: String,
    /// The allowed range, for example `a finite number > 1`.
    pub expected: String,
}

impl std::fmt::Display for FieldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}` = {} is invalid: expected {}", self.name, self.value, self.expected)
    }
}

/// Everything that can go wrong while reading, resampling or writing a log.
#[derive(Debug, Error)]
pub enum FlightLogError {
    /// Options out of range (every invalid one is listed).
    #[error("invalid options:\n{}", list(.0))]
    InvalidOptions(Vec<FieldError>),
    /// The text is not well-formed CSV (for example a row with the wrong number of fields, or
    /// invalid UTF-8); the message of the `csv` crate names the record and line.
    #[error(transparent)]
    Csv(#[from] csv::Error),
    /// Writing failed.
    #[error("writing the log failed: {0}")]
    Io(#[from] std::io::Error),
    /// The header lacks columns of the expected format.
    #[error(
        "line 1: the header lacks {} column(s) of the {expected} format ({}): {}",
        missing.len(),
        if *requested { "as requested" } else { "the closest match" },
        missing.join(", ")
    )]
    MissingColumns {
        /// The format the header was checked against.
        expected: Format,
        /// True if the format was given in the options, false if detected as the closest match.
        requested: bool,
        /// Every missing column, in the format's order.
        missing: Vec<String>,
    },
    /// A column that the reader needs appears more than once in the header.
    #[error("line 1: column `{name}` appears more than once in the header")]
    DuplicateColumn {
        /// The repeated column name.
        name: String,
    },
    /// A field does not parse as a number.
    #[error("line {line}, column `{column}`: cannot parse {text:?} as a number")]
    BadValue {
        /// File line (1-based, header = 1).
        line: u64,
        /// Column name.
        column: String,
        /// The field as written.
        text: String,
    },
    /// A field parses but is NaN or infinite.
    #[error("line {line}, column `{column}`: {value} is not a finite number")]
    NonFinite {
        /// File line (1-based, header = 1).
        line: u64,
        /// Column name.
        column: String,
        /// The parsed value.
        value: f64,
    },
    /// The attitude quaternion of a row is far from unit norm.
    #[error("line {line}: the attitude quaternion has norm {norm}, expected 1 ± {tolerance}")]
    QuaternionNorm {
        /// File line (1-based, header = 1).
        line: u64,
        /// Its Euclidean norm.
        norm: f64,
        /// The allowed deviation from 1 (`ReadOptions::quat_norm_tol`).
        tolerance: f64,
    },
    /// The time column does not strictly increase.
    #[error(
        "line {line}: t = {t_s} s is not after t = {prev_t_s} s of line {prev_line} (times must strictly increase)"
    )]
    TimeNotIncreasing {
        /// File line of the offending row.
        line: u64,
        /// Its time, as in the file (s).
        t_s: f64,
        /// File line of the previous row.
        prev_line: u64,
        /// The previous row's time, as in the file (s).
        prev_t_s: f64,
    },
    /// Fewer data rows than `ReadOptions::min_rows`.
    #[error("too few data rows: {rows}, expected at least {min_rows}")]
    TooFewRows {
        /// Data rows read.
        rows: usize,
        /// The minimum.
        min_rows: usize,
    },
    /// A time step exceeds `ReadOptions::max_gap_s`.
    #[error(
        "line {line}: a time step of {duration_s} s (after t = {t_s} s from the first row) exceeds max_gap_s = {max_gap_s} s"
    )]
    GapTooLong {
        /// File line of the first row after the step.
        line: u64,
        /// Time of the row before the step, s from the first row.
        t_s: f64,
        /// Length of the step, s.
        duration_s: f64,
        /// The limit, s.
        max_gap_s: f64,
    },
    /// The resampling grid would hold more samples than allowed.
    #[error(
        "`rate_hz` = {rate_hz} gives {samples} samples over {duration_s} s, more than max_samples = {max_samples}: expected rate_hz <= {max_rate_hz}"
    )]
    TooManySamples {
        /// The requested rate, Hz.
        rate_hz: f64,
        /// Samples the grid would have.
        samples: f64,
        /// Duration of the log, s.
        duration_s: f64,
        /// The limit (`ResampleOptions::max_samples`).
        max_samples: usize,
        /// The highest rate within the limit, Hz.
        max_rate_hz: f64,
    },
}

fn list(errors: &[FieldError]) -> String {
    errors.iter().map(|e| format!("  - {e}")).collect::<Vec<_>>().join("\n")
}

/// Collects every invalid field of a validation.
#[derive(Debug, Default)]
pub(crate) struct Checks {
    errors: Vec<FieldError>,
}

impl Checks {
    /// Records an error unless `ok`.
    pub(crate) fn check(&mut self, ok: bool, name: &str, value: impl std::fmt::Display, expected: &str) {
        if !ok {
            self.errors.push(FieldError {
                name: name.to_string(),
                value: value.to_string(),
                expected: expected.to_string(),
            });
        }
    }

    /// `Ok` if nothing was recorded, else every recorded error.
    pub(crate) fn finish(self) -> Result<(), FlightLogError> {
        if self.errors.is_empty() { Ok(()) } else { Err(FlightLogError::InvalidOptions(self.errors)) }
    }
}
