//! The only pyo3/numpy module: converts Python arguments into core configurations, core
//! errors into Python exceptions (one place, [`to_pyerr`]), and core outputs into NumPy
//! arrays without copying. Work runs with the GIL released through [`detached`], which
//! also keeps Rust panics from crossing into Python.

use std::any::Any;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::time::Duration;

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::create_exception;
use pyo3::exceptions::{PyImportError, PyKeyboardInterrupt, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{
    PyBool, PyBytes, PyDict, PyFloat, PyFrozenSet, PyInt, PyList, PySet, PyString, PyTuple,
};
use pythonize::Depythonizer;
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::batch::{Autoreset, Batch, EnvOut};
use crate::closed_loop::pool;
use crate::closed_loop::{self, Trajectory};
use crate::config;
use crate::env::{ActionMode, StepInfo};
use crate::error::CoreError;
use crate::math::lanes::{self, Level};
use crate::physics::params::{Gains, COEFFICIENT_NAMES, GAIN_NAMES};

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
fn to_pyerr(e: CoreError) -> PyErr {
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
fn panic_msg(p: &(dyn Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// A caught panic as an [`InternalError`].
fn panic_err(p: Box<dyn Any + Send>) -> PyErr {
    let msg = panic_msg(&*p);
    InternalError::new_err(format!("uuv_gym internal error (please report): {msg}"))
}

/// Estimated work, in RK4 steps of the augmented ODE (about 130 ns each), from which a
/// call runs on a worker thread while the calling thread watches for signals.
const LONG_CALL: f64 = 2e5;
/// How often a long call's caller re-attaches to check for signals.
const SIGNAL_POLL: Duration = Duration::from_millis(20);
/// Incremented at every interruption: a call that overlapped one discards its result.
static INTERRUPTS: AtomicU64 = AtomicU64::new(0);

/// The one way into the core: runs `f` with the GIL released and turns its error into a
/// `ValueError` and a panic into an [`InternalError`]. A call whose estimated `cost`
/// (RK4 steps, see [`LONG_CALL`]) is large runs on a scoped worker thread while the
/// calling thread re-attaches every [`SIGNAL_POLL`] to run `check_signals`: on Ctrl-C it
/// asks the core to stop ([`closed_loop::set_interrupt`]), waits for the worker (at most one
/// control sample) and raises `KeyboardInterrupt`. Calls in other threads that overlap
/// an interruption raise `KeyboardInterrupt` too (the core stopped them early).
fn detached<T, F>(py: Python<'_>, cost: f64, f: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce() -> Result<T, CoreError> + Send,
{
    let epoch = INTERRUPTS.load(Ordering::SeqCst);
    let r = if cost < LONG_CALL {
        py.detach(|| catch_unwind(AssertUnwindSafe(f)))
    } else {
        interruptible(py, f)?
    };
    if INTERRUPTS.load(Ordering::SeqCst) != epoch {
        return Err(PyKeyboardInterrupt::new_err(
            "a long uuv_gym call was interrupted (Ctrl-C) while this one ran",
        ));
    }
    match r {
        Ok(r) => r.map_err(to_pyerr),
        Err(p) => Err(panic_err(p)),
    }
}

type Caught<T> = std::thread::Result<Result<T, CoreError>>;

fn interruptible<T, F>(py: Python<'_>, f: F) -> PyResult<Caught<T>>
where
    T: Send,
    F: FnOnce() -> Result<T, CoreError> + Send,
{
    std::thread::scope(|s| {
        let (tx, rx) = mpsc::sync_channel::<Caught<T>>(1);
        std::thread::Builder::new()
            .name("uuv-gym-call".into())
            .spawn_scoped(s, move || {
                let _ = tx.send(catch_unwind(AssertUnwindSafe(f)));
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
                        INTERRUPTS.fetch_add(1, Ordering::SeqCst);
                        closed_loop::set_interrupt(true);
                        let _ = py.detach(move || rx.recv());
                        closed_loop::set_interrupt(false);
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

/// A cut `repr` of a Python value for messages (never megabytes, never failing).
fn short_repr(obj: &Bound<'_, PyAny>) -> String {
    let r = obj
        .repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| format!("<{}>", type_name(obj)));
    cut(&r, 80)
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "object".into())
}

/// `s` cut to at most `n` characters (with "...").
fn cut(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        let head: String = s.chars().take(n.saturating_sub(3)).collect();
        format!("{head}...")
    }
}

/// Deepest nesting of dicts and sequences an argument may have.
const MAX_DEPTH: usize = 16;
/// Most dict entries and sequence items an argument may hold in all.
const MAX_ITEMS: usize = 100_000;
/// Whether `obj` is a Python bool or a NumPy bool scalar.
fn is_plain_bool(obj: &Bound<'_, PyAny>) -> PyResult<bool> {
    if obj.is_instance_of::<PyBool>() {
        return Ok(true);
    }
    if obj.hasattr("dtype")? && obj.hasattr("tolist")? {
        let ndim: usize = obj.getattr("ndim")?.extract().unwrap_or(1);
        return Ok(ndim == 0 && obj.call_method0("tolist")?.is_instance_of::<PyBool>());
    }
    Ok(false)
}

/// Fields whose values are bools (everywhere else a bool is rejected: not a number).
const BOOL_FIELDS: [&str; 2] = ["record", "reset_mask"];

/// The pre-check of every argument before `pythonize` sees it: nesting at most
/// [`MAX_DEPTH`] levels, no self-reference, at most [`MAX_ITEMS`] entries, str keys, no
/// sets where sequences are expected and no bools where numbers are expected (pythonize
/// would read a set as a sequence and `True` as 1). NumPy arrays and scalars become
/// lists and Python scalars. Returns the value to convert (`obj` itself when nothing was
/// replaced). Errors are `ValueError`s naming the field path.
fn normalise<'py>(obj: &Bound<'py, PyAny>, path: &str) -> PyResult<Bound<'py, PyAny>> {
    let mut w = Walk {
        stack: Vec::new(),
        items: 0,
    };
    Ok(w.value(obj, path, false)?.unwrap_or_else(|| obj.clone()))
}

struct Walk {
    stack: Vec<usize>,
    items: usize,
}

impl Walk {
    fn bad(&self, obj: &Bound<'_, PyAny>, path: &str, allowed: &str) -> PyErr {
        let at = if path.is_empty() { "argument" } else { path };
        to_pyerr(CoreError::invalid(at, short_repr(obj), allowed))
    }

    fn count(&mut self, obj: &Bound<'_, PyAny>, path: &str) -> PyResult<()> {
        self.items += 1;
        if self.items > MAX_ITEMS {
            return Err(self.bad(obj, path, &format!("at most {MAX_ITEMS} entries in all")));
        }
        Ok(())
    }

    /// `Some(replacement)` when the value (or something inside) was replaced.
    fn value<'py>(
        &mut self,
        obj: &Bound<'py, PyAny>,
        path: &str,
        bools: bool,
    ) -> PyResult<Option<Bound<'py, PyAny>>> {
        if obj.is_none() {
            return Ok(None);
        }
        if obj.is_instance_of::<PyString>() {
            if bools {
                // pythonize would read "all" as the sequence of its (truthy) characters.
                return Err(self.bad(obj, path, "a bool or a list of bools"));
            }
            return Ok(None);
        }
        if obj.is_instance_of::<PyBool>() {
            if bools {
                return Ok(None);
            }
            return Err(self.bad(obj, path, "a number (a bool is not a number)"));
        }
        if obj.is_instance_of::<PyInt>() || obj.is_instance_of::<PyFloat>() {
            if bools {
                return Err(self.bad(obj, path, "a bool (True or False)"));
            }
            return Ok(None);
        }
        if obj.is_instance_of::<PySet>() || obj.is_instance_of::<PyFrozenSet>() {
            return Err(self.bad(obj, path, "a list or tuple (a set has no order)"));
        }
        // No argument is binary data: pythonize would read bytes as a sequence of ints.
        if obj.is_instance_of::<PyBytes>()
            || obj.is_instance_of::<pyo3::types::PyByteArray>()
            || obj.is_instance_of::<pyo3::types::PyMemoryView>()
        {
            return Err(self.bad(
                obj,
                path,
                "a number, a string, a list or a dict (not bytes)",
            ));
        }
        let is_dict = obj.is_instance_of::<PyDict>();
        let is_seq = obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>();
        if !is_dict && !is_seq {
            // NumPy arrays and scalars: their plain Python form, checked in turn.
            if obj.hasattr("tolist")? && obj.hasattr("dtype")? {
                let plain = obj.call_method0("tolist")?;
                return Ok(Some(self.value(&plain, path, bools)?.unwrap_or(plain)));
            }
            return Ok(None); // pythonize reports its type
        }
        let id = obj.as_ptr() as usize;
        if self.stack.contains(&id) {
            return Err(self.bad(obj, path, "a value that does not contain itself"));
        }
        if self.stack.len() >= MAX_DEPTH {
            return Err(self.bad(
                obj,
                path,
                &format!("values nested at most {MAX_DEPTH} levels deep"),
            ));
        }
        self.stack.push(id);
        let out = if let Ok(d) = obj.cast::<PyDict>() {
            let mut new: Vec<(Bound<'py, PyAny>, Bound<'py, PyAny>)> = Vec::new();
            let mut changed = false;
            for (k, v) in d.iter() {
                self.count(obj, path)?;
                let Ok(key) = k.cast::<PyString>() else {
                    let at = if path.is_empty() {
                        "argument name"
                    } else {
                        path
                    };
                    return Err(to_pyerr(CoreError::invalid(
                        cut(at, 80),
                        format!("a key {}", short_repr(&k)),
                        "str keys",
                    )));
                };
                let key_s = key.to_cow().map(|c| cut(&c, 40)).unwrap_or_default();
                let sub = if path.is_empty() {
                    key_s.clone()
                } else {
                    format!("{path}.{key_s}")
                };
                let b = bools || BOOL_FIELDS.contains(&key_s.as_str());
                if key_s == "record" && !is_plain_bool(&v)? {
                    // pythonize reads any object as a bool by its truthiness.
                    return Err(self.bad(&v, &sub, "a bool (True or False)"));
                }
                match self.value(&v, &sub, b)? {
                    Some(r) => {
                        changed = true;
                        new.push((k, r));
                    }
                    None => new.push((k, v)),
                }
            }
            if changed {
                let nd = PyDict::new(obj.py());
                for (k, v) in new {
                    nd.set_item(k, v)?;
                }
                Some(nd.into_any())
            } else {
                None
            }
        } else {
            let mut new: Vec<Bound<'py, PyAny>> = Vec::new();
            let mut changed = false;
            for (i, v) in obj.try_iter()?.enumerate() {
                self.count(obj, path)?;
                let v = v?;
                match self.value(&v, &format!("{path}[{i}]"), bools)? {
                    Some(r) => {
                        changed = true;
                        new.push(r);
                    }
                    None => new.push(v),
                }
            }
            if changed {
                Some(PyList::new(obj.py(), new)?.into_any())
            } else {
                None
            }
        };
        self.stack.pop();
        Ok(out)
    }
}

/// Converts a Python argument set into the core's typed configuration `T` (one of
/// [`config::SimulateArgs`], [`config::EnvArgs`], [`config::ResetOptions`],
/// [`config::SuiteSpec`]) with `pythonize`, after [`normalise`]. `what` names the whole
/// set in messages about its top level.
fn from_py<T: DeserializeOwned>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<T> {
    let obj = normalise(obj, "")?;
    let mut de = Depythonizer::from_object(&obj);
    config::from_deserializer::<T, _>(what, &mut de).map_err(|e| to_pyerr(with_value(e, &obj)))
}

/// A shape error whose message does not show the value (e.g. pythonize's
/// "OverflowError: out of range integral type conversion attempted") gets the value at
/// its field path, cut, so that every message names the path, the value and what is
/// wrong.
fn with_value(e: CoreError, root: &Bound<'_, PyAny>) -> CoreError {
    const OTHER: &str = "got a value of another type; ";
    let CoreError::Config { path, message } = e else {
        return e;
    };
    let rest = if let Some(r) = message.strip_prefix(OTHER) {
        r.to_string()
    } else if !message.contains("got ") {
        // serde's "..., expected X" as this crate's "...; allowed: X".
        message.replacen(", expected ", "; allowed: ", 1)
    } else {
        return CoreError::Config { path, message };
    };
    let Some(v) = lookup(root, &path) else {
        return CoreError::Config { path, message };
    };
    let rest = if rest.contains("OverflowError") {
        // pythonize's conversion error of an int out of the field's integer type.
        if v.lt(0).unwrap_or(false) {
            "allowed: a non-negative integer in the field's range".to_string()
        } else {
            "allowed: a smaller integer (the field's range)".to_string()
        }
    } else {
        rest
    };
    // Strings as the core shows them ("two"), everything else as its repr; both cut.
    let shown = match v.cast::<PyString>() {
        Ok(st) => format!("{:?}", cut(&st.to_cow().unwrap_or_default(), 78)),
        Err(_) => short_repr(&v),
    };
    CoreError::Config {
        message: format!("got {shown}; {rest}"),
        path,
    }
}

/// The value at a field path such as `path.waypoints[2]` inside `root`.
fn lookup<'py>(root: &Bound<'py, PyAny>, path: &str) -> Option<Bound<'py, PyAny>> {
    let mut cur = root.clone();
    for part in path.split('.') {
        let (key, rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if !key.is_empty() {
            cur = cur.cast::<PyDict>().ok()?.get_item(key).ok()??;
        }
        for idx in rest.split('[').filter(|x| !x.is_empty()) {
            let i: usize = idx.trim_end_matches(']').parse().ok()?;
            cur = cur.get_item(i).ok()?;
        }
    }
    Some(cur)
}

/// A core value as a Python object (dicts, lists, floats, str, None).
fn to_py<'py, T: Serialize>(py: Python<'py>, v: &T) -> PyResult<Bound<'py, PyAny>> {
    pythonize::pythonize(py, v).map_err(|e| InternalError::new_err(e.to_string()))
}

/// An integer argument (a Python int or NumPy integer, not a bool) in `[lo, hi]`;
/// anything else is a `ValueError` naming `name`.
fn int_arg(obj: &Bound<'_, PyAny>, name: &str, lo: u64, hi: u64) -> PyResult<u64> {
    let bad = || {
        to_pyerr(CoreError::invalid(
            name,
            short_repr(obj),
            format!("an integer from {lo} to {hi}"),
        ))
    };
    if obj.is_instance_of::<PyBool>() {
        return Err(bad());
    }
    match obj.extract::<u64>() {
        Ok(v) if (lo..=hi).contains(&v) => Ok(v),
        _ => Err(bad()),
    }
}

fn metrics_dict<'py>(py: Python<'py>, m: &closed_loop::Metrics) -> PyResult<Bound<'py, PyDict>> {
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
struct PooledBuffer {
    data: Vec<f64>,
}

impl Drop for PooledBuffer {
    fn drop(&mut self) {
        pool::RECORDING.give(std::mem::take(&mut self.data));
    }
}

/// `data` as an array of `cols` columns (1-D when `cols` is 0) on a [`PooledBuffer`].
fn pooled_array<'py>(py: Python<'py>, data: Vec<f64>, cols: usize) -> PyResult<Bound<'py, PyAny>> {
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

fn trajectory_dict<'py>(py: Python<'py>, tr: Trajectory) -> PyResult<Bound<'py, PyDict>> {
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
fn simulate<'py>(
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
    let tr = detached(py, cost, move || {
        closed_loop::simulate_into(&cfg, t_final, record, |n| pool::RECORDING.take(n))
    })?;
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

/// A batch of environments in the core (see `uuv_gym.vector`). The single-env classes use
/// a batch of one.
///
/// Autoreset modes (`autoreset_mode` of the config): "next-step" (Gymnasium's default),
/// "same-step", and "park" (no autoreset, for evaluations that keep each env's first
/// episode): the step that ends an episode reports it as usual (`terminated` or
/// `truncated`, `info["ended"]`); from the next step on the env is parked, never stepped
/// (its action is ignored and it costs nothing) until `reset` selects it (`mask`). A
/// parked row repeats the ended episode's final observation and its last `t`, errors,
/// `diverged`, `metrics` and `saturated`, with zero reward and reward terms,
/// `terminated`, `truncated`, `ended` and `was_reset` false and `info["parked"]` true.
#[pyclass(module = "uuv_gym._core")]
struct BatchCore {
    inner: Batch,
    /// A step was interrupted (Ctrl-C) half-way: the envs must be reset before stepping.
    interrupted: bool,
    /// Env 0's track since the last [`BatchCore::take_track`] (t, x, y, z, x_d, y_d, z_d
    /// per decision of `step_single`), kept only while rendering asks for it.
    track: Option<Vec<[f64; 7]>>,
}

/// Estimated cost of resetting or creating one env, in RK4 steps (see [`LONG_CALL`]).
const RESET_COST: f64 = 50.0;

/// Outcome of [`BatchCore::step_single`]: observation, reward, flags and the info dict,
/// with the position and reference position kept for rendering.
#[pyclass(module = "uuv_gym._core", frozen)]
struct StepResult {
    /// Observation (obs_dim,) float32.
    #[pyo3(get)]
    obs: Py<PyArray1<f32>>,
    /// Reward of the decision.
    #[pyo3(get)]
    reward: f64,
    /// The episode ended inside the decision (envelope or error bounds).
    #[pyo3(get)]
    terminated: bool,
    /// The episode reached its decision limit.
    #[pyo3(get)]
    truncated: bool,
    /// Time of the new sample [s].
    #[pyo3(get)]
    t: f64,
    info: StepInfo,
}

#[pymethods]
impl StepResult {
    /// The single env's step info: reward terms, ``t``, ``xe``, ``ye``, ``ze``,
    /// ``diverged``, ``saturated`` and ``metrics`` (the episode so far).
    #[getter]
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let i = &self.info;
        let d = PyDict::new(py);
        for (k, v) in REWARD_TERMS.iter().zip(i.terms) {
            d.set_item(k, v)?;
        }
        d.set_item("t", i.t)?;
        d.set_item("xe", i.errors[0])?;
        d.set_item("ye", i.errors[1])?;
        d.set_item("ze", i.errors[2])?;
        d.set_item("diverged", i.diverged)?;
        d.set_item("saturated", i.saturated)?;
        d.set_item("metrics", metrics_dict(py, &i.metrics)?)?;
        Ok(d)
    }
}

use config::REWARD_TERMS;

fn out_dict<'py>(
    py: Python<'py>,
    out: &[EnvOut],
    final_obs: Option<(Vec<f32>, usize)>,
) -> PyResult<Bound<'py, PyDict>> {
    let n = out.len();
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&EnvOut) -> f64| PyArray1::from_vec(py, out.iter().map(f).collect());
    let bcol = |f: &dyn Fn(&EnvOut) -> bool| PyArray1::from_vec(py, out.iter().map(f).collect());
    for (j, k) in REWARD_TERMS.iter().enumerate() {
        d.set_item(k, col(&|o| o.info.terms[j]))?;
    }
    d.set_item("t", col(&|o| o.info.t))?;
    d.set_item("xe", col(&|o| o.info.errors[0]))?;
    d.set_item("ye", col(&|o| o.info.errors[1]))?;
    d.set_item("ze", col(&|o| o.info.errors[2]))?;
    d.set_item("diverged", bcol(&|o| o.info.diverged))?;
    d.set_item("ended", bcol(&|o| o.ended))?;
    d.set_item("was_reset", bcol(&|o| o.was_reset))?;
    d.set_item("parked", bcol(&|o| o.parked))?;
    // int64, as Gymnasium batches the single env's Python int.
    d.set_item(
        "saturated",
        PyArray1::from_vec(
            py,
            out.iter()
                .map(|o| i64::try_from(o.info.saturated).unwrap_or(i64::MAX))
                .collect::<Vec<i64>>(),
        ),
    )?;
    // The new episode's first sample where this step reset an env.
    d.set_item("reset_t", col(&|o| o.reset_info.0))?;
    d.set_item("reset_xe", col(&|o| o.reset_info.1[0]))?;
    d.set_item("reset_ye", col(&|o| o.reset_info.1[1]))?;
    d.set_item("reset_ze", col(&|o| o.reset_info.1[2]))?;
    d.set_item("reset_diverged", bcol(&|o| o.reset_info.2))?;
    let mut m = Vec::with_capacity(n * 6);
    for o in out {
        m.extend_from_slice(&o.info.metrics.iae);
        m.extend_from_slice(&o.info.metrics.isv);
    }
    d.set_item("metrics", PyArray1::from_vec(py, m).reshape([n, 6])?)?;
    if let Some((fo, dim)) = final_obs {
        d.set_item("final_obs", PyArray1::from_vec(py, fo).reshape([n, dim])?)?;
    }
    Ok(d)
}

#[pymethods]
impl BatchCore {
    /// `num_envs` environments of `mode` ("residual", "gains", "direct") configured by
    /// `config` (constructor arguments, validated by the core, including the front-end
    /// names `render_mode`, `num_envs`, `num_threads` and `autoreset_mode`), env i seeded
    /// `seed + i`. `num_envs`, `num_threads` and `same_step` (autoreset "same-step" or
    /// "next-step"), when given, override the config's (its `autoreset_mode` may also be
    /// "park", see the class docstring).
    #[new]
    #[pyo3(signature = (mode, num_envs, config, seed, num_threads=None, same_step=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        mode: &str,
        num_envs: &Bound<'_, PyAny>,
        config: &Bound<'_, PyDict>,
        seed: &Bound<'_, PyAny>,
        num_threads: Option<&Bound<'_, PyAny>>,
        same_step: Option<bool>,
    ) -> PyResult<Self> {
        let seed = int_arg(seed, "seed", 0, u64::MAX)?;
        let mode: ActionMode = config::from_str_name("mode", mode).map_err(to_pyerr)?;
        let d = config.copy()?;
        d.set_item("num_envs", num_envs)?;
        if let Some(t) = num_threads {
            d.set_item("num_threads", t)?;
        }
        if let Some(same) = same_step {
            d.set_item(
                "autoreset_mode",
                if same { "same-step" } else { "next-step" },
            )?;
        }
        let args: config::EnvArgs = from_py(d.as_any(), "argument")?;
        let params = args.params(mode).map_err(to_pyerr)?;
        let (num_envs, num_threads, autoreset) = args.batch().map_err(to_pyerr)?;
        let cost = num_envs as f64 * RESET_COST;
        let inner = detached(py, cost, move || {
            Batch::new(params, num_envs, seed, autoreset, num_threads)
        })?;
        Ok(BatchCore {
            inner,
            interrupted: false,
            track: None,
        })
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.len()
    }

    /// Observation dimension.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }

    /// Action dimension.
    #[getter]
    fn act_dim(&self) -> usize {
        self.inner.act_dim()
    }

    /// Decision period [s].
    #[getter]
    fn decision_period(&self) -> f64 {
        self.inner.params().decision_period()
    }

    /// Control period [s].
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.params().base.dt
    }

    /// Decisions per episode of random scenarios.
    #[getter]
    fn max_episode_steps(&self) -> u64 {
        self.inner.params().max_episode_steps
    }

    /// (low, high) bounds of the observation, float32 arrays.
    fn obs_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        let (lo, hi) = self.inner.params().obs_bounds();
        (PyArray1::from_vec(py, lo), PyArray1::from_vec(py, hi))
    }

    /// Resets the envs selected by `mask` (all when None) with `options`; `seeds` holds
    /// one seed per env. Returns every env's observation (N, obs_dim).
    #[pyo3(signature = (seeds=None, mask=None, options=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<&Bound<'py, PyAny>>,
        mask: Option<&Bound<'py, PyAny>>,
        options: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let (n, d) = (self.inner.len(), self.inner.obs_dim());
        let o = match options {
            Some(o) => o.copy()?,
            None => PyDict::new(py),
        };
        if let Some(m) = mask.filter(|m| !m.is_none()) {
            o.set_item("reset_mask", m)?;
        }
        let opts: config::ResetOptions = from_py(o.as_any(), "options")?;
        let plan = opts.plan().map_err(to_pyerr)?;
        let mask = opts.reset_mask;
        if let Some(m) = &mask {
            // An all-False mask resets nothing and returns the current observations.
            if m.len() != n {
                return Err(to_pyerr(CoreError::invalid(
                    "options[\"reset_mask\"]",
                    format!("{} entries", m.len()),
                    format!("{n} bools, one per env"),
                )));
            }
        }
        // Seeds: None, or one int (or None: draw the next episode) per env.
        let seeds: Option<Vec<Option<u64>>> = match seeds.filter(|s| !s.is_none()) {
            None => None,
            Some(s) => {
                let bad = || {
                    to_pyerr(CoreError::invalid(
                        "seed",
                        short_repr(s),
                        format!("a sequence of {n} seeds (int in [0, 2**64) or None)"),
                    ))
                };
                let v: Vec<Option<u64>> = s
                    .try_iter()
                    .map_err(|_| bad())?
                    .enumerate()
                    .map(|(i, x)| {
                        let x = x?;
                        if x.is_none() {
                            Ok(None)
                        } else {
                            int_arg(&x, &format!("seed[{i}]"), 0, u64::MAX).map(Some)
                        }
                    })
                    .collect::<PyResult<_>>()?;
                if v.len() != n {
                    return Err(bad());
                }
                Some(v)
            }
        };
        let all = mask.as_ref().is_none_or(|m| m.iter().all(|x| *x));
        if self.interrupted && !all {
            return Err(interrupted_err());
        }
        let selected = mask
            .as_ref()
            .map_or(n, |m| m.iter().filter(|x| **x).count());
        let inner = &mut self.inner;
        let obs = detached(py, selected as f64 * RESET_COST, move || {
            // Seeded envs restart their generator, the others draw their next episode.
            let mut obs = vec![0.0f32; n * d];
            inner.reset(seeds.as_deref(), mask.as_deref(), &plan, &mut obs)?;
            Ok(obs)
        })?;
        self.interrupted = false;
        PyArray1::from_vec(py, obs).reshape([n, d])
    }

    /// Steps every env with `actions` (N, act_dim) float32. Returns (obs, reward,
    /// terminated, truncated, info) with info a dict of arrays.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyDict>,
    )> {
        let (n, d, a) = (self.inner.len(), self.inner.obs_dim(), self.inner.act_dim());
        let shape = actions.shape();
        if shape != [n, a] {
            return Err(to_pyerr(CoreError::Shape {
                name: "actions".into(),
                expected: format!("({n}, {a})"),
                given: format!("{:?}", shape),
            }));
        }
        if self.interrupted {
            return Err(interrupted_err());
        }
        let act: Vec<f32> = actions.as_array().iter().copied().collect();
        let same_step = self.inner.autoreset() == Autoreset::SameStep;
        let cost = n as f64 * self.step_cost();
        let inner = &mut self.inner;
        let r = detached(py, cost, move || {
            let mut obs = vec![0.0f32; n * d];
            let mut fo = vec![0.0f32; n * d];
            let mut out = vec![EnvOut::default(); n];
            inner.step(&act, &mut obs, &mut fo, &mut out)?;
            Ok((obs, fo, out))
        });
        let (obs, fo, out) = self.note_interrupt(py, r)?;
        let rew = PyArray1::from_vec(py, out.iter().map(|o| o.info.reward).collect());
        let term = PyArray1::from_vec(py, out.iter().map(|o| o.info.terminated).collect());
        let trunc = PyArray1::from_vec(py, out.iter().map(|o| o.info.truncated).collect());
        let info = out_dict(py, &out, if same_step { Some((fo, d)) } else { None })?;
        Ok((
            PyArray1::from_vec(py, obs).reshape([n, d])?,
            rew,
            term,
            trunc,
            info,
        ))
    }

    /// Steps a batch of one: `action` (act_dim,) float32. Returns a [`StepResult`].
    fn step_single<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<StepResult> {
        let (n, d, a) = (self.inner.len(), self.inner.obs_dim(), self.inner.act_dim());
        if n != 1 || action.shape() != [a] {
            return Err(to_pyerr(CoreError::Shape {
                name: "action".into(),
                expected: format!("({a},)"),
                given: format!("{:?}", action.shape()),
            }));
        }
        if self.interrupted {
            return Err(interrupted_err());
        }
        let act: Vec<f32> = action.as_array().iter().copied().collect();
        let cost = self.step_cost();
        let inner = &mut self.inner;
        let r = detached(py, cost, move || {
            let mut obs = vec![0.0f32; d];
            // Final observations are a batch concern: a stack buffer, not returned.
            let mut fo = [0.0f32; crate::env::observation::MAX_OBS_DIM];
            let mut out = [EnvOut::default()];
            inner.step(&act, &mut obs, &mut fo[..d], &mut out)?;
            let e = inner.env(0);
            let x = e.state();
            let p = e.evaluation().sample.reference.p;
            let row = [out[0].info.t, x[0], x[1], x[2], p[0], p[1], p[2]];
            Ok((obs, out[0].info, row))
        });
        let (obs, info, row) = self.note_interrupt(py, r)?;
        if let Some(track) = &mut self.track {
            track.push(row);
        }
        Ok(StepResult {
            obs: PyArray1::from_vec(py, obs).unbind(),
            reward: info.reward,
            terminated: info.terminated,
            truncated: info.truncated,
            t: info.t,
            info,
        })
    }

    /// Starts (`true`, emptying it) or stops keeping env 0's track in `step_single`.
    fn keep_track(&mut self, on: bool) {
        self.track = on.then(Vec::new);
    }

    /// Env 0's track since the last call, (k, 7) float64: t, x, y, z, x_d, y_d, z_d per
    /// `step_single` (empty when not kept); the kept track is emptied.
    fn take_track<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows = self.track.as_mut().map(std::mem::take).unwrap_or_default();
        let k = rows.len();
        PyArray1::from_vec(py, rows.concat()).reshape([k, 7])
    }

    /// Plant state, time, sample index and the current sample's errors, references and
    /// inputs of env `i` (for infos, rendering and tests).
    fn env_state<'py>(
        &self,
        py: Python<'py>,
        i: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let i = int_arg(i, "i", 0, self.inner.len() as u64 - 1)? as usize;
        let e = self.inner.env(i);
        let cl = e.closed_loop();
        let s = &e.evaluation().sample;
        let d = PyDict::new(py);
        d.set_item("state", PyArray1::from_vec(py, e.state().to_vec()))?;
        d.set_item("t", cl.t())?;
        d.set_item("k", cl.k())?;
        d.set_item("steps", e.steps())?;
        d.set_item("limit", e.limit())?;
        d.set_item("diverged", cl.diverged() || !cl.state_valid())?;
        d.set_item("p_d", PyArray1::from_vec(py, s.reference.p.to_vec()))?;
        d.set_item("xe", s.guidance.xe)?;
        d.set_item("ye", s.guidance.ye)?;
        d.set_item("ze", s.guidance.ze)?;
        d.set_item(
            "tau_base",
            PyArray1::from_vec(py, s.tau_base.to_array().to_vec()),
        )?;
        d.set_item("fhat", PyArray1::from_vec(py, s.fhat.to_vec()))?;
        d.set_item("metrics", metrics_dict(py, &cl.metrics())?)?;
        Ok(d)
    }

    /// Whether a step was interrupted (Ctrl-C) half-way: stepping raises until a reset of
    /// every env.
    #[getter]
    fn interrupted(&self) -> bool {
        self.interrupted
    }

    /// The whole batch as bytes (for pickle and deepcopy); refused (`RuntimeError`)
    /// while a step is interrupted half-way, whose state is not an episode's.
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        if self.interrupted {
            return Err(interrupted_err());
        }
        let cost = self.state_cost();
        let inner = &self.inner;
        let bytes = detached(py, cost, || inner.to_bytes_interruptible())?;
        Ok(PyBytes::new(py, &bytes))
    }

    /// Restores a batch from `to_bytes`.
    #[staticmethod]
    fn from_bytes(py: Python<'_>, data: &[u8]) -> PyResult<Self> {
        // About 1.7 kB per env: long loads run where Ctrl-C can stop them.
        let cost = data.len() as f64 / 1700.0 * STATE_COST_PER_ENV;
        let inner = detached(py, cost, || Batch::from_bytes(data))?;
        Ok(BatchCore {
            inner,
            interrupted: false,
            track: None,
        })
    }
}

/// Cost of saving or loading one env, in the RK4-step units of [`LONG_CALL`] (measured:
/// about 14 us per env, some 30 RK4 steps).
const STATE_COST_PER_ENV: f64 = 30.0;

impl BatchCore {
    /// Estimated cost of saving or loading the batch.
    fn state_cost(&self) -> f64 {
        self.inner.len() as f64 * STATE_COST_PER_ENV
    }

    /// Estimated cost of one env's decision in RK4 steps.
    fn step_cost(&self) -> f64 {
        let p = self.inner.params();
        p.hold as f64 * p.base.n_sub as f64
    }

    /// Marks the batch as interrupted when `r` is a `KeyboardInterrupt`.
    fn note_interrupt<T>(&mut self, py: Python<'_>, r: PyResult<T>) -> PyResult<T> {
        if let Err(e) = &r {
            if e.is_instance_of::<PyKeyboardInterrupt>(py) {
                self.interrupted = true;
            }
        }
        r
    }
}

fn interrupted_err() -> PyErr {
    PyRuntimeError::new_err(
        "the previous step was interrupted (KeyboardInterrupt) half-way; call reset() \
         (of every env) before stepping again",
    )
}

/// Every argument's default: `{"paper_duration", "simulate", "env", "reset"}`.
#[pyfunction]
fn defaults(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    to_py(py, &config::defaults())
}

/// The observation layout of `mode`: one dict per entry (index, name, quantity, scale,
/// unit, low, high).
#[pyfunction]
fn observation_layout<'py>(
    py: Python<'py>,
    mode: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let mode: String = from_py(mode, "mode")?;
    to_py(py, &config::observation_layout(&mode).map_err(to_pyerr)?)
}

/// Key names: metrics, reward terms, step and reset info, argument and family names.
#[pyfunction]
fn keys(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    to_py(py, &config::keys())
}

/// The documented resource caps.
#[pyfunction]
fn limits(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    to_py(py, &crate::batch::limits::limits())
}

/// The float range table: one dict per field (field, min, max, unit, note).
#[pyfunction]
fn ranges(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    to_py(py, &config::ranges())
}

/// Validates a bench suite and returns it resolved (defaults filled); `rows` is the
/// number of result rows (controllers) the bench keeps per episode (for the memory cap).
#[pyfunction]
#[pyo3(signature = (suite, rows=None))]
fn parse_suite<'py>(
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
fn simd_info(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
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
fn simd_allowed() -> String {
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
fn set_simd(level: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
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
    m.add_class::<BatchCore>()?;
    m.add_class::<StepResult>()?;
    m.add("InternalError", py.get_type::<InternalError>())?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(paper_gains, m)?)?;
    m.add_function(wrap_pyfunction!(defaults, m)?)?;
    m.add_function(wrap_pyfunction!(observation_layout, m)?)?;
    m.add_function(wrap_pyfunction!(keys, m)?)?;
    m.add_function(wrap_pyfunction!(limits, m)?)?;
    m.add_function(wrap_pyfunction!(ranges, m)?)?;
    m.add_function(wrap_pyfunction!(parse_suite, m)?)?;
    m.add_function(wrap_pyfunction!(simd_info, m)?)?;
    m.add_function(wrap_pyfunction!(set_simd, m)?)?;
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
