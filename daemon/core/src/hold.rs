//! The hold planner: the safe fallback that every other mode falls back to. [`write_hold`]
//! commands the measured position (zero increments, zero velocity) and keeps the grippers where
//! they are; the pipeline brakes from it and, over a streak of holds, keeps the arms where the
//! streak began ([`HoldAnchor`]). It is also the whole planner until a model is configured.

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

/// A hold brings the arms back to where it began only from at most this far (rad, any joint);
/// farther, the arm was moved on purpose (or pushed) and the hold starts again where it is.
pub const HOLD_RETURN_MAX_RAD: f64 = 0.05;

/// Where a streak of holds keeps the arms, so that a steady load (a grasped object the position
/// controller does not compensate) cannot walk them away: each hold cycle would otherwise
/// command the measured position, which has sagged a little since the last one.
///
/// The first hold of a streak brakes from the measured state and latches the brake's
/// standstill configuration; later holds plan back to it while the arms are within
/// [`HOLD_RETURN_MAX_RAD`] of it. The gripper commands of the last sent plan are kept through
/// the streak (a hold must not open a gripper that holds something).
///
/// ```
/// use dgv_core::hold::HoldAnchor;
/// let mut anchor = HoldAnchor::default();
/// anchor.latch([0.5; 14]);
/// let sagged = [0.497; 14];
/// assert_eq!(anchor.return_target(&sagged), Some([0.5; 14]));
/// assert_eq!(anchor.return_target(&[0.3; 14]), None); // moved on purpose: no return
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct HoldAnchor {
    position_rad: Option<[f64; JOINT_COUNT]>,
    gripper_command: Option<[f64; ARM_COUNT]>,
}

impl HoldAnchor {
    /// Forgets everything (a new task).
    pub fn clear(&mut self) {
        *self = Self::default();
    }

    /// A plan with these gripper commands was sent: the next hold starts a new streak.
    pub fn planned(&mut self, gripper_command: [f64; ARM_COUNT]) {
        self.position_rad = None;
        self.gripper_command = Some(gripper_command);
    }

    /// Forgets the position only (a brake or fault, which do not hold a position).
    pub fn release(&mut self) {
        self.position_rad = None;
    }

    /// Keeps the arms at `position_rad` on the following holds.
    pub fn latch(&mut self, position_rad: [f64; JOINT_COUNT]) {
        self.position_rad = Some(position_rad);
    }

    /// The latched position, if the arms at `measured_rad` are close enough to return to it.
    pub fn return_target(&self, measured_rad: &[f64; JOINT_COUNT]) -> Option<[f64; JOINT_COUNT]> {
        let anchor = self.position_rad?;
        let deviation = anchor
            .iter()
            .zip(measured_rad)
            .map(|(a, m)| (a - m).abs())
            .fold(0.0, f64::max);
        (deviation <= HOLD_RETURN_MAX_RAD).then_some(anchor)
    }

    /// The gripper commands of the last sent plan of this task.
    pub fn gripper_command(&self) -> Option<[f64; ARM_COUNT]> {
        self.gripper_command
    }
}
