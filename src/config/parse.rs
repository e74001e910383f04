//! The entry point of every front end ([`from_deserializer`]): shape errors become
//! [`CoreError::Config`] with the field path, the value and what the field allows.

use serde::{Deserialize, Deserializer};

use crate::batch::limits::*;
use crate::error::{CoreError, Result};

use super::ranges::{allowed, ranges};
use super::suite::episodes_cap;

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
pub(super) const SUBPATH: &str = "\u{1}";

/// What the field at `path` (e.g. `group[0].episodes`, `path.speed`) allows, from its own
/// range: the integer fields' bounds and the float range table ([`ranges()`]). None for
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
    ranges()
        .iter()
        .find(|r| r.field == key || r.field == last)
        .map(allowed)
}

/// serde's messages in the core's form "got ...; allowed: ..."; `field` is what the
/// field allows from its own range ([`field_allowed`]), preferred over serde's type name
/// for numbers.
pub(super) fn reword(msg: &str, field: Option<String>) -> String {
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
