//! Bench suites (`[[group]]`, `[group.env]`): their typed form, validation against the
//! caps, and resolution into the groups the bench runs.

use serde::{Deserialize, Deserializer, Serialize};

use crate::batch::limits::*;
use crate::env::ActionMode;
use crate::error::{fmt_num, CoreError, Result};
use crate::mission::paper::PAPER_DURATION;

use super::env_args::{DisturbanceFamilies, EnvArgs, PathFamilies};
use super::names::EnvScenario;
use super::parse::from_deserializer;
use super::ranges::check;

/// Declares [`SuiteEnv`] as a group of [`EnvArgs`]' fields, named once each with its
/// type: the struct, its `Default` (the env defaults) and its conversion into the env
/// arguments are generated, so a field joins the suites with one line here.
macro_rules! suite_env {
    ($($field:ident: $ty:ty),* $(,)?) => {
        /// The scenario keys a suite's `[group.env]` may set (the others take the env
        /// defaults); each is the [`EnvArgs`] field of the same name.
        #[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
        #[serde(default, deny_unknown_fields)]
        pub struct SuiteEnv {
            $(
                #[doc = concat!("[`EnvArgs::", stringify!($field), "`].")]
                pub $field: $ty,
            )*
        }

        impl Default for SuiteEnv {
            fn default() -> Self {
                let e = EnvArgs::default();
                SuiteEnv { $($field: e.$field,)* }
            }
        }

        impl SuiteEnv {
            /// The env arguments these keys give (the rest default).
            pub fn env_args(&self) -> EnvArgs {
                let s = self.clone();
                EnvArgs {
                    $($field: s.$field,)*
                    ..EnvArgs::default()
                }
            }
        }
    };
}

suite_env! {
    scenario: EnvScenario,
    path: PathFamilies,
    disturbance: DisturbanceFamilies,
    disturbance_scale: Vec<f64>,
    perturbation: f64,
    max_along_offset: f64,
    max_cross_offset: f64,
    max_depth_offset: f64,
    max_heading_error: f64,
    speed_range: Vec<f64>,
    tau_limits: Option<Vec<f64>>,
    max_cross_track: f64,
    max_depth_error: f64,
}

pub(super) fn default_duration() -> f64 {
    PAPER_DURATION
}

/// One group of a suite.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GroupSpec {
    /// Unique name (letters, digits, `_.-`).
    pub name: String,
    /// Episodes; episode i is seeded seed + i.
    pub episodes: u64,
    /// Seed of the first episode.
    #[serde(default)]
    pub seed: u64,
    /// Episode length [s], a whole multiple of 10 s.
    #[serde(default = "default_duration")]
    pub duration: f64,
    /// Scenario distribution.
    #[serde(default)]
    pub env: SuiteEnv,
}

/// A bench suite.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SuiteSpec {
    /// Suite name.
    pub name: String,
    /// Description.
    #[serde(default)]
    pub description: String,
    /// Groups.
    pub group: Vec<GroupSpec>,
}

/// Checks a name of a suite, a group or an experiment (used in file and folder names):
/// 1 to 64 letters, digits, `_`, `.` or `-`, starting with a letter or digit.
pub fn check_name(name: &str, v: &str) -> Result<()> {
    let ok = v.len() <= 64
        && v.starts_with(|c: char| c.is_ascii_alphanumeric())
        && v.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_.-".contains(c));
    if ok {
        Ok(())
    } else {
        Err(CoreError::invalid(
            name,
            format!("{v:?}"),
            "1 to 64 letters, digits, '_', '.', '-', starting with a letter or digit",
        ))
    }
}

/// Largest episode count of one bench group whose results are kept for `rows` rows
/// (controllers): [`MAX_EPISODES`], less when the results would exceed
/// [`MAX_RESULT_BYTES`].
pub fn episodes_cap(rows: u64) -> u64 {
    MAX_EPISODES.min(MAX_RESULT_BYTES / (rows.max(1) * BYTES_PER_EPISODE_RESULT))
}

/// Checks a bench group's episode count against [`episodes_cap`] (the message gives
/// the estimated memory of the results).
pub fn check_episodes(name: &str, episodes: u64, rows: u64) -> Result<u64> {
    let rows = rows.max(1);
    let cap = episodes_cap(rows);
    if (1..=cap).contains(&episodes) {
        return Ok(episodes);
    }
    let bytes = episodes as f64 * rows as f64 * BYTES_PER_EPISODE_RESULT as f64;
    let of = if rows > 1 {
        format!(" for {rows} rows")
    } else {
        String::new()
    };
    let got = if episodes == 0 {
        "0".to_string()
    } else {
        format!("{episodes} (results of about {}{of})", fmt_bytes(bytes))
    };
    Err(CoreError::invalid(
        name,
        got,
        format!(
            "an integer from 1 to {cap} (results of at most {})",
            fmt_bytes(MAX_RESULT_BYTES as f64)
        ),
    ))
}

/// Step of a bench group's duration [s] (the classical controllers' decision period).
pub const DURATION_STEP: f64 = 10.0;

impl SuiteSpec {
    /// Checks every group and the caps, with results kept for one row per episode.
    pub fn validate(&self) -> Result<()> {
        self.validate_for(1)
    }

    /// Checks every group: a unique name of letters, digits and `_.-`; episodes within
    /// [`episodes_cap`] for `rows` result rows; seeds `seed .. seed + episodes - 1` that
    /// fit 64 bits; a duration that is a whole multiple of [`DURATION_STEP`] and, for the
    /// paper scenarios, exactly [`PAPER_DURATION`]; an env the core accepts; and the
    /// suite's totals ([`MAX_EPISODES`], [`MAX_SUITE_SECONDS`] of episodes x duration).
    pub fn validate_for(&self, rows: u64) -> Result<()> {
        check_name("name", &self.name)?;
        if self.group.is_empty() {
            return Err(CoreError::invalid("group", "[]", "at least one [[group]]"));
        }
        let (mut episodes, mut seconds) = (0u64, 0.0f64);
        for (i, g) in self.group.iter().enumerate() {
            let at = format!("group[{i}]");
            check_name(&format!("{at}.name"), &g.name)?;
            if self.group[..i].iter().any(|h| h.name == g.name) {
                return Err(CoreError::invalid(
                    format!("{at}.name"),
                    format!("{:?}", g.name),
                    "a name no other group has (duplicate group name)",
                ));
            }
            check_episodes(&format!("{at}.episodes"), g.episodes, rows)?;
            if g.seed.checked_add(g.episodes - 1).is_none() {
                return Err(CoreError::invalid(
                    format!("{at}.seed"),
                    g.seed,
                    format!(
                        "an integer from 0 to {} (episode i is seeded seed + i, below 2**64)",
                        u64::MAX - (g.episodes - 1)
                    ),
                ));
            }
            let d = check(&format!("{at}.duration"), "duration", g.duration)?;
            if (d / DURATION_STEP).fract() != 0.0 {
                return Err(CoreError::invalid(
                    format!("{at}.duration"),
                    fmt_num(d),
                    format!(
                        "a whole multiple of {} s (the classical controllers' decision period)",
                        fmt_num(DURATION_STEP)
                    ),
                ));
            }
            if g.env.scenario != EnvScenario::Random && d != PAPER_DURATION {
                return Err(CoreError::invalid(
                    format!("{at}.duration"),
                    fmt_num(d),
                    format!(
                        "{} (the paper scenarios always run {} s)",
                        fmt_num(PAPER_DURATION),
                        fmt_num(PAPER_DURATION)
                    ),
                ));
            }
            let args = g.env.env_args();
            args.params(ActionMode::Residual)
                .map_err(|e| e.prefixed(&format!("{at}.env.")))?;
            episodes = episodes.saturating_add(g.episodes);
            seconds += g.episodes as f64 * d;
            if episodes > MAX_EPISODES || seconds > MAX_SUITE_SECONDS {
                return Err(CoreError::invalid(
                    format!("{at}.episodes"),
                    format!(
                        "{} (suite total {episodes} episodes, {} simulated s)",
                        g.episodes,
                        fmt_num(seconds)
                    ),
                    format!(
                        "at most {MAX_EPISODES} episodes and {} simulated s (episodes x duration) per suite",
                        fmt_num(MAX_SUITE_SECONDS)
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The validated suite (defaults filled, as [`SuiteSpec`] serialises them).
    pub fn resolve(self) -> Result<SuiteSpec> {
        self.resolve_for(1)
    }

    /// [`SuiteSpec::resolve`] with results kept for `rows` rows ([`SuiteSpec::validate_for`]).
    pub fn resolve_for(self, rows: u64) -> Result<SuiteSpec> {
        self.validate_for(rows)?;
        Ok(self)
    }
}

/// Reads, validates and resolves a suite from any deserializer (a Python dict through
/// pythonize, a TOML or JSON document).
pub fn parse_suite<'de, D>(d: D) -> Result<SuiteSpec>
where
    D: Deserializer<'de>,
{
    parse_suite_for(d, 1)
}

/// [`parse_suite`] with results kept for `rows` rows (the bench's controllers).
pub fn parse_suite_for<'de, D>(d: D, rows: u64) -> Result<SuiteSpec>
where
    D: Deserializer<'de>,
{
    from_deserializer::<SuiteSpec, D>("suite", d)?.resolve_for(rows)
}
