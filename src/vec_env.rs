//! Many episodes stepped at once: a batch of [`Env`] values, stepped in one call across a
//! rayon pool of `num_threads` threads, with Gymnasium's next-step or same-step
//! autoreset, or none (park mode, [`Autoreset::Park`]). Env i owns its generator (seeded
//! `seed + i`, as in envpool), so results do not depend on the thread count or on
//! scheduling.
//!
//! The physics is the paper's closed loop of [`crate::sim`] (Eqs. 2-28), unchanged.

use serde::{Deserialize, Serialize};

use crate::env::episode::step_pack;
use crate::env::{Env, EnvParams, ResetPlan, StepInfo};
use crate::error::{CoreError, Result};
use crate::lanes::{compiled_for, Lanes, Level};
use crate::sim::Pack;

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

/// One thread's contiguous share of a batched step: envs, their reset flags, actions,
/// observations, final observations and outcomes.
type Part<'a> = (
    (
        (((&'a mut [Env], &'a mut [bool]), &'a [f32]), &'a mut [f32]),
        &'a mut [f32],
    ),
    &'a mut [EnvOut],
);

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
        crate::config::check_num_envs("num_envs", u64::try_from(n).unwrap_or(u64::MAX))?;
        if num_threads == 0 || num_threads as u64 > crate::config::MAX_THREADS {
            return Err(CoreError::invalid(
                "num_threads",
                num_threads,
                format!("an integer from 1 to {}", crate::config::MAX_THREADS),
            ));
        }
        // Exactly n slots up front (n is capped above): collecting through `Result` would
        // grow the vector by doubling, and the copies it leaves behind can stay resident.
        let mut envs = Vec::with_capacity(n);
        for i in 0..n {
            if crate::sim::interrupt_requested() {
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
            if crate::sim::interrupt_requested() {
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
        let level = crate::lanes::level();
        if self.num_threads == 1 || n < PARALLEL_MIN_ENVS {
            // One thread, or too little work to repay waking another (an env step costs
            // about 5 us, a wake-up tens of us): plain iteration on the calling thread.
            return step_chunk(
                level,
                &params,
                autoreset,
                (&mut self.envs, &mut self.needs_reset),
                actions,
                (obs, final_obs),
                out,
            );
        }
        // The calling thread steps the first of `num_threads` contiguous chunks itself
        // and the pool's `num_threads - 1` workers the others: no hand-off of the whole
        // call to the pool and back (each costs a thread wake-up).
        self.ensure_pool();
        let Some(pool) = self.pool.clone() else {
            unreachable!("ensure_pool builds a pool for num_threads > 1")
        };
        let split = Split::of(self.autoreset, &self.needs_reset, self.num_threads);
        let threads = self.num_threads;
        let mut rest: Part<'_> = (
            (
                (
                    ((&mut self.envs[..], &mut self.needs_reset[..]), actions),
                    obs,
                ),
                final_obs,
            ),
            out,
        );
        let run = move |(((((envs, needs), act), o), fo), res): Part<'_>| -> Result<()> {
            step_chunk(level, &params, autoreset, (envs, needs), act, (o, fo), res)
        };
        // The first error of any chunk (an autoreset that failed) is returned.
        let error = std::sync::Mutex::new(None);
        let keep = |r: Result<()>| {
            if let Err(e) = r {
                if let Ok(mut g) = error.lock() {
                    g.get_or_insert(e);
                }
            }
        };
        pool.in_place_scope(|scope| {
            // The shares are cut off the front one by one (no per-step allocation); the
            // first non-empty one is stepped here after the others are handed out.
            let mut first = None;
            for t in 0..threads {
                let (((((envs, needs), act), o), fo), res) = rest;
                let len = split.share_len(needs, t + 1 == threads);
                let (e0, e1) = envs.split_at_mut(len);
                let (n0, n1) = needs.split_at_mut(len);
                let (a0, a1) = act.split_at(len * a);
                let (o0, o1) = o.split_at_mut(len * d);
                let (f0, f1) = fo.split_at_mut(len * d);
                let (r0, r1) = res.split_at_mut(len);
                rest = (((((e1, n1), a1), o1), f1), r1);
                if len == 0 {
                    continue;
                }
                let part = (((((e0, n0), a0), o0), f0), r0);
                if first.is_none() {
                    first = Some(part);
                } else {
                    let keep = &keep;
                    scope.spawn(move |_| keep(run(part)));
                }
            }
            if let Some(part) = first {
                keep(run(part));
            }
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
    /// ([`crate::sim::set_interrupt`]), checked every [`STATE_CHUNK`] envs, so that saving a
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
            if stoppable && i % STATE_CHUNK == 0 && crate::sim::interrupt_requested() {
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
        if n == 0 || n as u64 > crate::config::MAX_ENVS {
            return Err(bad(&format!("{n} envs")));
        }
        // Every env takes well over 64 bytes: no allocation beyond what the input holds.
        let mut envs = Vec::with_capacity(n.min(rest.len() / 64 + 1));
        for i in 0..n {
            if i % STATE_CHUNK == 0 && crate::sim::interrupt_requested() {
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
        if n == 0 || n as u64 > crate::config::MAX_ENVS || self.needs_reset.len() != n {
            return Err(format!(
                "{n} envs and {} reset flags",
                self.needs_reset.len()
            ));
        }
        if self.num_threads == 0 || self.num_threads as u64 > crate::config::MAX_THREADS {
            return Err(format!("{} threads", self.num_threads));
        }
        let p = &self.params;
        let dims_ok = p.mode.obs_dim() == crate::env::observation::obs_dim(p.mode);
        let base_ok = p.base.validate().is_ok()
            && p.hold >= 1
            && (1..=crate::config::MAX_EPISODE_STEPS).contains(&p.max_episode_steps)
            && (1..=crate::config::MAX_N_SUB).contains(&p.base.n_sub);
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

/// How a batch's step shares its envs among its threads: contiguous shares, equal in
/// size, except in [`Autoreset::Park`] mode with some envs parked, where each share holds
/// an equal number of envs still running (a parked env costs next to nothing), so that a
/// thread whose envs ended early does not wait for the other. Which thread steps an env
/// does not change its results.
#[derive(Debug, Clone, Copy)]
struct Split {
    /// Envs per share (equal shares).
    chunk: usize,
    /// Running envs per share (balanced shares), when balancing.
    running: Option<usize>,
}

impl Split {
    /// The split of envs with these parked flags among `threads` threads.
    fn of(autoreset: Autoreset, parked: &[bool], threads: usize) -> Self {
        let (n, threads) = (parked.len(), threads.max(1));
        let live = match autoreset {
            Autoreset::Park => parked.iter().filter(|p| !**p).count(),
            _ => n,
        };
        Split {
            chunk: n.div_ceil(threads),
            running: (live != 0 && live != n).then(|| live.div_ceil(threads)),
        }
    }

    /// The length of the next share, cut off the front of the envs not yet shared out
    /// (their parked flags `rest`); the `last` share takes them all.
    fn share_len(self, rest: &[bool], last: bool) -> usize {
        match (last, self.running) {
            (true, _) => rest.len(),
            (false, None) => self.chunk.min(rest.len()),
            (false, Some(per)) => {
                let mut seen = 0;
                rest.iter()
                    .position(|p| {
                        seen += usize::from(!*p);
                        seen == per
                    })
                    .map_or(rest.len(), |i| i + 1)
            }
        }
    }
}

fn interrupted() -> CoreError {
    CoreError::invalid("state", "an interrupt (Ctrl-C)", "an uninterrupted call")
}

/// FNV-1a 64 of `bytes`; with `stoppable`, an interrupt request stops it with an error.
fn fnv1a(bytes: &[u8], stoppable: bool) -> Result<u64> {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for chunk in bytes.chunks(STATE_CHUNK * 4096) {
        if stoppable && crate::sim::interrupt_requested() {
            return Err(interrupted());
        }
        for b in chunk {
            h ^= *b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    Ok(h)
}

/// Steps one contiguous share of a batch at dispatch level `level`: resets the envs due
/// for a next-step autoreset, steps the others in packs of the level's lane count
/// ([`step_pack`]) and resets, in same-step mode, those whose episode ended. At avx2 and
/// avx512 the whole share is compiled for the level's feature, the per-env bookkeeping
/// around the packs included ([`compiled_for`]; the same bits).
fn step_chunk(
    level: Level,
    params: &EnvParams,
    autoreset: Autoreset,
    envs: (&mut [Env], &mut [bool]),
    actions: &[f32],
    obs: (&mut [f32], &mut [f32]),
    out: &mut [EnvOut],
) -> Result<()> {
    match level {
        Level::Scalar => step_lanes::<f64, 1>(params, autoreset, envs, actions, obs, out),
        Level::Avx2 => compiled_for(
            level,
            #[inline(always)]
            || step_lanes::<Lanes<4>, 4>(params, autoreset, envs, actions, obs, out),
        ),
        Level::Avx512 => compiled_for(
            level,
            #[inline(always)]
            || step_lanes::<Lanes<8>, 8>(params, autoreset, envs, actions, obs, out),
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

    /// Steps the pack ([`flush`]) and empties it.
    #[inline(always)]
    fn flush<R: Pack<L>>(&mut self, params: &EnvParams, autoreset: Autoreset) -> Result<()> {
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
        )
    }
}

/// The body of [`step_chunk`] for lanes `R` of width `L`: envs go into packs of their
/// [`pack_group`]; a group's last, partial pack is merged with the other groups' into
/// as few packs as they fill.
#[inline(always)]
fn step_lanes<R: Pack<L>, const L: usize>(
    params: &EnvParams,
    autoreset: Autoreset,
    (envs, needs): (&mut [Env], &mut [bool]),
    actions: &[f32],
    (obs, final_obs): (&mut [f32], &mut [f32]),
    out: &mut [EnvOut],
) -> Result<()> {
    let defaults = ResetPlan::default();
    let (a, d) = (params.mode.act_dim(), params.mode.obs_dim());
    let mut pending: [Pending<'_, L>; PACK_GROUPS] = std::array::from_fn(|_| Pending::new());
    for (((((env, nr), act), ob), fo), res) in envs
        .iter_mut()
        .zip(needs.iter_mut())
        .zip(actions.chunks(a))
        .zip(obs.chunks_mut(d))
        .zip(final_obs.chunks_mut(d))
        .zip(out.iter_mut())
    {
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
            p.flush::<R>(params, autoreset)?;
        }
    }
    let mut merged = Pending::<'_, L>::new();
    for p in pending.iter_mut() {
        for k in 0..std::mem::take(&mut p.m) {
            let (Some(env), Some(row)) = (p.envs[k].take(), p.rows[k].take()) else {
                continue;
            };
            if merged.push(env, p.acts[k], row) {
                merged.flush::<R>(params, autoreset)?;
            }
        }
    }
    merged.flush::<R>(params, autoreset)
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
            for k in 0..m {
                let mut one = [pack[k].as_deref_mut()];
                let (ok, ik) = (&mut o[k..=k], &mut infos[k..=k]);
                step_pack::<f64, 1>(&mut one, params, &acts[k..=k], ok, ik);
            }
        } else {
            step_pack::<R, L>(pack, params, &acts[..m], &mut o[..m], &mut infos[..m]);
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
                    step_chunk(
                        level,
                        &params,
                        autoreset,
                        (envs, needs_reset),
                        &act,
                        (&mut obs, &mut fo),
                        &mut out,
                    )
                    .unwrap();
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

    /// The `threads + 1` points where a step cuts its envs ([`Split`]).
    fn split_points(autoreset: Autoreset, parked: &[bool], threads: usize) -> Vec<usize> {
        let split = Split::of(autoreset, parked, threads);
        let mut points = vec![0];
        for t in 0..threads {
            let at = *points.last().unwrap_or(&0);
            points.push(at + split.share_len(&parked[at..], t + 1 == threads));
        }
        points
    }

    #[test]
    fn split_points_share_running_envs_in_park_mode() {
        let p = |s: &str| s.chars().map(|c| c == 'x').collect::<Vec<bool>>();
        // Equal contiguous shares in the other modes and when nothing (or everything) ended.
        assert_eq!(
            split_points(Autoreset::NextStep, &p("xx....xx.."), 2),
            [0, 5, 10]
        );
        assert_eq!(
            split_points(Autoreset::Park, &p(".........."), 3),
            [0, 4, 8, 10]
        );
        assert_eq!(split_points(Autoreset::Park, &p("xxxxxx"), 2), [0, 3, 6]);
        // Park: four running envs, two per thread.
        assert_eq!(
            split_points(Autoreset::Park, &p("..xxxxxx.."), 2),
            [0, 2, 10]
        );
        assert_eq!(
            split_points(Autoreset::Park, &p("x.x.x.x.xx"), 2),
            [0, 4, 10]
        );
        // More threads than running envs: the last shares are empty.
        assert_eq!(
            split_points(Autoreset::Park, &p("x.xx.x"), 4),
            [0, 2, 5, 6, 6]
        );
        assert_eq!(split_points(Autoreset::Park, &p("."), 1), [0, 1]);
        assert_eq!(split_points(Autoreset::Park, &[], 2), [0, 0, 0]);
    }
}
