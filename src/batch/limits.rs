//! The resource caps of the front ends and the memory estimates behind them (no paper
//! equation): how many envs, threads, RK4 steps, samples and episodes one call may ask
//! for, checked before anything is allocated, and the bytes a batch env or a recorded
//! sample takes. A leaf of the batch layer: the configuration layer checks its fields
//! against these caps and exports them ([`limits`]).

use serde::Serialize;

use crate::error::{CoreError, Result};

/// Most envs of a batch.
pub const MAX_ENVS: u64 = 1_000_000;
/// Most recorded samples of one `simulate` run (about 288 B each).
pub const MAX_RECORDED_SAMPLES: u64 = 10_000_000;
/// Most samples of one unrecorded run.
pub const MAX_SAMPLES: u64 = 10_000_000_000;
/// Most decisions per episode.
pub const MAX_EPISODE_STEPS: u64 = 10_000_000;
/// Most RK4 steps per control period.
pub const MAX_N_SUB: u32 = 1000;
/// Most threads of a batch.
pub const MAX_THREADS: u64 = 1024;
/// Most episodes of a bench suite (all groups; also of one group, see [`episodes_cap`]).
pub const MAX_EPISODES: u64 = 1_000_000;
/// Most simulated seconds of a bench suite (sum of episodes x duration).
pub const MAX_SUITE_SECONDS: f64 = 1e9;
/// Most memory a command may plan for its results, in bytes (a third of 24 GiB).
pub const MAX_RESULT_BYTES: u64 = 8 << 30;
/// Memory the bench keeps per episode and result row (arrays, results.json text), in bytes.
pub const BYTES_PER_EPISODE_RESULT: u64 = 1200;

/// The documented resource caps (exported by [`limits`]).
#[derive(Serialize, Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// [`MAX_ENVS`].
    pub max_envs: u64,
    /// [`MAX_RECORDED_SAMPLES`].
    pub max_recorded_samples: u64,
    /// [`MAX_SAMPLES`].
    pub max_samples: u64,
    /// [`MAX_EPISODES`].
    pub max_episodes: u64,
    /// [`MAX_EPISODE_STEPS`].
    pub max_episode_steps: u64,
    /// [`MAX_N_SUB`].
    pub max_n_sub: u32,
    /// [`MAX_THREADS`].
    pub max_threads: u64,
    /// [`MAX_SUITE_SECONDS`].
    pub max_suite_seconds: f64,
    /// [`MAX_RESULT_BYTES`].
    pub max_result_bytes: u64,
    /// [`BYTES_PER_EPISODE_RESULT`].
    pub bytes_per_episode_result: u64,
    /// Estimated bytes per env of a batch.
    pub bytes_per_env: u64,
    /// Estimated bytes per recorded sample.
    pub bytes_per_sample: u64,
}

/// Estimated bytes per env of a batch, an upper bound: the env's inline state, its heap
/// parts at their largest ([`crate::env::Env::MAX_HEAP_BYTES`]: a polyline of the most
/// segments, a disturbance of the most frequencies and terms, with the allocator's
/// overhead), its reset flag, the step buffers (actions, observations, final
/// observations) and outcome. A default batch holds less (smaller heap parts).
pub fn bytes_per_env() -> u64 {
    (std::mem::size_of::<crate::env::Env>()
        + crate::env::Env::MAX_HEAP_BYTES
        + std::mem::size_of::<crate::batch::EnvOut>()
        + 3 * 4 * 40
        + 1) as u64
}

/// Bytes per recorded sample of `simulate` (36 f64 arrays).
pub const BYTES_PER_SAMPLE: u64 = 36 * 8;

/// The resource caps.
pub fn limits() -> Limits {
    Limits {
        max_envs: MAX_ENVS,
        max_recorded_samples: MAX_RECORDED_SAMPLES,
        max_samples: MAX_SAMPLES,
        max_episodes: MAX_EPISODES,
        max_episode_steps: MAX_EPISODE_STEPS,
        max_n_sub: MAX_N_SUB,
        max_threads: MAX_THREADS,
        max_suite_seconds: MAX_SUITE_SECONDS,
        max_result_bytes: MAX_RESULT_BYTES,
        bytes_per_episode_result: BYTES_PER_EPISODE_RESULT,
        bytes_per_env: bytes_per_env(),
        bytes_per_sample: BYTES_PER_SAMPLE,
    }
}

/// Human-readable size of `bytes`.
pub fn fmt_bytes(bytes: f64) -> String {
    const GIB: f64 = 1024.0 * 1024.0 * 1024.0;
    if bytes >= GIB {
        format!("{:.1} GiB", bytes / GIB)
    } else {
        format!("{:.1} MiB", bytes / (1024.0 * 1024.0))
    }
}

/// Checks an env count against [`MAX_ENVS`] before anything is allocated.
pub fn check_num_envs(name: &str, n: u64) -> Result<usize> {
    let per = bytes_per_env() as f64;
    if (1..=MAX_ENVS).contains(&n) {
        if let Ok(n) = usize::try_from(n) {
            return Ok(n);
        }
    }
    Err(CoreError::invalid(
        name,
        format!("{n} (about {} of env state)", fmt_bytes(n as f64 * per)),
        format!(
            "an integer from 1 to {MAX_ENVS} (about {})",
            fmt_bytes(MAX_ENVS as f64 * per)
        ),
    ))
}
