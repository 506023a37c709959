//! The daemon around the pipeline: iceoryx2 ports, the loop clock, real-time setup and the
//! lifecycle `new → run → shutdown`. This is the only module that touches IPC; it copies
//! inputs into the [`InputTracker`], lets the [`Pipeline`] write straight into the loaned
//! shared-memory sample, and publishes diagnostics.

use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};

use dgv_ipc::limits::STAGE_COUNT;
use dgv_ipc::{
    open_publisher, open_subscriber, ActionIncrements, ActionProposal, Diagnostics, InputFlags, JointState,
    OpenPortError, PerceptionPriors, PlannerStatus, ServiceNames, Stage, StatusReason, TaskCommand,
};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::rt::{self, RtWarning};
use dgv_core::clock::{monotonic_ns, LoopClock, Overrun, Wakeup};
use dgv_core::config::Config;
use dgv_core::config::ConfigError;
use dgv_core::dgv::model::ModelError;
use dgv_core::inputs::{InputLimits, InputTracker};
use dgv_core::pipeline::{CycleContext, Pipeline, PlanReport};
use dgv_core::startup::{build_pipeline, BuildError};
use dgv_robot::robot::RobotModelError;

/// Why the daemon could not start.
#[derive(Debug)]
pub enum StartError {
    /// The robot description is unusable.
    Robot(RobotModelError),
    /// The model file is unusable.
    Model(ModelError),
    /// The config does not fit the model file.
    Config(ConfigError),
    /// The iceoryx2 node could not be created.
    Node(String),
    /// A service could not be opened.
    Port(OpenPortError),
    /// Another process already publishes `action_increments` on the namespace.
    SecondPlanner {
        /// The `action_increments` service.
        service: String,
        /// Publishers on it, this dgvd's included.
        publishers: usize,
    },
}

impl fmt::Display for StartError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StartError::Robot(e) => write!(f, "{e}"),
            StartError::Model(e) => write!(f, "{e}"),
            StartError::Config(e) => write!(f, "{e}"),
            StartError::Node(e) => write!(f, "cannot create the iceoryx2 node: {e}"),
            StartError::Port(e) => write!(f, "{e}"),
            StartError::SecondPlanner { service, publishers } => write!(
                f,
                "`{service}` already has another publisher ({publishers} with this dgvd): the arm drivers \
                 would take increments from two planners; stop the other one"
            ),
        }
    }
}

impl std::error::Error for StartError {}

impl StartError {
    /// Exit code: 2 for bad files and config (fix the input), 1 for the runtime environment.
    pub fn exit_code(&self) -> u8 {
        match self {
            StartError::Robot(_) | StartError::Model(_) | StartError::Config(_) => 2,
            StartError::Node(_) | StartError::Port(_) | StartError::SecondPlanner { .. } => 1,
        }
    }
}

impl From<BuildError> for StartError {
    fn from(e: BuildError) -> Self {
        match e {
            BuildError::Robot(e) => StartError::Robot(e),
            BuildError::Model(e) => StartError::Model(e),
            BuildError::Config(e) => StartError::Config(e),
        }
    }
}

impl From<OpenPortError> for StartError {
    fn from(e: OpenPortError) -> Self {
        StartError::Port(e)
    }
}

/// What a finished run did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunSummary {
    /// Cycles run.
    pub cycles: u64,
    /// Deadline misses.
    pub deadline_misses: u64,
    /// Periods skipped.
    pub skipped_periods: u64,
}

type Sub<S, T> = Subscriber<S, T, ()>;
type Pub<S, T> = Publisher<S, T, ()>;

/// The running daemon, on iceoryx2 service type `S` (the access model,
/// [`dgv_ipc::access::Access`]).
pub struct Daemon<S: iceoryx2::service::Service = ipc::Service> {
    // Ports are declared before the node so they are dropped first.
    joint_state: Sub<S, JointState>,
    priors: Sub<S, PerceptionPriors>,
    task_command: Sub<S, TaskCommand>,
    proposal: Sub<S, ActionProposal>,
    increments: Pub<S, ActionIncrements>,
    diagnostics_out: Pub<S, Diagnostics>,
    _node: Node<S>,
    inputs: InputTracker,
    pipeline: Pipeline,
    clock: LoopClock,
    diagnostics: Diagnostics,
    cycle: u64,
    last_overrun: Overrun,
    publish_failures: u64,
}

fn elapsed(from_ns: u64, to_ns: u64) -> u64 {
    to_ns.saturating_sub(from_ns)
}

impl Daemon {
    /// Loads the robot model, sizes the pipeline and opens every port on iceoryx2's own
    /// service type and global config (owner-only access).
    pub fn new(config: &Config) -> Result<Self, StartError> {
        Self::open(config, iceoryx2::config::Config::global_config())
    }

    /// Applies the real-time settings to the calling thread (call it from the loop thread).
    pub fn apply_realtime(config: &Config) -> Vec<RtWarning> {
        rt::apply(&config.realtime)
    }
}

impl<S: iceoryx2::service::Service> Daemon<S> {
    /// Loads the robot model, sizes the pipeline and opens every port on service type `S`
    /// with `iceoryx2_config` (which its clients must share).
    pub fn open(config: &Config, iceoryx2_config: &iceoryx2::config::Config) -> Result<Self, StartError> {
        let (pipeline, joints) = build_pipeline(config)?;
        let names =
            ServiceNames::new(&config.daemon.namespace).map_err(|e| StartError::Node(e.to_string()))?;
        let node = NodeBuilder::new()
            .name(&NodeName::new("dgvd").map_err(|e| StartError::Node(format!("{e:?}")))?)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .config(iceoryx2_config)
            .create::<S>()
            .map_err(|e| StartError::Node(format!("{e:?}")))?;
        let increments = open_publisher(&node, &names.action_increments)?;
        // The namespace lock keeps a second dgvd out; this also catches any other process
        // that publishes increments to the drivers.
        let publishers = dgv_ipc::publisher_count::<_, ActionIncrements>(&node, &names.action_increments)?;
        if publishers > 1 {
            return Err(StartError::SecondPlanner {
                service: names.action_increments.as_str().to_owned(),
                publishers,
            });
        }
        Ok(Self {
            joint_state: open_subscriber(&node, &names.joint_state)?,
            priors: open_subscriber(&node, &names.perception_priors)?,
            task_command: open_subscriber(&node, &names.task_command)?,
            proposal: open_subscriber(&node, &names.action_proposal)?,
            increments,
            diagnostics_out: open_publisher(&node, &names.diagnostics)?,
            _node: node,
            inputs: InputTracker::new(InputLimits::new(config, joints.clone())),
            pipeline,
            clock: LoopClock::new(config.period_ns(), monotonic_ns()),
            diagnostics: Diagnostics::zeroed(),
            cycle: 0,
            last_overrun: Overrun::default(),
            publish_failures: 0,
        })
    }

    /// Re-bases the clock so the first deadline is one period from now.
    pub fn restart_clock(&mut self) {
        self.clock = LoopClock::new(self.clock.period_ns(), monotonic_ns());
    }

    /// The input tracker (for inspection in tests and tools).
    pub fn inputs(&self) -> &InputTracker {
        &self.inputs
    }

    /// Messages that could not be loaned or sent.
    pub fn publish_failures(&self) -> u64 {
        self.publish_failures
    }

    /// Runs cycles on the loop clock until `stop` is set or `max_cycles` ran, then publishes
    /// a final hold.
    pub fn run(&mut self, stop: &AtomicBool, max_cycles: Option<u64>) -> RunSummary {
        self.restart_clock();
        // Where the binary installs `rt_pool::RtPoolAllocator`, this thread's allocations now
        // come from the real-time pool (elsewhere this only sets a flag).
        crate::rt_pool::use_pool_on_this_thread(true);
        let first = self.cycle;
        while !stop.load(Ordering::Relaxed) && max_cycles.is_none_or(|m| self.cycle - first < m) {
            let wake = self.clock.wait();
            if !wake.slept_fully && stop.load(Ordering::Relaxed) {
                break;
            }
            self.run_cycle(wake);
        }
        self.publish_final_hold();
        crate::rt_pool::use_pool_on_this_thread(false);
        RunSummary {
            cycles: self.cycle - first,
            deadline_misses: self.diagnostics.deadline_misses_total,
            skipped_periods: self.diagnostics.skipped_periods_total,
        }
    }

    fn drain_inputs(&mut self, now_ns: u64) {
        while let Ok(Some(sample)) = self.joint_state.receive() {
            let _ = self.inputs.offer_joint_state(sample.payload(), now_ns);
        }
        while let Ok(Some(sample)) = self.priors.receive() {
            let _ = self.inputs.offer_priors(sample.payload(), now_ns);
        }
        while let Ok(Some(sample)) = self.task_command.receive() {
            let _ = self.inputs.offer_task_command(sample.payload(), now_ns);
        }
        // After the task commands: a proposal belongs to the task started before it.
        while let Ok(Some(sample)) = self.proposal.receive() {
            let _ = self.inputs.offer_proposal(sample.payload(), now_ns);
        }
    }

    /// Loans an increments sample, zeroes it and lets `fill` write it, then sends it.
    fn publish_increments(
        &mut self,
        fill: impl FnOnce(&mut Pipeline, &InputTracker, &mut ActionIncrements) -> PlanReport,
    ) -> Option<PlanReport> {
        let Ok(mut sample) = self.increments.loan_uninit() else {
            self.publish_failures += 1;
            return None;
        };
        let payload = sample.payload_mut();
        // SAFETY: ActionIncrements is plain numbers; all-zero is a valid value, so after
        // write_bytes the payload is initialized.
        let out = unsafe {
            core::ptr::write_bytes(payload.as_mut_ptr(), 0, 1);
            payload.assume_init_mut()
        };
        let report = fill(&mut self.pipeline, &self.inputs, out);
        // SAFETY: initialized above.
        let sample = unsafe { sample.assume_init() };
        if sample.send().is_err() {
            self.publish_failures += 1;
        }
        Some(report)
    }

    /// Runs one cycle that woke at `wake`: inputs → pipeline → increments → diagnostics.
    pub fn run_cycle(&mut self, wake: Wakeup) {
        self.cycle += 1;
        let mut stage_ns = [0u64; STAGE_COUNT];
        let t_inputs = monotonic_ns();
        self.drain_inputs(t_inputs);
        let t_plan = monotonic_ns();
        stage_ns[Stage::Inputs as usize] = elapsed(t_inputs, t_plan);

        let cycle = CycleContext {
            cycle_sequence: self.cycle,
            t0_ns: wake.scheduled_ns,
            now_ns: t_plan,
        };
        let report = self.publish_increments(|pipeline, inputs, out| pipeline.plan(&cycle, inputs, out));
        let t_end = monotonic_ns();
        if let Some(report) = &report {
            for (total, stage) in stage_ns.iter_mut().zip(report.stage_compute_ns) {
                *total += stage;
            }
        }
        let pipeline_ns: u64 = stage_ns[1..].iter().sum();
        stage_ns[Stage::Publish as usize] = elapsed(t_plan, t_end).saturating_sub(pipeline_ns);

        let overrun = self.clock.finish(t_end);
        self.last_overrun = overrun;
        self.record_diagnostics(wake, t_end, stage_ns, report.as_ref(), overrun);
        if let Ok(sample) = self.diagnostics_out.loan_uninit() {
            if sample.write_payload(self.diagnostics).send().is_err() {
                self.publish_failures += 1;
            }
        } else {
            self.publish_failures += 1;
        }
    }

    fn record_diagnostics(
        &mut self,
        wake: Wakeup,
        end_ns: u64,
        stage_ns: [u64; STAGE_COUNT],
        report: Option<&PlanReport>,
        overrun: Overrun,
    ) {
        let d = &mut self.diagnostics;
        let i = &self.inputs;
        d.cycle_sequence = self.cycle;
        d.scheduled_wakeup_ns = wake.scheduled_ns;
        d.actual_wakeup_ns = wake.actual_ns;
        d.cycle_compute_ns = elapsed(wake.actual_ns, end_ns);
        d.stage_compute_ns = stage_ns;
        d.deadline_misses_total += overrun.missed_deadline as u64;
        d.skipped_periods_total += overrun.skipped_periods;
        let flags = report.map_or(0, |r| r.input_flags);
        d.stale_joint_state_total += (flags & InputFlags::JOINT_STATE_STALE != 0) as u64;
        d.stale_priors_total += (flags & InputFlags::PRIORS_INHERITED != 0) as u64;
        d.joint_states_received_total = i.joint_states_received_total;
        d.priors_received_total = i.priors_received_total;
        d.task_commands_received_total = i.task_commands_received_total;
        d.sequence_gaps_total = i.sequence_gaps_total;
        d.rejected_total = i.rejected_total;
        let (status, reason, perturbed, objects) = match report {
            Some(r) => (r.status, r.reason, r.perturbed_node_count, r.object_count),
            None => (PlannerStatus::Fault, StatusReason::None, 0, 0),
        };
        d.status = status.as_u32();
        d.reason = reason.as_u32();
        d.input_flags = flags
            | if overrun.missed_deadline {
                InputFlags::OVERRUN
            } else {
                0
            };
        if let Some(r) = report {
            for (total, n) in d
                .safety_interventions_total
                .iter_mut()
                .zip(r.safety_interventions)
            {
                *total += n as u64;
            }
            d.brakes_replaced_by_hold_total = d
                .brakes_replaced_by_hold_total
                .saturating_add(r.brake_replaced_by_hold as u32);
        }
        d.perturbed_node_count = perturbed;
        d.object_count = objects;
    }

    /// Publishes a hold with reason `shutdown` (the last message of a run).
    pub fn publish_final_hold(&mut self) {
        let now = monotonic_ns();
        self.cycle += 1;
        let cycle = CycleContext {
            cycle_sequence: self.cycle,
            t0_ns: now,
            now_ns: now,
        };
        // No plan is computed for the last message: the model's work would be thrown away.
        self.publish_increments(|pipeline, inputs, out| {
            pipeline.stop(&cycle, inputs, out, PlannerStatus::Hold, StatusReason::Shutdown)
        });
    }
}
