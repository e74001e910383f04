//! The observation table, written once: every entry's name, quantity, scale, unit and
//! bounds. [`Env::observe`](super::Env::observe) writes `clamp(quantity / scale, low,
//! high)` per entry (0 for a non-finite quantity, which the episode never hands back: it
//! ends as diverged first), [`EnvParams::obs_bounds`](super::EnvParams::obs_bounds) and
//! the exported [`layout`] read the same rows.

use crate::math::kernels;
use crate::math::lanes::Real;
use serde::Serialize;

use super::args::ActionMode;
use super::reward::TAU_SCALE;
use super::scenario::PAPER_AMPLITUDE;
use crate::closed_loop::PendingSample;

/// Number of observation entries shared by every mode.
pub const OBS_BASE: usize = 22;
/// Bound of the scaled entries (entries are scaled, then clipped to +-OBS_BOUND).
pub const OBS_BOUND: f32 = 10.0;
/// Scale of the elapsed-time entry of the observation [s]: it saturates at 1 after the
/// initial transient, whatever the episode length (so a policy trained on short episodes
/// sees the same feature on long ones).
pub const TIME_SCALE: f64 = 600.0;

/// One row of the table.
#[derive(Debug, Clone, Copy)]
pub struct Row {
    /// Entry name.
    pub name: &'static str,
    /// What it measures.
    pub quantity: &'static str,
    /// Divisor applied to the quantity.
    pub scale: f64,
    /// Unit of the quantity (before scaling).
    pub unit: &'static str,
    /// Lower bound of the scaled entry.
    pub low: f32,
    /// Upper bound of the scaled entry.
    pub high: f32,
}

const B: f32 = OBS_BOUND;

const fn row(name: &'static str, quantity: &'static str, scale: f64, unit: &'static str) -> Row {
    Row {
        name,
        quantity,
        scale,
        unit,
        low: -B,
        high: B,
    }
}

const fn unit_row(name: &'static str, quantity: &'static str) -> Row {
    Row {
        name,
        quantity,
        scale: 1.0,
        unit: "1",
        low: -1.0,
        high: 1.0,
    }
}

/// The entries every mode shares, in order; [`quantities`] computes them.
pub const BASE: [Row; OBS_BASE] = [
    row("xe", "along-track error x_e", 50.0, "m"),
    row("ye", "cross-track error y_e", 50.0, "m"),
    row("ze", "depth error z_e", 10.0, "m"),
    unit_row("sin_chi_e", "sin of the course error psi + beta - theta"),
    unit_row("cos_chi_e", "cos of the course error psi + beta - theta"),
    unit_row("sin_psi_e", "sin of the heading error psi - psi_ref"),
    unit_row("cos_psi_e", "cos of the heading error psi - psi_ref"),
    row("u_e", "surge speed error of the SMC law", 1.0, "m/s"),
    row("u", "surge speed", 5.0, "m/s"),
    row("v", "sway speed", 1.0, "m/s"),
    row("w", "heave speed", 1.0, "m/s"),
    row("r", "yaw rate", 0.1, "rad/s"),
    row("s_psi", "heading sliding variable", 0.1, "rad/s"),
    row("s_z", "depth sliding variable", 1.0, "m/s"),
    row(
        "fhat_u",
        "observer estimate of f_u",
        PAPER_AMPLITUDE[0],
        "N",
    ),
    row(
        "fhat_v",
        "observer estimate of f_v",
        PAPER_AMPLITUDE[1],
        "N",
    ),
    row(
        "fhat_w",
        "observer estimate of f_w",
        PAPER_AMPLITUDE[2],
        "N",
    ),
    row(
        "fhat_r",
        "observer estimate of f_r",
        PAPER_AMPLITUDE[3],
        "N m",
    ),
    row("theta_dot", "turn rate of the path tangent", 0.01, "rad/s"),
    row("speed_ref", "horizontal speed of the reference", 5.0, "m/s"),
    row("zdot_ref", "vertical speed of the reference", 0.5, "m/s"),
    Row {
        name: "time",
        quantity: "elapsed time (saturates at 1)",
        scale: TIME_SCALE,
        unit: "s",
        low: 0.0,
        high: 1.0,
    },
];

/// The baseline's tau (residual and gains modes).
pub const TAU_BASE: [Row; 3] = [
    row("tau_base_u", "baseline surge force", TAU_SCALE[0], "N"),
    row("tau_base_r", "baseline yaw moment", TAU_SCALE[1], "N m"),
    row("tau_base_w", "baseline heave force", TAU_SCALE[2], "N"),
];

/// The quantities of [`BASE`] at a sample, at time `t` [s], in their units.
#[inline]
pub fn quantities(s: &PendingSample, t: f64) -> [f64; OBS_BASE] {
    let [q] = quantities_pack::<f64, 1>(&[s], &[t]);
    q
}

/// [`quantities`] of the samples `s[i]` at times `t[i]` side by side in the
/// `L = R::LANES` lanes of `R` (the kernels of the angles over the lanes; every lane
/// runs the scalar operations, so the same bits as one sample at a time).
#[inline(always)]
pub fn quantities_pack<R: Real, const L: usize>(
    s: &[&PendingSample; L],
    t: &[f64; L],
) -> [[f64; OBS_BASE]; L] {
    let lanes = |f: &dyn Fn(&PendingSample) -> f64| R::from_fn(|i| f(s[i]));
    let (psi, u, v) = (
        lanes(&|s| s.state[3]),
        lanes(&|s| s.state[4]),
        lanes(&|s| s.state[5]),
    );
    let beta = kernels::atan2(v, u);
    let chi_e = psi + beta - lanes(&|s| s.guidance.theta);
    let psi_e = psi - lanes(&|s| s.refs.psi);
    let speed_ref = kernels::hypot(lanes(&|s| s.reference.dp[0]), lanes(&|s| s.reference.dp[1]));
    // One argument reduction per angle (the same bits as separate sin and cos).
    let (sin_chi_e, cos_chi_e) = kernels::sin_cos(chi_e);
    let (sin_psi_e, cos_psi_e) = kernels::sin_cos(psi_e);
    let mut out = [[0.0; OBS_BASE]; L];
    for (i, (q, s)) in out.iter_mut().zip(s).enumerate() {
        let (g, st) = (&s.guidance, &s.state);
        *q = [
            g.xe,
            g.ye,
            g.ze,
            sin_chi_e.lane(i),
            cos_chi_e.lane(i),
            sin_psi_e.lane(i),
            cos_psi_e.lane(i),
            s.smc.u_e,
            st[4],
            st[5],
            st[6],
            st[7],
            s.smc.s_psi,
            s.smc.s_z,
            s.fhat[0],
            s.fhat[1],
            s.fhat[2],
            s.fhat[3],
            g.theta_dot,
            speed_ref.lane(i),
            s.reference.dp[2],
            t[i],
        ];
    }
    out
}

/// Scales and clips one quantity for its row (0 when not finite).
#[inline]
pub fn put(r: &Row, x: f64) -> f32 {
    let y = x / r.scale;
    if y.is_finite() {
        y.clamp(r.low as f64, r.high as f64) as f32
    } else {
        0.0
    }
}

/// Observation dimension of `mode`: the shared entries, the baseline's tau (not in direct
/// mode) and the previous action.
pub const fn obs_dim(mode: ActionMode) -> usize {
    OBS_BASE + has_tau_base(mode) as usize * TAU_BASE.len() + mode.act_dim()
}

/// The largest observation dimension of any mode (the gains mode's), for stack buffers.
pub const MAX_OBS_DIM: usize = obs_dim(ActionMode::Gains);

/// Whether the baseline's tau is observed.
#[inline]
pub const fn has_tau_base(mode: ActionMode) -> bool {
    !matches!(mode, ActionMode::Direct)
}

/// One entry of the exported layout.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct ObsEntry {
    /// Position in the observation.
    pub index: usize,
    /// Entry name.
    pub name: String,
    /// What it measures.
    pub quantity: String,
    /// Divisor applied to the quantity.
    pub scale: f64,
    /// Unit of the quantity.
    pub unit: String,
    /// Lower bound.
    pub low: f32,
    /// Upper bound.
    pub high: f32,
}

/// The whole observation layout of `mode`, entry by entry.
pub fn layout(mode: ActionMode) -> Vec<ObsEntry> {
    let mut rows: Vec<(String, Row)> = BASE.iter().map(|r| (r.name.to_string(), *r)).collect();
    if has_tau_base(mode) {
        rows.extend(TAU_BASE.iter().map(|r| (r.name.to_string(), *r)));
    }
    for c in 0..mode.act_dim() {
        let what = match mode {
            ActionMode::Gains => super::args::SCHEDULED_GAINS[c],
            _ => ["tau_u", "tau_r", "tau_w"][c],
        };
        rows.push((
            format!("prev_action_{what}"),
            Row {
                quantity: "previous action (clipped)",
                ..unit_row("", "")
            },
        ));
    }
    rows.into_iter()
        .enumerate()
        .map(|(index, (name, r))| ObsEntry {
            index,
            name,
            quantity: r.quantity.to_string(),
            scale: r.scale,
            unit: r.unit.to_string(),
            low: r.low,
            high: r.high,
        })
        .collect()
}
