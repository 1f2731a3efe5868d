//! A counting global allocator: `tpgp bench` reports allocations per call with it and the
//! allocation test proves the step makes none. Register it in the binary that counts:
//! `#[global_allocator] static GLOBAL: CountingAlloc = CountingAlloc;`.
//!
//! Counts are per thread (a benchmark or a test counts only its own calls, not the harness's
//! threads) and cost one thread-local increment per allocation; everything else goes straight
//! to the system allocator.
#![allow(unsafe_code)] // a GlobalAlloc impl is unsafe by definition

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The system allocator, counting allocations (alloc, alloc_zeroed, realloc) per thread.
pub struct CountingAlloc;

thread_local! {
    // const init: no lazy initialisation and no destructor, so it is safe inside the allocator.
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

#[inline]
fn bump() {
    // try_with: during thread teardown the slot may be gone; those allocations are not counted.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

/// Allocations made so far by the calling thread.
pub fn allocations() -> u64 {
    ALLOCATIONS.with(|c| c.get())
}

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        bump();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}
