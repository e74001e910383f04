//! Reinforcement-learning episodes of one vehicle, split by concern:
//!
//! | module | job |
//! |---|---|
//! | [`args`] | runtime parameters ([`EnvParams`]) built from the typed [`crate::config::EnvArgs`] |
//! | [`scenario`] | scenario sampling: path and disturbance families (enums), draws |
//! | [`observation`] | the observation table (name, quantity, scale, unit, bounds), written once |
//! | [`reward`] | reward terms and the termination penalty |
//! | [`episode`] | one episode ([`Env`]): reset, step, envelope and error-bound termination |
//!
//! A zero action reproduces the baseline exactly: the loop is the same
//! [`ClosedLoop`](crate::sim::ClosedLoop) that `simulate` runs, evaluated and advanced
//! with the same operations.

pub mod args;
pub mod episode;
pub mod observation;
pub mod reward;
pub mod scenario;

pub use args::{ActionMode, EnvParams, RandomSpec, RewardWeights, ScenarioKind, SCHEDULED_GAINS};
pub use episode::{Env, StepInfo};
pub use observation::{ObsEntry, OBS_BASE, OBS_BOUND, TIME_SCALE};
pub use reward::TAU_SCALE;
pub use scenario::{
    draw_disturbance, draw_path, Choice, DisturbanceFamily, EpisodeDisturbance, FamilySet,
    PathFamily, PerturbationChoice, ResetPlan, PAPER_AMPLITUDE,
};

/// Transitional alias (the binding's old name) of [`ResetPlan`]; build plans with
/// [`crate::config::ResetOptions::plan`].
pub use scenario::ResetPlan as ResetOptions;

/// Front-end argument names declared by [`crate::config::EnvArgs`].
pub const FRONT_END_ARGS: [&str; 4] = ["render_mode", "num_envs", "num_threads", "autoreset_mode"];

/// Constructor argument names the core's episode uses (the fields of
/// [`crate::config::EnvArgs`] less [`FRONT_END_ARGS`]).
pub static ENV_ARGS: std::sync::LazyLock<Vec<&'static str>> = std::sync::LazyLock::new(|| {
    crate::config::field_names::<crate::config::EnvArgs>()
        .iter()
        .copied()
        .filter(|n| !FRONT_END_ARGS.contains(n))
        .collect()
});

/// Reset option names (the fields of [`crate::config::ResetOptions`]).
pub static RESET_OPTIONS: std::sync::LazyLock<Vec<&'static str>> = std::sync::LazyLock::new(|| {
    crate::config::field_names::<crate::config::ResetOptions>().to_vec()
});

/// Path family names.
pub static PATH_FAMILIES: std::sync::LazyLock<Vec<&'static str>> = std::sync::LazyLock::new(|| {
    use scenario::Family;
    PathFamily::ALL.iter().map(|f| f.name()).collect()
});

/// Disturbance family names.
pub static DISTURBANCE_FAMILIES: std::sync::LazyLock<Vec<&'static str>> =
    std::sync::LazyLock::new(|| {
        use scenario::Family;
        DisturbanceFamily::ALL.iter().map(|f| f.name()).collect()
    });
