//! `_core.BatchCore`: a batch of envs stepped with one call and the GIL released,
//! actions read and observations written as NumPy arrays, infos built only for the envs
//! that ended, and the saved state as bytes.

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::batch::{Autoreset, Batch, EnvOut};
use crate::config;
use crate::env::{ActionMode, StepInfo};
use crate::error::CoreError;

use super::convert::{from_py, int_arg, short_repr};
use super::errors::to_pyerr;
use super::gil::detached;
use super::simulate::metrics_dict;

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
pub(super) struct BatchCore {
    pub(super) inner: Batch,
    /// A step was interrupted (Ctrl-C) half-way: the envs must be reset before stepping.
    pub(super) interrupted: bool,
    /// Env 0's track since the last [`BatchCore::take_track`] (t, x, y, z, x_d, y_d, z_d
    /// per decision of `step_single`), kept only while rendering asks for it.
    pub(super) track: Option<Vec<[f64; 7]>>,
}

/// Estimated cost of resetting or creating one env, in RK4 steps (see [`LONG_CALL`]).
pub(super) const RESET_COST: f64 = 50.0;

/// Outcome of [`BatchCore::step_single`]: observation, reward, flags and the info dict,
/// with the position and reference position kept for rendering.
#[pyclass(module = "uuv_gym._core", frozen)]
pub(super) struct StepResult {
    /// Observation (obs_dim,) float32.
    #[pyo3(get)]
    pub(super) obs: Py<PyArray1<f32>>,
    /// Reward of the decision.
    #[pyo3(get)]
    pub(super) reward: f64,
    /// The episode ended inside the decision (envelope or error bounds).
    #[pyo3(get)]
    pub(super) terminated: bool,
    /// The episode reached its decision limit.
    #[pyo3(get)]
    pub(super) truncated: bool,
    /// Time of the new sample [s].
    #[pyo3(get)]
    pub(super) t: f64,
    pub(super) info: StepInfo,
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

pub(super) fn out_dict<'py>(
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
        let inner = detached(py, cost, move |cancel| {
            Batch::new(params, num_envs, seed, autoreset, num_threads, cancel)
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
        let obs = detached(py, selected as f64 * RESET_COST, move |cancel| {
            // Seeded envs restart their generator, the others draw their next episode.
            let mut obs = vec![0.0f32; n * d];
            inner.reset(seeds.as_deref(), mask.as_deref(), &plan, &mut obs, cancel)?;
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
        let r = detached(py, cost, move |cancel| {
            let mut obs = vec![0.0f32; n * d];
            let mut fo = vec![0.0f32; n * d];
            let mut out = vec![EnvOut::default(); n];
            inner.step(&act, &mut obs, &mut fo, &mut out, cancel)?;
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
        let r = detached(py, cost, move |cancel| {
            let mut obs = vec![0.0f32; d];
            // Final observations are a batch concern: a stack buffer, not returned.
            let mut fo = [0.0f32; crate::env::observation::MAX_OBS_DIM];
            let mut out = [EnvOut::default()];
            inner.step(&act, &mut obs, &mut fo[..d], &mut out, cancel)?;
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

    /// The reset infos (`keys()["reset_info"]`: t, xe, ye, ze, diverged) of the envs
    /// `rows`, one array per key over the rows, as [`BatchCore::env_state`] reports them
    /// for each env.
    fn reset_info<'py>(
        &self,
        py: Python<'py>,
        rows: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let rows = rows.as_slice()?;
        let n = self.inner.len();
        if let Some(&bad) = rows.iter().find(|&&i| i < 0 || i as u64 >= n as u64) {
            return Err(to_pyerr(CoreError::invalid(
                "rows",
                bad,
                format!("env indices from 0 to {}", n - 1),
            )));
        }
        let (mut t, mut xe, mut ye, mut ze, mut diverged) = (
            Vec::with_capacity(rows.len()),
            Vec::with_capacity(rows.len()),
            Vec::with_capacity(rows.len()),
            Vec::with_capacity(rows.len()),
            Vec::with_capacity(rows.len()),
        );
        for &i in rows {
            let e = self.inner.env(i as usize);
            let cl = e.closed_loop();
            let g = &e.evaluation().sample.guidance;
            t.push(cl.t());
            xe.push(g.xe);
            ye.push(g.ye);
            ze.push(g.ze);
            diverged.push(cl.diverged() || !cl.state_valid());
        }
        let [kt, kx, ky, kz, kd] = config::RESET_INFO;
        let d = PyDict::new(py);
        d.set_item(kt, PyArray1::from_vec(py, t))?;
        d.set_item(kx, PyArray1::from_vec(py, xe))?;
        d.set_item(ky, PyArray1::from_vec(py, ye))?;
        d.set_item(kz, PyArray1::from_vec(py, ze))?;
        d.set_item(kd, PyArray1::from_vec(py, diverged))?;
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
        let bytes = detached(py, cost, |cancel| inner.to_bytes_interruptible(cancel))?;
        Ok(PyBytes::new(py, &bytes))
    }

    /// Restores a batch from `to_bytes`.
    #[staticmethod]
    fn from_bytes(py: Python<'_>, data: &[u8]) -> PyResult<Self> {
        // About 1.7 kB per env: long loads run where Ctrl-C can stop them.
        let cost = data.len() as f64 / 1700.0 * STATE_COST_PER_ENV;
        let inner = detached(py, cost, |cancel| Batch::from_bytes(data, cancel))?;
        Ok(BatchCore {
            inner,
            interrupted: false,
            track: None,
        })
    }
}

/// Cost of saving or loading one env, in the RK4-step units of [`LONG_CALL`] (about as
/// long as 30 RK4 steps).
pub(super) const STATE_COST_PER_ENV: f64 = 30.0;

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

pub(super) fn interrupted_err() -> PyErr {
    PyRuntimeError::new_err(
        "the previous step was interrupted (KeyboardInterrupt) half-way; call reset() \
         (of every env) before stepping again",
    )
}
