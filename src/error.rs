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
    /// A configuration has the wrong shape (unknown name, wrong type, missing field),
    /// found while deserialising it.
    Config {
        /// Field path (`path.speed`, `group[1].env.perturbation`).
        path: String,
        /// What is wrong (values cut to about 80 characters).
        message: String,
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
            name: cut(&name.into()),
            value: cut(&value.to_string()),
            allowed: allowed.into(),
        }
    }

    /// Shorthand for [`CoreError::Config`]; quoted values in `message` are cut.
    pub fn config(path: impl Into<String>, message: impl Into<String>) -> Self {
        CoreError::Config {
            path: cut(&path.into()),
            message: cut_quoted(&message.into()),
        }
    }

    /// The same error with `prefix` before its field path (e.g. `group[1].env.`).
    pub fn prefixed(self, prefix: &str) -> Self {
        match self {
            CoreError::InvalidParameter {
                name,
                value,
                allowed,
            } => CoreError::InvalidParameter {
                name: format!("{prefix}{name}"),
                value,
                allowed,
            },
            CoreError::Config { path, message } => CoreError::Config {
                path: format!("{prefix}{path}"),
                message,
            },
            e => e,
        }
    }
}

/// Longest rendering of a value in a message.
pub const MAX_VALUE_CHARS: usize = 80;

/// `s` cut to [`MAX_VALUE_CHARS`] characters (with "...").
pub fn cut(s: &str) -> String {
    if s.chars().count() <= MAX_VALUE_CHARS {
        s.to_string()
    } else {
        let mut t: String = s.chars().take(MAX_VALUE_CHARS - 3).collect();
        t.push_str("...");
        t
    }
}

/// `msg` with every quoted (backticks or double quotes) part cut to [`MAX_VALUE_CHARS`].
pub fn cut_quoted(msg: &str) -> String {
    let mut out = String::new();
    let mut quote: Option<char> = None;
    let mut part = String::new();
    for c in msg.chars() {
        match quote {
            Some(q) if c == q => {
                out.push_str(&cut(&part));
                out.push(c);
                part.clear();
                quote = None;
            }
            Some(_) => part.push(c),
            None => {
                out.push(c);
                if c == '`' || c == '"' {
                    quote = Some(c);
                }
            }
        }
    }
    out.push_str(&cut(&part));
    cut_long(&out)
}

fn cut_long(s: &str) -> String {
    // A message never exceeds a few hundred characters plus its allowed names.
    if s.chars().count() > 2000 {
        let mut t: String = s.chars().take(1997).collect();
        t.push_str("...");
        t
    } else {
        s.to_string()
    }
}

/// A number for a message: plain, or in exponent form when very large or small.
pub fn fmt_num(x: f64) -> String {
    if x != 0.0 && x.is_finite() && (x.abs() >= 1e7 || x.abs() < 1e-4) {
        format!("{x:e}")
    } else {
        format!("{x}")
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
            CoreError::Config { path, message } => write!(f, "invalid {path}: {message}"),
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
