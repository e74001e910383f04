//! `sin_cos`, `sin` and `cos` over [`Real`] (the plant of Eq. 2, the disturbance of
//! Eq. 27 and PPG guidance, Eqs. 3-7, take them): reduction of the argument by pi/2
//! (Cody-Waite in four pieces below 2^23, Payne-Hanek per lane above) and fdlibm's
//! `k_sin.c` / `k_cos.c` polynomials on [-pi/4, pi/4]. Accuracy and rules: the table of
//! [`crate::math::kernels`].

use super::{fast_two_sum, pow2, s, two_prod, two_sum, when};
use crate::math::lanes::{Mask, Real};

/// 2/pi rounded (0x3FE45F306DC9C883).
const FRAC_2_PI: f64 = f64::from_bits(0x3FE4_5F30_6DC9_C883);
/// pi/2 = C1 + C2 + C3 + C4 + O(2^-145): C1..C3 hold 30 bits each (so k*Ci is exact for
/// k < 2^23), C4 is the rest rounded (mpmath, 1400 bits).
const PIO2_C1: f64 = f64::from_bits(0x3FF9_21FB_5400_0000); // 1.570796325802803
const PIO2_C2: f64 = f64::from_bits(0x3E11_0B46_1180_0000); // 9.920935791635221e-10
const PIO2_C3: f64 = f64::from_bits(0x3C23_1319_8A00_0000); // 5.17018297889025e-19
const PIO2_C4: f64 = f64::from_bits(0x3A37_01B8_39A2_5205); // 2.9038559739793605e-28
/// pi/2 = PIO2_HI + PIO2_LO + O(2^-161).
pub(super) const PIO2_HI: f64 = f64::from_bits(0x3FF9_21FB_5444_2D18); // 1.5707963267948966
pub(super) const PIO2_LO: f64 = f64::from_bits(0x3C91_A626_3314_5C07); // 6.123233995736766e-17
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
