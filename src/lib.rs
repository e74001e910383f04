//! # uuv-gym core
//!
//! A pure-Rust implementation of the guidance-and-control method of Liu, Zhang and Zhang
//! (2024), "Trajectory Tracking Control of Unmanned Underwater Vehicle Based on Projected
//! Perpendicular Guidance Method with Disturbance Observer", J. Mar. Sci. Eng. 12(6):901,
//! following the project's numerical contract `SPEC.md` (`docs/model.md`).
//!
//! The modules are layers; each uses only the layers above it in this table (and
//! [`error`], which all share). `tests/layers.rs` fails the build's tests when a module
//! names a later layer.
//!
//! | layer | modules | paper | SPEC |
//! |---|---|---|---|
//! | [`math`] | SIMD lanes, deterministic kernels, capped slices | | |
//! | [`physics`] | parameters, Eq. 2 plant and envelope, Eq. 27 disturbances | Eqs. 2, 27 | 1, 2, 9 |
//! | [`mission`] | reference paths, the paper's cases | Sect. 5 | 3 |
//! | [`control`] | guidance, command filter, SMC/OPSMC, observer | Eqs. 3-26 | 4-7 |
//! | [`closed_loop`] | one control period (ZOH + RK4), metrics, recording | Eq. 28 | 8, 10, 11 |
//! | [`env`] | one RL episode: actions, observation, reward, termination | | 2 (envelope) |
//! | [`batch`] | many episodes in SIMD packs and threads, autoreset, caps | | |
//! | [`config`] | the typed front-end arguments, their ranges and exports | | |
//!
//! Python bindings live in `python` (feature `python`) and nowhere else.

pub mod error;

pub mod math;

pub mod physics;

pub mod mission;

pub mod control;

pub mod closed_loop;

pub mod env;

pub mod batch;

pub mod config;

#[cfg(feature = "python")]
mod python;

pub use closed_loop::{
    simulate, simulate_into, Cancel, ClosedLoop, Input, LoopConfig, Metrics, Sample, Trajectory,
};
pub use error::{CoreError, Result};
pub use mission::paper::Scenario;
pub use physics::model::Tau;
