//! A small dynamically typed configuration map, so that environment arguments and reset
//! options are validated by the core (one set of messages, whatever the front end) and
//! the Python binding only converts types.

use std::collections::BTreeMap;
use std::fmt;

use crate::error::{CoreError, Result};

/// One configuration value.
#[derive(Debug, Clone, PartialEq)]
pub enum ConfigValue {
    /// `None` in Python.
    Null,
    /// A boolean.
    Bool(bool),
    /// An integer.
    Int(i64),
    /// A float.
    Float(f64),
    /// A string.
    Str(String),
    /// A sequence.
    Seq(Vec<ConfigValue>),
    /// A mapping with string keys.
    Map(ConfigMap),
}

/// A mapping from names to values, ordered by name.
pub type ConfigMap = BTreeMap<String, ConfigValue>;

impl fmt::Display for ConfigValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigValue::Null => write!(f, "None"),
            ConfigValue::Bool(b) => write!(f, "{}", if *b { "True" } else { "False" }),
            ConfigValue::Int(i) => write!(f, "{i}"),
            ConfigValue::Float(x) => write!(f, "{x}"),
            ConfigValue::Str(s) => write!(f, "{s:?}"),
            ConfigValue::Seq(v) => {
                write!(f, "[")?;
                for (i, x) in v.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    write!(f, "{x}")?;
                }
                write!(f, "]")
            }
            ConfigValue::Map(m) => {
                write!(f, "{{")?;
                for (i, (k, x)) in m.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    write!(f, "{k:?}: {x}")?;
                }
                write!(f, "}}")
            }
        }
    }
}

impl ConfigValue {
    /// The value as a float (ints convert).
    pub fn as_f64(&self, name: &str, allowed: &str) -> Result<f64> {
        match self {
            ConfigValue::Float(x) => Ok(*x),
            ConfigValue::Int(i) => Ok(*i as f64),
            _ => Err(CoreError::invalid(name, self, allowed)),
        }
    }

    /// The value as a finite float.
    pub fn finite(&self, name: &str) -> Result<f64> {
        let x = self.as_f64(name, "a finite number")?;
        if x.is_finite() {
            Ok(x)
        } else {
            Err(CoreError::invalid(name, self, "a finite number"))
        }
    }

    /// The value as a string.
    pub fn as_str(&self, name: &str, allowed: &str) -> Result<&str> {
        match self {
            ConfigValue::Str(s) => Ok(s),
            _ => Err(CoreError::invalid(name, self, allowed)),
        }
    }

    /// The value as a sequence of `n` finite floats.
    pub fn floats<const N: usize>(&self, name: &str, what: &str) -> Result<[f64; N]> {
        let allowed = format!("a sequence of {N} finite numbers ({what})");
        match self {
            ConfigValue::Seq(v) if v.len() == N => {
                let mut out = [0.0; N];
                for (o, x) in out.iter_mut().zip(v) {
                    *o = match x {
                        ConfigValue::Float(f) if f.is_finite() => *f,
                        ConfigValue::Int(i) => *i as f64,
                        _ => return Err(CoreError::invalid(name, self, allowed)),
                    };
                }
                Ok(out)
            }
            _ => Err(CoreError::invalid(name, self, allowed)),
        }
    }

    /// The value as a sequence of finite floats of any length.
    pub fn float_vec(&self, name: &str, what: &str) -> Result<Vec<f64>> {
        let allowed = format!("a sequence of finite numbers ({what})");
        match self {
            ConfigValue::Seq(v) => v
                .iter()
                .map(|x| match x {
                    ConfigValue::Float(f) if f.is_finite() => Ok(*f),
                    ConfigValue::Int(i) => Ok(*i as f64),
                    _ => Err(CoreError::invalid(name, self, allowed.clone())),
                })
                .collect(),
            _ => Err(CoreError::invalid(name, self, allowed)),
        }
    }
}

/// Checks that every key of `map` is in `allowed`; the error lists the allowed names.
pub fn check_keys(map: &ConfigMap, what: &str, allowed: &[&str]) -> Result<()> {
    for k in map.keys() {
        if !allowed.contains(&k.as_str()) {
            return Err(CoreError::invalid(
                what,
                format!("{k:?}"),
                format!("one of {}", allowed.join(", ")),
            ));
        }
    }
    Ok(())
}
