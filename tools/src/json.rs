//! JSON-lines forms of the input messages for `dgv pub`.
//! Missing fields take safe defaults; `sequence` and `timestamp_ns` are filled by the
//! publisher when absent.

use dgv_ipc::limits::{AFFORDANCE_COUNT, ARM_COUNT, JOINT_COUNT, MAX_OBJECTS, MAX_PROPOSAL_STEPS};
use dgv_ipc::{
    ActionProposal, Arms, JointState, ObjectPrior, PerceptionPriors, TaskCommand, TaskCommandKind,
};
use serde::Deserialize;

fn default_valid() -> [u8; ARM_COUNT] {
    [1; ARM_COUNT]
}

/// `{"position_rad": [14 numbers], "velocity_rad_s": [...], "gripper_width_m": [a, b], "arm_valid": [1, 1]}`,
/// optionally with the driver's commanded point (`commanded_position_rad`,
/// `commanded_velocity_rad_s`, `commanded_acceleration_rad_s2`; `commanded_valid` defaults to
/// 1 when a commanded position is given, else 0).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointStateLine {
    sequence: Option<u64>,
    timestamp_ns: Option<u64>,
    position_rad: [f64; JOINT_COUNT],
    #[serde(default)]
    velocity_rad_s: [f64; JOINT_COUNT],
    #[serde(default)]
    gripper_width_m: [f64; ARM_COUNT],
    #[serde(default = "default_valid")]
    arm_valid: [u8; ARM_COUNT],
    #[serde(default)]
    commanded_position_rad: Option<[f64; JOINT_COUNT]>,
    #[serde(default)]
    commanded_velocity_rad_s: [f64; JOINT_COUNT],
    #[serde(default)]
    commanded_acceleration_rad_s2: [f64; JOINT_COUNT],
    #[serde(default)]
    commanded_valid: Option<[u8; ARM_COUNT]>,
}

/// `{"joint_state_sequence": 17, "source_id": 3, "gripper_command": [0, 1], "steps": [[14 numbers], ...]}`:
/// an [`ActionProposal`] (ΔΠ per step, rad). `step_period_ns` defaults to the publisher's
/// `--period-ms`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProposalLine {
    sequence: Option<u64>,
    timestamp_ns: Option<u64>,
    joint_state_sequence: u64,
    #[serde(default)]
    source_id: u64,
    step_period_ns: Option<u64>,
    #[serde(default)]
    gripper_command: [f64; ARM_COUNT],
    steps: Vec<[f64; JOINT_COUNT]>,
}

impl ProposalLine {
    /// The wire message; more than [`MAX_PROPOSAL_STEPS`] steps is an error.
    pub fn to_wire(&self, next_sequence: u64, now_ns: u64, period_ns: u64) -> Result<ActionProposal, String> {
        if self.steps.len() > MAX_PROPOSAL_STEPS {
            return Err(format!(
                "{} steps: the message holds at most {MAX_PROPOSAL_STEPS}",
                self.steps.len()
            ));
        }
        let mut m = ActionProposal::zeroed();
        (m.sequence, m.timestamp_ns) = stamp(self.sequence, self.timestamp_ns, next_sequence, now_ns);
        m.joint_state_sequence = self.joint_state_sequence;
        m.source_id = self.source_id;
        m.step_period_ns = self.step_period_ns.unwrap_or(period_ns);
        m.gripper_command = self.gripper_command;
        m.horizon = self.steps.len() as u32;
        m.position_increment_rad[..self.steps.len()].copy_from_slice(&self.steps);
        Ok(m)
    }
}

fn identity_pose() -> [f64; 7] {
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
}

fn one() -> f64 {
    1.0
}

/// One object of a priors line.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectLine {
    id: u32,
    #[serde(default)]
    class_id: u32,
    #[serde(default = "identity_pose")]
    pose: [f64; 7],
    #[serde(default)]
    box_m: [f64; 6],
    #[serde(default)]
    affordance: [f64; AFFORDANCE_COUNT],
    #[serde(default)]
    alignment: f64,
    #[serde(default = "one")]
    confidence: f64,
    #[serde(default)]
    target: u8,
    #[serde(default)]
    held_by: u8,
}

/// `{"objects": [{"id": 1, "pose": [...], ...}]}`
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PriorsLine {
    sequence: Option<u64>,
    timestamp_ns: Option<u64>,
    objects: Vec<ObjectLine>,
}

/// `{"command": "start", "arms": "both", "task_id": 7, "instruction": "lift the pot"}`
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskLine {
    sequence: Option<u64>,
    timestamp_ns: Option<u64>,
    command: String,
    #[serde(default)]
    arms: Option<String>,
    #[serde(default)]
    task_id: u64,
    #[serde(default)]
    instruction: String,
}

/// Fills sequence/timestamp defaults.
fn stamp(sequence: Option<u64>, timestamp_ns: Option<u64>, next_sequence: u64, now_ns: u64) -> (u64, u64) {
    (sequence.unwrap_or(next_sequence), timestamp_ns.unwrap_or(now_ns))
}

impl JointStateLine {
    /// The wire message.
    pub fn to_wire(&self, next_sequence: u64, now_ns: u64) -> JointState {
        let mut m = JointState::zeroed();
        (m.sequence, m.timestamp_ns) = stamp(self.sequence, self.timestamp_ns, next_sequence, now_ns);
        m.position_rad = self.position_rad;
        m.velocity_rad_s = self.velocity_rad_s;
        m.gripper_width_m = self.gripper_width_m;
        m.arm_valid = self.arm_valid;
        if let Some(commanded) = self.commanded_position_rad {
            m.commanded_position_rad = commanded;
        }
        m.commanded_velocity_rad_s = self.commanded_velocity_rad_s;
        m.commanded_acceleration_rad_s2 = self.commanded_acceleration_rad_s2;
        let given = self.commanded_position_rad.is_some() as u8;
        m.commanded_valid = self.commanded_valid.unwrap_or([given; ARM_COUNT]);
        m
    }
}

impl PriorsLine {
    /// The wire message; more than [`MAX_OBJECTS`] objects is an error.
    pub fn to_wire(&self, next_sequence: u64, now_ns: u64) -> Result<PerceptionPriors, String> {
        if self.objects.len() > MAX_OBJECTS {
            return Err(format!(
                "{} objects: the message holds at most {MAX_OBJECTS}",
                self.objects.len()
            ));
        }
        let mut m = PerceptionPriors::zeroed();
        (m.sequence, m.timestamp_ns) = stamp(self.sequence, self.timestamp_ns, next_sequence, now_ns);
        m.object_count = self.objects.len() as u32;
        for (slot, o) in m.objects.iter_mut().zip(&self.objects) {
            *slot = ObjectPrior {
                id: o.id,
                class_id: o.class_id,
                pose: o.pose,
                box_m: o.box_m,
                affordance: o.affordance,
                alignment: o.alignment,
                confidence: o.confidence,
                target: o.target,
                held_by: o.held_by,
                reserved: [0; 6],
            };
        }
        Ok(m)
    }
}

/// Parses an arm name: `left`/`arm0`, `right`/`arm1`, `both`.
pub fn parse_arms(name: &str) -> Result<u32, String> {
    match name {
        "left" | "arm0" => Ok(Arms::LEFT),
        "right" | "arm1" => Ok(Arms::RIGHT),
        "both" => Ok(Arms::BOTH),
        other => Err(format!("unknown arm `{other}`: allowed left, right, both")),
    }
}

/// Parses a command name.
pub fn parse_command(name: &str) -> Result<TaskCommandKind, String> {
    TaskCommandKind::ALL
        .iter()
        .copied()
        .find(|k| k.name() == name)
        .ok_or_else(|| format!("unknown command `{name}`: allowed start, stop, hold, reset"))
}

/// Builds a task command.
pub fn task_command(
    kind: TaskCommandKind,
    arms: u32,
    task_id: u64,
    instruction: &str,
    sequence: u64,
    now_ns: u64,
) -> Result<TaskCommand, String> {
    let mut m = TaskCommand::new(kind, arms, task_id, sequence, now_ns);
    if !m.set_instruction(instruction) {
        return Err(format!(
            "instruction is {} bytes: at most {} fit",
            instruction.len(),
            m.instruction.len()
        ));
    }
    Ok(m)
}

impl TaskLine {
    /// The wire message.
    pub fn to_wire(&self, next_sequence: u64, now_ns: u64) -> Result<TaskCommand, String> {
        let (sequence, timestamp_ns) = stamp(self.sequence, self.timestamp_ns, next_sequence, now_ns);
        let arms = parse_arms(self.arms.as_deref().unwrap_or("both"))?;
        task_command(
            parse_command(&self.command)?,
            arms,
            self.task_id,
            &self.instruction,
            sequence,
            timestamp_ns,
        )
    }
}
