//! `reset(options=...)` ([`ResetOptions`]) and the per-episode plan it becomes.

use serde::{Deserialize, Serialize};

use crate::env::scenario::min_horizontal_speed;
use crate::env::{
    Choice, DisturbanceFamily, EpisodeDisturbance, FamilySet, PathFamily, PerturbationChoice,
    ResetPlan,
};
use crate::error::{fmt_num, CoreError, Result};
use crate::mission::reference::{Path, MAX_SEGMENTS};
use crate::physics::disturbance::{Disturbance, MAX_FREQS};

use super::names::EnvScenario;
use super::ranges::{arr, check, check_all, fmt_list};
use super::specs::{
    DisturbanceSpec, FourierSpec, GaussMarkovSpec, HelixSpec, PaperSpec, PathSpec, PolylineSpec,
    SinusoidSpec, StepsSpec,
};
use super::values::{deltas_from, initial_state, PerturbationArg, Pick};

/// `reset(options=...)`. `reset_mask` is the vector env's (declared here so messages list
/// it; [`ResetOptions::plan`] ignores it).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ResetOptions {
    /// Scenario override.
    pub scenario: Option<EnvScenario>,
    /// Path families or a fixed path.
    pub path: Option<Pick<PathFamily, PathSpec>>,
    /// Disturbance families or a fixed disturbance.
    pub disturbance: Option<Pick<DisturbanceFamily, DisturbanceSpec>>,
    /// Maximum p or fixed deltas.
    pub perturbation: Option<PerturbationArg>,
    /// Initial state x, y, z, psi, u, v, w, r.
    pub initial_state: Option<Vec<f64>>,
    /// Front end (vector env): which envs to reset.
    pub reset_mask: Option<Vec<bool>>,
}

impl PathSpec {
    /// The validated path (`at` prefixes the field names, e.g. "path").
    pub fn path(&self, at: &str) -> Result<Path> {
        let f = |k: &str, key: &str, x: f64| check(&format!("{at}.{k}"), key, x);
        let p = match self {
            PathSpec::PaperLine(_) => Path::PaperLine,
            PathSpec::PaperCurve(_) => Path::PaperCurve,
            PathSpec::Polyline(PolylineSpec { waypoints, speeds }) => {
                let name = format!("{at}.waypoints");
                if !(2..=MAX_SEGMENTS + 1).contains(&waypoints.len()) {
                    return Err(CoreError::invalid(
                        &name,
                        format!("{} points", waypoints.len()),
                        format!("2 to {} points [x, y, z]", MAX_SEGMENTS + 1),
                    ));
                }
                let mut wp = Vec::with_capacity(waypoints.len());
                for (i, w) in waypoints.iter().enumerate() {
                    check_all(&format!("{name}[{i}]"), "path.waypoints", w, Some(3))?;
                    wp.push(arr::<3>(w));
                }
                let n = wp.len() - 1;
                let sp = if speeds.0.len() == 1 {
                    vec![speeds.0[0]; n]
                } else {
                    speeds.0.clone()
                };
                check_all(&format!("{at}.speeds"), "path.speeds", &sp, Some(n))?;
                Path::polyline_through(&wp, &sp).ok_or_else(|| {
                    CoreError::invalid(&name, "repeated points", "consecutive points distinct")
                })?
            }
            PathSpec::Sinusoid(SinusoidSpec {
                p0,
                chi,
                speed,
                amp,
                omega,
                phase,
                amp_z,
                omega_z,
            }) => {
                check_all(&format!("{at}.p0"), "path.p0", p0, Some(3))?;
                Path::Sinusoid {
                    p0: arr(p0),
                    chi: f("chi", "path.angle", *chi)?,
                    speed: f("speed", "path.speed", *speed)?,
                    amp: f("amp", "path.amp", *amp)?,
                    omega: f("omega", "path.omega", *omega)?,
                    phase: f("phase", "path.angle", *phase)?,
                    amp_z: f("amp_z", "path.amp_z", *amp_z)?,
                    omega_z: f("omega_z", "path.omega_z", *omega_z)?,
                }
            }
            PathSpec::Helix(HelixSpec {
                cx,
                cy,
                radius,
                omega,
                phase,
                z0,
                climb,
            }) => {
                let radius = f("radius", "path.radius", *radius)?;
                let omega = f("omega", "path.omega", *omega)?;
                let v = radius * omega.abs();
                if !(0.01..=25.0).contains(&v) {
                    return Err(CoreError::invalid(
                        format!("{at}.omega"),
                        format!("{} (radius * |omega| = {} m/s)", fmt_num(omega), fmt_num(v)),
                        "radius * |omega| in [0.01, 25] m/s",
                    ));
                }
                Path::Helix {
                    cx: f("cx", "path.centre", *cx)?,
                    cy: f("cy", "path.centre", *cy)?,
                    radius,
                    omega,
                    phase: f("phase", "path.angle", *phase)?,
                    z0: f("z0", "path.centre", *z0)?,
                    climb: f("climb", "path.climb", *climb)?,
                }
            }
        };
        // PPG divides by the horizontal speed: it must never vanish.
        if min_horizontal_speed(&p).partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return Err(CoreError::invalid(
                at,
                "a path whose horizontal speed vanishes",
                "polyline segments with horizontal movement, sinusoid speed > |amp * omega|",
            ));
        }
        Ok(p)
    }
}

impl DisturbanceSpec {
    /// The validated disturbance (`at` prefixes the field names).
    pub fn disturbance(&self, at: &str) -> Result<EpisodeDisturbance> {
        let mut d = EpisodeDisturbance::default();
        let n = |k: &str| format!("{at}.{k}");
        match self {
            DisturbanceSpec::None(_) => {}
            DisturbanceSpec::Paper(PaperSpec { scale, phases }) => {
                let scale = check(&n("scale"), "disturbance.scale", *scale)?;
                let mut ph = [[0.0; 2]; 4];
                if let Some(p) = phases {
                    check_all(&n("phases"), "disturbance.phases", p, Some(8))?;
                    for (ch, pair) in ph.iter_mut().enumerate() {
                        *pair = [p[2 * ch], p[2 * ch + 1]];
                    }
                }
                d.sines = Disturbance::paper_with_phases(scale, ph);
            }
            DisturbanceSpec::Fourier(FourierSpec { terms }) => {
                for (i, t) in terms.iter().enumerate() {
                    let name = format!("{}[{i}]", n("terms"));
                    let ok = t.len() == 4 && t[0] == t[0].trunc() && (0.0..4.0).contains(&t[0]);
                    if !ok {
                        return Err(CoreError::invalid(
                            &name,
                            fmt_list(t),
                            "[channel 0-3 (u, v, w, r), omega, a, b]",
                        ));
                    }
                    check(&format!("{name}[1]"), "disturbance.omega", t[1])?;
                    check_all(&name, "disturbance.ab", &t[2..], None)?;
                    if !d.sines.add_term(t[0] as usize, t[1], t[2], t[3]) {
                        return Err(CoreError::invalid(
                            &name,
                            fmt_list(t),
                            format!("at most {MAX_FREQS} distinct frequencies"),
                        ));
                    }
                }
            }
            DisturbanceSpec::GaussMarkov(GaussMarkovSpec { sigma, tau }) => {
                check_all(&n("sigma"), "disturbance.sigma", sigma, Some(4))?;
                check_all(&n("tau"), "disturbance.tau", tau, Some(4))?;
                d.process.gm_sigma = arr(sigma);
                d.process.gm_tau = arr(tau);
            }
            DisturbanceSpec::Steps(StepsSpec {
                amplitude,
                mean_interval,
            }) => {
                check_all(&n("amplitude"), "disturbance.amplitude", amplitude, Some(4))?;
                d.process.step_amp = arr(amplitude);
                d.process.step_interval = check(
                    &n("mean_interval"),
                    "disturbance.mean_interval",
                    *mean_interval,
                )?;
            }
        }
        Ok(d)
    }
}

pub(super) fn perturbation_choice(name: &str, p: &PerturbationArg) -> Result<PerturbationChoice> {
    Ok(match p {
        PerturbationArg::Max(x) => PerturbationChoice::Max(check(name, "perturbation", *x)?),
        PerturbationArg::Deltas(m) => PerturbationChoice::Fixed(deltas_from(name, m)?),
    })
}

impl ResetOptions {
    /// Checks every value.
    pub fn validate(&self) -> Result<()> {
        self.plan().map(|_| ())
    }

    /// The validated reset plan.
    pub fn plan(&self) -> Result<ResetPlan> {
        Ok(ResetPlan {
            scenario: self.scenario.map(|s| s.value()),
            path: match &self.path {
                None => None,
                Some(Pick::Families(v)) => Some(Choice::Families(FamilySet::from_list(v))),
                Some(Pick::Spec(s)) => Some(Choice::Fixed(s.path("path")?)),
            },
            disturbance: match &self.disturbance {
                None => None,
                Some(Pick::Families(v)) => Some(Choice::Families(FamilySet::from_list(v))),
                Some(Pick::Spec(s)) => Some(Choice::Fixed(s.disturbance("disturbance")?)),
            },
            perturbation: match &self.perturbation {
                None => None,
                Some(p) => Some(perturbation_choice("perturbation", p)?),
            },
            initial_state: match &self.initial_state {
                None => None,
                Some(s) => Some(initial_state("initial_state", s)?),
            },
        })
    }
}
