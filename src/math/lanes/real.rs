//! The [`Real`] trait the closed loop (Eqs. 2-26, SPEC Sections 4-8) and the kernels are
//! written over, its [`Mask`], and their one-vehicle forms `f64` and `bool`. Every
//! method is one correctly rounded IEEE-754 operation (the rules of
//! [`crate::math::lanes`]).

use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// A lane mask: one flag per lane.
pub trait Mask: Copy {
    /// Lane-wise and.
    fn and(self, o: Self) -> Self;
    /// Lane-wise or.
    fn or(self, o: Self) -> Self;
    /// Lane-wise not.
    fn not(self) -> Self;
    /// Whether any lane is set.
    fn any(self) -> bool;
    /// Whether every lane is set.
    fn all(self) -> bool;
    /// Whether lane `i` is set (`i < LANES`).
    fn lane(self, i: usize) -> bool;
}

impl Mask for bool {
    #[inline(always)]
    fn and(self, o: Self) -> Self {
        self & o
    }
    #[inline(always)]
    fn or(self, o: Self) -> Self {
        self | o
    }
    #[inline(always)]
    fn not(self) -> Self {
        !self
    }
    #[inline(always)]
    fn any(self) -> bool {
        self
    }
    #[inline(always)]
    fn all(self) -> bool {
        self
    }
    #[inline(always)]
    fn lane(self, _i: usize) -> bool {
        self
    }
}

/// A real number, or N of them side by side. Every method is one IEEE operation per lane
/// (see the module rules).
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
{
    /// The mask type of comparisons.
    type M: Mask;
    /// Number of lanes.
    const LANES: usize;
    /// Every lane `x`.
    fn splat(x: f64) -> Self;
    /// Lane i = `f(i)`.
    fn from_fn(f: impl FnMut(usize) -> f64) -> Self;
    /// Mask lane i = `f(i)`.
    fn mask_from_fn(f: impl FnMut(usize) -> bool) -> Self::M;
    /// Lane `i` (`i < LANES`).
    fn lane(self, i: usize) -> f64;
    /// Sets lane `i` (`i < LANES`).
    fn set_lane(&mut self, i: usize, x: f64);
    /// |x| (clears the sign bit).
    fn abs(self) -> Self;
    /// Correctly rounded square root.
    fn sqrt(self) -> Self;
    /// Largest integer <= x (exact).
    fn floor(self) -> Self;
    /// Nearest integer, ties to even (exact).
    fn round_even(self) -> Self;
    /// |self| with the sign bit of `sign`.
    fn copysign(self, sign: Self) -> Self;
    /// The sign bit, as a mask (set for -0.0 and negative values, and NaNs with the bit).
    fn sign_bit(self) -> Self::M;
    /// `self < o`.
    fn lt(self, o: Self) -> Self::M;
    /// `self <= o`.
    fn le(self, o: Self) -> Self::M;
    /// `self > o`.
    fn gt(self, o: Self) -> Self::M;
    /// `self >= o`.
    fn ge(self, o: Self) -> Self::M;
    /// `self == o`.
    fn eq(self, o: Self) -> Self::M;
    /// Whether each lane is finite.
    fn is_finite(self) -> Self::M;
    /// Whether each lane is NaN.
    fn is_nan(self) -> Self::M;
    /// `m ? a : b` per lane.
    fn select(m: Self::M, a: Self, b: Self) -> Self;
    /// `x * 2^k` for integer-valued `k` in [-1022, 1023] (exact, by building 2^k from
    /// its bits; the caller keeps the result in range).
    fn scale_pow2(self, k: Self) -> Self;
    /// The bit pattern and `mask` (an exact bit operation, for splitting a value into
    /// high and low parts and for taking the significand field).
    fn bits_and(self, mask: u64) -> Self;
    /// The bit pattern or `bits` (an exact bit operation, e.g. setting the exponent field).
    fn bits_or(self, bits: u64) -> Self;
    /// The biased exponent field (bits 52..63 without the sign) as an integer-valued
    /// `f64` in [0, 2047] (exact).
    fn biased_exponent(self) -> Self;
    /// `2^self` for integer-valued `self` in [-1022, 1023], exact: the bits of
    /// `self + (2^52 + 1023)` shifted into the exponent field (the same value as the
    /// factor of [`Real::scale_pow2`], with operations that vectorize).
    fn exp2i(self) -> Self;
    /// Whether this is the one-lane `f64` (where a branch costs less than computing both
    /// sides of a select).
    const SCALAR: bool = false;
    /// The same value as [`Real::round_even`] for every input, without a call into the
    /// platform's rounding routine where the instruction set lacks one (`f64` on x86-64
    /// without SSE4.1: `(|x| + 2^52) - 2^52` for |x| < 2^52, exact in round-to-nearest).
    #[inline(always)]
    fn round_even_inline(self) -> Self {
        self.round_even()
    }
    /// The same value as [`Real::floor`] for every input, inline as
    /// [`Real::round_even_inline`].
    #[inline(always)]
    fn floor_inline(self) -> Self {
        self.floor()
    }
    /// `self < o ? self : o` (the other operand when either is NaN is `o`).
    #[inline(always)]
    fn min_(self, o: Self) -> Self {
        Self::select(self.lt(o), self, o)
    }
    /// `self > o ? self : o`.
    #[inline(always)]
    fn max_(self, o: Self) -> Self {
        Self::select(self.gt(o), self, o)
    }
    /// `self` clamped to [lo, hi] (`lo <= hi`) as `f64::clamp` does it, NaN staying NaN.
    #[inline(always)]
    fn clamp_(self, lo: Self, hi: Self) -> Self {
        Self::select(self.lt(lo), lo, Self::select(self.gt(hi), hi, self))
    }
}

impl Real for f64 {
    type M = bool;
    const LANES: usize = 1;
    const SCALAR: bool = true;
    #[inline(always)]
    fn round_even_inline(self) -> Self {
        const TWO52: f64 = 4_503_599_627_370_496.0;
        let a = f64::abs(self);
        if a < TWO52 {
            f64::copysign((a + TWO52) - TWO52, self)
        } else {
            // Integers, infinities and NaN (quieted, as the rounding instruction does).
            self + 0.0
        }
    }
    #[inline(always)]
    fn floor_inline(self) -> Self {
        let r = self.round_even_inline();
        // r - (r > x ? 1 : 0), without a branch (r - 0 = r, -0 included).
        r - f64::from_bits(((r > self) as u64).wrapping_neg() & 1.0f64.to_bits())
    }
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn from_fn(mut f: impl FnMut(usize) -> f64) -> Self {
        f(0)
    }
    #[inline(always)]
    fn mask_from_fn(mut f: impl FnMut(usize) -> bool) -> bool {
        f(0)
    }
    #[inline(always)]
    fn lane(self, _i: usize) -> f64 {
        self
    }
    #[inline(always)]
    fn set_lane(&mut self, _i: usize, x: f64) {
        *self = x;
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn floor(self) -> Self {
        f64::floor(self)
    }
    #[inline(always)]
    fn round_even(self) -> Self {
        f64::round_ties_even(self)
    }
    #[inline(always)]
    fn copysign(self, sign: Self) -> Self {
        f64::copysign(self, sign)
    }
    #[inline(always)]
    fn sign_bit(self) -> bool {
        self.is_sign_negative()
    }
    #[inline(always)]
    fn lt(self, o: Self) -> bool {
        self < o
    }
    #[inline(always)]
    fn le(self, o: Self) -> bool {
        self <= o
    }
    #[inline(always)]
    fn gt(self, o: Self) -> bool {
        self > o
    }
    #[inline(always)]
    fn ge(self, o: Self) -> bool {
        self >= o
    }
    #[inline(always)]
    fn eq(self, o: Self) -> bool {
        self == o
    }
    #[inline(always)]
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
    #[inline(always)]
    fn is_nan(self) -> bool {
        f64::is_nan(self)
    }
    #[inline(always)]
    fn select(m: bool, a: Self, b: Self) -> Self {
        if m {
            a
        } else {
            b
        }
    }
    #[inline(always)]
    fn scale_pow2(self, k: Self) -> Self {
        self * f64::from_bits(((k as i64 + 1023) as u64) << 52)
    }
    #[inline(always)]
    fn bits_and(self, mask: u64) -> Self {
        f64::from_bits(self.to_bits() & mask)
    }
    #[inline(always)]
    fn bits_or(self, bits: u64) -> Self {
        f64::from_bits(self.to_bits() | bits)
    }
    #[inline(always)]
    fn biased_exponent(self) -> Self {
        // 2^52 + e has the bits 0x4330_0000_0000_0000 | e for e < 2^52.
        f64::from_bits(((self.to_bits() >> 52) & 0x7ff) | 0x4330_0000_0000_0000)
            - 4_503_599_627_370_496.0
    }
    #[inline(always)]
    fn exp2i(self) -> Self {
        f64::from_bits((self + 4_503_599_627_371_519.0).to_bits() << 52)
    }
}

/// `x * 0`: ±0 for a finite `x`, NaN for an infinite or NaN one. A sum of these is ±0
/// (`== 0`) exactly when every term is finite, the answer of `is_finite` on each: many
/// values checked with arithmetic and one compare, without branches or lane-mask folds
/// (which the compiler moves through general registers). Written as a straight sum at
/// the call site: a loop over an array of the values compiles to more instructions.
#[inline(always)]
pub fn finite_probe<R: Real>(x: R) -> R {
    x * R::splat(0.0)
}
