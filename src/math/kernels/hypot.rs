//! `hypot` over [`Real`]: the reference speed of the observation and of the scenario
//! draws (SPEC Section 3's path derivatives). Exact squares (Veltkamp split) after a power-of-two scaling, so the only
//! roundings are the sum and the square root. Accuracy and rules: the table of
//! [`crate::math::kernels`].

use super::{pow2, s};
use crate::math::lanes::{Mask, Real};

/// sqrt(x^2 + y^2) without spurious overflow or underflow.
///
/// Domain: every pair; `hypot(±inf, anything) = inf` (NaN included), otherwise NaN in
/// either -> NaN. The squares are formed exactly (hi + lo by a Veltkamp split) after a
/// power-of-two scaling into [2^-450, 2^510], so the only roundings are the sum and the
/// square root: error ≤ 2 ulp against `f64::hypot` (measured ≤ 1 ulp).
#[inline(always)]
pub fn hypot<R: Real>(x: R, y: R) -> R {
    let ax = x.abs();
    let ay = y.abs();
    let swap = ay.gt(ax);
    let a = R::select(swap, ay, ax); // larger
    let b = R::select(swap, ax, ay); // smaller
    let big = a.gt(s(pow2(510)));
    let tiny = b.lt(s(pow2(-450)));
    let up = s::<R>(pow2(700));
    let down = s::<R>(pow2(-700));
    let sc = R::select(big, down, R::select(tiny, up, s(1.0)));
    let z = R::select(big, up, R::select(tiny, down, s(1.0)));
    let a2 = a * sc;
    let b2 = b * sc;
    let sq = |v: R| -> (R, R) {
        let c = v * s(134_217_729.0); // 2^27 + 1
        let vh = (v - c) + c;
        let vl = v - vh;
        let h = v * v;
        let l = ((vh * vh - h) + s::<R>(2.0) * vh * vl) + vl * vl;
        (h, l)
    };
    let (ha, la) = sq(a2);
    let (hb, lb) = sq(b2);
    let r = z * (((lb + la) + hb) + ha).sqrt();
    // |y/x| < 2^-60: the sum rounds to the larger one.
    let r = R::select(b.lt(a * s(pow2(-60))), a + b, r);
    let r = R::select(b.eq(s(0.0)), a, r);
    let r = R::select(x.is_nan().or(y.is_nan()), s(f64::NAN), r);
    R::select(
        ax.eq(s(f64::INFINITY)).or(ay.eq(s(f64::INFINITY))),
        s(f64::INFINITY),
        r,
    )
}
