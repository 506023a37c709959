//! `dgv echo`: Print the messages of a topic, decoded.

use super::Error;
use super::{node, topic, with_access};
use dgv_ipc::access::{Access, WithService};

use std::time::Duration;

use crate::describe::*;
use dgv_core::clock::monotonic_ns;
use dgv_ipc::{open_subscriber, ServiceNames, Topic};
use iceoryx2::prelude::*;

/// The arguments of `dgv echo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// joint_state, perception_priors, task_command, action_increments, diagnostics.
    pub topic: String,
    /// Stop after this many messages.
    #[arg(long)]
    pub count: Option<u64>,
    /// Give up after this many seconds without a message.
    #[arg(long)]
    pub timeout_s: Option<f64>,
}

pub fn exec(names: &ServiceNames, access: &Access, args: &Args) -> Result<(), Error> {
    with_access(access, Echo { names, args })
}

struct Echo<'a> {
    names: &'a ServiceNames,
    args: &'a Args,
}

impl WithService for Echo<'_> {
    type Output = Result<(), Error>;

    fn run<S: iceoryx2::service::Service>(self, _: &iceoryx2::config::Config) -> Self::Output {
        echo::<S>(self.names, &self.args.topic, self.args.count, self.args.timeout_s)
    }
}

fn echo_topic<S: iceoryx2::service::Service, T: std::fmt::Debug + ZeroCopySend + 'static>(
    name: &iceoryx2::service::service_name::ServiceName,
    describe: fn(&T) -> String,
    count: Option<u64>,
    timeout_s: Option<f64>,
) -> Result<(), Error> {
    let node = node::<S>()?;
    let sub = open_subscriber::<_, T>(&node, name)?;
    let publishers = dgv_ipc::publisher_count::<_, T>(&node, name)?;
    if name.as_str().ends_with("/action_increments") && publishers > 1 {
        eprintln!(
            "dgv echo: warning: `{}` has {publishers} publishers: more than one planner commands these arms",
            name.as_str()
        );
    }
    let mut seen = 0;
    let mut last = monotonic_ns();
    loop {
        while let Some(sample) = sub.receive().map_err(|e| format!("receive: {e:?}"))? {
            println!("{}", describe(sample.payload()));
            seen += 1;
            last = monotonic_ns();
            if count.is_some_and(|c| seen >= c) {
                return Ok(());
            }
        }
        if timeout_s.is_some_and(|t| (monotonic_ns() - last) as f64 / 1e9 > t) {
            return Err(format!(
                "no message on `{}` for {} s",
                name.as_str(),
                timeout_s.unwrap_or_default()
            )
            .into());
        }
        if node.wait(Duration::from_millis(1)).is_err() {
            return Ok(());
        }
    }
}

fn echo<S: iceoryx2::service::Service>(
    names: &ServiceNames,
    name: &str,
    count: Option<u64>,
    timeout_s: Option<f64>,
) -> Result<(), Error> {
    let t = topic(name)?;
    let service = names.of(t);
    match t {
        Topic::JointState => echo_topic::<S, _>(service, describe_joint_state, count, timeout_s),
        Topic::PerceptionPriors => echo_topic::<S, _>(service, describe_priors, count, timeout_s),
        Topic::TaskCommand => echo_topic::<S, _>(service, describe_task, count, timeout_s),
        Topic::ActionIncrements => echo_topic::<S, _>(service, describe_increments, count, timeout_s),
        Topic::Diagnostics => echo_topic::<S, _>(service, describe_diagnostics, count, timeout_s),
        Topic::AppliedActions => echo_topic::<S, _>(service, describe_increments, count, timeout_s),
        Topic::ActionProposal => echo_topic::<S, _>(service, describe_proposal, count, timeout_s),
    }
}
