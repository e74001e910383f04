//! Projected perpendicular guidance (PPG), the paper's Eqs. (3)-(7) (SPEC Section 4):
//! path-frame errors (Eq. 5), their kinematics (Eq. 6) and the virtual speed and heading
//! laws (Eq. 7), in the paper's form "ppg" (default) and the singularity-free "ppg-atan2".

use crate::kernels;
use crate::lanes::Real;
use crate::model::{ssa, PSI, U, V, X, Y, Z};
use crate::params::GuidanceGains;
use crate::reference::RefPoint;

/// Minimum speed used to normalise B in the "ppg" heading law [m/s].
pub const U_MIN: f64 = 0.1;
/// Lower bound of cos(psi + beta - theta) in the "ppg" speed law.
pub const C_MIN: f64 = 0.1;
/// Upper bound of the virtual speed u_d [m/s].
pub const U_D_MAX: f64 = 10.0;

/// Which virtual-control law (Eq. 7) to use.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GuidanceLaw {
    /// The paper's form with guards (SPEC default).
    #[default]
    Ppg,
    /// psi_d = theta - beta + atan2(B, A), u_d from A^2 + B^2 (no singularity).
    PpgAtan2,
}

/// Output of the guidance at one control sample.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct GuidanceOutput {
    /// Along-track error x_e [m].
    pub xe: f64,
    /// Cross-track error y_e [m].
    pub ye: f64,
    /// Depth error z_e = z - z_d [m].
    pub ze: f64,
    /// Path-tangent angle theta [rad].
    pub theta: f64,
    /// theta' [rad/s].
    pub theta_dot: f64,
    /// Virtual heading psi_d, wrapped to (-pi, pi] [rad].
    pub psi_d: f64,
    /// Virtual surge speed u_d [m/s].
    pub u_d: f64,
}

/// Evaluates PPG at plant state `s` against reference sample `rp`.
#[inline]
pub fn ppg(law: GuidanceLaw, g: &GuidanceGains, s: &[f64; 8], rp: &RefPoint) -> GuidanceOutput {
    let [xe, ye, ze, theta, theta_dot, psi_d, u_d] = ppg_lanes(
        law,
        [g.k_x1, g.k_x2, g.k_y1, g.k_y2],
        s,
        (&rp.p, &rp.dp, &rp.ddp),
    );
    GuidanceOutput {
        xe,
        ye,
        ze,
        theta,
        theta_dot,
        psi_d,
        u_d,
    }
}

/// [`ppg`] for one vehicle (`R = f64`) or a pack (`R = Lanes<N>`, the same operations in
/// every lane): gains `k = (k_x1, k_x2, k_y1, k_y2)`, reference `(p_d, p_d', p_d'')`;
/// returns (x_e, y_e, z_e, theta, theta', psi_d, u_d) as [`GuidanceOutput`] orders them.
#[inline(always)]
pub fn ppg_lanes<R: Real>(
    law: GuidanceLaw,
    [k_x1, k_x2, k_y1, k_y2]: [R; 4],
    s: &[R; 8],
    (p, dp, ddp): (&[R; 3], &[R; 3], &[R; 3]),
) -> [R; 7] {
    let [xd_dot, yd_dot, _] = *dp;
    let [xd_ddot, yd_ddot, _] = *ddp;
    let theta = kernels::atan2(yd_dot, xd_dot);
    let theta_dot = (xd_dot * yd_ddot - yd_dot * xd_ddot) / (xd_dot * xd_dot + yd_dot * yd_dot);
    let (st, ct) = kernels::sin_cos(theta);
    let [x_d, y_d, z_d] = *p;
    let dx = s[X] - x_d;
    let dy = s[Y] - y_d;
    let xe = dx * ct + dy * st;
    let ye = -dx * st + dy * ct;
    let ze = s[Z] - z_d;
    let (u, v) = (s[U], s[V]);
    let speed = (u * u + v * v).sqrt();
    let beta = kernels::atan2(v, u);
    let xi_x = -(xd_dot * ct + yd_dot * st) + theta_dot * ye;
    let xi_y = -theta_dot * xe;
    let a = -k_x1 * kernels::tanh(k_x2 * xe) - xi_x;
    let b = -k_y1 * kernels::tanh(k_y2 * ye) - xi_y;
    let (psi_d, u_d) = match law {
        GuidanceLaw::Ppg => {
            let ratio = (b / speed.max_(R::splat(U_MIN))).clamp_(R::splat(-1.0), R::splat(1.0));
            let psi_d = theta - beta + kernels::asin(ratio);
            let c = kernels::cos(s[PSI] + beta - theta).max_(R::splat(C_MIN));
            let q = a / c;
            let u_d = (q * q - v * v)
                .max_(R::splat(0.0))
                .sqrt()
                .min_(R::splat(U_D_MAX));
            (psi_d, u_d)
        }
        GuidanceLaw::PpgAtan2 => {
            let psi_d = theta - beta + kernels::atan2(b, a);
            let u_d = (a * a + b * b - v * v)
                .max_(R::splat(0.0))
                .sqrt()
                .min_(R::splat(U_D_MAX));
            (psi_d, u_d)
        }
    };
    [xe, ye, ze, theta, theta_dot, ssa(psi_d), u_d]
}
