//! One typed configuration for every front end (issue 7).
//!
//! | type | what | converted by |
//! |---|---|---|
//! | [`SimulateArgs`] | the arguments of `simulate` | [`SimulateArgs::loop_config`] -> ([`LoopConfig`], t_final, record) |
//! | [`EnvArgs`] | the env constructors and the vector env | [`EnvArgs::params`] -> [`EnvParams`] |
//! | [`ResetOptions`] | `reset(options=...)` | [`ResetOptions::plan`] -> [`ResetPlan`] |
//! | [`SuiteSpec`] | a bench suite (`[[group]]`, `[group.env]`) | [`SuiteSpec::resolve`] / [`parse_suite`] |
//!
//! Each derives `Deserialize` with `deny_unknown_fields` and its defaults from one
//! `Default` impl; path and disturbance specifications are internally tagged enums
//! (`{"type": "helix", ...}`). Deserialising checks the shape (names, types, lengths of
//! fixed tuples are checked by `validate`); one `validate(&self)` per type checks every
//! value against the range table [`RANGES`] and the resource caps ([`limits`]). Errors
//! name the field path (`path.speed`, `gains.k_u`, `group[1].env.perturbation`), the
//! value (cut to about 80 characters) and what is allowed.
//!
//! Use [`from_deserializer`] with any serde deserializer (pythonize's, TOML, JSON): it
//! adds the field path to shape errors.
//!
//! The ranges are chosen so that no accepted configuration produces a non-finite value:
//! speeds stay inside the validity envelope (u <= 25 m/s), gains, weights and scales are
//! bounded so that every product in the loop, the reward and the metrics stays far from
//! overflow over the longest allowed episode.

use std::collections::BTreeMap;
use std::fmt;
use std::marker::PhantomData;

use serde::de::{self, DeserializeOwned, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::batch::limits::*;
use crate::batch::Autoreset;
use crate::closed_loop::LoopConfig;
use crate::control::filter::DerivativeMode;
use crate::control::guidance::GuidanceLaw;
use crate::control::observer::ObserverGainMode;
use crate::control::smc::ControllerKind;
use crate::env::scenario::{min_horizontal_speed, Family};
use crate::env::{
    ActionMode, Choice, DisturbanceFamily, EnvParams, EpisodeDisturbance, FamilySet, PathFamily,
    PerturbationChoice, RandomSpec, ResetPlan, RewardWeights, ScenarioKind,
};
use crate::error::{fmt_num, CoreError, Result};
use crate::mission::paper::{Scenario, PAPER_DURATION, PAPER_INITIAL_STATE};
use crate::mission::reference::{Path, MAX_SEGMENTS};
use crate::physics::disturbance::{Disturbance, MAX_FREQS};
use crate::physics::params::{
    Gains, Perturbation, COEFFICIENT_NAMES, DEFAULT_OPSMC_WEIGHTS, GAIN_NAMES,
};

// ---------------------------------------------------------------------------------------
// Ranges and limits
// ---------------------------------------------------------------------------------------

/// One row of the range table: every value of `field` must be finite and in
/// `[min, max]` (closed).
#[derive(Serialize, Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Field (path pattern) the row applies to.
    pub field: &'static str,
    /// Smallest allowed value.
    pub min: f64,
    /// Largest allowed value.
    pub max: f64,
    /// Unit.
    pub unit: &'static str,
    /// Further conditions.
    pub note: &'static str,
}

const fn r(
    field: &'static str,
    min: f64,
    max: f64,
    unit: &'static str,
    note: &'static str,
) -> Range {
    Range {
        field,
        min,
        max,
        unit,
        note,
    }
}

/// The float range table (README table source; exported by [`ranges`]).
#[rustfmt::skip]
pub const RANGES: &[Range] = &[
    r("dt", 1e-4, 1.0, "s", "control period"),
    r("t_final", 1e-4, 1e7, "s", "K = round(t_final / dt) >= 1; recorded: K <= max_recorded_samples"),
    r("gains.k_*", 0.0, 100.0, "gain unit", "guidance and controller gains k_x1 ... k_s2"),
    r("gains.l_*", 0.0, 20.0, "1/s, 1/s^2", "observer gains l_u ... l_fr (RK4 stability)"),
    r("opsmc_weights", 1e-6, 1e6, "1", "w1, w2, w3"),
    r("tau_limits", 1.0, 1e6, "N, N m, N", "tau_u_max, tau_r_max, tau_w_max"),
    r("perturbation.*", -0.99, 10.0, "1", "relative delta of one coefficient (COEFFICIENT_NAMES)"),
    r("initial_state.position", -1e5, 1e5, "m", "x, y, z"),
    r("initial_state.psi", -1e3, 1e3, "rad", ""),
    r("initial_state.velocity", -100.0, 100.0, "m/s", "u, v, w (outside the envelope the episode starts diverged)"),
    r("initial_state.r", -50.0, 50.0, "rad/s", ""),
    r("decision_period", 1e-4, 1e3, "s", "a whole multiple of dt"),
    r("residual_scale", 1e-3, 1e6, "N, N m, N", "a number or 3 numbers"),
    r("gain_range", 1.01, 100.0, "1", "gain = paper gain * gain_range^a"),
    r("tau_max", 1e-3, 1e6, "N, N m, N", "a number or 3 numbers"),
    r("disturbance_scale", 0.0, 10.0, "1", "[low, high], low <= high"),
    r("perturbation", 0.0, 0.9, "1", "maximum relative delta p"),
    r("max_along_offset", 0.0, 1e4, "m", ""),
    r("max_cross_offset", 0.0, 1e4, "m", ""),
    r("max_depth_offset", 0.0, 1e3, "m", ""),
    r("max_heading_error", 0.0, std::f64::consts::PI, "rad", ""),
    r("speed_range", 0.0, 25.0, "m/s", "[low, high], low <= high"),
    r("w_xe", 0.0, 1e3, "1/m", ""),
    r("w_ye", 0.0, 1e3, "1/m", ""),
    r("w_ze", 0.0, 1e3, "1/m", ""),
    r("w_effort", 0.0, 1e3, "1", ""),
    r("w_action", 0.0, 1e3, "1", ""),
    r("w_termination", 0.0, 1e6, "1", "the termination penalty"),
    r("max_cross_track", 0.1, 1e7, "m", "1e6 and above: no bound in practice"),
    r("max_depth_error", 0.1, 1e7, "m", "1e6 and above: no bound in practice"),
    r("path.waypoints", -1e5, 1e5, "m", "2 to 9 points [x, y, z], consecutive points distinct"),
    r("path.speeds", 0.01, 25.0, "m/s", "one per segment, or one number for all"),
    r("path.p0", -1e5, 1e5, "m", "[x, y, z]"),
    r("path.speed", 0.01, 25.0, "m/s", "sinusoid: speed > |amp * omega|"),
    r("path.amp", 0.0, 1e4, "m", ""),
    r("path.omega", -1.0, 1.0, "rad/s", "helix: radius * |omega| in [0.01, 25] m/s"),
    r("path.amp_z", 0.0, 1e3, "m", ""),
    r("path.omega_z", -1.0, 1.0, "rad/s", ""),
    r("path.angle", -1e3, 1e3, "rad", "chi, phase"),
    r("path.centre", -1e5, 1e5, "m", "cx, cy, z0"),
    r("path.radius", 1.0, 1e5, "m", ""),
    r("path.climb", -10.0, 10.0, "m/s", ""),
    r("disturbance.scale", 0.0, 10.0, "1", "relative to Eq. (27)"),
    r("disturbance.phases", -1e3, 1e3, "rad", "8: sine and cosine phase per channel"),
    r("disturbance.omega", 0.0, 10.0, "rad/s", "fourier term [channel 0-3, omega, a, b]"),
    r("disturbance.ab", -1e6, 1e6, "N, N m", "fourier term amplitudes a, b"),
    r("disturbance.sigma", 0.0, 1e6, "N, N m", "4 channels"),
    r("disturbance.tau", 1e-2, 1e6, "s", "4 channels"),
    r("disturbance.amplitude", 0.0, 1e6, "N, N m", "4 channels"),
    r("disturbance.mean_interval", 1e-2, 1e6, "s", ""),
    r("duration", 10.0, 1e6, "s", "a whole multiple of 10 s"),
];

/// The range table.
pub fn ranges() -> &'static [Range] {
    RANGES
}

fn row(key: &str) -> Range {
    RANGES
        .iter()
        .find(|r| r.field == key)
        .copied()
        // An unknown key rejects every value (the tests check every key exists).
        .unwrap_or(r("", f64::NAN, f64::NAN, "", "no range declared"))
}

fn allowed(r: &Range) -> String {
    let unit = if r.unit.is_empty() || r.unit == "1" {
        String::new()
    } else {
        format!(" {}", r.unit)
    };
    let note = if r.note.is_empty() {
        String::new()
    } else {
        format!(" ({})", r.note)
    };
    format!(
        "a finite number in [{}, {}]{unit}{note}",
        fmt_num(r.min),
        fmt_num(r.max)
    )
}

/// Checks `x` against the row `key`; the error names `name`.
pub fn check(name: &str, key: &str, x: f64) -> Result<f64> {
    let r = row(key);
    if x.is_finite() && x >= r.min && x <= r.max {
        Ok(x)
    } else {
        Err(CoreError::invalid(name, fmt_num(x), allowed(&r)))
    }
}

/// Checks every entry of `xs` against `key` (names `name[i]`); with `len`, the length too.
pub fn check_all(name: &str, key: &str, xs: &[f64], len: Option<usize>) -> Result<()> {
    if let Some(n) = len {
        if xs.len() != n {
            return Err(CoreError::invalid(
                name,
                fmt_list(xs),
                format!("{n} numbers, each {}", allowed(&row(key))),
            ));
        }
    }
    for (i, x) in xs.iter().enumerate() {
        check(&format!("{name}[{i}]"), key, *x)?;
    }
    Ok(())
}

fn fmt_list(xs: &[f64]) -> String {
    let v: Vec<String> = xs.iter().map(|x| fmt_num(*x)).collect();
    format!("[{}]", v.join(", "))
}

fn arr<const N: usize>(xs: &[f64]) -> [f64; N] {
    let mut a = [0.0; N];
    for (o, x) in a.iter_mut().zip(xs) {
        *o = *x;
    }
    a
}

fn range2(name: &str, key: &str, v: &[f64]) -> Result<[f64; 2]> {
    check_all(name, key, v, Some(2))?;
    if v[0] > v[1] {
        return Err(CoreError::invalid(
            name,
            fmt_list(v),
            "[low, high] with low <= high",
        ));
    }
    Ok([v[0], v[1]])
}

fn count(name: &str, n: u64, min: u64, max: u64) -> Result<u64> {
    if (min..=max).contains(&n) {
        Ok(n)
    } else {
        Err(CoreError::invalid(
            name,
            n,
            format!("an integer from {min} to {max}"),
        ))
    }
}

// ---------------------------------------------------------------------------------------
// Names
// ---------------------------------------------------------------------------------------

macro_rules! names {
    ($(#[$m:meta])* $ty:ident => $rt:ty { $($v:ident = $s:literal => $val:expr),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
        pub enum $ty { $(#[serde(rename = $s)] #[doc = $s] $v),+ }
        impl $ty {
            /// The runtime value.
            pub fn value(self) -> $rt {
                match self { $($ty::$v => $val),+ }
            }
        }
    };
}

names!(
    /// A paper scenario: "paper-line" | "paper-curve".
    ScenarioName => Scenario {
        PaperLine = "paper-line" => Scenario::PaperLine,
        PaperCurve = "paper-curve" => Scenario::PaperCurve,
    }
);
names!(
    /// An env scenario: "random" | "paper-line" | "paper-curve".
    EnvScenario => ScenarioKind {
        Random = "random" => ScenarioKind::Random,
        PaperLine = "paper-line" => ScenarioKind::Paper(Scenario::PaperLine),
        PaperCurve = "paper-curve" => ScenarioKind::Paper(Scenario::PaperCurve),
    }
);
names!(
    /// A controller: "smc" | "smc_do" | "opsmc_do".
    ControllerName => ControllerKind {
        Smc = "smc" => ControllerKind::Smc,
        SmcDo = "smc_do" => ControllerKind::SmcDo,
        OpsmcDo = "opsmc_do" => ControllerKind::OpsmcDo,
    }
);
names!(
    /// A guidance law: "ppg" | "ppg-atan2".
    GuidanceName => GuidanceLaw {
        Ppg = "ppg" => GuidanceLaw::Ppg,
        PpgAtan2 = "ppg-atan2" => GuidanceLaw::PpgAtan2,
    }
);
names!(
    /// Reference derivatives: "filter" | "difference".
    DerivativeName => DerivativeMode {
        Filter = "filter" => DerivativeMode::Filter,
        Difference = "difference" => DerivativeMode::Difference,
    }
);
names!(
    /// Observer gain scaling: "default" | "literal-gains".
    ObserverGainsName => ObserverGainMode {
        Default = "default" => ObserverGainMode::Default,
        LiteralGains = "literal-gains" => ObserverGainMode::LiteralGains,
    }
);
names!(
    /// The disturbance of `simulate`: "paper" | "none".
    SimDisturbance => Disturbance {
        Paper = "paper" => Disturbance::paper(1.0),
        None = "none" => Disturbance::none(),
    }
);
names!(
    /// Render mode (front end only): "human" | "rgb_array".
    RenderMode => () {
        Human = "human" => (),
        RgbArray = "rgb_array" => (),
    }
);
names!(
    /// Autoreset mode of a batch: "next-step" | "same-step" | "park" (no autoreset: an
    /// ended env waits, unstepped, for a reset with a mask).
    AutoresetName => Autoreset {
        NextStep = "next-step" => Autoreset::NextStep,
        SameStep = "same-step" => Autoreset::SameStep,
        Park = "park" => Autoreset::Park,
    }
);

/// Parses a name of a string enum `T` (e.g. an [`ActionMode`]); the error names `field`.
pub fn from_str_name<T: DeserializeOwned>(field: &str, name: &str) -> Result<T> {
    from_deserializer(
        field,
        de::value::StrDeserializer::<de::value::Error>::new(name),
    )
}

// ---------------------------------------------------------------------------------------
// Value shapes: a number or numbers; families or a spec; a maximum or deltas
// ---------------------------------------------------------------------------------------

/// A number or a list of numbers (`residual_scale=2000` or `[2000, 1000, 500]`).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(from = "OneOrMany", into = "Vec<f64>")]
pub struct Numbers(pub Vec<f64>);

#[derive(Deserialize)]
#[serde(untagged, expecting = "a number or a list of numbers")]
enum OneOrMany {
    One(f64),
    Many(Vec<f64>),
}

impl From<OneOrMany> for Numbers {
    fn from(v: OneOrMany) -> Self {
        match v {
            OneOrMany::One(x) => Numbers(vec![x]),
            OneOrMany::Many(v) => Numbers(v),
        }
    }
}

impl From<Numbers> for Vec<f64> {
    fn from(n: Numbers) -> Self {
        n.0
    }
}

impl Numbers {
    /// One number for all three channels, or three.
    fn three(&self, name: &str, key: &str) -> Result<[f64; 3]> {
        let v = if self.0.len() == 1 {
            vec![self.0[0]; 3]
        } else {
            self.0.clone()
        };
        check_all(name, key, &v, Some(3))?;
        Ok(arr(&v))
    }
}

/// Families ("mix", a name, or a list of names) or a specification dict of type `S`.
#[derive(Debug, Clone, PartialEq)]
pub enum Pick<F, S> {
    /// Draw from these families.
    Families(Vec<F>),
    /// This specification.
    Spec(S),
}

/// No specification (the env constructor takes families only).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub enum NoSpec {}

fn family_names<F: Family>() -> String {
    let v: Vec<String> = F::ALL.iter().map(|f| format!("{:?}", f.name())).collect();
    format!("\"mix\" (all), one of {}, or a list of them", v.join(", "))
}

fn family<F: Family, E: de::Error>(s: &str) -> std::result::Result<Vec<F>, E> {
    if s == "mix" {
        return Ok(F::ALL.to_vec());
    }
    match F::ALL.iter().find(|f| f.name() == s) {
        Some(f) => Ok(vec![*f]),
        None => Err(E::custom(format!(
            "got {}; allowed: {}",
            crate::error::cut(&format!("{s:?}")),
            family_names::<F>()
        ))),
    }
}

impl<F: Family, S: Serialize> Serialize for Pick<F, S> {
    fn serialize<Z: Serializer>(&self, s: Z) -> std::result::Result<Z::Ok, Z::Error> {
        match self {
            Pick::Families(v) if FamilySet::from_list(v).is_all() => s.serialize_str("mix"),
            Pick::Families(v) => {
                let names: Vec<&str> = v.iter().map(|f| f.name()).collect();
                names.serialize(s)
            }
            Pick::Spec(spec) => spec.serialize(s),
        }
    }
}

impl<'de, F: Family, S: Tagged> Deserialize<'de> for Pick<F, S> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V<F, S>(PhantomData<(F, S)>);
        impl<'de, F: Family, S: Tagged> Visitor<'de> for V<F, S> {
            type Value = Pick<F, S>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "{} (or a spec dict with \"type\")", family_names::<F>())
            }
            fn visit_str<E: de::Error>(self, s: &str) -> std::result::Result<Self::Value, E> {
                family(s).map(Pick::Families)
            }
            fn visit_seq<A: SeqAccess<'de>>(
                self,
                mut a: A,
            ) -> std::result::Result<Self::Value, A::Error> {
                let mut out = Vec::new();
                while let Some(s) = a.next_element::<String>()? {
                    out.extend(family::<F, A::Error>(&s)?);
                }
                if out.is_empty() {
                    return Err(de::Error::custom(format!(
                        "got []; allowed: {}",
                        family_names::<F>()
                    )));
                }
                Ok(Pick::Families(out))
            }
            fn visit_map<A: MapAccess<'de>>(
                self,
                a: A,
            ) -> std::result::Result<Self::Value, A::Error> {
                let m = serde_json::Map::deserialize(de::value::MapAccessDeserializer::new(a))?;
                S::from_map(m).map(Pick::Spec).map_err(|(p, msg)| {
                    de::Error::custom(if p.is_empty() {
                        msg
                    } else {
                        format!("{SUBPATH}{p}{SUBPATH}{msg}")
                    })
                })
            }
        }
        d.deserialize_any(V(PhantomData))
    }
}

/// A perturbation: a maximum relative delta p (every delta drawn in [-p, p]) or fixed
/// deltas by coefficient name.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(
    untagged,
    expecting = "a number p in [0, 0.9] or a dict of relative deltas by coefficient name"
)]
pub enum PerturbationArg {
    /// Draw in [-p, p].
    Max(f64),
    /// These deltas.
    Deltas(BTreeMap<String, f64>),
}

fn gains_from(name: &str, map: &Option<BTreeMap<String, f64>>) -> Result<Gains> {
    let mut g = Gains::paper();
    for (k, v) in map.iter().flatten() {
        if !GAIN_NAMES.contains(&k.as_str()) {
            return Err(CoreError::invalid(
                name,
                format!("{:?}", crate::error::cut(k)),
                format!("gain names {}", GAIN_NAMES.join(", ")),
            ));
        }
        let key = if k.starts_with("l_") {
            "gains.l_*"
        } else {
            "gains.k_*"
        };
        g.set(k, check(&format!("{name}.{k}"), key, *v)?)?;
    }
    Ok(g)
}

fn deltas_from(name: &str, map: &BTreeMap<String, f64>) -> Result<Perturbation> {
    let mut p = Perturbation::none();
    for (k, v) in map {
        if !COEFFICIENT_NAMES.contains(&k.as_str()) {
            return Err(CoreError::invalid(
                name,
                format!("{:?}", crate::error::cut(k)),
                format!("coefficient names {}", COEFFICIENT_NAMES.join(", ")),
            ));
        }
        p.set(k, check(&format!("{name}.{k}"), "perturbation.*", *v)?)?;
    }
    Ok(p)
}

fn initial_state(name: &str, s: &[f64]) -> Result<[f64; 8]> {
    if s.len() != 8 {
        return Err(CoreError::invalid(
            name,
            fmt_list(s),
            "8 numbers x, y, z, psi, u, v, w, r",
        ));
    }
    let keys = [
        "position", "position", "position", "psi", "velocity", "velocity", "velocity", "r",
    ];
    for (i, (x, k)) in s.iter().zip(keys).enumerate() {
        check(&format!("{name}[{i}]"), &format!("initial_state.{k}"), *x)?;
    }
    Ok(arr(s))
}

fn opsmc(name: &str, w: &[f64]) -> Result<[f64; 3]> {
    check_all(name, "opsmc_weights", w, Some(3))?;
    Ok(arr(w))
}

fn tau_limits(name: &str, l: &Option<Vec<f64>>) -> Result<Option<[f64; 3]>> {
    match l {
        None => Ok(None),
        Some(l) => {
            check_all(name, "tau_limits", l, Some(3))?;
            Ok(Some(arr(l)))
        }
    }
}

fn n_sub(name: &str, n: u32) -> Result<u32> {
    count(name, n as u64, 1, MAX_N_SUB as u64).map(|n| n as u32)
}

// ---------------------------------------------------------------------------------------
// simulate
// ---------------------------------------------------------------------------------------

/// The arguments of `simulate`.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SimulateArgs {
    /// Paper scenario.
    pub scenario: ScenarioName,
    /// Controller.
    pub controller: ControllerName,
    /// Run length [s] (None: [`PAPER_DURATION`]).
    pub t_final: Option<f64>,
    /// Control period [s].
    pub dt: f64,
    /// RK4 steps per control period.
    pub n_sub: u32,
    /// Guidance law.
    pub guidance: GuidanceName,
    /// Reference derivatives.
    pub derivative: DerivativeName,
    /// Observer gain scaling.
    pub observer_gains: ObserverGainsName,
    /// Gains by name overriding the paper's (None: the paper's).
    pub gains: Option<BTreeMap<String, f64>>,
    /// OPSMC weights (w1, w2, w3).
    pub opsmc_weights: Vec<f64>,
    /// Actuator limits (None: unlimited).
    pub tau_limits: Option<Vec<f64>>,
    /// Relative plant deltas by coefficient name (None: nominal).
    pub perturbation: Option<BTreeMap<String, f64>>,
    /// True disturbance.
    pub disturbance: SimDisturbance,
    /// Initial state x, y, z, psi, u, v, w, r (None: the paper's).
    pub initial_state: Option<Vec<f64>>,
    /// Whether to record the arrays (else metrics only).
    pub record: bool,
}

impl Default for SimulateArgs {
    fn default() -> Self {
        SimulateArgs {
            scenario: ScenarioName::PaperLine,
            controller: ControllerName::OpsmcDo,
            t_final: None,
            dt: 0.1,
            n_sub: 2,
            guidance: GuidanceName::Ppg,
            derivative: DerivativeName::Filter,
            observer_gains: ObserverGainsName::Default,
            gains: None,
            opsmc_weights: DEFAULT_OPSMC_WEIGHTS.to_vec(),
            tau_limits: None,
            perturbation: None,
            disturbance: SimDisturbance::Paper,
            initial_state: None,
            record: true,
        }
    }
}

impl SimulateArgs {
    /// Checks every value and the recorded-sample cap.
    pub fn validate(&self) -> Result<()> {
        self.loop_config().map(|_| ())
    }

    /// The validated run: loop configuration, t_final [s] and whether to record.
    pub fn loop_config(&self) -> Result<(LoopConfig, f64, bool)> {
        let sc = self.scenario.value();
        let mut c = LoopConfig::paper(sc, self.controller.value());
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
        c.guidance = self.guidance.value();
        c.derivative = self.derivative.value();
        c.observer_gains = self.observer_gains.value();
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

// ---------------------------------------------------------------------------------------
// env constructor
// ---------------------------------------------------------------------------------------

/// Path families of the env constructor.
pub type PathFamilies = Pick<PathFamily, NoSpec>;
/// Disturbance families of the env constructor.
pub type DisturbanceFamilies = Pick<DisturbanceFamily, NoSpec>;

/// The arguments of the env constructors (`TrackResidual`, `TrackGains`, `TrackDirect`),
/// of the vector env and of SB3's `TrackVecEnv`. The front-end names `render_mode`,
/// `num_envs`, `num_threads` and `autoreset_mode` are declared here (validated, listed in
/// messages, in `defaults()`); the core's episode ignores `render_mode`, and a front end
/// that has no batch rejects `num_envs != 1` itself.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct EnvArgs {
    /// "random" or a paper scenario.
    pub scenario: EnvScenario,
    /// Baseline controller.
    pub baseline: ControllerName,
    /// Decision period [s], a whole multiple of dt.
    pub decision_period: f64,
    /// Decisions per episode of random scenarios.
    pub max_episode_steps: u64,
    /// Control period [s].
    pub dt: f64,
    /// RK4 steps per control period.
    pub n_sub: u32,
    /// Guidance law.
    pub guidance: GuidanceName,
    /// Reference derivatives.
    pub derivative: DerivativeName,
    /// Observer gain scaling.
    pub observer_gains: ObserverGainsName,
    /// Gains by name (None: the paper's).
    pub gains: Option<BTreeMap<String, f64>>,
    /// OPSMC weights.
    pub opsmc_weights: Vec<f64>,
    /// Actuator limits (None: unlimited).
    pub tau_limits: Option<Vec<f64>>,
    /// Residual scale [N, N m, N] (residual mode).
    pub residual_scale: Numbers,
    /// Gain range (gains mode).
    pub gain_range: f64,
    /// Input scale [N, N m, N] (direct mode).
    pub tau_max: Numbers,
    /// Path families of random episodes.
    pub path: PathFamilies,
    /// Disturbance families of random episodes.
    pub disturbance: DisturbanceFamilies,
    /// Range of the disturbance scale.
    pub disturbance_scale: Vec<f64>,
    /// Maximum relative plant perturbation p.
    pub perturbation: f64,
    /// Maximum along-track offset [m].
    pub max_along_offset: f64,
    /// Maximum cross-track offset [m].
    pub max_cross_offset: f64,
    /// Maximum depth offset [m].
    pub max_depth_offset: f64,
    /// Maximum heading error [rad].
    pub max_heading_error: f64,
    /// Range of the initial surge speed [m/s].
    pub speed_range: Vec<f64>,
    /// Reward weight of |x_e|.
    pub w_xe: f64,
    /// Reward weight of |y_e|.
    pub w_ye: f64,
    /// Reward weight of |z_e|.
    pub w_ze: f64,
    /// Reward weight of the effort.
    pub w_effort: f64,
    /// Reward weight of the action.
    pub w_action: f64,
    /// Termination penalty.
    pub w_termination: f64,
    /// Termination bound on |y_e| [m].
    pub max_cross_track: f64,
    /// Termination bound on |z_e| [m].
    pub max_depth_error: f64,
    /// Front end: render mode (None, "human", "rgb_array").
    pub render_mode: Option<RenderMode>,
    /// Front end: envs of a batch.
    pub num_envs: u64,
    /// Front end: threads of a batch.
    pub num_threads: u64,
    /// Front end: autoreset mode of a batch.
    pub autoreset_mode: AutoresetName,
}

impl Default for EnvArgs {
    fn default() -> Self {
        EnvArgs {
            scenario: EnvScenario::Random,
            baseline: ControllerName::OpsmcDo,
            decision_period: 1.0,
            max_episode_steps: 600,
            dt: 0.1,
            n_sub: 2,
            guidance: GuidanceName::Ppg,
            derivative: DerivativeName::Filter,
            observer_gains: ObserverGainsName::Default,
            gains: None,
            opsmc_weights: DEFAULT_OPSMC_WEIGHTS.to_vec(),
            tau_limits: None,
            residual_scale: Numbers(vec![2000.0; 3]),
            gain_range: 4.0,
            tau_max: Numbers(vec![2e4; 3]),
            path: Pick::Families(PathFamily::ALL.to_vec()),
            disturbance: Pick::Families(DisturbanceFamily::ALL.to_vec()),
            disturbance_scale: vec![0.5, 1.5],
            perturbation: 0.2,
            max_along_offset: 20.0,
            max_cross_offset: 50.0,
            max_depth_offset: 10.0,
            max_heading_error: std::f64::consts::FRAC_PI_4,
            speed_range: vec![3.0, 7.0],
            w_xe: 0.01,
            w_ye: 0.05,
            w_ze: 0.5,
            w_effort: 0.05,
            w_action: 0.05,
            w_termination: 100.0,
            max_cross_track: 500.0,
            max_depth_error: 100.0,
            render_mode: None,
            num_envs: 1,
            num_threads: 1,
            autoreset_mode: AutoresetName::NextStep,
        }
    }
}

fn families<F: Family>(p: &Pick<F, NoSpec>) -> FamilySet<F> {
    match p {
        Pick::Families(v) => FamilySet::from_list(v),
        Pick::Spec(s) => match *s {},
    }
}

impl EnvArgs {
    /// Checks every value.
    pub fn validate(&self, mode: ActionMode) -> Result<()> {
        self.params(mode).map(|_| ())
    }

    /// Envs, threads and autoreset mode of a batch (validated against the caps).
    pub fn batch(&self) -> Result<(usize, usize, Autoreset)> {
        let n = check_num_envs("num_envs", self.num_envs)?;
        let t = count("num_threads", self.num_threads, 1, MAX_THREADS)? as usize;
        Ok((n, t, self.autoreset_mode.value()))
    }

    /// The validated runtime parameters of `mode`.
    pub fn params(&self, mode: ActionMode) -> Result<EnvParams> {
        let base = LoopConfig {
            controller: self.baseline.value(),
            dt: check("dt", "dt", self.dt)?,
            n_sub: n_sub("n_sub", self.n_sub)?,
            guidance: self.guidance.value(),
            derivative: self.derivative.value(),
            observer_gains: self.observer_gains.value(),
            gains: gains_from("gains", &self.gains)?,
            opsmc_weights: opsmc("opsmc_weights", &self.opsmc_weights)?,
            tau_limits: tau_limits("tau_limits", &self.tau_limits)?,
            ..LoopConfig::default()
        };
        let dp = check("decision_period", "decision_period", self.decision_period)?;
        let ratio = dp / base.dt;
        let hold = ratio.round();
        if !((ratio - hold).abs() <= 1e-9 * ratio.max(1.0) && hold >= 1.0) {
            return Err(CoreError::invalid(
                "decision_period",
                fmt_num(dp),
                format!(
                    "a whole multiple of the control period dt = {}",
                    fmt_num(base.dt)
                ),
            ));
        }
        count(
            "max_episode_steps",
            self.max_episode_steps,
            1,
            MAX_EPISODE_STEPS,
        )?;
        self.batch()?;
        base.validate()?;
        let c = |k: &str, x: f64| check(k, k, x);
        Ok(EnvParams {
            mode,
            base,
            hold: hold as u32,
            max_episode_steps: self.max_episode_steps,
            scenario: self.scenario.value(),
            random: RandomSpec {
                paths: families(&self.path),
                disturbances: families(&self.disturbance),
                disturbance_scale: range2(
                    "disturbance_scale",
                    "disturbance_scale",
                    &self.disturbance_scale,
                )?,
                perturbation: c("perturbation", self.perturbation)?,
                along_offset: c("max_along_offset", self.max_along_offset)?,
                cross_offset: c("max_cross_offset", self.max_cross_offset)?,
                depth_offset: c("max_depth_offset", self.max_depth_offset)?,
                heading_error: c("max_heading_error", self.max_heading_error)?,
                speed: range2("speed_range", "speed_range", &self.speed_range)?,
            },
            residual_scale: self
                .residual_scale
                .three("residual_scale", "residual_scale")?,
            gain_range: c("gain_range", self.gain_range)?,
            tau_max: self.tau_max.three("tau_max", "tau_max")?,
            reward: RewardWeights {
                xe: c("w_xe", self.w_xe)?,
                ye: c("w_ye", self.w_ye)?,
                ze: c("w_ze", self.w_ze)?,
                effort: c("w_effort", self.w_effort)?,
                action: c("w_action", self.w_action)?,
                termination: c("w_termination", self.w_termination)?,
            },
            max_cross_track: c("max_cross_track", self.max_cross_track)?,
            max_depth_error: c("max_depth_error", self.max_depth_error)?,
        })
    }
}

// ---------------------------------------------------------------------------------------
// reset options
// ---------------------------------------------------------------------------------------

fn default_p0() -> Vec<f64> {
    vec![0.0, 0.0, 20.0]
}

fn one() -> f64 {
    1.0
}

/// No further fields (`{"type": "paper-line"}`).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct NoFields {}

/// Straight segments through `waypoints` at `speeds` (one per segment, or one).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PolylineSpec {
    /// 2 to 9 points [x, y, z] [m].
    pub waypoints: Vec<Vec<f64>>,
    /// Speed per segment [m/s].
    pub speeds: Numbers,
}

/// p0 + speed t along chi, plus amp sin(omega t + phase) across, amp_z sin(omega_z t) in
/// depth.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct SinusoidSpec {
    #[serde(default = "default_p0")]
    pub p0: Vec<f64>,
    #[serde(default)]
    pub chi: f64,
    pub speed: f64,
    pub amp: f64,
    pub omega: f64,
    #[serde(default)]
    pub phase: f64,
    #[serde(default)]
    pub amp_z: f64,
    #[serde(default)]
    pub omega_z: f64,
}

/// A helix around (cx, cy) of `radius` at `omega`, climbing at `climb` from z0.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct HelixSpec {
    #[serde(default)]
    pub cx: f64,
    #[serde(default)]
    pub cy: f64,
    pub radius: f64,
    pub omega: f64,
    #[serde(default)]
    pub phase: f64,
    #[serde(default)]
    pub z0: f64,
    #[serde(default)]
    pub climb: f64,
}

/// A fixed path (`{"type": ..., ...}`).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(tag = "type", rename_all = "kebab-case")]
#[allow(missing_docs)]
pub enum PathSpec {
    PaperLine(NoFields),
    PaperCurve(NoFields),
    Polyline(PolylineSpec),
    Sinusoid(SinusoidSpec),
    Helix(HelixSpec),
}

/// Eq. (27) scaled, optionally with phases (sine, cosine per channel u, v, w, r).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct PaperSpec {
    #[serde(default = "one")]
    pub scale: f64,
    #[serde(default)]
    pub phases: Option<Vec<f64>>,
}

/// Terms [channel 0-3, omega, a, b]: a sin(omega t) + b cos(omega t).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct FourierSpec {
    pub terms: Vec<Vec<f64>>,
}

/// Gauss-Markov processes per channel.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct GaussMarkovSpec {
    pub sigma: Vec<f64>,
    pub tau: Vec<f64>,
}

/// Random steps at Poisson times.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct StepsSpec {
    pub amplitude: Vec<f64>,
    pub mean_interval: f64,
}

/// A fixed disturbance (`{"type": ..., ...}`).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(tag = "type", rename_all = "kebab-case")]
#[allow(missing_docs)]
pub enum DisturbanceSpec {
    Paper(PaperSpec),
    Fourier(FourierSpec),
    GaussMarkov(GaussMarkovSpec),
    Steps(StepsSpec),
    None(NoFields),
}

/// A specification dict read from its buffered map: the `type` picks the variant, whose
/// fields are then read with path tracking (a derived internally tagged enum loses the
/// field names in its errors). Errors are (field path below the spec, message).
pub trait Tagged: Sized {
    /// Reads the spec.
    fn from_map(
        m: serde_json::Map<String, serde_json::Value>,
    ) -> std::result::Result<Self, (String, String)>;
}

fn tracked<T: DeserializeOwned>(
    m: serde_json::Map<String, serde_json::Value>,
) -> std::result::Result<T, (String, String)> {
    serde_path_to_error::deserialize(serde_json::Value::Object(m)).map_err(|e| {
        let p = e.path().to_string();
        (
            if p == "." { String::new() } else { p },
            reword(&e.inner().to_string(), None),
        )
    })
}

macro_rules! tagged {
    ($ty:ident { $($name:literal => $var:ident),+ $(,)? }) => {
        impl Tagged for $ty {
            fn from_map(
                mut m: serde_json::Map<String, serde_json::Value>,
            ) -> std::result::Result<Self, (String, String)> {
                let names = [$($name),+].join(", ");
                let t = match m.remove("type") {
                    Some(serde_json::Value::String(t)) => t,
                    Some(v) => {
                        return Err(("type".into(), format!("got {v}; allowed: one of {names}")))
                    }
                    None => {
                        return Err((String::new(), format!("got no \"type\"; allowed: one of {names}")))
                    }
                };
                match t.as_str() {
                    $($name => tracked(m).map($ty::$var),)+
                    _ => Err(("type".into(), format!("got {t:?}; allowed: one of {names}"))),
                }
            }
        }
    };
}

tagged!(PathSpec {
    "paper-line" => PaperLine,
    "paper-curve" => PaperCurve,
    "polyline" => Polyline,
    "sinusoid" => Sinusoid,
    "helix" => Helix,
});
tagged!(DisturbanceSpec {
    "paper" => Paper,
    "fourier" => Fourier,
    "gauss-markov" => GaussMarkov,
    "steps" => Steps,
    "none" => None,
});

impl Tagged for NoSpec {
    fn from_map(
        _: serde_json::Map<String, serde_json::Value>,
    ) -> std::result::Result<Self, (String, String)> {
        Err((
            String::new(),
            "got a dict; allowed: a family name or list here (a spec dict only in reset options)"
                .into(),
        ))
    }
}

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

fn perturbation_choice(name: &str, p: &PerturbationArg) -> Result<PerturbationChoice> {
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

// ---------------------------------------------------------------------------------------
// bench suites
// ---------------------------------------------------------------------------------------

/// The scenario keys a suite's `[group.env]` may set (the others take the env defaults).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(default, deny_unknown_fields)]
#[allow(missing_docs)]
pub struct SuiteEnv {
    pub scenario: EnvScenario,
    pub path: PathFamilies,
    pub disturbance: DisturbanceFamilies,
    pub disturbance_scale: Vec<f64>,
    pub perturbation: f64,
    pub max_along_offset: f64,
    pub max_cross_offset: f64,
    pub max_depth_offset: f64,
    pub max_heading_error: f64,
    pub speed_range: Vec<f64>,
    pub tau_limits: Option<Vec<f64>>,
    pub max_cross_track: f64,
    pub max_depth_error: f64,
}

impl Default for SuiteEnv {
    fn default() -> Self {
        let e = EnvArgs::default();
        SuiteEnv {
            scenario: e.scenario,
            path: e.path,
            disturbance: e.disturbance,
            disturbance_scale: e.disturbance_scale,
            perturbation: e.perturbation,
            max_along_offset: e.max_along_offset,
            max_cross_offset: e.max_cross_offset,
            max_depth_offset: e.max_depth_offset,
            max_heading_error: e.max_heading_error,
            speed_range: e.speed_range,
            tau_limits: e.tau_limits,
            max_cross_track: e.max_cross_track,
            max_depth_error: e.max_depth_error,
        }
    }
}

impl SuiteEnv {
    /// The env arguments these keys give (the rest default).
    pub fn env_args(&self) -> EnvArgs {
        let s = self.clone();
        EnvArgs {
            scenario: s.scenario,
            path: s.path,
            disturbance: s.disturbance,
            disturbance_scale: s.disturbance_scale,
            perturbation: s.perturbation,
            max_along_offset: s.max_along_offset,
            max_cross_offset: s.max_cross_offset,
            max_depth_offset: s.max_depth_offset,
            max_heading_error: s.max_heading_error,
            speed_range: s.speed_range,
            tau_limits: s.tau_limits,
            max_cross_track: s.max_cross_track,
            max_depth_error: s.max_depth_error,
            ..EnvArgs::default()
        }
    }
}

fn default_duration() -> f64 {
    PAPER_DURATION
}

/// One group of a suite.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GroupSpec {
    /// Unique name (letters, digits, `_.-`).
    pub name: String,
    /// Episodes; episode i is seeded seed + i.
    pub episodes: u64,
    /// Seed of the first episode.
    #[serde(default)]
    pub seed: u64,
    /// Episode length [s], a whole multiple of 10 s.
    #[serde(default = "default_duration")]
    pub duration: f64,
    /// Scenario distribution.
    #[serde(default)]
    pub env: SuiteEnv,
}

/// A bench suite.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SuiteSpec {
    /// Suite name.
    pub name: String,
    /// Description.
    #[serde(default)]
    pub description: String,
    /// Groups.
    pub group: Vec<GroupSpec>,
}

fn check_name(name: &str, v: &str) -> Result<()> {
    let ok = v.len() <= 64
        && v.starts_with(|c: char| c.is_ascii_alphanumeric())
        && v.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_.-".contains(c));
    if ok {
        Ok(())
    } else {
        Err(CoreError::invalid(
            name,
            format!("{v:?}"),
            "1 to 64 letters, digits, '_', '.', '-', starting with a letter or digit",
        ))
    }
}

/// Largest episode count of one bench group whose results are kept for `rows` rows
/// (controllers): [`MAX_EPISODES`], less when the results would exceed
/// [`MAX_RESULT_BYTES`].
pub fn episodes_cap(rows: u64) -> u64 {
    MAX_EPISODES.min(MAX_RESULT_BYTES / (rows.max(1) * BYTES_PER_EPISODE_RESULT))
}

/// Checks a bench group's episode count against [`episodes_cap`] (the message gives
/// the estimated memory of the results).
pub fn check_episodes(name: &str, episodes: u64, rows: u64) -> Result<u64> {
    let rows = rows.max(1);
    let cap = episodes_cap(rows);
    if (1..=cap).contains(&episodes) {
        return Ok(episodes);
    }
    let bytes = episodes as f64 * rows as f64 * BYTES_PER_EPISODE_RESULT as f64;
    let of = if rows > 1 {
        format!(" for {rows} rows")
    } else {
        String::new()
    };
    let got = if episodes == 0 {
        "0".to_string()
    } else {
        format!("{episodes} (results of about {}{of})", fmt_bytes(bytes))
    };
    Err(CoreError::invalid(
        name,
        got,
        format!(
            "an integer from 1 to {cap} (results of at most {})",
            fmt_bytes(MAX_RESULT_BYTES as f64)
        ),
    ))
}

/// Step of a bench group's duration [s] (the classical controllers' decision period).
pub const DURATION_STEP: f64 = 10.0;

impl SuiteSpec {
    /// Checks every group and the caps, with results kept for one row per episode.
    pub fn validate(&self) -> Result<()> {
        self.validate_for(1)
    }

    /// Checks every group: a unique name of letters, digits and `_.-`; episodes within
    /// [`episodes_cap`] for `rows` result rows; seeds `seed .. seed + episodes - 1` that
    /// fit 64 bits; a duration that is a whole multiple of [`DURATION_STEP`] and, for the
    /// paper scenarios, exactly [`PAPER_DURATION`]; an env the core accepts; and the
    /// suite's totals ([`MAX_EPISODES`], [`MAX_SUITE_SECONDS`] of episodes x duration).
    pub fn validate_for(&self, rows: u64) -> Result<()> {
        check_name("name", &self.name)?;
        if self.group.is_empty() {
            return Err(CoreError::invalid("group", "[]", "at least one [[group]]"));
        }
        let (mut episodes, mut seconds) = (0u64, 0.0f64);
        for (i, g) in self.group.iter().enumerate() {
            let at = format!("group[{i}]");
            check_name(&format!("{at}.name"), &g.name)?;
            if self.group[..i].iter().any(|h| h.name == g.name) {
                return Err(CoreError::invalid(
                    format!("{at}.name"),
                    format!("{:?}", g.name),
                    "a name no other group has (duplicate group name)",
                ));
            }
            check_episodes(&format!("{at}.episodes"), g.episodes, rows)?;
            if g.seed.checked_add(g.episodes - 1).is_none() {
                return Err(CoreError::invalid(
                    format!("{at}.seed"),
                    g.seed,
                    format!(
                        "an integer from 0 to {} (episode i is seeded seed + i, below 2**64)",
                        u64::MAX - (g.episodes - 1)
                    ),
                ));
            }
            let d = check(&format!("{at}.duration"), "duration", g.duration)?;
            if (d / DURATION_STEP).fract() != 0.0 {
                return Err(CoreError::invalid(
                    format!("{at}.duration"),
                    fmt_num(d),
                    format!(
                        "a whole multiple of {} s (the classical controllers' decision period)",
                        fmt_num(DURATION_STEP)
                    ),
                ));
            }
            if g.env.scenario != EnvScenario::Random && d != PAPER_DURATION {
                return Err(CoreError::invalid(
                    format!("{at}.duration"),
                    fmt_num(d),
                    format!(
                        "{} (the paper scenarios always run {} s)",
                        fmt_num(PAPER_DURATION),
                        fmt_num(PAPER_DURATION)
                    ),
                ));
            }
            let args = g.env.env_args();
            args.params(ActionMode::Residual)
                .map_err(|e| e.prefixed(&format!("{at}.env.")))?;
            episodes = episodes.saturating_add(g.episodes);
            seconds += g.episodes as f64 * d;
            if episodes > MAX_EPISODES || seconds > MAX_SUITE_SECONDS {
                return Err(CoreError::invalid(
                    format!("{at}.episodes"),
                    format!(
                        "{} (suite total {episodes} episodes, {} simulated s)",
                        g.episodes,
                        fmt_num(seconds)
                    ),
                    format!(
                        "at most {MAX_EPISODES} episodes and {} simulated s (episodes x duration) per suite",
                        fmt_num(MAX_SUITE_SECONDS)
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The validated suite (defaults filled, as [`SuiteSpec`] serialises them).
    pub fn resolve(self) -> Result<SuiteSpec> {
        self.resolve_for(1)
    }

    /// [`SuiteSpec::resolve`] with results kept for `rows` rows ([`SuiteSpec::validate_for`]).
    pub fn resolve_for(self, rows: u64) -> Result<SuiteSpec> {
        self.validate_for(rows)?;
        Ok(self)
    }
}

/// Reads, validates and resolves a suite from any deserializer (a Python dict through
/// pythonize, a TOML or JSON document).
pub fn parse_suite<'de, D>(d: D) -> Result<SuiteSpec>
where
    D: Deserializer<'de>,
{
    parse_suite_for(d, 1)
}

/// [`parse_suite`] with results kept for `rows` rows (the bench's controllers).
pub fn parse_suite_for<'de, D>(d: D, rows: u64) -> Result<SuiteSpec>
where
    D: Deserializer<'de>,
{
    from_deserializer::<SuiteSpec, D>("suite", d)?.resolve_for(rows)
}

// ---------------------------------------------------------------------------------------
// entry point, exports
// ---------------------------------------------------------------------------------------

/// Deserialises a `T` (one of the argument types) from any deserializer; shape errors
/// become [`CoreError::Config`] with the field path (`what` when at the top level).
pub fn from_deserializer<'de, T, D>(what: &str, d: D) -> Result<T>
where
    T: Deserialize<'de>,
    D: Deserializer<'de>,
{
    serde_path_to_error::deserialize(d).map_err(|e| {
        let path = e.path().to_string();
        let path = if path == "." || path.is_empty() {
            what.to_string()
        } else {
            path
        };
        let msg = e.inner().to_string();
        // A nested spec reports its own field path (see `Pick`).
        match msg
            .strip_prefix(SUBPATH)
            .and_then(|m| m.split_once(SUBPATH))
        {
            Some((sub, inner)) => CoreError::config(format!("{path}.{sub}"), inner),
            None => {
                let m = reword(&msg, field_allowed(&path));
                CoreError::config(path, m)
            }
        }
    })
}

/// Marks the field path of a nested spec inside an error message.
const SUBPATH: &str = "\u{1}";

/// What the field at `path` (e.g. `group[0].episodes`, `path.speed`) allows, from its own
/// range: the integer fields' bounds and the float range table [`RANGES`]. None for
/// fields without a numeric range.
pub fn field_allowed(path: &str) -> Option<String> {
    // Without indices and the suite prefix: `group[1].env.perturbation` -> `perturbation`.
    let mut p = String::with_capacity(path.len());
    let mut depth = 0;
    for c in path.chars() {
        match c {
            '[' => depth += 1,
            ']' => depth -= 1,
            c if depth == 0 => p.push(c),
            _ => {}
        }
    }
    let p = p.strip_prefix("group.").unwrap_or(&p);
    let p = p.strip_prefix("env.").unwrap_or(p);
    let int = |lo: u64, hi: u64| Some(format!("an integer from {lo} to {hi}"));
    match p {
        "episodes" => return int(1, episodes_cap(1)),
        "seed" => return int(0, u64::MAX),
        "n_sub" => return int(1, MAX_N_SUB as u64),
        "max_episode_steps" => return int(1, MAX_EPISODE_STEPS),
        "num_envs" => return int(1, MAX_ENVS),
        "num_threads" => return int(1, MAX_THREADS),
        _ => {}
    }
    let last = p.rsplit('.').next().unwrap_or(p);
    let key = if let Some(g) = p.strip_prefix("gains.") {
        if g.starts_with("l_") {
            "gains.l_*".to_string()
        } else {
            "gains.k_*".to_string()
        }
    } else if p.starts_with("perturbation.") {
        "perturbation.*".to_string()
    } else {
        p.to_string()
    };
    RANGES
        .iter()
        .find(|r| r.field == key || r.field == last)
        .map(allowed)
}

/// serde's messages in the core's form "got ...; allowed: ..."; `field` is what the
/// field allows from its own range ([`field_allowed`]), preferred over serde's type name
/// for numbers.
fn reword(msg: &str, field: Option<String>) -> String {
    let names = |l: &str| l.replace('`', "");
    let quoted = |v: &str| v.replace('`', "\"");
    let what = |e: &str| match e {
        "f64" => "a number".to_string(),
        "u32" => format!("an integer from 0 to {}", u32::MAX),
        "u64" => format!("an integer from 0 to {}", u64::MAX),
        "a sequence" => "a list".to_string(),
        "a map" => "a dict".to_string(),
        e => e.to_string(),
    };
    let split = |rest: &str, sep: &str| {
        rest.split_once(sep)
            .map(|(a, b)| (a.to_string(), b.to_string()))
    };
    let listed =
        |rest: &str| split(rest, ", expected one of ").or_else(|| split(rest, ", expected "));
    if let Some(rest) = msg.strip_prefix("unknown field ") {
        if let Some((v, l)) = listed(rest) {
            return format!("got unknown name {}; allowed: {}", quoted(&v), names(&l));
        }
        if let Some((v, _)) = split(rest, ", there are no fields") {
            return format!("got unknown name {}; allowed: no other keys", quoted(&v));
        }
    }
    if let Some((v, l)) = msg.strip_prefix("unknown variant ").and_then(listed) {
        return format!("got {}; allowed: one of {}", quoted(&v), names(&l));
    }
    // serde's `Unexpected` as the value alone: `string "two"` -> `"two"`.
    let value = |v: &str| {
        let v = names(v);
        for kind in ["string ", "integer ", "floating point ", "boolean "] {
            if let Some(x) = v.strip_prefix(kind) {
                return x.to_string();
            }
        }
        v
    };
    let numeric = |l: &str| matches!(l, "f64" | "f32" | "u64" | "u32" | "i64" | "usize");
    for prefix in ["invalid type: ", "invalid value: ", "invalid length "] {
        if let Some((v, l)) = msg
            .strip_prefix(prefix)
            .and_then(|r| split(r, ", expected "))
        {
            let allowed = match &field {
                Some(f) if numeric(&l) => f.clone(),
                _ => what(&l),
            };
            return format!("got {}; allowed: {allowed}", value(&v));
        }
    }
    if let Some(rest) = msg.strip_prefix("missing field ") {
        return format!("got no {}; allowed: a value for it", quoted(rest));
    }
    if msg.contains("allowed:") {
        msg.to_string()
    } else {
        // A deserializer's own message (pythonize's "TypeError: 'str' object cannot be
        // interpreted as an integer"): the value is added by the front end that has it.
        format!(
            "got a value of another type; allowed: {}",
            field.unwrap_or_else(|| msg.to_string())
        )
    }
}

/// The defaults of every argument set (exported as `_core.defaults()`).
#[derive(Serialize, Debug, Clone)]
pub struct Defaults {
    /// [`PAPER_DURATION`].
    pub paper_duration: f64,
    /// `simulate`.
    pub simulate: SimulateArgs,
    /// The env constructors.
    pub env: EnvArgs,
    /// Reset options (all None).
    pub reset: ResetOptions,
}

/// The defaults.
pub fn defaults() -> Defaults {
    Defaults {
        paper_duration: PAPER_DURATION,
        simulate: SimulateArgs::default(),
        env: EnvArgs::default(),
        reset: ResetOptions::default(),
    }
}

/// The observation layout of mode "residual" | "gains" | "direct".
pub fn observation_layout(mode: &str) -> Result<Vec<crate::env::ObsEntry>> {
    Ok(crate::env::observation::layout(from_str_name(
        "mode", mode,
    )?))
}

/// Metric names, in the order of `Metrics` (iae then isv).
pub const METRIC_NAMES: [&str; 6] = [
    "iae_xe",
    "iae_ye",
    "iae_ze",
    "isv_tau_u",
    "isv_tau_r",
    "isv_tau_w",
];
/// Reward-term names, in the order of `StepInfo::terms`.
pub const REWARD_TERMS: [&str; 4] = [
    "reward_tracking",
    "reward_effort",
    "reward_action",
    "reward_termination",
];
/// Per-step info names (besides the reward terms and `metrics`).
pub const STEP_INFO: [&str; 7] = ["t", "xe", "ye", "ze", "diverged", "saturated", "metrics"];
/// Per-reset info names.
pub const RESET_INFO: [&str; 5] = ["t", "xe", "ye", "ze", "diverged"];

/// Key names (exported as `_core.keys()`).
#[derive(Serialize, Debug, Clone)]
pub struct Keys {
    /// [`METRIC_NAMES`].
    pub metrics: Vec<&'static str>,
    /// [`REWARD_TERMS`].
    pub reward_terms: Vec<&'static str>,
    /// [`STEP_INFO`].
    pub step_info: Vec<&'static str>,
    /// [`RESET_INFO`].
    pub reset_info: Vec<&'static str>,
    /// Constructor argument names ([`field_names`] of [`EnvArgs`]).
    pub env_args: Vec<&'static str>,
    /// Reset option names.
    pub reset_options: Vec<&'static str>,
    /// `simulate` argument names.
    pub simulate_args: Vec<&'static str>,
    /// Path family names.
    pub path_families: Vec<&'static str>,
    /// Disturbance family names.
    pub disturbance_families: Vec<&'static str>,
}

/// The key names.
pub fn keys() -> Keys {
    Keys {
        metrics: METRIC_NAMES.to_vec(),
        reward_terms: REWARD_TERMS.to_vec(),
        step_info: STEP_INFO.to_vec(),
        reset_info: RESET_INFO.to_vec(),
        env_args: field_names::<EnvArgs>().to_vec(),
        reset_options: field_names::<ResetOptions>().to_vec(),
        simulate_args: field_names::<SimulateArgs>().to_vec(),
        path_families: PathFamily::ALL.iter().map(|f| f.name()).collect(),
        disturbance_families: DisturbanceFamily::ALL.iter().map(|f| f.name()).collect(),
    }
}

/// The field names serde derives for a struct `T` (so they are never written twice).
pub fn field_names<T: DeserializeOwned>() -> &'static [&'static str] {
    struct Names(Option<&'static [&'static str]>);
    impl<'de> Deserializer<'de> for &mut Names {
        type Error = de::value::Error;
        fn deserialize_any<V: Visitor<'de>>(
            self,
            _: V,
        ) -> std::result::Result<V::Value, Self::Error> {
            Err(de::Error::custom("names only"))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> std::result::Result<V::Value, Self::Error> {
            self.0 = Some(fields);
            Err(de::Error::custom("names only"))
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes
            byte_buf option unit unit_struct newtype_struct seq tuple tuple_struct map enum
            identifier ignored_any
        }
    }
    let mut n = Names(None);
    let _ = T::deserialize(&mut n);
    n.0.unwrap_or(&[])
}

/// The paper's initial state (for the defaults' documentation).
pub const DEFAULT_INITIAL_STATE: [f64; 8] = PAPER_INITIAL_STATE;
