//! Value shapes shared by the argument sets: a number or numbers, family names or a
//! specification dict, a maximum or fixed deltas, and the checks of gains, deltas,
//! initial states, OPSMC weights and actuator limits.

use std::collections::BTreeMap;
use std::fmt;
use std::marker::PhantomData;

use serde::de::{self, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::batch::limits::*;
use crate::env::scenario::Family;
use crate::env::FamilySet;
use crate::error::{CoreError, Result};
use crate::physics::params::{Gains, Perturbation, COEFFICIENT_NAMES, GAIN_NAMES};

use super::parse::SUBPATH;
use super::ranges::{arr, check, check_all, count, fmt_list};
use super::specs::Tagged;

/// A number or a list of numbers (`residual_scale=2000` or `[2000, 1000, 500]`).
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(from = "OneOrMany", into = "Vec<f64>")]
pub struct Numbers(pub Vec<f64>);

#[derive(Deserialize)]
#[serde(untagged, expecting = "a number or a list of numbers")]
pub(super) enum OneOrMany {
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
    pub(super) fn three(&self, name: &str, key: &str) -> Result<[f64; 3]> {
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

pub(super) fn family_names<F: Family>() -> String {
    let v: Vec<String> = F::ALL.iter().map(|f| format!("{:?}", f.name())).collect();
    format!("\"mix\" (all), one of {}, or a list of them", v.join(", "))
}

pub(super) fn family<F: Family, E: de::Error>(s: &str) -> std::result::Result<Vec<F>, E> {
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

pub(super) fn gains_from(name: &str, map: &Option<BTreeMap<String, f64>>) -> Result<Gains> {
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

pub(super) fn deltas_from(name: &str, map: &BTreeMap<String, f64>) -> Result<Perturbation> {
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

pub(super) fn initial_state(name: &str, s: &[f64]) -> Result<[f64; 8]> {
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

pub(super) fn opsmc(name: &str, w: &[f64]) -> Result<[f64; 3]> {
    check_all(name, "opsmc_weights", w, Some(3))?;
    Ok(arr(w))
}

pub(super) fn tau_limits(name: &str, l: &Option<Vec<f64>>) -> Result<Option<[f64; 3]>> {
    match l {
        None => Ok(None),
        Some(l) => {
            check_all(name, "tau_limits", l, Some(3))?;
            Ok(Some(arr(l)))
        }
    }
}

pub(super) fn n_sub(name: &str, n: u32) -> Result<u32> {
    count(name, n as u64, 1, MAX_N_SUB as u64).map(|n| n as u32)
}
