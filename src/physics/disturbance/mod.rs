//! True environmental disturbances f(t) = (f_u, f_v, f_w, f_r) acting on the plant: the
//! paper's Eq. (27) (SPEC Section 9, "paper"), "none", and the sums of sinusoids plus a
//! piecewise-constant part that the randomised scenarios use.
//!
//! A disturbance is a sum over frequencies omega_j of a_j sin(omega_j t) + b_j cos(omega_j
//! t) per channel, plus a `bias` held constant over each control period (set between
//! periods, for steps and Gauss-Markov processes). Within a control period the sinusoids
//! are needed at the 2 n_sub + 1 distinct RK stage times t_k + m h/2; [`LaneCursor`]
//! rotates sin/cos by the precomputed half-step angle from one stage to the next (over the
//! lanes of a SIMD pack). At t_k it takes what the loop carried on from the previous
//! period's last stage (t_{k-1} + n_sub h = t_k), and evaluates sin/cos exactly only at
//! every [`ANCHOR_PERIODS`]-th sample or when nothing is carried, so most periods cost no
//! sin/cos at all. [`DistTables`] lays the lanes' frequencies and terms out once, for as
//! many periods as they stay the same.
//!
//! [`Disturbance`] is the configuration's fixed-size value (all channels of up to
//! [`MAX_FREQS`] frequencies); a closed loop holds its compact [`PreparedDisturbance`]
//! (only the frequencies in use and the nonzero terms, on the heap), which gives the same
//! values bit for bit.
//!
//! | file | job |
//! |---|---|
//! | `spec.rs` | [`Disturbance`] (Eq. 27 and the sums of sinusoids) and its compact [`PreparedDisturbance`] |
//! | `tables.rs` | [`DistTables`] and [`LaneCursor`]: the sinusoids over a pack's lanes and RK stages |
//! | `process.rs` | [`Process`]: the Gauss-Markov and step parts of the bias |

mod process;
mod spec;
mod tables;

pub use process::Process;
pub use spec::{
    Disturbance, Freq, PreparedDisturbance, Term, ANCHOR_PERIODS, MAX_FREQS, MAX_TERMS,
};
pub use tables::{DistTables, LaneCursor, MAX_LANES};

#[cfg(test)]
mod tests;
