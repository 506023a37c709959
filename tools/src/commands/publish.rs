//! `dgv pub`: Publish joint states, priors, task commands or proposals
//! ([`dgv_tools::publish`]).

use std::path::PathBuf;

use dgv_ipc::access::{Access, WithService};
use dgv_ipc::ServiceNames;
use dgv_tools::publish::{publish, Publication, Source, TaskArgs};

use super::Error;
use super::{node, topic, with_access};

/// Arguments of `dgv pub`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// joint_state, perception_priors, task_command or action_proposal.
    topic: String,
    /// JSON-lines file, `-` for stdin.
    #[arg(long)]
    file: Option<PathBuf>,
    /// Generate plausible messages instead of reading a file.
    #[arg(long)]
    generate: bool,
    /// Messages per second.
    #[arg(long, default_value_t = 100.0)]
    rate: f64,
    /// Stop after this many messages (generator; default: until interrupted).
    #[arg(long)]
    count: Option<u64>,
    /// Objects per generated priors message.
    #[arg(long, default_value_t = 4)]
    objects: usize,
    /// task_command: start, stop, hold, reset.
    #[arg(long)]
    command: Option<String>,
    /// task_command: left, right, both.
    #[arg(long, default_value = "both")]
    arms: String,
    /// task_command: task id.
    #[arg(long, default_value_t = 1)]
    task_id: u64,
    /// task_command: instruction text.
    #[arg(long, default_value = "")]
    instruction: String,
    /// Keep the publisher alive this long after the last message (ms).
    #[arg(long, default_value_t = 500)]
    linger_ms: u64,
    /// action_proposal: step period (ms); must be dgvd's planning period.
    #[arg(long, default_value_t = 50.0)]
    period_ms: f64,
}
pub fn exec(names: &ServiceNames, access: &Access, args: &Args) -> Result<(), Error> {
    let source = match (&args.file, args.generate) {
        (Some(file), false) => Source::Lines(file.clone()),
        (None, true) => Source::Generate,
        (None, false) => Source::Arguments,
        (Some(_), true) => return Err("give exactly one of --file or --generate".into()),
    };
    let publication = Publication {
        topic: topic(&args.topic)?,
        source,
        rate_hz: args.rate,
        count: args.count,
        objects: args.objects,
        task: TaskArgs {
            command: args.command.clone(),
            arms: args.arms.clone(),
            task_id: args.task_id,
            instruction: args.instruction.clone(),
        },
        linger_ms: args.linger_ms,
        period_ms: args.period_ms,
    };
    with_access(access, Publish { names, publication })
}

struct Publish<'a> {
    names: &'a ServiceNames,
    publication: Publication,
}

impl WithService for Publish<'_> {
    type Output = Result<(), Error>;

    fn run<S: iceoryx2::service::Service>(self, _: &iceoryx2::config::Config) -> Self::Output {
        let sent = publish(&node::<S>()?, self.names, &self.publication)?;
        let service = self.names.of(self.publication.topic);
        eprintln!("dgv pub: sent {sent} message(s) on `{}`", service.as_str());
        Ok(())
    }
}
