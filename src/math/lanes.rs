//! Lanes of `f64` for the structure-of-arrays batch (no paper equation of its own: the
//! closed loop of Eqs. 2, 25 and SPEC Section 8 and the kernels of [`crate::math::kernels`] are
//! written once over [`Real`], which `f64` (one vehicle) and [`Lanes<N>`] (N vehicles
//! side by side) implement with the same IEEE operations in the same order).
//!
//! Bitwise determinism across dispatch levels rests on three rules, kept by every
//! implementation here:
//! - every operation is one correctly rounded IEEE-754 operation (`+ - * /`, `sqrt`,
//!   comparisons, `abs`, `floor`, sign copies): no fused multiply-add, no reassociation,
//!   no approximate reciprocal;
//! - branches become [`Real::select`] of both sides, so a lane computes exactly what the
//!   scalar code computes for that lane's inputs;
//! - `min`/`max` are defined by comparison and select (`a < b ? a : b`), not by the
//!   platform's NaN-dependent instructions.
//!
//! Rust never contracts `a * b + c` into an FMA on its own, so the same source compiled
//! with `#[target_feature(enable = "avx2")]` or `"avx512f"` gives the same bits as the
//! portable build.
//!
//! The same holds for the one-vehicle code: at the avx2 and avx512 levels, [`simulate`],
//! the single env's step and the batch's per-env bookkeeping run compiled for AVX2 too
//! ([`Level::one_vehicle`], [`compiled_for`]). Their scalar operations stay the same IEEE operations in the
//! same order; the VEX encoding only needs fewer instructions (three-operand forms, no
//! register copies, `roundsd` for `floor`): about 18 % fewer in a 3000-s run.
//!
//! [`simulate`]: crate::simulate

// Index loops over the lanes are the form the vectoriser maps onto one instruction.
#![allow(clippy::needless_range_loop, clippy::assign_op_pattern)]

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

/// `x * 0`: ±0 for a finite `x`, NaN for an infinite or NaN one. A sum of these is ±0
/// (`== 0`) exactly when every term is finite, the answer of `is_finite` on each: many
/// values checked with arithmetic and one compare, without branches or lane-mask folds
/// (which the compiler moves through general registers). Written as a straight sum at
/// the call site: a loop over an array of the values compiles to more instructions.
#[inline(always)]
pub fn finite_probe<R: Real>(x: R) -> R {
    x * R::splat(0.0)
}

/// In a loop over the entries of an array of packs `R` of 8 lanes (the avx512 level's),
/// keeps the compiler from vectorizing that loop across its iterations, so that each
/// iteration's lane operations are vectorized over the lanes instead: an empty `asm!`
/// statement (no instruction; a loop holding one is not loop-vectorized). With AVX-512
/// enabled, LLVM takes gathers for cheap and vectorized such loops (`x[j] + k[j] a` for
/// j in 0..20) along j, with gathers of stride 8: 359 `vgatherqpd` in
/// `integrate_avx512`, which ran the batch 1.5x slower than the avx2 level on an AMD
/// Zen 5 (baselines/results/perf-issue9/avx512-2026-12-24.txt). Nothing at fewer lanes:
/// there the loops were not vectorized along j, and the statement cost 3 % (it keeps
/// the compiler from merging the iterations).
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

/// A dispatch level of the batch's lane kernels (and of how the one-vehicle code is
/// compiled, [`Level::one_vehicle`]).
#[derive(
    serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord,
)]
pub enum Level {
    /// One vehicle at a time, portable code (every architecture).
    Scalar,
    /// Packs of 4 vehicles in 256-bit AVX2 registers (x86-64).
    Avx2,
    /// Packs of 8 vehicles in 512-bit AVX-512F registers (x86-64).
    Avx512,
}

/// The environment variable that forces a level: `scalar`, `avx2` or `avx512`.
pub const SIMD_ENV_VAR: &str = "UUV_GYM_SIMD";

impl Level {
    /// Every level, lowest first.
    pub const ALL: [Level; 3] = [Level::Scalar, Level::Avx2, Level::Avx512];

    /// The level's name as `UUV_GYM_SIMD` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Level::Scalar => "scalar",
            Level::Avx2 => "avx2",
            Level::Avx512 => "avx512",
        }
    }

    /// Vehicles stepped together at this level.
    pub fn lanes(self) -> usize {
        match self {
            Level::Scalar => 1,
            Level::Avx2 => 4,
            Level::Avx512 => 8,
        }
    }

    /// Parses a level name.
    pub fn parse(name: &str) -> crate::Result<Level> {
        Level::ALL
            .into_iter()
            .find(|l| l.name() == name)
            .ok_or_else(|| {
                crate::CoreError::invalid(
                    SIMD_ENV_VAR,
                    format!("{name:?}"),
                    "\"scalar\", \"avx2\", \"avx512\"",
                )
            })
    }

    /// Whether this CPU can run the level.
    pub fn supported(self) -> bool {
        match self {
            Level::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Level::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Level::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The level one-vehicle code ([`crate::simulate`], the single env) is compiled for
    /// at this level, by [`compiled_for`]: avx2 at avx2 and avx512 (the code tested on
    /// AVX2 machines), scalar at scalar. The same bits either way.
    #[inline]
    pub fn one_vehicle(self) -> Level {
        match self {
            Level::Scalar => Level::Scalar,
            Level::Avx2 | Level::Avx512 => Level::Avx2,
        }
    }

    /// The highest level this CPU supports.
    pub fn detected() -> Level {
        Level::ALL
            .into_iter()
            .rev()
            .find(|l| l.supported())
            .unwrap_or(Level::Scalar)
    }

    /// The levels this CPU supports, lowest first.
    pub fn available() -> Vec<Level> {
        Level::ALL.into_iter().filter(|l| l.supported()).collect()
    }
}

/// `f()`, compiled for `level`'s vector unit: AVX2 at avx2, AVX-512F at avx512 (each when
/// the CPU has it, checked here), portable code otherwise. `f` should be an
/// `#[inline(always)]` closure: it and everything it inlines are then compiled into a
/// function with the level's `#[target_feature]`. The same bits at every level (the
/// module documentation says why).
#[inline(always)]
pub fn compiled_for<T>(level: Level, f: impl FnOnce() -> T) -> T {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        unsafe fn avx2<T>(f: impl FnOnce() -> T) -> T {
            f()
        }
        #[target_feature(enable = "avx512f")]
        unsafe fn avx512<T>(f: impl FnOnce() -> T) -> T {
            f()
        }
        if level.supported() {
            match level {
                // SAFETY (both): the CPU has the level's feature (`supported` checks).
                Level::Avx2 => return unsafe { avx2(f) },
                Level::Avx512 => return unsafe { avx512(f) },
                Level::Scalar => {}
            }
        }
    }
    f()
}

/// The error for `name` = `value`, a level this CPU lacks.
fn unsupported(name: &str, value: &str) -> crate::CoreError {
    let have: Vec<String> = Level::available()
        .iter()
        .map(|l| format!("{:?}", l.name()))
        .collect();
    crate::CoreError::invalid(
        name,
        value,
        format!("a level this CPU supports: {}", have.join(", ")),
    )
}

/// The level in use: 0 = not yet chosen, else 1 + the index in [`Level::ALL`].
static ACTIVE: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// The level from `UUV_GYM_SIMD` when set (an error when it names no level or one this
/// CPU lacks), else the detected one.
pub fn level_from_env() -> crate::Result<Level> {
    match std::env::var(SIMD_ENV_VAR) {
        Ok(v) if !v.is_empty() => {
            let l = Level::parse(&v)?;
            if !l.supported() {
                return Err(unsupported(SIMD_ENV_VAR, &format!("{v:?}")));
            }
            Ok(l)
        }
        _ => Ok(Level::detected()),
    }
}

/// The level the batch steps with (and [`crate::simulate`] and the single env run at,
/// [`Level::one_vehicle`]): the one set by [`set_level`], else the one of
/// [`level_from_env`] (the detected level when the variable is invalid; the Python
/// module refuses to import with an invalid one).
pub fn level() -> Level {
    match ACTIVE.load(std::sync::atomic::Ordering::Relaxed) {
        0 => {
            let l = level_from_env().unwrap_or_else(|_| Level::detected());
            ACTIVE.store(1 + l as u8, std::sync::atomic::Ordering::Relaxed);
            l
        }
        i => Level::ALL[(i - 1) as usize],
    }
}

/// Forces the level of every later batch step (an error, changing nothing, when this CPU
/// lacks it).
pub fn set_level(l: Level) -> crate::Result<()> {
    if !l.supported() {
        return Err(unsupported("level", &format!("{:?}", l.name())));
    }
    ACTIVE.store(1 + l as u8, std::sync::atomic::Ordering::Relaxed);
    Ok(())
}
