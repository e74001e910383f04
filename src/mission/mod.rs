//! Layer 2, what the vehicle is asked to track: reference paths with analytic
//! derivatives ([`reference`]) and the paper's Cases 1-2 with their initial state and
//! duration ([`paper`]), SPEC Section 3.

pub mod paper;
pub mod reference;
