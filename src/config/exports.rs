//! What the core exports to the front ends: every argument set's defaults, the names of
//! metrics, reward terms and infos, the argument names and the observation layouts.

use serde::de::{self, DeserializeOwned, Visitor};
use serde::{Deserializer, Serialize};

use crate::batch::Autoreset;
use crate::control::filter::DerivativeMode;
use crate::control::guidance::GuidanceLaw;
use crate::control::observer::ObserverGainMode;
use crate::control::smc::ControllerKind;
use crate::env::scenario::Family;
use crate::env::{DisturbanceFamily, PathFamily};
use crate::error::Result;
use crate::mission::paper::Scenario;
use crate::mission::paper::{PAPER_DURATION, PAPER_INITIAL_STATE};

use super::declare::ArgDoc;
use super::env_args::EnvArgs;
use super::names::{from_str_name, EnvScenario, RenderMode, SimDisturbance};
use super::reset::ResetOptions;
use super::simulate::SimulateArgs;

/// The defaults of every argument set (exported as `_core.defaults()`).
#[derive(Serialize, Debug, Clone)]
pub struct Defaults {
    /// [`PAPER_DURATION`].
    pub paper_duration: f64,
    /// `simulate`.
    pub simulate: SimulateArgs,
    /// The env constructors.
    pub env: EnvArgs,
    /// Reset options (all None).
    pub reset: ResetOptions,
}

/// The defaults.
pub fn defaults() -> Defaults {
    Defaults {
        paper_duration: PAPER_DURATION,
        simulate: SimulateArgs::default(),
        env: EnvArgs::default(),
        reset: ResetOptions::default(),
    }
}

/// The documentation of the env constructors' arguments (exported as
/// `_core.arg_docs()`), in declaration order.
pub fn arg_docs() -> &'static [ArgDoc] {
    EnvArgs::DOCS
}

/// The observation layout of mode "residual" | "gains" | "direct".
pub fn observation_layout(mode: &str) -> Result<Vec<crate::env::ObsEntry>> {
    Ok(crate::env::observation::layout(from_str_name(
        "mode", mode,
    )?))
}

/// Metric names, in the order of `Metrics` (iae then isv).
pub const METRIC_NAMES: [&str; 6] = [
    "iae_xe",
    "iae_ye",
    "iae_ze",
    "isv_tau_u",
    "isv_tau_r",
    "isv_tau_w",
];
/// Reward-term names, in the order of `StepInfo::terms`.
pub const REWARD_TERMS: [&str; 4] = [
    "reward_tracking",
    "reward_effort",
    "reward_action",
    "reward_termination",
];
/// The argument fields whose values are bools: `simulate`'s `record` and the reset
/// options' `reset_mask` (everywhere else a front end rejects a bool: not a number).
pub const BOOL_FIELDS: [&str; 2] = ["record", "reset_mask"];
/// Per-step info names (besides the reward terms and `metrics`).
pub const STEP_INFO: [&str; 7] = ["t", "xe", "ye", "ze", "diverged", "saturated", "metrics"];
/// Per-reset info names.
pub const RESET_INFO: [&str; 5] = ["t", "xe", "ye", "ze", "diverged"];

/// Key names (exported as `_core.keys()`).
#[derive(Serialize, Debug, Clone)]
pub struct Keys {
    /// [`METRIC_NAMES`].
    pub metrics: Vec<&'static str>,
    /// [`REWARD_TERMS`].
    pub reward_terms: Vec<&'static str>,
    /// [`STEP_INFO`].
    pub step_info: Vec<&'static str>,
    /// [`RESET_INFO`].
    pub reset_info: Vec<&'static str>,
    /// Constructor argument names ([`field_names`] of [`EnvArgs`]).
    pub env_args: Vec<&'static str>,
    /// Reset option names.
    pub reset_options: Vec<&'static str>,
    /// `simulate` argument names.
    pub simulate_args: Vec<&'static str>,
    /// Path family names.
    pub path_families: Vec<&'static str>,
    /// Disturbance family names.
    pub disturbance_families: Vec<&'static str>,
    /// Paper scenario names of `simulate`.
    pub scenarios: &'static [&'static str],
    /// Env scenario names ("random" and the paper's).
    pub env_scenarios: &'static [&'static str],
    /// Controller names.
    pub controllers: &'static [&'static str],
    /// Guidance law names.
    pub guidance: &'static [&'static str],
    /// Reference-derivative names.
    pub derivative: &'static [&'static str],
    /// Observer gain scaling names.
    pub observer_gains: &'static [&'static str],
    /// `simulate`'s disturbance names.
    pub simulate_disturbances: &'static [&'static str],
    /// Render mode names.
    pub render_modes: &'static [&'static str],
    /// Autoreset mode names.
    pub autoreset_modes: &'static [&'static str],
}

/// The key names.
pub fn keys() -> Keys {
    Keys {
        metrics: METRIC_NAMES.to_vec(),
        reward_terms: REWARD_TERMS.to_vec(),
        step_info: STEP_INFO.to_vec(),
        reset_info: RESET_INFO.to_vec(),
        env_args: field_names::<EnvArgs>().to_vec(),
        reset_options: field_names::<ResetOptions>().to_vec(),
        simulate_args: field_names::<SimulateArgs>().to_vec(),
        path_families: PathFamily::ALL.iter().map(|f| f.name()).collect(),
        disturbance_families: DisturbanceFamily::ALL.iter().map(|f| f.name()).collect(),
        scenarios: variant_names::<Scenario>(),
        env_scenarios: EnvScenario::NAMES,
        controllers: variant_names::<ControllerKind>(),
        guidance: variant_names::<GuidanceLaw>(),
        derivative: variant_names::<DerivativeMode>(),
        observer_gains: variant_names::<ObserverGainMode>(),
        simulate_disturbances: SimDisturbance::NAMES,
        render_modes: RenderMode::NAMES,
        autoreset_modes: variant_names::<Autoreset>(),
    }
}

/// The field names serde derives for a struct `T` (so they are never written twice).
pub fn field_names<T: DeserializeOwned>() -> &'static [&'static str] {
    serde_names::<T>()
}

/// The variant names serde derives for a unit enum `T` (its accepted names).
pub fn variant_names<T: DeserializeOwned>() -> &'static [&'static str] {
    serde_names::<T>()
}

/// The names a derived `Deserialize` of `T` declares: a struct's fields or an enum's
/// variants, read off the deserializer call without deserialising anything.
fn serde_names<T: DeserializeOwned>() -> &'static [&'static str] {
    struct Names(Option<&'static [&'static str]>);
    impl<'de> Deserializer<'de> for &mut Names {
        type Error = de::value::Error;
        fn deserialize_any<V: Visitor<'de>>(
            self,
            _: V,
        ) -> std::result::Result<V::Value, Self::Error> {
            Err(de::Error::custom("names only"))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> std::result::Result<V::Value, Self::Error> {
            self.0 = Some(fields);
            Err(de::Error::custom("names only"))
        }
        fn deserialize_enum<V: Visitor<'de>>(
            self,
            _: &'static str,
            variants: &'static [&'static str],
            _: V,
        ) -> std::result::Result<V::Value, Self::Error> {
            self.0 = Some(variants);
            Err(de::Error::custom("names only"))
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes
            byte_buf option unit unit_struct newtype_struct seq tuple tuple_struct map
            identifier ignored_any
        }
    }
    let mut n = Names(None);
    let _ = T::deserialize(&mut n);
    n.0.unwrap_or(&[])
}

/// The paper's initial state (for the defaults' documentation).
pub const DEFAULT_INITIAL_STATE: [f64; 8] = PAPER_INITIAL_STATE;
