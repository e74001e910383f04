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
//! [`ClosedLoop`](crate::closed_loop::ClosedLoop) that `simulate` runs, evaluated and advanced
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

/// Front-end argument names declared by [`crate::config::EnvArgs`] (the core's episode
/// does not use them; the binding leaves them out of `_core.ENV_ARGS`). Every other name
/// list is [`crate::config::keys`].
pub const FRONT_END_ARGS: [&str; 4] = ["render_mode", "num_envs", "num_threads", "autoreset_mode"];
