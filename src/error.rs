//! Core error type.
//!
//! Every validation failure of the core names the parameter, the value it was given and
//! what is allowed, so that the Python binding (the only place that converts these into
//! exceptions, see `src/python.rs`) can raise a `ValueError` a user can act on.

use std::fmt;

/// Errors raised by the core. Numerical blow-up is *not* an error: it ends a run with the
/// `diverged` flag (SPEC Section 2, validity envelope).
#[derive(Debug, Clone, PartialEq)]
pub enum CoreError {
    /// A configuration value is out of its allowed set or range.
    InvalidParameter {
        /// Name of the parameter as the user spells it (e.g. `dt`, `gains["k_u"]`).
        name: String,
        /// The value given, rendered for the message.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// An array has the wrong shape.
    Shape {
        /// Name of the argument.
        name: String,
        /// Expected shape, rendered.
        expected: String,
        /// Given shape, rendered.
        given: String,
    },
}

impl CoreError {
    /// Shorthand for [`CoreError::InvalidParameter`].
    pub fn invalid(
        name: impl Into<String>,
        value: impl fmt::Display,
        allowed: impl Into<String>,
    ) -> Self {
        CoreError::InvalidParameter {
            name: name.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }
}

impl fmt::Display for CoreError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CoreError::InvalidParameter {
                name,
                value,
                allowed,
            } => write!(f, "invalid {name}: got {value}; allowed: {allowed}"),
            CoreError::Shape {
                name,
                expected,
                given,
            } => write!(f, "{name} has shape {given}; expected shape {expected}"),
        }
    }
}

impl std::error::Error for CoreError {}

/// Result alias of the core.
pub type Result<T> = std::result::Result<T, CoreError>;

/// Checks that `value` is finite and strictly positive.
pub fn check_positive(name: &str, value: f64) -> Result<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(CoreError::invalid(
            name,
            value,
            "a finite number greater than 0",
        ))
    }
}

/// Checks that `value` is finite.
pub fn check_finite(name: &str, value: f64) -> Result<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(CoreError::invalid(name, value, "a finite number"))
    }
}
