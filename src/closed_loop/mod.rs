//! The closed loop of one vehicle (SPEC Sections 8, 10, 11): at each control sample
//! t_k = k dt it reads the state, runs guidance (Eqs. 3-7), the reference derivatives
//! (SPEC Section 5), the SMC laws (Eqs. 10-20) with the observer estimate (Eq. 25),
//! the input optimisation (Eq. 23) and optional saturation; then it integrates plant
//! (Eq. 2), observer (Eq. 25) and command filters as one ODE over [t_k, t_k + dt] with
//! n_sub classical RK4 steps under zero-order hold, the disturbance (Eq. 27) evaluated at
//! each stage's own time. Metrics follow Eq. (28) as SPEC Section 10 fixes it. A run
//! ends, flagged diverged, at the first sample outside the validity envelope of SPEC
//! Section 2 (revision 2, [`crate::physics::model::in_envelope`]) or with a non-finite input, and
//! the state at t_final is checked too (SPEC Sections 2, 11).
//!
//! The augmented state is stored as a fixed-size nalgebra vector ([`AugmentedState`]).
//! The controller's evaluation ([`evaluate_pack`]) and the period's integration
//! ([`integrate_pack`]) are written once over [`Real`], so they step one loop (`f64`) or a
//! pack of 4 or 8 side by side in SIMD lanes ([`Pack`]) with the same operations in every
//! lane: [`simulate`], the env and the batch's every dispatch level give the same bits.
//! What a pack's loops hold fixed from period to period (plant coefficients, observer
//! gains, disturbance tables) is laid out over the lanes once per decision ([`PackFixed`]).
//!
//! [`ClosedLoop`] steps one control period without allocating, so the RL environments
//! and the batch step many of them with the same code as [`simulate`]. It is compact: the
//! nominal vehicle is one shared static ([`crate::physics::model::NOMINAL`]), and the path and the
//! disturbance are held in compact forms ([`Track`], [`PreparedDisturbance`]) whose heap
//! parts, allocated once when the loop is built, hold only what is in use.

pub mod pool;

use crate::control::filter::{
    filter_accel, filter_derivative, DerivativeMode, DifferenceState, References,
};
use crate::control::guidance::{ppg_lanes, AngleCache, GuidanceLaw, GuidanceOutput};
use crate::control::observer::{observer_derivative, ObserverGainMode, ScaledGains};
use crate::control::smc::{saturate, smc_lanes, ControllerKind, Opsmc, SmcOutput};
use crate::error::{check_positive, CoreError, Result};
use crate::math::kernels;
use crate::math::lanes::{finite_probe, pack_loop_fence, Lanes, Mask, Real};
use crate::mission::paper::{Scenario, PAPER_INITIAL_STATE};
use crate::mission::reference::{Path, RefPoint, Track, PATH_ANGLES};
use crate::physics::disturbance::{
    DistTables, Disturbance, LaneCursor, PreparedDisturbance, Process, MAX_LANES,
};
use crate::physics::model::{in_envelope, sin_cos_near, ssa, Tau, Vehicle, NOMINAL, PSI, U};
use crate::physics::params::{
    check_opsmc_weights, check_tau_limits, Coefficients, Gains, Perturbation, DEFAULT_OPSMC_WEIGHTS,
};
use nalgebra::SVector;

/// Cooperative interruption of long calls (Ctrl-C in Python): the binding raises this
/// flag when a signal arrives while a long call runs on a worker thread; [`simulate`],
/// the env's decision loop and the batch's per-env loops stop at their next control
/// sample (or env). The interrupted call's result is discarded by the binding.
static INTERRUPT: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether an interruption of the running calls was requested (see [`set_interrupt`]).
#[inline]
pub fn interrupt_requested() -> bool {
    INTERRUPT.load(std::sync::atomic::Ordering::Relaxed)
}

/// Requests (`true`) or clears (`false`) the interruption of every running long call.
pub fn set_interrupt(on: bool) {
    INTERRUPT.store(on, std::sync::atomic::Ordering::Relaxed);
}

/// Length of the augmented state: plant (8), observer (8), command filters (4).
pub const N_AUG: usize = 20;
/// Offset of the observer states in the augmented state.
pub const OBS: usize = 8;
/// Offset of the filter states (psi_f, psi_f', u_f, u_f').
pub const FIL: usize = 16;

/// The augmented state integrated as one ODE (SPEC Section 8): plant
/// (x, y, z, psi, u, v, w, r), observer (uhat, vhat, what, rhat, fhat_u, fhat_v, fhat_w,
/// fhat_r) from [`OBS`], command filters (psi_f, psi_f', u_f, u_f') from [`FIL`].
pub type AugmentedState = SVector<f64, N_AUG>;

/// Parses the `guidance` option: "ppg" | "ppg-atan2".
pub fn parse_guidance(name: &str) -> Result<GuidanceLaw> {
    match name {
        "ppg" => Ok(GuidanceLaw::Ppg),
        "ppg-atan2" => Ok(GuidanceLaw::PpgAtan2),
        _ => Err(CoreError::invalid(
            "guidance",
            format!("{name:?}"),
            "\"ppg\", \"ppg-atan2\"",
        )),
    }
}

/// Parses the `derivative` option: "filter" | "difference".
pub fn parse_derivative(name: &str) -> Result<DerivativeMode> {
    match name {
        "filter" => Ok(DerivativeMode::Filter),
        "difference" => Ok(DerivativeMode::Difference),
        _ => Err(CoreError::invalid(
            "derivative",
            format!("{name:?}"),
            "\"filter\", \"difference\"",
        )),
    }
}

/// Everything that defines a closed-loop run. `Default` is the paper's Case 1 with
/// OPSMC+DO and every SPEC default.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    /// Reference path.
    pub path: Path,
    /// Controller.
    pub controller: ControllerKind,
    /// Control period dt [s] (0.1).
    pub dt: f64,
    /// RK4 steps per control period (2).
    pub n_sub: u32,
    /// Guidance law ("ppg").
    pub guidance: GuidanceLaw,
    /// Reference derivatives ("filter").
    pub derivative: DerivativeMode,
    /// Observer disturbance-gain scaling ("default").
    pub observer_gains: ObserverGainMode,
    /// Guidance, controller and observer gains (paper).
    pub gains: Gains,
    /// OPSMC weights (w1, w2, w3).
    pub opsmc_weights: [f64; 3],
    /// Actuator limits [tau_u_max [N], tau_r_max [N m], tau_w_max [N]] (the order of
    /// [`Tau::to_array`]), none by default.
    pub tau_limits: Option<[f64; 3]>,
    /// Plant-only coefficient perturbation (none).
    pub perturbation: Perturbation,
    /// True disturbance ("paper").
    pub disturbance: Disturbance,
    /// Initial plant state x, y, z, psi, u, v, w, r.
    pub initial_state: [f64; 8],
}

impl Default for LoopConfig {
    fn default() -> Self {
        LoopConfig {
            path: Path::PaperLine,
            controller: ControllerKind::OpsmcDo,
            dt: 0.1,
            n_sub: 2,
            guidance: GuidanceLaw::Ppg,
            derivative: DerivativeMode::Filter,
            observer_gains: ObserverGainMode::Default,
            gains: Gains::paper(),
            opsmc_weights: DEFAULT_OPSMC_WEIGHTS,
            tau_limits: None,
            perturbation: Perturbation::none(),
            disturbance: Disturbance::paper(1.0),
            initial_state: PAPER_INITIAL_STATE,
        }
    }
}

impl LoopConfig {
    /// The paper configuration of a scenario with a controller.
    pub fn paper(scenario: Scenario, controller: ControllerKind) -> Self {
        LoopConfig {
            path: scenario.path(),
            controller,
            ..LoopConfig::default()
        }
    }

    /// Validates the numeric fields.
    pub fn validate(&self) -> Result<()> {
        check_positive("dt", self.dt)?;
        if self.n_sub < 1 {
            return Err(CoreError::invalid("n_sub", self.n_sub, "an integer >= 1"));
        }
        check_opsmc_weights(self.opsmc_weights)?;
        if let Some(l) = self.tau_limits {
            check_tau_limits(l)?;
        }
        if self.initial_state.iter().any(|v| !v.is_finite()) {
            return Err(CoreError::invalid(
                "initial_state",
                format!("{:?}", self.initial_state),
                "8 finite numbers x, y, z, psi, u, v, w, r",
            ));
        }
        for (name, d) in self.perturbation.iter() {
            if !(d.is_finite() && d > -1.0) {
                return Err(CoreError::invalid(
                    format!("perturbation[{name:?}]"),
                    d,
                    "a finite relative delta greater than -1",
                ));
            }
        }
        if self.disturbance.bias.iter().any(|b| !b.is_finite()) {
            return Err(CoreError::invalid(
                "disturbance.bias",
                format!("{:?}", self.disturbance.bias),
                "4 finite numbers",
            ));
        }
        for (name, v) in self.gains.iter() {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CoreError::invalid(
                    format!("gains[{name:?}]"),
                    v,
                    "a finite number >= 0",
                ));
            }
        }
        Ok(())
    }
}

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
    psi_cmd: f64,
    diff_next: DifferenceState,
}

/// One vehicle's closed loop, stepped one control period at a time.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone)]
pub struct ClosedLoop {
    /// The perturbed plant; controller and observer use the shared [`NOMINAL`].
    plant: Vehicle,
    gains: Gains,
    og: ScaledGains,
    controller: ControllerKind,
    guidance: GuidanceLaw,
    derivative: DerivativeMode,
    opsmc: Opsmc,
    limits: Option<Tau>,
    path: Track,
    dist: PreparedDisturbance,
    process: Process,
    dt: f64,
    h: f64,
    n_sub: u32,
    x: AugmentedState,
    k: u64,
    diff: DifferenceState,
    metrics: Metrics,
    diverged: bool,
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
    fn step_with(&mut self, input: Input, fixed: &mut PackFixed<f64>) -> Option<Sample> {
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

/// Everything the controller computes at the current samples of the loops of `loops`
/// (the `Some` entries, 1 to `L`, first), side by side in the `L = R::LANES` lanes of
/// `R`: the reference (per loop, the sines and cosines of the paths' angles side by side,
/// see [`Track::angles`]), guidance (Eqs. 3-7), references (SPEC Section 5), SMC
/// (Eqs. 10-20) with the observer estimate, OPSMC (Eq. 23) and saturation; writes loop
/// i's [`Evaluation`] into `out[i]` (when `Some`; with `only_finite`, only when it is
/// finite). Returns per loop whether its evaluation is finite: the guidance errors
/// (x_e, y_e, z_e), `tau_base`, `tau_opt` and the observer estimate `fhat` (false past the
/// last loop). The loops must share the guidance law, derivative mode, controller and dt
/// (a batch's do). [`ClosedLoop::evaluate`] is this with `R = f64`.
#[inline(always)]
pub fn evaluate_pack<R: Real, const L: usize>(
    loops: &[Option<&ClosedLoop>; L],
    out: &mut [Option<&mut Evaluation>; L],
    only_finite: bool,
    angles: &mut AngleCache<R>,
) -> [bool; L] {
    let n = loops.iter().take_while(|c| c.is_some()).count();
    debug_assert!(R::LANES == L && n >= 1);
    if n == 0 {
        return [false; L];
    }
    // Each lane's loop, looked up once (lanes past the loops present repeat loop 0).
    let lanes: [&ClosedLoop; L] = std::array::from_fn(|i| match loops[if i < n { i } else { 0 }] {
        Some(c) => c,
        None => unreachable!("lanes map to the loops present"),
    });
    let c0 = lanes[0];
    let (law, derivative, controller, dt) = (c0.guidance, c0.derivative, c0.controller, c0.dt);
    let ts: [f64; L] = std::array::from_fn(|i| lanes[i].t());
    // The paths' angles, their sines and cosines side by side over the lanes (the kernel
    // of Track::eval, so the same bits), then each lane's path (a loop, not `from_fn`:
    // the paths' evaluations are then compiled into this function for its vector unit,
    // not into a closure of portable code).
    let mut angles_at = [[0.0; L]; PATH_ANGLES];
    let mut used = 0;
    for (i, &t) in ts.iter().enumerate() {
        let (a, u) = lanes[i].path.angles(t);
        for (col, x) in angles_at.iter_mut().zip(a) {
            col[i] = x;
        }
        used = used.max(u);
    }
    // Written out, not a loop over the angles: each sin_cos is then compiled for the
    // vector unit (a loop of them was split into lanes).
    let mut sc = [(R::splat(0.0), R::splat(1.0)); PATH_ANGLES];
    if used > 0 {
        sc[0] = kernels::sin_cos(R::from_fn(|i| angles_at[0][i]));
    }
    if used > 1 {
        sc[1] = kernels::sin_cos(R::from_fn(|i| angles_at[1][i]));
    }
    if used > 2 {
        sc[2] = kernels::sin_cos(R::from_fn(|i| angles_at[2][i]));
    }
    let mut path_sc = [[(0.0, 1.0); PATH_ANGLES]; L];
    for (j, &(sn, cs)) in sc.iter().enumerate().take(used) {
        for (i, p) in path_sc.iter_mut().enumerate() {
            p[j] = (sn.lane(i), cs.lane(i));
        }
    }
    let mut rps = [RefPoint::default(); L];
    for (i, r) in rps.iter_mut().enumerate() {
        *r = lanes[i].path.eval_sc(ts[i], &path_sc[i]);
    }
    // A loop for the reason of OPSMC's below (at 8 lanes, `from_fn` over a closure was
    // left out of line).
    let (mut p, mut dp, mut ddp) = ([R::splat(0.0); 3], [R::splat(0.0); 3], [R::splat(0.0); 3]);
    for c in 0..3 {
        p[c] = R::from_fn(|i| rps[i].p[c]);
        dp[c] = R::from_fn(|i| rps[i].dp[c]);
        ddp[c] = R::from_fn(|i| rps[i].ddp[c]);
    }
    let xs = |j: usize| R::from_fn(|i| lanes[i].x[j]);
    let s: [R; 8] = std::array::from_fn(xs);
    let gg = |f: &dyn Fn(&Gains) -> f64| R::from_fn(|i| f(&lanes[i].gains));
    let kg = [
        gg(&|g| g.guidance.k_x1),
        gg(&|g| g.guidance.k_x2),
        gg(&|g| g.guidance.k_y1),
        gg(&|g| g.guidance.k_y2),
    ];
    let [xe, ye, ze, theta, theta_dot, psi_d, u_d] =
        ppg_lanes(law, kg, &s, (&p, &dp, &ddp), angles);
    let mut diff_next: [DifferenceState; L] = std::array::from_fn(|i| lanes[i].diff);
    let (refs, psi_cmd): ([R; 5], R) = match derivative {
        DerivativeMode::Filter => {
            // The filters start at the first sample's raw guidance, with zero rates.
            let first = R::mask_from_fn(|i| lanes[i].k == 0);
            let zero = R::splat(0.0);
            let psi_f = R::select(first, psi_d, xs(FIL));
            let psi_f_dot = R::select(first, zero, xs(FIL + 1));
            let u_f = R::select(first, u_d, xs(FIL + 2));
            let u_f_dot = R::select(first, zero, xs(FIL + 3));
            let psi_cmd = psi_f + ssa(psi_d - psi_f);
            let r_dot = filter_accel(psi_f, psi_f_dot, psi_cmd);
            ([psi_f, psi_f_dot, r_dot, u_f, u_f_dot], psi_cmd)
        }
        DerivativeMode::Difference => {
            let mut refs = [[0.0; 5]; L];
            for (i, (r, d)) in refs.iter_mut().zip(diff_next.iter_mut()).enumerate() {
                let (rf, next) = lanes[i].diff.next(psi_d.lane(i), u_d.lane(i), dt);
                *r = [rf.psi, rf.r, rf.r_dot, rf.u, rf.u_dot];
                *d = next;
            }
            (
                std::array::from_fn(|c| R::from_fn(|i| refs[i][c])),
                R::splat(0.0),
            )
        }
    };
    let fhat: [R; 4] = std::array::from_fn(|c| xs(OBS + 4 + c));
    let used = if controller.uses_observer() {
        fhat
    } else {
        [R::splat(0.0); 4]
    };
    let kc = [
        gg(&|g| g.controller.k_u),
        gg(&|g| g.controller.k_psi),
        gg(&|g| g.controller.k_s1),
        gg(&|g| g.controller.k_z),
        gg(&|g| g.controller.k_s2),
    ];
    let nominal = Vehicle::<R>::splat(&NOMINAL);
    let (tau_nom, [u_e, psi_e, s_psi, s_z]) =
        smc_lanes(&nominal, kc, &s, &refs, (&p, &dp, &ddp), &used);
    let tau_opt = match controller {
        ControllerKind::OpsmcDo => {
            // OPSMC (Eq. 23): the previous output is tau_nom itself at the first sample.
            let parts: [(f64, f64, f64, Option<Tau>); L] =
                std::array::from_fn(|i| lanes[i].opsmc.parts());
            let w1 = R::from_fn(|i| parts[i].0);
            let w2 = R::from_fn(|i| parts[i].1);
            let sum = R::from_fn(|i| parts[i].2);
            let has = R::mask_from_fn(|i| parts[i].3.is_some());
            // A loop, not `from_fn(|c| ..)`: the compiler left that closure out of line,
            // compiled for the portable level rather than this function's vector unit.
            let mut opt = [R::splat(0.0); 3];
            for (c, o) in opt.iter_mut().enumerate() {
                let prev = R::from_fn(|i| parts[i].3.map_or(0.0, |t| t.to_array()[c]));
                let prev = R::select(has, prev, tau_nom[c]);
                *o = (w1 * tau_nom[c] + w2 * prev) / sum;
            }
            opt
        }
        _ => tau_nom,
    };
    let tau_base: [R; 3] = match c0.limits {
        None => tau_opt,
        Some(_) => {
            let has = R::mask_from_fn(|i| lanes[i].limits.is_some());
            // A loop for the reason of OPSMC's above.
            let mut base = tau_opt;
            for (c, b) in base.iter_mut().enumerate() {
                let l = R::from_fn(|i| lanes[i].limits.map_or(0.0, |t| t.to_array()[c]));
                *b = R::select(has, tau_opt[c].clamp_(-l, l), tau_opt[c]);
            }
            base
        }
    };
    // Finite in every lane exactly when the sum is 0 (see `finite_probe`).
    let d = finite_probe::<R>;
    let acc = d(xe) + d(ye) + d(ze);
    let acc = acc + d(tau_base[0]) + d(tau_base[1]) + d(tau_base[2]);
    let acc = acc + d(tau_opt[0]) + d(tau_opt[1]) + d(tau_opt[2]);
    let acc = acc + d(fhat[0]) + d(fhat[1]) + d(fhat[2]) + d(fhat[3]);
    let finite = acc.eq(R::splat(0.0));
    let finite: [bool; L] = std::array::from_fn(|i| i < n && finite.lane(i));
    // Each output's lanes stored once, then read per loop (a lane index that varies at
    // run time would otherwise re-store the whole vector for every loop).
    let col = |v: R| -> [f64; L] { std::array::from_fn(|i| v.lane(i)) };
    let cols = |v: &[R]| -> [[f64; L]; 8] {
        std::array::from_fn(|c| v.get(c).map_or([0.0; L], |&x| col(x)))
    };
    let g = cols(&[xe, ye, ze, theta, theta_dot, psi_d, u_d]);
    let rf = cols(&refs);
    let sm = cols(&[u_e, psi_e, s_psi, s_z, psi_cmd]);
    let (tau_nom, tau_base, tau_opt) = (cols(&tau_nom), cols(&tau_base), cols(&tau_opt));
    let tau3 = |v: &[[f64; L]; 8], i: usize| Tau::new(v[0][i], v[1][i], v[2][i]);
    for (i, slot) in out.iter_mut().enumerate().take(n) {
        let Some(ev) = slot else {
            continue;
        };
        if only_finite && !finite[i] {
            continue;
        }
        // Field by field into the env's evaluation (a whole `Evaluation` value was built
        // on the stack and then copied: twice the stores). The pattern names every field
        // (no `..`): a field added to either struct fails to compile here until it is
        // assigned too.
        let Evaluation {
            sample:
                PendingSample {
                    t,
                    state,
                    guidance,
                    reference,
                    refs,
                    smc,
                    tau_base: base,
                    fhat: fh,
                },
            tau_opt: opt,
            psi_cmd: cmd,
            diff_next: next,
        } = &mut **ev;
        *t = ts[i];
        // The plant state and the observer's estimate are the loop's own entries (as
        // gathered into `s` and `fhat` above): copied from there as blocks.
        let x = lanes[i].x.as_slice();
        state.copy_from_slice(&x[..8]);
        fh.copy_from_slice(&x[OBS + 4..FIL]);
        *guidance = GuidanceOutput {
            xe: g[0][i],
            ye: g[1][i],
            ze: g[2][i],
            theta: g[3][i],
            theta_dot: g[4][i],
            psi_d: g[5][i],
            u_d: g[6][i],
        };
        *reference = rps[i];
        *refs = References {
            psi: rf[0][i],
            r: rf[1][i],
            r_dot: rf[2][i],
            u: rf[3][i],
            u_dot: rf[4][i],
        };
        *smc = SmcOutput {
            tau: tau3(&tau_nom, i),
            u_e: sm[0][i],
            psi_e: sm[1][i],
            s_psi: sm[2][i],
            s_z: sm[3][i],
        };
        *base = tau3(&tau_base, i);
        *opt = tau3(&tau_opt, i);
        *cmd = sm[4][i];
        *next = diff_next[i];
    }
    finite
}

/// What the integration of one control period holds constant (zero-order hold, SPEC
/// Section 8): the sample time t_k [s], the applied input (tau_u, tau_r, tau_w) and the
/// command-filter inputs psi_cmd, u_cmd. From [`ClosedLoop::commit`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Hold {
    /// t_k [s].
    pub t: f64,
    /// Applied input, in the order of [`Tau::to_array`].
    pub tau: [f64; 3],
    /// Heading command of the filter.
    pub psi_cmd: f64,
    /// Speed command of the filter.
    pub u_cmd: f64,
}

/// Integrates the loops of `loops` (the `Some` entries, 1 to `L`, first) side by side over their control
/// period [t_k, t_k + dt] under zero-order hold with `holds[i]`, with n_sub classical RK4
/// steps (SPEC Section 8), in the `L = R::LANES` lanes of `R`: plant (Eq. 2), observer
/// (Eq. 25) and command filters (SPEC Section 5) as one ODE; the disturbance (Eq. 27) at
/// each stage's own time (its sinusoids from what each loop carried, or exact at an
/// anchor, see [`crate::physics::disturbance::ANCHOR_PERIODS`]); writes f(t_k) of loop i into
/// `f0[i]`, carries each loop's sinusoids on to t_{k+1} and advances its sample index.
/// Lanes past the last loop repeat loop 0 and are discarded. The loops must
/// share dt, n_sub and the derivative mode (a batch's do).
///
/// One function serves [`simulate`], the env (`R = f64`, `L = 1`) and the batch's SIMD
/// packs: every lane runs the same IEEE operations in the same order, so the results are
/// bitwise the same at every dispatch level.
#[inline(always)]
pub fn integrate_pack<R: Real, const L: usize>(
    loops: &mut [Option<&mut ClosedLoop>; L],
    holds: &[Hold],
    f0: &mut [[f64; 4]],
    fixed: &mut PackFixed<R>,
) {
    let n = loops.iter().take_while(|c| c.is_some()).count();
    debug_assert!(R::LANES == L && n >= 1 && holds.len() >= n);
    if n == 0 {
        return;
    }
    // Lanes past the loops present repeat loop 0 (their results are dropped).
    let src = |i: usize| if i < n { i } else { 0 };
    let cl: [&ClosedLoop; L] = std::array::from_fn(|i| match &loops[src(i)] {
        Some(c) => &**c,
        None => unreachable!("lanes map to the loops present"),
    });
    let hd: [&Hold; L] = std::array::from_fn(|i| &holds[src(i)]);
    let (h, n_sub, filter) = (
        cl[0].h,
        cl[0].n_sub,
        cl[0].derivative == DerivativeMode::Filter,
    );
    let tau: [R; 3] = std::array::from_fn(|c| R::from_fn(|i| hd[i].tau[c]));
    let psi_cmd = R::from_fn(|i| hd[i].psi_cmd);
    let u_cmd = R::from_fn(|i| hd[i].u_cmd);
    let held = fixed.load(&cl);
    let bias = std::array::from_fn(|ch| R::from_fn(|i| cl[i].dist.bias[ch]));
    let mut cur = LaneCursor::resume(
        &mut fixed.dist,
        bias,
        |i| hd[i].t,
        |i| cl[i].dist.carried(cl[i].k),
        held,
    );
    let f_start = cur.value();
    let f_lanes: [[f64; L]; 4] =
        std::array::from_fn(|c| std::array::from_fn(|i| f_start[c].lane(i)));
    for (i, out) in f0.iter_mut().enumerate().take(n) {
        *out = std::array::from_fn(|c| f_lanes[c][i]);
    }
    let mut x: [R; N_AUG] = std::array::from_fn(|j| R::from_fn(|i| cl[i].x[j]));
    let psi_k = x[PSI];
    let (s_k, c_k) = kernels::sin_cos(psi_k);
    let ode = PackOde {
        plant: &fixed.plant,
        nominal: &fixed.nominal,
        l: &fixed.l,
        neg_lk: &fixed.neg_lk,
        tau,
        psi_cmd,
        u_cmd,
        filter,
    };
    let start = (psi_k, s_k, c_k);
    // `R::SCALAR` first, so that a pack compiles one path only.
    if R::SCALAR && fixed.plant_nominal {
        // The plant is the nominal vehicle, bit for bit: the observer's model is then
        // given the plant's coefficients, the same values at the same address, so that
        // the compiler forms the hydrodynamic products and the leading partial sums the
        // two derivatives share once (the same operations on the same operands: the
        // same bits).
        let ode = PackOde {
            nominal: &fixed.plant,
            ..ode
        };
        rk4_steps(&ode, &mut x, &mut cur, f_start, n_sub, h, start);
    } else {
        rk4_steps(&ode, &mut x, &mut cur, f_start, n_sub, h, start);
    }
    let x_lanes: [[f64; L]; N_AUG] = std::array::from_fn(|j| std::array::from_fn(|i| x[j].lane(i)));
    for (i, cl) in loops.iter_mut().take(n).flatten().enumerate() {
        for (j, xj) in x_lanes.iter().enumerate() {
            cl.x[j] = xj[i];
        }
        cl.k += 1;
        // Each loop carries its frequencies' sin/cos at t_k + n_sub h = t_{k+1} on.
        cl.dist.carry(cl.k, |j| {
            let [s, c] = cur.stage_sc(j);
            [s.lane(i), c.lane(i)]
        });
    }
}

/// The n_sub classical RK4 steps of [`integrate_pack`] from `x` (in place), the
/// disturbance from `cur` (at `f_start` now), with sin/cos `(s_k, c_k)` of the period's
/// first heading `psi_k`.
#[inline(always)]
fn rk4_steps<R: Real>(
    ode: &PackOde<'_, R>,
    x: &mut [R; N_AUG],
    cur: &mut LaneCursor<'_, R>,
    mut f_start: [R; 4],
    n_sub: u32,
    h: f64,
    (psi_k, s_k, c_k): (R, R, R),
) {
    let half = R::splat(0.5 * h);
    let full = R::splat(h);
    let sixth = R::splat(h / 6.0);
    let two = R::splat(2.0);
    // The stage state x + k a, rewritten in place by each stage.
    let mut xs = *x;
    for _ in 0..n_sub {
        // The disturbance at the stage times t_j + {0, h/2, h/2, h}.
        cur.advance();
        let f_mid = cur.value();
        cur.advance();
        let f_end = cur.value();
        let psi0 = x[PSI];
        // One sin/cos per control period; the later steps rotate from it.
        let same = psi0.eq(psi_k);
        let (s0, c0) = if same.all() {
            (s_k, c_k)
        } else {
            let (s, c) = sin_cos_near(psi0, psi_k, s_k, c_k);
            (R::select(same, s_k, s), R::select(same, c_k, c))
        };
        let k1 = ode.deriv(x, (s0, c0), &f_start);
        axpy(&mut xs, x, &k1, half);
        let k2 = ode.deriv(&xs, sin_cos_near(xs[PSI], psi0, s0, c0), &f_mid);
        axpy(&mut xs, x, &k2, half);
        let k3 = ode.deriv(&xs, sin_cos_near(xs[PSI], psi0, s0, c0), &f_mid);
        axpy(&mut xs, x, &k3, full);
        let k4 = ode.deriv(&xs, sin_cos_near(xs[PSI], psi0, s0, c0), &f_end);
        for j in 0..N_AUG {
            pack_loop_fence::<R>();
            x[j] += (k1[j] + k2[j] * two + k3[j] * two + k4[j]) * sixth;
        }
        f_start = f_end;
    }
}

/// What the loops of a pack hold fixed from one control period to the next, laid out over
/// the lanes once and reused: plant coefficients, observer gains and the disturbance
/// tables. [`integrate_pack`] rebuilds it when the pack's loops are not the ones it was
/// built for, or when a bias's -0.0 pattern changed; a caller keeps one only while the
/// loops' plant, gains and disturbance terms stay as they are (over the periods of one
/// decision, or of one [`simulate`] run).
pub struct PackFixed<R: Real> {
    /// Addresses of the loops in the lanes when built (none yet: all zero).
    key: [usize; MAX_LANES],
    plant: Vehicle<R>,
    /// Whether the one loop's plant is [`NOMINAL`] bit for bit (always false for packs,
    /// whose RK4 steps take one path: see [`integrate_pack`]).
    plant_nominal: bool,
    nominal: Vehicle<R>,
    l: [R; 4],
    /// -l_f kappa per channel (negated once here, not in every derivative: the same bits).
    neg_lk: [R; 4],
    dist: DistTables<R>,
    /// The path tangent's angle of the pack's last evaluation ([`AngleCache`]: keyed by
    /// its inputs, so it holds for whichever loops are in the lanes).
    pub(crate) angles: AngleCache<R>,
}

impl<R: Real> Default for PackFixed<R> {
    #[inline(always)]
    fn default() -> Self {
        let zero = R::splat(0.0);
        PackFixed {
            key: [0; MAX_LANES],
            plant: Vehicle::<R>::splat(&NOMINAL),
            plant_nominal: false,
            nominal: Vehicle::<R>::splat(&NOMINAL),
            l: [zero; 4],
            neg_lk: [zero; 4],
            dist: DistTables::default(),
            angles: AngleCache::default(),
        }
    }
}

impl<R: Real> PackFixed<R> {
    /// Forgets which loops the tables were laid out for, so that the next
    /// [`integrate_pack`] lays them out again: a caller that reuses one `PackFixed` for
    /// several packs (to build it once, not per pack) calls this before each, and then
    /// gets what a fresh one gives (every table a layout reads is written by it).
    #[inline(always)]
    pub(crate) fn forget(&mut self) {
        self.key = [0; MAX_LANES];
    }

    /// Lays out the loops `cl` (one per lane), unless it already holds them; returns
    /// whether it did hold them. It then also holds, in its disturbance tables, the
    /// sinusoids those loops carry: the last [`integrate_pack`] with this `PackFixed` was
    /// theirs (every call lays out its loops here first), it carried each loop's values
    /// on from these tables, and nothing else writes them (a `PackFixed` lives over the
    /// periods of one decision or one [`simulate`] run, see [`PackFixed::forget`]).
    #[inline(always)]
    fn load<const L: usize>(&mut self, cl: &[&ClosedLoop; L]) -> bool {
        let mut key = [0; MAX_LANES];
        for (k, c) in key.iter_mut().zip(cl) {
            *k = *c as *const ClosedLoop as usize;
        }
        let neg_zero = DistTables::<R>::neg_zero_of(|i| &cl[i].dist);
        // The first L entries only (from L on both keys are 0): the whole array, loaded
        // as vectors just after `key`'s entries were stored one by one, waited on the
        // stores (for one loop, this check took 3.1-3.5 % of the 3000-s run's time in
        // perf record, for 0.5 % of its instructions).
        if key[..L] == self.key[..L] && self.dist.matches(neg_zero) {
            return true;
        }
        self.key = key;
        self.plant = Vehicle::<R>::gather(|i| &cl[i].plant);
        self.plant_nominal = R::SCALAR && cl[0].plant.same_bits(&NOMINAL);
        self.l = std::array::from_fn(|c| R::from_fn(|i| cl[i].og.l[c]));
        self.neg_lk = std::array::from_fn(|c| R::from_fn(|i| -cl[i].og.lk[c]));
        self.dist.load(|i| &cl[i].dist);
        false
    }
}

/// `out = x + k a`, entry by entry.
#[inline(always)]
fn axpy<R: Real>(out: &mut [R; N_AUG], x: &[R; N_AUG], k: &[R; N_AUG], a: R) {
    for j in 0..N_AUG {
        pack_loop_fence::<R>();
        out[j] = x[j] + k[j] * a;
    }
}

/// The augmented ODE of a pack over one control period: plant (Eq. 2) and nominal
/// (observer, Eq. 25) coefficients, observer gains, the held input and filter commands.
struct PackOde<'f, R> {
    plant: &'f Vehicle<R>,
    nominal: &'f Vehicle<R>,
    l: &'f [R; 4],
    neg_lk: &'f [R; 4],
    tau: [R; 3],
    psi_cmd: R,
    u_cmd: R,
    filter: bool,
}

impl<R: Real> PackOde<'_, R> {
    /// Derivative of the augmented state: plant (Eq. 2), observer (Eq. 25) and command
    /// filters (SPEC Section 5), with sin/cos of the state's heading given.
    #[inline(always)]
    fn deriv(&self, x: &[R; N_AUG], (sp, cp): (R, R), f: &[R; 4]) -> [R; N_AUG] {
        // Written in place: plant, observer, filters (zero rates without filters).
        let mut dx = [R::splat(0.0); N_AUG];
        let (pl, rest) = dx.split_at_mut(OBS);
        let (obs, fil) = rest.split_at_mut(FIL - OBS);
        self.plant
            .derivative_sc(&block(x, 0), sp, cp, &self.tau, f, sub(pl));
        observer_derivative(
            self.nominal,
            (self.l, self.neg_lk),
            &block(x, OBS),
            &block(x, U),
            &self.tau,
            sub(obs),
        );
        if self.filter {
            filter_derivative(&block(x, FIL), self.psi_cmd, self.u_cmd, sub(fil));
        }
        dx
    }
}

/// A slice of exactly `N` entries as an array (the caller's split fixes the length).
#[inline(always)]
fn sub<T, const N: usize>(x: &mut [T]) -> &mut [T; N] {
    match x.try_into() {
        Ok(a) => a,
        Err(_) => unreachable!("the split has length {N}"),
    }
}

/// `N` consecutive entries of the augmented state, from index `at`.
#[inline(always)]
fn block<T: Copy, const N: usize>(x: &[T], at: usize) -> [T; N] {
    std::array::from_fn(|i| x[at + i])
}

/// A recorded run: arrays over the control samples k = 0 .. K'-1 (SPEC Section 11), each
/// stored row-major.
#[derive(Debug, Clone, Default)]
pub struct Trajectory {
    /// t_k (K').
    pub t: Vec<f64>,
    /// Plant state (K' x 8).
    pub state: Vec<f64>,
    /// x_e, y_e, z_e (K' each).
    pub xe: Vec<f64>,
    /// See `xe`.
    pub ye: Vec<f64>,
    /// See `xe`.
    pub ze: Vec<f64>,
    /// Raw guidance psi_d (wrapped), u_d.
    pub psi_d: Vec<f64>,
    /// See `psi_d`.
    pub u_d: Vec<f64>,
    /// References used: psi_d, psi_d', psi_d'', u_d, u_d'.
    pub psi_ref: Vec<f64>,
    /// See `psi_ref`.
    pub r_ref: Vec<f64>,
    /// See `psi_ref`.
    pub rdot_ref: Vec<f64>,
    /// See `psi_ref`.
    pub u_ref: Vec<f64>,
    /// See `psi_ref`.
    pub udot_ref: Vec<f64>,
    /// Reference position p_d (K' x 3).
    pub p_d: Vec<f64>,
    /// tau_nom (K' x 3).
    pub tau_nom: Vec<f64>,
    /// Applied tau (K' x 3).
    pub tau: Vec<f64>,
    /// True disturbance f(t_k) (K' x 4).
    pub f: Vec<f64>,
    /// Observer estimate (K' x 4).
    pub fhat: Vec<f64>,
    /// Metrics over the recorded samples.
    pub metrics: Metrics,
    /// Whether the run left the validity envelope (or met a non-finite input) at a
    /// control sample, or ended outside the envelope at K dt (SPEC Section 2, rev. 2).
    pub diverged: bool,
    /// The divergence sample's time t_k, or K dt (the end of the last control period,
    /// also when only the state there is outside the envelope).
    pub t_end: f64,
    /// The plant state s(t_end) when it is finite; when a diverged run's s(t_end) is not
    /// (the blow-up happened inside the last period's RK4 steps), the state at the last
    /// sample inside the envelope, so that nothing reported is non-finite.
    pub final_state: [f64; 8],
}

impl Trajectory {
    /// Room for `k` samples in every array, each buffer from `alloc(len)`.
    fn with_buffers(k: usize, alloc: &mut impl FnMut(usize) -> Vec<f64>) -> Self {
        let mut v = |n: usize| alloc(k * n);
        Trajectory {
            t: v(1),
            state: v(8),
            xe: v(1),
            ye: v(1),
            ze: v(1),
            psi_d: v(1),
            u_d: v(1),
            psi_ref: v(1),
            r_ref: v(1),
            rdot_ref: v(1),
            u_ref: v(1),
            udot_ref: v(1),
            p_d: v(3),
            tau_nom: v(3),
            tau: v(3),
            f: v(4),
            fhat: v(4),
            ..Default::default()
        }
    }

    #[inline]
    fn push(&mut self, s: &Sample) {
        self.t.push(s.t);
        self.state.extend_from_slice(&s.state);
        self.xe.push(s.guidance.xe);
        self.ye.push(s.guidance.ye);
        self.ze.push(s.guidance.ze);
        self.psi_d.push(s.guidance.psi_d);
        self.u_d.push(s.guidance.u_d);
        self.psi_ref.push(s.refs.psi);
        self.r_ref.push(s.refs.r);
        self.rdot_ref.push(s.refs.r_dot);
        self.u_ref.push(s.refs.u);
        self.udot_ref.push(s.refs.u_dot);
        self.p_d.extend_from_slice(&s.reference.p);
        self.tau_nom.extend_from_slice(&s.smc.tau.to_array());
        self.tau.extend_from_slice(&s.tau.to_array());
        self.f.extend_from_slice(&s.f);
        self.fhat.extend_from_slice(&s.fhat);
    }

    /// Number of recorded samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

/// Number of samples K = round(t_final / dt) (SPEC Section 8), validated.
pub fn n_samples(t_final: f64, dt: f64) -> Result<u64> {
    check_positive("t_final", t_final)?;
    check_positive("dt", dt)?;
    let k = (t_final / dt).round();
    if !(1.0..=1e10).contains(&k) {
        return Err(CoreError::invalid(
            "t_final",
            t_final,
            format!("a duration giving between 1 and 1e10 samples of dt = {dt}"),
        ));
    }
    Ok(k as u64)
}

/// Runs a closed loop for K = round(t_final / dt) samples and records it.
pub fn simulate(cfg: &LoopConfig, t_final: f64, record: bool) -> Result<Trajectory> {
    simulate_into(cfg, t_final, record, Vec::with_capacity)
}

/// [`simulate`] recording into buffers from `alloc(len)` (each empty, with room for at
/// least `len` values), e.g. [`crate::closed_loop::pool::BufferPool::take`]; the same results.
pub fn simulate_into(
    cfg: &LoopConfig,
    t_final: f64,
    record: bool,
    mut alloc: impl FnMut(usize) -> Vec<f64>,
) -> Result<Trajectory> {
    let n = n_samples(t_final, cfg.dt)?;
    let mut cl = ClosedLoop::new(cfg)?;
    let mut tr = Trajectory::with_buffers(if record { n as usize } else { 0 }, &mut alloc);
    let mut last_valid = cl.state();
    run_samples(crate::math::lanes::level(), &mut cl, n, |s| {
        last_valid = s.state;
        if record {
            tr.push(s);
        }
    });
    // The state at t_final = K dt is checked too (SPEC Section 2, revision 2).
    tr.diverged = cl.check_envelope();
    tr.metrics = cl.metrics();
    tr.t_end = cl.t();
    let end = cl.state();
    tr.final_state = if end.iter().all(|v| v.is_finite()) {
        end
    } else {
        last_valid
    };
    Ok(tr)
}

/// Steps `cl` with zero residual up to sample `n` (or until it leaves the envelope, meets
/// a non-finite input or an interrupt is requested), handing each completed sample to
/// `each`: the loop of [`simulate`], compiled for `level`'s one-vehicle code
/// ([`crate::math::lanes::Level::one_vehicle`]; the same bits).
#[inline]
fn run_samples(
    level: crate::math::lanes::Level,
    cl: &mut ClosedLoop,
    n: u64,
    mut each: impl FnMut(&Sample),
) {
    crate::math::lanes::compiled_for(
        level.one_vehicle(),
        #[inline(always)]
        || {
            let mut fixed = PackFixed::default();
            while cl.k() < n {
                if interrupt_requested() {
                    break;
                }
                match cl.step_with(Input::Residual(Tau::ZERO), &mut fixed) {
                    Some(s) => each(&s),
                    None => break,
                }
            }
        },
    )
}

/// The closed loop's two per-period computations over packs of `L` loops, each compiled
/// for the vector unit of its lane width: `f64` (one loop, portable code), `Lanes<4>`
/// (AVX2 when the CPU has it) and `Lanes<8>` (AVX-512F when the CPU has it); without the
/// feature the same generic code runs portably, with the same bits. The batch's dispatch
/// level picks the lane width (see [`crate::math::lanes::level`]).
pub trait Pack<const L: usize>: Real {
    /// [`integrate_pack`] in these lanes.
    fn integrate(
        loops: &mut [Option<&mut ClosedLoop>; L],
        holds: &[Hold],
        f0: &mut [[f64; 4]],
        fixed: &mut PackFixed<Self>,
    );
    /// [`evaluate_pack`] in these lanes.
    fn evaluate(
        loops: &[Option<&ClosedLoop>; L],
        out: &mut [Option<&mut Evaluation>; L],
        only_finite: bool,
        angles: &mut AngleCache<Self>,
    ) -> [bool; L];
}

impl Pack<1> for f64 {
    #[inline(always)]
    fn integrate(
        loops: &mut [Option<&mut ClosedLoop>; 1],
        holds: &[Hold],
        f0: &mut [[f64; 4]],
        fixed: &mut PackFixed<f64>,
    ) {
        integrate_pack::<f64, 1>(loops, holds, f0, fixed)
    }
    #[inline(always)]
    fn evaluate(
        loops: &[Option<&ClosedLoop>; 1],
        out: &mut [Option<&mut Evaluation>; 1],
        only_finite: bool,
        angles: &mut AngleCache<f64>,
    ) -> [bool; 1] {
        evaluate_pack::<f64, 1>(loops, out, only_finite, angles)
    }
}

/// Implements [`Pack`] for `Lanes<$n>` with functions compiled for `$feature`.
macro_rules! simd_pack {
    ($n:literal, $feature:tt, $int:ident, $eval:ident) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $feature)]
        unsafe fn $int(
            loops: &mut [Option<&mut ClosedLoop>; $n],
            holds: &[Hold],
            f0: &mut [[f64; 4]],
            fixed: &mut PackFixed<Lanes<$n>>,
        ) {
            integrate_pack::<Lanes<$n>, $n>(loops, holds, f0, fixed)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $feature)]
        unsafe fn $eval(
            loops: &[Option<&ClosedLoop>; $n],
            out: &mut [Option<&mut Evaluation>; $n],
            only_finite: bool,
            angles: &mut AngleCache<Lanes<$n>>,
        ) -> [bool; $n] {
            evaluate_pack::<Lanes<$n>, $n>(loops, out, only_finite, angles)
        }

        impl Pack<$n> for Lanes<$n> {
            #[inline]
            fn integrate(
                loops: &mut [Option<&mut ClosedLoop>; $n],
                holds: &[Hold],
                f0: &mut [[f64; 4]],
                fixed: &mut PackFixed<Self>,
            ) {
                #[cfg(target_arch = "x86_64")]
                if std::arch::is_x86_feature_detected!($feature) {
                    // SAFETY: the CPU has the feature the function is compiled for.
                    return unsafe { $int(loops, holds, f0, fixed) };
                }
                integrate_pack::<Lanes<$n>, $n>(loops, holds, f0, fixed)
            }
            #[inline]
            fn evaluate(
                loops: &[Option<&ClosedLoop>; $n],
                out: &mut [Option<&mut Evaluation>; $n],
                only_finite: bool,
                angles: &mut AngleCache<Self>,
            ) -> [bool; $n] {
                #[cfg(target_arch = "x86_64")]
                if std::arch::is_x86_feature_detected!($feature) {
                    // SAFETY: as above.
                    return unsafe { $eval(loops, out, only_finite, angles) };
                }
                evaluate_pack::<Lanes<$n>, $n>(loops, out, only_finite, angles)
            }
        }
    };
}
simd_pack!(4, "avx2", integrate_avx2, evaluate_avx2);
simd_pack!(8, "avx512f", integrate_avx512, evaluate_avx512);
