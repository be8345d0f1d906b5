//! Progress and cancellation of long core computations (the searches).
//!
//! A process-wide counter that the core advances and any thread may read
//! (the Python side polls it while the search runs with the GIL released),
//! and a cancellation flag the core checks between decisions. One long
//! computation at a time per process (batch runs use separate processes).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

static DONE: AtomicU64 = AtomicU64::new(0);
static TOTAL: AtomicU64 = AtomicU64::new(0);
static CANCEL: AtomicBool = AtomicBool::new(false);

/// Starts a computation of `total` steps (clears a previous cancellation).
pub fn start(total: u64) {
    DONE.store(0, Ordering::Relaxed);
    TOTAL.store(total, Ordering::Relaxed);
    CANCEL.store(false, Ordering::Relaxed);
}

pub fn advance(steps: u64) {
    DONE.fetch_add(steps, Ordering::Relaxed);
}

/// (done, total) of the current computation.
pub fn get() -> (u64, u64) {
    (DONE.load(Ordering::Relaxed), TOTAL.load(Ordering::Relaxed))
}

pub fn request_cancel() {
    CANCEL.store(true, Ordering::Relaxed);
}

pub fn cancelled() -> bool {
    CANCEL.load(Ordering::Relaxed)
}
