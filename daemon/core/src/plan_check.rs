//! The checked re-parameterization: the chunk the safety filter let through, time-parameterized
//! by ruckig, and sent only if what it commands keeps the margins — the message's samples (its
//! brake included) and the brake from where the next cycle takes over. A plan that does not is
//! shortened, one period at a time; the stop path (the `stop` module) checks its own motions with
//! the same [`PathCheck`].
//!
//! ```
//! use dgv_core::plan_check::{PathCheck, PATH_CHECK_STRIDE_S};
//! let limits = dgv_robot::robot::JointLimits::from_urdf_file(
//!     &dgv_core::config::Config::embedded_default().unwrap().robot.urdf).unwrap();
//! // A 100-sample message at 1 kHz, checked every 10 ms, with room for the longest brake.
//! let check = PathCheck::new(&limits, 100, 0.001);
//! assert!(check.capacity() > (0.1 / PATH_CHECK_STRIDE_S) as usize);
//! ```

use dgv_ipc::limits::{JOINT_COUNT, SAFETY_REASON_COUNT};
use dgv_ipc::ActionIncrements;

use crate::ruckig_shim::RuckigResult;
use crate::safety::SafetyFilter;
use crate::time_parameterization::{commanded_path, PlanStart, TimeParameterizer};
use dgv_robot::collision::ObjectBox;

/// Commanded paths are checked for collision at least this often (s).
pub const PATH_CHECK_STRIDE_S: f64 = 0.01;

/// Why [`parameterize_checked`] sends no plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanRefusal {
    /// Even the shortest plan, or the brake after it, comes closer than this class's margin.
    Collision(dgv_ipc::SafetyReason),
    /// ruckig refused the state or target.
    Ruckig(RuckigResult),
}

/// Scratch for [`parameterize_checked`], sized at start-up.
pub struct PathCheck {
    pub(crate) path: Vec<[f64; JOINT_COUNT]>,
    pub(crate) stride_samples: usize,
    pub(crate) stride_s: f64,
}

impl PathCheck {
    /// Room for `samples` message samples `sample_period_s` apart and the longest brake the
    /// `limits` allow, both checked every [`PATH_CHECK_STRIDE_S`].
    pub fn new(limits: &dgv_robot::robot::JointLimits, samples: usize, sample_period_s: f64) -> Self {
        let stride_samples = ((PATH_CHECK_STRIDE_S / sample_period_s).floor() as usize).max(1);
        let stride_s = stride_samples as f64 * sample_period_s;
        // Braking from full speed and acceleration: ramp the acceleration down and up again,
        // then decelerate (generous: the brake path is sampled more coarsely if it is longer).
        let brake_s = (0..JOINT_COUNT)
            .map(|j| {
                let (v, a, jerk) = (
                    limits.velocity_max_rad_s[j],
                    limits.acceleration_max_rad_s2[j],
                    limits.jerk_max_rad_s3[j],
                );
                if a > 0.0 && jerk > 0.0 {
                    v / a + 3.0 * a / jerk
                } else {
                    0.0
                }
            })
            .fold(0.0, f64::max);
        let capacity = samples.div_ceil(stride_samples) + (brake_s / stride_s).ceil() as usize + 2;
        Self {
            path: vec![[0.0; JOINT_COUNT]; capacity],
            stride_samples,
            stride_s,
        }
    }

    /// Configurations one check can hold.
    pub fn capacity(&self) -> usize {
        self.path.len()
    }
}

/// Time-parameterizes the chunk the safety filter just let through from `start` (see
/// [`TimeParameterizer::along_chunk`]) and checks what would be commanded: the message's
/// samples (its brake included), and the brake from where the next cycle takes over
/// (`period_s` in), must keep the margins. Tries the chunk's first `max_steps` steps (each
/// `period_s` long), then fewer. Returns the steps used, and the collision classes of the
/// tries it dropped in `dropped` (one count per call, for the first).
#[allow(clippy::too_many_arguments)]
pub fn parameterize_checked(
    safety: &mut SafetyFilter,
    timing: &mut TimeParameterizer,
    check: &mut PathCheck,
    start: &PlanStart,
    max_steps: usize,
    period_s: f64,
    objects: &[ObjectBox],
    out: &mut ActionIncrements,
    dropped: &mut [u32; SAFETY_REASON_COUNT],
) -> Result<usize, PlanRefusal> {
    let mut refusal = None;
    let longest = max_steps.min(safety.steps());
    for m in (1..=longest).rev() {
        // Shorter plans keep the longer one's first steps: only the brake is planned again.
        let takeover = if m == longest {
            timing.along_chunk(start, safety.targets(), m, period_s, out)
        } else {
            timing.shorten_chunk(m, out)
        }
        .map_err(PlanRefusal::Ruckig)?;
        match check_commanded(safety, timing, check, &takeover, objects, out).map_err(PlanRefusal::Ruckig)? {
            None => return Ok(m),
            Some(reason) => {
                if refusal.is_none() {
                    dropped[reason as usize] += 1;
                }
                refusal = refusal.or(Some(reason));
            }
        }
    }
    Err(PlanRefusal::Collision(
        refusal.unwrap_or(dgv_ipc::SafetyReason::ObjectCollision),
    ))
}

/// Checks what the plan just written to `out` commands, and the brake from `takeover` (where
/// the next cycle takes over), against the clearance of the safety filter's last reference
/// (see [`SafetyFilter::check_path`]): the first class that comes too close, or `None`.
fn check_commanded(
    safety: &mut SafetyFilter,
    timing: &mut TimeParameterizer,
    check: &mut PathCheck,
    takeover: &PlanStart,
    objects: &[ObjectBox],
    out: &ActionIncrements,
) -> Result<Option<dgv_ipc::SafetyReason>, RuckigResult> {
    let n = commanded_path(out, check.stride_samples, &mut check.path);
    check_then_brake(safety, timing, check, n, takeover, objects)
}

/// Checks the first `n` configurations of `check` and the brake from `takeover` after them
/// (see [`check_commanded`]).
pub(crate) fn check_then_brake(
    safety: &mut SafetyFilter,
    timing: &mut TimeParameterizer,
    check: &mut PathCheck,
    n: usize,
    takeover: &PlanStart,
    objects: &[ObjectBox],
) -> Result<Option<dgv_ipc::SafetyReason>, RuckigResult> {
    let b = timing.brake_path_from(takeover, check.stride_s, &mut check.path[n..])?;
    Ok(safety.check_path(&check.path[..n + b], objects))
}
