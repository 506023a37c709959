//! The hold planner: the safe fallback that every other mode falls back to. It commands the
//! measured position (zero increments, zero velocity) and keeps the grippers where they are.
//! It is also the whole planner until a model is configured.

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
    match measured {
        Some(state) => {
            out.start_position_rad = state.position_rad;
            for arm in 0..ARM_COUNT {
                out.gripper_command[arm] = gripper_command_for_width(state.gripper_width_m[arm]);
            }
            out.sample_count = samples as u32;
        }
        None => {
            out.start_position_rad = [0.0; JOINT_COUNT];
            out.gripper_command = [0.0; ARM_COUNT];
            out.sample_count = 0;
        }
    }
    for k in 0..samples.min(out.position_increment_rad.len()) {
        out.position_increment_rad[k] = [0.0; JOINT_COUNT];
        out.velocity_rad_s[k] = [0.0; JOINT_COUNT];
    }
}
