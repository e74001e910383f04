//! The only pyo3/numpy module: converts Python arguments into core configurations, core
//! errors into Python exceptions (one place, `errors::to_pyerr`), and core outputs into NumPy
//! arrays without copying. Work runs with the GIL released through `gil::detached`, which
//! also keeps Rust panics from crossing into Python.

mod batch;
mod convert;
mod errors;
mod exports;
mod gil;
mod simulate;

use errors::{panic_msg, to_pyerr, InternalError};

use numpy::PyArray1;
use pyo3::exceptions::PyImportError;
use pyo3::prelude::*;

use crate::config;
use crate::math::lanes;
use crate::physics::params::{COEFFICIENT_NAMES, GAIN_NAMES};

/// Loads NumPy's C API (rust-numpy's capsule) now, once, instead of at the first array
/// a call returns. Loading it runs Python code (NumPy's version check); on the main
/// thread a pending Ctrl-C would raise `KeyboardInterrupt` inside it, which rust-numpy
/// turns into a panic, so a long call that finished just as Ctrl-C came would end in a
/// `PanicException` instead of `KeyboardInterrupt`. A helper thread runs no signal
/// handlers, so the load there cannot be interrupted.
fn load_numpy_api(py: Python<'_>) -> PyResult<()> {
    let loaded = py.detach(|| {
        std::thread::Builder::new()
            .name("uuv-gym-numpy".into())
            .spawn(|| {
                Python::attach(|py| {
                    PyArray1::<f64>::zeros(py, 0, false);
                })
            })
            .map_err(|e| format!("cannot start a thread: {e}"))?
            // A failed load panics in rust-numpy; the join catches it.
            .join()
            .map_err(|p| panic_msg(&*p))
    });
    loaded.map_err(|e| {
        PyImportError::new_err(format!("uuv_gym._core cannot load NumPy's C API: {e}"))
    })
}

/// The native module `uuv_gym._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    // An invalid or unsupported UUV_GYM_SIMD is refused at import, with its message.
    lanes::level_from_env().map_err(to_pyerr)?;
    load_numpy_api(py)?;
    m.add_class::<batch::BatchCore>()?;
    m.add_class::<batch::StepResult>()?;
    m.add("InternalError", py.get_type::<InternalError>())?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::paper_gains, m)?)?;
    m.add_function(wrap_pyfunction!(exports::defaults, m)?)?;
    m.add_function(wrap_pyfunction!(exports::observation_layout, m)?)?;
    m.add_function(wrap_pyfunction!(exports::keys, m)?)?;
    m.add_function(wrap_pyfunction!(exports::arg_docs, m)?)?;
    m.add_function(wrap_pyfunction!(exports::check_name, m)?)?;
    m.add_function(wrap_pyfunction!(exports::limits, m)?)?;
    m.add_function(wrap_pyfunction!(exports::ranges, m)?)?;
    m.add_function(wrap_pyfunction!(exports::parse_suite, m)?)?;
    m.add_function(wrap_pyfunction!(exports::simd_info, m)?)?;
    m.add_function(wrap_pyfunction!(exports::set_simd, m)?)?;
    m.add("PAPER_DURATION", crate::mission::paper::PAPER_DURATION)?;
    let k = config::keys();
    let front: &[&str] = &crate::env::FRONT_END_ARGS;
    let env_args: Vec<&str> = k
        .env_args
        .iter()
        .copied()
        .filter(|a| !front.contains(a))
        .collect();
    m.add("ENV_ARGS", env_args)?;
    let reset: Vec<&str> = k
        .reset_options
        .iter()
        .copied()
        .filter(|a| *a != "reset_mask")
        .collect();
    m.add("RESET_OPTIONS", reset)?;
    m.add("PATH_FAMILIES", k.path_families)?;
    m.add("DISTURBANCE_FAMILIES", k.disturbance_families)?;
    m.add("SCHEDULED_GAINS", crate::env::SCHEDULED_GAINS.to_vec())?;
    m.add("GAIN_NAMES", GAIN_NAMES.to_vec())?;
    m.add(
        "PAPER_INITIAL_STATE",
        crate::mission::paper::PAPER_INITIAL_STATE.to_vec(),
    )?;
    m.add(
        "DEFAULT_OPSMC_WEIGHTS",
        crate::physics::params::DEFAULT_OPSMC_WEIGHTS.to_vec(),
    )?;
    m.add("COEFFICIENT_NAMES", COEFFICIENT_NAMES.to_vec())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
