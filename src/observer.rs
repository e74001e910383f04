//! Disturbance observer of the paper's Eqs. (25)-(26) (SPEC Section 7).
//!
//! States (uhat, vhat, what, rhat, fhat_u, fhat_v, fhat_w, fhat_r), driven by the measured
//! nu = (u, v, w, r) and the applied tau; integrated as part of the one augmented ODE of
//! SPEC Section 8. The disturbance gain acts through kappa_i: the channel's nominal
//! inertia by default (SPEC choice), 1 in the literal reading ("literal-gains").

use crate::error::{CoreError, Result};
use crate::model::Vehicle;
use crate::params::Gains;

/// How the observer's disturbance gains are scaled.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ObserverGainMode {
    /// kappa_i = nominal m11, m22, m33, I11 (SPEC default).
    #[default]
    Default,
    /// kappa_i = 1 (the paper's literal Eq. 25).
    LiteralGains,
}

impl ObserverGainMode {
    /// Parses "default" | "literal-gains".
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "default" => Ok(ObserverGainMode::Default),
            "literal-gains" => Ok(ObserverGainMode::LiteralGains),
            _ => Err(CoreError::invalid(
                "observer_gains",
                format!("{name:?}"),
                "\"default\", \"literal-gains\"",
            )),
        }
    }
}

/// Observer gains with kappa folded in: `l` (velocity) and `lk = l_f kappa` (disturbance).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct ObserverGains {
    /// l_u, l_v, l_w, l_r [1/s].
    pub l: [f64; 4],
    /// l_fi kappa_i, in u, v, w, r order.
    pub lk: [f64; 4],
}

impl ObserverGains {
    /// Gains from the controller gain set and the nominal vehicle.
    pub fn new(g: &Gains, veh: &Vehicle, mode: ObserverGainMode) -> Self {
        let kappa = match mode {
            ObserverGainMode::Default => veh.inertias(),
            ObserverGainMode::LiteralGains => [1.0; 4],
        };
        ObserverGains {
            l: [g.l_u, g.l_v, g.l_w, g.l_r],
            lk: [
                g.l_fu * kappa[0],
                g.l_fv * kappa[1],
                g.l_fw * kappa[2],
                g.l_fr * kappa[3],
            ],
        }
    }
}

/// Observer derivative (Eq. 25): `o = (uhat, vhat, what, rhat, fhat_u, fhat_v, fhat_w,
/// fhat_r)`, measured `nu = (u, v, w, r)`, applied `tau = (tau_u, tau_r, tau_w)`.
/// `F_u(uhat, v, w, r)` substitutes the estimate for its own channel only.
#[inline(always)]
pub fn observer_derivative(
    veh: &Vehicle,
    og: &ObserverGains,
    o: &[f64; 8],
    nu: &[f64; 4],
    tau: &[f64; 3],
    d: &mut [f64; 8],
) {
    let [u, v, w, r] = *nu;
    let e = [o[0] - u, o[1] - v, o[2] - w, o[3] - r];
    d[0] = (veh.f_u(o[0], v, w, r) + tau[0] + o[4]) * veh.inv[0] - og.l[0] * e[0];
    d[1] = (veh.f_v(u, o[1], w, r) + o[5]) * veh.inv[1] - og.l[1] * e[1];
    d[2] = (veh.f_w(u, v, o[2], r) + tau[2] + o[6]) * veh.inv[2] - og.l[2] * e[2];
    d[3] = (veh.f_r(u, v, w, o[3]) + tau[1] + o[7]) * veh.inv[3] - og.l[3] * e[3];
    d[4] = -og.lk[0] * e[0];
    d[5] = -og.lk[1] * e[1];
    d[6] = -og.lk[2] * e[2];
    d[7] = -og.lk[3] * e[3];
}
