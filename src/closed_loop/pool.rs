//! Recording buffers kept between runs (no paper equation of its own): the arrays of a
//! recorded [`crate::closed_loop::simulate`] run (SPEC Section 11) are written into buffers
//! taken from a [`BufferPool`], and a buffer whose last user is done goes back to it
//! instead of to the allocator.
//!
//! The point is the memory's first touch, not the allocation: a recorded 3000-s run
//! writes 8.5 MB, and glibc returns freed blocks of that size to the kernel, so without
//! the pool every run takes some 2 100 fresh pages, each a minor page fault, most of
//! what recording adds to a run. Reused buffers are resident already. The pool is
//! bounded in bytes and in buffers ([`BufferPool::new`]); what does not fit is freed.

use std::sync::Mutex;

/// Buffers of `f64` held for reuse, at most `max_bytes` of capacity in at most
/// `max_buffers` buffers.
pub struct BufferPool {
    held: Mutex<Held>,
    max_bytes: usize,
    max_buffers: usize,
}

struct Held {
    bufs: Vec<Vec<f64>>,
    bytes: usize,
}

/// The pool of the recorded arrays that the Python binding hands to NumPy: 32 MiB (the
/// arrays of about four recorded 3000-s runs) in at most 64 buffers.
pub static RECORDING: BufferPool = BufferPool::new(32 << 20, 64);

impl BufferPool {
    /// An empty pool that holds at most `max_bytes` of capacity in at most
    /// `max_buffers` buffers.
    pub const fn new(max_bytes: usize, max_buffers: usize) -> Self {
        BufferPool {
            held: Mutex::new(Held {
                bufs: Vec::new(),
                bytes: 0,
            }),
            max_bytes,
            max_buffers,
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Held> {
        // The pool's state is valid between any two statements: a panic elsewhere while
        // it was locked leaves nothing half-done.
        self.held.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// An empty buffer with room for at least `cap` values: the held buffer of the
    /// smallest capacity from `cap` to `2 cap` (best fit), else a new one. `cap = 0`
    /// never allocates.
    pub fn take(&self, cap: usize) -> Vec<f64> {
        if cap == 0 {
            return Vec::new();
        }
        let mut h = self.lock();
        let best = h
            .bufs
            .iter()
            .enumerate()
            .filter(|(_, b)| b.capacity() >= cap && b.capacity() / 2 <= cap)
            .min_by_key(|(_, b)| b.capacity())
            .map(|(i, _)| i);
        match best {
            Some(i) => {
                let b = h.bufs.swap_remove(i);
                h.bytes -= bytes_of(&b);
                b
            }
            None => {
                drop(h);
                Vec::with_capacity(cap)
            }
        }
    }

    /// Hands `buf` back: kept (emptied) when it fits within the pool's bounds, else freed.
    pub fn give(&self, mut buf: Vec<f64>) {
        let n = bytes_of(&buf);
        if n == 0 || n > self.max_bytes {
            return;
        }
        buf.clear();
        let mut h = self.lock();
        if h.bufs.len() < self.max_buffers && h.bytes + n <= self.max_bytes {
            h.bytes += n;
            h.bufs.push(buf);
        }
    }

    /// Bytes of capacity held now.
    #[cfg(test)]
    fn held_bytes(&self) -> usize {
        self.lock().bytes
    }

    /// Buffers held now.
    #[cfg(test)]
    fn held_buffers(&self) -> usize {
        self.lock().bufs.len()
    }
}

fn bytes_of(b: &Vec<f64>) -> usize {
    b.capacity() * std::mem::size_of::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reuses_the_best_fit_and_stays_within_its_bounds() {
        let p = BufferPool::new(1000 * 8, 3);
        assert!(p.take(0).capacity() == 0 && p.held_buffers() == 0);
        let mut a = p.take(100);
        a.extend_from_slice(&[1.0; 100]);
        let a_ptr = a.as_ptr();
        p.give(a);
        p.give(Vec::with_capacity(300));
        assert_eq!((p.held_buffers(), p.held_bytes()), (2, 400 * 8));
        // Best fit: 100 for 60 (not 300); emptied; the same memory.
        let b = p.take(60);
        assert!(b.is_empty() && b.capacity() == 100 && b.as_ptr() == a_ptr);
        // Nothing held fits 40 (100 is taken, 300 > 2 x 40): a new buffer.
        assert_eq!(p.take(40).capacity(), 40);
        assert_eq!(p.held_buffers(), 1);
        // More than 2 cap is not used: a new one, the 300 stays.
        assert_eq!(p.take(149).capacity(), 149);
        assert_eq!(p.take(150).capacity(), 300);
        assert_eq!(p.held_buffers(), 0);
        // Bytes bound: 600 + 300 fit, then 200 more do not.
        p.give(Vec::with_capacity(600));
        p.give(Vec::with_capacity(300));
        p.give(Vec::with_capacity(200));
        assert_eq!((p.held_buffers(), p.held_bytes()), (2, 900 * 8));
        // Buffer count bound, and a buffer larger than the whole pool is freed.
        p.give(Vec::with_capacity(50));
        p.give(Vec::with_capacity(10));
        p.give(Vec::with_capacity(2000));
        assert_eq!(p.held_buffers(), 3);
        assert!(p.held_bytes() <= 1000 * 8);
    }
}
