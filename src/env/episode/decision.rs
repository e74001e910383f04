//! One decision of an episode (`hold` control periods, SPEC Section 8): the clipped
//! action and the input it sets (residual, direct, or scheduled gains), then per control
//! period the cancellation, envelope (SPEC Section 2) and error-bound checks, the
//! controller's evaluation, the zero-order-hold integration and the reward terms, and at
//! the end termination, truncation and the observation. [`step_pack`] takes the decisions
//! of up to L envs side by side in SIMD lanes; [`Env::step`] is it for one env.

use crate::closed_loop::{Cancel, ClosedLoop, Evaluation, Hold, Input, Pack, PackFixed};
use crate::control::guidance::AngleCache;
use crate::env::args::{ActionMode, EnvParams, SCHEDULED_GAINS};
use crate::env::observation::{quantities_pack, OBS_BASE};
use crate::env::reward::Accum;
use crate::math::kernels;
use crate::physics::model::Tau;
use crate::physics::params::Gains;

use super::{finite_or_zero, Env, StepInfo};

impl Env {
    /// Takes one decision with `action` (clipped to [-1, 1]; the caller checks it is
    /// finite and of length `act_dim`) and writes the next observation. Compiled for the
    /// level's one-vehicle code ([`crate::math::lanes::Level::one_vehicle`]; the same bits).
    /// Not cancellable ([`step_pack`] with [`Cancel::never`]); a
    /// [`Batch`](crate::batch::Batch) of one steps with a token.
    pub fn step(&mut self, p: &EnvParams, action: &[f32], obs: &mut [f32]) -> StepInfo {
        crate::math::lanes::compiled_for(
            crate::math::lanes::level().one_vehicle(),
            #[inline(always)]
            || {
                let mut out = [StepInfo::default()];
                let fixed = &mut PackFixed::default();
                let never = &Cancel::never();
                step_pack::<f64, 1>(
                    &mut [Some(self)],
                    p,
                    &[action],
                    &mut [obs],
                    &mut out,
                    fixed,
                    never,
                );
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

    /// Control period `j` of a decision, first part: the cancellation and envelope checks.
    /// Returns `None` (and stops the decision) when the decision ends before period `j`,
    /// else whether the sample needs a new evaluation (every period but a decision's
    /// first, and the first too after gain scheduling).
    #[inline(always)]
    fn pre_period(&mut self, d: &mut Decision, j: u32, cancel: &Cancel) -> Option<bool> {
        if !d.running {
            return None;
        }
        d.running = false;
        // The caller cancelled the call (Ctrl-C in Python): stop at this sample.
        if cancel.is_cancelled() {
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
    /// the observation, from the sample's
    /// [`quantities`](crate::env::observation::quantities) `q`.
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
/// (its layout is forgotten first, so the results do not depend on it). `cancel` is polled
/// at every control period: once it is cancelled the decisions end there, with the
/// outcome of the periods taken (the caller that cancelled discards the episodes).
#[inline(always)]
pub fn step_pack<R: Pack<L>, const L: usize>(
    envs: &mut [Option<&mut Env>; L],
    p: &EnvParams,
    actions: &[&[f32]],
    obs: &mut [&mut [f32]],
    out: &mut [StepInfo],
    fixed: &mut PackFixed<R>,
    cancel: &Cancel,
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
                if let Some(w) = e.pre_period(d, j, cancel) {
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
