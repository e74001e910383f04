//! One vehicle's episode: reset (draw or fix a scenario), step (one decision of `hold`
//! control periods) and episode end: the closed loop's validity envelope
//! ([`ClosedLoop::state_valid`], SPEC Section 2), a value that would be non-finite, and
//! the error bounds. Nothing non-finite is ever written to an observation, a reward or an
//! info: such a value ends the episode as diverged first.//!
//! This file holds the episode's state, its reset and its observation; one decision, for
//! one env or a pack of envs in SIMD lanes, is `decision.rs`.

mod decision;

pub use decision::step_pack;

use crate::math::kernels;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use super::args::{EnvParams, ScenarioKind};
use super::observation::{has_tau_base, put, quantities, BASE, OBS_BASE, TAU_BASE};
use super::scenario::{
    draw_disturbance, draw_path, draw_perturbation, uniform, Choice, PerturbationChoice, ResetPlan,
};
use crate::closed_loop::{ClosedLoop, Evaluation, Metrics};
use crate::error::Result;
use crate::mission::paper::PAPER_DURATION;
use crate::mission::paper::PAPER_INITIAL_STATE;
use crate::physics::disturbance::{Disturbance, PreparedDisturbance, Process};
use crate::physics::model::ssa;
use crate::physics::params::Perturbation;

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
    /// Left the validity envelope (SPEC Section 2) or met a non-finite value.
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
    ev: Evaluation,
    steps: u64,
    limit: u64,
    /// The last decision's clipped action: f32 values (the clipped f32 inputs), so f32
    /// storage is exact.
    prev_action: [f32; 9],
    done: bool,
    diverged: bool,
    saturated: u64,
}

fn finite_or_zero<const N: usize>(v: [f64; N]) -> [f64; N] {
    v.map(|x| if x.is_finite() { x } else { 0.0 })
}

impl Env {
    /// A new env, reset with `seed`.
    pub fn new(p: &EnvParams, seed: u64) -> Result<Self> {
        let o = ResetPlan::default();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let cl = Self::draw(p, &o, &mut rng)?;
        let mut env = Env {
            ev: cl.evaluate(),
            cl,
            rng,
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

    fn draw(p: &EnvParams, o: &ResetPlan, rng: &mut Xoshiro256PlusPlus) -> Result<ClosedLoop> {
        let mut cfg = p.base;
        let mut process = Process::default();
        match o.scenario.unwrap_or(p.scenario) {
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
                    Some(Choice::Families(m)) => draw_path(m.pick(rng), rng),
                    None => draw_path(r.paths.pick(rng), rng),
                };
                let scale = uniform(rng, r.disturbance_scale[0], r.disturbance_scale[1]);
                let d = match o.disturbance {
                    Some(Choice::Fixed(d)) => d,
                    Some(Choice::Families(m)) => draw_disturbance(m.pick(rng), scale, rng),
                    None => draw_disturbance(r.disturbances.pick(rng), scale, rng),
                };
                cfg.disturbance = d.sines;
                process = d.process;
                cfg.perturbation = match o.perturbation {
                    Some(PerturbationChoice::Fixed(pp)) => pp,
                    Some(PerturbationChoice::Max(m)) => draw_perturbation(m, rng),
                    None => draw_perturbation(r.perturbation, rng),
                };
                let rp = cfg.path.eval(0.0);
                let theta = kernels::atan2(rp.dp[1], rp.dp[0]);
                let along = uniform(rng, -r.along_offset, r.along_offset);
                let cross = uniform(rng, -r.cross_offset, r.cross_offset);
                let depth = uniform(rng, -r.depth_offset, r.depth_offset);
                let head = uniform(rng, -r.heading_error, r.heading_error);
                let speed = uniform(rng, r.speed[0], r.speed[1]);
                let (st, ct) = kernels::sin_cos(theta);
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
        cl.set_process(process);
        Ok(cl)
    }

    /// Starts an episode. With `seed`, the env's generator restarts from it; without, the
    /// episode is the generator's next draw. Invalid options return an error and change
    /// nothing. Writes the first observation into `obs` when given.
    pub fn reset(
        &mut self,
        p: &EnvParams,
        seed: Option<u64>,
        o: &ResetPlan,
        obs: Option<&mut [f32]>,
    ) -> Result<()> {
        let mut rng = match seed {
            Some(s) => Xoshiro256PlusPlus::seed_from_u64(s),
            None => self.rng.clone(),
        };
        let cl = Self::draw(p, o, &mut rng)?;
        self.cl = cl;
        self.rng = rng;
        self.start(p, o);
        if let Some(obs) = obs {
            self.observe(p, obs);
        }
        Ok(())
    }

    /// Episode counters and the first sample's evaluation of a freshly drawn loop.
    fn start(&mut self, p: &EnvParams, o: &ResetPlan) {
        self.steps = 0;
        self.limit = match o.scenario.unwrap_or(p.scenario) {
            // Paper scenarios run their full duration.
            ScenarioKind::Paper(_) => {
                ((PAPER_DURATION / p.decision_period()).round() as u64).max(1)
            }
            ScenarioKind::Random => p.max_episode_steps,
        };
        self.prev_action = [0.0; 9];
        self.done = false;
        self.saturated = 0;
        // The initial state is finite (validated), so the first sample can always be
        // evaluated, also when it starts outside the envelope.
        let finite = self.cl.evaluate_into(&mut self.ev);
        self.diverged = !self.cl.state_valid() || !finite;
    }

    /// Time [s], errors (x_e, y_e, z_e) [m] and envelope flag of the current sample
    /// (after a reset: the episode's first).
    pub fn first_sample(&self) -> (f64, [f64; 3], bool) {
        let g = &self.ev.sample.guidance;
        (
            self.cl.t(),
            finite_or_zero([g.xe, g.ye, g.ze]),
            self.diverged,
        )
    }

    /// Control samples of the episode so far whose applied input was at an actuator
    /// limit (as [`StepInfo::saturated`] reports it).
    pub fn saturated(&self) -> u64 {
        self.saturated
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

    /// The plant state to report: the loop's, or after a blow-up inside a period (when
    /// that is non-finite) the current sample's, the last one inside the envelope.
    pub fn state(&self) -> [f64; 8] {
        let s = self.cl.state();
        if s.iter().all(|v| v.is_finite()) {
            s
        } else {
            self.ev.sample.state
        }
    }

    /// Heap bytes of this env as the allocator holds them (the closed loop's compact path
    /// and disturbance; at most [`Env::MAX_HEAP_BYTES`]).
    pub fn heap_bytes(&self) -> usize {
        self.cl.track().heap_bytes() + self.cl.disturbance().heap_bytes()
    }

    /// The most [`Env::heap_bytes`] can be.
    pub const MAX_HEAP_BYTES: usize =
        crate::mission::reference::Track::MAX_HEAP_BYTES + PreparedDisturbance::MAX_HEAP_BYTES;

    /// The invariants of a loaded state: finite generator-independent values, the
    /// control period of `p`, a well-formed compact disturbance and path
    /// ([`PreparedDisturbance::is_valid`](crate::physics::disturbance::PreparedDisturbance::is_valid),
    /// [`Track::is_valid`](crate::mission::reference::Track::is_valid)), counters in range. A diverged episode may hold a
    /// non-finite plant state; it is reset before it is stepped again.
    pub fn check(&self, p: &EnvParams) -> bool {
        let finite_state = self.cl.augmented_state().iter().all(|x| x.is_finite());
        (finite_state || (self.done && self.diverged))
            && self.cl.dt() == p.base.dt
            && self.cl.process().is_finite()
            && self.cl.disturbance().is_valid()
            && self.cl.track().is_valid()
            && self.prev_action.iter().all(|x| (-1.0..=1.0).contains(x))
            && self.limit >= 1
            && self.steps <= self.limit
    }

    /// Writes the observation of the current sample (the table of
    /// [`observation`](super::observation)); every entry is finite and within the
    /// bounds of [`EnvParams::obs_bounds`].
    #[inline(always)]
    pub fn observe(&self, p: &EnvParams, obs: &mut [f32]) {
        self.observe_with(p, &quantities(&self.ev.sample, self.cl.t()), obs);
    }

    /// [`Env::observe`] with the sample's [`quantities`] `q` given (a pack computes its
    /// envs' side by side, [`quantities_pack`]).
    #[inline(always)]
    fn observe_with(&self, p: &EnvParams, q: &[f64; OBS_BASE], obs: &mut [f32]) {
        let s = &self.ev.sample;
        for ((o, r), x) in obs.iter_mut().zip(&BASE).zip(q) {
            *o = put(r, *x);
        }
        let mut i = OBS_BASE;
        if has_tau_base(p.mode) {
            for (r, x) in TAU_BASE.iter().zip(s.tau_base.to_array()) {
                if let Some(o) = obs.get_mut(i) {
                    *o = put(r, x);
                }
                i += 1;
            }
        }
        for x in self.prev_action.iter().take(p.mode.act_dim()) {
            if let Some(o) = obs.get_mut(i) {
                *o = if x.is_finite() {
                    x.clamp(-1.0, 1.0)
                } else {
                    0.0
                };
            }
            i += 1;
        }
    }
}
