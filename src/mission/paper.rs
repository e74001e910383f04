//! The paper's two cases (SPEC Section 3; the paper's Section 5): their reference
//! paths, their common initial state and duration.

use super::reference::Path;

/// The paper's initial plant state for both cases (SPEC Section 3), in the order
/// x, y, z, psi, u, v, w, r.
pub const PAPER_INITIAL_STATE: [f64; 8] = [50.0, 200.0, 0.0, 0.0, 7.0, 0.0, 0.0, 0.0];

/// Duration of the paper scenarios [s] (SPEC Section 3).
pub const PAPER_DURATION: f64 = 3000.0;

/// A named paper scenario (SPEC Section 3): "paper-line" | "paper-curve".
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Scenario {
    /// Case 1.
    PaperLine,
    /// Case 2.
    PaperCurve,
}

impl Scenario {
    /// The scenario's reference path.
    pub fn path(&self) -> Path {
        match self {
            Scenario::PaperLine => Path::PaperLine,
            Scenario::PaperCurve => Path::PaperCurve,
        }
    }

    /// The scenario's duration [s]: [`PAPER_DURATION`] for both (SPEC
    /// Section 3).
    pub fn t_final(&self) -> f64 {
        PAPER_DURATION
    }
}
