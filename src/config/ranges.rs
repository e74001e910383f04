//! The float range table ([`ranges()`]) and the checks every configuration value passes:
//! finite and inside its row's closed interval, with the field path, the value and what is
//! allowed in the message. The ranges are chosen so that no accepted configuration
//! produces a non-finite value.

use serde::Serialize;

use crate::error::{fmt_num, CoreError, Result};

use super::env_args::EnvArgs;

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

pub(super) const fn r(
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

/// The rows of the loop configuration shared by `simulate` and the envs (the envs' own
/// rows are declared with their fields, [`EnvArgs::RANGES`]).
#[rustfmt::skip]
const LOOP_RANGES: &[Range] = &[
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
];

/// The rows of the path and disturbance specifications and the suites.
#[rustfmt::skip]
const SPEC_RANGES: &[Range] = &[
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

/// The range table: every float field's closed interval, unit and conditions (the
/// docs' table source, exported as `_core.ranges()`).
pub fn ranges() -> &'static [Range] {
    static ALL: std::sync::OnceLock<Vec<Range>> = std::sync::OnceLock::new();
    ALL.get_or_init(|| [LOOP_RANGES, EnvArgs::RANGES, SPEC_RANGES].concat())
}

pub(super) fn row(key: &str) -> Range {
    ranges()
        .iter()
        .find(|r| r.field == key)
        .copied()
        // An unknown key rejects every value (the tests check every key exists).
        .unwrap_or(r("", f64::NAN, f64::NAN, "", "no range declared"))
}

pub(super) fn allowed(r: &Range) -> String {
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

pub(super) fn fmt_list(xs: &[f64]) -> String {
    let v: Vec<String> = xs.iter().map(|x| fmt_num(*x)).collect();
    format!("[{}]", v.join(", "))
}

pub(super) fn arr<const N: usize>(xs: &[f64]) -> [f64; N] {
    let mut a = [0.0; N];
    for (o, x) in a.iter_mut().zip(xs) {
        *o = *x;
    }
    a
}

pub(super) fn range2(name: &str, key: &str, v: &[f64]) -> Result<[f64; 2]> {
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

pub(super) fn count(name: &str, n: u64, min: u64, max: u64) -> Result<u64> {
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
