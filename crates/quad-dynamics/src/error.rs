//! Errors of the quad-dynamics crate.

use thiserror::Error;

/// One invalid field of a parameter set: its name, the value found and what is allowed.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldError {
    /// Dotted path of the field, for example `rotors.speed_min_rad_s`.
    pub name: String,
    /// The offending value, as written.
    pub value: String,
    /// The allowed range or set, for example `> 0` or `< rotors.speed_max_rad_s (925)`.
    pub expected: String,
}

impl std::fmt::Display for FieldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}` = {} is invalid: expected {}", self.name, self.value, self.expected)
    }
}

/// Everything that can go wrong in this crate.
#[derive(Debug, Error)]
pub enum DynamicsError {
    /// One or more parameters are out of their allowed range (all of them are listed).
    #[error("invalid parameters:\n{}", list(.0))]
    InvalidParams(Vec<FieldError>),
    /// A TOML document could not be parsed (syntax, unknown key or wrong type).
    #[error(transparent)]
    Toml(#[from] toml::de::Error),
    /// The state became non-finite during integration.
    #[error("the state became non-finite at t = {t_s:.6} s (component {component})")]
    NonFinite {
        /// Simulation time at which the non-finite value was found, in seconds.
        t_s: f64,
        /// Index of the first non-finite state component.
        component: usize,
    },
    /// The adaptive integrator could not meet its tolerance with a step above its minimum.
    #[error(
        "step size underflow at t = {t_s:.6} s (h = {h_s:e} s): the problem is too stiff for the tolerance"
    )]
    StepUnderflow {
        /// Time at which the step collapsed, in seconds.
        t_s: f64,
        /// The rejected step size, in seconds.
        h_s: f64,
    },
}

fn list(errors: &[FieldError]) -> String {
    errors.iter().map(|e| format!("  - {e}")).collect::<Vec<_>>().join("\n")
}

/// Collects field errors so that a validation reports every invalid field, not just the first.
#[derive(Debug, Default)]
pub struct Validator {
    errors: Vec<FieldError>,
}

impl Validator {
    /// A validator with no errors.
    pub fn new() -> Self {
        Self::default()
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
                name: name.to_string(),
                value: value.to_string(),
                expected: expected.into(),
            });
        }
    }

    /// Checks `value` is finite and strictly positive.
    pub fn positive(&mut self, name: &str, value: f64) {
        self.check(value.is_finite() && value > 0.0, name, value, "a finite number > 0");
    }

    /// Checks `value` is finite and not negative.
    pub fn non_negative(&mut self, name: &str, value: f64) {
        self.check(value.is_finite() && value >= 0.0, name, value, "a finite number >= 0");
    }

    /// Checks `value` is finite.
    pub fn finite(&mut self, name: &str, value: f64) {
        self.check(value.is_finite(), name, value, "a finite number");
    }

    /// `Ok(())` if nothing was recorded, else every recorded error.
    pub fn finish(self) -> Result<(), DynamicsError> {
        if self.errors.is_empty() { Ok(()) } else { Err(DynamicsError::InvalidParams(self.errors)) }
    }
}
