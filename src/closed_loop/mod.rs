//! The closed loop of one vehicle (SPEC Sections 8, 10, 11): at each control sample
//! t_k = k dt it reads the state, runs guidance (Eqs. 3-7), the reference derivatives
//! (SPEC Section 5), the SMC laws (Eqs. 10-20) with the observer estimate (Eq. 25),
//! the input optimisation (Eq. 23) and optional saturation; then it integrates plant
//! (Eq. 2), observer (Eq. 25) and command filters as one ODE over [t_k, t_k + dt] with
//! n_sub classical RK4 steps under zero-order hold, the disturbance (Eq. 27) evaluated at
//! each stage's own time. Metrics follow Eq. (28) as SPEC Section 10 fixes it. A run
//! ends, flagged diverged, at the first sample outside the validity envelope of SPEC
//! Section 2 (revision 2, [`crate::physics::model::in_envelope`]) or with a non-finite input, and
//! the state at t_final is checked too (SPEC Sections 2, 11).
//!
//! The augmented state is stored as a fixed-size nalgebra vector ([`AugmentedState`]).
//! The controller's evaluation ([`evaluate_pack`]) and the period's integration
//! ([`integrate_pack`]) are written once over [`Real`], so they step one loop (`f64`) or a
//! pack of 4 or 8 side by side in SIMD lanes ([`Pack`]) with the same operations in every
//! lane: [`simulate`], the env and the batch's every dispatch level give the same bits.
//! What a pack's loops hold fixed from period to period (plant coefficients, observer
//! gains, disturbance tables) is laid out over the lanes once per decision ([`PackFixed`]).
//!
//! [`ClosedLoop`] steps one control period without allocating, so the RL environments
//! and the batch step many of them with the same code as [`simulate`]. It is compact: the
//! nominal vehicle is one shared static ([`crate::physics::model::NOMINAL`]), and the path and the
//! disturbance are held in compact forms ([`Track`], [`PreparedDisturbance`]) whose heap
//! parts, allocated once when the loop is built, hold only what is in use.

pub mod cancel;
pub mod evaluate;
pub mod integrate;
pub mod loop_config;
pub mod pack;
pub mod pool;
pub mod recording;
pub mod vehicle;

pub use cancel::*;
pub use evaluate::*;
pub use integrate::*;
pub use loop_config::*;
pub use pack::*;
pub use recording::*;
pub use vehicle::*;
