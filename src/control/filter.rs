//! Reference derivatives for the heading and speed laws (SPEC Section 5): the
//! critically damped second-order command filter (default "filter"), integrated with the
//! plant, and backward differences at the control period ("difference").
//!
//! The paper's Eqs. (12) and (16) need u_d', psi_d' and psi_d''; it does not say how it
//! obtains them from the guidance outputs of Eq. (7).

use crate::math::lanes::Real;
use crate::physics::model::ssa;

/// Natural frequency of the command filter w_f [rad/s].
pub const W_F: f64 = 2.0;
/// Damping ratio of the command filter zeta_f.
pub const ZETA_F: f64 = 1.0;

/// How the reference derivatives are obtained: "filter" | "difference".
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DerivativeMode {
    /// Second-order command filter integrated with the plant (SPEC default).
    #[default]
    Filter,
    /// Unfiltered references with backward differences at the control period.
    Difference,
}

/// The references the controller uses at one sample.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct References {
    /// Heading reference psi_d (unwrapped) [rad].
    pub psi: f64,
    /// psi_d' [rad/s].
    pub r: f64,
    /// psi_d'' [rad/s^2].
    pub r_dot: f64,
    /// Speed reference u_d [m/s].
    pub u: f64,
    /// u_d' [m/s^2].
    pub u_dot: f64,
}

/// Filter states (psi_f, psi_f', u_f, u_f') are integrated as part of the augmented ODE;
/// this is their derivative for held commands `psi_cmd`, `u_cmd`.
#[inline(always)]
pub fn filter_derivative<R: Real>(q: &[R; 4], psi_cmd: R, u_cmd: R, dq: &mut [R; 4]) {
    let [psi_f, psi_f_dot, u_f, u_f_dot] = *q;
    *dq = [
        psi_f_dot,
        filter_accel(psi_f, psi_f_dot, psi_cmd),
        u_f_dot,
        filter_accel(u_f, u_f_dot, u_cmd),
    ];
}

/// q_f'' = w_f^2 (q_cmd - q_f) - 2 zeta_f w_f q_f'.
#[inline(always)]
pub fn filter_accel<R: Real>(qf: R, qf_dot: R, cmd: R) -> R {
    R::splat(W_F * W_F) * (cmd - qf) - R::splat(2.0 * ZETA_F * W_F) * qf_dot
}

/// Memory of the "difference" mode between samples.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct DifferenceState {
    started: bool,
    prev_psi_d: f64,
    prev_rate: f64,
    prev_u_d: f64,
    psi_unwrapped: f64,
}

impl DifferenceState {
    /// References at a sample from the raw guidance outputs `psi_d` (wrapped) and `u_d`,
    /// with the memory to keep for the next sample (pure: `self` is not changed).
    #[inline]
    pub fn next(&self, psi_d: f64, u_d: f64, dt: f64) -> (References, DifferenceState) {
        if !self.started {
            let next = DifferenceState {
                started: true,
                prev_psi_d: psi_d,
                prev_rate: 0.0,
                prev_u_d: u_d,
                psi_unwrapped: psi_d,
            };
            let refs = References {
                psi: psi_d,
                r: 0.0,
                r_dot: 0.0,
                u: u_d,
                u_dot: 0.0,
            };
            return (refs, next);
        }
        let inc = ssa(psi_d - self.prev_psi_d);
        let rate = inc / dt;
        let r_dot = (rate - self.prev_rate) / dt;
        let u_dot = (u_d - self.prev_u_d) / dt;
        let next = DifferenceState {
            started: true,
            prev_psi_d: psi_d,
            prev_rate: rate,
            prev_u_d: u_d,
            psi_unwrapped: self.psi_unwrapped + inc,
        };
        let refs = References {
            psi: next.psi_unwrapped,
            r: rate,
            r_dot,
            u: u_d,
            u_dot,
        };
        (refs, next)
    }
}
