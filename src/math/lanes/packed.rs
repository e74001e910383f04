//! [`Lanes<N>`]: N vehicles' `f64` values side by side, the [`Real`] of the batch's
//! SIMD packs (4 lanes at avx2, 8 at avx512), with [`LaneMask<N>`] for their comparisons.
//! Every operation is the scalar one lane by lane, written as plain loops the compiler
//! maps onto vector instructions, so a lane gives the bits `f64` gives (the rules of
//! [`crate::math::lanes`]).

// Index loops over the lanes are the form the vectoriser maps onto one instruction.
#![allow(clippy::needless_range_loop, clippy::assign_op_pattern)]

use std::ops::Neg;

use super::real::{Mask, Real};

/// N lanes of `f64`. Every operation is lane by lane, written as plain loops over the
/// array so that the compiler maps them onto vector instructions.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(transparent)]
pub struct Lanes<const N: usize>(pub [f64; N]);

/// N lane flags, each all ones (set) or all zeros, as the vector compares produce them
/// and the blends read them (no conversion between the two in the hot loops).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LaneMask<const N: usize>(pub [u64; N]);

impl<const N: usize> LaneMask<N> {
    /// The lane flag of `b`.
    #[inline(always)]
    fn flag(b: bool) -> u64 {
        (b as u64).wrapping_neg()
    }
    /// Whether lane i is set.
    #[inline(always)]
    pub fn get(self, i: usize) -> bool {
        (self.0[i] as i64) < 0
    }
}

impl<const N: usize> Mask for LaneMask<N> {
    #[inline(always)]
    fn and(self, o: Self) -> Self {
        let mut m = self.0;
        for i in 0..N {
            m[i] &= o.0[i];
        }
        LaneMask(m)
    }
    #[inline(always)]
    fn or(self, o: Self) -> Self {
        let mut m = self.0;
        for i in 0..N {
            m[i] |= o.0[i];
        }
        LaneMask(m)
    }
    #[inline(always)]
    fn not(self) -> Self {
        LaneMask(self.0.map(|b| !b))
    }
    #[inline(always)]
    fn any(self) -> bool {
        self.0.iter().fold(0, |a, b| a | b) != 0
    }
    #[inline(always)]
    fn all(self) -> bool {
        self.0.iter().fold(u64::MAX, |a, b| a & b) != 0
    }
    #[inline(always)]
    fn lane(self, i: usize) -> bool {
        self.get(i)
    }
}

impl<const N: usize> Lanes<N> {
    /// Lane-wise `f`.
    #[inline(always)]
    pub fn map(self, f: impl Fn(f64) -> f64) -> Self {
        let mut o = self.0;
        for x in o.iter_mut() {
            *x = f(*x);
        }
        Lanes(o)
    }
    /// Lane-wise `f(self, o)`.
    #[inline(always)]
    pub fn zip(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut r = self.0;
        for i in 0..N {
            r[i] = f(r[i], o.0[i]);
        }
        Lanes(r)
    }
    #[inline(always)]
    fn cmp(self, o: Self, f: impl Fn(f64, f64) -> bool) -> LaneMask<N> {
        let mut m = [0; N];
        for i in 0..N {
            m[i] = LaneMask::<N>::flag(f(self.0[i], o.0[i]));
        }
        LaneMask(m)
    }
}

macro_rules! lane_op {
    ($tr:ident, $f:ident, $atr:ident, $af:ident, $op:tt) => {
        impl<const N: usize> std::ops::$tr for Lanes<N> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                let mut r = self.0;
                for i in 0..N {
                    r[i] = r[i] $op o.0[i];
                }
                Lanes(r)
            }
        }
        impl<const N: usize> std::ops::$atr for Lanes<N> {
            #[inline(always)]
            fn $af(&mut self, o: Self) {
                for i in 0..N {
                    self.0[i] = self.0[i] $op o.0[i];
                }
            }
        }
    };
}
lane_op!(Add, add, AddAssign, add_assign, +);
lane_op!(Sub, sub, SubAssign, sub_assign, -);
lane_op!(Mul, mul, MulAssign, mul_assign, *);
lane_op!(Div, div, DivAssign, div_assign, /);

impl<const N: usize> Neg for Lanes<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|x| -x)
    }
}

impl<const N: usize> Real for Lanes<N> {
    type M = LaneMask<N>;
    const LANES: usize = N;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Lanes([x; N])
    }
    #[inline(always)]
    fn from_fn(mut f: impl FnMut(usize) -> f64) -> Self {
        let mut o = [0.0; N];
        for (i, x) in o.iter_mut().enumerate() {
            *x = f(i);
        }
        Lanes(o)
    }
    #[inline(always)]
    fn mask_from_fn(mut f: impl FnMut(usize) -> bool) -> LaneMask<N> {
        let mut m = [0; N];
        for (i, x) in m.iter_mut().enumerate() {
            *x = LaneMask::<N>::flag(f(i));
        }
        LaneMask(m)
    }
    #[inline(always)]
    fn lane(self, i: usize) -> f64 {
        self.0[i]
    }
    #[inline(always)]
    fn set_lane(&mut self, i: usize, x: f64) {
        self.0[i] = x;
    }
    #[inline(always)]
    fn abs(self) -> Self {
        self.map(f64::abs)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }
    #[inline(always)]
    fn floor(self) -> Self {
        self.map(f64::floor)
    }
    #[inline(always)]
    fn round_even(self) -> Self {
        self.map(f64::round_ties_even)
    }
    #[inline(always)]
    fn copysign(self, sign: Self) -> Self {
        self.zip(sign, f64::copysign)
    }
    #[inline(always)]
    fn sign_bit(self) -> LaneMask<N> {
        LaneMask(self.0.map(|x| ((x.to_bits() as i64) >> 63) as u64))
    }
    #[inline(always)]
    fn lt(self, o: Self) -> LaneMask<N> {
        self.cmp(o, |a, b| a < b)
    }
    #[inline(always)]
    fn le(self, o: Self) -> LaneMask<N> {
        self.cmp(o, |a, b| a <= b)
    }
    #[inline(always)]
    fn gt(self, o: Self) -> LaneMask<N> {
        self.cmp(o, |a, b| a > b)
    }
    #[inline(always)]
    fn ge(self, o: Self) -> LaneMask<N> {
        self.cmp(o, |a, b| a >= b)
    }
    #[inline(always)]
    fn eq(self, o: Self) -> LaneMask<N> {
        self.cmp(o, |a, b| a == b)
    }
    #[inline(always)]
    fn is_finite(self) -> LaneMask<N> {
        LaneMask(self.0.map(|x| LaneMask::<N>::flag(x.is_finite())))
    }
    #[inline(always)]
    fn is_nan(self) -> LaneMask<N> {
        LaneMask(self.0.map(|x| LaneMask::<N>::flag(x.is_nan())))
    }
    #[inline(always)]
    fn select(m: LaneMask<N>, a: Self, b: Self) -> Self {
        // A loop like the other lane operations', not `std::array::from_fn`: the compiler
        // left that out of line at 8 lanes, compiled for the portable level rather than
        // the caller's vector unit (the observation's atan2 in the avx512 per-env code).
        let mut r = [0.0; N];
        for (i, x) in r.iter_mut().enumerate() {
            *x = if m.get(i) { a.0[i] } else { b.0[i] };
        }
        Lanes(r)
    }
    #[inline(always)]
    fn scale_pow2(self, k: Self) -> Self {
        self.zip(k, |x, k| {
            x * f64::from_bits(((k as i64 + 1023) as u64) << 52)
        })
    }
    #[inline(always)]
    fn bits_and(self, mask: u64) -> Self {
        self.map(|x| f64::from_bits(x.to_bits() & mask))
    }
    #[inline(always)]
    fn bits_or(self, bits: u64) -> Self {
        self.map(|x| f64::from_bits(x.to_bits() | bits))
    }
    #[inline(always)]
    fn biased_exponent(self) -> Self {
        self.map(<f64 as Real>::biased_exponent)
    }
    #[inline(always)]
    fn exp2i(self) -> Self {
        self.map(<f64 as Real>::exp2i)
    }
}

/// In a loop over the entries of an array of packs `R` of 8 lanes (the avx512 level's),
/// keeps the compiler from vectorizing that loop across its iterations, so that each
/// iteration's lane operations are vectorized over the lanes instead: an empty `asm!`
/// statement (no instruction; a loop holding one is not loop-vectorized). With AVX-512
/// enabled, LLVM takes gathers for cheap and vectorizes such loops (`x[j] + k[j] a` for
/// j in 0..20) along j, with gathers of stride 8, which makes the avx512 level slower
/// than the avx2 one. Nothing at fewer lanes: there the loops are not vectorized along j,
/// and the statement would only keep the compiler from merging the iterations.
#[inline(always)]
pub fn pack_loop_fence<R: Real>() {
    #[cfg(any(target_arch = "x86_64", target_arch = "x86"))]
    if R::LANES >= 8 {
        // SAFETY: an empty instruction sequence that touches no memory, stack or flags.
        unsafe {
            std::arch::asm!("", options(nomem, nostack, preserves_flags));
        }
    }
}
