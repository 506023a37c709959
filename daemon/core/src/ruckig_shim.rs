//! Jerk-limited time parameterization: the ruckig C++ core behind a tiny, allocation-free
//! interface with a compile-time number of degrees of freedom (7 for one arm, 14 for both).
//!
//! One object per use, created at start-up; [`Ruckig::calculate`] plans a whole trajectory
//! from the current to a target state, [`Ruckig::at_time`] samples it, and [`Ruckig::update`]
//! is ruckig's online step. None of them allocates (checked in `rt-tests`).
//!
//! ```
//! use dgv_core::ruckig_shim::{Ruckig, RuckigInput, RuckigResult};
//! let mut otg = Ruckig::<7>::new(0.001);
//! let mut input = RuckigInput::<7>::at_rest(&[0.0; 7], &[2.0; 7], &[10.0; 7], &[5000.0; 7]);
//! input.target_position = [0.1; 7];
//! let (result, duration_s) = otg.calculate(&input);
//! assert_eq!(result, RuckigResult::Working);
//! let (p, v, _a) = otg.at_time(duration_s);
//! assert!((p[3] - 0.1).abs() < 1e-9 && v[3].abs() < 1e-9);
//! ```

use std::alloc::{alloc, dealloc, Layout};
use std::ffi::c_void;
use std::ptr::NonNull;

/// How the DoFs are synchronized (ruckig's `Synchronization`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(i32)]
pub enum Synchronization {
    /// All DoFs reach the target at the same time (default).
    Time = 0,
    /// Synchronize only when necessary.
    TimeIfNecessary = 1,
    /// Phase-synchronize (straight line) when possible.
    Phase = 2,
    /// Every DoF independently.
    None = 3,
}

/// ruckig's result codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RuckigResult {
    /// Calculated normally.
    Working,
    /// The trajectory has reached its target.
    Finished,
    /// Unclassified error.
    Error,
    /// Invalid input (limits ≤ 0, non-finite values, …).
    ErrorInvalidInput,
    /// Duration beyond numerical limits.
    ErrorTrajectoryDuration,
    /// Positional limits exceeded.
    ErrorPositionalLimits,
    /// Conflict with zero limits.
    ErrorZeroLimits,
    /// Step 1 failed.
    ErrorExecutionTimeCalculation,
    /// Step 2 failed.
    ErrorSynchronizationCalculation,
}

impl RuckigResult {
    fn from_code(code: i32) -> Self {
        match code {
            0 => Self::Working,
            1 => Self::Finished,
            -100 => Self::ErrorInvalidInput,
            -101 => Self::ErrorTrajectoryDuration,
            -102 => Self::ErrorPositionalLimits,
            -104 => Self::ErrorZeroLimits,
            -110 => Self::ErrorExecutionTimeCalculation,
            -111 => Self::ErrorSynchronizationCalculation,
            _ => Self::Error,
        }
    }

    /// Whether a trajectory was produced.
    pub fn is_ok(self) -> bool {
        matches!(self, Self::Working | Self::Finished)
    }
}

/// Input of one calculation, laid out as the C shim expects.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuckigInput<const N: usize> {
    /// Current position (rad).
    pub current_position: [f64; N],
    /// Current velocity (rad/s).
    pub current_velocity: [f64; N],
    /// Current acceleration (rad/s²).
    pub current_acceleration: [f64; N],
    /// Target position (rad).
    pub target_position: [f64; N],
    /// Target velocity (rad/s).
    pub target_velocity: [f64; N],
    /// Target acceleration (rad/s²).
    pub target_acceleration: [f64; N],
    /// Velocity limit (rad/s).
    pub max_velocity: [f64; N],
    /// Acceleration limit (rad/s²).
    pub max_acceleration: [f64; N],
    /// Jerk limit (rad/s³).
    pub max_jerk: [f64; N],
    /// Lower bound on the duration (s); NaN for none.
    pub minimum_duration: f64,
    /// A [`Synchronization`] as `i32`.
    pub synchronization: i32,
    /// A [`ControlInterface`] as `i32`.
    pub control_interface: i32,
}

/// What the target constrains (ruckig's `ControlInterface`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(i32)]
pub enum ControlInterface {
    /// Reach the target position, velocity and acceleration (default).
    Position = 0,
    /// Reach the target velocity and acceleration; positions are free (braking).
    Velocity = 1,
}

impl<const N: usize> RuckigInput<N> {
    /// At rest at `position`, target = `position`, with the given limits.
    pub fn at_rest(
        position: &[f64; N],
        max_velocity: &[f64; N],
        max_acceleration: &[f64; N],
        max_jerk: &[f64; N],
    ) -> Self {
        Self {
            current_position: *position,
            current_velocity: [0.0; N],
            current_acceleration: [0.0; N],
            target_position: *position,
            target_velocity: [0.0; N],
            target_acceleration: [0.0; N],
            max_velocity: *max_velocity,
            max_acceleration: *max_acceleration,
            max_jerk: *max_jerk,
            minimum_duration: f64::NAN,
            synchronization: Synchronization::Time as i32,
            control_interface: ControlInterface::Position as i32,
        }
    }
}

type SizeFn = unsafe extern "C" fn() -> usize;
type InitFn = unsafe extern "C" fn(*mut c_void, f64) -> i32;
type DropFn = unsafe extern "C" fn(*mut c_void);
type CalculateFn = unsafe extern "C" fn(*mut c_void, *const c_void, *mut f64) -> i32;
type UpdateFn = unsafe extern "C" fn(*mut c_void, *const c_void, *mut f64, *mut f64, *mut f64) -> i32;
type AtTimeFn = unsafe extern "C" fn(*const c_void, f64, *mut f64, *mut f64, *mut f64);

struct Api {
    storage_size: SizeFn,
    storage_align: SizeFn,
    input_size: SizeFn,
    init: InitFn,
    drop: DropFn,
    calculate: CalculateFn,
    update: UpdateFn,
    at_time: AtTimeFn,
}

macro_rules! shim_api {
    ($n:literal, $size:ident, $align:ident, $input:ident, $init:ident, $drop:ident, $calc:ident, $update:ident, $at:ident) => {
        unsafe extern "C" {
            fn $size() -> usize;
            fn $align() -> usize;
            fn $input() -> usize;
            fn $init(storage: *mut c_void, delta_time: f64) -> i32;
            fn $drop(storage: *mut c_void);
            fn $calc(storage: *mut c_void, input: *const c_void, duration: *mut f64) -> i32;
            fn $update(
                storage: *mut c_void,
                input: *const c_void,
                p: *mut f64,
                v: *mut f64,
                a: *mut f64,
            ) -> i32;
            fn $at(storage: *const c_void, t: f64, p: *mut f64, v: *mut f64, a: *mut f64);
        }

        impl Ruckig<$n> {
            /// A planner for a control cycle of `delta_time_s` (used by [`Ruckig::update`]).
            pub fn new(delta_time_s: f64) -> Self {
                static API: Api = Api {
                    storage_size: $size,
                    storage_align: $align,
                    input_size: $input,
                    init: $init,
                    drop: $drop,
                    calculate: $calc,
                    update: $update,
                    at_time: $at,
                };
                Self::with_api(&API, delta_time_s)
            }
        }
    };
}

/// A ruckig planner for `N` DoFs (7 or 14) with its trajectory, input and output buffers.
pub struct Ruckig<const N: usize> {
    storage: NonNull<u8>,
    layout: Layout,
    api: &'static Api,
}

// SAFETY: the C++ object is owned exclusively by this value and has no thread affinity.
unsafe impl<const N: usize> Send for Ruckig<N> {}

shim_api!(
    7,
    dgv_ruckig7_storage_size,
    dgv_ruckig7_storage_align,
    dgv_ruckig7_input_size,
    dgv_ruckig7_init,
    dgv_ruckig7_drop,
    dgv_ruckig7_calculate,
    dgv_ruckig7_update,
    dgv_ruckig7_at_time
);
shim_api!(
    14,
    dgv_ruckig14_storage_size,
    dgv_ruckig14_storage_align,
    dgv_ruckig14_input_size,
    dgv_ruckig14_init,
    dgv_ruckig14_drop,
    dgv_ruckig14_calculate,
    dgv_ruckig14_update,
    dgv_ruckig14_at_time
);

impl<const N: usize> Ruckig<N> {
    fn with_api(api: &'static Api, delta_time_s: f64) -> Self {
        // SAFETY: the size functions have no preconditions.
        let (size, align, input_size) =
            unsafe { ((api.storage_size)(), (api.storage_align)(), (api.input_size)()) };
        assert_eq!(input_size, size_of::<RuckigInput<N>>(), "C shim input layout");
        let layout = Layout::from_size_align(size, align).expect("ruckig storage layout");
        // SAFETY: layout has a non-zero size (the C++ object is not empty).
        let storage = NonNull::new(unsafe { alloc(layout) }).expect("allocate ruckig storage");
        // SAFETY: storage is fresh, sized and aligned for the C++ object.
        let rc = unsafe { (api.init)(storage.as_ptr().cast(), delta_time_s) };
        assert_eq!(rc, 0, "ruckig construction failed");
        Self { storage, layout, api }
    }

    /// Plans the time-optimal jerk-limited trajectory for `input`; returns the result and its
    /// duration (s). The trajectory is kept for [`at_time`](Self::at_time).
    pub fn calculate(&mut self, input: &RuckigInput<N>) -> (RuckigResult, f64) {
        let mut duration = 0.0;
        // SAFETY: storage holds a constructed planner; input matches the C layout (checked in
        // `new`); duration is a valid out pointer.
        let code = unsafe {
            (self.api.calculate)(
                self.storage.as_ptr().cast(),
                (input as *const RuckigInput<N>).cast(),
                &mut duration,
            )
        };
        (RuckigResult::from_code(code), duration)
    }

    /// Position, velocity and acceleration of the last calculated trajectory at `time_s`.
    pub fn at_time(&self, time_s: f64) -> ([f64; N], [f64; N], [f64; N]) {
        let (mut p, mut v, mut a) = ([0.0; N], [0.0; N], [0.0; N]);
        // SAFETY: storage holds a constructed planner; the out arrays have N entries.
        unsafe {
            (self.api.at_time)(
                self.storage.as_ptr().cast(),
                time_s,
                p.as_mut_ptr(),
                v.as_mut_ptr(),
                a.as_mut_ptr(),
            )
        };
        (p, v, a)
    }

    /// ruckig's online step: the state one control cycle ahead.
    pub fn update(&mut self, input: &RuckigInput<N>) -> (RuckigResult, [f64; N], [f64; N], [f64; N]) {
        let (mut p, mut v, mut a) = ([0.0; N], [0.0; N], [0.0; N]);
        // SAFETY: as in `calculate`; the out arrays have N entries.
        let code = unsafe {
            (self.api.update)(
                self.storage.as_ptr().cast(),
                (input as *const RuckigInput<N>).cast(),
                p.as_mut_ptr(),
                v.as_mut_ptr(),
                a.as_mut_ptr(),
            )
        };
        (RuckigResult::from_code(code), p, v, a)
    }
}

impl<const N: usize> Drop for Ruckig<N> {
    fn drop(&mut self) {
        // SAFETY: storage holds a constructed planner, destroyed once, then freed with the
        // layout it was allocated with.
        unsafe {
            (self.api.drop)(self.storage.as_ptr().cast());
            dealloc(self.storage.as_ptr(), self.layout);
        }
    }
}
