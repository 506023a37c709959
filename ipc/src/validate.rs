//! Stateless validation of a single message: what can be checked without the robot model or
//! the previous message. Stateful checks (limits, timestamps, sequences) live in the daemon.

use crate::codes::{Arms, RejectReason, TaskCommandKind};
use crate::limits::{ARM_COUNT, MAX_OBJECTS, MAX_PROPOSAL_STEPS};
use crate::messages::{ActionProposal, JointState, ObjectPrior, PerceptionPriors, TaskCommand};

/// Largest plausible gripper opening (m); a Franka hand opens to 0.08.
pub const MAX_GRIPPER_WIDTH_M: f64 = 0.1;
/// Largest plausible box extent or object coordinate (m).
pub const MAX_OBJECT_EXTENT_M: f64 = 10.0;
/// Allowed deviation of a quaternion's norm from 1.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

fn all_finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

fn is_unit_interval(value: f64) -> bool {
    (0.0..=1.0).contains(&value)
}

fn is_flag(value: u8) -> bool {
    value <= 1
}

impl JointState {
    /// Checks for non-finite numbers, gripper widths outside [0, 0.1] m and flags not 0/1.
    pub fn validate(&self) -> Result<(), RejectReason> {
        if !(all_finite(&self.position_rad)
            && all_finite(&self.velocity_rad_s)
            && all_finite(&self.gripper_width_m)
            && all_finite(&self.commanded_position_rad)
            && all_finite(&self.commanded_velocity_rad_s)
            && all_finite(&self.commanded_acceleration_rad_s2))
        {
            return Err(RejectReason::NonFinite);
        }
        if !self
            .gripper_width_m
            .iter()
            .all(|w| (0.0..=MAX_GRIPPER_WIDTH_M).contains(w))
        {
            return Err(RejectReason::GripperOutOfRange);
        }
        if !self
            .arm_valid
            .iter()
            .chain(&self.commanded_valid)
            .all(|&v| is_flag(v))
        {
            return Err(RejectReason::ScoreOutOfRange);
        }
        Ok(())
    }
}

impl ActionProposal {
    /// Checks for non-finite numbers, a horizon outside 1..=[`MAX_PROPOSAL_STEPS`] and gripper
    /// commands outside [0, 1]. The step period and the step sizes need the daemon's config and
    /// the robot's limits: checked there.
    pub fn validate(&self) -> Result<(), RejectReason> {
        if !(all_finite(&self.gripper_command) && self.steps().iter().all(|s| all_finite(s))) {
            return Err(RejectReason::NonFinite);
        }
        if !(1..=MAX_PROPOSAL_STEPS).contains(&(self.horizon as usize))
            || !self.gripper_command.iter().all(|&g| is_unit_interval(g))
        {
            return Err(RejectReason::ProposalOutOfRange);
        }
        Ok(())
    }
}

impl ObjectPrior {
    /// Checks for non-finite numbers, a non-unit quaternion, a negative or absurd box and
    /// scores outside [0, 1].
    pub fn validate(&self) -> Result<(), RejectReason> {
        if !(all_finite(&self.pose)
            && all_finite(&self.box_m)
            && all_finite(&self.affordance)
            && self.alignment.is_finite()
            && self.confidence.is_finite())
        {
            return Err(RejectReason::NonFinite);
        }
        let q = &self.pose[3..7];
        let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            return Err(RejectReason::QuaternionNotUnit);
        }
        if self.pose[..3].iter().any(|c| c.abs() > MAX_OBJECT_EXTENT_M) {
            return Err(RejectReason::BadBox);
        }
        for axis in 0..3 {
            let (min, max) = (self.box_m[axis], self.box_m[axis + 3]);
            let extent = max - min;
            if !(0.0..=MAX_OBJECT_EXTENT_M).contains(&extent)
                || min.abs() > MAX_OBJECT_EXTENT_M
                || max.abs() > MAX_OBJECT_EXTENT_M
            {
                return Err(RejectReason::BadBox);
            }
        }
        if !(self.affordance.iter().all(|&s| is_unit_interval(s))
            && is_unit_interval(self.alignment)
            && is_unit_interval(self.confidence)
            && is_flag(self.target))
        {
            return Err(RejectReason::ScoreOutOfRange);
        }
        if self.held_by as usize > ARM_COUNT {
            return Err(RejectReason::UnknownArm);
        }
        Ok(())
    }
}

impl PerceptionPriors {
    /// Checks the object count against `max_objects` (itself capped at
    /// [`MAX_OBJECTS`]) and every object.
    pub fn validate(&self, max_objects: usize) -> Result<(), RejectReason> {
        if self.object_count as usize > max_objects.min(MAX_OBJECTS) {
            return Err(RejectReason::TooManyObjects);
        }
        self.objects().iter().try_for_each(ObjectPrior::validate)
    }
}

impl TaskCommand {
    /// Checks the command code, the arm mask (for `Start`) and that the instruction is valid
    /// UTF-8 that fits its buffer.
    pub fn validate(&self) -> Result<TaskCommandKind, RejectReason> {
        let kind = TaskCommandKind::from_u32(self.command).ok_or(RejectReason::UnknownCommand)?;
        if kind == TaskCommandKind::Start && !Arms::is_valid(self.arms) {
            return Err(RejectReason::UnknownArm);
        }
        if self.instruction_len as usize > self.instruction.len()
            || core::str::from_utf8(self.instruction_bytes()).is_err()
        {
            return Err(RejectReason::InvalidUtf8);
        }
        Ok(kind)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::limits::JOINT_COUNT;

    fn good_object() -> ObjectPrior {
        let mut o = ObjectPrior::zeroed();
        o.pose = [0.5, 0.0, 0.8, 0.0, 0.0, 0.0, 1.0];
        o.box_m = [-0.02, -0.02, -0.02, 0.02, 0.02, 0.02];
        o.alignment = 0.9;
        o.confidence = 0.95;
        o.target = 1;
        o
    }

    #[test]
    fn a_well_formed_object_is_accepted() {
        assert_eq!(good_object().validate(), Ok(()));
    }

    #[test]
    fn nan_and_infinity_are_rejected_as_non_finite() {
        let mut o = good_object();
        o.pose[1] = f64::NAN;
        assert_eq!(o.validate(), Err(RejectReason::NonFinite));
        let mut o = good_object();
        o.confidence = f64::INFINITY;
        assert_eq!(o.validate(), Err(RejectReason::NonFinite));
        let mut s = JointState::zeroed();
        s.position_rad[JOINT_COUNT - 1] = f64::NEG_INFINITY;
        assert_eq!(s.validate(), Err(RejectReason::NonFinite));
    }

    #[test]
    fn zero_and_non_unit_quaternions_are_rejected() {
        let mut o = good_object();
        o.pose[3..].copy_from_slice(&[0.0; 4]);
        assert_eq!(o.validate(), Err(RejectReason::QuaternionNotUnit));
        o.pose[3..].copy_from_slice(&[0.0, 0.0, 0.0, 1.01]);
        assert_eq!(o.validate(), Err(RejectReason::QuaternionNotUnit));
    }

    #[test]
    fn inverted_or_huge_boxes_are_rejected() {
        let mut o = good_object();
        o.box_m[3] = -0.05; // max_x < min_x
        assert_eq!(o.validate(), Err(RejectReason::BadBox));
        let mut o = good_object();
        o.box_m[5] = 20.0;
        assert_eq!(o.validate(), Err(RejectReason::BadBox));
    }

    #[test]
    fn scores_outside_the_unit_interval_are_rejected() {
        for set in [
            |o: &mut ObjectPrior| o.alignment = 1.5,
            |o: &mut ObjectPrior| o.confidence = -0.1,
            |o: &mut ObjectPrior| o.affordance[2] = 2.0,
            |o: &mut ObjectPrior| o.target = 2,
        ] {
            let mut o = good_object();
            set(&mut o);
            assert_eq!(o.validate(), Err(RejectReason::ScoreOutOfRange));
        }
    }

    #[test]
    fn an_object_held_by_an_arm_that_does_not_exist_is_rejected() {
        let mut o = good_object();
        for arm in 0..=ARM_COUNT as u8 {
            o.held_by = arm;
            assert_eq!(o.validate(), Ok(()), "held_by {arm}");
        }
        o.held_by = ARM_COUNT as u8 + 1;
        assert_eq!(o.validate(), Err(RejectReason::UnknownArm));
    }

    #[test]
    fn object_counts_above_the_configured_maximum_are_rejected() {
        let mut p = PerceptionPriors::zeroed();
        for o in p.objects.iter_mut() {
            *o = good_object();
        }
        p.object_count = 16;
        assert_eq!(p.validate(16), Ok(()));
        assert_eq!(p.validate(15), Err(RejectReason::TooManyObjects));
        p.object_count = u32::MAX;
        assert_eq!(p.validate(usize::MAX), Err(RejectReason::TooManyObjects));
    }

    #[test]
    fn task_commands_with_bad_codes_arms_or_text_are_rejected() {
        let mut c = TaskCommand::new(TaskCommandKind::Start, Arms::BOTH, 0, 0, 0);
        assert!(c.set_instruction("lift the pot with both arms"));
        assert_eq!(c.validate(), Ok(TaskCommandKind::Start));

        let mut bad = c;
        bad.command = 99;
        assert_eq!(bad.validate(), Err(RejectReason::UnknownCommand));
        let mut bad = c;
        bad.arms = 4;
        assert_eq!(bad.validate(), Err(RejectReason::UnknownArm));
        let mut bad = c;
        bad.instruction[0] = 0xff;
        assert_eq!(bad.validate(), Err(RejectReason::InvalidUtf8));
        let mut bad = c;
        bad.instruction_len = 1000;
        assert_eq!(bad.validate(), Err(RejectReason::InvalidUtf8));
    }

    #[test]
    fn proposals_with_a_bad_horizon_gripper_or_number_are_rejected() {
        let mut p = ActionProposal::zeroed();
        p.horizon = 4;
        p.gripper_command = [0.0, 1.0];
        assert_eq!(p.validate(), Ok(()));
        for set in [
            |p: &mut ActionProposal| p.horizon = 0,
            |p: &mut ActionProposal| p.horizon = MAX_PROPOSAL_STEPS as u32 + 1,
            |p: &mut ActionProposal| p.gripper_command[1] = 1.5,
        ] {
            let mut bad = p;
            set(&mut bad);
            assert_eq!(bad.validate(), Err(RejectReason::ProposalOutOfRange));
        }
        let mut bad = p;
        bad.position_increment_rad[3][5] = f64::NAN;
        assert_eq!(bad.validate(), Err(RejectReason::NonFinite));
        // Past the horizon nothing is read.
        let mut ignored = p;
        ignored.position_increment_rad[4][5] = f64::NAN;
        assert_eq!(ignored.validate(), Ok(()));
    }

    #[test]
    fn a_commanded_flag_other_than_0_or_1_is_rejected() {
        let mut s = JointState::zeroed();
        s.commanded_valid = [1, 2];
        assert_eq!(s.validate(), Err(RejectReason::ScoreOutOfRange));
        let mut s = JointState::zeroed();
        s.commanded_velocity_rad_s[2] = f64::NAN;
        assert_eq!(s.validate(), Err(RejectReason::NonFinite));
    }

    #[test]
    fn grippers_beyond_their_travel_are_rejected() {
        let mut s = JointState::zeroed();
        s.gripper_width_m = [0.04, 0.5];
        assert_eq!(s.validate(), Err(RejectReason::GripperOutOfRange));
    }
}
