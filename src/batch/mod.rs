//! Many episodes stepped at once: a batch of [`Env`] values, stepped in one call across a
//! rayon pool of `num_threads` threads, with Gymnasium's next-step or same-step
//! autoreset, or none (park mode, [`Autoreset::Park`]). Env i owns its generator (seeded
//! `seed + i`, as in envpool), so results do not depend on the thread count or on
//! scheduling.
//!
//! The physics is the paper's closed loop of [`crate::closed_loop`] (Eqs. 2-28), unchanged.

pub mod limits;

use serde::{Deserialize, Serialize};

use crate::closed_loop::{Pack, PackFixed};
use crate::env::episode::step_pack;
use crate::env::{Env, EnvParams, ResetPlan, StepInfo};
use crate::error::{CoreError, Result};
use crate::math::lanes::{compiled_for, Lanes, Level};

/// When a finished episode is reset.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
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
    /// `n` environments; env i is seeded `seed + i` (wrapping).
    pub fn new(
        params: EnvParams,
        n: usize,
        seed: u64,
        autoreset: Autoreset,
        num_threads: usize,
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
            if crate::closed_loop::interrupt_requested() {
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
    /// changes.
    pub fn reset(
        &mut self,
        seeds: Option<&[Option<u64>]>,
        mask: Option<&[bool]>,
        options: &ResetPlan,
        obs: &mut [f32],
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
            if crate::closed_loop::interrupt_requested() {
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
    /// rows are left alone) and per-env outcomes into `out`.
    pub fn step(
        &mut self,
        actions: &[f32],
        obs: &mut [f32],
        final_obs: &mut [f32],
        out: &mut [EnvOut],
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
        // One thread, or too little work to repay waking another (an env step costs about
        // 5 us, a wake-up tens of us): the calling thread steps every env. Otherwise the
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

    /// Serialises the whole batch (parameters, every env's state and generator):
    /// [`STATE_MAGIC`], the format version [`STATE_VERSION`] (u32, little endian), the
    /// postcard payload, and an FNV-1a 64 checksum of everything before it (u64, little
    /// endian).
    pub fn to_bytes(&self) -> Vec<u8> {
        // Without a stop check the writer cannot fail.
        self.write_bytes(false).unwrap_or_default()
    }

    /// [`Batch::to_bytes`] that stops with an error when an interrupt is requested
    /// ([`crate::closed_loop::set_interrupt`]), checked every [`STATE_CHUNK`] envs, so that saving a
    /// large batch can be stopped with Ctrl-C.
    pub fn to_bytes_interruptible(&self) -> Result<Vec<u8>> {
        self.write_bytes(true)
    }

    /// The payload is written field by field exactly as postcard encodes the struct
    /// (fields in declaration order, a sequence as its varint length and its elements), one
    /// env at a time.
    fn write_bytes(&self, stoppable: bool) -> Result<Vec<u8>> {
        let enc = |e: postcard::Error| CoreError::invalid("state", e, "serialisable state");
        let mut out = STATE_MAGIC.to_vec();
        out.extend_from_slice(&STATE_VERSION.to_le_bytes());
        out.extend(postcard::to_stdvec(&self.params).map_err(enc)?);
        out.extend(postcard::to_stdvec(&self.envs.len()).map_err(enc)?);
        for (i, env) in self.envs.iter().enumerate() {
            if stoppable && i % STATE_CHUNK == 0 && crate::closed_loop::interrupt_requested() {
                return Err(interrupted());
            }
            out.extend(postcard::to_stdvec(env).map_err(enc)?);
        }
        out.extend(postcard::to_stdvec(&self.needs_reset).map_err(enc)?);
        out.extend(postcard::to_stdvec(&self.autoreset).map_err(enc)?);
        out.extend(postcard::to_stdvec(&self.num_threads).map_err(enc)?);
        let sum = fnv1a(&out, stoppable)?;
        out.extend_from_slice(&sum.to_le_bytes());
        Ok(out)
    }

    /// Restores a batch from [`Batch::to_bytes`]: checks the header, the version and the
    /// checksum, decodes, then checks the invariants (lengths, env count, finite states,
    /// parameters) before the batch can be used. Corrupted input is an error, never a
    /// panic. An interrupt request stops it with an error.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let bad = |why: &str| {
            CoreError::invalid(
                "state",
                format!("{} bytes", bytes.len()),
                format!("bytes from Batch.to_bytes of this uuv-gym version ({why})"),
            )
        };
        let head = STATE_MAGIC.len() + 4;
        if bytes.len() < head + 8 || bytes[..STATE_MAGIC.len()] != STATE_MAGIC[..] {
            return Err(bad("no uuv-gym state header"));
        }
        let mut v = [0u8; 4];
        v.copy_from_slice(&bytes[STATE_MAGIC.len()..head]);
        let version = u32::from_le_bytes(v);
        if version != STATE_VERSION {
            return Err(bad(&format!(
                "format version {version}, this build reads {STATE_VERSION}"
            )));
        }
        let (body, tail) = bytes.split_at(bytes.len() - 8);
        let mut c = [0u8; 8];
        c.copy_from_slice(tail);
        if u64::from_le_bytes(c) != fnv1a(body, true)? {
            return Err(bad("checksum mismatch: corrupted or truncated"));
        }
        let undecodable = |e: postcard::Error| bad(&format!("undecodable: {e}"));
        let (params, rest) =
            postcard::take_from_bytes::<EnvParams>(&body[head..]).map_err(undecodable)?;
        let (n, mut rest) = postcard::take_from_bytes::<usize>(rest).map_err(undecodable)?;
        if n == 0 || n as u64 > limits::MAX_ENVS {
            return Err(bad(&format!("{n} envs")));
        }
        // Every env takes well over 64 bytes: no allocation beyond what the input holds.
        let mut envs = Vec::with_capacity(n.min(rest.len() / 64 + 1));
        for i in 0..n {
            if i % STATE_CHUNK == 0 && crate::closed_loop::interrupt_requested() {
                return Err(interrupted());
            }
            let (env, r) = postcard::take_from_bytes::<Env>(rest).map_err(undecodable)?;
            envs.push(env);
            rest = r;
        }
        let (needs_reset, rest) =
            postcard::take_from_bytes::<Vec<bool>>(rest).map_err(undecodable)?;
        let (autoreset, rest) =
            postcard::take_from_bytes::<Autoreset>(rest).map_err(undecodable)?;
        let (num_threads, rest) = postcard::take_from_bytes::<usize>(rest).map_err(undecodable)?;
        if !rest.is_empty() {
            return Err(bad("trailing bytes"));
        }
        let mut b = Batch {
            params,
            envs,
            needs_reset,
            autoreset,
            num_threads,
            pool: None,
            pool_pid: 0,
        };
        b.check().map_err(|why| bad(&why))?;
        b.ensure_pool();
        Ok(b)
    }

    /// The invariants of a loaded batch.
    fn check(&self) -> std::result::Result<(), String> {
        let n = self.envs.len();
        if n == 0 || n as u64 > limits::MAX_ENVS || self.needs_reset.len() != n {
            return Err(format!(
                "{n} envs and {} reset flags",
                self.needs_reset.len()
            ));
        }
        if self.num_threads == 0 || self.num_threads as u64 > limits::MAX_THREADS {
            return Err(format!("{} threads", self.num_threads));
        }
        let p = &self.params;
        let dims_ok = p.mode.obs_dim() == crate::env::observation::obs_dim(p.mode);
        let base_ok = p.base.validate().is_ok()
            && p.hold >= 1
            && (1..=limits::MAX_EPISODE_STEPS).contains(&p.max_episode_steps)
            && (1..=limits::MAX_N_SUB).contains(&p.base.n_sub);
        if !(dims_ok && base_ok) {
            return Err("invalid parameters".into());
        }
        match self.envs.iter().position(|e| !e.check(p)) {
            Some(i) => Err(format!("env {i} fails its invariants")),
            None => Ok(()),
        }
    }
}

/// First bytes of a saved batch.
pub const STATE_MAGIC: [u8; 4] = *b"UUVG";
/// Format version of a saved batch (bumped whenever the layout changes).
pub const STATE_VERSION: u32 = 4;

/// FNV-1a, 64 bits.
/// Envs (and checksum bytes, times 4096) between two interrupt checks of the saved-state
/// code.
pub const STATE_CHUNK: usize = 1024;

/// Envs a thread of a step claims at a time (one pack at the widest level).
const CLAIM: usize = crate::physics::disturbance::MAX_LANES;

/// The rows of a step, shared by the threads that step it: each thread claims
/// the next block of [`CLAIM`] consecutive envs with one atomic add and steps them
/// ([`step_rows`] keeps its packs filling over the blocks it claims), until none is left.
/// A thread that starts late (its wake-up) or runs slower steps fewer envs, and a parked
/// env costs its claimer next to nothing, so the threads finish together. Which thread
/// steps an env, and in which pack, does not change its results.
struct Claims<'s> {
    envs: *mut Env,
    needs: *mut bool,
    actions: *const f32,
    obs: *mut f32,
    final_obs: *mut f32,
    out: *mut EnvOut,
    n: usize,
    dims: (usize, usize),
    next: std::sync::atomic::AtomicUsize,
    _rows: std::marker::PhantomData<&'s mut [Env]>,
}

// SAFETY: `Claims` hands each env's rows to one thread only ([`Claims::claim`]); the rows
// are `Send` (checked below), and nothing else reads them while the claims live.
unsafe impl Sync for Claims<'_> {}

// The rows `Claims` hands to other threads may move between threads (the raw pointers
// would not tell the compiler).
const _: () = {
    const fn send<T: Send + ?Sized>() {}
    send::<Env>();
    send::<EnvOut>();
    send::<[f32]>();
};

/// One claimed env's rows: the env, its reset flag, action, observation, final
/// observation and outcome.
type ClaimedRow<'s> = (
    &'s mut Env,
    &'s mut bool,
    &'s [f32],
    &'s mut [f32],
    &'s mut [f32],
    &'s mut EnvOut,
);

impl<'s> Claims<'s> {
    /// Claims on `n` envs' rows: actions `n * a`, observations and final observations
    /// `n * d` (`dims = (a, d)`, checked by the caller).
    fn new(
        (envs, needs): (&'s mut [Env], &'s mut [bool]),
        actions: &'s [f32],
        (obs, final_obs): (&'s mut [f32], &'s mut [f32]),
        out: &'s mut [EnvOut],
        dims: (usize, usize),
    ) -> Self {
        let (n, (a, d)) = (envs.len(), dims);
        assert!(
            needs.len() == n
                && out.len() == n
                && actions.len() == n * a
                && obs.len() == n * d
                && final_obs.len() == n * d,
            "the rows of {n} envs"
        );
        Claims {
            envs: envs.as_mut_ptr(),
            needs: needs.as_mut_ptr(),
            actions: actions.as_ptr(),
            obs: obs.as_mut_ptr(),
            final_obs: final_obs.as_mut_ptr(),
            out: out.as_mut_ptr(),
            n,
            dims,
            next: std::sync::atomic::AtomicUsize::new(0),
            _rows: std::marker::PhantomData,
        }
    }

    /// The rows of the next block of envs no thread has claimed, or `None` when every env
    /// is claimed.
    fn claim(&self) -> Option<impl Iterator<Item = ClaimedRow<'s>>> {
        let lo = self
            .next
            .fetch_add(CLAIM, std::sync::atomic::Ordering::Relaxed);
        if lo >= self.n {
            return None;
        }
        let (len, (a, d)) = (CLAIM.min(self.n - lo), self.dims);
        // SAFETY: the atomic add gives each block [lo, lo + len) of the n envs to one
        // caller only, so the slices below (that block's envs, flags, outcomes and its
        // rows of actions and observations, in bounds by the lengths checked in `new`)
        // alias nothing another thread holds; they borrow from the `'s` borrows `new`
        // took, which nothing else uses while `self` lives.
        let (envs, needs, actions, obs, final_obs, out) = unsafe {
            (
                std::slice::from_raw_parts_mut(self.envs.add(lo), len),
                std::slice::from_raw_parts_mut(self.needs.add(lo), len),
                std::slice::from_raw_parts(self.actions.add(lo * a), len * a),
                std::slice::from_raw_parts_mut(self.obs.add(lo * d), len * d),
                std::slice::from_raw_parts_mut(self.final_obs.add(lo * d), len * d),
                std::slice::from_raw_parts_mut(self.out.add(lo), len),
            )
        };
        Some(rows((envs, needs), actions, (obs, final_obs), out, (a, d)))
    }
}

/// Each env's rows of contiguous slices (actions `a`, observations `d` per env).
fn rows<'s>(
    (envs, needs): (&'s mut [Env], &'s mut [bool]),
    actions: &'s [f32],
    (obs, final_obs): (&'s mut [f32], &'s mut [f32]),
    out: &'s mut [EnvOut],
    (a, d): (usize, usize),
) -> impl Iterator<Item = ClaimedRow<'s>> {
    envs.iter_mut()
        .zip(needs.iter_mut())
        .zip(actions.chunks(a))
        .zip(obs.chunks_mut(d))
        .zip(final_obs.chunks_mut(d))
        .zip(out.iter_mut())
        .map(|(((((env, nr), act), ob), fo), res)| (env, nr, act, ob, fo, res))
}

fn interrupted() -> CoreError {
    CoreError::invalid("state", "an interrupt (Ctrl-C)", "an uninterrupted call")
}

/// FNV-1a 64 of `bytes`; with `stoppable`, an interrupt request stops it with an error.
fn fnv1a(bytes: &[u8], stoppable: bool) -> Result<u64> {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for chunk in bytes.chunks(STATE_CHUNK * 4096) {
        if stoppable && crate::closed_loop::interrupt_requested() {
            return Err(interrupted());
        }
        for b in chunk {
            h ^= *b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    Ok(h)
}

/// Steps the envs whose rows `rows` yields at dispatch level `level`: resets those due
/// for a next-step autoreset, steps the others in packs of the level's lane count
/// ([`step_pack`]) and resets, in same-step mode, those whose episode ended. At avx2 and
/// avx512 the whole loop is compiled for the level's feature, the per-env bookkeeping
/// around the packs included ([`compiled_for`]; the same bits).
fn step_rows<'r>(
    level: Level,
    params: &EnvParams,
    autoreset: Autoreset,
    rows: impl Iterator<Item = ClaimedRow<'r>>,
) -> Result<()> {
    match level {
        Level::Scalar => step_lanes::<f64, 1>(params, autoreset, rows),
        Level::Avx2 => compiled_for(
            level,
            #[inline(always)]
            || step_lanes::<Lanes<4>, 4>(params, autoreset, rows),
        ),
        Level::Avx512 => compiled_for(
            level,
            #[inline(always)]
            || step_lanes::<Lanes<8>, 8>(params, autoreset, rows),
        ),
    }
}

/// Pack groups of a step ([`pack_group`]).
const PACK_GROUPS: usize = 4;

/// The pack group of an env: its disturbance's number of sinusoid frequencies, in four
/// bands (none; up to 5, the paper's; 6-8; 9-12). [`step_lanes`] fills each pack with
/// envs of one group where it can, since a pack pays for the most frequencies and the
/// union of the terms of its lanes: an env without sinusoids next to one with twelve
/// costs as much as that one. An env's results do not depend on its pack (every lane
/// runs the scalar operations), so grouping changes speed only.
#[inline]
fn pack_group(env: &Env) -> usize {
    match env.closed_loop().disturbance().n_freqs() {
        0 => 0,
        1..=5 => 1,
        6..=8 => 2,
        _ => 3,
    }
}

/// A pack being filled: up to `L` envs with their actions and rows.
struct Pending<'r, const L: usize> {
    envs: [Option<&'r mut Env>; L],
    acts: [&'r [f32]; L],
    rows: [Option<Row<'r>>; L],
    m: usize,
}

impl<'r, const L: usize> Pending<'r, L> {
    fn new() -> Self {
        Pending {
            envs: std::array::from_fn(|_| None),
            acts: [&[]; L],
            rows: std::array::from_fn(|_| None),
            m: 0,
        }
    }

    /// Adds an env; whether the pack is now full.
    #[inline(always)]
    fn push(&mut self, env: &'r mut Env, act: &'r [f32], row: Row<'r>) -> bool {
        let m = self.m;
        self.envs[m] = Some(env);
        self.acts[m] = act;
        self.rows[m] = Some(row);
        self.m += 1;
        self.m == L
    }

    /// Steps the pack ([`flush`], with the step's `fixed` buffer) and empties it.
    #[inline(always)]
    fn flush<R: Pack<L>>(
        &mut self,
        params: &EnvParams,
        autoreset: Autoreset,
        fixed: &mut PackFixed<R>,
    ) -> Result<()> {
        let m = std::mem::take(&mut self.m);
        if m == 0 {
            return Ok(());
        }
        flush::<R, L>(
            params,
            autoreset,
            &mut self.envs,
            &self.acts,
            &mut self.rows,
            m,
            fixed,
        )
    }
}

/// The body of [`step_rows`] for lanes `R` of width `L`: envs go into packs of their
/// [`pack_group`]; a group's last, partial pack is merged with the other groups' into
/// as few packs as they fill.
#[inline(always)]
fn step_lanes<'r, R: Pack<L>, const L: usize>(
    params: &EnvParams,
    autoreset: Autoreset,
    rows: impl Iterator<Item = ClaimedRow<'r>>,
) -> Result<()> {
    let defaults = ResetPlan::default();
    let mut pending: [Pending<'r, L>; PACK_GROUPS] = std::array::from_fn(|_| Pending::new());
    // The packs' fixed coefficients, one buffer for the whole step (built once: a
    // kilobytes-large value built per pack cost about 1 % of the batch).
    let mut fixed = PackFixed::<R>::default();
    for (env, nr, act, ob, fo, res) in rows {
        if autoreset == Autoreset::NextStep && *nr {
            env.reset(params, None, &defaults, Some(ob))?;
            *nr = false;
            // The row of a reset holds the reset info (t, errors, envelope flag) and
            // zero reward terms, as Gymnasium's next-step autoreset reports it.
            let (t, errors, diverged) = env.first_sample();
            *res = EnvOut {
                info: StepInfo {
                    t,
                    errors,
                    diverged,
                    ..StepInfo::default()
                },
                was_reset: true,
                ended: false,
                reset_info: (t, errors, diverged),
                parked: false,
            };
            continue;
        }
        if autoreset == Autoreset::Park && *nr {
            // Parked: the ended episode's last sample again, nothing stepped.
            env.observe(params, ob);
            let (t, errors, diverged) = env.first_sample();
            *res = EnvOut {
                info: StepInfo {
                    t,
                    errors,
                    diverged,
                    metrics: env.closed_loop().metrics(),
                    saturated: env.saturated(),
                    ..StepInfo::default()
                },
                parked: true,
                ..EnvOut::default()
            };
            continue;
        }
        let g = if L > 1 { pack_group(env) } else { 0 };
        let p = &mut pending[g % PACK_GROUPS];
        if p.push(env, act, (nr, ob, fo, res)) {
            p.flush::<R>(params, autoreset, &mut fixed)?;
        }
    }
    let mut merged = Pending::<'r, L>::new();
    for p in pending.iter_mut() {
        for k in 0..std::mem::take(&mut p.m) {
            let (Some(env), Some(row)) = (p.envs[k].take(), p.rows[k].take()) else {
                continue;
            };
            if merged.push(env, p.acts[k], row) {
                merged.flush::<R>(params, autoreset, &mut fixed)?;
            }
        }
    }
    merged.flush::<R>(params, autoreset, &mut fixed)
}

/// One env's rows in a step: its reset flag, observation, final observation, outcome.
type Row<'r> = (&'r mut bool, &'r mut [f32], &'r mut [f32], &'r mut EnvOut);

/// Steps a pack of `m` envs ([`step_pack`]) and hands each env's outcome on (same-step
/// autoreset included); empties the pack.
#[inline(always)]
fn flush<R: Pack<L>, const L: usize>(
    params: &EnvParams,
    autoreset: Autoreset,
    pack: &mut [Option<&mut Env>; L],
    acts: &[&[f32]; L],
    rows: &mut [Option<Row<'_>>; L],
    m: usize,
    fixed: &mut PackFixed<R>,
) -> Result<()> {
    let defaults = ResetPlan::default();
    let mut infos = [StepInfo::default(); L];
    {
        let mut o: [&mut [f32]; L] = std::array::from_fn(|_| &mut [][..]);
        for (slot, row) in o.iter_mut().zip(rows.iter_mut()).take(m) {
            if let Some((_, ob, _, _)) = row {
                *slot = &mut ob[..];
            }
        }
        if L > 1 && m <= L / 4 {
            // A pack this sparse (the tail of a batch, N = 1) steps faster one env at a
            // time, with the same bits (every lane runs the scalar operations).
            let one_fixed = &mut PackFixed::default();
            for k in 0..m {
                let mut one = [pack[k].as_deref_mut()];
                let (ok, ik) = (&mut o[k..=k], &mut infos[k..=k]);
                step_pack::<f64, 1>(&mut one, params, &acts[k..=k], ok, ik, one_fixed);
            }
        } else {
            step_pack::<R, L>(
                pack,
                params,
                &acts[..m],
                &mut o[..m],
                &mut infos[..m],
                fixed,
            );
        }
    }
    for ((env, row), info) in pack.iter_mut().zip(rows.iter_mut()).zip(infos).take(m) {
        let (Some(env), Some((needs, ob, fo, res))) = (env.take(), row.take()) else {
            continue;
        };
        let ended = info.terminated || info.truncated;
        let mut reset_info = Default::default();
        match autoreset {
            Autoreset::NextStep | Autoreset::Park => *needs = ended,
            Autoreset::SameStep => {
                if ended {
                    fo.copy_from_slice(ob);
                    env.reset(params, None, &defaults, Some(ob))?;
                    reset_info = env.first_sample();
                }
            }
        }
        *res = EnvOut {
            info,
            was_reset: false,
            ended,
            reset_info,
            parked: false,
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Packs grouped by disturbance ([`pack_group`], at every level wider than scalar)
    /// give every env the bits it gets at the scalar level (no packs, no groups), with
    /// every disturbance family mixed in one batch, in all three autoreset modes, while
    /// episodes end (truncated after 7 decisions, or terminated) and restart.
    #[test]
    fn grouped_packs_step_envs_as_the_scalar_level_does() {
        use crate::config::EnvArgs;
        use crate::env::ActionMode;
        let args = EnvArgs {
            max_episode_steps: 7,
            ..EnvArgs::default()
        };
        let params = args.params(ActionMode::Residual).unwrap();
        let n = 37;
        for autoreset in [Autoreset::NextStep, Autoreset::SameStep, Autoreset::Park] {
            let mut runs = Vec::new();
            for level in Level::available() {
                let mut b = Batch::new(params, n, 11, autoreset, 1).unwrap();
                let groups: std::collections::BTreeSet<usize> =
                    b.envs.iter().map(pack_group).collect();
                assert!(groups.len() >= 3, "groups {groups:?}");
                let d = b.obs_dim();
                let mut trace = Vec::new();
                for k in 0..12 {
                    let act: Vec<f32> = (0..n * 3)
                        .map(|j| ((j * 7 + k * 3) % 11) as f32 / 10.0 - 0.5)
                        .collect();
                    let (mut obs, mut fo) = (vec![0.0f32; n * d], vec![0.0f32; n * d]);
                    let mut out = vec![EnvOut::default(); n];
                    let Batch {
                        envs, needs_reset, ..
                    } = &mut b;
                    let dims = (params.mode.act_dim(), d);
                    let rows = rows(
                        (envs, needs_reset),
                        &act,
                        (&mut obs, &mut fo),
                        &mut out,
                        dims,
                    );
                    step_rows(level, &params, autoreset, rows).unwrap();
                    trace.push(format!(
                        "{:?} {:?} {:?}",
                        obs.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                        fo.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                        out
                    ));
                }
                runs.push((level, trace));
            }
            let (_, first) = &runs[0];
            for (level, trace) in &runs[1..] {
                assert!(
                    trace == first,
                    "{level:?} differs from scalar ({autoreset:?})"
                );
            }
        }
    }

    /// Threads claiming concurrently get every env's rows once, each row with its own
    /// env's slices of actions and observations, whatever the batch size (blocks of
    /// [`CLAIM`] and a shorter last one).
    #[test]
    fn claims_hand_out_every_row_once() {
        use crate::config::EnvArgs;
        use crate::env::ActionMode;
        let params = EnvArgs::default().params(ActionMode::Residual).unwrap();
        let (a, d) = (params.mode.act_dim(), params.mode.obs_dim());
        for n in [1, CLAIM - 1, CLAIM, 3 * CLAIM + 5] {
            let mut b = Batch::new(params, n, 0, Autoreset::NextStep, 1).unwrap();
            let act: Vec<f32> = (0..n * a).map(|j| (j / a) as f32).collect();
            let (mut obs, mut fo) = (vec![0.0f32; n * d], vec![0.0f32; n * d]);
            let mut out = vec![EnvOut::default(); n];
            let Batch {
                envs, needs_reset, ..
            } = &mut b;
            needs_reset.fill(false);
            let claims = Claims::new(
                (envs, needs_reset),
                &act,
                (&mut obs, &mut fo),
                &mut out,
                (a, d),
            );
            let blocks = std::sync::atomic::AtomicUsize::new(0);
            std::thread::scope(|s| {
                for _ in 0..3 {
                    s.spawn(|| {
                        while let Some(block) = claims.claim() {
                            blocks.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            for (_, nr, act, ob, fo, res) in block {
                                assert!(!*nr, "a row handed out twice");
                                *nr = true;
                                let i = act[0];
                                assert!(act.iter().all(|&x| x == i));
                                ob.fill(i);
                                fo.fill(-i);
                                res.info.t = f64::from(i);
                            }
                        }
                        assert!(claims.claim().is_none());
                    });
                }
            });
            assert_eq!(blocks.into_inner(), n.div_ceil(CLAIM));
            assert!(b.needs_reset.iter().all(|&r| r), "every row handed out");
            for i in 0..n {
                assert!(obs[i * d..(i + 1) * d].iter().all(|&x| x == i as f32));
                assert!(fo[i * d..(i + 1) * d].iter().all(|&x| x == -(i as f32)));
                assert_eq!(out[i].info.t, i as f64);
            }
        }
    }
}
