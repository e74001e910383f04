//! The string names of the front ends' choices (scenario, controller, guidance,
//! derivative, observer gains, disturbance, render and autoreset modes) and the runtime
//! value each stands for.

use serde::de::{self, DeserializeOwned};
use serde::{Deserialize, Serialize};

use crate::env::ScenarioKind;
use crate::error::Result;
use crate::mission::paper::Scenario;
use crate::physics::disturbance::Disturbance;

use super::parse::from_deserializer;

macro_rules! names {
    ($(#[$m:meta])* $ty:ident => $rt:ty { $($v:ident = $s:literal => $val:expr),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
        pub enum $ty { $(#[serde(rename = $s)] #[doc = $s] $v),+ }
        impl $ty {
            /// The accepted names, in declaration order.
            pub const NAMES: &'static [&'static str] = &[$($s),+];

            /// The runtime value.
            pub fn value(self) -> $rt {
                match self { $($ty::$v => $val),+ }
            }
        }
    };
}

names!(
    /// An env scenario: "random" | "paper-line" | "paper-curve".
    EnvScenario => ScenarioKind {
        Random = "random" => ScenarioKind::Random,
        PaperLine = "paper-line" => ScenarioKind::Paper(Scenario::PaperLine),
        PaperCurve = "paper-curve" => ScenarioKind::Paper(Scenario::PaperCurve),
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

/// Parses a name of a string enum `T` (e.g. an [`ActionMode`]); the error names `field`.
pub fn from_str_name<T: DeserializeOwned>(field: &str, name: &str) -> Result<T> {
    from_deserializer(
        field,
        de::value::StrDeserializer::<de::value::Error>::new(name),
    )
}
