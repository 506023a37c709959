//! The stop path: what a cycle that sends no plan commands. [`StopPath::write`] decides the
//! motion first, checking each candidate on the trajectory itself, and then writes the
//! message once.
//!
//! - **Hold** (`PlannerStatus::Hold`): the first hold of a streak brakes from the measured
//!   state to standstill, as fast as the acceleration and jerk limits allow, and latches where
//!   the brake comes to rest (inside the position box). The holds after it plan back to that
//!   point while the arms are within [`HOLD_RETURN_MAX_RAD`] of it and the return (and the
//!   brake from where the next cycle takes over) keeps the margins; a steady load cannot walk
//!   the arms away. A hold keeps the grippers as the task's last plan commanded them.
//! - **Brake, fault**: brake from the measured state; the grippers stay where they are.
//! - A brake that would enter or deepen a contact is not sent: the hold at the measured
//!   position ([`write_hold`]) is, and the contact's class is returned for the diagnostics.
//!   The measured state can lag the plan the last brake was checked from, so the brake from
//!   it may run on into a contact that one kept clear of. A brake that only comes into a
//!   margin is still sent: the hold stops the arms on their position controllers harder than
//!   the limits allow (a velocity step).
//! - Without a measured state, or when ruckig refuses the brake, no motion is commanded.
//!
//! ```
//! use dgv_core::stop::HoldAnchor;
//! let mut anchor = HoldAnchor::default();
//! anchor.latch([0.5; 14]);
//! let sagged = [0.497; 14];
//! assert_eq!(anchor.return_target(&sagged), Some([0.5; 14]));
//! assert_eq!(anchor.return_target(&[0.3; 14]), None); // moved on purpose: no return
//! ```

use dgv_ipc::limits::{ARM_COUNT, JOINT_COUNT};
use dgv_ipc::{ActionIncrements, JointState, PlannerStatus, SafetyReason, StatusReason};

use crate::hold::{gripper_command_for_width, write_hold, write_hold_samples};
use crate::plan_check::{check_then_brake, PathCheck};
use crate::safety::{CollisionMargins, SafetyFilter};
use crate::time_parameterization::TimeParameterizer;
use dgv_robot::collision::ObjectBox;

/// A hold brings the arms back to where it began only from at most this far (rad, any joint);
/// farther, the arm was moved on purpose (or pushed) and the hold starts again where it is.
pub const HOLD_RETURN_MAX_RAD: f64 = 0.05;

/// Where a streak of holds keeps the arms, and the gripper commands of the task's last plan.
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

/// The motion a stop commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopMotion {
    /// No measured state: no samples at all; drivers keep their own position.
    Nothing,
    /// The measured position, at zero velocity (a brake ruckig refused, or one replaced).
    HoldMeasured,
    /// From the measured velocity to standstill.
    Brake,
    /// Back to the hold's anchor (rad).
    Return([f64; JOINT_COUNT]),
}

/// What one [`StopPath::write`] sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopOutcome {
    /// The motion written.
    pub motion: StopMotion,
    /// The contact class of a brake that was replaced by the hold at the measured position.
    pub brake_replaced: Option<SafetyReason>,
}

/// The stages a stop plans and checks with, borrowed from the pipeline.
pub struct StopStages<'a> {
    /// ruckig, for brakes and returns.
    pub timing: &'a mut TimeParameterizer,
    /// Margins and clearance queries.
    pub safety: &'a mut SafetyFilter,
    /// Scratch for the configurations checked.
    pub check: &'a mut PathCheck,
    /// The objects the motion is checked against (held ones fixed in their hands).
    pub objects: &'a [ObjectBox],
}

/// The stop path's state across cycles: the hold anchor. Sized at start-up.
#[derive(Debug, Clone)]
pub struct StopPath {
    anchor: HoldAnchor,
    samples_per_message: usize,
    period_s: f64,
}

impl StopPath {
    /// A stop path writing `samples_per_message` samples; the next cycle takes over
    /// `period_s` in.
    pub fn new(samples_per_message: usize, period_s: f64) -> Self {
        Self {
            anchor: HoldAnchor::default(),
            samples_per_message,
            period_s,
        }
    }

    /// A new (or no) task: the anchor and the gripper commands are forgotten.
    pub fn new_task(&mut self) {
        self.anchor.clear();
    }

    /// A plan with these gripper commands was sent.
    pub fn planned(&mut self, gripper_command: [f64; ARM_COUNT]) {
        self.anchor.planned(gripper_command);
    }

    /// Decides this cycle's stop (see the module docs) and writes it into `out` once: status,
    /// reason, start position, gripper commands and samples. The header (sequences, t0, flags)
    /// is the caller's.
    pub fn write(
        &mut self,
        stages: StopStages<'_>,
        out: &mut ActionIncrements,
        measured: Option<&JointState>,
        status: PlannerStatus,
        reason: StatusReason,
    ) -> StopOutcome {
        let Some(state) = measured else {
            self.anchor.release();
            write_hold(out, None, self.samples_per_message, status, reason);
            return StopOutcome {
                motion: StopMotion::Nothing,
                brake_replaced: None,
            };
        };
        let StopStages {
            timing,
            safety,
            check,
            objects,
        } = stages;
        let hold = status == PlannerStatus::Hold;
        if !hold {
            self.anchor.release();
        }
        let returning = if hold {
            self.anchor
                .return_target(&state.position_rad)
                .filter(|anchor| self.return_keeps_margins(timing, safety, check, objects, state, anchor))
        } else {
            None
        };
        let (motion, brake_replaced) = match returning {
            Some(anchor) => (StopMotion::Return(anchor), None),
            None => {
                let (motion, rest, replaced) = brake_or_hold(timing, safety, check, objects, state);
                if hold {
                    // A brake towards a limit may end beyond it.
                    self.anchor.latch(safety.inside_position_box(&rest));
                }
                (motion, replaced)
            }
        };

        let gripper_command = match self.anchor.gripper_command() {
            Some(gripper) if hold => gripper,
            _ => core::array::from_fn(|arm| gripper_command_for_width(state.gripper_width_m[arm])),
        };
        // The checked trajectory is ruckig's last (brake paths have their own): written as is.
        match motion {
            StopMotion::Brake | StopMotion::Return(_) => timing.write_planned(state, out),
            StopMotion::HoldMeasured | StopMotion::Nothing => {
                write_hold_samples(out, Some(state), self.samples_per_message)
            }
        }
        out.status = status.as_u32();
        out.reason = reason.as_u32();
        out.gripper_command = gripper_command;
        StopOutcome {
            motion,
            brake_replaced,
        }
    }

    /// Whether the plan from `state` back to `anchor`, and the brake from where the next cycle
    /// takes over, come no closer than a margin or than the arms are now.
    fn return_keeps_margins(
        &self,
        timing: &mut TimeParameterizer,
        safety: &mut SafetyFilter,
        check: &mut PathCheck,
        objects: &[ObjectBox],
        state: &JointState,
        anchor: &[f64; JOINT_COUNT],
    ) -> bool {
        if timing.plan_to_target(state, anchor, 0.0).is_err() {
            return false;
        }
        let n = timing.planned_path(check.stride_samples, &mut check.path);
        let takeover = timing.state_at(self.period_s);
        safety.set_reference(&state.position_rad, objects);
        matches!(
            check_then_brake(safety, timing, check, n, &takeover, objects),
            Ok(None)
        )
    }
}

/// The brake from `state`, or the hold at the measured position where the brake would enter
/// or deepen a contact (its class returned) or ruckig refuses it; with where the motion comes
/// to rest.
fn brake_or_hold(
    timing: &mut TimeParameterizer,
    safety: &mut SafetyFilter,
    check: &mut PathCheck,
    objects: &[ObjectBox],
    state: &JointState,
) -> (StopMotion, [f64; JOINT_COUNT], Option<SafetyReason>) {
    let Ok(duration_s) = timing.plan_brake(state) else {
        return (StopMotion::HoldMeasured, state.position_rad, None);
    };
    let rest = timing.position_at(duration_s);
    safety.set_reference(&state.position_rad, objects);
    let n = timing.planned_path(check.stride_samples, &mut check.path);
    match safety.check_path_within(&check.path[..n], objects, CollisionMargins::uniform(0.0)) {
        None => (StopMotion::Brake, rest, None),
        Some(class) => (StopMotion::HoldMeasured, state.position_rad, Some(class)),
    }
}
