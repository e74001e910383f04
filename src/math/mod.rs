//! Layer 0, numerics with no model in them: SIMD lanes behind one `Real` trait and the
//! dispatch level ([`lanes`]), deterministic transcendental kernels ([`kernels`]) and
//! length-capped boxed slices for untrusted saved states ([`bounded`]). No paper
//! equation of its own; everything above is written over [`lanes::Real`].

pub mod bounded;
pub mod kernels;
pub mod lanes;
