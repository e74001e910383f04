//! `ln` and `pow` over [`Real`]: gain scheduling (the `gains` action mode) takes
//! `pow(gain_range, a)`. fdlibm's `e_log.c` reduction and polynomial; `pow` as
//! exp(y ln|x|) with the logarithm and the product in double-double and C99's special
//! cases as selects. Accuracy and rules: the table of [`crate::math::kernels`].

use super::exp::{exp_core, LN2_HI, LN2_LO};
use super::{fast_two_sum, pow2, s, two_prod, two_sum};
use crate::math::lanes::{Mask, Real};

// fdlibm e_log.c
const LG1: f64 = f64::from_bits(0x3FE5_5555_5555_5593); // 6.666666666666735130e-01
const LG2: f64 = f64::from_bits(0x3FD9_9999_9997_FA04); // 3.999999999940941908e-01
const LG3: f64 = f64::from_bits(0x3FD2_4924_9422_9359); // 2.857142874366239149e-01
const LG4: f64 = f64::from_bits(0x3FCC_71C5_1D8E_78AF); // 2.222219843214978396e-01
const LG5: f64 = f64::from_bits(0x3FC7_4664_96CB_03DE); // 1.818357216161805012e-01
const LG6: f64 = f64::from_bits(0x3FC3_9A09_D078_C69F); // 1.531383769920937332e-01
const LG7: f64 = f64::from_bits(0x3FC2_F112_DF3E_5244); // 1.479819860511658591e-01

/// x = 2^k (1 + f) with 1 + f in [sqrt(2)/2, sqrt(2)), for positive finite x
/// (subnormals included): `(k, f)`, both exact.
#[inline(always)]
fn log_reduce<R: Real>(x: R) -> (R, R) {
    let sub = x.lt(s(f64::MIN_POSITIVE));
    let xs = R::select(sub, x * s(pow2(54)), x);
    let kadj = R::select(sub, s(-54.0), s(0.0));
    let m = xs
        .bits_and(0x000F_FFFF_FFFF_FFFF)
        .bits_or(0x3FF0_0000_0000_0000);
    let big = m.gt(s(std::f64::consts::SQRT_2));
    let m = R::select(big, m * s(0.5), m);
    let k = (xs.biased_exponent() - s(1023.0)) + kadj + R::select(big, s(1.0), s(0.0));
    (k, m - s(1.0))
}

/// The polynomial R(z) of e_log.c: log(1+f) = 2s + s R(s^2), s = f/(2+f).
#[inline(always)]
fn log_poly<R: Real>(z: R) -> R {
    let w = z * z;
    let t1 = w * (s::<R>(LG2) + w * (s::<R>(LG4) + w * s(LG6)));
    let t2 = z * (s::<R>(LG1) + w * (s::<R>(LG3) + w * (s::<R>(LG5) + w * s(LG7))));
    t2 + t1
}

/// ln x, the natural logarithm.
///
/// Domain: x >= 0 (subnormals exact); `ln(±0) = -inf`, `ln(inf) = inf`, x < 0 and NaN
/// -> NaN. Error ≤ 2 ulp against `f64::ln` (measured ≤ 1 ulp).
#[inline(always)]
pub fn ln<R: Real>(x: R) -> R {
    let (k, f) = log_reduce(x);
    let sv = f / (s::<R>(2.0) + f);
    let rz = log_poly(sv * sv);
    let hfsq = s::<R>(0.5) * f * f;
    let a = k * s(LN2_HI) - ((hfsq - (sv * (hfsq + rz) + k * s(LN2_LO))) - f);
    let b = k * s(LN2_HI) - ((sv * (f - rz) - k * s(LN2_LO)) - f);
    let r = R::select(f.gt(s(0.38)).or(f.lt(s(-0.29))), a, b);
    let r = R::select(x.eq(s(f64::INFINITY)), x, r);
    let r = R::select(x.eq(s(0.0)), s(f64::NEG_INFINITY), r);
    R::select(x.lt(s(0.0)).or(x.is_nan()), s(f64::NAN), r)
}

/// ln x as a double-double `hi + lo` (absolute error about 2^-60), x positive finite.
#[inline(always)]
fn ln_dd<R: Real>(x: R) -> (R, R) {
    let (k, f) = log_reduce(x);
    let two = s::<R>(2.0);
    let d = two + f;
    let dl = (two - d) + f; // 2 + f = d + dl exactly
    let sh = f / d;
    // s = f / (d + dl) = sh + sl: f - sh*d via an exact product (Veltkamp split; sh and d
    // are moderate), f - p is exact (Sterbenz).
    let (p, pe) = two_prod(sh, d);
    let sl = (((f - p) - pe) - sh * dl) / d;
    let rz = log_poly(sh * sh);
    let (a, ae) = two_sum(k * s(LN2_HI), two * sh); // k*LN2_HI exact (k < 2^21)
    let lo = ae + (k * s(LN2_LO) + (two * sl + sh * rz));
    fast_two_sum(a, lo)
}

/// x^y.
///
/// Domain: every pair, with the special cases of `f64::powf` (C99 Annex F): x < 0 only
/// for integer y (the sign from y's parity; NaN for other y), zeros and infinities of
/// either sign, `pow(1, y) = pow(x, 0) = pow(-1, ±inf) = 1` even for NaN, otherwise NaN
/// in either -> NaN; overflow to inf and underflow to 0 as `exp`. Computed as
/// exp(y ln|x|) with ln|x| and y ln|x| in double-double (ln's absolute error about
/// 2^-60), so the error is that of `exp` plus about |y| 2^-60 relative: ≤ 2 + |y|/32 ulp
/// against `f64::powf` (measured ≤ 1 ulp for x in [1e-3, 1e3], y in [-4, 4]; gain
/// scheduling uses x in [1, 100], y in [-1, 1]).
#[inline(always)]
pub fn pow<R: Real>(x: R, y: R) -> R {
    let one = s::<R>(1.0);
    let inf = s::<R>(f64::INFINITY);
    let ax = x.abs();
    let regular = ax.gt(s(0.0)).and(ax.is_finite()).and(y.is_finite());
    let xs = R::select(regular, ax, one);
    let ys = R::select(regular, y, s(0.0));
    let (lh, ll) = ln_dd(xs);
    const MASK26: u64 = 0xFFFF_FFFF_F800_0000; // 1 + 25 significand bits
    let y1 = ys.bits_and(MASK26);
    let h1 = lh.bits_and(MASK26);
    let ph = y1 * h1; // exact
    let pl = ((ys - y1) * lh + y1 * (lh - h1)) + ys * ll;
    let (zh, zl) = fast_two_sum(ph, pl);
    let r = exp_core(zh, zl);
    let r = R::select(zh.gt(s(710.0)), inf, R::select(zh.lt(s(-746.0)), s(0.0), r));
    // |x| = 0, |x| = inf, y = ±inf: 0 or inf by the sign of y ln|x|.
    let special = ax.eq(s(0.0)).or(ax.eq(inf)).or(y.abs().eq(inf));
    let up = y
        .gt(s(0.0))
        .and(ax.gt(one))
        .or(y.lt(s(0.0)).and(ax.lt(one)));
    let r = R::select(special, R::select(up, inf, s(0.0)), r);
    // x < 0 (or -0): the sign of odd integer powers, NaN for non-integer y.
    let yint = y.floor_inline().eq(y);
    let yodd = yint
        .and(y.abs().lt(s(pow2(53))))
        .and(((y * s(0.5)).floor_inline() * s(2.0)).eq(y).not());
    let r = R::select(x.sign_bit().and(yodd), -r, r);
    let bad = x.lt(s(0.0)).and(x.is_finite()).and(yint.not());
    let r = R::select(bad.or(x.is_nan()).or(y.is_nan()), s(f64::NAN), r);
    let unit = x
        .eq(one)
        .or(y.eq(s(0.0)))
        .or(x.eq(s(-1.0)).and(y.abs().eq(inf)));
    R::select(unit, one, r)
}
