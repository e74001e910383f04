//! Layer 3, the paper's guidance and control: projected perpendicular guidance, Eqs.
//! (3)-(7) ([`guidance`], SPEC Section 4); the reference derivatives ([`filter`], SPEC
//! Section 5); the SMC laws and OPSMC, Eqs. (10)-(24) ([`smc`], SPEC Section 6); and the
//! disturbance observer, Eqs. (25)-(26) ([`observer`], SPEC Section 7).

pub mod filter;
pub mod guidance;
pub mod observer;
pub mod smc;
