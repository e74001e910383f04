//! What defines a closed-loop run (SPEC Sections 4-9 defaults): the augmented state's
//! layout (plant, observer, command filters; SPEC Section 8) and [`LoopConfig`], whose
//! `Default` is the paper's Case 1 with OPSMC+DO.

use crate::control::filter::DerivativeMode;
use crate::control::guidance::GuidanceLaw;
use crate::control::observer::ObserverGainMode;
use crate::control::smc::ControllerKind;
use crate::error::{check_positive, CoreError, Result};

use crate::mission::paper::{Scenario, PAPER_INITIAL_STATE};
use crate::mission::reference::Path;
use crate::physics::disturbance::Disturbance;
use crate::physics::params::{
    check_opsmc_weights, check_tau_limits, Gains, Perturbation, DEFAULT_OPSMC_WEIGHTS,
};
use nalgebra::SVector;

/// Length of the augmented state: plant (8), observer (8), command filters (4).
pub const N_AUG: usize = 20;
/// Offset of the observer states in the augmented state.
pub const OBS: usize = 8;
/// Offset of the filter states (psi_f, psi_f', u_f, u_f').
pub const FIL: usize = 16;

/// The augmented state integrated as one ODE (SPEC Section 8): plant
/// (x, y, z, psi, u, v, w, r), observer (uhat, vhat, what, rhat, fhat_u, fhat_v, fhat_w,
/// fhat_r) from [`OBS`], command filters (psi_f, psi_f', u_f, u_f') from [`FIL`].
pub type AugmentedState = SVector<f64, N_AUG>;

/// Everything that defines a closed-loop run. `Default` is the paper's Case 1 with
/// OPSMC+DO and every SPEC default.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    /// Reference path.
    pub path: Path,
    /// Controller.
    pub controller: ControllerKind,
    /// Control period dt [s] (0.1).
    pub dt: f64,
    /// RK4 steps per control period (2).
    pub n_sub: u32,
    /// Guidance law ("ppg").
    pub guidance: GuidanceLaw,
    /// Reference derivatives ("filter").
    pub derivative: DerivativeMode,
    /// Observer disturbance-gain scaling ("default").
    pub observer_gains: ObserverGainMode,
    /// Guidance, controller and observer gains (paper).
    pub gains: Gains,
    /// OPSMC weights (w1, w2, w3).
    pub opsmc_weights: [f64; 3],
    /// Actuator limits [tau_u_max [N], tau_r_max [N m], tau_w_max [N]] (the order of
    /// [`Tau::to_array`]), none by default.
    pub tau_limits: Option<[f64; 3]>,
    /// Plant-only coefficient perturbation (none).
    pub perturbation: Perturbation,
    /// True disturbance ("paper").
    pub disturbance: Disturbance,
    /// Initial plant state x, y, z, psi, u, v, w, r.
    pub initial_state: [f64; 8],
}

impl Default for LoopConfig {
    fn default() -> Self {
        LoopConfig {
            path: Path::PaperLine,
            controller: ControllerKind::OpsmcDo,
            dt: 0.1,
            n_sub: 2,
            guidance: GuidanceLaw::Ppg,
            derivative: DerivativeMode::Filter,
            observer_gains: ObserverGainMode::Default,
            gains: Gains::paper(),
            opsmc_weights: DEFAULT_OPSMC_WEIGHTS,
            tau_limits: None,
            perturbation: Perturbation::none(),
            disturbance: Disturbance::paper(1.0),
            initial_state: PAPER_INITIAL_STATE,
        }
    }
}

impl LoopConfig {
    /// The paper configuration of a scenario with a controller.
    pub fn paper(scenario: Scenario, controller: ControllerKind) -> Self {
        LoopConfig {
            path: scenario.path(),
            controller,
            ..LoopConfig::default()
        }
    }

    /// Validates the numeric fields.
    pub fn validate(&self) -> Result<()> {
        check_positive("dt", self.dt)?;
        if self.n_sub < 1 {
            return Err(CoreError::invalid("n_sub", self.n_sub, "an integer >= 1"));
        }
        check_opsmc_weights(self.opsmc_weights)?;
        if let Some(l) = self.tau_limits {
            check_tau_limits(l)?;
        }
        if self.initial_state.iter().any(|v| !v.is_finite()) {
            return Err(CoreError::invalid(
                "initial_state",
                format!("{:?}", self.initial_state),
                "8 finite numbers x, y, z, psi, u, v, w, r",
            ));
        }
        for (name, d) in self.perturbation.iter() {
            if !(d.is_finite() && d > -1.0) {
                return Err(CoreError::invalid(
                    format!("perturbation[{name:?}]"),
                    d,
                    "a finite relative delta greater than -1",
                ));
            }
        }
        if self.disturbance.bias.iter().any(|b| !b.is_finite()) {
            return Err(CoreError::invalid(
                "disturbance.bias",
                format!("{:?}", self.disturbance.bias),
                "4 finite numbers",
            ));
        }
        for (name, v) in self.gains.iter() {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CoreError::invalid(
                    format!("gains[{name:?}]"),
                    v,
                    "a finite number >= 0",
                ));
            }
        }
        Ok(())
    }
}
