//! Cooperative cancellation of long calls (no paper equation): the [`Cancel`] token that
//! a caller hands to [`simulate_into`](super::simulate_into), the env's decision loop and
//! the batch's calls, which poll it at each control sample (or every few envs) and stop
//! early once it is cancelled.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// A cancellation token for the long calls it is handed to: [`Cancel::cancel`] asks them
/// to stop at their next polling point (a control sample, an env, a chunk of a saved
/// state). Clones share one flag, so the caller keeps a clone (or the token, handing out
/// a reference) and cancels from another thread; calls holding other tokens are not
/// affected. What a stopped call returns is said by each call.
///
/// The Python binding makes one token per long call and cancels it when Ctrl-C arrives
/// while that call runs. [`Cancel::never`] is the token of calls nobody cancels: it holds
/// no flag, so it costs no allocation and its polls no memory access.
#[derive(Debug, Clone)]
pub struct Cancel(Option<Arc<AtomicBool>>);

impl Cancel {
    /// A new token, not cancelled.
    pub fn new() -> Self {
        Cancel(Some(Arc::new(AtomicBool::new(false))))
    }

    /// A token that is never cancelled ([`Cancel::cancel`] does nothing on it).
    #[inline]
    pub const fn never() -> Self {
        Cancel(None)
    }

    /// Asks the calls holding this token (or a clone of it) to stop.
    pub fn cancel(&self) {
        if let Some(flag) = &self.0 {
            flag.store(true, Ordering::Relaxed);
        }
    }

    /// Whether [`Cancel::cancel`] was called on this token or a clone: one relaxed atomic
    /// load, the cost of a polling point.
    #[inline]
    pub fn is_cancelled(&self) -> bool {
        match &self.0 {
            Some(flag) => flag.load(Ordering::Relaxed),
            None => false,
        }
    }
}

impl Default for Cancel {
    /// A new token, not cancelled (as [`Cancel::new`]).
    fn default() -> Self {
        Cancel::new()
    }
}
