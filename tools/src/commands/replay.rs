//! `dgv replay`: Publish a recording back onto the topics.

use dgv_recording as recording;

use super::Error;
use super::{node, topic};

use std::path::PathBuf;
use std::time::Duration;

use dgv_core::clock::{monotonic_ns, sleep_until_ns};
use dgv_ipc::{
    open_publisher, ActionProposal, JointState, PerceptionPriors, ServiceNames, TaskCommand, Topic,
};

/// The arguments of `dgv replay`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The .mcap file.
    pub file: PathBuf,
    /// Topics to publish.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "joint_state,perception_priors,task_command"
    )]
    pub topics: Vec<String>,
    /// Playback speed factor.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
}

pub fn exec(names: &ServiceNames, args: &Args) -> Result<(), Error> {
    replay(names, &args.file, &args.topics, args.speed)
}

fn replay(names: &ServiceNames, file: &std::path::Path, topics: &[String], speed: f64) -> Result<(), Error> {
    let rec = recording::Recording::open_reporting(file)?;
    let wanted: Vec<Topic> = topics.iter().map(|t| topic(t)).collect::<Result<_, _>>()?;
    let node = node::<iceoryx2::prelude::ipc::Service>()?;
    let js = open_publisher::<_, JointState>(&node, &names.joint_state)?;
    let pr = open_publisher::<_, PerceptionPriors>(&node, &names.perception_priors)?;
    let tc = open_publisher::<_, TaskCommand>(&node, &names.task_command)?;
    let pp = open_publisher::<_, ActionProposal>(&node, &names.action_proposal)?;
    std::thread::sleep(Duration::from_millis(50));
    let Some(first) = rec.messages.first().map(|m| m.log_time_ns) else {
        return Err("the recording holds no messages".into());
    };
    let start = monotonic_ns();
    let mut sent = 0;
    for m in rec.messages.iter().filter(|m| wanted.contains(&m.topic)) {
        let due = start + ((m.log_time_ns - first) as f64 / speed.max(1e-6)) as u64;
        sleep_until_ns(due);
        // Timestamps are re-based to now, keeping each message's age at recording time.
        let age = m.log_time_ns.saturating_sub(m.publish_time_ns);
        let now = monotonic_ns().saturating_sub(age);
        match m.topic {
            Topic::JointState => js
                .send_copy(JointState {
                    timestamp_ns: now,
                    ..m.decode().ok_or("bad joint_state")?
                })
                .map(|_| ()),
            Topic::PerceptionPriors => pr
                .send_copy(PerceptionPriors {
                    timestamp_ns: now,
                    ..m.decode().ok_or("bad priors")?
                })
                .map(|_| ()),
            Topic::TaskCommand => tc
                .send_copy(TaskCommand {
                    timestamp_ns: now,
                    ..m.decode().ok_or("bad task_command")?
                })
                .map(|_| ()),
            Topic::ActionProposal => pp
                .send_copy(ActionProposal {
                    timestamp_ns: now,
                    ..m.decode().ok_or("bad action_proposal")?
                })
                .map(|_| ()),
            other => return Err(format!("`{other}` is published by dgvd or a driver, not replayed").into()),
        }
        .map_err(|e| format!("send: {e:?}"))?;
        sent += 1;
    }
    std::thread::sleep(Duration::from_millis(200));
    eprintln!(
        "dgv replay: {sent} messages from {} (metadata {:?})",
        file.display(),
        rec.metadata
    );
    Ok(())
}
