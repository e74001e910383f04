//! The arguments of `simulate` ([`SimulateArgs`]) and their conversion into a validated
//! [`LoopConfig`] run (SPEC Sections 8, 11).

use std::collections::BTreeMap;

use crate::batch::limits::*;
use crate::closed_loop::LoopConfig;
use crate::control::filter::DerivativeMode;
use crate::control::guidance::GuidanceLaw;
use crate::control::observer::ObserverGainMode;
use crate::control::smc::ControllerKind;
use crate::error::{fmt_num, CoreError, Result};
use crate::mission::paper::Scenario;
use crate::mission::paper::PAPER_DURATION;
use crate::physics::params::DEFAULT_OPSMC_WEIGHTS;

use super::declare::with_loop_options;
use super::names::SimDisturbance;
use super::ranges::check;
use super::values::{deltas_from, gains_from, initial_state, n_sub, opsmc, tau_limits};

with_loop_options! {
    /// The arguments of `simulate`.
    #[rustfmt::skip]
    pub struct SimulateArgs {[
        scenario: Scenario = Scenario::PaperLine;
            "str", "paper scenario: \"paper-line\" or \"paper-curve\"";
        controller: ControllerKind = ControllerKind::OpsmcDo;
            "str", "\"opsmc_do\", \"smc_do\" or \"smc\"";
        t_final: Option<f64> = None;
            "float or None", "run length [s] (None: the paper's 3000 s)";
    ][
        perturbation: Option<BTreeMap<String, f64>> = None;
            "dict or None", "relative plant deltas by coefficient name (None: nominal)";
        disturbance: SimDisturbance = SimDisturbance::Paper;
            "str", "true disturbance: \"paper\" (Eq. 27) or \"none\"";
        initial_state: Option<Vec<f64>> = None;
            "8 floats or None", "x, y, z, psi, u, v, w, r (None: the paper's)";
        record: bool = true;
            "bool", "record the arrays (else metrics only)";
    ]}
}

impl SimulateArgs {
    /// Checks every value and the recorded-sample cap.
    pub fn validate(&self) -> Result<()> {
        self.loop_config().map(|_| ())
    }

    /// The validated run: loop configuration, t_final [s] and whether to record.
    pub fn loop_config(&self) -> Result<(LoopConfig, f64, bool)> {
        let sc = self.scenario;
        let mut c = LoopConfig::paper(sc, self.controller);
        c.dt = check("dt", "dt", self.dt)?;
        let t_final = check("t_final", "t_final", self.t_final.unwrap_or(PAPER_DURATION))?;
        let k = (t_final / c.dt).round();
        let cap = if self.record {
            MAX_RECORDED_SAMPLES
        } else {
            MAX_SAMPLES
        };
        if !(k >= 1.0 && k <= cap as f64) {
            return Err(CoreError::invalid(
                "t_final",
                format!(
                    "{} with dt = {} ({} samples{})",
                    fmt_num(t_final),
                    fmt_num(c.dt),
                    fmt_num(k),
                    if self.record {
                        format!(
                            ", about {} recorded",
                            fmt_bytes(k * BYTES_PER_SAMPLE as f64)
                        )
                    } else {
                        String::new()
                    }
                ),
                format!(
                    "1 to {cap} samples t_final / dt{}",
                    if self.record {
                        format!(
                            " when recorded (about {}); record=False allows {MAX_SAMPLES}",
                            fmt_bytes(cap as f64 * BYTES_PER_SAMPLE as f64)
                        )
                    } else {
                        String::new()
                    }
                ),
            ));
        }
        c.n_sub = n_sub("n_sub", self.n_sub)?;
        c.guidance = self.guidance;
        c.derivative = self.derivative;
        c.observer_gains = self.observer_gains;
        c.gains = gains_from("gains", &self.gains)?;
        c.opsmc_weights = opsmc("opsmc_weights", &self.opsmc_weights)?;
        c.tau_limits = tau_limits("tau_limits", &self.tau_limits)?;
        if let Some(p) = &self.perturbation {
            c.perturbation = deltas_from("perturbation", p)?;
        }
        c.disturbance = self.disturbance.value();
        if let Some(s) = &self.initial_state {
            c.initial_state = initial_state("initial_state", s)?;
        }
        c.validate()?;
        Ok((c, t_final, self.record))
    }
}
