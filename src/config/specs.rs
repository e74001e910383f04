//! Fixed path and disturbance specifications (`{"type": "helix", ...}`), read with
//! their field paths, and their validation into a reference path (SPEC Section 3) or an
//! episode disturbance (SPEC Section 9).

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use super::parse::reword;
use super::values::{NoSpec, Numbers};

pub(super) fn default_p0() -> Vec<f64> {
    vec![0.0, 0.0, 20.0]
}

pub(super) fn one() -> f64 {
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

pub(super) fn tracked<T: DeserializeOwned>(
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
