//! The reference families' formulas (SPEC Section 3): the paper's Case 1 (three straight
//! segments) and Case 2 (a sinusoid about a climbing line), and the polylines, sinusoids
//! and helices of the randomised scenarios, each with its analytic first and second time
//! derivatives. A family's angles and their sines and cosines are apart from the
//! formulas, so one path (`f64`) and a pack's paths take the same [`crate::math::kernels`]
//! sin/cos and give the same bits.

use super::RefPoint;

/// Case 1 of the paper at `t`.
#[inline(always)]
pub(super) fn paper_line(t: f64) -> RefPoint {
    if t < 1000.0 {
        RefPoint {
            p: [5.0 * t, 0.0, 20.0],
            dp: [5.0, 0.0, 0.0],
            ddp: [0.0; 3],
        }
    } else if t < 2000.0 {
        RefPoint {
            p: [4.0 * t + 1000.0, t - 1000.0, 30.0],
            dp: [4.0, 1.0, 0.0],
            ddp: [0.0; 3],
        }
    } else {
        RefPoint {
            p: [3.0 * t + 3000.0, 2.0 * t - 3000.0, 30.0],
            dp: [3.0, 2.0, 0.0],
            ddp: [0.0; 3],
        }
    }
}

/// The angle of Case 2 ([`paper_curve`]) at `t`.
#[inline(always)]
pub(super) fn paper_curve_angles(t: f64) -> [f64; 1] {
    [0.0025 * t]
}

/// Case 2 of the paper at `t`, with `(s, c)` the sine and cosine of its angle
/// ([`paper_curve_angles`]).
#[inline(always)]
pub(super) fn paper_curve(t: f64, (s, c): (f64, f64)) -> RefPoint {
    RefPoint {
        p: [4.5 * t, 250.0 * s, 0.1 * t],
        dp: [4.5, 250.0 * 0.0025 * c, 0.1],
        ddp: [0.0, -250.0 * 0.0025 * 0.0025 * s, 0.0],
    }
}

/// A polyline of `n` segments at `t`; `seg(i)` is segment i's (t0, p0, vel).
#[inline(always)]
pub(super) fn polyline(
    t: f64,
    n: usize,
    seg: impl Fn(usize) -> (f64, [f64; 3], [f64; 3]),
) -> RefPoint {
    let mut i = 0;
    while i + 1 < n && t >= seg(i + 1).0 {
        i += 1;
    }
    let (t0, p0, vel) = seg(i);
    let dt = t - t0;
    RefPoint {
        p: [
            p0[0] + vel[0] * dt,
            p0[1] + vel[1] * dt,
            p0[2] + vel[2] * dt,
        ],
        dp: vel,
        ddp: [0.0; 3],
    }
}

/// The angles of a sinusoid path ([`sinusoid`]) at `t`: the lateral phase, the depth
/// phase and the heading chi.
#[inline(always)]
pub(super) fn sinusoid_angles(t: f64, chi: f64, omega: f64, phase: f64, omega_z: f64) -> [f64; 3] {
    [omega * t + phase, omega_z * t, chi]
}

/// A sinusoid path ([`Path::Sinusoid`]) at `t`, with the sines and cosines of its angles
/// ([`sinusoid_angles`]).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn sinusoid(
    t: f64,
    p0: [f64; 3],
    speed: f64,
    amp: f64,
    omega: f64,
    amp_z: f64,
    omega_z: f64,
    [(s, c), (sz, cz), (sc, cc)]: [(f64, f64); 3],
) -> RefPoint {
    let lat = amp * s;
    let dlat = amp * omega * c;
    let ddlat = -amp * omega * omega * s;
    RefPoint {
        p: [
            p0[0] + speed * t * cc - lat * sc,
            p0[1] + speed * t * sc + lat * cc,
            p0[2] + amp_z * sz,
        ],
        dp: [
            speed * cc - dlat * sc,
            speed * sc + dlat * cc,
            amp_z * omega_z * cz,
        ],
        ddp: [-ddlat * sc, ddlat * cc, -amp_z * omega_z * omega_z * sz],
    }
}

/// The angle of a helix ([`helix`]) at `t`.
#[inline(always)]
pub(super) fn helix_angles(t: f64, omega: f64, phase: f64) -> [f64; 1] {
    [phase + omega * t]
}

/// A helix ([`Path::Helix`]) at `t`, with `(s, c)` the sine and cosine of its angle
/// ([`helix_angles`]).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn helix(
    t: f64,
    cx: f64,
    cy: f64,
    radius: f64,
    omega: f64,
    z0: f64,
    climb: f64,
    (s, c): (f64, f64),
) -> RefPoint {
    RefPoint {
        p: [cx + radius * c, cy + radius * s, z0 + climb * t],
        dp: [-radius * omega * s, radius * omega * c, climb],
        ddp: [
            -radius * omega * omega * c,
            -radius * omega * omega * s,
            0.0,
        ],
    }
}
