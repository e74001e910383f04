//! Cooperative interruption of long calls (no paper equation): the flag that `simulate`,
//! the env's decision loop and the batch's per-env loops poll at each control sample.

/// Cooperative interruption of long calls (Ctrl-C in Python): the binding raises this
/// flag when a signal arrives while a long call runs on a worker thread; [`simulate`],
/// the env's decision loop and the batch's per-env loops stop at their next control
/// sample (or env). The interrupted call's result is discarded by the binding.
static INTERRUPT: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether an interruption of the running calls was requested (see [`set_interrupt`]).
#[inline]
pub fn interrupt_requested() -> bool {
    INTERRUPT.load(std::sync::atomic::Ordering::Relaxed)
}

/// Requests (`true`) or clears (`false`) the interruption of every running long call.
pub fn set_interrupt(on: bool) {
    INTERRUPT.store(on, std::sync::atomic::Ordering::Relaxed);
}
