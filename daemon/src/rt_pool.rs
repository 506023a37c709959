//! A real-time memory pool for the loop thread: a global allocator that serves the
//! allocations of threads that opted in ([`use_pool_on_this_thread`]) from a fixed, statically
//! reserved block through a TLSF allocator (O(1) allocate and free, crate `rlsf`), and every
//! other allocation from the wrapped allocator (normally `System`).
//!
//! Why: the daemon's own code allocates nothing after start-up, but iceoryx2 0.10 makes one
//! 48-byte heap allocation per `loan_uninit` (an `Rc`, freed when the sample is sent). With the
//! pool, those never reach `malloc` (no lock shared with other threads, no page faults: the
//! pool is in `.bss` and locked with the rest of the process by `mlockall`), and the pool's
//! high-water mark shows it never grows. A pointer is returned to whichever allocator owns its
//! address, so memory may be freed on any thread. When the pool is exhausted the allocation
//! falls back to the wrapped allocator and is counted in [`PoolStats::fallbacks`].
//!
//! ```
//! use dgvd::rt_pool::{stats, use_pool_on_this_thread};
//! // (In a binary: `#[global_allocator] static A: RtPoolAllocator<System> = RtPoolAllocator::new(System);`
//! // without it, as here in a doctest, nothing is routed through the pool.)
//! use_pool_on_this_thread(true);
//! let v = vec![0u8; 16];
//! drop(v);
//! use_pool_on_this_thread(false);
//! assert_eq!(stats().fallbacks, 0);
//! ```

use std::alloc::{GlobalAlloc, Layout};
use std::cell::{Cell, UnsafeCell};
use std::mem::MaybeUninit;
use std::ptr::NonNull;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Bytes reserved for the pool.
pub const POOL_BYTES: usize = 1 << 20;

type Tlsf = rlsf::Tlsf<'static, u32, u32, 24, 8>;

struct Pool {
    memory: UnsafeCell<MaybeUninit<[u8; POOL_BYTES]>>,
    tlsf: UnsafeCell<Tlsf>,
    initialized: UnsafeCell<bool>,
    lock: AtomicBool,
}

// SAFETY: `tlsf`, `initialized` and `memory` are only touched while `lock` is held.
unsafe impl Sync for Pool {}

static POOL: Pool = Pool {
    memory: UnsafeCell::new(MaybeUninit::uninit()),
    tlsf: UnsafeCell::new(Tlsf::new()),
    initialized: UnsafeCell::new(false),
    lock: AtomicBool::new(false),
};

static SERVED: AtomicU64 = AtomicU64::new(0);
static FREED: AtomicU64 = AtomicU64::new(0);
static IN_USE: AtomicU64 = AtomicU64::new(0);
static HIGH_WATER: AtomicU64 = AtomicU64::new(0);
static FALLBACKS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static USE_POOL: Cell<bool> = const { Cell::new(false) };
}

/// Counters of the pool (process-wide).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PoolStats {
    /// Allocations served from the pool.
    pub served: u64,
    /// Pool blocks freed.
    pub freed: u64,
    /// Bytes currently allocated from the pool (requested sizes).
    pub in_use_bytes: u64,
    /// Most bytes ever allocated from the pool at once.
    pub high_water_bytes: u64,
    /// Pool-thread allocations the pool could not serve (went to the wrapped allocator).
    pub fallbacks: u64,
}

/// The pool's counters.
pub fn stats() -> PoolStats {
    PoolStats {
        served: SERVED.load(Ordering::Relaxed),
        freed: FREED.load(Ordering::Relaxed),
        in_use_bytes: IN_USE.load(Ordering::Relaxed),
        high_water_bytes: HIGH_WATER.load(Ordering::Relaxed),
        fallbacks: FALLBACKS.load(Ordering::Relaxed),
    }
}

/// Routes the current thread's allocations through the pool (`true`) or not.
pub fn use_pool_on_this_thread(on: bool) {
    let _ = USE_POOL.try_with(|u| u.set(on));
}

fn uses_pool() -> bool {
    USE_POOL.try_with(|u| u.get()).unwrap_or(false)
}

fn in_pool(ptr: *mut u8) -> bool {
    let start = POOL.memory.get() as usize;
    (start..start + POOL_BYTES).contains(&(ptr as usize))
}

/// Runs `f` on the TLSF with the lock held (a spin lock: the pool's users are the loop thread
/// and, rarely, a thread freeing one of its blocks).
fn with_tlsf<R>(f: impl FnOnce(&mut Tlsf) -> R) -> R {
    while POOL
        .lock
        .compare_exchange_weak(false, true, Ordering::Acquire, Ordering::Relaxed)
        .is_err()
    {
        std::hint::spin_loop();
    }
    // SAFETY: the lock is held, so this is the only reference to the pool's cells.
    let r = unsafe {
        let tlsf = &mut *POOL.tlsf.get();
        if !*POOL.initialized.get() {
            let memory = NonNull::new_unchecked(POOL.memory.get().cast::<u8>());
            tlsf.insert_free_block_ptr(NonNull::slice_from_raw_parts(memory, POOL_BYTES));
            *POOL.initialized.get() = true;
        }
        f(tlsf)
    };
    POOL.lock.store(false, Ordering::Release);
    r
}

/// The global allocator: the pool for opted-in threads, `inner` otherwise.
pub struct RtPoolAllocator<A> {
    inner: A,
}

impl<A> RtPoolAllocator<A> {
    /// Wraps `inner` (e.g. `std::alloc::System`).
    pub const fn new(inner: A) -> Self {
        Self { inner }
    }
}

// SAFETY: every block comes either from the TLSF over the static pool (freed back to it, by
// address) or from `inner` (freed back to `inner`); the bookkeeping uses atomics and a
// const-initialized thread-local, which never allocate.
unsafe impl<A: GlobalAlloc> GlobalAlloc for RtPoolAllocator<A> {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if uses_pool() {
            if let Some(p) = with_tlsf(|t| t.allocate(layout)) {
                SERVED.fetch_add(1, Ordering::Relaxed);
                let now = IN_USE.fetch_add(layout.size() as u64, Ordering::Relaxed) + layout.size() as u64;
                HIGH_WATER.fetch_max(now, Ordering::Relaxed);
                return p.as_ptr();
            }
            FALLBACKS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { self.inner.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if in_pool(ptr) {
            // SAFETY: `ptr` came from this TLSF with `layout`'s alignment.
            with_tlsf(|t| unsafe { t.deallocate(NonNull::new_unchecked(ptr), layout.align()) });
            FREED.fetch_add(1, Ordering::Relaxed);
            IN_USE.fetch_sub(layout.size() as u64, Ordering::Relaxed);
        } else {
            unsafe { self.inner.dealloc(ptr, layout) }
        }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if !in_pool(ptr) && !uses_pool() {
            return unsafe { self.inner.realloc(ptr, layout, new_size) };
        }
        // Move between allocators as needed: allocate (pool or inner), copy, free the old.
        let Ok(new_layout) = Layout::from_size_align(new_size, layout.align()) else {
            return std::ptr::null_mut();
        };
        let new = unsafe { self.alloc(new_layout) };
        if !new.is_null() {
            unsafe {
                std::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size));
                self.dealloc(ptr, layout);
            }
        }
        new
    }
}
