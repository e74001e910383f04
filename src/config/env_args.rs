//! The arguments of the env constructors and the vector env ([`EnvArgs`]) and their
//! conversion into the episode's runtime [`EnvParams`].

use std::collections::BTreeMap;

use crate::batch::limits::*;
use crate::batch::Autoreset;
use crate::closed_loop::LoopConfig;
use crate::control::filter::DerivativeMode;
use crate::control::guidance::GuidanceLaw;
use crate::control::observer::ObserverGainMode;
use crate::control::smc::ControllerKind;
use crate::env::scenario::Family;
use crate::env::{
    ActionMode, DisturbanceFamily, EnvParams, FamilySet, PathFamily, RandomSpec, RewardWeights,
};
use crate::error::{fmt_num, CoreError, Result};
use crate::physics::params::DEFAULT_OPSMC_WEIGHTS;

use super::declare::with_loop_options;
use super::names::{EnvScenario, RenderMode};
use super::ranges::{check, count, range2};
use super::values::{gains_from, n_sub, opsmc, tau_limits, NoSpec, Numbers, Pick};

/// Path families of the env constructor.
pub type PathFamilies = Pick<PathFamily, NoSpec>;
/// Disturbance families of the env constructor.
pub type DisturbanceFamilies = Pick<DisturbanceFamily, NoSpec>;

with_loop_options! {
    /// The arguments of the env constructors (`TrackResidual`, `TrackGains`, `TrackDirect`),
    /// of the vector env and of SB3's `TrackVecEnv`. The front-end names `render_mode`,
    /// `num_envs`, `num_threads` and `autoreset_mode` are declared here (validated, listed
    /// in messages, in `defaults()`); the core's episode ignores `render_mode`, and a front
    /// end that has no batch rejects `num_envs != 1` itself.
    #[rustfmt::skip]
    pub struct EnvArgs {[
        scenario: EnvScenario = EnvScenario::Random;
            "str", "\"random\", \"paper-line\", \"paper-curve\"";
        baseline: ControllerKind = ControllerKind::OpsmcDo;
            "str", "baseline controller: \"opsmc_do\", \"smc_do\", \"smc\"";
        decision_period: f64 = 1.0;
            "float", "seconds per decision, a whole multiple of dt",
            range(1e-4, 1e3, "s", "a whole multiple of dt");
        max_episode_steps: u64 = 600;
            "int", "decisions per random episode";
    ][
        residual_scale: Numbers = Numbers(vec![2000.0; 3]);
            "float or 3 floats", "residual per unit action [N, N m, N]",
            range(1e-3, 1e6, "N, N m, N", "a number or 3 numbers");
        gain_range: f64 = 4.0;
            "float", "gain factor range [1/gain_range, gain_range]",
            range(1.01, 100.0, "1", "gain = paper gain * gain_range^a");
        tau_max: Numbers = Numbers(vec![2e4; 3]);
            "float or 3 floats", "direct-mode input per unit action",
            range(1e-3, 1e6, "N, N m, N", "a number or 3 numbers");
        path: PathFamilies = Pick::Families(PathFamily::ALL.to_vec());
            "str or list", "path families of random scenarios";
        disturbance: DisturbanceFamilies = Pick::Families(DisturbanceFamily::ALL.to_vec());
            "str or list", "disturbance families of random scenarios";
        disturbance_scale: Vec<f64> = vec![0.5, 1.5];
            "2 floats", "amplitude scale range",
            range(0.0, 10.0, "1", "[low, high], low <= high");
        perturbation: f64 = 0.2;
            "float", "maximum relative plant perturbation",
            range(0.0, 0.9, "1", "maximum relative delta p");
        max_along_offset: f64 = 20.0;
            "float", "initial along-track offset [m]",
            range(0.0, 1e4, "m", "");
        max_cross_offset: f64 = 50.0;
            "float", "initial cross-track offset [m]",
            range(0.0, 1e4, "m", "");
        max_depth_offset: f64 = 10.0;
            "float", "initial depth offset [m]",
            range(0.0, 1e3, "m", "");
        max_heading_error: f64 = std::f64::consts::FRAC_PI_4;
            "float", "initial heading error [rad]",
            range(0.0, std::f64::consts::PI, "rad", "");
        speed_range: Vec<f64> = vec![3.0, 7.0];
            "2 floats", "initial surge speed [m/s]",
            range(0.0, 25.0, "m/s", "[low, high], low <= high");
        w_xe: f64 = 0.01;
            "float", "reward weight of abs(x_e) [1/m]",
            range(0.0, 1e3, "1/m", "");
        w_ye: f64 = 0.05;
            "float", "reward weight of abs(y_e) [1/m]",
            range(0.0, 1e3, "1/m", "");
        w_ze: f64 = 0.5;
            "float", "reward weight of abs(z_e) [1/m]",
            range(0.0, 1e3, "1/m", "");
        w_effort: f64 = 0.05;
            "float", "reward weight of the effort",
            range(0.0, 1e3, "1", "");
        w_action: f64 = 0.05;
            "float", "reward weight of the action",
            range(0.0, 1e3, "1", "");
        w_termination: f64 = 100.0;
            "float", "termination penalty",
            range(0.0, 1e6, "1", "the termination penalty");
        max_cross_track: f64 = 500.0;
            "float", "termination bound on abs(y_e) [m]",
            range(0.1, 1e7, "m", "1e6 and above: no bound in practice");
        max_depth_error: f64 = 100.0;
            "float", "termination bound on abs(z_e) [m]",
            range(0.1, 1e7, "m", "1e6 and above: no bound in practice");
        render_mode: Option<RenderMode> = None;
            "str or None", "\"rgb_array\" or \"human\"";
        num_envs: u64 = 1;
            "int", "1 (vector envs: the batch size)";
        num_threads: u64 = 1;
            "int", "vector envs: threads of the batch";
        autoreset_mode: Autoreset = Autoreset::NextStep;
            "str", "vector envs: \"next-step\", \"same-step\" or \"park\"";
    ]}
}

fn families<F: Family>(p: &Pick<F, NoSpec>) -> FamilySet<F> {
    match p {
        Pick::Families(v) => FamilySet::from_list(v),
        Pick::Spec(s) => match *s {},
    }
}

impl EnvArgs {
    /// Checks every value.
    pub fn validate(&self, mode: ActionMode) -> Result<()> {
        self.params(mode).map(|_| ())
    }

    /// Envs, threads and autoreset mode of a batch (validated against the caps).
    pub fn batch(&self) -> Result<(usize, usize, Autoreset)> {
        let n = check_num_envs("num_envs", self.num_envs)?;
        let t = count("num_threads", self.num_threads, 1, MAX_THREADS)? as usize;
        Ok((n, t, self.autoreset_mode))
    }

    /// The validated runtime parameters of `mode`.
    pub fn params(&self, mode: ActionMode) -> Result<EnvParams> {
        let base = LoopConfig {
            controller: self.baseline,
            dt: check("dt", "dt", self.dt)?,
            n_sub: n_sub("n_sub", self.n_sub)?,
            guidance: self.guidance,
            derivative: self.derivative,
            observer_gains: self.observer_gains,
            gains: gains_from("gains", &self.gains)?,
            opsmc_weights: opsmc("opsmc_weights", &self.opsmc_weights)?,
            tau_limits: tau_limits("tau_limits", &self.tau_limits)?,
            ..LoopConfig::default()
        };
        let dp = check("decision_period", "decision_period", self.decision_period)?;
        let ratio = dp / base.dt;
        let hold = ratio.round();
        if !((ratio - hold).abs() <= 1e-9 * ratio.max(1.0) && hold >= 1.0) {
            return Err(CoreError::invalid(
                "decision_period",
                fmt_num(dp),
                format!(
                    "a whole multiple of the control period dt = {}",
                    fmt_num(base.dt)
                ),
            ));
        }
        count(
            "max_episode_steps",
            self.max_episode_steps,
            1,
            MAX_EPISODE_STEPS,
        )?;
        self.batch()?;
        base.validate()?;
        let c = |k: &str, x: f64| check(k, k, x);
        Ok(EnvParams {
            mode,
            base,
            hold: hold as u32,
            max_episode_steps: self.max_episode_steps,
            scenario: self.scenario.value(),
            random: RandomSpec {
                paths: families(&self.path),
                disturbances: families(&self.disturbance),
                disturbance_scale: range2(
                    "disturbance_scale",
                    "disturbance_scale",
                    &self.disturbance_scale,
                )?,
                perturbation: c("perturbation", self.perturbation)?,
                along_offset: c("max_along_offset", self.max_along_offset)?,
                cross_offset: c("max_cross_offset", self.max_cross_offset)?,
                depth_offset: c("max_depth_offset", self.max_depth_offset)?,
                heading_error: c("max_heading_error", self.max_heading_error)?,
                speed: range2("speed_range", "speed_range", &self.speed_range)?,
            },
            residual_scale: self
                .residual_scale
                .three("residual_scale", "residual_scale")?,
            gain_range: c("gain_range", self.gain_range)?,
            tau_max: self.tau_max.three("tau_max", "tau_max")?,
            reward: RewardWeights {
                xe: c("w_xe", self.w_xe)?,
                ye: c("w_ye", self.w_ye)?,
                ze: c("w_ze", self.w_ze)?,
                effort: c("w_effort", self.w_effort)?,
                action: c("w_action", self.w_action)?,
                termination: c("w_termination", self.w_termination)?,
            },
            max_cross_track: c("max_cross_track", self.max_cross_track)?,
            max_depth_error: c("max_depth_error", self.max_depth_error)?,
        })
    }
}
