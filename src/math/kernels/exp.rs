//! `exp`, `expm1` and `tanh` over [`Real`]: the Gauss-Markov discretisation of the
//! randomised disturbances takes `exp`, PPG guidance (Eqs. 3-7) takes `tanh`. fdlibm's
//! `e_exp.c` (k = round(x/ln2), rational form in r) and `s_expm1.c` with their cases as
//! selects; `tanh` from a rational form near 0 and from `exp` above. Accuracy and rules:
//! the table of [`crate::math::kernels`].

use super::{canon, s, scale2, when};
use crate::math::lanes::{Mask, Real};

// fdlibm e_exp.c
pub(super) const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000); // 6.93147180369123816490e-01
pub(super) const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76); // 1.90821492927058770002e-10
const INV_LN2: f64 = f64::from_bits(0x3FF7_1547_652B_82FE); // 1.44269504088896338700e+00
const P1: f64 = f64::from_bits(0x3FC5_5555_5555_553E); // 1.66666666666666019037e-01
const P2: f64 = f64::from_bits(0xBF66_C16C_16BE_BD93); // -2.77777777770155933842e-03
const P3: f64 = f64::from_bits(0x3F11_566A_AF25_DE2C); // 6.61375632143793436117e-05
const P4: f64 = f64::from_bits(0xBEBB_BD41_C5D2_6BF1); // -1.65339022054652515390e-06
const P5: f64 = f64::from_bits(0x3E66_3769_72BE_A4D0); // 4.13813679705723846039e-08

/// exp(x + xl) for |xl| <= ulp(x): inf above ~709.78, 0 below ~-745.13 (NaN for NaN,
/// not canonical).
#[inline(always)]
pub(super) fn exp_core<R: Real>(x: R, xl: R) -> R {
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
/// [`exp`] kernel: one division and no double-double correction, because `tanh` sits on
/// the longest dependency chain of a control period (guidance, Eq. 7) and a form built on
/// `expm1` with double-double corrected quotients needs three divisions in a row. Error
/// ≤ 3 ulp against `f64::tanh`, which is itself up to 2 ulp off; odd bit for bit.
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
