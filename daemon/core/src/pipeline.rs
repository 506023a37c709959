//! The planning pipeline: the one place that calls the stages in data-flow order.
//!
//! ```text
//! priors + joint states ─▶ graph window ─▶ perturbation + local subgraph update ─▶ GNN
//!        (inputs)                                                                  │
//!  ActionIncrements ◀── ruckig time parameterization ◀── safety filter ◀──────────┘
//! ```
//!
//! Before any planning, [`Pipeline::plan`] decides whether the inputs allow a new plan at all
//! (fresh joint state, an active task, usable priors, a model); if not, the stop path
//! ([`crate::stop`]) writes a hold or brake with the reason. Until the planning core is
//! configured (`model.path`), every cycle ends in that fallback. The pipeline sees plain data only — never IPC — and allocates
//! nothing after [`Pipeline::new`].
//!
//! ```
//! use dgv_core::{config::Config, inputs::{InputLimits, InputTracker}, pipeline::*};
//! use dgv_ipc::{ActionIncrements, PlannerStatus, StatusReason};
//!
//! let config = Config::embedded_default().unwrap();
//! let limits = dgv_robot::robot::JointLimits::from_urdf_file(&config.robot.urdf).unwrap();
//! let inputs = InputTracker::new(InputLimits::new(&config, limits));
//! let robot = dgv_robot::robot::RobotModel::load(&config.robot.urdf, config.graph.max_objects).unwrap();
//! let mut pipeline = Pipeline::new(&config, robot, None);
//! let mut out = ActionIncrements::zeroed();
//! let report = pipeline.plan(&CycleContext { cycle_sequence: 1, t0_ns: 1_000, now_ns: 1_000 }, &inputs, &mut out);
//! assert_eq!(report.status, PlannerStatus::Hold);
//! assert_eq!(report.reason, StatusReason::JointStateMissing);
//! ```

use dgv_ipc::limits::{ARM_COUNT, JOINTS_PER_ARM, JOINT_COUNT, SAFETY_REASON_COUNT, STAGE_COUNT};
use dgv_ipc::{ActionIncrements, Arms, InputFlags, JointState, PlannerStatus, Stage, StatusReason};

use crate::clock::monotonic_ns;
use crate::config::{Config, PlannerSource};
use crate::dgv::model::ACTION_DIMS;
use crate::dgv::DgvPlanner;
use crate::inputs::{InputStatus, InputTracker};
use crate::plan_check::{parameterize_checked, PathCheck, PlanRefusal};
use crate::safety::{CollisionMargins, SafetyFilter};
use crate::stop::{StopPath, StopStages};
use crate::time_parameterization::{PlanStart, TimeParameterizer};
use dgv_robot::collision::ObjectBox;
use dgv_robot::robot::RobotModel;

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
    /// Safety-filter interventions of this cycle per [`dgv_ipc::SafetyReason`].
    pub safety_interventions: [u32; SAFETY_REASON_COUNT],
    /// This cycle's stop would have braked into a contact and holds the measured position
    /// instead (its collision class is in `safety_interventions`).
    pub brake_replaced_by_hold: bool,
    /// Clearance queries of the safety filter and the path checks this cycle (FK + every
    /// collision pair); at most [`CycleWorkBound::clearance_queries`].
    pub clearance_queries: u32,
    /// ruckig calculations this cycle; at most [`CycleWorkBound::ruckig_calculations`].
    pub ruckig_calculations: u32,
}

/// The most work one cycle can do, fixed at start-up by the config: the safety filter and
/// the re-parameterization never loop on data. Per cycle, with H the chunk's steps (the
/// model's horizon, or `MAX_PROPOSAL_STEPS` for proposals), C = ⌈`output.coverage_periods`⌉
/// plan lengths tried, P the path check's capacity (a message's samples and the longest
/// brake, every [`PATH_CHECK_STRIDE_S`](crate::plan_check::PATH_CHECK_STRIDE_S)) and J = 14 joints:
///
/// - clearance queries ≤ (1 + H) filtering + (2·S + 1) sliding (S =
///   [`SLIDE_ITERATIONS`](crate::safety::SLIDE_ITERATIONS) projections, each checked, each
///   new class's gradient taken at the start, then the last check) + C·P checking the plans tried
///   + 2·(1 + P) for the stop that follows a refused plan (a hold's return, then its brake);
/// - ruckig calculations ≤ (C + 2) for the longest plan (C periods, the brake after them, the
///   brake from the takeover point) + 2·(C − 1) for the shorter ones (each keeps the longest
///   plan's periods and plans its two brakes) + 3 for the stop (a hold's return, the brake from
///   its takeover point, then the brake when the return is refused).
///
/// The graph stage adds one arm–object pass of its own. With the embedded default config
/// (P = 52) and a model of horizon 4: 222 clearance queries and 9 ruckig calculations; with
/// proposals (H = 32) 250. Replaying the committed contact-rich episode, the busiest cycle
/// did 36 and 7 (`rt-tests/tests/work_bound.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CycleWorkBound {
    /// Clearance queries (see [`PlanReport::clearance_queries`]).
    pub clearance_queries: u32,
    /// ruckig calculations (see [`PlanReport::ruckig_calculations`]).
    pub ruckig_calculations: u32,
}

/// The stages, sized at start-up.
pub struct Pipeline {
    samples_per_message: usize,
    sample_period_ns: u64,
    period_s: f64,
    coverage_steps: usize,
    timing: TimeParameterizer,
    safety: SafetyFilter,
    path_check: PathCheck,
    planner: Option<DgvPlanner>,
    source: PlannerSource,
    commanded_max_deviation_rad: f64,
    increments: Vec<[f64; JOINT_COUNT]>,
    boxes: Vec<ObjectBox>,
    task: Option<u64>,
    stop: StopPath,
}

/// Why no plan can be made from `status`, in priority order; `None` when planning may run.
/// `has_model`: a chunk source is configured (a model, or `planner.source = "proposal"`, whose
/// own checks come later).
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
    /// Sizes every stage from the config. `robot` feeds the safety filter (the planner has its
    /// own copy); `planner` is `None` without a model: every cycle then holds, unless
    /// `planner.source = "proposal"` (then the planner is not used).
    pub fn new(config: &Config, robot: RobotModel, planner: Option<DgvPlanner>) -> Self {
        let samples = config.samples_per_message();
        let source = config.planner.source;
        let horizon = match source {
            PlannerSource::Model => planner.as_ref().map_or(1, |p| p.network().spec().horizon),
            PlannerSource::Proposal => dgv_ipc::limits::MAX_PROPOSAL_STEPS,
        };
        let limits = robot.limits.clone();
        let mut collision = robot.collision;
        collision.set_exact_within_m(
            config
                .graph
                .operating_distance_m
                .max(config.safety.collision_margin_m)
                .max(config.safety.inter_arm_margin_m)
                + 0.05,
        );
        Self {
            samples_per_message: samples,
            sample_period_ns: config.sample_period_ns(),
            period_s: config.period_ns() as f64 * 1e-9,
            coverage_steps: (config.output.coverage_periods.ceil() as usize).max(1),
            // A chunk's plan (its periods, then the brake) may use the whole message.
            timing: TimeParameterizer::new(limits.clone(), config.sample_period_ns() as f64 * 1e-9, samples)
                .with_chunk_samples(dgv_ipc::limits::MAX_INCREMENT_SAMPLES),
            path_check: PathCheck::new(
                &limits,
                dgv_ipc::limits::MAX_INCREMENT_SAMPLES,
                config.sample_period_ns() as f64 * 1e-9,
            ),
            safety: SafetyFilter::new(
                limits,
                CollisionMargins::from_config(&config.safety),
                robot.kinematics,
                collision,
                horizon,
            ),
            planner,
            source,
            commanded_max_deviation_rad: config.planner.commanded_max_deviation_rad,
            increments: vec![[0.0; JOINT_COUNT]; horizon],
            boxes: Vec::with_capacity(config.graph.max_objects),
            task: None,
            stop: StopPath::new(samples, config.period_ns() as f64 * 1e-9),
        }
    }

    /// Writes the stop of this cycle into `out` ([`StopPath::write`]); returns the contact
    /// class of a brake it replaced by the hold at the measured position.
    fn write_stop(
        &mut self,
        out: &mut ActionIncrements,
        measured: Option<&JointState>,
        status: PlannerStatus,
        reason: StatusReason,
    ) -> Option<dgv_ipc::SafetyReason> {
        let stages = StopStages {
            timing: &mut self.timing,
            safety: &mut self.safety,
            check: &mut self.path_check,
            objects: &self.boxes,
        };
        self.stop
            .write(stages, out, measured, status, reason)
            .brake_replaced
    }

    /// The objects a stop's brake or a hold's return is checked against: the newest known
    /// (planning uses the same priors), held ones fixed in their hands at the measured
    /// configuration.
    fn refresh_boxes(&mut self, inputs: &InputTracker) {
        if let Some(p) = inputs.priors() {
            self.boxes.clear();
            self.boxes.extend(p.objects().iter().map(ObjectBox::from_prior));
        }
        if let Some(state) = inputs.joint_state() {
            self.safety.carry_held(&state.position_rad, &mut self.boxes);
        }
    }

    /// The most work one cycle does ([`CycleWorkBound`]).
    pub fn work_bound(&self) -> CycleWorkBound {
        let h = self.increments.len();
        let c = self.coverage_steps;
        let p = self.path_check.path.len();
        let slide = crate::safety::SLIDE_ITERATIONS * 2 + 1;
        CycleWorkBound {
            clearance_queries: (1 + h + slide + c * p + 2 * (1 + p)) as u32,
            ruckig_calculations: ((c + 2) + 2 * c.saturating_sub(1) + 3) as u32,
        }
    }

    /// Counters before a cycle, for its report.
    fn work_counters(&self) -> (u64, u64) {
        (self.safety.collision().queries(), self.timing.calculations())
    }

    /// Writes the work done since `before` into `report`.
    fn report_work(&self, before: (u64, u64), report: &mut PlanReport) {
        let (queries, calculations) = self.work_counters();
        report.clearance_queries = (queries - before.0) as u32;
        report.ruckig_calculations = (calculations - before.1) as u32;
    }

    /// The safety filter's pair culling ([`SafetyFilter::set_pair_culling`]): the same
    /// increments either way; off only to measure what it saves.
    pub fn set_pair_culling(&mut self, on: bool) {
        self.safety.set_pair_culling(on);
    }

    /// Samples written per message.
    pub fn samples_per_message(&self) -> usize {
        self.samples_per_message
    }

    /// Fills the header of `out` (sequences, t0, sample period, input flags) and returns the
    /// input status it was derived from with the flags.
    fn write_header(
        &self,
        cycle: &CycleContext,
        inputs: &InputTracker,
        out: &mut ActionIncrements,
    ) -> (InputStatus, u32) {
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
        (status, flags)
    }

    /// Writes a stop with `status` and `reason` for this cycle, without planning (the final
    /// message of a run).
    pub fn stop(
        &mut self,
        cycle: &CycleContext,
        inputs: &InputTracker,
        out: &mut ActionIncrements,
        status: PlannerStatus,
        reason: StatusReason,
    ) -> PlanReport {
        let before = self.work_counters();
        let (_, flags) = self.write_header(cycle, inputs, out);
        self.refresh_boxes(inputs);
        let mut safety_interventions = [0; SAFETY_REASON_COUNT];
        let replaced = self.write_stop(out, inputs.joint_state(), status, reason);
        if let Some(class) = replaced {
            safety_interventions[class as usize] += 1;
        }
        let mut report = PlanReport {
            status,
            reason,
            input_flags: flags,
            perturbed_node_count: 0,
            object_count: inputs.priors().map_or(0, |p| p.object_count),
            stage_compute_ns: [0; STAGE_COUNT],
            safety_interventions,
            brake_replaced_by_hold: replaced.is_some(),
            clearance_queries: 0,
            ruckig_calculations: 0,
        };
        self.report_work(before, &mut report);
        report
    }

    /// Plans one cycle into `out`, which the caller provides (the loaned shared-memory sample).
    pub fn plan(
        &mut self,
        cycle: &CycleContext,
        inputs: &InputTracker,
        out: &mut ActionIncrements,
    ) -> PlanReport {
        let before = self.work_counters();
        let (status, flags) = self.write_header(cycle, inputs, out);
        let task = inputs.task();

        // A new (or no) task starts a new window.
        let current_task = task.active.then_some(task.task_id);
        if current_task != self.task {
            if let Some(planner) = &mut self.planner {
                planner.reset();
            }
            self.task = current_task;
            self.stop.new_task();
        }
        self.refresh_boxes(inputs);

        let mut report = PlanReport {
            status: PlannerStatus::Hold,
            reason: StatusReason::NoModel,
            input_flags: flags,
            perturbed_node_count: 0,
            object_count: inputs.priors().map_or(0, |p| p.object_count),
            stage_compute_ns: [0; STAGE_COUNT],
            safety_interventions: [0; SAFETY_REASON_COUNT],
            brake_replaced_by_hold: false,
            clearance_queries: 0,
            ruckig_calculations: 0,
        };
        let has_source = self.planner.is_some() || self.source == PlannerSource::Proposal;
        let (planner_status, reason) = match fallback(&status, inputs, has_source) {
            Some(stop) => stop,
            None => self.plan_motion(cycle, inputs, task.arms, out, &mut report),
        };
        if planner_status != PlannerStatus::Planning {
            let t_stop = monotonic_ns();
            if let Some(class) = self.write_stop(out, inputs.joint_state(), planner_status, reason) {
                report.safety_interventions[class as usize] += 1;
                report.brake_replaced_by_hold = true;
            }
            report.stage_compute_ns[Stage::TimeParameterization as usize] += monotonic_ns() - t_stop;
        }
        report.status = planner_status;
        report.reason = reason;
        self.report_work(before, &mut report);
        report
    }

    /// graph window → perturbation + local update → GNN (its chunk blended with the earlier
    /// ones where `model.ensemble_chunks` > 1; or the newest proposal) → safety filter → ruckig.
    fn plan_motion(
        &mut self,
        cycle: &CycleContext,
        inputs: &InputTracker,
        arms: u32,
        out: &mut ActionIncrements,
        report: &mut PlanReport,
    ) -> (PlannerStatus, StatusReason) {
        let Some(state) = inputs.joint_state() else {
            return (PlannerStatus::Hold, StatusReason::NoModel);
        };
        let priors = inputs.priors();
        let t0 = monotonic_ns();
        let steps = match self.source {
            PlannerSource::Model => {
                let Some(planner) = self.planner.as_mut() else {
                    return (PlannerStatus::Hold, StatusReason::NoModel);
                };
                planner.push(state, priors);
                let t1 = monotonic_ns();
                let step = planner.window().step(0);
                report.perturbed_node_count = (step.perturbed_count() + step.vanished) as u32;
                report.object_count = step.object_count as u32;
                let actions = planner.infer_blended(state, cycle.cycle_sequence);
                let t2 = monotonic_ns();
                for (k, increment) in self.increments.iter_mut().enumerate() {
                    let step = &actions[k * ACTION_DIMS..k * ACTION_DIMS + JOINT_COUNT];
                    for (inc, a) in increment.iter_mut().zip(step) {
                        *inc = *a as f64;
                    }
                }
                for arm in 0..ARM_COUNT {
                    out.gripper_command[arm] = (actions[JOINT_COUNT + arm] as f64).clamp(0.0, 1.0);
                }
                let subgraph_ns = planner.network().last_gat_ns();
                report.stage_compute_ns[Stage::GraphWindow as usize] = t1 - t0;
                report.stage_compute_ns[Stage::SubgraphUpdate as usize] = subgraph_ns;
                report.stage_compute_ns[Stage::Gnn as usize] = (t2 - t1).saturating_sub(subgraph_ns);
                self.increments.len()
            }
            PlannerSource::Proposal => {
                let usable = match inputs.usable_proposal(cycle.now_ns) {
                    Ok(usable) => usable,
                    Err(reason) => return (PlannerStatus::Hold, reason),
                };
                let remaining = &usable.proposal.steps()[usable.elapsed_steps..];
                let n = remaining.len().min(self.increments.len());
                self.increments[..n].copy_from_slice(&remaining[..n]);
                out.gripper_command = usable.proposal.gripper_command;
                report.stage_compute_ns[Stage::Gnn as usize] = monotonic_ns() - t0;
                n
            }
        };
        let t2 = monotonic_ns();
        // The arms the task does not use stay put and keep their grippers.
        for increment in &mut self.increments[..steps] {
            for (j, inc) in increment.iter_mut().enumerate() {
                let arm_bit = if j < JOINTS_PER_ARM {
                    Arms::LEFT
                } else {
                    Arms::RIGHT
                };
                if arms & arm_bit == 0 {
                    *inc = 0.0;
                }
            }
        }
        for arm in 0..ARM_COUNT {
            let arm_bit = if arm == 0 { Arms::LEFT } else { Arms::RIGHT };
            if arms & arm_bit == 0 {
                out.gripper_command[arm] = crate::hold::gripper_command_for_width(state.gripper_width_m[arm]);
            }
        }
        let (start, from_measured) = PlanStart::of(state, self.commanded_max_deviation_rad);
        if from_measured {
            out.input_flags |= InputFlags::PLAN_FROM_MEASURED;
            report.input_flags |= InputFlags::PLAN_FROM_MEASURED;
        }
        // `plan` refreshed the boxes from these priors; without priors there are no objects.
        if priors.is_none() {
            self.boxes.clear();
        }
        let filtered = self.safety.filter_from(
            &start.position_rad,
            &state.position_rad,
            &self.increments[..steps],
            self.period_s,
            &self.boxes,
        );
        report.safety_interventions = filtered.interventions;
        let steps = filtered.steps;
        let t3 = monotonic_ns();
        report.stage_compute_ns[Stage::SafetyFilter as usize] = t3 - t2;
        if steps == 0 {
            return (PlannerStatus::Hold, StatusReason::SafetyHold);
        }
        let result = parameterize_checked(
            &mut self.safety,
            &mut self.timing,
            &mut self.path_check,
            &start,
            self.coverage_steps,
            self.period_s,
            &self.boxes,
            out,
            &mut report.safety_interventions,
        );
        report.stage_compute_ns[Stage::TimeParameterization as usize] = monotonic_ns() - t3;
        match result {
            Ok(_) => {}
            Err(PlanRefusal::Collision(_)) => return (PlannerStatus::Hold, StatusReason::SafetyHold),
            Err(PlanRefusal::Ruckig(_)) => return (PlannerStatus::Fault, StatusReason::SafetyHold),
        }
        out.status = PlannerStatus::Planning.as_u32();
        out.reason = StatusReason::None.as_u32();
        self.stop.planned(out.gripper_command);
        (PlannerStatus::Planning, StatusReason::None)
    }
}
