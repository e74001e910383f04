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

// ---------------------------------------------------------------------------------------
// sin, cos
// ---------------------------------------------------------------------------------------

/// 2/pi rounded (0x3FE45F306DC9C883).
const FRAC_2_PI: f64 = f64::from_bits(0x3FE4_5F30_6DC9_C883);
/// pi/2 = C1 + C2 + C3 + C4 + O(2^-145): C1..C3 hold 30 bits each (so k*Ci is exact for
/// k < 2^23), C4 is the rest rounded (mpmath, 1400 bits).
const PIO2_C1: f64 = f64::from_bits(0x3FF9_21FB_5400_0000); // 1.570796325802803
const PIO2_C2: f64 = f64::from_bits(0x3E11_0B46_1180_0000); // 9.920935791635221e-10
const PIO2_C3: f64 = f64::from_bits(0x3C23_1319_8A00_0000); // 5.17018297889025e-19
const PIO2_C4: f64 = f64::from_bits(0x3A37_01B8_39A2_5205); // 2.9038559739793605e-28
/// pi/2 = PIO2_HI + PIO2_LO + O(2^-161).
const PIO2_HI: f64 = f64::from_bits(0x3FF9_21FB_5444_2D18); // 1.5707963267948966
const PIO2_LO: f64 = f64::from_bits(0x3C91_A626_3314_5C07); // 6.123233995736766e-17
/// |x| from which the Payne-Hanek reduction takes over (2^23: k = round(2x/pi) < 2^23).
const SC_FAST_MAX: f64 = 8_388_608.0;

/// 2/pi = sum b_i 2^-i, b_1 first: word j holds b_{64j+1} .. b_{64j+64}, most
/// significant bit first (mpmath, 1400 bits; begins A2F9836E4E441529 as in fdlibm).
const TWO_OVER_PI: [u64; 20] = [
    0xA2F9_836E_4E44_1529,
    0xFC27_57D1_F534_DDC0,
    0xDB62_9599_3C43_9041,
    0xFE51_63AB_DEBB_C561,
    0xB724_6E3A_424D_D2E0,
    0x0649_2EEA_09D1_921C,
    0xFE1D_EB1C_B129_A73E,
    0xE882_35F5_2EBB_4484,
    0xE99C_7026_B45F_7E41,
    0x3991_D639_8353_39F4,
    0x9C84_5F8B_BDF9_283B,
    0x1FF8_97FF_DE05_980F,
    0xEF2F_118B_5A0A_6D1F,
    0x6D36_7ECF_27CB_09B7,
    0x4F46_3F66_9E5F_EA2D,
    0x7527_BAC7_EBE5_F17B,
    0x3D07_39F7_8A52_92EA,
    0x6BFB_5FB1_1F8D_5D08,
    0x5603_3046_FC7B_6BAB,
    0xF0CF_BC20_9AF4_361D,
];

/// Bits p .. p+63 of the bit string of 2/pi (bit 0 is b_1), zeros before it.
fn two_over_pi_bits(p: i32) -> u64 {
    if p <= -64 {
        0
    } else if p < 0 {
        TWO_OVER_PI[0] >> (-p)
    } else {
        let w = (p / 64) as usize;
        let sh = p % 64;
        if sh == 0 {
            TWO_OVER_PI[w]
        } else {
            (TWO_OVER_PI[w] << sh) | (TWO_OVER_PI[w + 1] >> (64 - sh))
        }
    }
}

/// Payne-Hanek: `a = (4n + q) pi/2 + hi + lo` for finite `a >= 2^23`, |hi| <= pi/4,
/// `hi + lo` to about 2^-100 relative; returns `(hi, lo, q)`. Scalar integer code, the
/// same for `f64` and every lane.
#[cold]
#[inline(never)]
fn rem_pio2_large(a: f64) -> (f64, f64, f64) {
    let bits = a.to_bits();
    let e = ((bits >> 52) & 0x7ff) as i32 - 1075; // a = m 2^e, e >= -29
    let m = (bits & ((1u64 << 52) - 1)) | (1u64 << 52);
    // Bits b_i with i <= e - 2 add multiples of 4 to a*2/pi: keep b_{e-1} ..
    // b_{e+190}, whose product with m is a*2/pi mod 4 times 2^190.
    let p0 = e - 2; // 0-based position of b_{e-1}
    let w0 = two_over_pi_bits(p0);
    let w1 = two_over_pi_bits(p0 + 64);
    let w2 = two_over_pi_bits(p0 + 128);
    let m = m as u128;
    let t2 = m * w2 as u128;
    let t1 = m * w1 as u128 + (t2 >> 64);
    let t0 = m * w0 as u128 + (t1 >> 64);
    let l0 = t2 as u64;
    let l1 = t1 as u64;
    let l2 = t0 as u64; // bits 128..191 of the product
    let q = (l2 >> 62) as u32;
    // The 128 bits below the binary point; as a signed number the fraction in
    // [-1/2, 1/2), which rounds the quadrant up when it is >= 1/2.
    let frac =
        (((l2 as u128) & ((1u128 << 62) - 1)) << 66) | ((l1 as u128) << 2) | (l0 >> 62) as u128;
    let q = (q + (frac >> 127) as u32) & 3;
    let f = frac as i128;
    // f = a_ 2^75 + b, b = bh 2^22 + bl: three exact doubles.
    let a_ = f >> 75;
    let b = (f - (a_ << 75)) as u128;
    let bh = (b >> 22) as f64;
    let bl = (b & ((1u128 << 22) - 1)) as f64;
    let (uh, ul) = fast_two_sum(a_ as f64 * pow2(-53), bh * pow2(-106));
    let ul = ul + bl * pow2(-128);
    // (uh + ul) * (PIO2_HI + PIO2_LO) in double-double.
    let (ph, pe) = two_prod(uh, PIO2_HI);
    let pl = pe + (uh * PIO2_LO + ul * PIO2_HI);
    let (hi, lo) = fast_two_sum(ph, pl);
    (hi, lo, q as f64)
}

/// |x| (finite) = (4n + q) pi/2 + hi + lo with |hi| <~ pi/4: `(hi, lo, q)`.
#[inline(always)]
fn rem_pio2<R: Real>(ax: R) -> (R, R, R) {
    let k = (ax * s(FRAC_2_PI)).round_even_inline();
    let r0 = ax - k * s(PIO2_C1); // exact (Sterbenz; k*C1 exact)
    let (s1, e1) = two_sum(r0, -(k * s(PIO2_C2)));
    let (s2, e2) = two_sum(s1, -(k * s(PIO2_C3)));
    let t = (e1 + e2) - k * s(PIO2_C4);
    let (mut hi, mut lo) = fast_two_sum(s2, t);
    let mut q = k - s::<R>(4.0) * (k * s(0.25)).floor_inline();
    let huge = ax.ge(s(SC_FAST_MAX)).and(ax.is_finite());
    if huge.any() {
        for i in 0..R::LANES {
            let a = ax.lane(i);
            if (SC_FAST_MAX..f64::INFINITY).contains(&a) {
                let (h, l, qq) = rem_pio2_large(a);
                hi.set_lane(i, h);
                lo.set_lane(i, l);
                q.set_lane(i, qq);
            }
        }
    }
    (hi, lo, q)
}

// fdlibm k_sin.c
const S1: f64 = f64::from_bits(0xBFC5_5555_5555_5549); // -1.66666666666666324348e-01
const S2: f64 = f64::from_bits(0x3F81_1111_1110_F8A6); // 8.33333333332248946124e-03
const S3: f64 = f64::from_bits(0xBF2A_01A0_19C1_61D5); // -1.98412698298579493134e-04
const S4: f64 = f64::from_bits(0x3EC7_1DE3_57B1_FE7D); // 2.75573137070700676789e-06
const S5: f64 = f64::from_bits(0xBE5A_E5E6_8A2B_9CEB); // -2.50507602534068634195e-08
const S6: f64 = f64::from_bits(0x3DE5_D93A_5ACF_D57C); // 1.58969099521155010221e-10
                                                       // fdlibm k_cos.c
const C1: f64 = f64::from_bits(0x3FA5_5555_5555_554C); // 4.16666666666666019037e-02
const C2: f64 = f64::from_bits(0xBF56_C16C_16C1_5177); // -1.38888888888741095749e-03
const C3: f64 = f64::from_bits(0x3EFA_01A0_19CB_1590); // 2.48015872894767294178e-05
const C4: f64 = f64::from_bits(0xBE92_7E4F_809C_52AD); // -2.75573143513906633035e-07
const C5: f64 = f64::from_bits(0x3E21_EE9E_BDB4_B1C4); // 2.08757232129817482790e-09
const C6: f64 = f64::from_bits(0xBDA8_FAE9_BE88_38D4); // -1.13596475577881948265e-11

/// sin(x + y) for |x| <~ pi/4, |y| <= ulp(x)/2.
#[inline(always)]
fn kernel_sin<R: Real>(x: R, y: R) -> R {
    let z = x * x;
    let v = z * x;
    let r = s::<R>(S2) + z * (s::<R>(S3) + z * (s::<R>(S4) + z * (s::<R>(S5) + z * s(S6))));
    x - ((z * (s::<R>(0.5) * y - v * r) - y) - v * s(S1))
}

/// cos(x + y) for |x| <~ pi/4, |y| <= ulp(x)/2.
#[inline(always)]
fn kernel_cos<R: Real>(x: R, y: R) -> R {
    let z = x * x;
    let w = z * z;
    let r = z * (s::<R>(C1) + z * (s::<R>(C2) + z * s(C3)))
        + w * w * (s::<R>(C4) + z * (s::<R>(C5) + z * s(C6)));
    let hz = s::<R>(0.5) * z;
    let w = s::<R>(1.0) - hz;
    w + (((s::<R>(1.0) - w) - hz) + (z * r - x * y))
}

/// `(sin x, cos x)`.
///
/// Domain: every `f64`; NaN and ±inf give NaN; `sin(±0) = ±0`, `cos(±0) = 1`. Exact
/// argument reduction for every finite x (Cody-Waite below 2^23, Payne-Hanek above, the
/// latter per lane on a rare slow path). Error ≤ 2 ulp against `f64::sin_cos` (measured
/// ≤ 1 ulp, see the module table); sin is odd and cos even bit for bit.
#[inline(always)]
pub fn sin_cos<R: Real>(x: R) -> (R, R) {
    sin_cos_with(x, true, true)
}

/// [`sin_cos`]; a result not `want`ed is 0, and the polynomial (sine or cosine) a
/// wanted result takes in no lane is skipped.
#[inline(always)]
fn sin_cos_with<R: Real>(x: R, want_sin: bool, want_cos: bool) -> (R, R) {
    let ax = x.abs();
    let (hi, lo, q) = rem_pio2(ax);
    let q0 = q.eq(s(0.0));
    let q1 = q.eq(s(1.0));
    let q2 = q.eq(s(2.0));
    // sin takes the sine polynomial in quadrants 0 and 2, cos in 1 and 3 (and NaN).
    let even = q0.or(q2);
    let odd = even.not();
    let (need_sn, need_cs) = match (want_sin, want_cos) {
        (true, true) => (even.or(odd), even.or(odd)),
        (true, false) => (even, odd),
        _ => (odd, even),
    };
    let sn = when(
        need_sn,
        #[inline(always)]
        || kernel_sin(hi, lo),
    );
    let cs = when(
        need_cs,
        #[inline(always)]
        || kernel_cos(hi, lo),
    );
    let fin = x.is_finite();
    let sin = if want_sin {
        let sa = R::select(q0, sn, R::select(q1, cs, R::select(q2, -sn, -cs)));
        let sa = R::select(x.sign_bit(), -sa, sa);
        R::select(fin, sa, s(f64::NAN))
    } else {
        s(0.0)
    };
    let cos = if want_cos {
        let c = R::select(q0, cs, R::select(q1, -sn, R::select(q2, -cs, sn)));
        R::select(fin, c, s(f64::NAN))
    } else {
        s(0.0)
    };
    (sin, cos)
}

/// sin x; see [`sin_cos`] (domain all `f64`, error ≤ 2 ulp).
#[inline(always)]
pub fn sin<R: Real>(x: R) -> R {
    sin_cos_with(x, true, false).0
}

/// cos x; see [`sin_cos`] (domain all `f64`, error ≤ 2 ulp).
#[inline(always)]
pub fn cos<R: Real>(x: R) -> R {
    sin_cos_with(x, false, true).1
}

// ---------------------------------------------------------------------------------------
// atan, atan2
// ---------------------------------------------------------------------------------------

// fdlibm s_atan.c: atan(0.5), atan(1), atan(1.5), atan(inf) in two parts.
const ATAN_HI: [f64; 4] = [
    f64::from_bits(0x3FDD_AC67_0561_BB4F), // 4.63647609000806093515e-01
    f64::from_bits(0x3FE9_21FB_5444_2D18), // 7.85398163397448278999e-01
    f64::from_bits(0x3FEF_730B_D281_F69B), // 9.82793723247329054082e-01
    f64::from_bits(0x3FF9_21FB_5444_2D18), // 1.57079632679489655800e+00
];
const ATAN_LO: [f64; 4] = [
    f64::from_bits(0x3C7A_2B7F_222F_65E2), // 2.26987774529616870924e-17
    f64::from_bits(0x3C81_A626_3314_5C07), // 3.06161699786838301793e-17
    f64::from_bits(0x3C70_0788_7AF0_CBBD), // 1.39033110312309984516e-17
    f64::from_bits(0x3C91_A626_3314_5C07), // 6.12323399573676603587e-17
];
const AT: [f64; 11] = [
    f64::from_bits(0x3FD5_5555_5555_550D), // 3.33333333333329318027e-01
    f64::from_bits(0xBFC9_9999_9998_EBC4), // -1.99999999998764832476e-01
    f64::from_bits(0x3FC2_4924_9200_83FF), // 1.42857142725034663711e-01
    f64::from_bits(0xBFBC_71C6_FE23_1671), // -1.11111104054623557880e-01
    f64::from_bits(0x3FB7_45CD_C54C_206E), // 9.09088713343650656196e-02
    f64::from_bits(0xBFB3_B0F2_AF74_9A6D), // -7.69187620504482999495e-02
    f64::from_bits(0x3FB1_0D66_A0D0_3D51), // 6.66107313738753120669e-02
    f64::from_bits(0xBFAD_DE2D_52DE_FD9A), // -5.83357013379057348645e-02
    f64::from_bits(0x3FA9_7B4B_2476_0DEB), // 4.97687799461593236017e-02
    f64::from_bits(0xBFA2_B444_2C6A_6C2F), // -3.65315727442169155270e-02
    f64::from_bits(0x3F90_AD3A_E322_DA11), // 1.62858201153657823623e-02
];

/// atan(a + da) = hi + rest for a >= 0 (or NaN), |da| <= ulp(a): `hi` the atan of the
/// interval's centre (0 in the first), `rest` the remainder (|rest| < 0.44).
#[inline(always)]
fn atan_parts<R: Real>(a: R, da: R) -> (R, R) {
    let one = s::<R>(1.0);
    let i0 = a.lt(s(0.4375));
    let i1 = a.lt(s(0.6875));
    let i2 = a.lt(s(1.1875));
    let i3 = a.lt(s(2.4375));
    // Reduced argument num/den and atan of the interval's centre (0 for the first).
    let num = R::select(
        i0,
        a,
        R::select(
            i1,
            s::<R>(2.0) * a - one,
            R::select(i2, a - one, R::select(i3, a - s(1.5), s(-1.0))),
        ),
    );
    let den = R::select(
        i0,
        one,
        R::select(
            i1,
            s::<R>(2.0) + a,
            R::select(i2, a + one, R::select(i3, one + s::<R>(1.5) * a, a)),
        ),
    );
    let pick = |v: [f64; 4]| -> R {
        R::select(
            i0,
            s(0.0),
            R::select(
                i1,
                s(v[0]),
                R::select(i2, s(v[1]), R::select(i3, s(v[2]), s(v[3]))),
            ),
        )
    };
    let hi = pick(ATAN_HI);
    let lo = pick(ATAN_LO);
    // In the first interval num/den is a/1 = a exactly: the division (on the chain of a
    // heading's atan2, as the guidance's beta = atan2(v, u)) is skipped when every lane
    // is there.
    let x = if i0.all() { a } else { num / den };
    let z = x * x;
    let w = z * z;
    let s1 = z
        * (s::<R>(AT[0])
            + w * (s::<R>(AT[2])
                + w * (s::<R>(AT[4]) + w * (s::<R>(AT[6]) + w * (s::<R>(AT[8]) + w * s(AT[10]))))));
    let s2 = w
        * (s::<R>(AT[1])
            + w * (s::<R>(AT[3]) + w * (s::<R>(AT[5]) + w * (s::<R>(AT[7]) + w * s(AT[9])))));
    // atan(a + da) = atan(a) + da / (1 + a^2) + ...: the caller's da/(1+a^2) goes with lo.
    (hi, -((x * (s1 + s2) - (lo + da)) - x))
}

/// atan(a + da) for a >= 0 (or NaN), +0 for +0.
#[inline(always)]
fn atan_pos<R: Real>(a: R, da: R) -> R {
    let (hi, rest) = atan_parts(a, da);
    hi + rest
}

/// atan x.
///
/// Domain: every `f64` (atan ±inf = ±pi/2, NaN -> NaN, atan ±0 = ±0). Error ≤ 2 ulp
/// against `f64::atan` (measured ≤ 1 ulp); odd bit for bit.
#[inline(always)]
pub fn atan<R: Real>(x: R) -> R {
    canon(atan_pos(x.abs(), s(0.0)).copysign(x))
}

/// pi rounded, and pi - PI_HI (fdlibm e_atan2.c).
const PI_HI: f64 = f64::from_bits(0x4009_21FB_5444_2D18); // 3.1415926535897931160E+00
const PI_LO: f64 = f64::from_bits(0x3CA1_A626_3314_5C07); // 1.2246467991473531772E-16

/// atan2(y, x): the angle of the point (x, y), in [-pi, pi].
///
/// Domain: every pair, with the special cases of `f64::atan2` (C99 Annex F): signed
/// zeros (`atan2(±0, -0) = ±pi`, `atan2(±0, +0) = ±0`), infinities (`atan2(±inf, -inf)
/// = ±3pi/4`, ...), NaN in either -> NaN. Error ≤ 2 ulp against `f64::atan2` (measured
/// ≤ 1 ulp).
#[inline(always)]
pub fn atan2<R: Real>(y: R, x: R) -> R {
    let ax = x.abs();
    let ay = y.abs();
    let xneg = x.sign_bit();
    let t = ay / ax;
    // The quotient's rounding error, as its effect on atan: with ay/ax = t + dt,
    // atan(t + dt) = atan(t) + dt/(1+t^2), and dt/(1+t^2) = (ay - t ax)/(ax + t ay).
    // Both are first scaled by a power of two taking the larger near 1, so that for t in
    // [2^-900, 2^900] (outside, the correction is below an ulp of atan) the exact
    // product t*ax neither overflows nor underflows.
    let m = ax.max_(ay);
    let k = (s::<R>(1023.0) - m.biased_exponent()).clamp_(s(-1022.0), s(1022.0));
    let f = k.exp2i();
    let (axs, ays) = (ax * f, ay * f);
    let (p, pe) = two_prod(t, axs);
    let corr = ((ays - p) - pe) / (axs + t * ays);
    let use_corr = t.gt(s(pow2(-900))).and(t.lt(s(pow2(900))));
    let (h, rest) = atan_parts(t, R::select(use_corr, corr, s(0.0)));
    // Right half: h + rest; left half: pi - h - rest with pi - h exact (TwoSum).
    let (ph, pe) = two_sum(s(PI_HI), -h);
    let left = ph + ((s::<R>(PI_LO) - rest) + pe);
    let r = R::select(xneg, left, h + rest);
    let r = r.copysign(y);
    // The special cases below change no lane outside them.
    let inf = s::<R>(f64::INFINITY);
    let special = ay
        .eq(s(0.0))
        .or(ax.eq(s(0.0)))
        .or(ay.eq(inf))
        .or(ax.eq(inf))
        .or(x.is_nan())
        .or(y.is_nan());
    if !special.any() {
        return r;
    }
    let mut r = r;
    // y = ±0: ±0 to the right, ±pi to the left (x = ±0 too).
    r = R::select(
        ay.eq(s(0.0)),
        R::select(xneg, s::<R>(PI_HI).copysign(y), y),
        r,
    );
    // x = ±0 or y = ±inf (x finite): ±pi/2.
    let vert = ax
        .eq(s(0.0))
        .and(ay.gt(s(0.0)))
        .or(ay.eq(s(f64::INFINITY)).and(ax.is_finite()));
    r = R::select(vert, s::<R>(PIO2_HI).copysign(y), r);
    // Both infinite: ±pi/4, ±3pi/4.
    let both = ax.eq(s(f64::INFINITY)).and(ay.eq(s(f64::INFINITY)));
    let diag = R::select(
        xneg,
        s(3.0 * std::f64::consts::FRAC_PI_4),
        s(std::f64::consts::FRAC_PI_4),
    );
    r = R::select(both, diag.copysign(y), r);
    R::select(x.is_nan().or(y.is_nan()), s(f64::NAN), r)
}

// ---------------------------------------------------------------------------------------
// asin
// ---------------------------------------------------------------------------------------

// fdlibm e_asin.c
const PIO4_HI: f64 = f64::from_bits(0x3FE9_21FB_5444_2D18); // 7.85398163397448278999e-01
const PS0: f64 = f64::from_bits(0x3FC5_5555_5555_5555); // 1.66666666666666657415e-01
const PS1: f64 = f64::from_bits(0xBFD4_D612_03EB_6F7D); // -3.25565818622400915405e-01
const PS2: f64 = f64::from_bits(0x3FC9_C155_0E88_4455); // 2.01212532134862925881e-01
const PS3: f64 = f64::from_bits(0xBFA4_8228_B568_8F3B); // -4.00555345006794114027e-02
const PS4: f64 = f64::from_bits(0x3F49_EFE0_7501_B288); // 7.91534994289814532176e-04
const PS5: f64 = f64::from_bits(0x3F02_3DE1_0DFD_F709); // 3.47933107596021167570e-05
const QS1: f64 = f64::from_bits(0xC003_3A27_1C8A_2D4B); // -2.40339491173441421878e+00
const QS2: f64 = f64::from_bits(0x4000_2AE5_9C59_8AC8); // 2.02094576023350569471e+00
const QS3: f64 = f64::from_bits(0xBFE6_066C_1B8D_0159); // -6.88283971605453293030e-01
const QS4: f64 = f64::from_bits(0x3FB3_B8C5_B12E_9282); // 7.70381505559019352791e-02

/// asin x.
///
/// Domain: [-1, 1]; NaN outside and for NaN; `asin(±0) = ±0`, `asin(±1) = ±pi/2`.
/// Near ±1 it uses asin|x| = pi/2 - 2 asin(sqrt((1-|x|)/2)) (1 - |x| is exact there).
/// Error ≤ 2 ulp against `f64::asin` (measured ≤ 1 ulp); odd bit for bit.
#[inline(always)]
pub fn asin<R: Real>(x: R) -> R {
    let one = s::<R>(1.0);
    let ax = x.abs();
    let small = ax.lt(s(0.5));
    let t = R::select(small, ax * ax, (one - ax) * s(0.5));
    let p = t
        * (s::<R>(PS0)
            + t * (s::<R>(PS1)
                + t * (s::<R>(PS2) + t * (s::<R>(PS3) + t * (s::<R>(PS4) + t * s(PS5))))));
    let q = one + t * (s::<R>(QS1) + t * (s::<R>(QS2) + t * (s::<R>(QS3) + t * s(QS4))));
    let rq = p / q;
    // |x| < 0.5
    let r_small = when_scalar(
        small,
        #[inline(always)]
        || ax + ax * rq,
    );
    let r_big = when_scalar(
        small.not(),
        #[inline(always)]
        || {
            let sq = t.sqrt();
            let near1 = ax.ge(s(0.975));
            // 0.975 <= |x| <= 1
            let r_near1 = when_scalar(
                near1,
                #[inline(always)]
                || s::<R>(PIO2_HI) - (s::<R>(2.0) * (sq + sq * rq) - s(PIO2_LO)),
            );
            // 0.5 <= |x| < 0.975: sqrt split as w + c, w with 32 low bits cleared.
            let r_mid = when_scalar(
                near1.not(),
                #[inline(always)]
                || {
                    let w = sq.bits_and(0xFFFF_FFFF_0000_0000);
                    let c = (t - w * w) / (sq + w);
                    let pp = s::<R>(2.0) * sq * rq - (s::<R>(PIO2_LO) - s::<R>(2.0) * c);
                    let qq = s::<R>(PIO4_HI) - s::<R>(2.0) * w;
                    s::<R>(PIO4_HI) - (pp - qq)
                },
            );
            R::select(near1, r_near1, r_mid)
        },
    );
    let r = R::select(small, r_small, r_big);
    let r = R::select(ax.gt(one), s(f64::NAN), r);
    canon(r.copysign(x))
}

// ---------------------------------------------------------------------------------------
// exp, expm1, tanh
// ---------------------------------------------------------------------------------------

// fdlibm e_exp.c
const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000); // 6.93147180369123816490e-01
const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76); // 1.90821492927058770002e-10
const INV_LN2: f64 = f64::from_bits(0x3FF7_1547_652B_82FE); // 1.44269504088896338700e+00
const P1: f64 = f64::from_bits(0x3FC5_5555_5555_553E); // 1.66666666666666019037e-01
const P2: f64 = f64::from_bits(0xBF66_C16C_16BE_BD93); // -2.77777777770155933842e-03
const P3: f64 = f64::from_bits(0x3F11_566A_AF25_DE2C); // 6.61375632143793436117e-05
const P4: f64 = f64::from_bits(0xBEBB_BD41_C5D2_6BF1); // -1.65339022054652515390e-06
const P5: f64 = f64::from_bits(0x3E66_3769_72BE_A4D0); // 4.13813679705723846039e-08

/// exp(x + xl) for |xl| <= ulp(x): inf above ~709.78, 0 below ~-745.13 (NaN for NaN,
/// not canonical).
#[inline(always)]
fn exp_core<R: Real>(x: R, xl: R) -> R {
    let xc = x.clamp_(s(-746.0), s(710.0));
    let k = (xc * s(INV_LN2)).round_even_inline();
    let hi = xc - k * s(LN2_HI); // exact
    let lo = k * s(LN2_LO) - xl;
    let r = hi - lo;
    let t = r * r;
    let c =
        r - t * (s::<R>(P1) + t * (s::<R>(P2) + t * (s::<R>(P3) + t * (s::<R>(P4) + t * s(P5)))));
    let y = s::<R>(1.0) - ((lo - (r * c) / (s::<R>(2.0) - c)) - hi);
    scale2(y, k)
}

/// e^x.
///
/// Domain: every `f64`; `exp(x) = inf` for x > 709.78, 0 for x < -745.14 (results in
/// the subnormal range are rounded a second time, within 1 subnormal ulp), exp(-inf) =
/// 0, exp(inf) = inf, NaN -> NaN. Error ≤ 2 ulp against `f64::exp` (measured ≤ 1 ulp).
#[inline(always)]
pub fn exp<R: Real>(x: R) -> R {
    canon(exp_core(x, s(0.0)))
}

// fdlibm s_expm1.c
const Q1: f64 = f64::from_bits(0xBFA1_1111_1111_10F4); // -3.33333333333331316428e-02
const Q2: f64 = f64::from_bits(0x3F5A_01A0_19FE_5585); // 1.58730158725481460165e-03
const Q3: f64 = f64::from_bits(0xBF14_CE19_9EAA_DBB7); // -7.93650757867487942473e-05
const Q4: f64 = f64::from_bits(0x3ED0_CFCA_86E6_5239); // 4.00821782732936239552e-06
const Q5: f64 = f64::from_bits(0xBE8A_FDB7_6E09_C32D); // -2.01099218183624371326e-07

/// e^x - 1, accurate for small |x|.
///
/// Domain: every `f64`; `expm1(±0) = ±0`, -1 below -38, inf above 709.78, NaN -> NaN.
/// Error ≤ 2 ulp against `f64::exp_m1` (measured ≤ 1 ulp).
#[inline(always)]
pub fn expm1<R: Real>(x: R) -> R {
    let one = s::<R>(1.0);
    let half = s::<R>(0.5);
    let xc = x.clamp_(s(-40.0), s(710.0));
    let k = (xc * s(INV_LN2)).round_even_inline();
    let hi = xc - k * s(LN2_HI); // exact
    let lo = k * s(LN2_LO);
    let r = hi - lo;
    let cc = (hi - r) - lo;
    let hfx = half * r;
    let hxs = r * hfx;
    let r1 = one
        + hxs
            * (s::<R>(Q1)
                + hxs * (s::<R>(Q2) + hxs * (s::<R>(Q3) + hxs * (s::<R>(Q4) + hxs * s(Q5)))));
    let t = s::<R>(3.0) - r1 * hfx;
    let e = hxs * ((r1 - t) / (s::<R>(6.0) - r * t));
    let (k0, km1, k1) = (k.eq(s(0.0)), k.eq(s(-1.0)), k.eq(s(1.0)));
    // k = 0
    let ra = when(
        k0,
        #[inline(always)]
        || r - (r * e - hxs),
    );
    let e = (r * (e - cc) - cc) - hxs;
    // k = -1
    let rb = when(
        km1,
        #[inline(always)]
        || half * (r - e) - half,
    );
    // k = 1
    let rc = when(
        k1,
        #[inline(always)]
        || {
            R::select(
                r.lt(s(-0.25)),
                s::<R>(-2.0) * (e - (r + half)),
                one + s::<R>(2.0) * (r - e),
            )
        },
    );
    // Other k, scaled by 2^k: k <= -2 or k > 56: (1 - (e - r)) 2^k - 1; 2 <= k < 20:
    // ((1 - 2^-k) - (e - r)) 2^k; 20 <= k <= 56: ((r - (e + 2^-k)) + 1) 2^k.
    let rd = when(
        k0.or(km1).or(k1).not(),
        #[inline(always)]
        || {
            let far = k.le(s(-2.0)).or(k.gt(s(56.0)));
            let tk = (-(k.clamp_(s(0.0), s(60.0)))).exp2i();
            let pre = R::select(
                far,
                one - (e - r),
                R::select(k.lt(s(20.0)), (one - tk) - (e - r), (r - (e + tk)) + one),
            );
            let sc = scale2(pre, k);
            R::select(far, sc - one, sc)
        },
    );
    let res = R::select(k0, ra, R::select(km1, rb, R::select(k1, rc, rd)));
    canon(R::select(x.eq(s(0.0)), x, res))
}

/// Below this |x| [`tanh`] takes its rational form.
const TANH_SMALL: f64 = 0.625;
/// tanh x = x + x^3 p(z) / q(z), z = x^2, for |x| < [`TANH_SMALL`]: p's coefficients
/// (z^0, z^1, z^2) and q's (z^0, z^1, z^2; q is monic of degree 3), this crate's weighted
/// minimax fit (`scripts/fit_tanh.py`, mpmath: 6.0e-19 relative to tanh x before the
/// coefficients are rounded). They agree with Cephes' `tanh.c` to within 1e-8 relative,
/// the same rational form fitted again.
const TH_P: [f64; 3] = [
    f64::from_bits(0xC099_3AC0_3366_87EE), // -1.6146876960773911e+03
    f64::from_bits(0xC058_D26A_1084_A4BF), // -9.928772366479369e+01
    f64::from_bits(0xBFEE_DC5B_AB1B_C9E3), // -9.643991796459058e-01
];
const TH_Q: [f64; 3] = [
    f64::from_bits(0x40B2_EC10_268C_E5F4), // 4.844063088232175e+03
    f64::from_bits(0x40A1_76FA_1063_8D2E), // 2.235488406287178e+03
    f64::from_bits(0x405C_33F2_8CE8_C255), // 1.1281167910318739e+02
];

/// tanh x.
///
/// Domain: every `f64`; `tanh(±0) = ±0` (and `tanh(x) = x` for |x| < 2^-28), ±1 from
/// |x| = 19.1 on and for ±inf, NaN -> NaN. Below |x| = 0.625 the rational form
/// x + x^3 p(x^2)/q(x^2) ([`TH_P`], [`TH_Q`]), above 1 - 2/(e^{2|x|} + 1) with the
/// [`exp`] kernel: one division and no double-double correction. The earlier kernel
/// (expm1, with its quotients corrected in double-double) took three divisions in a row:
/// 54 ns of latency per call against 13 ns now on an AMD Zen 5, the longest dependency
/// chain of a control period. Error ≤ 3 ulp against `f64::tanh`, which is itself up to 2
/// ulp off; odd bit for bit.
#[inline(always)]
pub fn tanh<R: Real>(x: R) -> R {
    let one = s::<R>(1.0);
    let ax = x.abs();
    let small = ax.lt(s(TANH_SMALL));
    let r_small = when(
        small,
        #[inline(always)]
        || {
            let z = ax * ax;
            let p = (s::<R>(TH_P[2]) * z + s(TH_P[1])) * z + s(TH_P[0]);
            let q = ((z + s(TH_Q[2])) * z + s(TH_Q[1])) * z + s(TH_Q[0]);
            ax + ax * z * (p / q)
        },
    );
    let r_big = when(
        small.not(),
        #[inline(always)]
        || {
            // 2/(e^44 + 1) < 2^-63: 1 from |x| = 22 on (and for inf), as it already is
            // from 19.1.
            let e = exp(s::<R>(2.0) * ax.min_(s(22.0)));
            one - s::<R>(2.0) / (e + one)
        },
    );
    let z = R::select(small, r_small, r_big);
    R::select(x.is_nan(), s(f64::NAN), z.copysign(x))
}

// ---------------------------------------------------------------------------------------
// ln, pow
// ---------------------------------------------------------------------------------------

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

// ---------------------------------------------------------------------------------------
// hypot
// ---------------------------------------------------------------------------------------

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
