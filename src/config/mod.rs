//! Layer 7, one typed configuration for every front end (Python, TOML suites, JSON).
//!
//! | type | what | converted by |
//! |---|---|---|
//! | [`SimulateArgs`] | the arguments of `simulate` | [`SimulateArgs::loop_config`] -> ([`LoopConfig`], t_final, record) |
//! | [`EnvArgs`] | the env constructors and the vector env | [`EnvArgs::params`] -> [`EnvParams`] |
//! | [`ResetOptions`] | `reset(options=...)` | [`ResetOptions::plan`] -> [`ResetPlan`] |
//! | [`SuiteSpec`] | a bench suite (`[[group]]`, `[group.env]`) | [`SuiteSpec::resolve`] / [`parse_suite`] |
//!
//! Each derives `Deserialize` with `deny_unknown_fields` and its defaults from one
//! `Default` impl; path and disturbance specifications are internally tagged enums
//! (`{"type": "helix", ...}`). Deserialising checks the shape (names, types, lengths of
//! fixed tuples are checked by `validate`); one `validate(&self)` per type checks every
//! value against the range table ([`ranges()`]) and the resource caps ([`limits`]). Errors
//! name the field path (`path.speed`, `gains.k_u`, `group[1].env.perturbation`), the
//! value (cut to about 80 characters) and what is allowed.
//!
//! | file | job |
//! |---|---|
//! | [`ranges`] | the float range table and the checks against it |
//! | [`names`] | the string names of the choices |
//! | [`values`] | shared value shapes: numbers, families or a spec, gains, deltas |
//! | [`simulate`] | `simulate`'s arguments |
//! | [`env_args`] | the env constructors' arguments |
//! | [`specs`] | fixed path and disturbance specifications |
//! | [`reset`] | reset options |
//! | [`suite`] | bench suites |
//! | [`parse`] | the entry point, field paths in shape errors |
//! | [`exports`] | defaults, names and layouts for the front ends |
//!
//! Use [`from_deserializer`] with any serde deserializer (pythonize's, TOML, JSON): it
//! adds the field path to shape errors.
//!
//! The ranges are chosen so that no accepted configuration produces a non-finite value:
//! speeds stay inside the validity envelope (u <= 25 m/s), gains, weights and scales are
//! bounded so that every product in the loop, the reward and the metrics stays far from
//! overflow over the longest allowed episode.

pub mod declare;
pub mod env_args;
pub mod exports;
pub mod names;
pub mod parse;
pub mod ranges;
pub mod reset;
pub mod simulate;
pub mod specs;
pub mod suite;
pub mod values;

pub use env_args::*;
pub use exports::*;
pub use names::*;
pub use parse::*;
pub use ranges::*;
pub use reset::*;
pub use simulate::*;
pub use specs::*;
pub use suite::*;
pub use values::*;
