//! A whole run (SPEC Section 11): the number of samples K = round(t_final / dt), the
//! recorded arrays ([`Trajectory`]) and [`simulate`], which steps a [`ClosedLoop`] K
//! times and checks the state at t_final.

use crate::error::{check_positive, CoreError, Result};

use crate::physics::model::Tau;

use super::cancel::Cancel;
use super::integrate::PackFixed;
use super::loop_config::LoopConfig;
use super::vehicle::{ClosedLoop, Input, Metrics, Sample};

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

/// Runs a closed loop for K = round(t_final / dt) samples and records it (not
/// cancellable: [`simulate_into`] with [`Cancel::never`]).
pub fn simulate(cfg: &LoopConfig, t_final: f64, record: bool) -> Result<Trajectory> {
    simulate_into(cfg, t_final, record, Vec::with_capacity, &Cancel::never())
}

/// [`simulate`] recording into buffers from `alloc(len)` (each empty, with room for at
/// least `len` values), e.g. [`crate::closed_loop::pool::BufferPool::take`]; the same
/// results. `cancel` is polled at every control sample: once it is cancelled the run
/// stops there and returns what it has (`t_end` < K dt, not flagged diverged unless the
/// state there is outside the envelope), which the caller that cancelled it discards.
pub fn simulate_into(
    cfg: &LoopConfig,
    t_final: f64,
    record: bool,
    mut alloc: impl FnMut(usize) -> Vec<f64>,
    cancel: &Cancel,
) -> Result<Trajectory> {
    let n = n_samples(t_final, cfg.dt)?;
    let mut cl = ClosedLoop::new(cfg)?;
    let mut tr = Trajectory::with_buffers(if record { n as usize } else { 0 }, &mut alloc);
    let mut last_valid = cl.state();
    run_samples(crate::math::lanes::level(), &mut cl, n, cancel, |s| {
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
/// a non-finite input or `cancel` is cancelled), handing each completed sample to
/// `each`: the loop of [`simulate`], compiled for `level`'s one-vehicle code
/// ([`crate::math::lanes::Level::one_vehicle`]; the same bits).
#[inline]
pub(super) fn run_samples(
    level: crate::math::lanes::Level,
    cl: &mut ClosedLoop,
    n: u64,
    cancel: &Cancel,
    mut each: impl FnMut(&Sample),
) {
    crate::math::lanes::compiled_for(
        level.one_vehicle(),
        #[inline(always)]
        || {
            let mut fixed = PackFixed::default();
            while cl.k() < n {
                if cancel.is_cancelled() {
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
