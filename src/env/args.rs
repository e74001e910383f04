//! Runtime parameters of an environment, shared by every env of a batch. They are built
//! only from the typed, validated [`crate::config::EnvArgs`]
//! ([`EnvArgs::params`](crate::config::EnvArgs::params)).

use serde::{Deserialize, Serialize};

use super::scenario::{DisturbanceFamily, FamilySet, PathFamily};
use crate::closed_loop::LoopConfig;
use crate::mission::paper::Scenario;

/// Names of the nine scheduled gains (TrackGains action order).
pub const SCHEDULED_GAINS: [&str; 9] = [
    "k_x1", "k_x2", "k_y1", "k_y2", "k_u", "k_psi", "k_s1", "k_z", "k_s2",
];

/// How the agent's action becomes the applied input.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ActionMode {
    /// tau = tau_base + a * residual_scale.
    Residual,
    /// The baseline with gain_i = paper_gain_i * gain_range^a_i.
    Gains,
    /// tau = a * tau_max.
    Direct,
}

impl ActionMode {
    /// Action dimension.
    pub const fn act_dim(&self) -> usize {
        match self {
            ActionMode::Gains => 9,
            _ => 3,
        }
    }

    /// Observation dimension: the shared entries, the baseline's tau (residual and gains
    /// modes) and the previous action.
    pub fn obs_dim(&self) -> usize {
        super::observation::obs_dim(*self)
    }
}

/// The distribution of randomised episodes.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct RandomSpec {
    /// Path families to draw from.
    pub paths: FamilySet<PathFamily>,
    /// Disturbance families to draw from.
    pub disturbances: FamilySet<DisturbanceFamily>,
    /// Range of the disturbance amplitude scale relative to the paper's.
    pub disturbance_scale: [f64; 2],
    /// Maximum relative plant perturbation p (each coefficient, W and I_z in [-p, p]).
    pub perturbation: f64,
    /// Maximum along-track initial offset [m].
    pub along_offset: f64,
    /// Maximum cross-track initial offset [m].
    pub cross_offset: f64,
    /// Maximum depth initial offset [m].
    pub depth_offset: f64,
    /// Maximum initial heading error [rad].
    pub heading_error: f64,
    /// Range of the initial surge speed [m/s].
    pub speed: [f64; 2],
}

/// Reward weights (every term is reported separately).
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct RewardWeights {
    /// Weight of |x_e| [1/m].
    pub xe: f64,
    /// Weight of |y_e| [1/m].
    pub ye: f64,
    /// Weight of |z_e| [1/m].
    pub ze: f64,
    /// Weight of sum (tau_i / effort_scale_i)^2.
    pub effort: f64,
    /// Weight of mean a_i^2 (residual and gains modes).
    pub action: f64,
    /// Penalty on termination (divergence, a non-finite value, or error bounds).
    pub termination: f64,
}

/// Which scenario a (re)set draws.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub enum ScenarioKind {
    /// Draw from [`RandomSpec`].
    Random,
    /// A paper case exactly as `simulate` runs it.
    Paper(Scenario),
}

/// Environment parameters (constructor arguments), shared by every env of a batch.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct EnvParams {
    /// Action mode.
    pub mode: ActionMode,
    /// The loop template: baseline controller, dt, n_sub, options, paper gains, weights,
    /// limits (path, disturbance, perturbation and initial state are drawn per episode).
    pub base: LoopConfig,
    /// Control periods per decision.
    pub hold: u32,
    /// Decisions per episode for random scenarios.
    pub max_episode_steps: u64,
    /// Scenario of the constructor.
    pub scenario: ScenarioKind,
    /// Distribution of random scenarios.
    pub random: RandomSpec,
    /// Residual scale [N, N m, N].
    pub residual_scale: [f64; 3],
    /// Gain range (> 1): gain = paper gain * gain_range^a.
    pub gain_range: f64,
    /// Direct-mode input scale [N, N m, N].
    pub tau_max: [f64; 3],
    /// Reward weights.
    pub reward: RewardWeights,
    /// Termination bound on |y_e| [m].
    pub max_cross_track: f64,
    /// Termination bound on |z_e| [m].
    pub max_depth_error: f64,
}

impl EnvParams {
    /// Decision period [s].
    pub fn decision_period(&self) -> f64 {
        self.hold as f64 * self.base.dt
    }

    /// Lower and upper bounds of the observation (from the observation table).
    pub fn obs_bounds(&self) -> (Vec<f32>, Vec<f32>) {
        let l = super::observation::layout(self.mode);
        (
            l.iter().map(|e| e.low).collect(),
            l.iter().map(|e| e.high).collect(),
        )
    }
}
