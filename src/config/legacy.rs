//! Transitional shim: the dynamically typed [`ConfigValue`] that `src/python.rs` still
//! builds, read through serde into the typed configuration (so there is one parser).
//! It goes once the binding converts Python objects with pythonize.

use std::collections::BTreeMap;
use std::fmt;

use serde::de::value::{MapDeserializer, SeqDeserializer};
use serde::de::{self, IntoDeserializer, Visitor};

use super::{from_deserializer, EnvArgs, ResetOptions};
use crate::env::{ActionMode, EnvParams, ResetPlan};
use crate::error::Result;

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
        write!(f, "{self:?}")
    }
}

impl<'de> de::Deserializer<'de> for ConfigValue {
    type Error = de::value::Error;

    fn deserialize_any<V: Visitor<'de>>(self, v: V) -> std::result::Result<V::Value, Self::Error> {
        match self {
            ConfigValue::Null => v.visit_none(),
            ConfigValue::Bool(b) => v.visit_bool(b),
            ConfigValue::Int(i) => v.visit_i64(i),
            ConfigValue::Float(x) => v.visit_f64(x),
            ConfigValue::Str(s) => v.visit_string(s),
            ConfigValue::Seq(s) => v.visit_seq(SeqDeserializer::new(s.into_iter())),
            ConfigValue::Map(m) => v.visit_map(MapDeserializer::new(m.into_iter())),
        }
    }

    fn deserialize_option<V: Visitor<'de>>(
        self,
        v: V,
    ) -> std::result::Result<V::Value, Self::Error> {
        match self {
            ConfigValue::Null => v.visit_none(),
            x => v.visit_some(x),
        }
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _: &'static str,
        _: &'static [&'static str],
        v: V,
    ) -> std::result::Result<V::Value, Self::Error> {
        match self {
            ConfigValue::Str(s) => v.visit_enum(s.into_deserializer()),
            x => x.deserialize_any(v),
        }
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes
        byte_buf unit unit_struct newtype_struct seq tuple tuple_struct map struct
        identifier ignored_any
    }
}

impl<'de> IntoDeserializer<'de, de::value::Error> for ConfigValue {
    type Deserializer = ConfigValue;
    fn into_deserializer(self) -> ConfigValue {
        self
    }
}

impl EnvParams {
    /// Shim: parameters of `mode` from constructor arguments (through [`EnvArgs`]).
    pub fn from_map(mode: ActionMode, map: &ConfigMap, _extra: &[&str]) -> Result<Self> {
        let a: EnvArgs = from_deserializer("argument", ConfigValue::Map(map.clone()))?;
        a.params(mode)
    }
}

impl ResetPlan {
    /// Shim: reset options (through [`ResetOptions`]).
    pub fn from_map(map: &ConfigMap, _extra: &[&str]) -> Result<Self> {
        let o: ResetOptions = from_deserializer("options", ConfigValue::Map(map.clone()))?;
        o.plan()
    }
}
