//! Many episodes stepped at once: a batch of [`Env`] values, stepped in one call across a
//! rayon pool of `num_threads` threads, with Gymnasium's next-step or same-step
//! autoreset, or none (park mode, [`Autoreset::Park`]). Env i owns its generator (seeded
//! `seed + i`, as in envpool), so results do not depend on the thread count or on
//! scheduling.
//!
//! The physics is the paper's closed loop of [`crate::closed_loop`] (Eqs. 2-28), unchanged.

mod claims;
pub mod limits;
mod packs;
mod state;

pub use state::{STATE_CHUNK, STATE_MAGIC, STATE_VERSION};

use claims::Claims;
use packs::step_rows;

use serde::{Deserialize, Serialize};

use crate::closed_loop::Cancel;
use crate::env::{Env, EnvParams, ResetPlan, StepInfo};
use crate::error::{CoreError, Result};

/// When a finished episode is reset: "next-step" | "same-step" | "park".
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Autoreset {
    /// The step after the one that ended the episode resets it (its action is ignored).
    NextStep,
    /// The step that ends the episode resets it and reports the final observation apart.
    SameStep,
    /// No autoreset: an env whose episode ended is parked, not stepped again (its action
    /// is ignored, it costs nothing) until a [`Batch::reset`] selects it. A parked row
    /// repeats the ended episode's final observation, time, errors, envelope flag,
    /// metrics and saturation count, with zero reward, `terminated` and `truncated`
    /// false, and [`EnvOut::parked`] set.
    Park,
}

/// Batches smaller than this step on the calling thread whatever `num_threads` is.
pub const PARALLEL_MIN_ENVS: usize = 64;

/// Per-env outcome of one batched step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EnvOut {
    /// The decision's outcome (zeros for an env that was reset instead, next-step mode).
    pub info: StepInfo,
    /// Next-step mode: this step reset the env instead of stepping it.
    pub was_reset: bool,
    /// The episode ended at this step (same-step mode: the final observation is in
    /// `final_obs` and the returned observation is the new episode's first).
    pub ended: bool,
    /// Where this step reset the env (`was_reset`, or `ended` in same-step mode): the new
    /// episode's first sample, time t [s], errors (x_e, y_e, z_e) [m], outside the
    /// envelope.
    pub reset_info: (f64, [f64; 3], bool),
    /// Park mode: the env's episode ended at an earlier step and it was not stepped.
    pub parked: bool,
}

/// A batch of environments with shared parameters.
#[derive(Serialize, Deserialize, Debug, Clone)]
pub struct Batch {
    params: EnvParams,
    envs: Vec<Env>,
    needs_reset: Vec<bool>,
    autoreset: Autoreset,
    num_threads: usize,
    #[serde(skip)]
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
    /// Process that built `pool`: a forked child (SubprocVecEnv, AsyncVectorEnv) has no
    /// pool threads and builds its own.
    #[serde(skip)]
    pool_pid: u32,
}

impl Batch {
    /// `n` environments; env i is seeded `seed + i` (wrapping). `cancel` is polled before
    /// each env is built: once it is cancelled the call ends with an error.
    pub fn new(
        params: EnvParams,
        n: usize,
        seed: u64,
        autoreset: Autoreset,
        num_threads: usize,
        cancel: &Cancel,
    ) -> Result<Self> {
        // Rejected before anything is allocated, with the estimated memory.
        limits::check_num_envs("num_envs", u64::try_from(n).unwrap_or(u64::MAX))?;
        if num_threads == 0 || num_threads as u64 > limits::MAX_THREADS {
            return Err(CoreError::invalid(
                "num_threads",
                num_threads,
                format!("an integer from 1 to {}", limits::MAX_THREADS),
            ));
        }
        // Exactly n slots up front (n is capped above): collecting through `Result` would
        // grow the vector by doubling, and the copies it leaves behind can stay resident.
        let mut envs = Vec::with_capacity(n);
        for i in 0..n {
            if cancel.is_cancelled() {
                return Err(CoreError::invalid("num_envs", n, "(interrupted)"));
            }
            envs.push(Env::new(&params, seed.wrapping_add(i as u64))?);
        }
        let mut b = Batch {
            params,
            envs,
            needs_reset: vec![false; n],
            autoreset,
            num_threads,
            pool: None,
            pool_pid: 0,
        };
        b.ensure_pool();
        Ok(b)
    }

    fn ensure_pool(&mut self) {
        let pid = std::process::id();
        if self.pool_pid != pid {
            // A pool inherited through fork has no threads here; never touch it.
            std::mem::forget(self.pool.take());
            self.pool_pid = pid;
        }
        if self.pool.is_none() && self.num_threads > 1 {
            self.pool = rayon::ThreadPoolBuilder::new()
                .num_threads(self.num_threads - 1)
                .build()
                .ok()
                .map(std::sync::Arc::new);
        }
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether the batch is empty (never: at least one env).
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Shared parameters.
    pub fn params(&self) -> &EnvParams {
        &self.params
    }

    /// The autoreset mode.
    pub fn autoreset(&self) -> Autoreset {
        self.autoreset
    }

    /// Env `i` (panics when `i >= len()`; see [`Batch::get`]).
    pub fn env(&self, i: usize) -> &Env {
        &self.envs[i]
    }

    /// Env `i`, or `None` when `i >= len()` (for indices from Python).
    pub fn get(&self, i: usize) -> Option<&Env> {
        self.envs.get(i)
    }

    /// Observation dimension.
    pub fn obs_dim(&self) -> usize {
        self.params.mode.obs_dim()
    }

    /// Action dimension.
    pub fn act_dim(&self) -> usize {
        self.params.mode.act_dim()
    }

    /// Resets the envs selected by `mask` (all when `None`) with `options`; `seeds`, when
    /// given, holds one seed per env of the batch (only the selected ones are used).
    /// Writes every env's current observation into `obs` (N x obs_dim). On error nothing
    /// changes. `cancel` is polled before each selected env is reset: once it is
    /// cancelled the call ends with an error, the batch unchanged.
    pub fn reset(
        &mut self,
        seeds: Option<&[Option<u64>]>,
        mask: Option<&[bool]>,
        options: &ResetPlan,
        obs: &mut [f32],
        cancel: &Cancel,
    ) -> Result<()> {
        let n = self.envs.len();
        let d = self.obs_dim();
        if let Some(s) = seeds {
            if s.len() != n {
                return Err(CoreError::Shape {
                    name: "seed".into(),
                    expected: format!("({n},)"),
                    given: format!("({},)", s.len()),
                });
            }
        }
        if let Some(m) = mask {
            if m.len() != n {
                return Err(CoreError::Shape {
                    name: "options[\"reset_mask\"]".into(),
                    expected: format!("({n},)"),
                    given: format!("({},)", m.len()),
                });
            }
        }
        if obs.len() != n * d {
            return Err(CoreError::Shape {
                name: "obs".into(),
                expected: format!("({n}, {d})"),
                given: format!("({},)", obs.len()),
            });
        }
        let params = self.params;
        let selected = |i: usize| mask.is_none_or(|m| m[i]);
        // Draw into copies first so that an error leaves the batch unchanged.
        let mut fresh: Vec<(usize, Env)> = Vec::new();
        for i in (0..n).filter(|i| selected(*i)) {
            if cancel.is_cancelled() {
                return Err(CoreError::invalid("reset", i, "(interrupted)"));
            }
            let mut e = self.envs[i].clone();
            e.reset(&params, seeds.and_then(|s| s[i]), options, None)?;
            fresh.push((i, e));
        }
        for (i, e) in fresh {
            self.envs[i] = e;
            self.needs_reset[i] = false;
        }
        for (e, o) in self.envs.iter().zip(obs.chunks_mut(d)) {
            e.observe(&params, o);
        }
        Ok(())
    }

    /// Steps every env with its row of `actions` (N x act_dim). Non-finite actions are
    /// rejected before anything changes. Writes observations into `obs` (N x obs_dim),
    /// final observations of episodes that ended into `final_obs` (same-step mode; other
    /// rows are left alone) and per-env outcomes into `out`. `cancel` is polled at every
    /// control period of every env: once it is cancelled the envs' decisions end where
    /// they are, half-way, so the caller that cancelled must reset every env before the
    /// next step.
    pub fn step(
        &mut self,
        actions: &[f32],
        obs: &mut [f32],
        final_obs: &mut [f32],
        out: &mut [EnvOut],
        cancel: &Cancel,
    ) -> Result<()> {
        let n = self.envs.len();
        let (a, d) = (self.act_dim(), self.obs_dim());
        if actions.len() != n * a {
            return Err(CoreError::Shape {
                name: "actions".into(),
                expected: format!("({n}, {a})"),
                given: format!("({},)", actions.len()),
            });
        }
        if obs.len() != n * d || final_obs.len() != n * d || out.len() != n {
            return Err(CoreError::Shape {
                name: "step buffers".into(),
                expected: format!("({n}, {d})"),
                given: format!("({},)", obs.len()),
            });
        }
        if let Some(j) = actions.iter().position(|x| !x.is_finite()) {
            return Err(CoreError::invalid(
                "actions",
                format!("{} at env {}, index {}", actions[j], j / a, j % a),
                "finite numbers (out-of-range values are clipped to [-1, 1])",
            ));
        }
        let autoreset = self.autoreset;
        let params = self.params;
        let level = crate::math::lanes::level();
        // One thread, or too little work to repay waking another (a few envs' steps cost
        // less than a thread's wake-up): the calling thread steps every env. Otherwise the
        // calling thread and the pool's `num_threads - 1` workers claim blocks of envs as
        // they go ([`Claims`]): no hand-off of the whole call to the pool and back (each
        // costs a thread wake-up), and a worker that wakes late, or a thread that runs
        // slower, steps fewer envs instead of holding the step up. Without a pool (its
        // threads could not be started) the calling thread steps them all.
        let pool = if self.num_threads > 1 && n >= PARALLEL_MIN_ENVS {
            self.ensure_pool();
            self.pool.clone()
        } else {
            None
        };
        let threads = self.num_threads;
        let claims = Claims::new(
            (&mut self.envs, &mut self.needs_reset),
            actions,
            (obs, final_obs),
            out,
            (a, d),
        );
        let run = || -> Result<()> {
            step_rows(
                level,
                &params,
                autoreset,
                std::iter::from_fn(|| claims.claim()).flatten(),
                cancel,
            )
        };
        let Some(pool) = pool else {
            return run();
        };
        // The first error of any thread (an autoreset that failed) is returned.
        let error = std::sync::Mutex::new(None);
        let keep = |r: Result<()>| {
            if let Err(e) = r {
                if let Ok(mut g) = error.lock() {
                    g.get_or_insert(e);
                }
            }
        };
        pool.in_place_scope(|scope| {
            for _ in 1..threads {
                let (keep, run) = (&keep, &run);
                scope.spawn(move |_| keep(run()));
            }
            keep(run());
        });
        match error.into_inner() {
            Ok(Some(e)) => Err(e),
            _ => Ok(()),
        }
    }
}
