//! The lane widths the closed loop runs at (no paper equation): [`Pack`] binds
//! [`evaluate_pack`] and [`integrate_pack`] to `f64` (one loop) and to the SIMD lanes of
//! 4 and 8 loops, each compiled for its dispatch level.

use crate::control::guidance::AngleCache;
use crate::math::lanes::{Lanes, Real};

use super::evaluate::evaluate_pack;
use super::integrate::{integrate_pack, Hold, PackFixed};
use super::vehicle::{ClosedLoop, Evaluation};

/// The closed loop's two per-period computations over packs of `L` loops, each compiled
/// for the vector unit of its lane width: `f64` (one loop, portable code), `Lanes<4>`
/// (AVX2 when the CPU has it) and `Lanes<8>` (AVX-512F when the CPU has it); without the
/// feature the same generic code runs portably, with the same bits. The batch's dispatch
/// level picks the lane width (see [`crate::math::lanes::level`]).
pub trait Pack<const L: usize>: Real {
    /// [`integrate_pack`] in these lanes.
    fn integrate(
        loops: &mut [Option<&mut ClosedLoop>; L],
        holds: &[Hold],
        f0: &mut [[f64; 4]],
        fixed: &mut PackFixed<Self>,
    );
    /// [`evaluate_pack`] in these lanes.
    fn evaluate(
        loops: &[Option<&ClosedLoop>; L],
        out: &mut [Option<&mut Evaluation>; L],
        only_finite: bool,
        angles: &mut AngleCache<Self>,
    ) -> [bool; L];
}

impl Pack<1> for f64 {
    #[inline(always)]
    fn integrate(
        loops: &mut [Option<&mut ClosedLoop>; 1],
        holds: &[Hold],
        f0: &mut [[f64; 4]],
        fixed: &mut PackFixed<f64>,
    ) {
        integrate_pack::<f64, 1>(loops, holds, f0, fixed)
    }
    #[inline(always)]
    fn evaluate(
        loops: &[Option<&ClosedLoop>; 1],
        out: &mut [Option<&mut Evaluation>; 1],
        only_finite: bool,
        angles: &mut AngleCache<f64>,
    ) -> [bool; 1] {
        evaluate_pack::<f64, 1>(loops, out, only_finite, angles)
    }
}

/// Implements [`Pack`] for `Lanes<$n>` with functions compiled for `$feature`.
macro_rules! simd_pack {
    ($n:literal, $feature:tt, $int:ident, $eval:ident) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $feature)]
        unsafe fn $int(
            loops: &mut [Option<&mut ClosedLoop>; $n],
            holds: &[Hold],
            f0: &mut [[f64; 4]],
            fixed: &mut PackFixed<Lanes<$n>>,
        ) {
            integrate_pack::<Lanes<$n>, $n>(loops, holds, f0, fixed)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $feature)]
        unsafe fn $eval(
            loops: &[Option<&ClosedLoop>; $n],
            out: &mut [Option<&mut Evaluation>; $n],
            only_finite: bool,
            angles: &mut AngleCache<Lanes<$n>>,
        ) -> [bool; $n] {
            evaluate_pack::<Lanes<$n>, $n>(loops, out, only_finite, angles)
        }

        impl Pack<$n> for Lanes<$n> {
            #[inline]
            fn integrate(
                loops: &mut [Option<&mut ClosedLoop>; $n],
                holds: &[Hold],
                f0: &mut [[f64; 4]],
                fixed: &mut PackFixed<Self>,
            ) {
                #[cfg(target_arch = "x86_64")]
                if std::arch::is_x86_feature_detected!($feature) {
                    // SAFETY: the CPU has the feature the function is compiled for.
                    return unsafe { $int(loops, holds, f0, fixed) };
                }
                integrate_pack::<Lanes<$n>, $n>(loops, holds, f0, fixed)
            }
            #[inline]
            fn evaluate(
                loops: &[Option<&ClosedLoop>; $n],
                out: &mut [Option<&mut Evaluation>; $n],
                only_finite: bool,
                angles: &mut AngleCache<Self>,
            ) -> [bool; $n] {
                #[cfg(target_arch = "x86_64")]
                if std::arch::is_x86_feature_detected!($feature) {
                    // SAFETY: as above.
                    return unsafe { $eval(loops, out, only_finite, angles) };
                }
                evaluate_pack::<Lanes<$n>, $n>(loops, out, only_finite, angles)
            }
        }
    };
}
simd_pack!(4, "avx2", integrate_avx2, evaluate_avx2);
simd_pack!(8, "avx512f", integrate_avx512, evaluate_avx512);
