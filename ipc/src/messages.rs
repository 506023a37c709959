//! The message types. Units are in the field names; all times are `CLOCK_MONOTONIC`
//! nanoseconds of the robot PC, all poses are in the world frame of the robot cell.

#[cfg(feature = "transport")]
use iceoryx2::prelude::ZeroCopySend;

use crate::limits::{
    AFFORDANCE_COUNT, ARM_COUNT, INSTRUCTION_CAPACITY, JOINT_COUNT, MAX_INCREMENT_SAMPLES, MAX_OBJECTS,
    MAX_PROPOSAL_STEPS, REJECT_REASON_COUNT, SAFETY_REASON_COUNT, STAGE_COUNT,
};

macro_rules! zeroed_constructor {
    ($($ty:ty),+) => {$(
        impl $ty {
            /// The type name peers announce to iceoryx2 (`dgv.v1.<type>`); the `transport`
            /// feature's `ZeroCopySend` derive carries the same string.
            pub const TYPE_NAME: &'static str = concat!("dgv.v1.", stringify!($ty));

            /// A message with every field zero (for the output types: a valid "hold").
            pub const fn zeroed() -> Self {
                // SAFETY: the type is repr(C) and made only of integers and floats, for which
                // the all-zero bit pattern is a valid value.
                unsafe { core::mem::zeroed() }
            }

            /// The message a client could have written into shared memory as these bytes
            /// (exactly `size_of::<Self>()` of them, else `None`). Every bit pattern is a
            /// value of this type, so nothing is checked here; `validate` does that.
            pub fn from_wire_bytes(bytes: &[u8]) -> Option<Self> {
                if bytes.len() != core::mem::size_of::<Self>() {
                    return None;
                }
                let mut message = Self::zeroed();
                // SAFETY: the lengths are equal, the regions cannot overlap (`message` is a
                // fresh local), and every bit pattern of an integer or float is valid.
                unsafe {
                    core::ptr::copy_nonoverlapping(
                        bytes.as_ptr(),
                        (&mut message as *mut Self).cast::<u8>(),
                        bytes.len(),
                    );
                }
                Some(message)
            }
        }
    )+};
}

/// Measured state of both arms, published by the arm drivers at their own rate, with the
/// trajectory point the driver was commanding when it measured (libfranka's `q_d`, `dq_d`,
/// `ddq_d`).
///
/// Joint `j` of arm `a` is at index `a * 7 + j`. dgvd starts each plan at the commanded point
/// of an arm whose `commanded_valid` is 1 (so one message continues the last in position,
/// velocity and acceleration), else at the measured position and velocity; see
/// [`ActionIncrements`] for what a plan means.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("dgv.v1.JointState"))]
pub struct JointState {
    /// Increases by one per message from one publisher.
    pub sequence: u64,
    /// When the state was measured (`CLOCK_MONOTONIC`, ns).
    pub timestamp_ns: u64,
    /// Joint positions (rad).
    pub position_rad: [f64; JOINT_COUNT],
    /// Joint velocities (rad/s).
    pub velocity_rad_s: [f64; JOINT_COUNT],
    /// Gripper opening per arm (m, 0 = closed).
    pub gripper_width_m: [f64; ARM_COUNT],
    /// Position the driver was commanding at `timestamp_ns` (rad): the sample of the
    /// [`ActionIncrements`] it executes, or where it holds.
    pub commanded_position_rad: [f64; JOINT_COUNT],
    /// Velocity the driver was commanding (rad/s).
    pub commanded_velocity_rad_s: [f64; JOINT_COUNT],
    /// Acceleration of the commanded trajectory (rad/s²).
    pub commanded_acceleration_rad_s2: [f64; JOINT_COUNT],
    /// 1 when the arm's driver vouches for the values, 0 otherwise.
    pub arm_valid: [u8; ARM_COUNT],
    /// 1 when the arm's `commanded_*` values are a trajectory point the driver tracks, 0 when
    /// it has none (just started, or driven by something else).
    pub commanded_valid: [u8; ARM_COUNT],
    /// Zero.
    pub reserved: [u8; 4],
}

/// One object from the VLM (paper §4.1): geometry, manipulation semantics, alignment.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("dgv.v1.ObjectPrior"))]
pub struct ObjectPrior {
    /// Stable track id of the object across messages.
    pub id: u32,
    /// Object class (the perception front end's label index).
    pub class_id: u32,
    /// Centre pose p_v: `[x, y, z, qx, qy, qz, qw]` (m, unit quaternion).
    pub pose: [f64; 7],
    /// Bounding box f¹ in the object frame: `[min_x, min_y, min_z, max_x, max_y, max_z]` (m).
    pub box_m: [f64; 6],
    /// Affordance scores f² in [0, 1], indexed by [`Affordance`](crate::Affordance).
    pub affordance: [f64; AFFORDANCE_COUNT],
    /// Semantic alignment α with the instruction, in [0, 1].
    pub alignment: f64,
    /// Detection confidence in [0, 1].
    pub confidence: f64,
    /// Target indicator f³: 1 for a task target, 0 for an obstacle / bystander.
    pub target: u8,
    /// 0 for a free object; 1 + the arm's index when that arm's hand holds it rigidly (a
    /// grasped tool, a peg fixed to the hand). The safety filter carries a held object with
    /// the hand through a plan and does not count it against the links next to that hand.
    pub held_by: u8,
    /// Zero.
    pub reserved: [u8; 6],
}

/// The VLM's object list for one perception update.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "transport",
    derive(ZeroCopySend),
    type_name("dgv.v1.PerceptionPriors")
)]
pub struct PerceptionPriors {
    /// Increases by one per message.
    pub sequence: u64,
    /// When the images were captured (`CLOCK_MONOTONIC`, ns).
    pub timestamp_ns: u64,
    /// Valid entries at the front of `objects`.
    pub object_count: u32,
    /// Zero.
    pub reserved: u32,
    /// The objects; entries at and after `object_count` are ignored.
    pub objects: [ObjectPrior; MAX_OBJECTS],
}

/// Operator / task-sequencer command.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("dgv.v1.TaskCommand"))]
pub struct TaskCommand {
    /// Increases by one per message.
    pub sequence: u64,
    /// When the command was issued (`CLOCK_MONOTONIC`, ns).
    pub timestamp_ns: u64,
    /// Caller-chosen id, echoed in every [`ActionIncrements`] of the task.
    pub task_id: u64,
    /// A [`TaskCommandKind`](crate::TaskCommandKind) value.
    pub command: u32,
    /// An [`Arms`](crate::Arms) mask.
    pub arms: u32,
    /// Bytes used in `instruction`.
    pub instruction_len: u32,
    /// Zero.
    pub reserved: u32,
    /// Natural-language instruction l, UTF-8, not NUL-terminated.
    pub instruction: [u8; INSTRUCTION_CAPACITY],
}

/// The time-parameterized plan for the drivers, published once per planning cycle.
///
/// # What an action is: ΔΠ
///
/// One definition serves the trainer, the runtime, the bridge and every proposer: an action
/// chunk ΔΠ of horizon H is the change of the **planned joint position** over consecutive
/// planning periods T (`1 / daemon.rate_hz`),
///
/// ```text
/// ΔΠ_k = Π(t0 + k·T) − Π(t0 + (k−1)·T),   k = 1 … H,   Π(t0) = the plan's start,
/// ```
///
/// so `Π(t0 + k·T) = Π(t0) + Σ_{i ≤ k} ΔΠ_i` (paper §4.2: s_{t+1} = s_t + ΔΠ_t). The start is
/// the position the driver was **commanding** when it measured the joint state the plan is
/// computed from ([`JointState::commanded_position_rad`]), or the measured position where the
/// driver reports no commanded point or the two are further apart than
/// `inputs.commanded_max_deviation_rad`. Starting at the commanded point makes one message
/// continue the last in position, velocity and acceleration, which a 1 kHz driver needs from a
/// 20 Hz re-plan (a jump of the tracking error every 50 ms is a velocity step).
///
/// dgvd executes ΔΠ by passing through `Π(t0 + k·T)` at `t0 + k·T` (ruckig, jerk-limited, with
/// the chunk's own velocity there) for the first `output.coverage_periods` steps, then brakes
/// to standstill; where the limits do not allow a step in T, the plan lags it and says so in
/// the safety counters. This message is that trajectory sampled at the driver's rate.
///
/// Sample `k` (0-based) is due at `t0_ns + (k + 1) * sample_period_ns`; its commanded
/// position is `start_position_rad + Σ_{i ≤ k} position_increment_rad[i]`. A driver that misses
/// the next message keeps executing the remaining samples, which end in the brake, then holds.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "transport",
    derive(ZeroCopySend),
    type_name("dgv.v1.ActionIncrements")
)]
pub struct ActionIncrements {
    /// Planning cycle that produced this message.
    pub cycle_sequence: u64,
    /// `sequence` of the [`JointState`] the plan starts from (0: none yet).
    pub joint_state_sequence: u64,
    /// `sequence` of the [`PerceptionPriors`] the plan used (0: none yet).
    pub priors_sequence: u64,
    /// `task_id` of the active task (0: none).
    pub task_id: u64,
    /// Time the plan starts at (`CLOCK_MONOTONIC`, ns): the cycle's scheduled wake-up.
    pub t0_ns: u64,
    /// Time between samples (ns), the driver's rate.
    pub sample_period_ns: u64,
    /// Valid samples at the front of the arrays.
    pub sample_count: u32,
    /// A [`PlannerStatus`](crate::PlannerStatus) value.
    pub status: u32,
    /// A [`StatusReason`](crate::StatusReason) value.
    pub reason: u32,
    /// [`InputFlags`](crate::InputFlags) bits describing the inputs used.
    pub input_flags: u32,
    /// Joint positions the increments are relative to (rad).
    pub start_position_rad: [f64; JOINT_COUNT],
    /// Gripper command per arm in [0, 1]: 0 fully open, 1 fully closed.
    pub gripper_command: [f64; ARM_COUNT],
    /// Per-sample joint position increments from the previous sample (rad).
    pub position_increment_rad: [[f64; JOINT_COUNT]; MAX_INCREMENT_SAMPLES],
    /// Per-sample joint velocities (rad/s).
    pub velocity_rad_s: [[f64; JOINT_COUNT]; MAX_INCREMENT_SAMPLES],
}

/// A ΔΠ chunk proposed by a policy outside dgvd (a scripted expert, a VLA server, ACT,
/// teleoperation). With `planner.source = "proposal"` dgvd runs the newest one through the same
/// path as its own GNN's output: safety filter → ruckig → [`ActionIncrements`].
///
/// Step `k` (0-based) is ΔΠ_{k+1} in the meaning of [`ActionIncrements`]: the change of the
/// planned position over the period that starts `k · step_period_ns` after the joint state
/// `joint_state_sequence` was measured, relative to that state's plan start. A proposal
/// computed from an older joint state is re-aligned in time: dgvd skips the steps that have
/// already elapsed.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "transport",
    derive(ZeroCopySend),
    type_name("dgv.v1.ActionProposal")
)]
pub struct ActionProposal {
    /// Increases by one per message from one publisher.
    pub sequence: u64,
    /// When the proposal was computed (`CLOCK_MONOTONIC`, ns).
    pub timestamp_ns: u64,
    /// `sequence` of the [`JointState`] it was computed from.
    pub joint_state_sequence: u64,
    /// Caller-chosen id of the proposing policy, echoed nowhere but recorded.
    pub source_id: u64,
    /// Length of one step (ns); must equal dgvd's planning period.
    pub step_period_ns: u64,
    /// Valid steps at the front of `position_increment_rad`, 1..=[`MAX_PROPOSAL_STEPS`].
    pub horizon: u32,
    /// Zero.
    pub reserved: u32,
    /// Gripper command per arm in [0, 1]: 0 fully open, 1 fully closed.
    pub gripper_command: [f64; ARM_COUNT],
    /// ΔΠ: per-step joint position changes (rad).
    pub position_increment_rad: [[f64; JOINT_COUNT]; MAX_PROPOSAL_STEPS],
}

/// Per-cycle health of the daemon. Counters ending in `_total` are cumulative since start.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "transport", derive(ZeroCopySend), type_name("dgv.v1.Diagnostics"))]
pub struct Diagnostics {
    /// Planning cycle this report belongs to.
    pub cycle_sequence: u64,
    /// Absolute deadline the loop slept until (`CLOCK_MONOTONIC`, ns).
    pub scheduled_wakeup_ns: u64,
    /// When the loop actually woke up (`CLOCK_MONOTONIC`, ns).
    pub actual_wakeup_ns: u64,
    /// Wall time of the whole cycle, wake-up to publish (ns).
    pub cycle_compute_ns: u64,
    /// Time per [`Stage`](crate::Stage) in this cycle (ns).
    pub stage_compute_ns: [u64; STAGE_COUNT],
    /// Cycles that ended after their period's deadline.
    pub deadline_misses_total: u64,
    /// Periods skipped to re-align after overruns (never executed late).
    pub skipped_periods_total: u64,
    /// Cycles that found the joint state stale.
    pub stale_joint_state_total: u64,
    /// Cycles that found the priors stale (objects inherited).
    pub stale_priors_total: u64,
    /// Joint states accepted.
    pub joint_states_received_total: u64,
    /// Priors accepted.
    pub priors_received_total: u64,
    /// Task commands accepted.
    pub task_commands_received_total: u64,
    /// Sequence numbers skipped by input publishers (messages lost upstream).
    pub sequence_gaps_total: u64,
    /// Rejected inputs per [`RejectReason`](crate::RejectReason).
    pub rejected_total: [u64; REJECT_REASON_COUNT],
    /// Safety-filter interventions per [`SafetyReason`](crate::SafetyReason).
    pub safety_interventions_total: [u64; SAFETY_REASON_COUNT],
    /// Object nodes with δ_v > τ in this cycle.
    pub perturbed_node_count: u32,
    /// Object nodes in the newest graph step.
    pub object_count: u32,
    /// The [`PlannerStatus`](crate::PlannerStatus) published this cycle.
    pub status: u32,
    /// The [`StatusReason`](crate::StatusReason) published this cycle.
    pub reason: u32,
    /// [`InputFlags`](crate::InputFlags) bits.
    pub input_flags: u32,
    /// Stops (hold, brake, fault) whose brake from the measured state would have entered or
    /// deepened a contact and that were sent as a hold at the measured position instead — a
    /// velocity step for a moving arm. Each is also in `safety_interventions_total` under its
    /// collision class. Saturates at `u32::MAX`.
    pub brakes_replaced_by_hold_total: u32,
}

zeroed_constructor!(
    JointState,
    ObjectPrior,
    PerceptionPriors,
    TaskCommand,
    ActionIncrements,
    ActionProposal,
    Diagnostics
);

impl TaskCommand {
    /// A command with an empty instruction (add one with
    /// [`set_instruction`](Self::set_instruction)).
    pub fn new(
        kind: crate::TaskCommandKind,
        arms: u32,
        task_id: u64,
        sequence: u64,
        timestamp_ns: u64,
    ) -> Self {
        let mut m = Self::zeroed();
        m.command = kind.as_u32();
        m.arms = arms;
        m.task_id = task_id;
        m.sequence = sequence;
        m.timestamp_ns = timestamp_ns;
        m
    }

    /// The instruction bytes in use (clamped to the buffer).
    pub fn instruction_bytes(&self) -> &[u8] {
        let len = (self.instruction_len as usize).min(INSTRUCTION_CAPACITY);
        &self.instruction[..len]
    }

    /// Copies `text` into the instruction buffer; `false` (and nothing written) when it does
    /// not fit.
    pub fn set_instruction(&mut self, text: &str) -> bool {
        let bytes = text.as_bytes();
        if bytes.len() > INSTRUCTION_CAPACITY {
            return false;
        }
        self.instruction = [0; INSTRUCTION_CAPACITY];
        self.instruction[..bytes.len()].copy_from_slice(bytes);
        self.instruction_len = bytes.len() as u32;
        true
    }
}

impl ActionProposal {
    /// The valid steps (clamped to the array).
    pub fn steps(&self) -> &[[f64; JOINT_COUNT]] {
        &self.position_increment_rad[..(self.horizon as usize).min(MAX_PROPOSAL_STEPS)]
    }
}

impl JointState {
    /// Whether every arm reports a commanded trajectory point.
    pub fn has_commanded(&self) -> bool {
        self.commanded_valid.iter().all(|&v| v == 1)
    }
}

impl PerceptionPriors {
    /// The valid objects (clamped to the array).
    pub fn objects(&self) -> &[ObjectPrior] {
        &self.objects[..(self.object_count as usize).min(MAX_OBJECTS)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(feature = "transport")]
    #[test]
    fn the_transport_type_names_are_the_contract_constants() {
        // SAFETY: reading the names only.
        unsafe {
            assert_eq!(<JointState as ZeroCopySend>::type_name(), JointState::TYPE_NAME);
            assert_eq!(<ObjectPrior as ZeroCopySend>::type_name(), ObjectPrior::TYPE_NAME);
            assert_eq!(
                <PerceptionPriors as ZeroCopySend>::type_name(),
                PerceptionPriors::TYPE_NAME
            );
            assert_eq!(<TaskCommand as ZeroCopySend>::type_name(), TaskCommand::TYPE_NAME);
            assert_eq!(
                <ActionIncrements as ZeroCopySend>::type_name(),
                ActionIncrements::TYPE_NAME
            );
            assert_eq!(
                <ActionProposal as ZeroCopySend>::type_name(),
                ActionProposal::TYPE_NAME
            );
            assert_eq!(<Diagnostics as ZeroCopySend>::type_name(), Diagnostics::TYPE_NAME);
        }
    }

    #[test]
    fn wire_bytes_give_back_the_message_written_and_refuse_a_wrong_length() {
        let mut state = JointState::zeroed();
        state.sequence = 7;
        state.position_rad[3] = -1.25;
        // SAFETY: reading a POD message as its bytes.
        let bytes = unsafe {
            core::slice::from_raw_parts(
                (&state as *const JointState).cast::<u8>(),
                core::mem::size_of::<JointState>(),
            )
        };
        assert_eq!(JointState::from_wire_bytes(bytes), Some(state));
        assert_eq!(JointState::from_wire_bytes(&bytes[1..]), None);
        let mut longer = bytes.to_vec();
        longer.push(0);
        assert_eq!(JointState::from_wire_bytes(&longer), None);
    }
}
