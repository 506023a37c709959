//! Recorded inputs offered to dgvd's input tracker, the way the replays of recorded episodes
//! (the determinism and work-bound tests, `bench-cycle`) feed the pipeline.

use dgv_core::clock::monotonic_ns;
use dgv_core::config::Config;
use dgv_core::inputs::{InputLimits, InputTracker};
use dgv_core::pipeline::{CycleContext, Pipeline, PlanReport};
use dgv_core::startup::{build_pipeline, BuildError};
use dgv_ipc::{ActionIncrements, ActionProposal, JointState, PerceptionPriors, TaskCommand, Topic};
use dgv_recording::{RecordedMessage, Recording};

/// Offers a recorded joint state, perception priors or task command to `inputs` at the
/// message's log time (so a replay does not depend on the clock; the tracker's own rejections
/// are its business). `Ok(Some(topic))` for one of those, `Ok(None)` for every other topic
/// (proposals included: only the proposal path reads them), `Err(topic)` for a message of
/// those topics that does not decode.
pub fn offer_recorded_input(inputs: &mut InputTracker, m: &RecordedMessage) -> Result<Option<Topic>, Topic> {
    let now = m.log_time_ns;
    match m.topic {
        Topic::JointState => {
            let _ = inputs.offer_joint_state(&m.decode::<JointState>().ok_or(m.topic)?, now);
        }
        Topic::PerceptionPriors => {
            let _ = inputs.offer_priors(&m.decode::<PerceptionPriors>().ok_or(m.topic)?, now);
        }
        Topic::TaskCommand => {
            let _ = inputs.offer_task_command(&m.decode::<TaskCommand>().ok_or(m.topic)?, now);
        }
        _ => return Ok(None),
    }
    Ok(Some(m.topic))
}

/// What a replay of a recorded episode runs: dgvd's pipeline and input tracker as a config
/// builds them, and the message each cycle plans into.
pub struct Replay {
    /// The pipeline (switch its pair culling, read its work bound).
    pub pipeline: Pipeline,
    /// The input tracker the recorded messages are offered to.
    pub inputs: InputTracker,
    /// The message each cycle plans into.
    pub out: Box<ActionIncrements>,
}

impl Replay {
    /// The pipeline and input tracker dgvd builds from `config`.
    pub fn new(config: &Config) -> Result<Self, BuildError> {
        let (pipeline, limits) = build_pipeline(config)?;
        Ok(Self {
            pipeline,
            inputs: InputTracker::new(InputLimits::new(config, limits)),
            out: Box::new(ActionIncrements::zeroed()),
        })
    }

    /// Plans once per recorded joint state, the way dgvd would have: every message of
    /// `recording` is offered to the inputs at its log time ([`offer_recorded_input`]; with
    /// `proposals`, the action proposals too), and each joint state's cycle (numbered by its
    /// message's index, scheduled at its log time) is planned into `out`. `on_cycle` gets the
    /// cycle's report, the message just planned and the time (ns) from offering the joint
    /// state to the planned message. `Err(topic)` for a message that does not decode.
    pub fn plan_recorded_cycles(
        &mut self,
        recording: &Recording,
        proposals: bool,
        mut on_cycle: impl FnMut(&PlanReport, &mut ActionIncrements, u64),
    ) -> Result<(), Topic> {
        let Self {
            pipeline,
            inputs,
            out,
        } = self;
        for (cycle, m) in recording.messages.iter().enumerate() {
            let now = m.log_time_ns;
            let started = monotonic_ns();
            let offered = offer_recorded_input(inputs, m)?;
            if proposals && m.topic == Topic::ActionProposal {
                let _ = inputs.offer_proposal(&m.decode::<ActionProposal>().ok_or(m.topic)?, now);
            }
            if offered != Some(Topic::JointState) {
                continue;
            }
            let context = CycleContext {
                cycle_sequence: cycle as u64,
                t0_ns: now,
                now_ns: now,
            };
            let report = pipeline.plan(&context, inputs, out);
            let elapsed_ns = monotonic_ns() - started;
            on_cycle(&report, out, elapsed_ns);
        }
        Ok(())
    }
}
