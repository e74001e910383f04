//! Projected perpendicular guidance (PPG), the paper's Eqs. (3)-(7) (SPEC Section 4):
//! path-frame errors (Eq. 5), their kinematics (Eq. 6) and the virtual speed and heading
//! laws (Eq. 7), in the paper's form "ppg" (default) and the singularity-free "ppg-atan2".

use crate::math::kernels;
use crate::math::lanes::Real;
use crate::mission::reference::RefPoint;
use crate::physics::model::{ssa, PSI, U, V, X, Y, Z};
use crate::physics::params::GuidanceGains;

/// Minimum speed used to normalise B in the "ppg" heading law [m/s].
pub const U_MIN: f64 = 0.1;
/// Lower bound of cos(psi + beta - theta) in the "ppg" speed law.
pub const C_MIN: f64 = 0.1;
/// Upper bound of the virtual speed u_d [m/s].
pub const U_D_MAX: f64 = 10.0;

/// Which virtual-control law (Eq. 7) to use: "ppg" | "ppg-atan2".
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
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
        &mut AngleCache::default(),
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

/// The path tangent's angle theta = atan2(y_d', x_d'), its rate theta' and sin/cos of
/// theta: the part of [`ppg_lanes`] that depends on the reference's velocity and
/// acceleration alone.
#[inline(always)]
fn path_angle<R: Real>(dp: &[R; 3], ddp: &[R; 3]) -> [R; 4] {
    let [xd_dot, yd_dot, _] = *dp;
    let [xd_ddot, yd_ddot, _] = *ddp;
    let theta = kernels::atan2(yd_dot, xd_dot);
    let theta_dot = (xd_dot * yd_ddot - yd_dot * xd_ddot) / (xd_dot * xd_dot + yd_dot * yd_dot);
    let (st, ct) = kernels::sin_cos(theta);
    [theta, theta_dot, st, ct]
}

/// For one loop (`R = f64`: [`crate::simulate`], the single env), the last
/// [`path_angle`] computed, with the inputs it was computed from: reused while the
/// reference's (x_d', y_d', x_d'', y_d'') stay bitwise the same (a straight segment: the
/// paper's line, a polyline), which gives the same bits since it is a function of them
/// alone. The atan2 and sin/cos it saves head the longest chain of a sample's
/// evaluation. Keyed by bits, so that -0.0 and +0.0 (whose atan2 differ) and NaN are told
/// apart; empty at first. A pack (`Lanes<N>`) computes the angle every time: its lanes
/// rarely all sit on straight segments, and the lane-by-lane check costs more than it
/// saves there.
#[derive(Clone, Copy)]
pub struct AngleCache<R: Real> {
    key: Option<[R; 4]>,
    val: [R; 4],
}

impl<R: Real> Default for AngleCache<R> {
    #[inline(always)]
    fn default() -> Self {
        AngleCache {
            key: None,
            val: [R::splat(0.0); 4],
        }
    }
}

impl<R: Real> AngleCache<R> {
    /// [`path_angle`] of `(dp, ddp)`, from the cache when it holds these inputs.
    #[inline(always)]
    pub fn get(&mut self, dp: &[R; 3], ddp: &[R; 3]) -> [R; 4] {
        if !R::SCALAR {
            return path_angle(dp, ddp);
        }
        let key = [dp[0], dp[1], ddp[0], ddp[1]];
        let bits = |a: &[R; 4]| a.map(|x| x.lane(0).to_bits());
        if self.key.map(|k| bits(&k)) != Some(bits(&key)) {
            self.val = path_angle(dp, ddp);
            self.key = Some(key);
        }
        self.val
    }
}

/// [`ppg`] for one vehicle (`R = f64`) or a pack (`R = Lanes<N>`, the same operations in
/// every lane): gains `k = (k_x1, k_x2, k_y1, k_y2)`, reference `(p_d, p_d', p_d'')`;
/// returns (x_e, y_e, z_e, theta, theta', psi_d, u_d) as [`GuidanceOutput`] orders them.
///
/// `angles` may hold the path tangent's angle of an earlier evaluation ([`AngleCache`]).
#[inline(always)]
pub fn ppg_lanes<R: Real>(
    law: GuidanceLaw,
    [k_x1, k_x2, k_y1, k_y2]: [R; 4],
    s: &[R; 8],
    (p, dp, ddp): (&[R; 3], &[R; 3], &[R; 3]),
    angles: &mut AngleCache<R>,
) -> [R; 7] {
    let [xd_dot, yd_dot, _] = *dp;
    let [theta, theta_dot, st, ct] = angles.get(dp, ddp);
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
