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
//! ([`Level::one_vehicle`], [`compiled_for`]). Their scalar operations stay the same IEEE
//! operations in the same order; the VEX encoding only needs fewer instructions
//! (three-operand forms, no register copies, `roundsd` for `floor`).
//!
//! [`simulate`]: crate::simulate

//!
//! | file | job |
//! |---|---|
//! | `real.rs` | the [`Real`] and [`Mask`] traits and their one-lane `f64` / `bool` forms |
//! | `packed.rs` | [`Lanes<N>`] and [`LaneMask<N>`], N vehicles side by side |
//! | `level.rs` | the dispatch [`Level`], [`compiled_for`], `UUV_GYM_SIMD` and [`set_level`] |

mod level;
mod packed;
mod real;

pub use level::{compiled_for, level, level_from_env, set_level, Level, SIMD_ENV_VAR};
pub use packed::{pack_loop_fence, LaneMask, Lanes};
pub use real::{finite_probe, Mask, Real};
