//! Disturbance observer of the paper's Eqs. (25)-(26) (SPEC Section 7).
//!
//! States (uhat, vhat, what, rhat, fhat_u, fhat_v, fhat_w, fhat_r), driven by the measured
//! nu = (u, v, w, r) and the applied tau; integrated as part of the one augmented ODE of
//! SPEC Section 8. The disturbance gain acts through kappa_i: the channel's nominal
//! inertia by default (SPEC choice), 1 in the literal reading ("literal-gains"); the
//! observer gain group [`ObserverGains`] is folded with kappa into [`ScaledGains`].

use crate::math::lanes::Real;
use crate::physics::model::Vehicle;
use crate::physics::params::ObserverGains;

/// How the observer's disturbance gains are scaled: "default" | "literal-gains".
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ObserverGainMode {
    /// kappa_i = nominal m11, m22, m33, I11 (SPEC default).
    #[default]
    Default,
    /// kappa_i = 1 (the paper's literal Eq. 25).
    LiteralGains,
}

/// Observer gains with kappa folded in: `l` (velocity) and `lk = l_f kappa` (disturbance).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct ScaledGains {
    /// l_u, l_v, l_w, l_r [1/s].
    pub l: [f64; 4],
    /// l_fi kappa_i, in u, v, w, r order.
    pub lk: [f64; 4],
}

impl ScaledGains {
    /// The observer gains `g` scaled for the nominal vehicle `veh`.
    pub fn new(g: &ObserverGains, veh: &Vehicle, mode: ObserverGainMode) -> Self {
        let [kappa_u, kappa_v, kappa_w, kappa_r] = match mode {
            ObserverGainMode::Default => veh.inertias(),
            ObserverGainMode::LiteralGains => [1.0; 4],
        };
        ScaledGains {
            l: [g.l_u, g.l_v, g.l_w, g.l_r],
            lk: [
                g.l_fu * kappa_u,
                g.l_fv * kappa_v,
                g.l_fw * kappa_w,
                g.l_fr * kappa_r,
            ],
        }
    }
}

/// Observer derivative (Eq. 25): `o = (uhat, vhat, what, rhat, fhat_u, fhat_v, fhat_w,
/// fhat_r)`, measured `nu = (u, v, w, r)`, applied `tau`; writes `d = o'` in the same
/// order, with velocity gains `l` and disturbance gains `neg_lk = -l_f kappa` (negated
/// once by the caller). `F_u(uhat, v, w, r)` substitutes the estimate for its own channel
/// only.
#[inline(always)]
pub fn observer_derivative<R: Real>(
    veh: &Vehicle<R>,
    (l, neg_lk): (&[R; 4], &[R; 4]),
    o: &[R; 8],
    nu: &[R; 4],
    tau: &[R; 3],
    d: &mut [R; 8],
) {
    let [u, v, w, r] = *nu;
    let [u_hat, v_hat, w_hat, r_hat, fu_hat, fv_hat, fw_hat, fr_hat] = *o;
    let [l_u, l_v, l_w, l_r] = *l;
    let [nlk_u, nlk_v, nlk_w, nlk_r] = *neg_lk;
    let [tau_u, tau_r, tau_w] = *tau;
    let (e_u, e_v, e_w, e_r) = (u_hat - u, v_hat - v, w_hat - w, r_hat - r);
    *d = [
        (veh.f_u(u_hat, v, w, r) + tau_u + fu_hat) * veh.inv_m11 - l_u * e_u,
        (veh.f_v(u, v_hat, w, r) + fv_hat) * veh.inv_m22 - l_v * e_v,
        (veh.f_w(u, v, w_hat, r) + tau_w + fw_hat) * veh.inv_m33 - l_w * e_w,
        (veh.f_r(u, v, w, r_hat) + tau_r + fr_hat) * veh.inv_i11 - l_r * e_r,
        nlk_u * e_u,
        nlk_v * e_v,
        nlk_w * e_w,
        nlk_r * e_r,
    ];
}
