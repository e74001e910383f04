//! One vehicle's closed loop, one control period at a time (SPEC Sections 8, 10, 11):
//! the metrics of Eq. (28), the recorded sample, and [`ClosedLoop`], which evaluates
//! guidance (Eqs. 3-7), the SMC laws (Eqs. 10-20) with the observer estimate (Eq. 25) and
//! OPSMC (Eq. 23), then integrates plant (Eq. 2), observer and filters under zero-order
//! hold, ending flagged diverged outside the validity envelope (SPEC Section 2).

use crate::control::filter::{DerivativeMode, DifferenceState, References};
use crate::control::guidance::{AngleCache, GuidanceLaw, GuidanceOutput};
use crate::control::observer::ScaledGains;
use crate::control::smc::{saturate, ControllerKind, Opsmc, SmcOutput};
use crate::error::Result;
use crate::math::lanes::finite_probe;
use crate::mission::reference::{Path, RefPoint, Track};
use crate::physics::disturbance::{PreparedDisturbance, Process};
use crate::physics::model::{in_envelope, Tau, Vehicle, NOMINAL, U};
use crate::physics::params::{Coefficients, Gains};

use super::evaluate::evaluate_pack;
use super::integrate::{block, integrate_pack, Hold, PackFixed};
use super::loop_config::{AugmentedState, LoopConfig, FIL, N_AUG, OBS};

/// IAE of (x_e, y_e, z_e) and ISV of (tau_u, tau_r, tau_w) (Eq. 28, SPEC Section 10).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct Metrics {
    /// sum_k |e(t_k)| dt for x_e, y_e, z_e [m s].
    pub iae: [f64; 3],
    /// sum_k tau(k)^2 dt for tau_u [N^2 s], tau_r [N^2 m^2 s], tau_w [N^2 s].
    pub isv: [f64; 3],
}

impl Metrics {
    /// Adds one sample.
    #[inline]
    pub fn add(&mut self, g: &GuidanceOutput, tau: &Tau, dt: f64) {
        for (acc, e) in self.iae.iter_mut().zip([g.xe, g.ye, g.ze]) {
            *acc += e.abs() * dt;
        }
        for (acc, t) in self.isv.iter_mut().zip(tau.to_array()) {
            *acc += t * t * dt;
        }
    }

    /// Whether every metric is finite.
    #[inline]
    pub fn is_finite(&self) -> bool {
        self.iae.iter().chain(&self.isv).all(|m| m.is_finite())
    }
}

/// How the applied input is formed at a sample.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub enum Input {
    /// The baseline controller's output plus this residual, then saturation.
    Residual(Tau),
    /// This input directly (then saturation); the baseline is still evaluated for
    /// reporting and its OPSMC memory advances.
    Direct(Tau),
}

/// What one control sample saw and did (SPEC Section 11).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// t_k [s].
    pub t: f64,
    /// Plant state at t_k.
    pub state: [f64; 8],
    /// Guidance outputs (errors, raw psi_d and u_d).
    pub guidance: GuidanceOutput,
    /// Reference sample p_d(t_k) and derivatives.
    pub reference: RefPoint,
    /// References the controller used.
    pub refs: References,
    /// SMC(+DO) evaluation (tau_nom and sliding variables).
    pub smc: SmcOutput,
    /// The baseline's output after OPSMC and saturation (equal to the applied input for a
    /// zero residual).
    pub tau_base: Tau,
    /// Applied input.
    pub tau: Tau,
    /// True disturbance f(t_k).
    pub f: [f64; 4],
    /// Observer estimate fhat at t_k.
    pub fhat: [f64; 4],
}

/// What is known of a sample before it is applied ([`Evaluation::sample`]): the
/// [`Sample`] without the applied input and the true disturbance, which
/// [`ClosedLoop::apply`] produces (the baseline's `tau_base` is the applied input of a zero
/// residual).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct PendingSample {
    /// t_k [s].
    pub t: f64,
    /// Plant state at t_k.
    pub state: [f64; 8],
    /// Guidance outputs (errors, raw psi_d and u_d).
    pub guidance: GuidanceOutput,
    /// Reference sample p_d(t_k) and derivatives.
    pub reference: RefPoint,
    /// References the controller used.
    pub refs: References,
    /// SMC(+DO) evaluation (tau_nom and sliding variables).
    pub smc: SmcOutput,
    /// The baseline's output after OPSMC and saturation.
    pub tau_base: Tau,
    /// Observer estimate fhat at t_k.
    pub fhat: [f64; 4],
}

impl PendingSample {
    /// The completed sample with the applied input `tau` and the true disturbance `f`.
    #[inline]
    pub fn complete(&self, tau: Tau, f: [f64; 4]) -> Sample {
        Sample {
            t: self.t,
            state: self.state,
            guidance: self.guidance,
            reference: self.reference,
            refs: self.refs,
            smc: self.smc,
            tau_base: self.tau_base,
            tau,
            f,
            fhat: self.fhat,
        }
    }
}

/// The controller's computation at one sample, before it is applied
/// ([`ClosedLoop::evaluate`], [`ClosedLoop::advance`]).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct Evaluation {
    /// The sample as far as it is known before integration.
    pub sample: PendingSample,
    /// The baseline's output after OPSMC, before saturation.
    pub tau_opt: Tau,
    pub(super) psi_cmd: f64,
    pub(super) diff_next: DifferenceState,
}

/// One vehicle's closed loop, stepped one control period at a time.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone)]
pub struct ClosedLoop {
    /// The perturbed plant; controller and observer use the shared [`NOMINAL`].
    pub(super) plant: Vehicle,
    pub(super) gains: Gains,
    pub(super) og: ScaledGains,
    pub(super) controller: ControllerKind,
    pub(super) guidance: GuidanceLaw,
    pub(super) derivative: DerivativeMode,
    pub(super) opsmc: Opsmc,
    pub(super) limits: Option<Tau>,
    pub(super) path: Track,
    pub(super) dist: PreparedDisturbance,
    pub(super) process: Process,
    pub(super) dt: f64,
    pub(super) h: f64,
    pub(super) n_sub: u32,
    pub(super) x: AugmentedState,
    pub(super) k: u64,
    pub(super) diff: DifferenceState,
    pub(super) metrics: Metrics,
    pub(super) diverged: bool,
}

impl ClosedLoop {
    /// A loop at t = 0 in the initial state of `cfg`.
    pub fn new(cfg: &LoopConfig) -> Result<Self> {
        cfg.validate()?;
        let plant = Vehicle::new(&Coefficients::nps_auv_ii().perturbed(&cfg.perturbation));
        let h = cfg.dt / cfg.n_sub as f64;
        let dist = cfg.disturbance.prepared(h);
        let mut x = AugmentedState::zeros();
        x.fixed_rows_mut::<8>(0).copy_from_slice(&cfg.initial_state);
        // Observer starts at the measured velocities with fhat = 0 (SPEC Section 7).
        x.fixed_rows_mut::<4>(OBS)
            .copy_from_slice(&cfg.initial_state[U..]);
        Ok(ClosedLoop {
            plant,
            gains: cfg.gains,
            og: ScaledGains::new(&cfg.gains.observer, &NOMINAL, cfg.observer_gains),
            controller: cfg.controller,
            guidance: cfg.guidance,
            derivative: cfg.derivative,
            opsmc: Opsmc::new(cfg.opsmc_weights),
            limits: cfg.tau_limits.map(Tau::from_array),
            path: cfg.path.track(),
            dist,
            process: Process::default(),
            dt: cfg.dt,
            h,
            n_sub: cfg.n_sub,
            x,
            k: 0,
            diff: DifferenceState::default(),
            metrics: Metrics::default(),
            diverged: false,
        })
    }

    /// Time of the next sample t_k = k dt [s].
    #[inline]
    pub fn t(&self) -> f64 {
        self.k as f64 * self.dt
    }

    /// Index of the next sample.
    #[inline]
    pub fn k(&self) -> u64 {
        self.k
    }

    /// Control period [s].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Plant state x, y, z, psi, u, v, w, r at the next sample.
    #[inline]
    pub fn state(&self) -> [f64; 8] {
        block(self.x.as_slice(), 0)
    }

    /// The whole augmented state (plant, observer, filters).
    pub fn augmented_state(&self) -> &[f64; N_AUG] {
        self.x.as_slice().try_into().unwrap()
    }

    /// Metrics accumulated over the samples stepped so far.
    pub fn metrics(&self) -> Metrics {
        self.metrics
    }

    /// Whether the loop has left the validity envelope.
    pub fn diverged(&self) -> bool {
        self.diverged
    }

    /// The gains in use.
    pub fn gains(&self) -> &Gains {
        &self.gains
    }

    /// Replaces the guidance and controller gains (the observer's keep their values).
    pub fn set_control_gains(&mut self, g: &Gains) {
        self.gains.guidance = g.guidance;
        self.gains.controller = g.controller;
    }

    /// The reference path (rebuilt from the compact [`ClosedLoop::track`]).
    pub fn path(&self) -> Path {
        self.path.to_path()
    }

    /// The reference path as the loop holds it.
    pub fn track(&self) -> &Track {
        &self.path
    }

    /// The true disturbance (mutable: its `bias` may be changed between samples).
    pub fn disturbance_mut(&mut self) -> &mut PreparedDisturbance {
        &mut self.dist
    }

    /// Installs the piecewise-constant disturbance processes (Gauss-Markov and steps) of
    /// an episode, already initialised and prepared for this loop's `dt`: the loop then
    /// owns the whole true disturbance, sinusoids plus the processes' bias.
    pub fn set_process(&mut self, process: Process) {
        self.process = process;
        self.dist.bias = process.bias();
    }

    /// The disturbance processes (inactive unless [`ClosedLoop::set_process`] was called).
    pub fn process(&self) -> &Process {
        &self.process
    }

    /// Advances the disturbance processes by one control period with `rng` (the episode's
    /// generator) and holds their new bias over the next period. Does nothing (and draws
    /// nothing) when no process is active.
    pub fn advance_process(&mut self, rng: &mut rand_xoshiro::Xoshiro256PlusPlus) {
        if self.process.active() {
            self.process.update(self.dt, rng);
            self.dist.bias = self.process.bias();
        }
    }

    /// The true disturbance.
    pub fn disturbance(&self) -> &PreparedDisturbance {
        &self.dist
    }

    /// The nominal vehicle used by controller and observer.
    pub fn nominal(&self) -> &'static Vehicle {
        &NOMINAL
    }

    /// Actuator limits, if any.
    pub fn tau_limits(&self) -> Option<[f64; 3]> {
        self.limits.map(Tau::to_array)
    }

    /// Whether the state at the next sample is valid (SPEC Section 2, revision 2): the
    /// whole augmented state (plant, observer, filters) finite and the plant inside the
    /// validity envelope of [`in_envelope`].
    #[inline(always)]
    pub fn state_valid(&self) -> bool {
        // Without short circuits (the same answer): a pack's loops check it every period.
        let mut finite = true;
        for v in &self.x.as_slice()[OBS..] {
            finite &= v.is_finite();
        }
        finite & in_envelope(&self.state())
    }

    /// Checks the state at the current time against the validity envelope and marks the
    /// loop diverged when it is outside; returns whether the loop is diverged. [`simulate`]
    /// calls it at t_final = K dt, where no sample is run (SPEC Section 2, revision 2).
    #[inline(always)]
    pub fn check_envelope(&mut self) -> bool {
        if !self.state_valid() {
            self.diverged = true;
        }
        self.diverged
    }

    /// Runs sample k and integrates to t_{k+1}. Returns `None` (and marks the loop
    /// diverged, leaving the state untouched) when the state at t_k is outside the
    /// validity envelope or the input computed at t_k is non-finite (see
    /// [`ClosedLoop::apply`]).
    #[inline]
    pub fn step(&mut self, input: Input) -> Option<Sample> {
        self.step_with(input, &mut PackFixed::default())
    }

    /// [`ClosedLoop::step`] reusing `fixed` from the previous period of this loop (its
    /// plant, gains and disturbance terms unchanged since), as [`simulate`] does. Always
    /// inlined, with the evaluation and integration it calls, so that a caller compiled
    /// for AVX2 ([`crate::math::lanes::compiled_for`]) compiles the whole period so.
    #[inline(always)]
    pub(super) fn step_with(&mut self, input: Input, fixed: &mut PackFixed<f64>) -> Option<Sample> {
        if self.check_envelope() {
            return None;
        }
        let mut ev = Evaluation::default();
        let [_] = evaluate_pack::<f64, 1>(
            &[Some(self)],
            &mut [Some(&mut ev)],
            false,
            &mut fixed.angles,
        );
        let (tau, f) = self.apply_with(&ev, input, fixed)?;
        Some(ev.sample.complete(tau, f))
    }

    /// Everything the controller computes at the current sample t_k (guidance,
    /// references, SMC, OPSMC, saturation), without changing the loop. Call only while
    /// [`ClosedLoop::state_valid`] holds.
    #[inline(always)]
    pub fn evaluate(&self) -> Evaluation {
        let mut ev = Evaluation::default();
        self.evaluate_into(&mut ev);
        ev
    }

    /// [`ClosedLoop::evaluate`] into `ev`; returns whether everything the evaluation
    /// hands on is finite (the rule of [`evaluate_pack`]: guidance errors, `tau_base`,
    /// `tau_opt`, `fhat`).
    #[inline(always)]
    pub fn evaluate_into(&self, ev: &mut Evaluation) -> bool {
        let [finite] = evaluate_pack::<f64, 1>(
            &[Some(self)],
            &mut [Some(ev)],
            false,
            &mut AngleCache::default(),
        );
        finite
    }

    /// Applies an evaluation of the current sample (from [`ClosedLoop::evaluate`], with
    /// the loop unchanged since) with `input`, records the metrics and integrates to
    /// t_{k+1}. Returns the completed sample, or `None` as [`ClosedLoop::apply`] does.
    #[inline]
    pub fn advance(&mut self, ev: &Evaluation, input: Input) -> Option<Sample> {
        let (tau, f) = self.apply(ev, input)?;
        Some(ev.sample.complete(tau, f))
    }

    /// [`ClosedLoop::advance`] without building the sample: returns the applied input
    /// and the true disturbance at t_k (the rest is in `ev.sample`).
    ///
    /// Returns `None`, marks the loop diverged at t_k and leaves it otherwise unchanged
    /// (SPEC Section 2, revision 2) when the nominal input `tau_nom` or the applied input
    /// is non-finite, or when adding the sample would make a metric non-finite (the
    /// project's reading of SPEC Section 11: nothing reported by a run that is not
    /// flagged diverged is non-finite).
    #[inline]
    pub fn apply(&mut self, ev: &Evaluation, input: Input) -> Option<(Tau, [f64; 4])> {
        self.apply_with(ev, input, &mut PackFixed::default())
    }

    /// [`ClosedLoop::apply`] with `fixed` as in [`ClosedLoop::step_with`].
    #[inline(always)]
    fn apply_with(
        &mut self,
        ev: &Evaluation,
        input: Input,
        fixed: &mut PackFixed<f64>,
    ) -> Option<(Tau, [f64; 4])> {
        let (tau, hold) = self.commit(ev, input)?;
        let mut f = [[0.0; 4]];
        integrate_pack::<f64, 1>(&mut [Some(self)], &[hold], &mut f, fixed);
        Some((tau, f[0]))
    }

    /// The first half of [`ClosedLoop::apply`]: forms the input, records the metrics and
    /// commits the controller's memories (or returns `None` and marks the loop diverged,
    /// as `apply` does), leaving the integration over [t_k, t_{k+1}] to
    /// [`integrate_pack`] with the returned [`Hold`]. The loop must be integrated before
    /// it is used again.
    #[inline(always)]
    pub fn commit(&mut self, ev: &Evaluation, input: Input) -> Option<(Tau, Hold)> {
        let smp = &ev.sample;
        let tau = match input {
            Input::Residual(d) => saturate(ev.tau_opt.zip_with(d, |o, d| o + d), self.limits),
            Input::Direct(tau) => saturate(tau, self.limits),
        };
        let mut metrics = self.metrics;
        metrics.add(&smp.guidance, &tau, self.dt);
        // All finite exactly when the sum is 0 (see `finite_probe`).
        let d = finite_probe::<f64>;
        let (t0, [e0, e1, e2], [s0, s1, s2]) = (smp.smc.tau, metrics.iae, metrics.isv);
        let sum = d(t0.u) + d(t0.r) + d(t0.w) + d(tau.u) + d(tau.r) + d(tau.w);
        let sum = sum + d(e0) + d(e1) + d(e2) + d(s0) + d(s1) + d(s2);
        if sum != 0.0 {
            self.diverged = true;
            return None;
        }
        self.metrics = metrics;
        if self.derivative == DerivativeMode::Filter && self.k == 0 {
            self.x
                .fixed_rows_mut::<4>(FIL)
                .copy_from_slice(&[smp.refs.psi, 0.0, smp.refs.u, 0.0]);
        }
        self.diff = ev.diff_next;
        self.opsmc.commit(smp.tau_base);
        Some((
            tau,
            Hold {
                t: smp.t,
                tau: tau.to_array(),
                psi_cmd: ev.psi_cmd,
                u_cmd: smp.guidance.u_d,
            },
        ))
    }
}
