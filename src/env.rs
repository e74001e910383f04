//! One reinforcement-learning episode of one vehicle: the action modes (residual on the
//! paper's OPSMC+DO input, gain scheduling of its Eq. 7/11/15/19 gains, direct input),
//! the randomised scenarios (paths, disturbances, plant perturbation of SPEC Section 2,
//! initial offsets), observation, reward (in the spirit of the paper's Eq. 28 IAE and
//! ISV) and episode end (SPEC Section 2 validity envelope plus error bounds).
//!
//! A zero action reproduces the baseline exactly: the loop is the same
//! [`ClosedLoop`](crate::sim::ClosedLoop) that `simulate` runs, evaluated and advanced
//! with the same operations.

// Channel loops index several per-channel arrays at once.
#![allow(clippy::needless_range_loop)]

use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::config::{check_keys, ConfigMap, ConfigValue};
use crate::control::ControllerKind;
use crate::disturbance::Disturbance;
use crate::error::{CoreError, Result};
use crate::model::ssa;
use crate::observer::ObserverGainMode;
use crate::params::{
    check_opsmc_weights, check_tau_limits, Gains, Perturbation, COEFFICIENT_NAMES, GAIN_NAMES,
};
use crate::reference::{Path, PAPER_INITIAL_STATE};
use crate::sim::{self, ClosedLoop, Evaluation, Input, LoopConfig, Metrics, Scenario};

/// Paper amplitudes of Eq. (27) per channel (u, v, w, r) [N, N, N, N m]; the scale of
/// the randomised disturbances.
pub const PAPER_AMPLITUDE: [f64; 4] = [4e3, 1e3, 2e3, 3e3];

/// Names of the nine scheduled gains (TrackGains action order).
pub const SCHEDULED_GAINS: [&str; 9] = [
    "k_x1", "k_x2", "k_y1", "k_y2", "k_u", "k_psi", "k_s1", "k_z", "k_s2",
];

/// Number of observation entries shared by every mode.
pub const OBS_BASE: usize = 22;
/// Bound of every observation entry (entries are scaled, then clipped to +-OBS_BOUND).
pub const OBS_BOUND: f32 = 10.0;

/// How the agent's action becomes the applied input.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionMode {
    /// tau = tau_base + a * residual_scale.
    Residual,
    /// The baseline with gain_i = paper_gain_i * gain_range^a_i.
    Gains,
    /// tau = a * tau_max.
    Direct,
}

impl ActionMode {
    /// Parses "residual" | "gains" | "direct".
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "residual" => Ok(ActionMode::Residual),
            "gains" => Ok(ActionMode::Gains),
            "direct" => Ok(ActionMode::Direct),
            _ => Err(CoreError::invalid(
                "mode",
                format!("{name:?}"),
                "\"residual\", \"gains\", \"direct\"",
            )),
        }
    }

    /// Action dimension.
    pub fn act_dim(&self) -> usize {
        match self {
            ActionMode::Gains => 9,
            _ => 3,
        }
    }

    /// Observation dimension: the shared entries, the baseline's tau (residual and gains
    /// modes) and the previous action.
    pub fn obs_dim(&self) -> usize {
        match self {
            ActionMode::Residual => OBS_BASE + 3 + 3,
            ActionMode::Gains => OBS_BASE + 3 + 9,
            ActionMode::Direct => OBS_BASE + 3,
        }
    }
}

/// Path families of the randomised scenarios.
pub const PATH_FAMILIES: [&str; 5] = ["paper-line", "paper-curve", "polyline", "sinusoid", "helix"];
/// Disturbance families of the randomised scenarios.
pub const DISTURBANCE_FAMILIES: [&str; 6] = [
    "paper",
    "fourier",
    "gauss-markov",
    "steps",
    "none",
    "mixture",
];

fn family_mask(v: &ConfigValue, name: &str, families: &[&str]) -> Result<u32> {
    let allowed = format!(
        "\"mix\" (all), one of {}, or a list of them",
        families
            .iter()
            .map(|f| format!("{f:?}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let one = |s: &str| -> Result<u32> {
        if s == "mix" {
            return Ok((1u32 << families.len()) - 1);
        }
        families
            .iter()
            .position(|f| *f == s)
            .map(|i| 1u32 << i)
            .ok_or_else(|| CoreError::invalid(name, format!("{s:?}"), allowed.clone()))
    };
    match v {
        ConfigValue::Str(s) => one(s),
        ConfigValue::Seq(items) if !items.is_empty() => {
            let mut m = 0;
            for it in items {
                m |= one(it.as_str(name, &allowed)?)?;
            }
            Ok(m)
        }
        _ => Err(CoreError::invalid(name, v, allowed)),
    }
}

/// The distribution of randomised episodes.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct RandomSpec {
    /// Bit mask over [`PATH_FAMILIES`].
    pub paths: u32,
    /// Bit mask over [`DISTURBANCE_FAMILIES`].
    pub disturbances: u32,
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

impl Default for RandomSpec {
    fn default() -> Self {
        RandomSpec {
            paths: (1 << PATH_FAMILIES.len()) - 1,
            disturbances: (1 << DISTURBANCE_FAMILIES.len()) - 1,
            disturbance_scale: [0.5, 1.5],
            perturbation: 0.2,
            along_offset: 20.0,
            cross_offset: 50.0,
            depth_offset: 10.0,
            heading_error: std::f64::consts::FRAC_PI_4,
            speed: [3.0, 7.0],
        }
    }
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
    /// Penalty on termination (divergence or error bounds).
    pub termination: f64,
}

impl Default for RewardWeights {
    fn default() -> Self {
        RewardWeights {
            xe: 0.01,
            ye: 0.05,
            ze: 0.5,
            effort: 0.05,
            action: 0.05,
            termination: 100.0,
        }
    }
}

/// Which scenario a (re)set draws.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub enum ScenarioKind {
    /// Draw from [`RandomSpec`].
    Random,
    /// A paper case exactly as `simulate` runs it.
    Paper(Scenario),
}

fn parse_scenario_kind(v: &ConfigValue, name: &str) -> Result<ScenarioKind> {
    let allowed = "\"random\", \"paper-line\", \"paper-curve\"";
    match v.as_str(name, allowed)? {
        "random" => Ok(ScenarioKind::Random),
        "paper-line" => Ok(ScenarioKind::Paper(Scenario::PaperLine)),
        "paper-curve" => Ok(ScenarioKind::Paper(Scenario::PaperCurve)),
        s => Err(CoreError::invalid(name, format!("{s:?}"), allowed)),
    }
}

/// Scale of the elapsed-time entry of the observation [s]: it saturates at 1 after the
/// initial transient, whatever the episode length (so a policy trained on short episodes
/// sees the same feature on long ones).
pub const TIME_SCALE: f64 = 600.0;

/// Scale of the effort term and of the tau entries of the observation [N, N m, N].
pub const TAU_SCALE: [f64; 3] = [5e3, 5e3, 5e3];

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

/// Constructor argument names the core accepts.
pub const ENV_ARGS: [&str; 32] = [
    "scenario",
    "baseline",
    "decision_period",
    "max_episode_steps",
    "dt",
    "n_sub",
    "guidance",
    "derivative",
    "observer_gains",
    "gains",
    "opsmc_weights",
    "tau_limits",
    "residual_scale",
    "gain_range",
    "tau_max",
    "path",
    "disturbance",
    "disturbance_scale",
    "perturbation",
    "max_along_offset",
    "max_cross_offset",
    "max_depth_offset",
    "max_heading_error",
    "speed_range",
    "w_xe",
    "w_ye",
    "w_ze",
    "w_effort",
    "w_action",
    "w_termination",
    "max_cross_track",
    "max_depth_error",
];

fn pos(v: &ConfigValue, name: &str) -> Result<f64> {
    let x = v.finite(name)?;
    if x > 0.0 {
        Ok(x)
    } else {
        Err(CoreError::invalid(name, v, "a finite number > 0"))
    }
}

fn nonneg(v: &ConfigValue, name: &str) -> Result<f64> {
    let x = v.finite(name)?;
    if x >= 0.0 {
        Ok(x)
    } else {
        Err(CoreError::invalid(name, v, "a finite number >= 0"))
    }
}

fn pos3(v: &ConfigValue, name: &str, what: &str) -> Result<[f64; 3]> {
    let a = match v {
        ConfigValue::Float(_) | ConfigValue::Int(_) => {
            let x = v.finite(name)?;
            [x; 3]
        }
        _ => v.floats::<3>(name, what)?,
    };
    if a.iter().all(|x| *x > 0.0) {
        Ok(a)
    } else {
        Err(CoreError::invalid(
            name,
            v,
            format!("a number or 3 numbers > 0 ({what})"),
        ))
    }
}

fn range2(v: &ConfigValue, name: &str, min: f64) -> Result<[f64; 2]> {
    let r = v.floats::<2>(name, "low, high")?;
    if r[0] >= min && r[1] >= r[0] {
        Ok(r)
    } else {
        Err(CoreError::invalid(
            name,
            v,
            format!("(low, high) with {min} <= low <= high"),
        ))
    }
}

fn int(v: &ConfigValue, name: &str, min: i64) -> Result<i64> {
    match v {
        ConfigValue::Int(i) if *i >= min => Ok(*i),
        _ => Err(CoreError::invalid(name, v, format!("an integer >= {min}"))),
    }
}

impl EnvParams {
    /// Parameters of `mode` from constructor arguments; unknown names are rejected with
    /// the list of allowed ones (`extra` names accepted by the front end are listed too).
    pub fn from_map(mode: ActionMode, map: &ConfigMap, extra: &[&str]) -> Result<Self> {
        let mut allowed: Vec<&str> = ENV_ARGS.to_vec();
        allowed.extend_from_slice(extra);
        for k in map.keys() {
            if !ENV_ARGS.contains(&k.as_str()) {
                return Err(CoreError::invalid(
                    "argument",
                    format!("{k:?}"),
                    format!("one of {}", allowed.join(", ")),
                ));
            }
        }
        let mut base = LoopConfig::default();
        let mut p = EnvParams {
            mode,
            base,
            hold: 10,
            max_episode_steps: 600,
            scenario: ScenarioKind::Random,
            random: RandomSpec::default(),
            residual_scale: [2000.0; 3],
            gain_range: 4.0,
            tau_max: [2e4; 3],
            reward: RewardWeights::default(),
            max_cross_track: 500.0,
            max_depth_error: 100.0,
        };
        let mut decision_period = 1.0;
        for (k, v) in map {
            let k = k.as_str();
            match k {
                "scenario" => p.scenario = parse_scenario_kind(v, k)?,
                "baseline" => {
                    base.controller = ControllerKind::parse(v.as_str(k, ControllerKind::NAMES)?)
                        .map_err(|_| CoreError::invalid("baseline", v, ControllerKind::NAMES))?
                }
                "decision_period" => decision_period = pos(v, k)?,
                "max_episode_steps" => p.max_episode_steps = int(v, k, 1)? as u64,
                "dt" => base.dt = pos(v, k)?,
                "n_sub" => base.n_sub = int(v, k, 1)?.min(1_000_000) as u32,
                "guidance" => {
                    base.guidance = sim::parse_guidance(v.as_str(k, "\"ppg\", \"ppg-atan2\"")?)?
                }
                "derivative" => {
                    base.derivative =
                        sim::parse_derivative(v.as_str(k, "\"filter\", \"difference\"")?)?
                }
                "observer_gains" => {
                    base.observer_gains =
                        ObserverGainMode::parse(v.as_str(k, "\"default\", \"literal-gains\"")?)?
                }
                "gains" => base.gains = parse_gains(v)?,
                "opsmc_weights" => {
                    base.opsmc_weights = check_opsmc_weights(v.floats::<3>(k, "w1, w2, w3")?)?
                }
                "tau_limits" => {
                    base.tau_limits = match v {
                        ConfigValue::Null => None,
                        _ => Some(check_tau_limits(
                            v.floats::<3>(k, "tau_u_max, tau_r_max, tau_w_max")?,
                        )?),
                    }
                }
                "residual_scale" => p.residual_scale = pos3(v, k, "tau_u, tau_r, tau_w")?,
                "gain_range" => {
                    let g = v.finite(k)?;
                    if g <= 1.0 {
                        return Err(CoreError::invalid(k, v, "a finite number > 1"));
                    }
                    p.gain_range = g;
                }
                "tau_max" => p.tau_max = pos3(v, k, "tau_u, tau_r, tau_w")?,
                "path" => p.random.paths = family_mask(v, k, &PATH_FAMILIES)?,
                "disturbance" => p.random.disturbances = family_mask(v, k, &DISTURBANCE_FAMILIES)?,
                "disturbance_scale" => p.random.disturbance_scale = range2(v, k, 0.0)?,
                "perturbation" => {
                    let x = nonneg(v, k)?;
                    if x >= 1.0 {
                        return Err(CoreError::invalid(k, v, "a number in [0, 1)"));
                    }
                    p.random.perturbation = x;
                }
                "max_along_offset" => p.random.along_offset = nonneg(v, k)?,
                "max_cross_offset" => p.random.cross_offset = nonneg(v, k)?,
                "max_depth_offset" => p.random.depth_offset = nonneg(v, k)?,
                "max_heading_error" => p.random.heading_error = nonneg(v, k)?,
                "speed_range" => p.random.speed = range2(v, k, 0.0)?,
                "w_xe" => p.reward.xe = nonneg(v, k)?,
                "w_ye" => p.reward.ye = nonneg(v, k)?,
                "w_ze" => p.reward.ze = nonneg(v, k)?,
                "w_effort" => p.reward.effort = nonneg(v, k)?,
                "w_action" => p.reward.action = nonneg(v, k)?,
                "w_termination" => p.reward.termination = nonneg(v, k)?,
                "max_cross_track" => p.max_cross_track = pos(v, k)?,
                "max_depth_error" => p.max_depth_error = pos(v, k)?,
                _ => unreachable!("keys checked above"),
            }
        }
        let ratio = decision_period / base.dt;
        let hold = ratio.round();
        if !((ratio - hold).abs() <= 1e-9 * ratio.max(1.0) && (1.0..=1e6).contains(&hold)) {
            return Err(CoreError::invalid(
                "decision_period",
                decision_period,
                format!(
                    "a whole multiple (1 to 1e6) of the control period dt = {}",
                    base.dt
                ),
            ));
        }
        p.hold = hold as u32;
        base.validate()?;
        p.base = base;
        Ok(p)
    }

    /// Decision period [s].
    pub fn decision_period(&self) -> f64 {
        self.hold as f64 * self.base.dt
    }

    /// Lower and upper bounds of the observation.
    pub fn obs_bounds(&self) -> (Vec<f32>, Vec<f32>) {
        let n = self.mode.obs_dim();
        let mut lo = vec![-OBS_BOUND; n];
        let mut hi = vec![OBS_BOUND; n];
        for i in [3, 4, 5, 6] {
            lo[i] = -1.0;
            hi[i] = 1.0;
        }
        lo[21] = 0.0;
        hi[21] = 1.0;
        // Previous action (after the baseline's tau in the residual and gains modes).
        let first_action = match self.mode {
            ActionMode::Direct => OBS_BASE,
            _ => OBS_BASE + 3,
        };
        for i in first_action..n {
            lo[i] = -1.0;
            hi[i] = 1.0;
        }
        (lo, hi)
    }
}

fn parse_gains(v: &ConfigValue) -> Result<Gains> {
    let mut g = Gains::paper();
    match v {
        ConfigValue::Null => {}
        ConfigValue::Map(m) => {
            for (k, x) in m {
                let val = x.as_f64(&format!("gains[{k:?}]"), "a finite number >= 0")?;
                g.set(k, val)?;
            }
        }
        _ => {
            return Err(CoreError::invalid(
                "gains",
                v,
                format!("a dict with keys among {}", GAIN_NAMES.join(", ")),
            ))
        }
    }
    Ok(g)
}

/// Piecewise-constant disturbance processes, updated once per control period.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct Process {
    /// Stationary standard deviation of the Gauss-Markov part per channel.
    pub gm_sigma: [f64; 4],
    /// Correlation time of the Gauss-Markov part per channel [s].
    pub gm_tau: [f64; 4],
    /// Amplitude of the random steps per channel (levels uniform in [-amp, amp]).
    pub step_amp: [f64; 4],
    /// Mean time between steps [s] (0: no steps).
    pub step_interval: f64,
    gm: [f64; 4],
    step: [f64; 4],
    gm_a: [f64; 4],
    gm_b: [f64; 4],
}

impl Process {
    fn active(&self) -> bool {
        self.gm_sigma.iter().any(|s| *s > 0.0) || self.step_interval > 0.0
    }

    fn init(&mut self, rng: &mut Xoshiro256PlusPlus) {
        for ch in 0..4 {
            let n: f64 = rng.sample(StandardNormal);
            self.gm[ch] = self.gm_sigma[ch] * n;
            self.step[ch] = if self.step_interval > 0.0 {
                self.step_amp[ch] * rng.random_range(-1.0..=1.0)
            } else {
                0.0
            };
        }
    }

    fn bias(&self) -> [f64; 4] {
        [
            self.gm[0] + self.step[0],
            self.gm[1] + self.step[1],
            self.gm[2] + self.step[2],
            self.gm[3] + self.step[3],
        ]
    }

    /// Precomputes the exact discretisation of the Gauss-Markov part over `dt`.
    fn prepare(&mut self, dt: f64) {
        for ch in 0..4 {
            if self.gm_sigma[ch] > 0.0 {
                let a = (-dt / self.gm_tau[ch]).exp();
                self.gm_a[ch] = a;
                self.gm_b[ch] = self.gm_sigma[ch] * (1.0 - a * a).sqrt();
            }
        }
    }

    /// Advances the processes by one control period (see [`Process::prepare`]): the
    /// Gauss-Markov part exactly, the steps as a Poisson process.
    fn update(&mut self, dt: f64, rng: &mut Xoshiro256PlusPlus) {
        for ch in 0..4 {
            if self.gm_sigma[ch] > 0.0 {
                let n: f64 = rng.sample(StandardNormal);
                self.gm[ch] = self.gm_a[ch] * self.gm[ch] + self.gm_b[ch] * n;
            }
        }
        if self.step_interval > 0.0 && rng.random::<f64>() < dt / self.step_interval {
            let ch = rng.random_range(0..4);
            self.step[ch] = self.step_amp[ch] * rng.random_range(-1.0..=1.0);
        }
    }
}

/// A disturbance for one episode: sinusoids plus processes.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct EpisodeDisturbance {
    /// Sinusoidal part.
    pub sines: Disturbance,
    /// Piecewise-constant part.
    pub process: Process,
}

/// What a reset fixes for one episode (the rest is drawn).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ResetOptions {
    /// Scenario override.
    pub scenario: Option<ScenarioKind>,
    /// Path: a family mask or a fixed path.
    pub path: Option<Choice<Path>>,
    /// Disturbance: a family mask or a fixed disturbance.
    pub disturbance: Option<Choice<EpisodeDisturbance>>,
    /// Perturbation: a maximum p or fixed deltas.
    pub perturbation: Option<PerturbationChoice>,
    /// Initial plant state.
    pub initial_state: Option<[f64; 8]>,
}

/// Either a family mask to draw from or a fixed value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Choice<T> {
    /// Draw from these families.
    Families(u32),
    /// Use this.
    Fixed(T),
}

/// A perturbation option.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PerturbationChoice {
    /// Draw every delta in [-p, p].
    Max(f64),
    /// These deltas.
    Fixed(Perturbation),
}

/// Names of the reset options the core accepts.
pub const RESET_OPTIONS: [&str; 5] = [
    "scenario",
    "path",
    "disturbance",
    "perturbation",
    "initial_state",
];

fn get<'a>(m: &'a ConfigMap, k: &str) -> Option<&'a ConfigValue> {
    m.get(k).filter(|v| !matches!(v, ConfigValue::Null))
}

fn req<'a>(m: &'a ConfigMap, k: &str, what: &str) -> Result<&'a ConfigValue> {
    get(m, k)
        .ok_or_else(|| CoreError::invalid(what, format!("no {k:?}"), format!("a value for {k:?}")))
}

fn parse_path(v: &ConfigValue) -> Result<Choice<Path>> {
    let name = "options[\"path\"]";
    let m = match v {
        ConfigValue::Map(m) => m,
        _ => return Ok(Choice::Families(family_mask(v, name, &PATH_FAMILIES)?)),
    };
    let ty = req(m, "type", name)?.as_str(
        "options[\"path\"][\"type\"]",
        "\"paper-line\", \"paper-curve\", \"polyline\", \"sinusoid\", \"helix\"",
    )?;
    let f =
        |k: &str| -> Result<f64> { req(m, k, name)?.finite(&format!("options[\"path\"][{k:?}]")) };
    let path = match ty {
        "paper-line" => {
            check_keys(m, name, &["type"])?;
            Path::PaperLine
        }
        "paper-curve" => {
            check_keys(m, name, &["type"])?;
            Path::PaperCurve
        }
        "polyline" => {
            check_keys(m, name, &["type", "waypoints", "speeds"])?;
            let wp = match req(m, "waypoints", name)? {
                ConfigValue::Seq(items) => items
                    .iter()
                    .map(|x| x.floats::<3>("options[\"path\"][\"waypoints\"]", "x, y, z"))
                    .collect::<Result<Vec<_>>>()?,
                other => {
                    return Err(CoreError::invalid(
                        "options[\"path\"][\"waypoints\"]",
                        other,
                        "a list of [x, y, z] points",
                    ))
                }
            };
            let sp = match req(m, "speeds", name)? {
                s @ (ConfigValue::Float(_) | ConfigValue::Int(_)) => {
                    vec![s.finite("options[\"path\"][\"speeds\"]")?; wp.len().max(1)]
                }
                other => other.float_vec("options[\"path\"][\"speeds\"]", "m/s per segment")?,
            };
            Path::polyline_through(&wp, &sp).ok_or_else(|| {
                CoreError::invalid(
                    "options[\"path\"]",
                    v,
                    format!(
                        "2 to {} distinct waypoints and one speed > 0 per segment",
                        crate::reference::MAX_SEGMENTS + 1
                    ),
                )
            })?
        }
        "sinusoid" => {
            check_keys(
                m,
                name,
                &[
                    "type", "p0", "chi", "speed", "amp", "omega", "phase", "amp_z", "omega_z",
                ],
            )?;
            let p0 = match get(m, "p0") {
                Some(x) => x.floats::<3>("options[\"path\"][\"p0\"]", "x, y, z")?,
                None => [0.0, 0.0, 20.0],
            };
            let opt = |k: &str| -> Result<f64> {
                get(m, k).map_or(Ok(0.0), |x| x.finite(&format!("options[\"path\"][{k:?}]")))
            };
            Path::Sinusoid {
                p0,
                chi: opt("chi")?,
                speed: f("speed")?,
                amp: f("amp")?,
                omega: f("omega")?,
                phase: opt("phase")?,
                amp_z: opt("amp_z")?,
                omega_z: opt("omega_z")?,
            }
        }
        "helix" => {
            check_keys(
                m,
                name,
                &[
                    "type", "cx", "cy", "radius", "omega", "phase", "z0", "climb",
                ],
            )?;
            let opt = |k: &str| -> Result<f64> {
                get(m, k).map_or(Ok(0.0), |x| x.finite(&format!("options[\"path\"][{k:?}]")))
            };
            Path::Helix {
                cx: opt("cx")?,
                cy: opt("cy")?,
                radius: f("radius")?,
                omega: f("omega")?,
                phase: opt("phase")?,
                z0: opt("z0")?,
                climb: opt("climb")?,
            }
        }
        other => {
            return Err(CoreError::invalid(
                "options[\"path\"][\"type\"]",
                format!("{other:?}"),
                "\"paper-line\", \"paper-curve\", \"polyline\", \"sinusoid\", \"helix\"",
            ))
        }
    };
    // The path must have a defined tangent at all times (PPG divides by the horizontal
    // speed): every polyline segment moves horizontally, a sinusoid's lateral speed stays
    // below its mean speed, a helix turns.
    if min_horizontal_speed(&path).partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return Err(CoreError::invalid(
            "options[\"path\"]",
            v,
            "a path whose horizontal speed never vanishes (polyline segments with \
             horizontal movement, sinusoid speed > |amp * omega|, helix radius * omega != 0)",
        ));
    }
    Ok(Choice::Fixed(path))
}

/// A lower bound of a path's horizontal speed over all times [m/s] (0 or negative: it
/// can vanish).
fn min_horizontal_speed(path: &Path) -> f64 {
    match *path {
        Path::PaperLine | Path::PaperCurve => 3.0,
        Path::Polyline { n, vel, .. } => vel[..n]
            .iter()
            .map(|v| v[0].hypot(v[1]))
            .fold(f64::INFINITY, f64::min),
        Path::Sinusoid {
            speed, amp, omega, ..
        } => speed - (amp * omega).abs(),
        Path::Helix { radius, omega, .. } => (radius * omega).abs(),
    }
}

fn parse_disturbance(v: &ConfigValue) -> Result<Choice<EpisodeDisturbance>> {
    let name = "options[\"disturbance\"]";
    let m = match v {
        ConfigValue::Map(m) => m,
        _ => {
            return Ok(Choice::Families(family_mask(
                v,
                name,
                &DISTURBANCE_FAMILIES,
            )?))
        }
    };
    let ty = req(m, "type", name)?.as_str(
        "options[\"disturbance\"][\"type\"]",
        "\"paper\", \"fourier\", \"gauss-markov\", \"steps\", \"none\"",
    )?;
    let mut d = EpisodeDisturbance::default();
    match ty {
        "none" => check_keys(m, name, &["type"])?,
        "paper" => {
            check_keys(m, name, &["type", "scale", "phases"])?;
            let scale = get(m, "scale")
                .map_or(Ok(1.0), |x| x.finite("options[\"disturbance\"][\"scale\"]"))?;
            let mut phases = [[0.0; 2]; 4];
            if let Some(p) = get(m, "phases") {
                let flat = p.floats::<8>(
                    "options[\"disturbance\"][\"phases\"]",
                    "sine and cosine phase per channel u, v, w, r",
                )?;
                for ch in 0..4 {
                    phases[ch] = [flat[2 * ch], flat[2 * ch + 1]];
                }
            }
            d.sines = Disturbance::paper_with_phases(scale, phases);
        }
        "fourier" => {
            check_keys(m, name, &["type", "terms"])?;
            let what = "options[\"disturbance\"][\"terms\"]";
            match req(m, "terms", name)? {
                ConfigValue::Seq(items) => {
                    for it in items {
                        let [ch, omega, a, b] = it.floats::<4>(what, "channel, omega, a, b")?;
                        if !(ch == ch.trunc() && (0.0..4.0).contains(&ch)) {
                            return Err(CoreError::invalid(what, it, "channel 0..3 (u, v, w, r)"));
                        }
                        if !d.sines.add_term(ch as usize, omega, a, b) {
                            return Err(CoreError::invalid(
                                what,
                                v,
                                format!(
                                    "at most {} distinct frequencies",
                                    crate::disturbance::MAX_FREQS
                                ),
                            ));
                        }
                    }
                }
                other => {
                    return Err(CoreError::invalid(
                        what,
                        other,
                        "a list of [channel, omega, a, b]",
                    ))
                }
            }
        }
        "gauss-markov" => {
            check_keys(m, name, &["type", "sigma", "tau"])?;
            d.process.gm_sigma = req(m, "sigma", name)?
                .floats::<4>("options[\"disturbance\"][\"sigma\"]", "N, N, N, N m")?;
            d.process.gm_tau =
                req(m, "tau", name)?.floats::<4>("options[\"disturbance\"][\"tau\"]", "s")?;
            if d.process.gm_sigma.iter().any(|s| *s < 0.0)
                || d.process.gm_tau.iter().any(|t| *t <= 0.0)
            {
                return Err(CoreError::invalid(
                    name,
                    v,
                    "sigma >= 0 and tau > 0 per channel",
                ));
            }
        }
        "steps" => {
            check_keys(m, name, &["type", "amplitude", "mean_interval"])?;
            d.process.step_amp = req(m, "amplitude", name)?
                .floats::<4>("options[\"disturbance\"][\"amplitude\"]", "N, N, N, N m")?;
            d.process.step_interval = pos(
                req(m, "mean_interval", name)?,
                "options[\"disturbance\"][\"mean_interval\"]",
            )?;
        }
        other => {
            return Err(CoreError::invalid(
                "options[\"disturbance\"][\"type\"]",
                format!("{other:?}"),
                "\"paper\", \"fourier\", \"gauss-markov\", \"steps\", \"none\"",
            ))
        }
    }
    Ok(Choice::Fixed(d))
}

impl ResetOptions {
    /// Parses reset options; unknown names are rejected (`extra` names accepted by the
    /// front end are listed too).
    pub fn from_map(map: &ConfigMap, extra: &[&str]) -> Result<Self> {
        let mut allowed: Vec<&str> = RESET_OPTIONS.to_vec();
        allowed.extend_from_slice(extra);
        for k in map.keys() {
            if !RESET_OPTIONS.contains(&k.as_str()) {
                return Err(CoreError::invalid(
                    "options",
                    format!("{k:?}"),
                    format!("keys among {}", allowed.join(", ")),
                ));
            }
        }
        let mut o = ResetOptions::default();
        if let Some(v) = get(map, "scenario") {
            o.scenario = Some(parse_scenario_kind(v, "options[\"scenario\"]")?);
        }
        if let Some(v) = get(map, "path") {
            o.path = Some(parse_path(v)?);
        }
        if let Some(v) = get(map, "disturbance") {
            o.disturbance = Some(parse_disturbance(v)?);
        }
        if let Some(v) = get(map, "perturbation") {
            o.perturbation = Some(match v {
                ConfigValue::Map(m) => {
                    let mut p = Perturbation::none();
                    for (k, x) in m {
                        let d = x.as_f64(
                            &format!("options[\"perturbation\"][{k:?}]"),
                            "a finite relative delta > -1",
                        )?;
                        p.set(k, d).map_err(|e| match e {
                            CoreError::InvalidParameter { value, allowed, .. } => {
                                CoreError::InvalidParameter {
                                    name: "options[\"perturbation\"]".into(),
                                    value,
                                    allowed,
                                }
                            }
                            e => e,
                        })?;
                    }
                    PerturbationChoice::Fixed(p)
                }
                _ => {
                    let x = nonneg(v, "options[\"perturbation\"]")?;
                    if x >= 1.0 {
                        return Err(CoreError::invalid(
                            "options[\"perturbation\"]",
                            v,
                            format!(
                                "a number in [0, 1) or a dict of relative deltas by name ({})",
                                COEFFICIENT_NAMES.join(", ")
                            ),
                        ));
                    }
                    PerturbationChoice::Max(x)
                }
            });
        }
        if let Some(v) = get(map, "initial_state") {
            o.initial_state =
                Some(v.floats::<8>("options[\"initial_state\"]", "x, y, z, psi, u, v, w, r")?);
        }
        Ok(o)
    }
}

fn pick(mask: u32, n: usize, rng: &mut Xoshiro256PlusPlus) -> usize {
    let count = mask.count_ones() as usize;
    let mut j = rng.random_range(0..count.max(1));
    for i in 0..n {
        if mask & (1 << i) != 0 {
            if j == 0 {
                return i;
            }
            j -= 1;
        }
    }
    0
}

fn uniform(rng: &mut Xoshiro256PlusPlus, lo: f64, hi: f64) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

/// Draws a path of family `i` (index into [`PATH_FAMILIES`]).
pub fn draw_path(i: usize, rng: &mut Xoshiro256PlusPlus) -> Path {
    use std::f64::consts::{PI, TAU};
    match i {
        0 => Path::PaperLine,
        1 => Path::PaperCurve,
        2 => {
            let n = rng.random_range(3..=6usize);
            let mut wp = [[0.0; 3]; crate::reference::MAX_SEGMENTS + 1];
            let mut speeds = [0.0; crate::reference::MAX_SEGMENTS];
            let mut chi = uniform(rng, -PI, PI);
            wp[0] = [0.0, 0.0, uniform(rng, 10.0, 40.0)];
            for j in 0..n {
                if j > 0 {
                    chi += uniform(rng, -PI / 3.0, PI / 3.0);
                }
                let len = uniform(rng, 400.0, 1500.0);
                let z = (wp[j][2] + uniform(rng, -15.0, 15.0)).clamp(5.0, 80.0);
                wp[j + 1] = [wp[j][0] + len * chi.cos(), wp[j][1] + len * chi.sin(), z];
                speeds[j] = uniform(rng, 3.0, 6.0);
            }
            Path::polyline_through(&wp[..=n], &speeds[..n]).unwrap_or(Path::PaperLine)
        }
        3 => {
            let speed = uniform(rng, 3.0, 6.0);
            let omega = uniform(rng, 0.003, 0.015);
            // Keep the lateral speed amplitude below 60 % of the mean speed.
            let amp = uniform(rng, 20.0, 300.0).min(0.6 * speed / omega);
            Path::Sinusoid {
                p0: [0.0, 0.0, uniform(rng, 10.0, 40.0)],
                chi: uniform(rng, -PI, PI),
                speed,
                amp,
                omega,
                phase: uniform(rng, 0.0, TAU),
                amp_z: uniform(rng, 0.0, 10.0),
                omega_z: uniform(rng, 0.002, 0.01),
            }
        }
        _ => {
            let speed = uniform(rng, 3.0, 6.0);
            let radius = uniform(rng, 300.0, 1200.0);
            let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
            Path::Helix {
                cx: 0.0,
                cy: 0.0,
                radius,
                omega: sign * speed / radius,
                phase: uniform(rng, 0.0, TAU),
                z0: uniform(rng, 10.0, 40.0),
                climb: uniform(rng, -0.05, 0.05),
            }
        }
    }
}

/// Draws a disturbance of family `i` (index into [`DISTURBANCE_FAMILIES`]) with
/// amplitude scale `s` relative to the paper's.
pub fn draw_disturbance(i: usize, s: f64, rng: &mut Xoshiro256PlusPlus) -> EpisodeDisturbance {
    use std::f64::consts::TAU;
    let mut d = EpisodeDisturbance::default();
    let paper = |rng: &mut Xoshiro256PlusPlus, s: f64| {
        let mut ph = [[0.0; 2]; 4];
        for p in ph.iter_mut() {
            *p = [uniform(rng, 0.0, TAU), uniform(rng, 0.0, TAU)];
        }
        Disturbance::paper_with_phases(s, ph)
    };
    let gm = |rng: &mut Xoshiro256PlusPlus, s: f64, p: &mut Process| {
        for ch in 0..4 {
            p.gm_sigma[ch] = s * PAPER_AMPLITUDE[ch];
            p.gm_tau[ch] = uniform(rng, 20.0, 200.0);
        }
    };
    let steps = |rng: &mut Xoshiro256PlusPlus, s: f64, p: &mut Process| {
        for ch in 0..4 {
            p.step_amp[ch] = 2.0 * s * PAPER_AMPLITUDE[ch];
        }
        p.step_interval = uniform(rng, 30.0, 150.0);
    };
    match i {
        0 => d.sines = paper(rng, s),
        1 => {
            for ch in 0..4 {
                let n = rng.random_range(1..=3usize);
                for _ in 0..n {
                    let omega = uniform(rng, 0.005, 0.1);
                    let amp = s * PAPER_AMPLITUDE[ch] * uniform(rng, 0.25, 1.0) * 2.0 / n as f64;
                    let ph = uniform(rng, 0.0, TAU);
                    d.sines.add_term(ch, omega, amp * ph.cos(), amp * ph.sin());
                }
            }
        }
        2 => gm(rng, s, &mut d.process),
        3 => steps(rng, s, &mut d.process),
        4 => {}
        _ => {
            d.sines = paper(rng, 0.5 * s);
            gm(rng, 0.5 * s, &mut d.process);
            steps(rng, 0.5 * s, &mut d.process);
        }
    }
    d
}

/// Outcome of one decision.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepInfo {
    /// Total reward.
    pub reward: f64,
    /// Reward terms: tracking, effort, action, termination.
    pub terms: [f64; 4],
    /// Episode ended by divergence or error bounds.
    pub terminated: bool,
    /// Episode ended by the time limit.
    pub truncated: bool,
    /// Left the validity envelope (SPEC Section 2).
    pub diverged: bool,
    /// Time at the new sample [s].
    pub t: f64,
    /// Path-frame errors x_e, y_e, z_e at the new sample (the last valid one after
    /// divergence) [m].
    pub errors: [f64; 3],
    /// Episode metrics so far (Eq. 28 over the samples stepped).
    pub metrics: Metrics,
    /// Control samples of the episode so far whose applied input was at an actuator
    /// limit in some channel (0 without limits).
    pub saturated: u64,
}

/// One vehicle's episode.
#[derive(Serialize, Deserialize, Debug, Clone)]
pub struct Env {
    cl: ClosedLoop,
    rng: Xoshiro256PlusPlus,
    process: Process,
    ev: Evaluation,
    steps: u64,
    limit: u64,
    prev_action: [f64; 9],
    done: bool,
    diverged: bool,
    saturated: u64,
}

impl Env {
    /// A new env, reset with `seed`.
    pub fn new(p: &EnvParams, seed: u64) -> Result<Self> {
        let o = ResetOptions::default();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let (cl, process) = Self::draw(p, &o, &mut rng)?;
        let mut env = Env {
            ev: cl.evaluate(),
            cl,
            rng,
            process,
            steps: 0,
            limit: 1,
            prev_action: [0.0; 9],
            done: false,
            diverged: false,
            saturated: 0,
        };
        env.start(p, &o);
        Ok(env)
    }

    fn draw(
        p: &EnvParams,
        o: &ResetOptions,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Result<(ClosedLoop, Process)> {
        let mut cfg = p.base;
        let scenario = o.scenario.unwrap_or(p.scenario);
        let mut process = Process::default();
        match scenario {
            ScenarioKind::Paper(sc) => {
                cfg.path = sc.path();
                cfg.disturbance = Disturbance::paper(1.0);
                cfg.initial_state = PAPER_INITIAL_STATE;
                cfg.perturbation = Perturbation::none();
            }
            ScenarioKind::Random => {
                let r = &p.random;
                cfg.path = match o.path {
                    Some(Choice::Fixed(path)) => path,
                    Some(Choice::Families(m)) => draw_path(pick(m, 5, rng), rng),
                    None => draw_path(pick(r.paths, 5, rng), rng),
                };
                let scale = uniform(rng, r.disturbance_scale[0], r.disturbance_scale[1]);
                let d = match o.disturbance {
                    Some(Choice::Fixed(d)) => d,
                    Some(Choice::Families(m)) => draw_disturbance(pick(m, 6, rng), scale, rng),
                    None => draw_disturbance(pick(r.disturbances, 6, rng), scale, rng),
                };
                cfg.disturbance = d.sines;
                process = d.process;
                cfg.perturbation = match o.perturbation {
                    Some(PerturbationChoice::Fixed(pp)) => pp,
                    Some(PerturbationChoice::Max(m)) => draw_perturbation(m, rng),
                    None => draw_perturbation(r.perturbation, rng),
                };
                let rp = cfg.path.eval(0.0);
                let theta = rp.dp[1].atan2(rp.dp[0]);
                let along = uniform(rng, -r.along_offset, r.along_offset);
                let cross = uniform(rng, -r.cross_offset, r.cross_offset);
                let depth = uniform(rng, -r.depth_offset, r.depth_offset);
                let head = uniform(rng, -r.heading_error, r.heading_error);
                let speed = uniform(rng, r.speed[0], r.speed[1]);
                let (st, ct) = theta.sin_cos();
                cfg.initial_state = [
                    rp.p[0] + along * ct - cross * st,
                    rp.p[1] + along * st + cross * ct,
                    rp.p[2] + depth,
                    ssa(theta + head),
                    speed,
                    0.0,
                    0.0,
                    0.0,
                ];
            }
        }
        if let Some(s) = o.initial_state {
            cfg.initial_state = s;
        }
        process.init(rng);
        process.prepare(cfg.dt);
        let mut cl = ClosedLoop::new(&cfg)?;
        cl.disturbance_mut().bias = process.bias();
        Ok((cl, process))
    }

    /// Starts an episode. With `seed`, the env's generator restarts from it; without, the
    /// episode is the generator's next draw. Invalid options return an error and change
    /// nothing. Writes the first observation into `obs` when given.
    pub fn reset(
        &mut self,
        p: &EnvParams,
        seed: Option<u64>,
        o: &ResetOptions,
        obs: Option<&mut [f32]>,
    ) -> Result<()> {
        let mut rng = match seed {
            Some(s) => Xoshiro256PlusPlus::seed_from_u64(s),
            None => self.rng.clone(),
        };
        let (cl, process) = Self::draw(p, o, &mut rng)?;
        self.cl = cl;
        self.rng = rng;
        self.process = process;
        self.start(p, o);
        if let Some(obs) = obs {
            self.observe(p, obs);
        }
        Ok(())
    }

    /// Episode counters and the first sample's evaluation of a freshly drawn loop.
    fn start(&mut self, p: &EnvParams, o: &ResetOptions) {
        self.steps = 0;
        self.limit = match o.scenario.unwrap_or(p.scenario) {
            // Paper scenarios run their full duration (3000 s).
            ScenarioKind::Paper(sc) => ((sc.t_final() / p.decision_period()).round() as u64).max(1),
            ScenarioKind::Random => p.max_episode_steps,
        };
        self.prev_action = [0.0; 9];
        self.done = false;
        self.saturated = 0;
        self.diverged = !self.cl.state_valid();
        // The initial state is finite (validated), so the first sample can always be
        // evaluated, also when it starts outside the envelope (u < 0).
        self.ev = self.cl.evaluate();
    }

    /// Time [s], errors (x_e, y_e, z_e) [m] and envelope flag of the current sample
    /// (after a reset: the episode's first).
    pub fn first_sample(&self) -> (f64, [f64; 3], bool) {
        let g = &self.ev.sample.guidance;
        (self.cl.t(), [g.xe, g.ye, g.ze], self.diverged)
    }

    /// Whether the episode has ended (terminated or truncated).
    pub fn done(&self) -> bool {
        self.done
    }

    /// The closed loop.
    pub fn closed_loop(&self) -> &ClosedLoop {
        &self.cl
    }

    /// Decisions taken in this episode.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Decisions in this episode before truncation.
    pub fn limit(&self) -> u64 {
        self.limit
    }

    /// The evaluation at the current sample (the last valid one after divergence).
    pub fn evaluation(&self) -> &Evaluation {
        &self.ev
    }

    /// Takes one decision with `action` (clipped to [-1, 1]; the caller checks it is
    /// finite and of length `act_dim`) and writes the next observation.
    pub fn step(&mut self, p: &EnvParams, action: &[f32], obs: &mut [f32]) -> StepInfo {
        let mut a = [0.0f64; 9];
        for (ai, x) in a.iter_mut().zip(action) {
            *ai = (*x as f64).clamp(-1.0, 1.0);
        }
        let mut reevaluate = false;
        let input = match p.mode {
            ActionMode::Residual => Input::Residual([
                a[0] * p.residual_scale[0],
                a[1] * p.residual_scale[1],
                a[2] * p.residual_scale[2],
            ]),
            ActionMode::Direct => Input::Direct([
                a[0] * p.tau_max[0],
                a[1] * p.tau_max[1],
                a[2] * p.tau_max[2],
            ]),
            ActionMode::Gains => {
                let paper = p.base.gains.as_array();
                let mut g = paper;
                for (j, gj) in g.iter_mut().take(9).enumerate() {
                    *gj = paper[j] * p.gain_range.powf(a[j]);
                }
                self.cl.set_control_gains(&Gains::from_array(g));
                reevaluate = true;
                Input::Residual([0.0; 3])
            }
        };
        let w = &p.reward;
        let (mut track, mut effort) = (0.0, 0.0);
        let mut n = 0u32;
        let dt = self.cl.dt();
        for j in 0..p.hold {
            if crate::sim::interrupt_requested() {
                break;
            }
            if self.diverged || !self.cl.state_valid() {
                self.diverged = true;
                break;
            }
            if j > 0 || reevaluate {
                self.ev = self.cl.evaluate();
            }
            // The error bounds end the episode at the first control sample beyond them,
            // like the validity envelope (so the decision period does not matter).
            if out_of_bounds(&self.ev, p) {
                break;
            }
            let (tau, _) = self.cl.apply(&self.ev, input);
            if let Some(l) = p.base.tau_limits {
                if (0..3).any(|i| tau[i].abs() >= l[i]) {
                    self.saturated += 1;
                }
            }
            if self.process.active() {
                self.process.update(dt, &mut self.rng);
                self.cl.disturbance_mut().bias = self.process.bias();
            }
            let g = &self.ev.sample.guidance;
            track += w.xe * g.xe.abs() + w.ye * g.ye.abs() + w.ze * g.ze.abs();
            effort += (0..3).map(|i| (tau[i] / TAU_SCALE[i]).powi(2)).sum::<f64>();
            n += 1;
        }
        self.steps += 1;
        let mut out_of_bounds = false;
        if !self.diverged && self.cl.state_valid() {
            self.ev = self.cl.evaluate();
            out_of_bounds = self::out_of_bounds(&self.ev, p);
        } else {
            self.diverged = true;
        }
        let nf = n.max(1) as f64;
        let action_term = match p.mode {
            ActionMode::Direct => 0.0,
            m => {
                let k = m.act_dim();
                -w.action * a[..k].iter().map(|x| x * x).sum::<f64>() / k as f64
            }
        };
        let terminated = self.diverged || out_of_bounds;
        let truncated = !terminated && self.steps >= self.limit;
        let terms = [
            -track / nf,
            -w.effort * effort / nf,
            action_term,
            if terminated { -w.termination } else { 0.0 },
        ];
        self.prev_action = a;
        self.done = terminated || truncated;
        self.observe(p, obs);
        StepInfo {
            reward: terms.iter().sum(),
            terms,
            terminated,
            truncated,
            diverged: self.diverged,
            t: self.cl.t(),
            errors: {
                let g = &self.ev.sample.guidance;
                [g.xe, g.ye, g.ze]
            },
            metrics: self.cl.metrics(),
            saturated: self.saturated,
        }
    }

    /// Writes the observation of the current sample (see the environment docs for the
    /// table); every entry is finite and within the bounds of [`EnvParams::obs_bounds`].
    pub fn observe(&self, p: &EnvParams, obs: &mut [f32]) {
        let s = &self.ev.sample;
        let g = &s.guidance;
        let st = &s.state;
        let beta = st[5].atan2(st[4]);
        let chi_e = st[3] + beta - g.theta;
        let psi_e = st[3] - s.refs.psi;
        let speed_ref = s.reference.dp[0].hypot(s.reference.dp[1]);
        let raw: [f64; OBS_BASE] = [
            g.xe / 50.0,
            g.ye / 50.0,
            g.ze / 10.0,
            chi_e.sin(),
            chi_e.cos(),
            psi_e.sin(),
            psi_e.cos(),
            s.smc.u_e,
            st[4] / 5.0,
            st[5],
            st[6],
            st[7] / 0.1,
            s.smc.s_psi / 0.1,
            s.smc.s_z,
            s.fhat[0] / PAPER_AMPLITUDE[0],
            s.fhat[1] / PAPER_AMPLITUDE[1],
            s.fhat[2] / PAPER_AMPLITUDE[2],
            s.fhat[3] / PAPER_AMPLITUDE[3],
            g.theta_dot / 0.01,
            speed_ref / 5.0,
            s.reference.dp[2] / 0.5,
            (self.cl.t() / TIME_SCALE).min(1.0),
        ];
        let b = OBS_BOUND as f64;
        let mut put = |i: usize, x: f64, bound: f64| {
            obs[i] = if x.is_finite() {
                x.clamp(-bound, bound) as f32
            } else {
                0.0
            };
        };
        for (i, x) in raw.iter().enumerate() {
            put(i, *x, b);
        }
        let mut i = OBS_BASE;
        if p.mode != ActionMode::Direct {
            for c in 0..3 {
                put(i, s.tau_base[c] / TAU_SCALE[c], b);
                i += 1;
            }
        }
        let k = p.mode.act_dim();
        for c in 0..k {
            put(i, self.prev_action[c], 1.0);
            i += 1;
        }
    }
}

/// Whether a sample is beyond the termination bounds on |y_e| and |z_e|.
#[inline]
fn out_of_bounds(ev: &Evaluation, p: &EnvParams) -> bool {
    let g = &ev.sample.guidance;
    g.ye.abs() > p.max_cross_track || g.ze.abs() > p.max_depth_error
}

fn draw_perturbation(p: f64, rng: &mut Xoshiro256PlusPlus) -> Perturbation {
    let mut out = Perturbation::none();
    if p > 0.0 {
        for d in out.deltas.iter_mut() {
            *d = rng.random_range(-p..=p);
        }
    }
    out
}
