//! The only pyo3/numpy module: converts Python arguments into core configurations, core
//! errors into Python exceptions (one place, [`to_pyerr`]), and core outputs into NumPy
//! arrays without copying. Work runs with the GIL released through [`detached`], which
//! also keeps Rust panics from crossing into Python.

use std::collections::HashMap;
use std::panic::{catch_unwind, AssertUnwindSafe};

use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::control::ControllerKind;
use crate::disturbance::Disturbance;
use crate::error::CoreError;
use crate::observer::ObserverGainMode;
use crate::params::{Gains, Perturbation, COEFFICIENT_NAMES, GAIN_NAMES};
use crate::sim::{self, LoopConfig, Scenario, Trajectory};

/// The one conversion of core errors into Python exceptions: every configuration or
/// input error is a `ValueError`.
fn to_pyerr(e: CoreError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Runs `f` with the GIL released; a panic becomes a `RuntimeError`.
fn detached<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce() -> Result<T, CoreError> + Send,
{
    match py.detach(|| catch_unwind(AssertUnwindSafe(f))) {
        Ok(r) => r.map_err(to_pyerr),
        Err(p) => {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(PyRuntimeError::new_err(format!(
                "uuv_gym internal error (please report): {msg}"
            )))
        }
    }
}

/// Arguments of `simulate`, as extracted from Python.
#[allow(clippy::too_many_arguments)]
fn build_config(
    scenario: &str,
    controller: &str,
    t_final: Option<f64>,
    dt: f64,
    n_sub: i64,
    guidance: &str,
    derivative: &str,
    observer_gains: &str,
    gains: Option<HashMap<String, f64>>,
    opsmc_weights: Option<Vec<f64>>,
    tau_limits: Option<Vec<f64>>,
    perturbation: Option<HashMap<String, f64>>,
    disturbance: &str,
    initial_state: Option<Vec<f64>>,
) -> Result<(LoopConfig, f64), CoreError> {
    let sc = Scenario::parse(scenario)?;
    let mut cfg = LoopConfig::paper(sc, ControllerKind::parse(controller)?);
    let t_final = t_final.unwrap_or(sc.t_final());
    cfg.dt = dt;
    if !(1..=1_000_000).contains(&n_sub) {
        return Err(CoreError::invalid(
            "n_sub",
            n_sub,
            "an integer from 1 to 1000000",
        ));
    }
    cfg.n_sub = n_sub as u32;
    cfg.guidance = sim::parse_guidance(guidance)?;
    cfg.derivative = sim::parse_derivative(derivative)?;
    cfg.observer_gains = ObserverGainMode::parse(observer_gains)?;
    let mut g = Gains::paper();
    if let Some(map) = gains {
        let mut keys: Vec<_> = map.into_iter().collect();
        keys.sort_by(|a, b| a.0.cmp(&b.0));
        for (k, v) in keys {
            g.set(&k, v)?;
        }
    }
    cfg.gains = g;
    if let Some(w) = opsmc_weights {
        cfg.opsmc_weights = three("opsmc_weights", &w, "(w1, w2, w3)")?;
    }
    if let Some(l) = tau_limits {
        cfg.tau_limits = Some(three(
            "tau_limits",
            &l,
            "(tau_u_max, tau_r_max, tau_w_max)",
        )?);
    }
    let mut p = Perturbation::none();
    if let Some(map) = perturbation {
        let mut keys: Vec<_> = map.into_iter().collect();
        keys.sort_by(|a, b| a.0.cmp(&b.0));
        for (k, v) in keys {
            p.set(&k, v)?;
        }
    }
    cfg.perturbation = p;
    cfg.disturbance = Disturbance::parse(disturbance)?;
    if let Some(s) = initial_state {
        if s.len() != 8 || s.iter().any(|v| !v.is_finite()) {
            return Err(CoreError::invalid(
                "initial_state",
                format!("{s:?}"),
                "8 finite numbers x, y, z, psi, u, v, w, r",
            ));
        }
        cfg.initial_state.copy_from_slice(&s);
    }
    sim::n_samples(t_final, cfg.dt)?;
    cfg.validate()?;
    Ok((cfg, t_final))
}

fn three(name: &str, v: &[f64], what: &str) -> Result<[f64; 3], CoreError> {
    if v.len() != 3 {
        return Err(CoreError::invalid(
            name,
            format!("{v:?}"),
            format!("a sequence of 3 numbers {what}"),
        ));
    }
    Ok([v[0], v[1], v[2]])
}

fn metrics_dict<'py>(py: Python<'py>, m: &sim::Metrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in ["iae_xe", "iae_ye", "iae_ze"].iter().zip(m.iae) {
        d.set_item(k, v)?;
    }
    for (k, v) in ["isv_tau_u", "isv_tau_r", "isv_tau_w"].iter().zip(m.isv) {
        d.set_item(k, v)?;
    }
    Ok(d)
}

fn trajectory_dict<'py>(py: Python<'py>, tr: Trajectory) -> PyResult<Bound<'py, PyDict>> {
    let n = tr.len();
    let d = PyDict::new(py);
    let one =
        |d: &Bound<'py, PyDict>, k: &str, v: Vec<f64>| d.set_item(k, PyArray1::from_vec(py, v));
    let two = |d: &Bound<'py, PyDict>, k: &str, v: Vec<f64>, c: usize| -> PyResult<()> {
        d.set_item(k, PyArray1::from_vec(py, v).reshape([n, c])?)
    };
    d.set_item("metrics", metrics_dict(py, &tr.metrics)?)?;
    d.set_item("diverged", tr.diverged)?;
    d.set_item("t_end", tr.t_end)?;
    d.set_item(
        "final_state",
        PyArray1::from_vec(py, tr.final_state.to_vec()),
    )?;
    one(&d, "t", tr.t)?;
    two(&d, "state", tr.state, 8)?;
    one(&d, "xe", tr.xe)?;
    one(&d, "ye", tr.ye)?;
    one(&d, "ze", tr.ze)?;
    one(&d, "psi_d", tr.psi_d)?;
    one(&d, "u_d", tr.u_d)?;
    one(&d, "psi_ref", tr.psi_ref)?;
    one(&d, "r_ref", tr.r_ref)?;
    one(&d, "rdot_ref", tr.rdot_ref)?;
    one(&d, "u_ref", tr.u_ref)?;
    one(&d, "udot_ref", tr.udot_ref)?;
    two(&d, "p_d", tr.p_d, 3)?;
    two(&d, "tau_nom", tr.tau_nom, 3)?;
    two(&d, "tau", tr.tau, 3)?;
    two(&d, "f", tr.f, 4)?;
    two(&d, "fhat", tr.fhat, 4)?;
    Ok(d)
}

/// Runs one closed loop and returns its recorded arrays and metrics as a dict.
#[pyfunction]
#[pyo3(signature = (scenario, controller, t_final=None, dt=0.1, n_sub=2, guidance="ppg",
    derivative="filter", observer_gains="default", gains=None, opsmc_weights=None,
    tau_limits=None, perturbation=None, disturbance="paper", initial_state=None, record=true))]
#[allow(clippy::too_many_arguments)]
fn simulate<'py>(
    py: Python<'py>,
    scenario: &str,
    controller: &str,
    t_final: Option<f64>,
    dt: f64,
    n_sub: i64,
    guidance: &str,
    derivative: &str,
    observer_gains: &str,
    gains: Option<HashMap<String, f64>>,
    opsmc_weights: Option<Vec<f64>>,
    tau_limits: Option<Vec<f64>>,
    perturbation: Option<HashMap<String, f64>>,
    disturbance: &str,
    initial_state: Option<Vec<f64>>,
    record: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let (cfg, t_final) = build_config(
        scenario,
        controller,
        t_final,
        dt,
        n_sub,
        guidance,
        derivative,
        observer_gains,
        gains,
        opsmc_weights,
        tau_limits,
        perturbation,
        disturbance,
        initial_state,
    )
    .map_err(to_pyerr)?;
    let tr = detached(py, move || sim::simulate(&cfg, t_final, record))?;
    trajectory_dict(py, tr)
}

/// The paper's gains as a dict.
#[pyfunction]
fn paper_gains(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in GAIN_NAMES.iter().zip(Gains::paper().as_array()) {
        d.set_item(k, v)?;
    }
    Ok(d)
}

/// The native module `uuv_gym._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(paper_gains, m)?)?;
    m.add("GAIN_NAMES", GAIN_NAMES.to_vec())?;
    m.add("COEFFICIENT_NAMES", COEFFICIENT_NAMES.to_vec())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
