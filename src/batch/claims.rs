//! How the threads of one step share its envs (no paper equation): each claims the next
//! block of consecutive rows with one atomic add, so the threads finish together and
//! which thread steps an env never changes its results.

use crate::env::Env;

use super::EnvOut;

/// Envs a thread of a step claims at a time (one pack at the widest level).
pub(super) const CLAIM: usize = crate::physics::disturbance::MAX_LANES;

/// The rows of a step, shared by the threads that step it: each thread claims
/// the next block of [`CLAIM`] consecutive envs with one atomic add and steps them
/// ([`step_rows`] keeps its packs filling over the blocks it claims), until none is left.
/// A thread that starts late (its wake-up) or runs slower steps fewer envs, and a parked
/// env costs its claimer next to nothing, so the threads finish together. Which thread
/// steps an env, and in which pack, does not change its results.
pub(super) struct Claims<'s> {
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
pub(super) type ClaimedRow<'s> = (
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
    pub(super) fn new(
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
    pub(super) fn claim(&self) -> Option<impl Iterator<Item = ClaimedRow<'s>>> {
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
pub(super) fn rows<'s>(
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
