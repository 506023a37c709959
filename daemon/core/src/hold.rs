//! The hold message: the safe fallback every other mode falls back to. [`write_hold`] commands
//! the measured position (zero increments, zero velocity) and keeps the grippers where they
//! are. The stop path (the `stop` module) decides when a hold is sent rather than a brake or a
//! return to where a streak of holds began.

use dgv_ipc::limits::{ARM_COUNT, JOINT_COUNT};
use dgv_ipc::{ActionIncrements, JointState, PlannerStatus, StatusReason};

/// Opening of the Franka hand at gripper command 0 (m).
pub const GRIPPER_OPEN_WIDTH_M: f64 = 0.08;

/// The gripper command in [0, 1] that keeps a gripper at `width_m`.
pub fn gripper_command_for_width(width_m: f64) -> f64 {
    (1.0 - width_m / GRIPPER_OPEN_WIDTH_M).clamp(0.0, 1.0)
}

/// Writes a hold plan into `out` (status, reason and samples; the caller fills the header).
/// Without a measured state there is nothing to hold relative to: no samples are published
/// and drivers keep their own position.
pub fn write_hold(
    out: &mut ActionIncrements,
    measured: Option<&JointState>,
    samples: usize,
    status: PlannerStatus,
    reason: StatusReason,
) {
    out.status = status.as_u32();
    out.reason = reason.as_u32();
    out.gripper_command = match measured {
        Some(state) => core::array::from_fn(|arm| gripper_command_for_width(state.gripper_width_m[arm])),
        None => [0.0; ARM_COUNT],
    };
    write_hold_samples(out, measured, samples);
}

/// The samples of a hold: start position = measured, `samples` zero increments and
/// velocities; without a measured state, none (start position zero).
pub fn write_hold_samples(out: &mut ActionIncrements, measured: Option<&JointState>, samples: usize) {
    out.start_position_rad = measured.map_or([0.0; JOINT_COUNT], |state| state.position_rad);
    out.sample_count = if measured.is_some() { samples as u32 } else { 0 };
    for k in 0..samples.min(out.position_increment_rad.len()) {
        out.position_increment_rad[k] = [0.0; JOINT_COUNT];
        out.velocity_rad_s[k] = [0.0; JOINT_COUNT];
    }
}
