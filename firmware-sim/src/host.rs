//! Host-only pieces of the firmware simulation (feature `host`): the allocation guard and a
//! wall clock.
//!
//! [`GuardedAlloc`] is a global allocator over the system's that, while [`armed`], either
//! aborts the process on any allocation (the `tod-firmware-sim` binary) or counts it
//! ([`set_abort`]`(false)`, for tests). The frame loop runs armed; start-up and the file I/O
//! around each frame (PNG decode standing in for the camera's DMA, PNG encode for the
//! display link) run disarmed.
#![allow(unsafe_code)]

extern crate std;

use core::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Write;
use std::time::Instant;

static ARMED: AtomicBool = AtomicBool::new(false);
static ABORT: AtomicBool = AtomicBool::new(true);
static VIOLATIONS: AtomicUsize = AtomicUsize::new(0);

/// The system allocator, guarded (see the module docs). Install with `#[global_allocator]`.
#[derive(Debug)]
pub struct GuardedAlloc;

fn check() {
    if ARMED.load(Ordering::SeqCst) {
        VIOLATIONS.fetch_add(1, Ordering::SeqCst);
        if ABORT.load(Ordering::SeqCst) {
            // Disarm first: the write below must not recurse into the guard.
            ARMED.store(false, Ordering::SeqCst);
            let _ = std::io::stderr()
                .write_all(b"tod-firmware-sim: allocation inside the frame loop, aborting\n");
            std::process::abort();
        }
    }
}

// SAFETY: every call is forwarded unchanged to `System`; the guard only reads and writes
// atomics before forwarding.
unsafe impl GlobalAlloc for GuardedAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        check();
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        check();
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        check();
        // SAFETY: `ptr` came from `System` through this allocator with `layout`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Abort (true, the default) or only count (false) on an armed allocation.
pub fn set_abort(abort: bool) {
    ABORT.store(abort, Ordering::SeqCst);
}

/// Allocations counted while armed so far.
pub fn violations() -> usize {
    VIOLATIONS.load(Ordering::SeqCst)
}

/// Runs `f` with the guard armed (only meaningful when [`GuardedAlloc`] is the global
/// allocator; allocations on other threads meanwhile count too).
pub fn armed<R>(f: impl FnOnce() -> R) -> R {
    ARMED.store(true, Ordering::SeqCst);
    let r = f();
    ARMED.store(false, Ordering::SeqCst);
    r
}

/// Wall clock in nanoseconds since its creation.
#[derive(Debug)]
pub struct WallClock(Instant);

impl Default for WallClock {
    fn default() -> Self {
        Self(Instant::now())
    }
}

impl crate::pipeline::Clock for WallClock {
    fn now(&mut self) -> u64 {
        self.0.elapsed().as_nanos() as u64
    }
    fn ticks_per_second(&self) -> u64 {
        1_000_000_000
    }
}
