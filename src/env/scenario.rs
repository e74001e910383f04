//! Scenario sampling: the path and disturbance families (enums) of randomised episodes,
//! what a reset fixes ([`ResetPlan`]) and the draws. Family sets keep the families in
//! declaration order, so a draw picks the j-th member of that order (the draws, and so
//! the episodes of a seed, depend on it).

// Channel loops index several per-channel arrays at once.
#![allow(clippy::needless_range_loop)]

use crate::math::kernels;
use rand::Rng;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::mission::reference::{Path, MAX_SEGMENTS};
use crate::physics::disturbance::{Disturbance, Process};
use crate::physics::params::Perturbation;

/// Paper amplitudes of Eq. (27) per channel (u, v, w, r) [N, N, N, N m]; the scale of
/// the randomised disturbances.
pub const PAPER_AMPLITUDE: [f64; 4] = [4e3, 1e3, 2e3, 3e3];

/// A family of randomised scenarios (a path or a disturbance family).
pub trait Family: Copy + PartialEq + 'static {
    /// Every family, in declaration order.
    const ALL: &'static [Self];
    /// The family's name as the user spells it.
    fn name(self) -> &'static str;
}

macro_rules! families {
    ($(#[$m:meta])* $ty:ident { $($(#[$vm:meta])* $v:ident = $s:literal),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
        #[serde(rename_all = "kebab-case")]
        pub enum $ty { $($(#[$vm])* $v),+ }
        impl Family for $ty {
            const ALL: &'static [Self] = &[$($ty::$v),+];
            fn name(self) -> &'static str {
                match self { $($ty::$v => $s),+ }
            }
        }
    };
}

families!(
    /// Path families.
    PathFamily {
        /// The paper's Case 1.
        PaperLine = "paper-line",
        /// The paper's Case 2.
        PaperCurve = "paper-curve",
        /// 3 to 6 random straight segments.
        Polyline = "polyline",
        /// A random sinusoid.
        Sinusoid = "sinusoid",
        /// A random helix.
        Helix = "helix",
    }
);

families!(
    /// Disturbance families.
    DisturbanceFamily {
        /// Eq. (27) with random phases.
        Paper = "paper",
        /// 1 to 3 random sinusoids per channel.
        Fourier = "fourier",
        /// A first-order Gauss-Markov process per channel.
        GaussMarkov = "gauss-markov",
        /// Random steps at Poisson times.
        Steps = "steps",
        /// No disturbance.
        None = "none",
        /// Half-amplitude paper + Gauss-Markov + steps.
        Mixture = "mixture",
    }
);

/// A non-empty set of families, in declaration order (a `Copy` value).
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct FamilySet<F> {
    members: [Option<F>; 8],
    len: usize,
}

impl<F: Family> FamilySet<F> {
    /// Every family ("mix").
    pub fn all() -> Self {
        Self::from_list(F::ALL)
    }

    /// The families in `list` (duplicates ignored); `None` when empty.
    pub fn from_list(list: &[F]) -> Self {
        let mut s = FamilySet {
            members: [None; 8],
            len: 0,
        };
        for f in F::ALL.iter().filter(|f| list.contains(f)) {
            s.members[s.len] = Some(*f);
            s.len += 1;
        }
        s
    }

    /// The members, in declaration order.
    pub fn iter(&self) -> impl Iterator<Item = F> + '_ {
        self.members.iter().take(self.len).flatten().copied()
    }

    /// Number of members.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the set is empty (never for a validated configuration).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Whether every family is a member.
    pub fn is_all(&self) -> bool {
        self.len == F::ALL.len()
    }

    /// Draws one member uniformly.
    pub fn pick(&self, rng: &mut Xoshiro256PlusPlus) -> F {
        let j = rng.random_range(0..self.len.max(1));
        // `get`: a corrupted loaded state (len > 8) must not panic.
        self.members
            .get(j.min(self.len.saturating_sub(1)))
            .copied()
            .flatten()
            .unwrap_or(F::ALL[0])
    }
}

/// A disturbance for one episode: sinusoids plus processes.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct EpisodeDisturbance {
    /// Sinusoidal part.
    pub sines: Disturbance,
    /// Piecewise-constant part.
    pub process: Process,
}

/// Either families to draw from or a fixed value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Choice<F, T> {
    /// Draw from these families.
    Families(FamilySet<F>),
    /// Use this.
    Fixed(T),
}

/// A perturbation option.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PerturbationChoice {
    /// Draw every delta in [-p, p].
    Max(f64),
    /// These deltas.
    Fixed(Perturbation),
}

/// What a reset fixes for one episode (the rest is drawn); built from the typed
/// [`crate::config::ResetOptions`] by [`crate::config::ResetOptions::plan`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ResetPlan {
    /// Scenario override.
    pub scenario: Option<super::ScenarioKind>,
    /// Path: families or a fixed path.
    pub path: Option<Choice<PathFamily, Path>>,
    /// Disturbance: families or a fixed disturbance.
    pub disturbance: Option<Choice<DisturbanceFamily, EpisodeDisturbance>>,
    /// Perturbation: a maximum p or fixed deltas.
    pub perturbation: Option<PerturbationChoice>,
    /// Initial plant state.
    pub initial_state: Option<[f64; 8]>,
}

/// Uniform in [lo, hi) (lo when the range is empty).
pub fn uniform(rng: &mut Xoshiro256PlusPlus, lo: f64, hi: f64) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

/// Draws a path of family `f`.
pub fn draw_path(f: PathFamily, rng: &mut Xoshiro256PlusPlus) -> Path {
    use std::f64::consts::{PI, TAU};
    match f {
        PathFamily::PaperLine => Path::PaperLine,
        PathFamily::PaperCurve => Path::PaperCurve,
        PathFamily::Polyline => {
            let n = rng.random_range(3..=6usize);
            let mut wp = [[0.0; 3]; MAX_SEGMENTS + 1];
            let mut speeds = [0.0; MAX_SEGMENTS];
            let mut chi = uniform(rng, -PI, PI);
            wp[0] = [0.0, 0.0, uniform(rng, 10.0, 40.0)];
            for j in 0..n {
                if j > 0 {
                    chi += uniform(rng, -PI / 3.0, PI / 3.0);
                }
                let len = uniform(rng, 400.0, 1500.0);
                let z = (wp[j][2] + uniform(rng, -15.0, 15.0)).clamp(5.0, 80.0);
                wp[j + 1] = [
                    wp[j][0] + len * kernels::cos(chi),
                    wp[j][1] + len * kernels::sin(chi),
                    z,
                ];
                speeds[j] = uniform(rng, 3.0, 6.0);
            }
            Path::polyline_through(&wp[..=n], &speeds[..n]).unwrap_or(Path::PaperLine)
        }
        PathFamily::Sinusoid => {
            let speed = uniform(rng, 3.0, 6.0);
            let omega = uniform(rng, 0.003, 0.015);
            // Keep the lateral speed amplitude below 60 % of the mean speed.
            let amp = uniform(rng, 20.0, 300.0).min(0.6 * speed / omega);
            Path::Sinusoid {
                p0: [0.0, 0.0, uniform(rng, 10.0, 40.0)],
                chi: uniform(rng, -PI, PI),
                speed,
                amp,
                omega,
                phase: uniform(rng, 0.0, TAU),
                amp_z: uniform(rng, 0.0, 10.0),
                omega_z: uniform(rng, 0.002, 0.01),
            }
        }
        PathFamily::Helix => {
            let speed = uniform(rng, 3.0, 6.0);
            let radius = uniform(rng, 300.0, 1200.0);
            let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
            Path::Helix {
                cx: 0.0,
                cy: 0.0,
                radius,
                omega: sign * speed / radius,
                phase: uniform(rng, 0.0, TAU),
                z0: uniform(rng, 10.0, 40.0),
                climb: uniform(rng, -0.05, 0.05),
            }
        }
    }
}

/// Draws a disturbance of family `f` with amplitude scale `s` relative to the paper's.
pub fn draw_disturbance(
    f: DisturbanceFamily,
    s: f64,
    rng: &mut Xoshiro256PlusPlus,
) -> EpisodeDisturbance {
    use std::f64::consts::TAU;
    let mut d = EpisodeDisturbance::default();
    let paper = |rng: &mut Xoshiro256PlusPlus, s: f64| {
        let mut ph = [[0.0; 2]; 4];
        for p in ph.iter_mut() {
            *p = [uniform(rng, 0.0, TAU), uniform(rng, 0.0, TAU)];
        }
        Disturbance::paper_with_phases(s, ph)
    };
    let gm = |rng: &mut Xoshiro256PlusPlus, s: f64, p: &mut Process| {
        for ch in 0..4 {
            p.gm_sigma[ch] = s * PAPER_AMPLITUDE[ch];
            p.gm_tau[ch] = uniform(rng, 20.0, 200.0);
        }
    };
    let steps = |rng: &mut Xoshiro256PlusPlus, s: f64, p: &mut Process| {
        for ch in 0..4 {
            p.step_amp[ch] = 2.0 * s * PAPER_AMPLITUDE[ch];
        }
        p.step_interval = uniform(rng, 30.0, 150.0);
    };
    match f {
        DisturbanceFamily::Paper => d.sines = paper(rng, s),
        DisturbanceFamily::Fourier => {
            for (ch, amp0) in PAPER_AMPLITUDE.iter().enumerate() {
                let n = rng.random_range(1..=3usize);
                for _ in 0..n {
                    let omega = uniform(rng, 0.005, 0.1);
                    let amp = s * amp0 * uniform(rng, 0.25, 1.0) * 2.0 / n as f64;
                    let ph = uniform(rng, 0.0, TAU);
                    d.sines
                        .add_term(ch, omega, amp * kernels::cos(ph), amp * kernels::sin(ph));
                }
            }
        }
        DisturbanceFamily::GaussMarkov => gm(rng, s, &mut d.process),
        DisturbanceFamily::Steps => steps(rng, s, &mut d.process),
        DisturbanceFamily::None => {}
        DisturbanceFamily::Mixture => {
            d.sines = paper(rng, 0.5 * s);
            gm(rng, 0.5 * s, &mut d.process);
            steps(rng, 0.5 * s, &mut d.process);
        }
    }
    d
}

/// Draws every delta uniformly in [-p, p].
pub fn draw_perturbation(p: f64, rng: &mut Xoshiro256PlusPlus) -> Perturbation {
    let mut out = Perturbation::none();
    if p > 0.0 {
        // In the order of COEFFICIENT_NAMES; p < 1 is validated, so every set succeeds.
        for name in crate::physics::params::COEFFICIENT_NAMES {
            let _ = out.set(name, rng.random_range(-p..=p));
        }
    }
    out
}

/// A lower bound of a path's horizontal speed over all times [m/s] (0 or negative: it
/// can vanish).
pub fn min_horizontal_speed(path: &Path) -> f64 {
    match *path {
        Path::PaperLine | Path::PaperCurve => 3.0,
        Path::Polyline { n, vel, .. } => vel[..n.min(MAX_SEGMENTS)]
            .iter()
            .map(|v| kernels::hypot(v[0], v[1]))
            .fold(f64::INFINITY, f64::min),
        Path::Sinusoid {
            speed, amp, omega, ..
        } => speed - (amp * omega).abs(),
        Path::Helix { radius, omega, .. } => (radius * omega).abs(),
    }
}
