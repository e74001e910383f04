//! One vehicle's episode: reset (draw or fix a scenario), step (one decision of `hold`
//! control periods) and episode end: the closed loop's validity envelope
//! ([`ClosedLoop::state_valid`], SPEC Section 2), a value that would be non-finite, and
//! the error bounds. Nothing non-finite is ever written to an observation, a reward or an
//! info: such a value ends the episode as diverged first.

use crate::control::guidance::AngleCache;
use crate::math::kernels;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use super::args::{ActionMode, EnvParams, ScenarioKind, SCHEDULED_GAINS};
use super::observation::{
    has_tau_base, put, quantities, quantities_pack, BASE, OBS_BASE, TAU_BASE,
};
use super::reward::Accum;
use super::scenario::{
    draw_disturbance, draw_path, draw_perturbation, uniform, Choice, PerturbationChoice, ResetPlan,
};
use crate::closed_loop::{ClosedLoop, Evaluation, Hold, Input, Metrics, Pack, PackFixed};
use crate::error::Result;
use crate::mission::paper::PAPER_DURATION;
use crate::mission::paper::PAPER_INITIAL_STATE;
use crate::physics::disturbance::{Disturbance, PreparedDisturbance, Process};
use crate::physics::model::{ssa, Tau};
use crate::physics::params::{Gains, Perturbation};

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

    /// Takes one decision with `action` (clipped to [-1, 1]; the caller checks it is
    /// finite and of length `act_dim`) and writes the next observation. Compiled for the
    /// level's one-vehicle code ([`crate::math::lanes::Level::one_vehicle`]; the same bits).
    pub fn step(&mut self, p: &EnvParams, action: &[f32], obs: &mut [f32]) -> StepInfo {
        crate::math::lanes::compiled_for(
            crate::math::lanes::level().one_vehicle(),
            #[inline(always)]
            || {
                let mut out = [StepInfo::default()];
                let fixed = &mut PackFixed::default();
                step_pack::<f64, 1>(&mut [Some(self)], p, &[action], &mut [obs], &mut out, fixed);
                out[0]
            },
        )
    }

    /// The start of a decision: the clipped action and the input it sets (gain
    /// scheduling assigns the gains here).
    #[inline(always)]
    fn begin(&mut self, p: &EnvParams, action: &[f32]) -> Decision {
        let mut a = [0.0f64; 9];
        for (ai, x) in a.iter_mut().zip(action) {
            *ai = (*x as f64).clamp(-1.0, 1.0);
        }
        let mut reevaluate = false;
        let input = match p.mode {
            ActionMode::Residual => Input::Residual(Tau::from_array([
                a[0] * p.residual_scale[0],
                a[1] * p.residual_scale[1],
                a[2] * p.residual_scale[2],
            ])),
            ActionMode::Direct => Input::Direct(Tau::from_array([
                a[0] * p.tau_max[0],
                a[1] * p.tau_max[1],
                a[2] * p.tau_max[2],
            ])),
            ActionMode::Gains => {
                // The scheduled gains are the first nine of GAIN_NAMES (tested); finite and
                // >= 0 inside the validated gain and gain_range ranges.
                let mut g = p.base.gains.as_array();
                for (gj, aj) in g.iter_mut().zip(&a[..SCHEDULED_GAINS.len()]) {
                    *gj *= kernels::pow(p.gain_range, *aj);
                }
                self.cl.set_control_gains(&Gains::from_array(g));
                reevaluate = true;
                Input::Residual(Tau::ZERO)
            }
        };
        Decision {
            a,
            input,
            reevaluate,
            acc: Accum::default(),
            running: true,
            tau: [0.0; 3],
        }
    }

    /// Control period `j` of a decision, first part: the interrupt and envelope checks.
    /// Returns `None` (and stops the decision) when the decision ends before period `j`,
    /// else whether the sample needs a new evaluation (every period but a decision's
    /// first, and the first too after gain scheduling).
    #[inline(always)]
    fn pre_period(&mut self, d: &mut Decision, j: u32) -> Option<bool> {
        if !d.running {
            return None;
        }
        d.running = false;
        // Ctrl-C in Python (see crate::closed_loop::set_interrupt): stop at this sample.
        if crate::closed_loop::interrupt_requested() {
            return None;
        }
        if self.diverged || !self.cl.state_valid() {
            self.diverged = true;
            return None;
        }
        Some(j > 0 || d.reevaluate)
    }

    /// Control period `j` of a decision after [`Env::pre_period`], with `fresh` =
    /// whether the sample's new evaluation is finite when it asked for one (see
    /// [`evaluate_some`]: a finite one is in `self.ev` already): the evaluation and
    /// error-bound checks, then [`ClosedLoop::commit`]. Returns the period's hold, or
    /// `None` (and stops the decision) when the decision ends before the period.
    #[inline(always)]
    fn take_period(
        &mut self,
        p: &EnvParams,
        d: &mut Decision,
        fresh: Option<bool>,
    ) -> Option<Hold> {
        if fresh == Some(false) {
            self.diverged = true;
            return None;
        }
        // The error bounds end the episode at the first control sample beyond them,
        // like the validity envelope (so the decision period does not matter).
        if out_of_bounds(&self.ev, p) {
            return None;
        }
        let Some((tau, hold)) = self.cl.commit(&self.ev, d.input) else {
            // A non-finite input ends the episode as diverged (SPEC revision 2).
            self.diverged = true;
            return None;
        };
        d.running = true;
        d.tau = tau.to_array();
        Some(hold)
    }

    /// Control period `j` of a decision after the integration: saturation count, the
    /// disturbance processes, the reward terms.
    #[inline(always)]
    fn after_period(&mut self, p: &EnvParams, d: &mut Decision) {
        let tau = d.tau;
        if let Some(l) = p.base.tau_limits {
            if (0..3).any(|i| tau[i].abs() >= l[i]) {
                self.saturated += 1;
            }
        }
        self.cl.advance_process(&mut self.rng);
        d.acc.add(&p.reward, &self.ev.sample.guidance, &tau);
    }

    /// The end of a decision, with `fresh` as in [`Env::take_period`] for the next
    /// sample's evaluation: its checks, the reward, termination and truncation; writes
    /// the observation, from the sample's [`quantities`] `q`.
    #[inline(always)]
    fn finish(
        &mut self,
        p: &EnvParams,
        d: &Decision,
        fresh: Option<bool>,
        q: &[f64; OBS_BASE],
        obs: &mut [f32],
    ) -> StepInfo {
        self.steps += 1;
        let mut out_of_bounds = false;
        if let (Some(finite), false) = (fresh, self.diverged) {
            if finite {
                out_of_bounds = self::out_of_bounds(&self.ev, p);
            } else {
                self.diverged = true;
            }
        } else {
            self.diverged = true;
        }
        // The closed loop ends a run before a metric could overflow (ClosedLoop::apply).
        let metrics = self.cl.metrics();
        debug_assert!(metrics.is_finite());
        let (terms, finite) = d
            .acc
            .terms(&p.reward, p.mode, &d.a, self.diverged || out_of_bounds);
        self.diverged |= !finite;
        let terminated = self.diverged || out_of_bounds;
        let truncated = !terminated && self.steps >= self.limit;
        // Exact: a[i] is an f32 input clipped to [-1, 1].
        self.prev_action = d.a.map(|x| x as f32);
        self.done = terminated || truncated;
        self.observe_with(p, q, obs);
        let g = &self.ev.sample.guidance;
        StepInfo {
            reward: terms.iter().sum(),
            terms,
            terminated,
            truncated,
            diverged: self.diverged,
            t: self.cl.t(),
            errors: finite_or_zero([g.xe, g.ye, g.ze]),
            metrics,
            saturated: self.saturated,
        }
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

/// Whether a sample is beyond the termination bounds on |y_e| and |z_e|.
#[inline]
fn out_of_bounds(ev: &Evaluation, p: &EnvParams) -> bool {
    let g = &ev.sample.guidance;
    g.ye.abs() > p.max_cross_track || g.ze.abs() > p.max_depth_error
}

/// A decision in progress, between its control periods.
struct Decision {
    a: [f64; 9],
    input: Input,
    reevaluate: bool,
    acc: Accum,
    running: bool,
    tau: [f64; 3],
}

/// Takes one decision in each env of `envs` (the `Some` entries, 1 to `L`, first) with
/// its action (as [`Env::step`] does, one env at a time), integrating their control
/// periods side by side in the `L = R::LANES` lanes of `R` ([`integrate_pack`]); writes
/// each env's observation and outcome. An env whose decision ended early (divergence,
/// error bounds) leaves the pack; the others go on. The same function is [`Env::step`]
/// with `R = f64`, so every dispatch level gives the same bits. `fixed` is a buffer for
/// the pack's fixed coefficients: any [`PackFixed`], one reused from pack to pack included
/// (its layout is forgotten first, so the results do not depend on it).
#[inline(always)]
pub fn step_pack<R: Pack<L>, const L: usize>(
    envs: &mut [Option<&mut Env>; L],
    p: &EnvParams,
    actions: &[&[f32]],
    obs: &mut [&mut [f32]],
    out: &mut [StepInfo],
    fixed: &mut PackFixed<R>,
) {
    let n = envs.iter().take_while(|e| e.is_some()).count();
    let mut dec: [Option<Decision>; L] = std::array::from_fn(|_| None);
    for ((e, d), a) in envs.iter_mut().flatten().zip(dec.iter_mut()).zip(actions) {
        *d = Some(e.begin(p, a));
    }
    let mut holds = [Hold::default(); L];
    let mut f0 = [[0.0; 4]; L];
    // The pack's fixed coefficients, laid out at the first period and reused while the
    // same loops go on (the decision's gains are set by `begin`). The caller's buffer
    // is reused from pack to pack (built once, not per pack), its layout forgotten.
    fixed.forget();
    for j in 0..p.hold {
        // The envelope checks, then one evaluation of the samples that need one.
        let mut go = [false; L];
        let mut want = [false; L];
        for (k, (e, d)) in envs.iter_mut().flatten().zip(dec.iter_mut()).enumerate() {
            if let Some(d) = d {
                if let Some(w) = e.pre_period(d, j) {
                    go[k] = true;
                    want[k] = w;
                }
            }
        }
        if !go.iter().any(|g| *g) {
            break;
        }
        let fresh = evaluate_some::<R, L>(envs, &want, &mut fixed.angles);
        let mut active = [false; L];
        let mut m = 0;
        for (k, (e, d)) in envs.iter_mut().flatten().zip(dec.iter_mut()).enumerate() {
            if let (Some(d), true) = (d, go[k]) {
                if let Some(h) = e.take_period(p, d, fresh[k]) {
                    holds[m] = h;
                    active[k] = true;
                    m += 1;
                }
            }
        }
        if m == 0 {
            break;
        }
        {
            let mut loops: [Option<&mut ClosedLoop>; L] = std::array::from_fn(|_| None);
            for (slot, e) in loops.iter_mut().zip(
                envs.iter_mut()
                    .flatten()
                    .zip(active)
                    .filter(|(_, a)| *a)
                    .map(|(e, _)| e),
            ) {
                *slot = Some(&mut e.cl);
            }
            R::integrate(&mut loops, &holds[..m], &mut f0, fixed);
        }
        for ((e, d), a) in envs.iter_mut().flatten().zip(dec.iter_mut()).zip(active) {
            if let (Some(d), true) = (d, a) {
                e.after_period(p, d);
            }
        }
    }
    // The next sample's evaluation, where the state is valid.
    let mut want = [false; L];
    for (k, e) in envs.iter().flatten().enumerate() {
        want[k] = !e.diverged && e.cl.state_valid();
    }
    let fresh = evaluate_some::<R, L>(envs, &want, &mut fixed.angles);
    // The observations' quantities side by side (lanes past the envs repeat env 0).
    let q = {
        let Some(first) = envs[0].as_deref() else {
            return;
        };
        let mut samples = [&first.ev.sample; L];
        let mut ts = [first.cl.t(); L];
        for ((s, t), e) in samples
            .iter_mut()
            .zip(ts.iter_mut())
            .zip(envs.iter().flatten())
        {
            *s = &e.ev.sample;
            *t = e.cl.t();
        }
        quantities_pack::<R, L>(&samples, &ts)
    };
    for ((((k, e), d), o), r) in envs
        .iter_mut()
        .flatten()
        .enumerate()
        .zip(dec.iter())
        .zip(obs.iter_mut())
        .zip(out.iter_mut())
        .take(n)
    {
        if let Some(d) = d {
            *r = e.finish(p, d, fresh[k], &q[k], o);
        }
    }
}

/// [`evaluate_pack`] of the envs of `envs` selected by `want`, each finite evaluation
/// written straight into its env's `ev` (a non-finite one leaves `ev` as it was, the last
/// sample's, for the observation of the diverged episode). Returns per env whether its
/// evaluation was finite (`None` where not wanted).
#[inline(always)]
fn evaluate_some<R: Pack<L>, const L: usize>(
    envs: &mut [Option<&mut Env>; L],
    want: &[bool; L],
    angles: &mut AngleCache<R>,
) -> [Option<bool>; L] {
    let mut loops: [Option<&ClosedLoop>; L] = [None; L];
    let mut outs: [Option<&mut Evaluation>; L] = std::array::from_fn(|_| None);
    let mut at = [0; L];
    let mut w = 0;
    for (k, e) in envs.iter_mut().enumerate() {
        if let (Some(e), true) = (e, want[k]) {
            let Env { cl, ev, .. } = &mut **e;
            loops[w] = Some(&*cl);
            outs[w] = Some(ev);
            at[w] = k;
            w += 1;
        }
    }
    let mut fresh = [None; L];
    if w > 0 {
        let finite = R::evaluate(&loops, &mut outs, true, angles);
        for (&k, f) in at.iter().zip(finite).take(w) {
            fresh[k] = Some(f);
        }
    }
    fresh
}
