//! The one helper that releases the GIL ([`detached`]): long calls run on a worker thread
//! while the caller's thread keeps handling signals, so Ctrl-C stops them, and a Rust
//! panic is caught before it could cross into Python.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::time::Duration;

use pyo3::prelude::*;

use crate::closed_loop::Cancel;
use crate::error::CoreError;

use super::errors::{panic_err, to_pyerr, InternalError};

/// Estimated work, in RK4 steps of the augmented ODE, from which a call runs on a worker
/// thread while the calling thread watches for signals (a shorter call ends soon enough
/// for Ctrl-C to wait for it).
pub(super) const LONG_CALL: f64 = 2e5;
/// How often a long call's caller re-attaches to check for signals.
pub(super) const SIGNAL_POLL: Duration = Duration::from_millis(20);

/// The one way into the core: runs `f` with the GIL released and turns its error into a
/// `ValueError` and a panic into an [`InternalError`]. `f` gets the call's own
/// cancellation token. A call whose estimated `cost` (RK4 steps, see [`LONG_CALL`]) is
/// large runs on a scoped worker thread while the calling thread re-attaches every
/// [`SIGNAL_POLL`] to run `check_signals`: on Ctrl-C it cancels that call's token, waits
/// for the worker (at most one control sample) and raises `KeyboardInterrupt`. Calls in
/// other threads hold other tokens and run on. A short call gets [`Cancel::never`].
pub(super) fn detached<T, F>(py: Python<'_>, cost: f64, f: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce(&Cancel) -> Result<T, CoreError> + Send,
{
    let r = if cost < LONG_CALL {
        py.detach(|| catch_unwind(AssertUnwindSafe(|| f(&Cancel::never()))))
    } else {
        interruptible(py, f)?
    };
    match r {
        Ok(r) => r.map_err(to_pyerr),
        Err(p) => Err(panic_err(p)),
    }
}

pub(super) type Caught<T> = std::thread::Result<Result<T, CoreError>>;

/// Runs `f` on a worker thread with a new token, which Ctrl-C cancels (see [`detached`]).
pub(super) fn interruptible<T, F>(py: Python<'_>, f: F) -> PyResult<Caught<T>>
where
    T: Send,
    F: FnOnce(&Cancel) -> Result<T, CoreError> + Send,
{
    let cancel = Cancel::new();
    let token = &cancel;
    std::thread::scope(|s| {
        let (tx, rx) = mpsc::sync_channel::<Caught<T>>(1);
        std::thread::Builder::new()
            .name("uuv-gym-call".into())
            .spawn_scoped(s, move || {
                let _ = tx.send(catch_unwind(AssertUnwindSafe(|| f(token))));
            })
            .map_err(|e| InternalError::new_err(format!("cannot start a worker thread: {e}")))?;
        let mut rx = rx;
        loop {
            let (back, got) = py.detach(move || {
                let got = rx.recv_timeout(SIGNAL_POLL);
                (rx, got)
            });
            rx = back;
            match got {
                Ok(r) => return Ok(r),
                Err(RecvTimeoutError::Timeout) => {
                    if let Err(e) = py.check_signals() {
                        cancel.cancel();
                        let _ = py.detach(move || rx.recv());
                        return Err(e);
                    }
                }
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(InternalError::new_err(
                        "uuv_gym internal error (please report): worker ended without a result",
                    ))
                }
            }
        }
    })
}
