//! The only pyo3/numpy module: converts Python arguments into core configurations, core
//! errors into Python exceptions (one place, [`to_pyerr`]), and core outputs into NumPy
//! arrays without copying. Work runs with the GIL released through [`detached`], which
//! also keeps Rust panics from crossing into Python.

use std::any::Any;
use std::collections::HashMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::time::Duration;

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::create_exception;
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{
    PyBool, PyBytes, PyDict, PyFloat, PyFrozenSet, PyInt, PyList, PySet, PyString, PyTuple,
};

use crate::config::{ConfigMap, ConfigValue};
use crate::env::{ActionMode, EnvParams, ResetOptions, StepInfo};
use crate::vec_env::{Autoreset, Batch, EnvOut};

use crate::control::ControllerKind;
use crate::disturbance::Disturbance;
use crate::error::CoreError;
use crate::observer::ObserverGainMode;
use crate::params::{Gains, Perturbation, COEFFICIENT_NAMES, GAIN_NAMES};
use crate::sim::{self, LoopConfig, Scenario, Trajectory};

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

/// A caught panic as an [`InternalError`].
fn panic_err(p: Box<dyn Any + Send>) -> PyErr {
    let msg = p
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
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
/// asks the core to stop ([`sim::set_interrupt`]), waits for the worker (at most one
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
                        sim::set_interrupt(true);
                        let _ = py.detach(move || rx.recv());
                        sim::set_interrupt(false);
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

/// An optional str argument (`None` gives `default`).
fn str_arg(obj: Option<&Bound<'_, PyAny>>, name: &str, default: &str) -> PyResult<String> {
    match obj.filter(|o| !o.is_none()) {
        None => Ok(default.to_string()),
        Some(o) => match o.cast::<PyString>() {
            Ok(s) => Ok(s.to_cow()?.into_owned()),
            Err(_) => Err(to_pyerr(CoreError::invalid(name, short_repr(o), "a str"))),
        },
    }
}

/// An optional dict of str to numbers (`None` is absent).
fn float_map(
    obj: Option<&Bound<'_, PyAny>>,
    name: &str,
    allowed: &str,
) -> PyResult<Option<HashMap<String, f64>>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(None);
    };
    precheck(obj, name)?;
    let Ok(d) = obj.cast::<PyDict>() else {
        return Err(to_pyerr(CoreError::invalid(name, short_repr(obj), allowed)));
    };
    let mut m = HashMap::new();
    for (k, v) in d.iter() {
        let k: String = k.extract()?;
        let v = float_arg(&v, &format!("{name}.{}", cut(&k, 40)))?;
        m.insert(k, v);
    }
    Ok(Some(m))
}

/// An optional list or tuple of numbers (`None` is absent).
fn float_seq(
    obj: Option<&Bound<'_, PyAny>>,
    name: &str,
    allowed: &str,
) -> PyResult<Option<Vec<f64>>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(None);
    };
    precheck(obj, name)?;
    let obj = if obj.hasattr("tolist")? && !obj.is_instance_of::<PyList>() {
        obj.call_method0("tolist")?
    } else {
        obj.clone()
    };
    if !(obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>()) {
        return Err(to_pyerr(CoreError::invalid(
            name,
            short_repr(&obj),
            allowed,
        )));
    }
    obj.try_iter()?
        .enumerate()
        .map(|(i, v)| float_arg(&v?, &format!("{name}[{i}]")))
        .collect::<PyResult<Vec<f64>>>()
        .map(Some)
}

/// Deepest nesting of dicts and sequences an argument may have.
const MAX_DEPTH: usize = 16;
/// Most dict entries and sequence items an argument may hold in all.
const MAX_ITEMS: usize = 100_000;

/// Checks an argument before conversion: nesting at most [`MAX_DEPTH`] levels, no
/// self-reference, at most [`MAX_ITEMS`] entries, str keys, and no sets where sequences
/// are expected. Errors are `ValueError`s naming the field path.
fn precheck(obj: &Bound<'_, PyAny>, path: &str) -> PyResult<()> {
    let mut stack: Vec<usize> = Vec::new();
    let mut items = 0usize;
    walk(obj, path, &mut stack, &mut items)
}

fn walk(
    obj: &Bound<'_, PyAny>,
    path: &str,
    stack: &mut Vec<usize>,
    items: &mut usize,
) -> PyResult<()> {
    let bad = |allowed: &str| to_pyerr(CoreError::invalid(cut(path, 80), short_repr(obj), allowed));
    let is_dict = obj.is_instance_of::<PyDict>();
    let is_seq = obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>();
    if obj.is_instance_of::<PySet>() || obj.is_instance_of::<PyFrozenSet>() {
        return Err(bad("a list or tuple (a set has no order)"));
    }
    if !is_dict && !is_seq {
        return Ok(());
    }
    let id = obj.as_ptr() as usize;
    if stack.contains(&id) {
        return Err(bad("a value that does not contain itself"));
    }
    if stack.len() >= MAX_DEPTH {
        return Err(bad(&format!(
            "values nested at most {MAX_DEPTH} levels deep"
        )));
    }
    stack.push(id);
    if let Ok(d) = obj.cast::<PyDict>() {
        for (k, v) in d.iter() {
            *items += 1;
            if *items > MAX_ITEMS {
                return Err(bad(&format!("at most {MAX_ITEMS} entries in all")));
            }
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
            let key = key.to_cow().map(|c| cut(&c, 40)).unwrap_or_default();
            let sub = if path.is_empty() {
                key
            } else {
                format!("{path}.{key}")
            };
            walk(&v, &sub, stack, items)?;
        }
    } else {
        for (i, v) in obj.try_iter()?.enumerate() {
            *items += 1;
            if *items > MAX_ITEMS {
                return Err(bad(&format!("at most {MAX_ITEMS} entries in all")));
            }
            walk(&v?, &format!("{path}[{i}]"), stack, items)?;
        }
    }
    stack.pop();
    Ok(())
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

/// A float argument (a Python int or float or NumPy number, not a bool); anything else
/// (or an int too large for a float) is a `ValueError` naming `name`. Ranges are the
/// core's to check.
fn float_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    let bad = || to_pyerr(CoreError::invalid(name, short_repr(obj), "a number"));
    if obj.is_instance_of::<PyBool>() {
        return Err(bad());
    }
    obj.extract::<f64>().map_err(|_| bad())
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
#[pyo3(signature = (scenario, controller, t_final=None, dt=None, n_sub=None, guidance=None,
    derivative=None, observer_gains=None, gains=None, opsmc_weights=None,
    tau_limits=None, perturbation=None, disturbance=None, initial_state=None, record=true))]
#[allow(clippy::too_many_arguments)]
fn simulate<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    controller: &Bound<'py, PyAny>,
    t_final: Option<&Bound<'py, PyAny>>,
    dt: Option<&Bound<'py, PyAny>>,
    n_sub: Option<&Bound<'py, PyAny>>,
    guidance: Option<&Bound<'py, PyAny>>,
    derivative: Option<&Bound<'py, PyAny>>,
    observer_gains: Option<&Bound<'py, PyAny>>,
    gains: Option<&Bound<'py, PyAny>>,
    opsmc_weights: Option<&Bound<'py, PyAny>>,
    tau_limits: Option<&Bound<'py, PyAny>>,
    perturbation: Option<&Bound<'py, PyAny>>,
    disturbance: Option<&Bound<'py, PyAny>>,
    initial_state: Option<&Bound<'py, PyAny>>,
    record: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let scenario = str_arg(Some(scenario), "scenario", "")?;
    let controller = str_arg(Some(controller), "controller", "")?;
    let guidance = str_arg(guidance, "guidance", "ppg")?;
    let derivative = str_arg(derivative, "derivative", "filter")?;
    let observer_gains = str_arg(observer_gains, "observer_gains", "default")?;
    let disturbance = str_arg(disturbance, "disturbance", "paper")?;
    let gains = float_map(gains, "gains", "a dict of gain names to numbers")?;
    let perturbation = float_map(
        perturbation,
        "perturbation",
        "a dict of coefficient names to relative deltas",
    )?;
    let opsmc_weights = float_seq(opsmc_weights, "opsmc_weights", "a sequence of 3 numbers")?;
    let tau_limits = float_seq(tau_limits, "tau_limits", "a sequence of 3 numbers")?;
    let initial_state = float_seq(initial_state, "initial_state", "a sequence of 8 numbers")?;
    let t_final = match t_final {
        Some(t) if !t.is_none() => Some(float_arg(t, "t_final")?),
        _ => None,
    };
    let dt = match dt {
        Some(d) if !d.is_none() => float_arg(d, "dt")?,
        _ => 0.1,
    };
    let n_sub = match n_sub {
        Some(n) if !n.is_none() => int_arg(n, "n_sub", 1, 1_000_000)? as i64,
        _ => 2,
    };
    let (cfg, t_final) = build_config(
        &scenario,
        &controller,
        t_final,
        dt,
        n_sub,
        &guidance,
        &derivative,
        &observer_gains,
        gains,
        opsmc_weights,
        tau_limits,
        perturbation,
        &disturbance,
        initial_state,
    )
    .map_err(to_pyerr)?;
    let cost = (t_final / cfg.dt) * cfg.n_sub as f64;
    let tr = detached(py, cost, move || sim::simulate(&cfg, t_final, record))?;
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

/// Converts a Python value (None, bool, int, float, str, dict with str keys, sequence,
/// NumPy array or scalar) into a core configuration value.
fn to_config(obj: &Bound<'_, PyAny>, path: &str) -> PyResult<ConfigValue> {
    if obj.is_none() {
        return Ok(ConfigValue::Null);
    }
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(ConfigValue::Bool(b.is_true()));
    }
    if obj.is_instance_of::<PyInt>() {
        return match obj.extract::<i64>() {
            Ok(v) => Ok(ConfigValue::Int(v)),
            Err(_) => Err(to_pyerr(CoreError::invalid(
                path,
                short_repr(obj),
                "an integer from -2**63 to 2**63 - 1",
            ))),
        };
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(ConfigValue::Float(obj.extract::<f64>()?));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(ConfigValue::Str(s.to_str()?.to_owned()));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        return Ok(ConfigValue::Map(to_config_map(d, path)?));
    }
    if obj.hasattr("tolist")? {
        // NumPy arrays and scalars.
        let l = obj.call_method0("tolist")?;
        if !l.is(obj) {
            return to_config(&l, path);
        }
    }
    if let Ok(it) = obj.try_iter() {
        let mut v = Vec::new();
        for x in it {
            v.push(to_config(&x?, path)?);
        }
        return Ok(ConfigValue::Seq(v));
    }
    Err(PyValueError::new_err(format!(
        "invalid {path}: got unsupported value {} of type {}",
        short_repr(obj),
        type_name(obj)
    )))
}

fn to_config_map(d: &Bound<'_, PyDict>, path: &str) -> PyResult<ConfigMap> {
    let mut m = ConfigMap::new();
    for (k, v) in d.iter() {
        let key: String = k.extract().map_err(|_| {
            PyValueError::new_err(format!(
                "keys must be str, got {}",
                k.repr().map(|r| r.to_string()).unwrap_or_default()
            ))
        })?;
        let sub = if path.is_empty() {
            key.clone()
        } else {
            format!("{path}.{key}")
        };
        m.insert(key, to_config(&v, &sub)?);
    }
    Ok(m)
}

/// A batch of environments in the core (see `uuv_gym.vector`). The single-env classes use
/// a batch of one.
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
    /// ``diverged`` and ``metrics`` (the episode so far).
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
        d.set_item("metrics", metrics_dict(py, &i.metrics)?)?;
        Ok(d)
    }
}

/// Names of the reward terms, in the core's order.
const REWARD_TERMS: [&str; 4] = [
    "reward_tracking",
    "reward_effort",
    "reward_action",
    "reward_termination",
];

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
    d.set_item(
        "saturated",
        PyArray1::from_vec(
            py,
            out.iter().map(|o| o.info.saturated).collect::<Vec<u64>>(),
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
    /// `config` (constructor arguments), env i seeded `seed + i`.
    #[new]
    #[pyo3(signature = (mode, num_envs, config, seed, num_threads=None, same_step=false, extra_args=Vec::new()))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        mode: &str,
        num_envs: &Bound<'_, PyAny>,
        config: &Bound<'_, PyDict>,
        seed: &Bound<'_, PyAny>,
        num_threads: Option<&Bound<'_, PyAny>>,
        same_step: bool,
        extra_args: Vec<String>,
    ) -> PyResult<Self> {
        let num_envs = int_arg(num_envs, "num_envs", 1, u32::MAX as u64)? as usize;
        let seed = int_arg(seed, "seed", 0, u64::MAX)?;
        let num_threads = match num_threads {
            Some(t) => int_arg(t, "num_threads", 1, 1024)? as usize,
            None => 1,
        };
        precheck(config.as_any(), "")?;
        let map = to_config_map(config, "")?;
        let extra: Vec<&str> = extra_args.iter().map(|s| s.as_str()).collect();
        let mode = ActionMode::parse(mode).map_err(to_pyerr)?;
        let params = EnvParams::from_map(mode, &map, &extra).map_err(to_pyerr)?;
        let autoreset = if same_step {
            Autoreset::SameStep
        } else {
            Autoreset::NextStep
        };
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
    #[pyo3(signature = (seeds=None, mask=None, options=None, extra_options=Vec::new()))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<&Bound<'py, PyAny>>,
        mask: Option<PyReadonlyArray1<'py, bool>>,
        options: Option<&Bound<'py, PyDict>>,
        extra_options: Vec<String>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let extra: Vec<&str> = extra_options.iter().map(|s| s.as_str()).collect();
        let opts = match options {
            Some(d) => {
                precheck(d.as_any(), "")?;
                ResetOptions::from_map(&to_config_map(d, "")?, &extra).map_err(to_pyerr)?
            }
            None => ResetOptions::default(),
        };
        let seeds: Option<Vec<u64>> = match seeds {
            Some(s) if !s.is_none() => Some(
                s.try_iter()
                    .map_err(|_| {
                        to_pyerr(CoreError::invalid(
                            "seed",
                            short_repr(s),
                            "a sequence of integers in [0, 2**64)",
                        ))
                    })?
                    .enumerate()
                    .map(|(i, x)| int_arg(&x?, &format!("seed[{i}]"), 0, u64::MAX))
                    .collect::<PyResult<_>>()?,
            ),
            _ => None,
        };
        let mask: Option<Vec<bool>> = mask.map(|m| m.as_array().iter().copied().collect());
        let (n, d) = (self.inner.len(), self.inner.obs_dim());
        let all = mask.as_ref().is_none_or(|m| m.iter().all(|x| *x));
        if self.interrupted && !all {
            return Err(interrupted_err());
        }
        let selected = mask
            .as_ref()
            .map_or(n, |m| m.iter().filter(|x| **x).count());
        let inner = &mut self.inner;
        let obs = detached(py, selected as f64 * RESET_COST, move || {
            let mut obs = vec![0.0f32; n * d];
            inner.reset(seeds.as_deref(), mask.as_deref(), &opts, &mut obs)?;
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
            let mut fo = vec![0.0f32; d];
            let mut out = [EnvOut::default()];
            inner.step(&act, &mut obs, &mut fo, &mut out)?;
            let e = inner.env(0);
            let x = e.closed_loop().state();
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
    fn env_state<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        if i >= self.inner.len() {
            return Err(to_pyerr(CoreError::invalid(
                "i",
                i,
                format!("an env index below {}", self.inner.len()),
            )));
        }
        let e = self.inner.env(i);
        let cl = e.closed_loop();
        let s = &e.evaluation().sample;
        let d = PyDict::new(py);
        d.set_item("state", PyArray1::from_vec(py, cl.state().to_vec()))?;
        d.set_item("t", cl.t())?;
        d.set_item("k", cl.k())?;
        d.set_item("steps", e.steps())?;
        d.set_item("limit", e.limit())?;
        d.set_item("diverged", cl.diverged() || !cl.state_valid())?;
        d.set_item("p_d", PyArray1::from_vec(py, s.reference.p.to_vec()))?;
        d.set_item("xe", s.guidance.xe)?;
        d.set_item("ye", s.guidance.ye)?;
        d.set_item("ze", s.guidance.ze)?;
        d.set_item("tau_base", PyArray1::from_vec(py, s.tau_base.to_vec()))?;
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

    /// The whole batch as bytes (for pickle and deepcopy).
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.inner.to_bytes())
    }

    /// Restores a batch from `to_bytes`.
    #[staticmethod]
    fn from_bytes(py: Python<'_>, data: &[u8]) -> PyResult<Self> {
        let inner = detached(py, 0.0, || Batch::from_bytes(data))?;
        Ok(BatchCore {
            inner,
            interrupted: false,
            track: None,
        })
    }
}

impl BatchCore {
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

/// The native module `uuv_gym._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<BatchCore>()?;
    m.add_class::<StepResult>()?;
    m.add("InternalError", m.py().get_type::<InternalError>())?;
    m.add("ENV_ARGS", crate::env::ENV_ARGS.to_vec())?;
    m.add("RESET_OPTIONS", crate::env::RESET_OPTIONS.to_vec())?;
    m.add("PATH_FAMILIES", crate::env::PATH_FAMILIES.to_vec())?;
    m.add(
        "DISTURBANCE_FAMILIES",
        crate::env::DISTURBANCE_FAMILIES.to_vec(),
    )?;
    m.add("SCHEDULED_GAINS", crate::env::SCHEDULED_GAINS.to_vec())?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(paper_gains, m)?)?;
    m.add("GAIN_NAMES", GAIN_NAMES.to_vec())?;
    m.add(
        "PAPER_INITIAL_STATE",
        crate::reference::PAPER_INITIAL_STATE.to_vec(),
    )?;
    m.add(
        "DEFAULT_OPSMC_WEIGHTS",
        crate::params::DEFAULT_OPSMC_WEIGHTS.to_vec(),
    )?;
    m.add("COEFFICIENT_NAMES", COEFFICIENT_NAMES.to_vec())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
