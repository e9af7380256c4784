//! Errors of the control-pid crate.

use thiserror::Error;

/// One invalid field: name, value and the allowed range (the plant crate's type, shared).
pub use quad_dynamics::FieldError;

/// Everything that can go wrong in this crate.
#[derive(Debug, Error)]
pub enum ControlError {
    /// Parameters out of range (every invalid one is listed).
    #[error("invalid controller parameters:\n{}", .0.iter().map(|e| format!("  - {e}")).collect::<Vec<_>>().join("\n"))]
    InvalidParams(Vec<FieldError>),
    /// The TOML could not be parsed (syntax, unknown key, wrong type).
    #[error(transparent)]
    Toml(#[from] toml::de::Error),
}

/// Collects every invalid field of a validation.
#[derive(Debug, Default)]
pub struct Checks {
    errors: Vec<FieldError>,
    prefix: String,
}

impl Checks {
    /// A collector whose field names start with `prefix` (for example `velocity.`).
    pub fn with_prefix(prefix: &str) -> Self {
        Self { errors: Vec::new(), prefix: prefix.to_string() }
    }

    /// Records an error unless `ok`.
    pub fn check(
        &mut self,
        ok: bool,
        name: &str,
        value: impl std::fmt::Display,
        expected: impl Into<String>,
    ) {
        if !ok {
            self.errors.push(FieldError {
                name: format!("{}{}", self.prefix, name),
                value: value.to_string(),
                expected: expected.into(),
            });
        }
    }

    /// `value` finite and `>= 0`.
    pub fn non_negative(&mut self, name: &str, value: f64) {
        self.check(value.is_finite() && value >= 0.0, name, value, "a finite number >= 0");
    }

    /// `value` finite and `> 0`.
    pub fn positive(&mut self, name: &str, value: f64) {
        self.check(value.is_finite() && value > 0.0, name, value, "a finite number > 0");
    }

    /// `Ok` if nothing was recorded.
    pub fn finish(self) -> Result<(), ControlError> {
        if self.errors.is_empty() { Ok(()) } else { Err(ControlError::InvalidParams(self.errors)) }
    }
}
