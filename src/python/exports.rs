//! The core's exports: defaults, names, observation layouts, ranges, limits, the parsed
//! suite and the SIMD dispatch level, so that the Python package repeats none of them.

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use pythonize::Depythonizer;

use crate::config;
use crate::error::CoreError;
use crate::math::lanes::{self, Level};

use super::convert::{from_py, int_arg, normalise, short_repr, to_py, with_value};
use super::errors::to_pyerr;

/// Every argument's default: `{"paper_duration", "simulate", "env", "reset"}`.
#[pyfunction]
pub(super) fn defaults(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    to_py(py, &config::defaults())
}

/// The observation layout of `mode`: one dict per entry (index, name, quantity, scale,
/// unit, low, high).
#[pyfunction]
pub(super) fn observation_layout<'py>(
    py: Python<'py>,
    mode: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let mode: String = from_py(mode, "mode")?;
    to_py(py, &config::observation_layout(&mode).map_err(to_pyerr)?)
}

/// Key names: metrics, reward terms, step and reset info, argument and family names.
/// `_core.check_name(field, value)`: the rule for the names of suites, groups and
/// experiments; `ValueError` naming `field` when `value` breaks it.
#[pyfunction]
pub(super) fn check_name(field: &str, value: &str) -> PyResult<()> {
    config::check_name(field, value).map_err(to_pyerr)
}

/// `_core.arg_docs()`: name, type and description of every env constructor argument.
#[pyfunction]
pub(super) fn arg_docs(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    to_py(py, &config::arg_docs())
}

#[pyfunction]
pub(super) fn keys(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    to_py(py, &config::keys())
}

/// The documented resource caps.
#[pyfunction]
pub(super) fn limits(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    to_py(py, &crate::batch::limits::limits())
}

/// The float range table: one dict per field (field, min, max, unit, note).
#[pyfunction]
pub(super) fn ranges(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    to_py(py, &config::ranges())
}

/// Validates a bench suite and returns it resolved (defaults filled); `rows` is the
/// number of result rows (controllers) the bench keeps per episode (for the memory cap).
#[pyfunction]
#[pyo3(signature = (suite, rows=None))]
pub(super) fn parse_suite<'py>(
    py: Python<'py>,
    suite: &Bound<'py, PyAny>,
    rows: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let rows = match rows.filter(|r| !r.is_none()) {
        None => 1,
        Some(r) => int_arg(r, "rows", 1, 1 << 20)?,
    };
    let obj = normalise(suite, "")?;
    let mut de = Depythonizer::from_object(&obj);
    let spec = config::parse_suite_for(&mut de, rows).map_err(|e| to_pyerr(with_value(e, &obj)))?;
    to_py(py, &spec)
}

/// The SIMD dispatch level: `{"active", "detected", "available", "lanes"}` (the level in
/// use, the best one of this CPU, every one this CPU runs, lowest first, and the vehicles
/// the active level's batch steps together). At avx2 and avx512, `simulate` and the
/// single env run code compiled for AVX2 too (the same bits).
#[pyfunction]
pub(super) fn simd_info(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let active = lanes::level();
    let d = PyDict::new(py);
    d.set_item("active", active.name())?;
    d.set_item("detected", Level::detected().name())?;
    let available: Vec<&str> = Level::available().iter().map(|l| l.name()).collect();
    d.set_item("available", available)?;
    d.set_item("lanes", active.lanes())?;
    Ok(d)
}

/// What `set_simd` accepts, for its messages.
pub(super) fn simd_allowed() -> String {
    let names = |v: &[Level]| {
        v.iter()
            .map(|l| format!("{:?}", l.name()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    format!(
        "one of {} that this CPU supports ({}), or None (the {} or detected level)",
        names(&Level::ALL),
        names(&Level::available()),
        lanes::SIMD_ENV_VAR
    )
}

/// Forces the SIMD dispatch level of every later batch step, `simulate` and single-env
/// step: "scalar", "avx2" or
/// "avx512" (one this CPU supports), or `None` for the default (`UUV_GYM_SIMD` when set,
/// else the detected level). An invalid or unsupported level is a `ValueError` and
/// changes nothing. Results are bitwise the same at every level.
#[pyfunction]
#[pyo3(signature = (level))]
pub(super) fn set_simd(level: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
    let l = match level.filter(|l| !l.is_none()) {
        None => lanes::level_from_env().map_err(to_pyerr)?,
        Some(obj) => {
            let bad = || to_pyerr(CoreError::invalid("level", short_repr(obj), simd_allowed()));
            let name = obj
                .cast::<PyString>()
                .map_err(|_| bad())?
                .to_str()
                .map_err(|_| bad())?
                .to_owned();
            let l = Level::parse(&name).map_err(|_| bad())?;
            if !l.supported() {
                return Err(bad());
            }
            l
        }
    };
    lanes::set_level(l).map_err(to_pyerr)
}
