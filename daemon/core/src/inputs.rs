//! Input stage: accepts or rejects each received message, keeps the newest accepted copy of
//! every input, and tells how old each is. Rejections are counted per
//! [`RejectReason`]; nothing here allocates after [`InputTracker::new`].

use dgv_ipc::limits::{JOINT_COUNT, REJECT_REASON_COUNT};
use dgv_ipc::{
    ActionProposal, Arms, JointState, PerceptionPriors, RejectReason, StatusReason, TaskCommand,
    TaskCommandKind,
};

use crate::config::Config;
use dgv_robot::robot::JointLimits;

/// Tolerance on joint position limits (rad): encoders may read slightly past a limit.
pub const POSITION_LIMIT_TOLERANCE_RAD: f64 = 0.02;
/// Tolerance on joint velocity limits, as a factor.
pub const VELOCITY_LIMIT_FACTOR: f64 = 1.1;

/// Age limits and sizes the tracker enforces.
#[derive(Debug, Clone, PartialEq)]
pub struct InputLimits {
    /// Joint state older than this is stale (ns).
    pub joint_state_max_age_ns: u64,
    /// Priors older than this are inherited (ns).
    pub priors_max_age_ns: u64,
    /// Priors older than this make the planner hold (ns).
    pub priors_hold_after_ns: u64,
    /// Timestamps further in the future are rejected (ns).
    pub future_tolerance_ns: u64,
    /// Most objects per priors message.
    pub max_objects: usize,
    /// Joint limits from the URDF.
    pub joints: JointLimits,
    /// The planning period T (ns): a proposal's steps must be this long.
    pub period_ns: u64,
    /// A proposal older than this makes the planner hold (ns).
    pub proposal_max_age_ns: u64,
    /// A proposal computed from a joint state more than this older than the newest makes the
    /// planner hold (ns).
    pub proposal_joint_state_max_age_ns: u64,
}

impl InputLimits {
    /// Limits from a validated config and the robot's joint limits.
    pub fn new(config: &Config, joints: JointLimits) -> Self {
        let ms = |v: f64| (v * 1e6).round() as u64;
        Self {
            joint_state_max_age_ns: ms(config.inputs.joint_state_max_age_ms),
            priors_max_age_ns: ms(config.inputs.priors_max_age_ms),
            priors_hold_after_ns: ms(config.inputs.priors_hold_after_ms),
            future_tolerance_ns: ms(config.inputs.future_tolerance_ms),
            max_objects: config.graph.max_objects,
            joints,
            period_ns: config.period_ns(),
            proposal_max_age_ns: ms(config.inputs.proposal_max_age_ms),
            proposal_joint_state_max_age_ns: ms(config.inputs.proposal_joint_state_max_age_ms),
        }
    }
}

/// Joint states remembered by sequence, so that a proposal computed from one can be placed in
/// time (at 1 kHz: the last 256 ms).
pub const JOINT_STATE_HISTORY: usize = 256;

/// A step period within this of the planning period is the planning period (ns).
pub const PROPOSAL_PERIOD_TOLERANCE_NS: u64 = 1_000;

/// The proposal a cycle may execute, placed in time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UsableProposal<'a> {
    /// The proposal.
    pub proposal: &'a ActionProposal,
    /// Its steps that have already elapsed since its joint state was measured (skipped).
    pub elapsed_steps: usize,
}

/// Sequence/timestamp bookkeeping of one input stream.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Stream {
    seen: bool,
    last_sequence: u64,
    last_timestamp_ns: u64,
}

impl Stream {
    /// Checks ordering; returns the sequence gap on success. A lower sequence with a newer
    /// timestamp is a restarted publisher and is accepted.
    fn check(&self, sequence: u64, timestamp_ns: u64) -> Result<u64, RejectReason> {
        if !self.seen {
            return Ok(0);
        }
        if sequence == self.last_sequence {
            return Err(RejectReason::SequenceDuplicate);
        }
        if timestamp_ns < self.last_timestamp_ns {
            return Err(RejectReason::TimestampBackwards);
        }
        Ok(sequence.saturating_sub(self.last_sequence.saturating_add(1)))
    }

    fn commit(&mut self, sequence: u64, timestamp_ns: u64) {
        *self = Stream {
            seen: true,
            last_sequence: sequence,
            last_timestamp_ns: timestamp_ns,
        };
    }
}

/// The task the operator started, if any.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TaskState {
    /// A task is running (started and not stopped or reset).
    pub active: bool,
    /// The operator asked to hold.
    pub holding: bool,
    /// Id of the task (0: none).
    pub task_id: u64,
    /// [`Arms`] mask.
    pub arms: u32,
}

impl TaskState {
    const IDLE: TaskState = TaskState {
        active: false,
        holding: false,
        task_id: 0,
        arms: Arms::BOTH,
    };
}

/// How fresh the inputs are at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InputStatus {
    /// Age of the newest accepted joint state (ns); `None` if none yet.
    pub joint_state_age_ns: Option<u64>,
    /// The joint state is older than its limit.
    pub joint_state_stale: bool,
    /// Age of the newest accepted priors (ns); `None` if none yet.
    pub priors_age_ns: Option<u64>,
    /// Priors are older than `priors_max_age_ms`: objects are inherited.
    pub priors_inherited: bool,
    /// Priors are older than `priors_hold_after_ms`.
    pub priors_too_old: bool,
    /// The newest joint state message was rejected (and no good one came after it).
    pub joint_state_rejected: bool,
}

/// Newest accepted inputs and input counters.
#[derive(Debug, Clone)]
pub struct InputTracker {
    limits: InputLimits,
    joint_state: JointState,
    joint_stream: Stream,
    joint_state_rejected: bool,
    priors: PerceptionPriors,
    priors_stream: Stream,
    task_stream: Stream,
    task: TaskState,
    proposal: ActionProposal,
    proposal_stream: Stream,
    proposal_for_task: bool,
    joint_history: [(u64, u64); JOINT_STATE_HISTORY],
    joint_history_next: usize,
    joint_run_start_ns: u64,
    /// Rejected messages per [`RejectReason`].
    pub rejected_total: [u64; REJECT_REASON_COUNT],
    /// Sequence numbers skipped upstream.
    pub sequence_gaps_total: u64,
    /// Accepted joint states.
    pub joint_states_received_total: u64,
    /// Accepted priors.
    pub priors_received_total: u64,
    /// Accepted task commands.
    pub task_commands_received_total: u64,
    /// Accepted proposals.
    pub proposals_received_total: u64,
}

impl InputTracker {
    /// An empty tracker.
    pub fn new(limits: InputLimits) -> Self {
        Self {
            limits,
            joint_state: JointState::zeroed(),
            joint_stream: Stream::default(),
            joint_state_rejected: false,
            priors: PerceptionPriors::zeroed(),
            priors_stream: Stream::default(),
            task_stream: Stream::default(),
            task: TaskState::IDLE,
            proposal: ActionProposal::zeroed(),
            proposal_stream: Stream::default(),
            proposal_for_task: false,
            joint_history: [(0, 0); JOINT_STATE_HISTORY],
            joint_history_next: 0,
            joint_run_start_ns: 0,
            rejected_total: [0; REJECT_REASON_COUNT],
            sequence_gaps_total: 0,
            joint_states_received_total: 0,
            priors_received_total: 0,
            task_commands_received_total: 0,
            proposals_received_total: 0,
        }
    }

    /// The limits in force.
    pub fn limits(&self) -> &InputLimits {
        &self.limits
    }

    fn reject(&mut self, reason: RejectReason) -> RejectReason {
        self.rejected_total[reason as usize] += 1;
        reason
    }

    fn check_future(&self, timestamp_ns: u64, now_ns: u64) -> Result<(), RejectReason> {
        if timestamp_ns > now_ns.saturating_add(self.limits.future_tolerance_ns) {
            Err(RejectReason::TimestampInFuture)
        } else {
            Ok(())
        }
    }

    fn check_joint_limits(&self, state: &JointState) -> Result<(), RejectReason> {
        let l = &self.limits.joints;
        for j in 0..JOINT_COUNT {
            let q = state.position_rad[j];
            if q < l.position_min_rad[j] - POSITION_LIMIT_TOLERANCE_RAD
                || q > l.position_max_rad[j] + POSITION_LIMIT_TOLERANCE_RAD
            {
                return Err(RejectReason::JointOutOfLimits);
            }
            if state.velocity_rad_s[j].abs() > l.velocity_max_rad_s[j] * VELOCITY_LIMIT_FACTOR {
                return Err(RejectReason::JointVelocityOutOfLimits);
            }
        }
        Ok(())
    }

    /// Offers a received joint state; the newest accepted one is kept.
    pub fn offer_joint_state(&mut self, state: &JointState, now_ns: u64) -> Result<(), RejectReason> {
        let verdict = state
            .validate()
            .and_then(|()| self.check_future(state.timestamp_ns, now_ns))
            .and_then(|()| self.check_joint_limits(state))
            .and_then(|()| self.joint_stream.check(state.sequence, state.timestamp_ns));
        match verdict {
            Ok(gap) => {
                self.sequence_gaps_total = self.sequence_gaps_total.saturating_add(gap);
                // A restarted driver counts from 1 again: its earlier states are another run.
                if state.sequence < self.joint_stream.last_sequence {
                    self.joint_run_start_ns = state.timestamp_ns;
                }
                self.joint_stream.commit(state.sequence, state.timestamp_ns);
                self.joint_history[self.joint_history_next] = (state.sequence, state.timestamp_ns);
                self.joint_history_next = (self.joint_history_next + 1) % JOINT_STATE_HISTORY;
                self.joint_state = *state;
                self.joint_state_rejected = false;
                self.joint_states_received_total += 1;
                Ok(())
            }
            Err(reason) => {
                // A duplicate of an accepted message says nothing bad about the state itself.
                if reason != RejectReason::SequenceDuplicate {
                    self.joint_state_rejected = true;
                }
                Err(self.reject(reason))
            }
        }
    }

    /// Offers received priors; the newest accepted ones are kept.
    pub fn offer_priors(&mut self, priors: &PerceptionPriors, now_ns: u64) -> Result<(), RejectReason> {
        let verdict = priors
            .validate(self.limits.max_objects)
            .and_then(|()| self.check_future(priors.timestamp_ns, now_ns))
            .and_then(|()| self.priors_stream.check(priors.sequence, priors.timestamp_ns));
        match verdict {
            Ok(gap) => {
                self.sequence_gaps_total = self.sequence_gaps_total.saturating_add(gap);
                self.priors_stream.commit(priors.sequence, priors.timestamp_ns);
                self.priors = *priors;
                self.priors_received_total += 1;
                Ok(())
            }
            Err(reason) => Err(self.reject(reason)),
        }
    }

    /// A proposal's step period must be the planning period, and no step may move a joint
    /// faster than its velocity limit (with [`VELOCITY_LIMIT_FACTOR`]).
    fn check_proposal_steps(&self, proposal: &ActionProposal) -> Result<(), RejectReason> {
        if proposal.step_period_ns.abs_diff(self.limits.period_ns) > PROPOSAL_PERIOD_TOLERANCE_NS {
            return Err(RejectReason::ProposalOutOfRange);
        }
        let period_s = self.limits.period_ns as f64 * 1e-9;
        let l = &self.limits.joints;
        let too_fast = proposal.steps().iter().any(|step| {
            (0..JOINT_COUNT)
                .any(|j| step[j].abs() > l.velocity_max_rad_s[j] * VELOCITY_LIMIT_FACTOR * period_s)
        });
        if too_fast {
            Err(RejectReason::ProposalOutOfRange)
        } else {
            Ok(())
        }
    }

    /// Offers a received action proposal; the newest accepted one is kept.
    pub fn offer_proposal(&mut self, proposal: &ActionProposal, now_ns: u64) -> Result<(), RejectReason> {
        let verdict = proposal
            .validate()
            .and_then(|()| self.check_future(proposal.timestamp_ns, now_ns))
            .and_then(|()| self.check_proposal_steps(proposal))
            .and_then(|()| {
                self.proposal_stream
                    .check(proposal.sequence, proposal.timestamp_ns)
            });
        match verdict {
            Ok(gap) => {
                self.sequence_gaps_total = self.sequence_gaps_total.saturating_add(gap);
                self.proposal_stream
                    .commit(proposal.sequence, proposal.timestamp_ns);
                self.proposal = *proposal;
                self.proposal_for_task = true;
                self.proposals_received_total += 1;
                Ok(())
            }
            Err(reason) => Err(self.reject(reason)),
        }
    }

    /// When the joint state `sequence` was measured: its own timestamp if it is among the last
    /// [`JOINT_STATE_HISTORY`] accepted, else interpolated between the accepted states around
    /// it (dgvd's subscriber keeps only the newest few of a fast driver's states per cycle, so
    /// a proposal may name one it never received). At or past the newest: the newest's time.
    /// `None` when it is older than every remembered state of the driver's current run.
    fn joint_state_time_ns(&self, sequence: u64) -> Option<u64> {
        let newest = (
            self.joint_stream.last_sequence,
            self.joint_stream.last_timestamp_ns,
        );
        if sequence >= newest.0 {
            return Some(newest.1);
        }
        // (sequence, timestamp) of the nearest remembered states before and after it.
        let mut below: Option<(u64, u64)> = None;
        let mut above: Option<(u64, u64)> = None;
        for &(seq, ts) in &self.joint_history {
            if ts == 0 || ts < self.joint_run_start_ns || seq > newest.0 {
                continue;
            }
            if seq == sequence {
                return Some(ts);
            }
            if seq < sequence && below.is_none_or(|b| seq > b.0) {
                below = Some((seq, ts));
            }
            if seq > sequence && above.is_none_or(|a| seq < a.0) {
                above = Some((seq, ts));
            }
        }
        let ((s0, t0), (s1, t1)) = (below?, above?);
        let w = (sequence - s0) as f64 / (s1 - s0) as f64;
        Some(t0 + (w * t1.saturating_sub(t0) as f64) as u64)
    }

    /// The newest proposal of the running task, placed in time against the newest joint state
    /// at `now_ns`, or why none can be executed.
    pub fn usable_proposal(&self, now_ns: u64) -> Result<UsableProposal<'_>, StatusReason> {
        if !self.proposal_for_task {
            return Err(StatusReason::ProposalMissing);
        }
        let p = &self.proposal;
        if now_ns.saturating_sub(p.timestamp_ns) > self.limits.proposal_max_age_ns {
            return Err(StatusReason::ProposalStale);
        }
        let newest = self.joint_stream.last_timestamp_ns;
        let from = self
            .joint_state_time_ns(p.joint_state_sequence)
            .ok_or(StatusReason::ProposalOutdated)?;
        let lag_ns = newest.saturating_sub(from);
        if lag_ns > self.limits.proposal_joint_state_max_age_ns {
            return Err(StatusReason::ProposalOutdated);
        }
        let elapsed_steps = ((lag_ns as f64) / self.limits.period_ns as f64).round() as usize;
        if elapsed_steps >= p.steps().len() {
            return Err(StatusReason::ProposalOutdated);
        }
        Ok(UsableProposal {
            proposal: p,
            elapsed_steps,
        })
    }

    /// Offers a received task command and applies it.
    pub fn offer_task_command(
        &mut self,
        command: &TaskCommand,
        now_ns: u64,
    ) -> Result<TaskCommandKind, RejectReason> {
        let verdict = command
            .validate()
            .and_then(|kind| self.check_future(command.timestamp_ns, now_ns).map(|()| kind))
            .and_then(|kind| {
                self.task_stream
                    .check(command.sequence, command.timestamp_ns)
                    .map(|gap| (kind, gap))
            });
        match verdict {
            Ok((kind, gap)) => {
                self.sequence_gaps_total = self.sequence_gaps_total.saturating_add(gap);
                self.task_stream.commit(command.sequence, command.timestamp_ns);
                self.task_commands_received_total += 1;
                // A proposal belongs to the task it was made for.
                if kind != TaskCommandKind::Hold {
                    self.proposal_for_task = false;
                }
                self.task = match kind {
                    TaskCommandKind::Start => TaskState {
                        active: true,
                        holding: false,
                        task_id: command.task_id,
                        arms: command.arms,
                    },
                    TaskCommandKind::Hold => TaskState {
                        holding: true,
                        ..self.task
                    },
                    TaskCommandKind::Stop | TaskCommandKind::Reset => TaskState::IDLE,
                };
                Ok(kind)
            }
            Err(reason) => Err(self.reject(reason)),
        }
    }

    /// Newest accepted joint state, if any.
    pub fn joint_state(&self) -> Option<&JointState> {
        self.joint_stream.seen.then_some(&self.joint_state)
    }

    /// Newest accepted priors, if any.
    pub fn priors(&self) -> Option<&PerceptionPriors> {
        self.priors_stream.seen.then_some(&self.priors)
    }

    /// The task state.
    pub fn task(&self) -> TaskState {
        self.task
    }

    /// Freshness of the inputs at `now_ns`.
    pub fn status(&self, now_ns: u64) -> InputStatus {
        let age = |s: &Stream| s.seen.then(|| now_ns.saturating_sub(s.last_timestamp_ns));
        let joint_state_age_ns = age(&self.joint_stream);
        let priors_age_ns = age(&self.priors_stream);
        InputStatus {
            joint_state_age_ns,
            joint_state_stale: joint_state_age_ns.is_some_and(|a| a > self.limits.joint_state_max_age_ns),
            priors_age_ns,
            priors_inherited: priors_age_ns.is_some_and(|a| a > self.limits.priors_max_age_ns),
            priors_too_old: priors_age_ns.is_some_and(|a| a > self.limits.priors_hold_after_ns),
            joint_state_rejected: self.joint_state_rejected,
        }
    }
}
