//! A counting global allocator for the allocation tests (this crate's and the C ABI's):
//! it wraps `System` and counts every allocation and reallocation made by the current
//! thread. Include it with `#[path]` into a test target, which then has it as its global
//! allocator; a target that does so needs `#![allow(unsafe_code)]` (a `GlobalAlloc` impl is
//! `unsafe` by definition; the libraries themselves stay `unsafe`-free or audited).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// `System`, counting every allocation and reallocation made by the current thread.
pub struct CountingAllocator;

thread_local! {
    // `const` init and no destructor: reading it never allocates or registers anything,
    // so it is safe to use from inside the allocator. Per thread, because the test
    // harness runs tests (and its own bookkeeping) on several threads at once.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn bump() {
    // `try_with` fails only during thread teardown; those allocations are not ours.
    let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
}

// SAFETY: forwards every call to `System` unchanged; the counter has no side effects on
// the memory handed out.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: the caller's contract, forwarded.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: the caller's contract, forwarded.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        // SAFETY: the caller's contract, forwarded.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract, forwarded.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// The allocations (and reallocations) made so far on this thread.
pub fn thread_allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

/// The number of allocations (and reallocations) `f` makes on this thread.
pub fn count_allocations(f: impl FnOnce()) -> usize {
    let before = thread_allocations();
    f();
    thread_allocations() - before
}
