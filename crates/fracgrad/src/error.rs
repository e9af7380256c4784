//! Errors of the fracgrad crate.

use thiserror::Error;

/// Everything that can go wrong in this crate.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FracError {
    /// A hyperparameter or argument is outside its allowed range.
    #[error("`{name}` = {value} is invalid: expected {expected}")]
    InvalidParam {
        /// Name of the parameter.
        name: &'static str,
        /// The value given.
        value: f64,
        /// The allowed range.
        expected: &'static str,
    },
    /// Several invalid parameters at once (every one is listed).
    #[error("invalid parameters:\n{}", .0.iter().map(|e| format!("  - {e}")).collect::<Vec<_>>().join("\n"))]
    InvalidParams(Vec<FracError>),
    /// The Mittag-Leffler evaluation cannot reach its accuracy at this argument.
    #[error(
        "E_({alpha},{beta})({z}) is outside the range where the series or the asymptotic expansion is accurate (estimated relative error {estimate:e})"
    )]
    MittagLefflerRange {
        /// Order alpha.
        alpha: f64,
        /// Order beta.
        beta: f64,
        /// Argument.
        z: f64,
        /// Estimated relative error.
        estimate: f64,
    },
}

/// Collects invalid parameters so that a constructor reports all of them.
#[derive(Debug, Default)]
pub(crate) struct Checks(Vec<FracError>);

impl Checks {
    pub(crate) fn check(&mut self, ok: bool, name: &'static str, value: f64, expected: &'static str) {
        if !ok {
            self.0.push(FracError::InvalidParam { name, value, expected });
        }
    }

    pub(crate) fn finish(mut self) -> Result<(), FracError> {
        match self.0.len() {
            0 => Ok(()),
            1 => Err(self.0.pop().expect("one error")),
            _ => Err(FracError::InvalidParams(self.0)),
        }
    }
}

/// `x` is finite and `lo < x < hi`.
pub(crate) fn open(x: f64, lo: f64, hi: f64) -> bool {
    x.is_finite() && x > lo && x < hi
}
