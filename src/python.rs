//! The only pyo3/numpy module: converts Python arguments into core configurations, core
//! errors into Python exceptions (one place, [`to_pyerr`]), and core outputs into NumPy
//! arrays without copying. Work runs with the GIL released through [`detached`], which
//! also keeps Rust panics from crossing into Python.

use std::collections::HashMap;
use std::panic::{catch_unwind, AssertUnwindSafe};

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyBytes, PyDict, PyFloat, PyInt, PyString};

use crate::config::{ConfigMap, ConfigValue};
use crate::env::{ActionMode, EnvParams, ResetOptions};
use crate::vec_env::{Autoreset, Batch, EnvOut};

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

/// Converts a Python value (None, bool, int, float, str, dict with str keys, sequence,
/// NumPy array or scalar) into a core configuration value.
fn to_config(obj: &Bound<'_, PyAny>) -> PyResult<ConfigValue> {
    if obj.is_none() {
        return Ok(ConfigValue::Null);
    }
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(ConfigValue::Bool(b.is_true()));
    }
    if obj.is_instance_of::<PyInt>() {
        return Ok(ConfigValue::Int(obj.extract::<i64>()?));
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(ConfigValue::Float(obj.extract::<f64>()?));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(ConfigValue::Str(s.to_str()?.to_owned()));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        return Ok(ConfigValue::Map(to_config_map(d)?));
    }
    if obj.hasattr("tolist")? {
        // NumPy arrays and scalars.
        let l = obj.call_method0("tolist")?;
        if !l.is(obj) {
            return to_config(&l);
        }
    }
    if let Ok(it) = obj.try_iter() {
        let mut v = Vec::new();
        for x in it {
            v.push(to_config(&x?)?);
        }
        return Ok(ConfigValue::Seq(v));
    }
    Err(PyTypeError::new_err(format!(
        "unsupported value {} of type {}",
        obj.repr()?,
        obj.get_type().name()?
    )))
}

fn to_config_map(d: &Bound<'_, PyDict>) -> PyResult<ConfigMap> {
    let mut m = ConfigMap::new();
    for (k, v) in d.iter() {
        let key: String = k.extract().map_err(|_| {
            PyTypeError::new_err(format!(
                "keys must be str, got {}",
                k.repr().map(|r| r.to_string()).unwrap_or_default()
            ))
        })?;
        m.insert(key, to_config(&v)?);
    }
    Ok(m)
}

/// A batch of environments in the core (see `uuv_gym.vector`). The single-env classes use
/// a batch of one.
#[pyclass(module = "uuv_gym._core")]
struct BatchCore {
    inner: Batch,
}

fn out_dict<'py>(
    py: Python<'py>,
    out: &[EnvOut],
    final_obs: Option<(Vec<f32>, usize)>,
) -> PyResult<Bound<'py, PyDict>> {
    let n = out.len();
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&EnvOut) -> f64| PyArray1::from_vec(py, out.iter().map(f).collect());
    let bcol = |f: &dyn Fn(&EnvOut) -> bool| PyArray1::from_vec(py, out.iter().map(f).collect());
    d.set_item("reward_tracking", col(&|o| o.info.terms[0]))?;
    d.set_item("reward_effort", col(&|o| o.info.terms[1]))?;
    d.set_item("reward_action", col(&|o| o.info.terms[2]))?;
    d.set_item("reward_termination", col(&|o| o.info.terms[3]))?;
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
    #[pyo3(signature = (mode, num_envs, config, seed, num_threads=1, same_step=false, extra_args=Vec::new()))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        mode: &str,
        num_envs: usize,
        config: &Bound<'_, PyDict>,
        seed: u64,
        num_threads: usize,
        same_step: bool,
        extra_args: Vec<String>,
    ) -> PyResult<Self> {
        let map = to_config_map(config)?;
        let extra: Vec<&str> = extra_args.iter().map(|s| s.as_str()).collect();
        let mode = ActionMode::parse(mode).map_err(to_pyerr)?;
        let params = EnvParams::from_map(mode, &map, &extra).map_err(to_pyerr)?;
        let autoreset = if same_step {
            Autoreset::SameStep
        } else {
            Autoreset::NextStep
        };
        let inner = detached(py, move || {
            Batch::new(params, num_envs, seed, autoreset, num_threads)
        })?;
        Ok(BatchCore { inner })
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
        seeds: Option<Vec<u64>>,
        mask: Option<PyReadonlyArray1<'py, bool>>,
        options: Option<&Bound<'py, PyDict>>,
        extra_options: Vec<String>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let extra: Vec<&str> = extra_options.iter().map(|s| s.as_str()).collect();
        let opts = match options {
            Some(d) => ResetOptions::from_map(&to_config_map(d)?, &extra).map_err(to_pyerr)?,
            None => ResetOptions::default(),
        };
        let mask: Option<Vec<bool>> = match mask {
            Some(m) => Some(m.as_slice()?.to_vec()),
            None => None,
        };
        let (n, d) = (self.inner.len(), self.inner.obs_dim());
        let inner = &mut self.inner;
        let obs = detached(py, move || {
            let mut obs = vec![0.0f32; n * d];
            inner.reset(seeds.as_deref(), mask.as_deref(), &opts, &mut obs)?;
            Ok(obs)
        })?;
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
        let act: Vec<f32> = actions.as_array().iter().copied().collect();
        let same_step = self.inner.autoreset() == Autoreset::SameStep;
        let inner = &mut self.inner;
        let (obs, fo, out) = detached(py, move || {
            let mut obs = vec![0.0f32; n * d];
            let mut fo = vec![0.0f32; n * d];
            let mut out = vec![EnvOut::default(); n];
            inner.step(&act, &mut obs, &mut fo, &mut out)?;
            Ok((obs, fo, out))
        })?;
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

    /// Steps a batch of one: `action` (act_dim,) float32. Returns (obs (obs_dim,),
    /// reward, terminated, truncated, terms (tracking, effort, action, termination), t,
    /// diverged, metrics (6 floats), errors (x_e, y_e, z_e)).
    #[allow(clippy::type_complexity)]
    fn step_single<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        (f64, f64, f64, f64),
        f64,
        bool,
        (f64, f64, f64, f64, f64, f64),
        (f64, f64, f64),
    )> {
        let (n, d, a) = (self.inner.len(), self.inner.obs_dim(), self.inner.act_dim());
        if n != 1 || action.shape() != [a] {
            return Err(to_pyerr(CoreError::Shape {
                name: "action".into(),
                expected: format!("({a},)"),
                given: format!("{:?}", action.shape()),
            }));
        }
        let act: Vec<f32> = action.as_array().iter().copied().collect();
        let mut obs = vec![0.0f32; d];
        let mut fo = vec![0.0f32; d];
        let mut out = [EnvOut::default()];
        self.inner
            .step(&act, &mut obs, &mut fo, &mut out)
            .map_err(to_pyerr)?;
        let i = out[0].info;
        let t = i.terms;
        let m = i.metrics;
        Ok((
            PyArray1::from_vec(py, obs),
            i.reward,
            i.terminated,
            i.truncated,
            (t[0], t[1], t[2], t[3]),
            i.t,
            i.diverged,
            (m.iae[0], m.iae[1], m.iae[2], m.isv[0], m.isv[1], m.isv[2]),
            (i.errors[0], i.errors[1], i.errors[2]),
        ))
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
        d.set_item(
            "tau_base",
            PyArray1::from_vec(py, s.tau_base.to_array().to_vec()),
        )?;
        d.set_item("fhat", PyArray1::from_vec(py, s.fhat.to_vec()))?;
        d.set_item("metrics", metrics_dict(py, &cl.metrics())?)?;
        Ok(d)
    }

    /// The whole batch as bytes (for pickle and deepcopy).
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.inner.to_bytes())
    }

    /// Restores a batch from `to_bytes`.
    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyResult<Self> {
        Ok(BatchCore {
            inner: Batch::from_bytes(data).map_err(to_pyerr)?,
        })
    }
}

/// The native module `uuv_gym._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<BatchCore>()?;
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
