//! `dgv record`: Record every topic into one MCAP file, or recover a truncated one.

use dgv_recording as recording;

use super::{with_access, Error};
use dgv_ipc::access::{Access, WithService};

use std::path::PathBuf;
use std::time::Duration;

use dgv_core::clock::monotonic_ns;
use dgv_ipc::{
    open_subscriber, ActionIncrements, ActionProposal, Diagnostics, JointState, PerceptionPriors,
    ServiceNames, TaskCommand, Topic,
};
use iceoryx2::prelude::*;

/// The arguments of `dgv record`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output file (.mcap).
    #[arg(long, required_unless_present = "recover")]
    pub out: Option<PathBuf>,
    /// Rewrite a recording that lost its end (killed recorder) as a complete file: every
    /// message up to its last complete chunk, with a summary and index. Records nothing.
    #[arg(long, num_args = 2, value_names = ["IN", "OUT"], conflicts_with_all = ["out", "duration_s", "meta", "meta_file"])]
    pub recover: Vec<PathBuf>,
    /// Stop after this many seconds.
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Episode metadata `key=value` (repeatable).
    #[arg(long)]
    pub meta: Vec<String>,
    /// A JSON object of episode metadata, read when recording stops (the bridge writes
    /// the outcome there). The `--meta` pairs are written at the start, these at the end.
    #[arg(long)]
    pub meta_file: Option<PathBuf>,
}

pub fn exec(
    names: impl Fn() -> Result<ServiceNames, dgv_ipc::NamespaceError>,
    access: &Access,
    args: &Args,
) -> Result<(), Error> {
    match (&args.recover[..], &args.out) {
        ([input, output], _) => recover_recording(input, output),
        (_, Some(out)) => with_access(
            access,
            Record {
                names: &names()?,
                out,
                args,
            },
        ),
        _ => Err("dgv record: --out or --recover IN OUT".into()),
    }
}

struct Record<'a> {
    names: &'a ServiceNames,
    out: &'a std::path::Path,
    args: &'a Args,
}

impl WithService for Record<'_> {
    type Output = Result<(), Error>;

    fn run<S: iceoryx2::service::Service>(self, _: &iceoryx2::config::Config) -> Self::Output {
        let a = self.args;
        record::<S>(
            self.names,
            self.out,
            a.duration_s,
            &a.meta,
            a.meta_file.as_deref(),
        )
    }
}

fn record<S: iceoryx2::service::Service>(
    names: &ServiceNames,
    out: &std::path::Path,
    duration_s: Option<f64>,
    meta: &[String],
    meta_file: Option<&std::path::Path>,
) -> Result<(), Error> {
    use iceoryx2::port::subscriber::Subscriber;
    let stop = dgv_core::signal::termination_flag();
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .config(super::iceoryx2_config())
        .create::<S>()
        .map_err(|e| format!("iceoryx2 node: {e:?}"))?;
    let js: Subscriber<S, JointState, ()> = open_subscriber(&node, &names.joint_state)?;
    let pr: Subscriber<S, PerceptionPriors, ()> = open_subscriber(&node, &names.perception_priors)?;
    let tc: Subscriber<S, TaskCommand, ()> = open_subscriber(&node, &names.task_command)?;
    let ai: Subscriber<S, ActionIncrements, ()> = open_subscriber(&node, &names.action_increments)?;
    let dg: Subscriber<S, Diagnostics, ()> = open_subscriber(&node, &names.diagnostics)?;
    let ap: Subscriber<S, ActionIncrements, ()> = open_subscriber(&node, &names.applied_actions)?;
    let pp: Subscriber<S, ActionProposal, ()> = open_subscriber(&node, &names.action_proposal)?;
    let mut metadata = std::collections::BTreeMap::new();
    for kv in meta {
        let (k, v) = kv
            .split_once('=')
            .ok_or_else(|| format!("--meta `{kv}`: expected key=value"))?;
        metadata.insert(k.to_owned(), v.to_owned());
    }
    let mut recorder = recording::Recorder::create(out, &metadata)?;
    let start = monotonic_ns();
    let mut counts = [0u64; 7];
    macro_rules! drain {
        ($sub:expr, $topic:expr, $i:expr) => {
            while let Some(sample) = $sub.receive().map_err(|e| format!("receive: {e:?}"))? {
                recorder.write($topic, sample.payload(), monotonic_ns())?;
                counts[$i] += 1;
            }
        };
    }
    while !stop.load(std::sync::atomic::Ordering::Relaxed)
        && duration_s.is_none_or(|d| (monotonic_ns() - start) as f64 / 1e9 < d)
    {
        drain!(js, Topic::JointState, 0);
        drain!(pr, Topic::PerceptionPriors, 1);
        drain!(tc, Topic::TaskCommand, 2);
        drain!(ai, Topic::ActionIncrements, 3);
        drain!(dg, Topic::Diagnostics, 4);
        drain!(ap, Topic::AppliedActions, 5);
        drain!(pp, Topic::ActionProposal, 6);
        std::thread::sleep(Duration::from_micros(200));
    }
    let mut metadata = std::collections::BTreeMap::new();
    if let Some(path) = meta_file {
        if let Ok(text) = std::fs::read_to_string(path) {
            let map: std::collections::BTreeMap<String, serde_json::Value> =
                serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
            for (k, v) in map {
                metadata.insert(k, v.as_str().map_or_else(|| v.to_string(), str::to_owned));
            }
        }
    }
    recorder.finish(metadata)?;
    let total: u64 = counts.iter().sum();
    eprintln!("dgv record: {total} messages (joint_state {}, priors {}, task {}, increments {}, diagnostics {}, applied {}, proposals {}) → {}", counts[0], counts[1], counts[2], counts[3], counts[4], counts[5], counts[6], out.display());
    Ok(())
}

fn recover_recording(input: &std::path::Path, output: &std::path::Path) -> Result<(), Error> {
    let rec = recording::Recording::open(input)?;
    rec.write_complete(output)?;
    match rec.truncated {
        Some(t) => eprintln!(
            "dgv record --recover: {}: {t}; written complete → {}",
            input.display(),
            output.display()
        ),
        None => eprintln!(
            "dgv record --recover: {} was complete ({} messages); rewritten → {}",
            input.display(),
            rec.messages.len(),
            output.display()
        ),
    }
    Ok(())
}
