//! Deterministic transcendental kernels of the closed loop (no paper equation of their
//! own): PPG guidance (Eqs. 3-7) takes `atan2`, `sin`/`cos`, `tanh`, `asin` and `cos`;
//! the plant (Eq. 2) and the disturbance (Eq. 27) take `sin`/`cos`; the Gauss-Markov
//! process takes `exp`; gain scheduling takes `pow`; distances take `hypot`.
//!
//! Every kernel is written once, generically over [`Real`], so one vehicle (`f64`) and a
//! pack of vehicles ([`crate::math::lanes::Lanes`], compiled with or without
//! `#[target_feature(enable = "avx2")]` / `"avx512f"`) give the same bits for the same
//! input, on every machine. The rules (those of [`crate::math::lanes`]):
//! - only correctly rounded IEEE-754 operations (`+ - * /`, `sqrt`, comparisons, exact
//!   bit operations such as [`Real::bits_and`]); no fused multiply-add, no reassociation,
//!   and no call into the platform's libm (whose results differ between machines);
//! - branches are [`Real::select`] of both sides, a side computed only when some lane
//!   takes it ([`Mask::any`]; for `f64` a plain branch), which changes no output bit
//!   (checked by the fingerprint test of `tests/kernels.rs`); the one slow path (the Payne-Hanek
//!   reduction of `sin_cos` for |x| >= 2^23) runs only when [`Mask::any`] says a lane
//!   needs it, lane by lane, with the same scalar code for `f64` and for every lane;
//! - every NaN result is the canonical `f64::NAN` (bits `0x7ff8_0000_0000_0000`), so
//!   NaN payloads, which depend on instruction choice, never leak into the output.
//!
//! The polynomials are the public-domain fdlibm (Sun Microsystems, 1993) minimax
//! coefficients (`k_sin.c`, `k_cos.c`, `e_exp.c`, `s_expm1.c`, `e_log.c`, `s_atan.c`,
//! `e_asin.c`), written here as hex bit patterns with their decimal values in comments;
//! the code around them is this crate's own, branch-free. The pi/2 pieces and the
//! 1280 bits of 2/pi were computed with 1400-bit arithmetic (mpmath).
//!
//! Errors measured by `tests/kernels.rs` against Rust's `std` (glibc on x86-64 Linux here,
//! itself within 1 ulp for most functions, 2 ulp for `tanh`), in ulp (distance of the
//! bit patterns), over the tested grids (0.5-1.3·10^6 points per kernel: uniform,
//! logarithmically spaced magnitudes, random bit patterns, multiples of pi/2 and pi/4,
//! neighbours of the interval ends, and the special values); the bound is what each doc
//! comment promises (measured + std's own error, rounded up). At the double closest to a
//! multiple of pi/2, 6381956970095103·2^797, `cos` here is correctly rounded
//! (-4.687165924254628e-19, checked with 3000-bit mpmath) where glibc is 8 ulp off.
//!
//! The last-but-one column checks a sample of 3000 (atan2: 6000) random points per kernel against
//! 200-bit mpmath (the exact value), where glibc's own maximum was 0.51 ulp for every
//! function except expm1 (0.73 ulp) and tanh (1.85 ulp).
//!
//! | function | domain | method | max ulp vs std (grid) | max ulp vs exact (sample) | bound vs std |
//! |---|---|---|---|---|---|
//! | `sin_cos`, `sin`, `cos` | every f64 (NaN, ±inf -> NaN) | reduction by pi/2: below 2^23 Cody-Waite with 4 pieces (3 × 30 bits + 53) and a double-double remainder, above Payne-Hanek per lane with 192 bits of 2/pi; fdlibm's degree-13 odd / degree-14 even polynomials on [-pi/4, pi/4] taking the remainder's low part | 1 | 0.73 | 2 |
//! | `atan` | every f64 | 5 intervals (ends 7/16, 11/16, 19/16, 39/16) around atan(0, 0.5, 1, 1.5, inf) in two parts; odd degree-23 polynomial | 1 | 0.70 | 2 |
//! | `atan2` | every pair, std's special cases | atan(abs(y)/abs(x)) with the quotient's rounding error fed back (exact product), and pi - atan for x < 0 summed in parts (pi in two parts) | 1 | 0.75 | 2 |
//! | `asin` | [-1, 1] (NaN outside) | rational (6/4 in x²) on [0, 0.5]; above, pi/2 - 2 asin(sqrt((1-abs(x))/2)) with a split square root | 1 | 0.78 | 2 |
//! | `exp` | every f64 (inf above 709.78, 0 below -745.13, subnormal results rounded once more) | k = round(x/ln2), ln2 in two parts, fdlibm's rational form (degree 10 in r), 2^k in two exact steps | 1 | 0.74 | 2 |
//! | `expm1` | every f64 | fdlibm's `s_expm1.c` with its cases as selects | 1 | 0.73 | 2 |
//! | `tanh` | every f64 | x + x^3 p(x^2)/q(x^2) below 0.625 (rational 2/3, this crate's fit: `scripts/fit_tanh.py`); 1 - 2/(exp(2 abs(x)) + 1) above (1 from 19.1 on) | 2 | 1.22 | 3 |
//! | `ln` | x >= 0 (subnormals exact), ln 0 = -inf, x < 0 -> NaN | x = 2^k m, m in [sqrt(2)/2, sqrt(2)), s = (m-1)/(m+1), fdlibm's degree-14 polynomial in s | 1 | 0.65 | 2 |
//! | `pow` | every pair, std's special cases (x < 0 for integer y) | exp(y ln(abs(x))) with the logarithm (about 2^-60 absolute error) and the product in double-double | 1 for x in [1e-3, 1e3], y in [-4, 4] (and x < 0, integer y); 20 at y = -2047 | 0.74 (x in [1, 100], y in [-1, 1]); 0.79 (x in [1, 1.01], y in [-300, 300]) | 2 + abs(y)/32 |
//! | `hypot` | every pair (inf beats NaN) | exact squares (Veltkamp split) after scaling by 2^±700 outside [2^-450, 2^510] | 1 | 0.84 | 2 |

//!
//! | file | kernels |
//! |---|---|
//! | `trig.rs` | `sin_cos`, `sin`, `cos` (argument reduction by pi/2) |
//! | `inverse_trig.rs` | `atan`, `atan2`, `asin` |
//! | `exp.rs` | `exp`, `expm1`, `tanh` |
//! | `log.rs` | `ln`, `pow` |
//! | `hypot.rs` | `hypot` |
//!
//! This file holds the exact-arithmetic helpers they share (TwoSum, Fast2Sum, Dekker's
//! product, power-of-two scaling) and the lazy-select helpers of the rules above.

mod exp;
mod hypot;
mod inverse_trig;
mod log;
mod trig;

pub use exp::{exp, expm1, tanh};
pub use hypot::hypot;
pub use inverse_trig::{asin, atan, atan2};
pub use log::{ln, pow};
pub use trig::{cos, sin, sin_cos};

use crate::math::lanes::{Mask, Real};

/// `R::splat(x)`, short.
#[inline(always)]
fn s<R: Real>(x: f64) -> R {
    R::splat(x)
}

/// The canonical NaN where `x` is NaN.
#[inline(always)]
fn canon<R: Real>(x: R) -> R {
    R::select(x.is_nan(), s(f64::NAN), x)
}

/// `f()` when some lane of `m` is set, else zeros: the side of a [`Real::select`] on
/// `m` computed only when a lane takes it (for `f64` a plain branch). Every lane the
/// select takes from it holds exactly `f()`'s bits, so the result is bit for bit that of
/// computing both sides.
#[inline(always)]
fn when<R: Real>(m: R::M, f: impl FnOnce() -> R) -> R {
    if m.any() {
        f()
    } else {
        R::splat(0.0)
    }
}

/// [`when`] for `f64` only: lanes compute `f()` regardless (for sides that packs of
/// vehicles usually mix, where the test costs more than it saves).
#[inline(always)]
fn when_scalar<R: Real>(m: R::M, f: impl FnOnce() -> R) -> R {
    if !R::SCALAR || m.any() {
        f()
    } else {
        R::splat(0.0)
    }
}

/// Knuth's TwoSum: `a + b = s + e` exactly (no condition on the magnitudes).
#[inline(always)]
fn two_sum<R: Real>(a: R, b: R) -> (R, R) {
    let sum = a + b;
    let bb = sum - a;
    let e = (a - (sum - bb)) + (b - bb);
    (sum, e)
}

/// 2^n for n in [-1022, 1023], exact.
const fn pow2(n: i32) -> f64 {
    f64::from_bits(((1023 + n) as u64) << 52)
}

/// Dekker's Fast2Sum: `a + b = s + e` exactly when |a| >= |b| (or a = 0).
#[inline(always)]
fn fast_two_sum<R: Real>(a: R, b: R) -> (R, R) {
    let sum = a + b;
    (sum, b - (sum - a))
}

/// Dekker's product: `a * b = p + e` exactly (Veltkamp splits; |a|, |b| < 2^995 and
/// the product not subnormal).
#[inline(always)]
fn two_prod<R: Real>(a: R, b: R) -> (R, R) {
    let c = s::<R>(134_217_729.0); // 2^27 + 1
    let ca = c * a;
    let ah = ca - (ca - a);
    let al = a - ah;
    let cb = c * b;
    let bh = cb - (cb - b);
    let bl = b - bh;
    let p = a * b;
    (p, (((ah * bh - p) + ah * bl) + al * bh) + al * bl)
}

/// `x * 2^k` for integer-valued `k` in [-2044, 2046], in two exact power-of-two steps
/// (one rounding at most, when the result is subnormal).
#[inline(always)]
fn scale2<R: Real>(x: R, k: R) -> R {
    // For |k| <= 1000 and the callers' x (in [2^-3, 2^3], or 0, inf, NaN) both steps and
    // the one-step product are exact: the same bits with one multiplication.
    if k.ge(s(-1000.0)).and(k.le(s(1000.0))).all() {
        return x * k.exp2i();
    }
    let k1 = (k * s(0.5)).floor_inline();
    let k2 = k - k1;
    x * k1.exp2i() * k2.exp2i()
}
