//! Errors of the pinn-core crate.

use thiserror::Error;

/// Everything that can go wrong in this crate.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PinnError {
    /// A parameter is outside its allowed range.
    #[error("`{name}` = {value} is invalid: expected {expected}")]
    InvalidParam {
        /// Name of the parameter.
        name: &'static str,
        /// Value given.
        value: f64,
        /// Allowed range.
        expected: &'static str,
    },
    /// Several invalid parameters (every one is listed).
    #[error("invalid parameters:\n{}", .0.iter().map(|e| format!("  - {e}")).collect::<Vec<_>>().join("\n"))]
    InvalidParams(Vec<PinnError>),
    /// The L-BFGS refinement could not run.
    #[error("L-BFGS refinement failed: {0}")]
    Refine(String),
}

impl PinnError {
    pub(crate) fn invalid(name: &'static str, value: f64, expected: &'static str) -> Self {
        Self::InvalidParam { name, value, expected }
    }

    pub(crate) fn collect(mut errs: Vec<PinnError>) -> Result<(), PinnError> {
        match errs.len() {
            0 => Ok(()),
            1 => Err(errs.pop().expect("one")),
            _ => Err(PinnError::InvalidParams(errs)),
        }
    }
}
