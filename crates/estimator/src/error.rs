//! Errors of the estimator crate.

use thiserror::Error;

/// One invalid field: name, value and the allowed range (the plant crate's type, shared).
pub use quad_dynamics::FieldError;

/// Everything that can go wrong in this crate.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EstimatorError {
    /// Parameters out of range (every invalid one is listed).
    #[error("invalid estimator parameters:\n{}", .0.iter().map(|e| format!("  - {e}")).collect::<Vec<_>>().join("\n"))]
    InvalidParams(Vec<FieldError>),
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

    /// `value` finite and `> 0`.
    pub(crate) fn positive(&mut self, name: &str, value: f64) {
        self.check(value.is_finite() && value > 0.0, name, value, "a finite number > 0");
    }

    /// `value` finite and `>= 0`.
    pub(crate) fn non_negative(&mut self, name: &str, value: f64) {
        self.check(value.is_finite() && value >= 0.0, name, value, "a finite number >= 0");
    }

    /// `Ok` if nothing was recorded, else every recorded error.
    pub(crate) fn finish(self) -> Result<(), EstimatorError> {
        if self.errors.is_empty() { Ok(()) } else { Err(EstimatorError::InvalidParams(self.errors)) }
    }
}
