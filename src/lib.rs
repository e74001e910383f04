//! # uuv-gym core
//!
//! A pure-Rust implementation of the guidance-and-control method of Liu, Zhang and Zhang
//! (2024), "Trajectory Tracking Control of Unmanned Underwater Vehicle Based on Projected
//! Perpendicular Guidance Method with Disturbance Observer", J. Mar. Sci. Eng. 12(6):901,
//! following the project's numerical contract `SPEC.md`:
//!
//! | module | paper | SPEC |
//! |---|---|---|
//! | [`params`] | Sect. 5 gains, Eq. 23 weights | 1, 4, 6, 7 |
//! | [`model`] | Eq. 2; validity envelope | 1, 2 |
//! | [`reference`] | Sect. 5, Cases 1-2 | 3 |
//! | [`guidance`] | Eqs. 3-7 | 4 |
//! | [`filter`] | (reference derivatives) | 5 |
//! | [`control`] | Eqs. 10-24 | 6 |
//! | [`observer`] | Eqs. 25-26 | 7 |
//! | [`disturbance`] | Eq. 27 | 9 |
//! | [`sim`] | Eq. 28; ZOH + RK4; run end | 2, 8, 10, 11 |
//! | [`env`] | RL episode on top of the above | 2 (envelope) |
//! | [`vec_env`] | many episodes, threads, autoreset, SIMD packs | |
//! | [`lanes`] | `f64` and SIMD lanes behind one trait; dispatch level | |
//! | [`kernels`] | deterministic sin/cos, atan2, asin, tanh, exp, ln, pow, hypot | |
//! | [`pool`] | recording buffers reused between runs | 11 |
//!
//! Python bindings live in `python` (feature `python`) and nowhere else.

pub mod bounded;
pub mod config;
pub mod control;
pub mod disturbance;
pub mod env;
pub mod error;
pub mod filter;
pub mod guidance;
pub mod kernels;
pub mod lanes;
pub mod model;
pub mod observer;
pub mod params;
pub mod pool;
pub mod reference;
pub mod sim;
pub mod vec_env;

#[cfg(feature = "python")]
mod python;

pub use error::{CoreError, Result};
pub use model::Tau;
pub use sim::{
    simulate, simulate_into, ClosedLoop, Input, LoopConfig, Metrics, Sample, Scenario, Trajectory,
};
