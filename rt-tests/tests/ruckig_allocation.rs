//! The ruckig shim allocates nothing per call — on the Rust side (counting global allocator)
//! and on the C++ side (this binary interposes `malloc`, `calloc` and `realloc`, which
//! libstdc++'s `operator new` binds to).

use std::ffi::c_void;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use dgv_core::ruckig_shim::{Ruckig, RuckigInput};
use dgv_rt_tests::{count_allocations, CountingAllocator};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// `pthread_self()` of the thread whose C allocations are counted (0: nobody).
static COUNTED_THREAD: AtomicUsize = AtomicUsize::new(0);
static C_ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

unsafe extern "C" {
    fn __libc_malloc(size: usize) -> *mut c_void;
    fn __libc_calloc(count: usize, size: usize) -> *mut c_void;
    fn __libc_realloc(ptr: *mut c_void, size: usize) -> *mut c_void;
}

fn note_c_allocation() {
    // SAFETY: pthread_self has no preconditions and does not allocate.
    let me = unsafe { libc::pthread_self() } as usize;
    if COUNTED_THREAD.load(Ordering::Relaxed) == me {
        C_ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

/// # Safety
/// The C `malloc` contract.
#[no_mangle]
pub unsafe extern "C" fn malloc(size: usize) -> *mut c_void {
    note_c_allocation();
    unsafe { __libc_malloc(size) }
}

/// # Safety
/// The C `calloc` contract.
#[no_mangle]
pub unsafe extern "C" fn calloc(count: usize, size: usize) -> *mut c_void {
    note_c_allocation();
    unsafe { __libc_calloc(count, size) }
}

/// # Safety
/// The C `realloc` contract.
#[no_mangle]
pub unsafe extern "C" fn realloc(ptr: *mut c_void, size: usize) -> *mut c_void {
    note_c_allocation();
    unsafe { __libc_realloc(ptr, size) }
}

/// One counted region at a time: the counter is process-wide.
static COUNTING: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn count_c_allocations(f: impl FnOnce()) -> u64 {
    let _only_us = COUNTING.lock().unwrap_or_else(|e| e.into_inner());
    C_ALLOCATIONS.store(0, Ordering::Relaxed);
    // SAFETY: see note_c_allocation.
    COUNTED_THREAD.store(unsafe { libc::pthread_self() } as usize, Ordering::Relaxed);
    f();
    COUNTED_THREAD.store(0, Ordering::Relaxed);
    C_ALLOCATIONS.load(Ordering::Relaxed)
}

fn problem<const N: usize>(k: usize) -> RuckigInput<N> {
    let mut input = RuckigInput::<N>::at_rest(&[0.0; N], &[2.0; N], &[10.0; N], &[5000.0; N]);
    for i in 0..N {
        input.current_position[i] = ((k * 7 + i) as f64 * 0.37).sin();
        input.current_velocity[i] = 0.5 * ((k + i) as f64 * 0.11).cos();
        input.target_position[i] = ((k * 3 + i) as f64 * 0.21).cos();
    }
    input
}

fn exercise<const N: usize>(otg: &mut Ruckig<N>, calls: usize) -> f64 {
    let mut checksum = 0.0;
    for k in 0..calls {
        let input = problem::<N>(k);
        let (result, duration) = otg.calculate(&input);
        assert!(result.is_ok());
        for s in 0..10 {
            checksum += otg.at_time(duration * s as f64 / 10.0).0[0];
        }
        checksum += otg.update(&input).1[N - 1];
    }
    checksum
}

#[test]
fn calculate_at_time_and_update_allocate_nothing_in_rust_or_cpp() {
    let mut seven = Ruckig::<7>::new(0.001);
    let mut fourteen = Ruckig::<14>::new(0.001);
    exercise(&mut seven, 1);
    exercise(&mut fourteen, 1);

    let mut rust = None;
    let c = count_c_allocations(|| {
        let (sum, count) = count_allocations(|| exercise(&mut seven, 1000) + exercise(&mut fourteen, 1000));
        assert!(sum.is_finite());
        rust = Some(count);
    });
    let rust = rust.unwrap();
    println!(
        "shim, 2000 calculate + 20000 at_time + 2000 update calls: {} Rust, {c} C/C++ allocations",
        rust.allocations
    );
    assert_eq!(rust.allocations, 0, "{rust:?}");
    assert_eq!(c, 0, "C/C++ allocations");
}

#[test]
fn the_interposer_sees_cpp_allocations_made_by_the_ruckig_crate() {
    // The official crate allocates per call (docs/dependency-facts.md): if the interposer is
    // wired, it sees them.
    let mut otg = ruckig::Ruckig::new_direct(7, 0.001);
    let mut input = ruckig::InputParameter::new(7);
    input.max_velocity = vec![2.0; 7];
    input.max_acceleration = vec![10.0; 7];
    input.max_jerk = vec![5000.0; 7];
    input.target_position = vec![0.3; 7];
    let mut output = ruckig::OutputParameter::new_direct(7);
    otg.update(&mut input, &mut output);
    let mut rust = None;
    let c = count_c_allocations(|| {
        let ((), count) = count_allocations(|| {
            otg.update(&mut input, &mut output);
        });
        rust = Some(count);
    });
    let rust = rust.unwrap();
    println!(
        "ruckig crate, one update: {} Rust allocations, {c} C/C++ allocations (Rust ones included)",
        rust.allocations
    );
    assert!(
        c > rust.allocations,
        "C++ allocations are visible: {c} C vs {} Rust",
        rust.allocations
    );
}
