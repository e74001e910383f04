//! Sliding-mode controllers for speed (Eqs. 10-12), heading (Eqs. 13-16) and depth
//! (Eqs. 17-20), and the input optimisation of Eqs. (21)-(24) (OPSMC), SPEC Section 6;
//! optional actuator saturation.

use crate::control::filter::References;
use crate::math::lanes::Real;
use crate::mission::reference::RefPoint;
use crate::physics::model::{ssa, Tau, Vehicle, PSI, R, U, V, W, Z};
use crate::physics::params::ControllerGains;

/// Which controller produces tau: "smc" | "smc_do" | "opsmc_do".
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// SMC without disturbance compensation (fhat = 0 in the laws).
    Smc,
    /// SMC with the disturbance observer's estimate.
    SmcDo,
    /// SMC+DO followed by the input optimisation of Eq. (23) (the paper's method).
    #[default]
    OpsmcDo,
}

impl ControllerKind {
    /// The name of this controller.
    pub fn name(&self) -> &'static str {
        match self {
            ControllerKind::Smc => "smc",
            ControllerKind::SmcDo => "smc_do",
            ControllerKind::OpsmcDo => "opsmc_do",
        }
    }

    /// Whether the laws use the observer estimate.
    pub fn uses_observer(&self) -> bool {
        !matches!(self, ControllerKind::Smc)
    }
}

/// Errors and sliding variables of one SMC evaluation, with the resulting nominal input.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct SmcOutput {
    /// tau_nom.
    pub tau: Tau,
    /// Surge error u_e = u - u_d [m/s].
    pub u_e: f64,
    /// Heading error psi_e = wrap(psi - psi_d) [rad].
    pub psi_e: f64,
    /// Heading sliding variable s_psi [rad/s].
    pub s_psi: f64,
    /// Depth sliding variable s_z [m/s].
    pub s_z: f64,
}

/// Evaluates the three SMC laws (Eqs. 12, 16, 20) on the nominal vehicle `veh` at the
/// measured state `s`, with references `refs` (heading, speed), depth reference `rp` and
/// disturbance compensation `fhat` (u, v, w, r order; pass zeros for "smc").
#[inline]
pub fn smc(
    veh: &Vehicle,
    g: &ControllerGains,
    s: &[f64; 8],
    refs: &References,
    rp: &RefPoint,
    fhat: &[f64; 4],
) -> SmcOutput {
    let ([tau_u, tau_r, tau_w], [u_e, psi_e, s_psi, s_z]) = smc_lanes(
        veh,
        [g.k_u, g.k_psi, g.k_s1, g.k_z, g.k_s2],
        s,
        &[refs.psi, refs.r, refs.r_dot, refs.u, refs.u_dot],
        (&rp.p, &rp.dp, &rp.ddp),
        fhat,
    );
    SmcOutput {
        tau: Tau::new(tau_u, tau_r, tau_w),
        u_e,
        psi_e,
        s_psi,
        s_z,
    }
}

/// [`smc`] for one vehicle or a pack (the same operations in every lane): gains
/// `(k_u, k_psi, k_s1, k_z, k_s2)`, references `(psi, r, r', u, u')` in the order of
/// [`References`], reference `(p_d, p_d', p_d'')`; returns tau_nom (tau_u, tau_r, tau_w)
/// and (u_e, psi_e, s_psi, s_z).
#[inline(always)]
pub fn smc_lanes<R: Real>(
    veh: &Vehicle<R>,
    [k_u, k_psi, k_s1, k_z, k_s2]: [R; 5],
    s: &[R; 8],
    &[ref_psi, ref_r, ref_r_dot, ref_u, ref_u_dot]: &[R; 5],
    (p, dp, ddp): (&[R; 3], &[R; 3], &[R; 3]),
    fhat: &[R; 4],
) -> ([R; 3], [R; 4]) {
    let (u, v, w, r) = (s[U], s[V], s[W], s[R]);
    let [fhat_u, _, fhat_w, fhat_r] = *fhat;
    let (z_d, z_d_dot, z_d_ddot) = (p[2], dp[2], ddp[2]);
    // Speed.
    let u_e = u - ref_u;
    let tau_u = veh.m11 * (-k_u * u_e + ref_u_dot) - veh.f_u(u, v, w, r) - fhat_u;
    // Heading.
    let psi_e = ssa(s[PSI] - ref_psi);
    let psi_e_dot = r - ref_r;
    let s_psi = k_psi * psi_e + psi_e_dot;
    let tau_r =
        veh.i11 * (-k_s1 * s_psi + ref_r_dot - k_psi * psi_e_dot) - veh.f_r(u, v, w, r) - fhat_r;
    // Depth.
    let z_e = s[Z] - z_d;
    let z_e_dot = w - z_d_dot;
    let s_z = k_z * z_e + z_e_dot;
    let tau_w = veh.m33 * (-k_s2 * s_z + z_d_ddot - k_z * z_e_dot) - veh.f_w(u, v, w, r) - fhat_w;
    ([tau_u, tau_r, tau_w], [u_e, psi_e, s_psi, s_z])
}

/// OPSMC recursion of Eq. (23): tau(k) = (w1 tau_nom(k) + w2 tau(k-1)) / (w1 + w2 + w3),
/// per channel, with tau(-1) := tau_nom(0).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct Opsmc {
    w1: f64,
    w2: f64,
    sum: f64,
    prev: Option<Tau>,
}

impl Opsmc {
    /// A fresh optimiser for weights (w1, w2, w3).
    pub fn new([w1, w2, w3]: [f64; 3]) -> Self {
        Opsmc {
            w1,
            w2,
            sum: w1 + w2 + w3,
            prev: None,
        }
    }

    /// The optimised input for nominal input `tau_nom` (does not advance the memory).
    #[inline]
    pub fn apply(&self, tau_nom: &Tau) -> Tau {
        let prev = self.prev.unwrap_or(*tau_nom);
        tau_nom.zip_with(prev, |nom, prev| {
            (self.w1 * nom + self.w2 * prev) / self.sum
        })
    }

    /// Stores tau(k) as the previous input for the next sample.
    /// (w1, w2, w1 + w2 + w3) and the previous output, for [`Opsmc::apply`] written
    /// over lanes.
    #[inline(always)]
    pub fn parts(&self) -> (f64, f64, f64, Option<Tau>) {
        (self.w1, self.w2, self.sum, self.prev)
    }

    #[inline]
    pub fn commit(&mut self, tau: Tau) {
        self.prev = Some(tau);
    }
}

/// Saturates each channel to [-limit, limit] (`limits` holds tau_u_max [N], tau_r_max
/// [N m], tau_w_max [N]).
#[inline]
pub fn saturate(tau: Tau, limits: Option<Tau>) -> Tau {
    match limits {
        None => tau,
        Some(l) => tau.zip_with(l, |t, l| t.clamp(-l, l)),
    }
}
