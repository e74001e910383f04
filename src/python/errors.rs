//! Core errors and Rust panics as Python exceptions, in one place: configuration and
//! input errors are `ValueError`, a caught panic is `InternalError`.

use std::any::Any;

use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::error::CoreError;

use super::convert::cut;

create_exception!(
    _core,
    InternalError,
    PyRuntimeError,
    "An internal error of the uuv-gym core (a Rust panic caught at the boundary); please \
     report it. Never a configuration error: those are ValueError."
);

/// The one conversion of core errors into Python exceptions: every configuration or
/// input error is a `ValueError`.
/// Values are cut to about 80 characters, so no message echoes megabytes of input.
pub(super) fn to_pyerr(e: CoreError) -> PyErr {
    let e = match e {
        CoreError::InvalidParameter {
            name,
            value,
            allowed,
        } => CoreError::InvalidParameter {
            name: cut(&name, 80),
            value: cut(&value, 80),
            allowed: cut(&allowed, 2000),
        },
        e => e,
    };
    PyValueError::new_err(cut(&e.to_string(), 2400))
}

/// A caught panic's message.
pub(super) fn panic_msg(p: &(dyn Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// A caught panic as an [`InternalError`].
pub(super) fn panic_err(p: Box<dyn Any + Send>) -> PyErr {
    let msg = panic_msg(&*p);
    InternalError::new_err(format!("uuv_gym internal error (please report): {msg}"))
}
