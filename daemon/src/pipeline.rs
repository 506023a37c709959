//! The planning pipeline: the one place that calls the stages in data-flow order.
//!
//! ```text
//! priors + joint states ─▶ graph window ─▶ perturbation + local subgraph update ─▶ GNN
//!        (inputs)                                                                  │
//!  ActionIncrements ◀── ruckig time parameterization ◀── safety filter ◀──────────┘
//! ```
//!
//! Before any planning, [`Pipeline::plan`] decides whether the inputs allow a new plan at all
//! (fresh joint state, an active task, usable priors, a model); if not, it writes a hold or
//! brake with the reason. Until the planning core is configured (`model.path`), every cycle
//! ends in that fallback. The pipeline sees plain data only — never IPC — and allocates
//! nothing after [`Pipeline::new`].
//!
//! ```
//! use dgv_daemon::{config::Config, inputs::{InputLimits, InputTracker}, pipeline::*};
//! use dgv_ipc::{ActionIncrements, PlannerStatus, StatusReason};
//!
//! let config = Config::embedded_default().unwrap();
//! let limits = dgv_daemon::robot::JointLimits::from_urdf_file(&config.robot.urdf).unwrap();
//! let inputs = InputTracker::new(InputLimits::new(&config, limits.clone()));
//! let mut pipeline = Pipeline::new(&config, limits);
//! let mut out = ActionIncrements::zeroed();
//! let report = pipeline.plan(&CycleContext { cycle_sequence: 1, t0_ns: 1_000, now_ns: 1_000 }, &inputs, &mut out);
//! assert_eq!(report.status, PlannerStatus::Hold);
//! assert_eq!(report.reason, StatusReason::JointStateMissing);
//! ```

use dgv_ipc::limits::STAGE_COUNT;
use dgv_ipc::{ActionIncrements, InputFlags, PlannerStatus, StatusReason};

use crate::config::Config;
use crate::hold::write_hold;
use crate::inputs::{InputStatus, InputTracker};
use crate::robot::JointLimits;
use crate::time_parameterization::TimeParameterizer;

/// Timing and identity of one cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CycleContext {
    /// Cycle number, from 1.
    pub cycle_sequence: u64,
    /// Scheduled start of the plan (ns).
    pub t0_ns: u64,
    /// Current time, for input ages (ns).
    pub now_ns: u64,
}

/// What one [`Pipeline::plan`] call did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlanReport {
    /// Published status.
    pub status: PlannerStatus,
    /// Published reason.
    pub reason: StatusReason,
    /// [`InputFlags`] bits.
    pub input_flags: u32,
    /// Object nodes with δ_v > τ.
    pub perturbed_node_count: u32,
    /// Object nodes in the newest step.
    pub object_count: u32,
    /// Time per stage (ns), indexed by [`dgv_ipc::Stage`].
    pub stage_compute_ns: [u64; STAGE_COUNT],
}

/// The stages, sized at start-up.
pub struct Pipeline {
    samples_per_message: usize,
    sample_period_ns: u64,
    has_model: bool,
    timing: TimeParameterizer,
}

/// Why no plan can be made from `status`, in priority order; `None` when planning may run.
pub fn fallback(
    status: &InputStatus,
    inputs: &InputTracker,
    has_model: bool,
) -> Option<(PlannerStatus, StatusReason)> {
    let Some(state) = inputs.joint_state() else {
        return Some((PlannerStatus::Hold, StatusReason::JointStateMissing));
    };
    if status.joint_state_stale {
        return Some((PlannerStatus::Brake, StatusReason::JointStateStale));
    }
    if status.joint_state_rejected {
        return Some((PlannerStatus::Brake, StatusReason::JointStateRejected));
    }
    if state.arm_valid.contains(&0) {
        return Some((PlannerStatus::Brake, StatusReason::ArmInvalid));
    }
    let task = inputs.task();
    if !task.active {
        return Some((PlannerStatus::Hold, StatusReason::NoTask));
    }
    if task.holding {
        return Some((PlannerStatus::Hold, StatusReason::OperatorHold));
    }
    if status.priors_too_old {
        return Some((PlannerStatus::Hold, StatusReason::PriorsStale));
    }
    if !has_model {
        return Some((PlannerStatus::Hold, StatusReason::NoModel));
    }
    None
}

impl Pipeline {
    /// Sizes every stage from the config and the robot's limits.
    pub fn new(config: &Config, limits: JointLimits) -> Self {
        let samples = config.samples_per_message();
        Self {
            samples_per_message: samples,
            sample_period_ns: config.sample_period_ns(),
            has_model: false,
            timing: TimeParameterizer::new(
                limits,
                config.sample_period_ns() as f64 * 1e-9,
                samples,
            ),
        }
    }

    /// Writes a stop into `out`: from the measured state to standstill as fast as the
    /// acceleration and jerk limits allow (zero increments when already at rest). Without a
    /// measured state, or if ruckig refuses the state, no motion is commanded at all.
    pub fn write_stop(
        &mut self,
        out: &mut ActionIncrements,
        measured: Option<&dgv_ipc::JointState>,
        status: PlannerStatus,
        reason: StatusReason,
    ) {
        write_hold(out, measured, self.samples_per_message, status, reason);
        if let Some(state) = measured {
            if self.timing.brake(state, out).is_err() {
                write_hold(out, measured, self.samples_per_message, status, reason);
            }
        }
    }

    /// Samples written per message.
    pub fn samples_per_message(&self) -> usize {
        self.samples_per_message
    }

    /// Plans one cycle into `out`, which the caller provides (the loaned shared-memory sample).
    pub fn plan(
        &mut self,
        cycle: &CycleContext,
        inputs: &InputTracker,
        out: &mut ActionIncrements,
    ) -> PlanReport {
        let status = inputs.status(cycle.now_ns);
        let task = inputs.task();
        let mut flags = 0;
        if status.priors_inherited {
            flags |= InputFlags::PRIORS_INHERITED;
        }
        if status.priors_age_ns.is_none() {
            flags |= InputFlags::PRIORS_MISSING;
        }
        if status.joint_state_stale {
            flags |= InputFlags::JOINT_STATE_STALE;
        }
        if !task.active {
            flags |= InputFlags::NO_TASK;
        }
        out.cycle_sequence = cycle.cycle_sequence;
        out.joint_state_sequence = inputs.joint_state().map_or(0, |s| s.sequence);
        out.priors_sequence = inputs.priors().map_or(0, |p| p.sequence);
        out.task_id = task.task_id;
        out.t0_ns = cycle.t0_ns;
        out.sample_period_ns = self.sample_period_ns;
        out.input_flags = flags;

        let (planner_status, reason) = fallback(&status, inputs, self.has_model)
            .unwrap_or((PlannerStatus::Hold, StatusReason::NoModel));
        let t_stop = crate::clock::monotonic_ns();
        self.write_stop(out, inputs.joint_state(), planner_status, reason);
        let mut stage_compute_ns = [0; STAGE_COUNT];
        stage_compute_ns[dgv_ipc::Stage::TimeParameterization as usize] =
            crate::clock::monotonic_ns() - t_stop;
        PlanReport {
            status: planner_status,
            reason,
            input_flags: flags,
            perturbed_node_count: 0,
            object_count: inputs.priors().map_or(0, |p| p.object_count),
            stage_compute_ns,
        }
    }
}
