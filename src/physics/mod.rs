//! Layer 1, the vehicle and its water: NPS AUV II coefficients and the paper's gains
//! ([`params`], SPEC Section 1), the 4-DOF plant of Eq. (2) and its validity envelope
//! ([`model`], SPEC Section 2), and the true disturbances of Eq. (27) and the randomised
//! families ([`disturbance`], SPEC Section 9).

pub mod disturbance;
pub mod model;
pub mod params;
