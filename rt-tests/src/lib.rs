//! # dgv-rt-tests — the evidence for dgv's real-time claims
//!
//! [`CountingAllocator`] wraps the system allocator and counts the allocations made by the
//! *current thread* inside [`count_allocations`]. Install it as the global allocator of a
//! test binary:
//!
//! ```
//! use dgv_rt_tests::{count_allocations, CountingAllocator};
//!
//! #[global_allocator]
//! static ALLOCATOR: CountingAllocator = CountingAllocator;
//!
//! let (_, none) = count_allocations(|| [0u8; 64].iter().map(|&b| b as u64).sum::<u64>());
//! assert_eq!(none.allocations, 0);
//! let (_, some) = count_allocations(|| vec![1u8; 48]);
//! assert_eq!((some.allocations, some.bytes), (1, 48));
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// Allocations observed by [`count_allocations`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AllocationCount {
    /// Calls to `alloc`, `alloc_zeroed` and `realloc`.
    pub allocations: u64,
    /// Bytes requested by those calls.
    pub bytes: u64,
    /// Calls to `dealloc`.
    pub deallocations: u64,
}

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static BYTES: Cell<u64> = const { Cell::new(0) };
    static DEALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn note_allocation(size: usize) {
    // `try_with`: the allocator may run while thread-locals are being torn down.
    let _ = COUNTING.try_with(|counting| {
        if counting.get() {
            ALLOCATIONS.with(|a| a.set(a.get() + 1));
            BYTES.with(|b| b.set(b.get() + size as u64));
        }
    });
}

/// The system allocator, counting per thread while [`count_allocations`] runs.
pub struct CountingAllocator;

// SAFETY: every call is forwarded unchanged to `System`; the bookkeeping touches only
// const-initialized thread-locals, which never allocate.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_allocation(layout.size());
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_allocation(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_allocation(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        let _ = COUNTING.try_with(|counting| {
            if counting.get() {
                DEALLOCATIONS.with(|d| d.set(d.get() + 1));
            }
        });
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Runs `f` and returns what it allocated on this thread. Only meaningful when
/// [`CountingAllocator`] is the global allocator.
pub fn count_allocations<R>(f: impl FnOnce() -> R) -> (R, AllocationCount) {
    ALLOCATIONS.with(|a| a.set(0));
    BYTES.with(|b| b.set(0));
    DEALLOCATIONS.with(|d| d.set(0));
    COUNTING.with(|c| c.set(true));
    let result = f();
    COUNTING.with(|c| c.set(false));
    let count = AllocationCount {
        allocations: ALLOCATIONS.with(Cell::get),
        bytes: BYTES.with(Cell::get),
        deallocations: DEALLOCATIONS.with(Cell::get),
    };
    (result, count)
}
