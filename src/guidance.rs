//! Projected perpendicular guidance (PPG), the paper's Eqs. (3)-(7) (SPEC Section 4):
//! path-frame errors (Eq. 5), their kinematics (Eq. 6) and the virtual speed and heading
//! laws (Eq. 7), in the paper's form "ppg" (default) and the singularity-free "ppg-atan2".

use crate::kernels;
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
    let [xd_dot, yd_dot, _] = rp.dp;
    let [xd_ddot, yd_ddot, _] = rp.ddp;
    let theta = kernels::atan2(yd_dot, xd_dot);
    let theta_dot = (xd_dot * yd_ddot - yd_dot * xd_ddot) / (xd_dot * xd_dot + yd_dot * yd_dot);
    let (st, ct) = kernels::sin_cos(theta);
    let [x_d, y_d, z_d] = rp.p;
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
    let a = -g.k_x1 * kernels::tanh(g.k_x2 * xe) - xi_x;
    let b = -g.k_y1 * kernels::tanh(g.k_y2 * ye) - xi_y;
    let (psi_d, u_d) = match law {
        GuidanceLaw::Ppg => {
            let psi_d = theta - beta + kernels::asin((b / speed.max(U_MIN)).clamp(-1.0, 1.0));
            let c = kernels::cos(s[PSI] + beta - theta).max(C_MIN);
            let q = a / c;
            let u_d = (q * q - v * v).max(0.0).sqrt().min(U_D_MAX);
            (psi_d, u_d)
        }
        GuidanceLaw::PpgAtan2 => {
            let psi_d = theta - beta + kernels::atan2(b, a);
            let u_d = (a * a + b * b - v * v).max(0.0).sqrt().min(U_D_MAX);
            (psi_d, u_d)
        }
    };
    GuidanceOutput {
        xe,
        ye,
        ze,
        theta,
        theta_dot,
        psi_d: ssa(psi_d),
        u_d,
    }
}
