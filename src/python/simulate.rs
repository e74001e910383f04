//! `_core.simulate` and `_core.paper_gains`: one recorded or unrecorded run of the paper's
//! closed loop (SPEC Section 11), its arrays handed to NumPy without copying from pooled
//! buffers.

use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::closed_loop::pool;
use crate::closed_loop::{self, Trajectory};
use crate::config;
use crate::physics::params::{Gains, GAIN_NAMES};

use super::convert::from_py;
use super::errors::to_pyerr;
use super::errors::InternalError;
use super::gil::detached;

pub(super) fn metrics_dict<'py>(
    py: Python<'py>,
    m: &closed_loop::Metrics,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in config::METRIC_NAMES.iter().zip(m.iae.iter().chain(&m.isv)) {
        d.set_item(k, v)?;
    }
    Ok(d)
}

/// The memory of recorded arrays handed to NumPy (their `base`): a buffer of
/// [`pool::RECORDING`], returned to the pool when the last array on it is freed, so the
/// next recorded run writes into resident pages (see [`crate::closed_loop::pool`]). Never mutated
/// after construction (frozen), so the arrays' data pointer stays valid while they live.
#[pyclass(module = "uuv_gym._core", frozen)]
pub(super) struct PooledBuffer {
    pub(super) data: Vec<f64>,
}

impl Drop for PooledBuffer {
    fn drop(&mut self) {
        pool::RECORDING.give(std::mem::take(&mut self.data));
    }
}

/// `data` as an array of `cols` columns (1-D when `cols` is 0) on a [`PooledBuffer`].
pub(super) fn pooled_array<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    cols: usize,
) -> PyResult<Bound<'py, PyAny>> {
    use numpy::ndarray::{ArrayView1, ArrayView2};
    let owner = Bound::new(py, PooledBuffer { data })?;
    let v = &owner.get().data[..];
    let base = owner.clone().into_any();
    // SAFETY: `base` owns the buffer `v` views and is the array's base object, so the
    // buffer lives as long as the array; it is frozen, so it is never reallocated.
    if cols == 0 {
        return Ok(unsafe { PyArray1::borrow_from_array(&ArrayView1::from(v), base) }.into_any());
    }
    let view = ArrayView2::from_shape((v.len() / cols, cols), v)
        .map_err(|e| InternalError::new_err(format!("recorded array shape: {e}")))?;
    // SAFETY: as above.
    Ok(unsafe { PyArray2::borrow_from_array(&view, base) }.into_any())
}

pub(super) fn trajectory_dict<'py>(
    py: Python<'py>,
    tr: Trajectory,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("metrics", metrics_dict(py, &tr.metrics)?)?;
    d.set_item("diverged", tr.diverged)?;
    d.set_item("t_end", tr.t_end)?;
    d.set_item(
        "final_state",
        PyArray1::from_vec(py, tr.final_state.to_vec()),
    )?;
    let arrays = [
        ("t", tr.t, 0),
        ("state", tr.state, 8),
        ("xe", tr.xe, 0),
        ("ye", tr.ye, 0),
        ("ze", tr.ze, 0),
        ("psi_d", tr.psi_d, 0),
        ("u_d", tr.u_d, 0),
        ("psi_ref", tr.psi_ref, 0),
        ("r_ref", tr.r_ref, 0),
        ("rdot_ref", tr.rdot_ref, 0),
        ("u_ref", tr.u_ref, 0),
        ("udot_ref", tr.udot_ref, 0),
        ("p_d", tr.p_d, 3),
        ("tau_nom", tr.tau_nom, 3),
        ("tau", tr.tau, 3),
        ("f", tr.f, 4),
        ("fhat", tr.fhat, 4),
    ];
    for (key, data, cols) in arrays {
        d.set_item(key, pooled_array(py, data, cols)?)?;
    }
    Ok(d)
}

/// Runs one closed loop and returns its recorded arrays and metrics as a dict.
#[pyfunction]
#[pyo3(signature = (scenario, controller, **kwargs))]
pub(super) fn simulate<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    controller: &Bound<'py, PyAny>,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = match kwargs {
        Some(k) => k.copy()?,
        None => PyDict::new(py),
    };
    d.set_item("scenario", scenario)?;
    d.set_item("controller", controller)?;
    let args: config::SimulateArgs = from_py(d.as_any(), "simulate")?;
    let (cfg, t_final, record) = args.loop_config().map_err(to_pyerr)?;
    let cost = (t_final / cfg.dt) * cfg.n_sub as f64;
    let tr = detached(py, cost, move |cancel| {
        let alloc = |n| pool::RECORDING.take(n);
        closed_loop::simulate_into(&cfg, t_final, record, alloc, cancel)
    })?;
    trajectory_dict(py, tr)
}

/// The paper's gains as a dict.
#[pyfunction]
pub(super) fn paper_gains(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in GAIN_NAMES.iter().zip(Gains::paper().as_array()) {
        d.set_item(k, v)?;
    }
    Ok(d)
}
