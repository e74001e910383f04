//! The closed loop of one vehicle (SPEC Sections 8, 10, 11): at each control sample
//! t_k = k dt it reads the state, runs guidance (Eqs. 3-7), the reference derivatives
//! (SPEC Section 5), the SMC laws (Eqs. 10-20) with the observer estimate (Eq. 25),
//! the input optimisation (Eq. 23) and optional saturation; then it integrates plant
//! (Eq. 2), observer (Eq. 25) and command filters as one ODE over [t_k, t_k + dt] with
//! n_sub classical RK4 steps under zero-order hold, the disturbance (Eq. 27) evaluated at
//! each stage's own time. Metrics follow Eq. (28) as SPEC Section 10 fixes it.
//!
//! [`ClosedLoop`] is a `Copy` value that steps one control period without allocating, so
//! the RL environments and the batch step many of them with the same code as
//! [`simulate`].

use crate::control::{saturate, smc, ControllerKind, Opsmc, SmcOutput};
use crate::disturbance::Disturbance;
use crate::error::{check_positive, CoreError, Result};
use crate::filter::{filter_accel, filter_derivative, DerivativeMode, DifferenceState, References};
use crate::guidance::{ppg, GuidanceLaw, GuidanceOutput};
use crate::model::{sin_cos_near, ssa, Vehicle, PSI, U};
use crate::observer::{observer_derivative, ObserverGainMode, ObserverGains};
use crate::params::{
    check_opsmc_weights, check_tau_limits, Coefficients, Gains, Perturbation, DEFAULT_OPSMC_WEIGHTS,
};
use crate::reference::{Path, RefPoint, PAPER_INITIAL_STATE};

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

/// A named paper scenario (SPEC Section 3).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scenario {
    /// Case 1.
    PaperLine,
    /// Case 2.
    PaperCurve,
}

impl Scenario {
    /// Parses "paper-line" | "paper-curve".
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "paper-line" => Ok(Scenario::PaperLine),
            "paper-curve" => Ok(Scenario::PaperCurve),
            _ => Err(CoreError::invalid(
                "scenario",
                format!("{name:?}"),
                "\"paper-line\", \"paper-curve\"",
            )),
        }
    }

    /// The scenario's reference path.
    pub fn path(&self) -> Path {
        match self {
            Scenario::PaperLine => Path::PaperLine,
            Scenario::PaperCurve => Path::PaperCurve,
        }
    }

    /// The scenario's duration [s] (3000 s for both; SPEC Section 3).
    pub fn t_final(&self) -> f64 {
        3000.0
    }
}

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
    /// Actuator limits (tau_u_max, tau_r_max, tau_w_max), none by default.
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
        for (name, d) in crate::params::COEFFICIENT_NAMES
            .iter()
            .zip(self.perturbation.deltas)
        {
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
        for (name, v) in crate::params::GAIN_NAMES.iter().zip(self.gains.as_array()) {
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
    pub fn add(&mut self, g: &GuidanceOutput, tau: &[f64; 3], dt: f64) {
        self.iae[0] += g.xe.abs() * dt;
        self.iae[1] += g.ye.abs() * dt;
        self.iae[2] += g.ze.abs() * dt;
        for (acc, t) in self.isv.iter_mut().zip(tau) {
            *acc += t * t * dt;
        }
    }
}

/// How the applied input is formed at a sample.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub enum Input {
    /// The baseline controller's output plus this residual (N, N m, N), then saturation.
    Residual([f64; 3]),
    /// This input directly (then saturation); the baseline is still evaluated for
    /// reporting and its OPSMC memory advances.
    Direct([f64; 3]),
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
    pub tau_base: [f64; 3],
    /// Applied input.
    pub tau: [f64; 3],
    /// True disturbance f(t_k).
    pub f: [f64; 4],
    /// Observer estimate fhat at t_k.
    pub fhat: [f64; 4],
}

/// The controller's computation at one sample, before it is applied
/// ([`ClosedLoop::evaluate`], [`ClosedLoop::advance`]).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    /// The sample as far as it is known before integration (`tau` = `tau_base`, `f` = 0).
    pub sample: Sample,
    /// The baseline's output after OPSMC, before saturation.
    pub tau_opt: [f64; 3],
    psi_cmd: f64,
    diff_next: DifferenceState,
}

/// One vehicle's closed loop, stepped one control period at a time.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy)]
pub struct ClosedLoop {
    plant: Vehicle,
    nominal: Vehicle,
    gains: Gains,
    og: ObserverGains,
    controller: ControllerKind,
    guidance: GuidanceLaw,
    derivative: DerivativeMode,
    opsmc: Opsmc,
    limits: Option<[f64; 3]>,
    path: Path,
    dist: Disturbance,
    dt: f64,
    h: f64,
    n_sub: u32,
    x: [f64; N_AUG],
    k: u64,
    diff: DifferenceState,
    metrics: Metrics,
    diverged: bool,
}

impl ClosedLoop {
    /// A loop at t = 0 in the initial state of `cfg`.
    pub fn new(cfg: &LoopConfig) -> Result<Self> {
        cfg.validate()?;
        let nominal = Vehicle::new(&Coefficients::nps_auv_ii());
        let plant = Vehicle::new(&Coefficients::nps_auv_ii().perturbed(&cfg.perturbation));
        let h = cfg.dt / cfg.n_sub as f64;
        let mut dist = cfg.disturbance;
        dist.prepare(h);
        let mut x = [0.0; N_AUG];
        x[..8].copy_from_slice(&cfg.initial_state);
        // Observer starts at the measured velocities with fhat = 0 (SPEC Section 7).
        x[OBS..OBS + 4].copy_from_slice(&cfg.initial_state[4..8]);
        Ok(ClosedLoop {
            plant,
            nominal,
            gains: cfg.gains,
            og: ObserverGains::new(&cfg.gains, &nominal, cfg.observer_gains),
            controller: cfg.controller,
            guidance: cfg.guidance,
            derivative: cfg.derivative,
            opsmc: Opsmc::new(cfg.opsmc_weights),
            limits: cfg.tau_limits,
            path: cfg.path,
            dist,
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
        let mut s = [0.0; 8];
        s.copy_from_slice(&self.x[..8]);
        s
    }

    /// The whole augmented state (plant, observer, filters).
    pub fn augmented_state(&self) -> &[f64; N_AUG] {
        &self.x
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
        let obs = (
            self.gains.l_u,
            self.gains.l_v,
            self.gains.l_w,
            self.gains.l_r,
            self.gains.l_fu,
            self.gains.l_fv,
            self.gains.l_fw,
            self.gains.l_fr,
        );
        self.gains = *g;
        (
            self.gains.l_u,
            self.gains.l_v,
            self.gains.l_w,
            self.gains.l_r,
            self.gains.l_fu,
            self.gains.l_fv,
            self.gains.l_fw,
            self.gains.l_fr,
        ) = obs;
    }

    /// The reference path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The true disturbance (mutable: its `bias` may be changed between samples).
    pub fn disturbance_mut(&mut self) -> &mut Disturbance {
        &mut self.dist
    }

    /// The true disturbance.
    pub fn disturbance(&self) -> &Disturbance {
        &self.dist
    }

    /// The nominal vehicle used by controller and observer.
    pub fn nominal(&self) -> &Vehicle {
        &self.nominal
    }

    /// Actuator limits, if any.
    pub fn tau_limits(&self) -> Option<[f64; 3]> {
        self.limits
    }

    /// Whether the state at the next sample is inside the validity envelope (all finite,
    /// u >= 0; SPEC Section 2).
    #[inline]
    pub fn state_valid(&self) -> bool {
        self.x.iter().all(|v| v.is_finite()) && self.x[U] >= 0.0
    }

    /// Runs sample k and integrates to t_{k+1}. Returns `None` (and marks the loop
    /// diverged, leaving the state untouched) when the state at t_k is outside the
    /// validity envelope.
    #[inline]
    pub fn step(&mut self, input: Input) -> Option<Sample> {
        if self.diverged || !self.state_valid() {
            self.diverged = true;
            return None;
        }
        let ev = self.evaluate();
        Some(self.advance(&ev, input))
    }

    /// Everything the controller computes at the current sample t_k (guidance,
    /// references, SMC, OPSMC, saturation), without changing the loop. Call only while
    /// [`ClosedLoop::state_valid`] holds.
    #[inline]
    pub fn evaluate(&self) -> Evaluation {
        let t = self.t();
        let s = self.state();
        let rp = self.path.eval(t);
        let g = ppg(self.guidance, &self.gains, &s, &rp);
        let mut diff_next = self.diff;
        let (refs, psi_cmd) = match self.derivative {
            DerivativeMode::Filter => {
                // The filters start at the first sample's raw guidance, with zero rates.
                let (psi_f, psi_f_dot, u_f, u_f_dot) = if self.k == 0 {
                    (g.psi_d, 0.0, g.u_d, 0.0)
                } else {
                    (
                        self.x[FIL],
                        self.x[FIL + 1],
                        self.x[FIL + 2],
                        self.x[FIL + 3],
                    )
                };
                let psi_cmd = psi_f + ssa(g.psi_d - psi_f);
                let refs = References {
                    psi: psi_f,
                    r: psi_f_dot,
                    r_dot: filter_accel(psi_f, psi_f_dot, psi_cmd),
                    u: u_f,
                    u_dot: u_f_dot,
                };
                (refs, psi_cmd)
            }
            DerivativeMode::Difference => {
                let (refs, next) = self.diff.next(g.psi_d, g.u_d, self.dt);
                diff_next = next;
                (refs, 0.0)
            }
        };
        let mut fhat = [0.0; 4];
        fhat.copy_from_slice(&self.x[OBS + 4..OBS + 8]);
        let used = if self.controller.uses_observer() {
            fhat
        } else {
            [0.0; 4]
        };
        let out = smc(&self.nominal, &self.gains, &s, &refs, &rp, &used);
        let tau_opt = match self.controller {
            ControllerKind::OpsmcDo => self.opsmc.apply(&out.tau),
            _ => out.tau,
        };
        let tau_base = saturate(tau_opt, self.limits);
        Evaluation {
            sample: Sample {
                t,
                state: s,
                guidance: g,
                reference: rp,
                refs,
                smc: out,
                tau_base,
                tau: tau_base,
                f: [0.0; 4],
                fhat,
            },
            tau_opt,
            psi_cmd,
            diff_next,
        }
    }

    /// Applies an evaluation of the current sample (from [`ClosedLoop::evaluate`], with
    /// the loop unchanged since) with `input`, records the metrics and integrates to
    /// t_{k+1}. Returns the completed sample.
    #[inline]
    pub fn advance(&mut self, ev: &Evaluation, input: Input) -> Sample {
        let mut smp = ev.sample;
        (smp.tau, smp.f) = self.apply(ev, input);
        smp
    }

    /// [`ClosedLoop::advance`] without building the sample: returns the applied input
    /// and the true disturbance at t_k (the rest is in `ev.sample`).
    #[inline]
    pub fn apply(&mut self, ev: &Evaluation, input: Input) -> ([f64; 3], [f64; 4]) {
        let smp = &ev.sample;
        if self.derivative == DerivativeMode::Filter && self.k == 0 {
            self.x[FIL] = smp.refs.psi;
            self.x[FIL + 1] = 0.0;
            self.x[FIL + 2] = smp.refs.u;
            self.x[FIL + 3] = 0.0;
        }
        self.diff = ev.diff_next;
        self.opsmc.commit(smp.tau_base);
        let o = ev.tau_opt;
        let tau = match input {
            Input::Residual(d) => saturate([o[0] + d[0], o[1] + d[1], o[2] + d[2]], self.limits),
            Input::Direct(tau) => saturate(tau, self.limits),
        };
        self.metrics.add(&smp.guidance, &tau, self.dt);
        let f = self.integrate(smp.t, &tau, ev.psi_cmd, smp.guidance.u_d);
        self.k += 1;
        (tau, f)
    }

    /// Integrates the augmented ODE over [t, t + dt] under zero-order hold; returns f(t).
    #[inline]
    fn integrate(&mut self, t: f64, tau: &[f64; 3], psi_cmd: f64, u_cmd: f64) -> [f64; 4] {
        let h = self.h;
        let mut cur = self.dist.cursor(t);
        let f0 = cur.value(&self.dist);
        let mut f_start = f0;
        let mut x = self.x;
        let mut k1 = [0.0; N_AUG];
        let mut k2 = [0.0; N_AUG];
        let mut k3 = [0.0; N_AUG];
        let mut k4 = [0.0; N_AUG];
        let mut xs = [0.0; N_AUG];
        let psi_k = x[PSI];
        let (s_k, c_k) = psi_k.sin_cos();
        for _ in 0..self.n_sub {
            cur.advance(&self.dist);
            let f_mid = cur.value(&self.dist);
            cur.advance(&self.dist);
            let f_end = cur.value(&self.dist);
            let psi0 = x[PSI];
            // One sin/cos per control period; the later steps rotate from it.
            let (s0, c0) = if psi0 == psi_k {
                (s_k, c_k)
            } else {
                sin_cos_near(psi0, psi_k, s_k, c_k)
            };
            self.deriv(&x, (s0, c0), tau, psi_cmd, u_cmd, &f_start, &mut k1);
            for i in 0..N_AUG {
                xs[i] = x[i] + 0.5 * h * k1[i];
            }
            let sc = sin_cos_near(xs[PSI], psi0, s0, c0);
            self.deriv(&xs, sc, tau, psi_cmd, u_cmd, &f_mid, &mut k2);
            for i in 0..N_AUG {
                xs[i] = x[i] + 0.5 * h * k2[i];
            }
            let sc = sin_cos_near(xs[PSI], psi0, s0, c0);
            self.deriv(&xs, sc, tau, psi_cmd, u_cmd, &f_mid, &mut k3);
            for i in 0..N_AUG {
                xs[i] = x[i] + h * k3[i];
            }
            let sc = sin_cos_near(xs[PSI], psi0, s0, c0);
            self.deriv(&xs, sc, tau, psi_cmd, u_cmd, &f_end, &mut k4);
            for i in 0..N_AUG {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            f_start = f_end;
        }
        self.x = x;
        f0
    }

    /// Derivative of the augmented state.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn deriv(
        &self,
        x: &[f64; N_AUG],
        (sp, cp): (f64, f64),
        tau: &[f64; 3],
        psi_cmd: f64,
        u_cmd: f64,
        f: &[f64; 4],
        dx: &mut [f64; N_AUG],
    ) {
        let (plant, rest) = dx.split_at_mut(8);
        let (obs, fil) = rest.split_at_mut(8);
        let s: &[f64; 8] = x[..8].try_into().unwrap();
        self.plant
            .derivative_sc(s, sp, cp, tau, f, plant.try_into().unwrap());
        let o: &[f64; 8] = x[OBS..OBS + 8].try_into().unwrap();
        let nu = [x[4], x[5], x[6], x[7]];
        observer_derivative(
            &self.nominal,
            &self.og,
            o,
            &nu,
            tau,
            obs.try_into().unwrap(),
        );
        match self.derivative {
            DerivativeMode::Filter => {
                let q: &[f64; 4] = x[FIL..].try_into().unwrap();
                filter_derivative(q, psi_cmd, u_cmd, fil.try_into().unwrap());
            }
            DerivativeMode::Difference => fil.fill(0.0),
        }
    }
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
    /// Whether the run left the validity envelope.
    pub diverged: bool,
    /// The divergence time, or K dt (the end of the last control period).
    pub t_end: f64,
    /// The plant state at t_end (at divergence: that sample's state if finite, else the
    /// last recorded sample's).
    pub final_state: [f64; 8],
}

impl Trajectory {
    fn with_capacity(k: usize) -> Self {
        let v = |n: usize| Vec::with_capacity(k * n);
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
        self.tau_nom.extend_from_slice(&s.smc.tau);
        self.tau.extend_from_slice(&s.tau);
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
    if !(1.0..1e10).contains(&k) {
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
    let n = n_samples(t_final, cfg.dt)?;
    let mut cl = ClosedLoop::new(cfg)?;
    let mut tr = Trajectory::with_capacity(if record { n as usize } else { 0 });
    let mut last_state = cl.state();
    while cl.k() < n {
        if interrupt_requested() {
            break;
        }
        match cl.step(Input::Residual([0.0; 3])) {
            Some(s) => {
                last_state = s.state;
                if record {
                    tr.push(&s);
                }
            }
            None => break,
        }
    }
    tr.metrics = cl.metrics();
    tr.diverged = cl.diverged();
    tr.t_end = cl.t();
    let s = cl.state();
    tr.final_state = if s.iter().all(|v| v.is_finite()) {
        s
    } else {
        last_state
    };
    Ok(tr)
}
