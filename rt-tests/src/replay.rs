//! Recorded inputs offered to dgvd's input tracker, the way the replays of recorded episodes
//! (the determinism test, `bench-cycle`) feed the pipeline.

use dgv_daemon::inputs::InputTracker;
use dgv_ipc::{JointState, PerceptionPriors, TaskCommand, Topic};
use dgv_tools::recording::RecordedMessage;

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
