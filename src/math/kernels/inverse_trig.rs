//! `atan`, `atan2` and `asin` over [`Real`]: PPG guidance (Eqs. 3-7) takes the path
//! tangent's angle with `atan2` and the projection's angle with `asin`. fdlibm's
//! `s_atan.c` (five intervals) and `e_asin.c` (rational form, split square root near 1),
//! with `atan2`'s quotient error fed back. Accuracy and rules: the table of
//! [`crate::math::kernels`].

use super::trig::{PIO2_HI, PIO2_LO};
use super::{canon, pow2, s, two_prod, two_sum, when_scalar};
use crate::math::lanes::{Mask, Real};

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
