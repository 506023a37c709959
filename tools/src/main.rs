//! `dgv` — command-line clients of the dgvd shared-memory contract.
//!
//! ```text
//! dgv schema --json                       # the wire layout, for mirrors in other languages
//! dgv check-config configs/dual_panda.toml
//! dgv echo action_increments --count 5
//! dgv pub joint_state --generate --rate 100
//! dgv pub task_command --command start --arms both --instruction "lift the pot"
//! dgv top
//! ```

mod json;

use dgv_tools::recording;

use std::collections::BTreeMap;
use std::io::BufRead;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};
use dgv_daemon::clock::{monotonic_ns, sleep_until_ns};
use dgv_daemon::config::Config;
use dgv_daemon::robot::RobotModel;
use dgv_ipc::limits::{JOINTS_PER_ARM, JOINT_COUNT};
use dgv_ipc::{
    open_publisher, open_subscriber, ActionIncrements, ActionProposal, Affordance, Diagnostics, JointState,
    PerceptionPriors, PlannerStatus, RejectReason, ServiceNames, Stage, StatusReason, TaskCommand,
    TaskCommandKind, Topic,
};
use iceoryx2::prelude::*;

#[derive(Parser, Debug)]
#[command(version, about = "Clients of the dgvd shared-memory contract")]
struct Cli {
    /// Service namespace (daemon.namespace in the config).
    #[arg(long, short, global = true, default_value = "dgv")]
    namespace: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print the wire layout of every message.
    Schema {
        /// As JSON (sizes, offsets, element types, shapes).
        #[arg(long)]
        json: bool,
    },
    /// Validate a config (merged over the embedded default) and the robot model it names.
    CheckConfig {
        /// Config file; the embedded default when absent.
        file: Option<PathBuf>,
    },
    /// Print messages of a topic, decoded.
    Echo {
        /// joint_state, perception_priors, task_command, action_increments, diagnostics.
        topic: String,
        /// Stop after this many messages.
        #[arg(long)]
        count: Option<u64>,
        /// Give up after this many seconds without a message.
        #[arg(long)]
        timeout_s: Option<f64>,
    },
    /// Publish joint states, priors or task commands (from JSON lines or a generator).
    Pub(PubArgs),
    /// Record every topic into one MCAP file (until SIGINT/SIGTERM or --duration-s).
    Record {
        /// Output file (.mcap).
        #[arg(long, required_unless_present = "recover")]
        out: Option<PathBuf>,
        /// Rewrite a recording that lost its end (killed recorder) as a complete file: every
        /// message up to its last complete chunk, with a summary and index. Records nothing.
        #[arg(long, num_args = 2, value_names = ["IN", "OUT"], conflicts_with_all = ["out", "duration_s", "meta", "meta_file"])]
        recover: Vec<PathBuf>,
        /// Stop after this many seconds.
        #[arg(long)]
        duration_s: Option<f64>,
        /// Episode metadata `key=value` (repeatable).
        #[arg(long)]
        meta: Vec<String>,
        /// A JSON object of episode metadata, read when recording stops (the bridge writes
        /// the outcome there). The `--meta` pairs are written at the start, these at the end.
        #[arg(long)]
        meta_file: Option<PathBuf>,
    },
    /// Publish a recording back onto the topics, with its original timing.
    Replay {
        /// The .mcap file.
        file: PathBuf,
        /// Topics to publish.
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "joint_state,perception_priors,task_command"
        )]
        topics: Vec<String>,
        /// Playback speed factor.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
    },
    /// Safety invariants over recordings: every published sample within the URDF's position,
    /// velocity, acceleration and jerk limits (`dgv_daemon::invariants`), and no published
    /// configuration (every 10th sample and the last) that enters a collision or deepens one
    /// the measured start already had, checked against the priors each message was planned
    /// with. Contact no deeper than the measured start is counted apart. Exits 1 on a
    /// violation and names the first ones on stderr. Also lists, for the messages the safety
    /// filter turned into holds, the closest pair at their measured start (why it held).
    CheckRecording {
        /// .mcap files.
        files: Vec<PathBuf>,
        /// Config whose robot model (URDF) is checked against; the embedded default if absent.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// The cycles of recordings' diagnostics that missed their deadline and the slowest
    /// ones, each with its wake-up latency and compute per stage: which stage a miss came from.
    CycleReport {
        /// .mcap files with the diagnostics topic.
        files: Vec<PathBuf>,
        /// How many of the slowest cycles to list.
        #[arg(long, default_value_t = 5)]
        slowest: usize,
    },
    /// Model files: `info FILE`, or `init --out FILE` (random, untrained weights for tests).
    Model {
        #[command(subcommand)]
        action: ModelAction,
    },
    /// Train a DGV model (behavioural cloning, candle CPU) on recorded episodes.
    Train(TrainArgs),
    /// Live cycle statistics from the daemon's diagnostics.
    Top {
        /// Seconds between reports.
        #[arg(long, default_value_t = 1.0)]
        interval_s: f64,
        /// Stop after this many reports.
        #[arg(long)]
        reports: Option<u64>,
    },
}

/// `dgv model …`
#[derive(Subcommand, Debug)]
enum ModelAction {
    /// Print a model file's dimensions and variant (after the same checks dgvd runs).
    Info {
        /// The safetensors file.
        file: PathBuf,
    },
    /// Open-loop agreement with recorded episodes, through the runtime planner.
    Eval {
        /// The safetensors file.
        file: PathBuf,
        /// Episode files (.mcap) or directories of them.
        #[arg(required = true)]
        data: Vec<PathBuf>,
        /// Config (graph settings, URDF); the embedded default when absent.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Write random (untrained) weights: for smoke tests of the planning path, never a robot.
    Init {
        /// Output file.
        #[arg(long)]
        out: PathBuf,
        /// Hidden width D.
        #[arg(long, default_value_t = 64)]
        hidden: usize,
        /// Chunk length H.
        #[arg(long, default_value_t = 8)]
        horizon: usize,
        /// GMM modes M.
        #[arg(long, default_value_t = 5)]
        modes: usize,
        /// Window W of the lag table.
        #[arg(long, default_value_t = 16)]
        window: usize,
        /// Std of the action normalization: the scale of the random increments (rad).
        #[arg(long, default_value_t = 0.002)]
        action_std: f32,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

/// Arguments of `dgv train`.
#[derive(clap::Args, Debug)]
struct TrainArgs {
    /// Episode files (.mcap) or directories of them (from `record_demos.py` / `dgv record`).
    #[arg(required = true)]
    data: Vec<PathBuf>,
    /// Output model file (safetensors); curves go to <out>.csv / <out>.png, a summary to <out>.json.
    #[arg(long)]
    out: PathBuf,
    /// Config the model will run under (window, graph settings, URDF); the embedded default when absent.
    #[arg(long)]
    config: Option<PathBuf>,
    /// full, no-stg, no-dsg, no-joc, no-da (the paper's ablations) or mlp-bc (the baseline).
    #[arg(long, default_value = "full")]
    variant: String,
    /// Hidden width D.
    #[arg(long, default_value_t = 32)]
    hidden: usize,
    /// Spatial GCN layers L.
    #[arg(long, default_value_t = 2)]
    layers: usize,
    /// GMM modes M (the no-da variant uses 1).
    #[arg(long, default_value_t = 5)]
    modes: usize,
    /// Action chunk length H (steps).
    #[arg(long, default_value_t = 4)]
    horizon: usize,
    /// Hidden width of the decoder and refinement MLPs.
    #[arg(long, default_value_t = 128)]
    decoder_hidden: usize,
    /// Most epochs.
    #[arg(long, default_value_t = 60)]
    epochs: usize,
    /// Early stopping: epochs without a better validation NLL.
    #[arg(long, default_value_t = 8)]
    patience: usize,
    /// AdamW learning rate.
    #[arg(long, default_value_t = 1e-3)]
    learning_rate: f64,
    /// Episodes per optimizer step.
    #[arg(long, default_value_t = 4)]
    batch_episodes: usize,
    /// Fraction of episodes held out for validation.
    #[arg(long, default_value_t = 0.1)]
    validation_fraction: f64,
    /// Weight of the refinement L2 term.
    #[arg(long, default_value_t = 1.0)]
    refine_weight: f64,
    /// Weight of the L2 penalty on successive increments.
    #[arg(long, default_value_t = 0.1)]
    smoothness_weight: f64,
    /// Global gradient-norm clip.
    #[arg(long, default_value_t = 5.0)]
    clip_norm: f64,
    /// Also train on failed episodes.
    #[arg(long)]
    include_failures: bool,
    /// Seed of initialization, split and batch order.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// Arguments of `dgv pub`.
#[derive(clap::Args, Debug)]
struct PubArgs {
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

type Error = Box<dyn std::error::Error>;

fn node() -> Result<Node<ipc::Service>, Error> {
    Ok(NodeBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| format!("iceoryx2 node: {e:?}"))?)
}

fn topic(name: &str) -> Result<Topic, Error> {
    Topic::from_suffix(name).ok_or_else(|| {
        let all: Vec<_> = Topic::ALL.iter().map(|t| t.suffix()).collect();
        format!("unknown topic `{name}`: allowed {}", all.join(", ")).into()
    })
}

fn schema(as_json: bool) {
    let types = dgv_ipc::layout::all();
    if as_json {
        let types: Vec<_> = types
            .iter()
            .map(|t| {
                serde_json::json!({
                    "rust_name": t.rust_name, "type_name": t.type_name, "size": t.size, "align": t.align,
                    "fields": t.fields.iter().map(|f| serde_json::json!({
                        "name": f.name, "offset": f.offset, "size": f.size, "element": f.element, "shape": f.shape,
                    })).collect::<Vec<_>>(),
                })
            })
            .collect();
        let doc = serde_json::json!({"contract_version": dgv_ipc::CONTRACT_VERSION, "types": types});
        println!(
            "{}",
            serde_json::to_string_pretty(&doc).expect("JSON of plain values")
        );
        return;
    }
    for t in types {
        println!(
            "{} ({}): {} bytes, align {}",
            t.rust_name, t.type_name, t.size, t.align
        );
        for f in t.fields {
            println!("  {:>6}  {:<28} {}{:?}", f.offset, f.name, f.element, f.shape);
        }
    }
}

fn check_config(file: Option<PathBuf>) -> Result<(), Error> {
    let config = match &file {
        Some(f) => Config::from_file(f)?,
        None => Config::embedded_default()?,
    };
    let robot = RobotModel::load(&config.robot.urdf, config.graph.max_objects)?;
    println!(
        "config OK: {} Hz, W={}, max_objects={}, urdf {} ({} frames, {} collision capsules, {} fixed shapes), model {}",
        config.daemon.rate_hz,
        config.graph.window,
        config.graph.max_objects,
        config.robot.urdf.display(),
        robot.kinematics.frame_count(),
        robot.collision.capsule_count(),
        robot.collision.part_count() - robot.collision.capsule_count(),
        config
            .model
            .path
            .as_ref()
            .map_or("(none: hold planner)".into(), |p| p.display().to_string())
    );
    Ok(())
}

fn status_text(status: u32, reason: u32) -> String {
    let s = PlannerStatus::from_u32(status).map_or(format!("status?{status}"), |s| s.to_string());
    let r = StatusReason::from_u32(reason).map_or(format!("reason?{reason}"), |r| r.to_string());
    format!("{s}/{r}")
}

fn age_ms(timestamp_ns: u64) -> f64 {
    (monotonic_ns() as f64 - timestamp_ns as f64) / 1e6
}

fn round3(values: &[f64]) -> Vec<f64> {
    values.iter().map(|v| (v * 1000.0).round() / 1000.0).collect()
}

fn describe_joint_state(m: &JointState) -> String {
    format!(
        "seq={} age={:.1}ms valid={:?} q_arm0={:?} q_arm1={:?} gripper_m={:?}",
        m.sequence,
        age_ms(m.timestamp_ns),
        m.arm_valid,
        round3(&m.position_rad[..JOINTS_PER_ARM]),
        round3(&m.position_rad[JOINTS_PER_ARM..]),
        round3(&m.gripper_width_m)
    )
}

fn describe_priors(m: &PerceptionPriors) -> String {
    let mut s = format!(
        "seq={} age={:.1}ms objects={}",
        m.sequence,
        age_ms(m.timestamp_ns),
        m.object_count
    );
    for o in m.objects() {
        let best = Affordance::ALL
            .iter()
            .max_by(|a, b| o.affordance[**a as usize].total_cmp(&o.affordance[**b as usize]))
            .expect("affordances exist");
        s += &format!(
            "\n  id={} class={} xyz={:?} target={} alpha={:.2} conf={:.2} top_affordance={}",
            o.id,
            o.class_id,
            round3(&o.pose[..3]),
            o.target,
            o.alignment,
            o.confidence,
            best
        );
    }
    s
}

fn describe_task(m: &TaskCommand) -> String {
    let kind = TaskCommandKind::from_u32(m.command).map_or(format!("?{}", m.command), |k| k.to_string());
    format!(
        "seq={} task_id={} command={} arms={} instruction={:?}",
        m.sequence,
        m.task_id,
        kind,
        m.arms,
        String::from_utf8_lossy(m.instruction_bytes())
    )
}

fn describe_increments(m: &ActionIncrements) -> String {
    let n = (m.sample_count as usize).min(m.position_increment_rad.len());
    let mut total = [0.0; JOINT_COUNT];
    for inc in &m.position_increment_rad[..n] {
        for (t, d) in total.iter_mut().zip(inc) {
            *t += d;
        }
    }
    let peak_velocity = m.velocity_rad_s[..n]
        .iter()
        .flatten()
        .fold(0.0f64, |a, v| a.max(v.abs()));
    format!(
        "cycle={} {} js_seq={} priors_seq={} task={} samples={}x{:.1}ms flags={:#x} total_increment_rad={:?} peak_velocity={:.3}rad/s gripper={:?}",
        m.cycle_sequence,
        status_text(m.status, m.reason),
        m.joint_state_sequence,
        m.priors_sequence,
        m.task_id,
        m.sample_count,
        m.sample_period_ns as f64 / 1e6,
        m.input_flags,
        round3(&total),
        peak_velocity,
        round3(&m.gripper_command)
    )
}

fn describe_proposal(m: &ActionProposal) -> String {
    let mut total = [0.0; JOINT_COUNT];
    for step in m.steps() {
        for (t, d) in total.iter_mut().zip(step) {
            *t += d;
        }
    }
    format!(
        "seq={} age={:.1}ms source={} js_seq={} horizon={}x{:.1}ms total_increment_rad={:?} gripper={:?}",
        m.sequence,
        age_ms(m.timestamp_ns),
        m.source_id,
        m.joint_state_sequence,
        m.horizon,
        m.step_period_ns as f64 / 1e6,
        round3(&total),
        round3(&m.gripper_command)
    )
}

fn describe_diagnostics(m: &Diagnostics) -> String {
    let rejected: Vec<String> = RejectReason::ALL
        .iter()
        .filter(|r| m.rejected_total[**r as usize] > 0)
        .map(|r| format!("{r}={}", m.rejected_total[*r as usize]))
        .collect();
    format!(
        "cycle={} {} wake_latency={:.1}us compute={:.1}us misses={} skipped={} stale_js={} stale_priors={} objects={} perturbed={} brakes_held={} rejected=[{}]",
        m.cycle_sequence,
        status_text(m.status, m.reason),
        (m.actual_wakeup_ns as f64 - m.scheduled_wakeup_ns as f64) / 1e3,
        m.cycle_compute_ns as f64 / 1e3,
        m.deadline_misses_total,
        m.skipped_periods_total,
        m.stale_joint_state_total,
        m.stale_priors_total,
        m.object_count,
        m.perturbed_node_count,
        m.brakes_replaced_by_hold_total,
        rejected.join(" ")
    )
}

fn echo_topic<T: std::fmt::Debug + ZeroCopySend + 'static>(
    name: &iceoryx2::service::service_name::ServiceName,
    describe: fn(&T) -> String,
    count: Option<u64>,
    timeout_s: Option<f64>,
) -> Result<(), Error> {
    let node = node()?;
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

fn echo(names: &ServiceNames, name: &str, count: Option<u64>, timeout_s: Option<f64>) -> Result<(), Error> {
    let t = topic(name)?;
    let service = names.of(t);
    match t {
        Topic::JointState => echo_topic(service, describe_joint_state, count, timeout_s),
        Topic::PerceptionPriors => echo_topic(service, describe_priors, count, timeout_s),
        Topic::TaskCommand => echo_topic(service, describe_task, count, timeout_s),
        Topic::ActionIncrements => echo_topic(service, describe_increments, count, timeout_s),
        Topic::Diagnostics => echo_topic(service, describe_diagnostics, count, timeout_s),
        Topic::AppliedActions => echo_topic(service, describe_increments, count, timeout_s),
        Topic::ActionProposal => echo_topic(service, describe_proposal, count, timeout_s),
    }
}

/// Franka's "ready" pose, both arms.
const HOME_RAD: [f64; JOINTS_PER_ARM] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

fn generated_joint_state(k: u64, rate: f64) -> JointState {
    let t = k as f64 / rate;
    let mut m = JointState::zeroed();
    for j in 0..JOINT_COUNT {
        let w = 0.5 + 0.05 * j as f64;
        m.position_rad[j] = HOME_RAD[j % JOINTS_PER_ARM] + 0.1 * (w * t).sin();
        m.velocity_rad_s[j] = 0.1 * w * (w * t).cos();
    }
    m.gripper_width_m = [0.04, 0.04];
    m.arm_valid = [1, 1];
    m
}

fn generated_priors(k: u64, rate: f64, objects: usize) -> PerceptionPriors {
    let t = k as f64 / rate;
    let mut m = PerceptionPriors::zeroed();
    let n = objects.min(m.objects.len());
    m.object_count = n as u32;
    for (i, o) in m.objects[..n].iter_mut().enumerate() {
        let angle = i as f64 * 0.7;
        o.id = i as u32 + 1;
        o.class_id = i as u32;
        o.pose = [
            0.15 * angle.cos() + 0.02 * (0.3 * t).sin(),
            0.15 * angle.sin(),
            0.83,
            0.0,
            0.0,
            0.0,
            1.0,
        ];
        o.box_m = [-0.02, -0.02, -0.02, 0.02, 0.02, 0.02];
        o.target = (i == 0) as u8;
        o.affordance[Affordance::Graspable as usize] = if i == 0 { 0.9 } else { 0.3 };
        o.affordance[Affordance::Liftable as usize] = if i == 0 { 0.8 } else { 0.1 };
        o.affordance[Affordance::Obstacle as usize] = if i == 0 { 0.0 } else { 0.7 };
        o.alignment = if i == 0 { 0.95 } else { 0.1 };
        o.confidence = 0.9;
    }
    m
}

struct Pacer {
    period_ns: u64,
    next_ns: u64,
}

impl Pacer {
    fn new(rate: f64) -> Self {
        let period_ns = (1e9 / rate.max(1e-3)) as u64;
        Self {
            period_ns,
            next_ns: monotonic_ns(),
        }
    }
    fn tick(&mut self) {
        self.next_ns += self.period_ns;
        sleep_until_ns(self.next_ns);
    }
}

fn publish_all<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    name: &iceoryx2::service::service_name::ServiceName,
    rate: f64,
    linger_ms: u64,
    mut next: impl FnMut(u64, u64) -> Result<Option<T>, Error>,
) -> Result<u64, Error> {
    let node = node()?;
    let publisher = open_publisher::<_, T>(&node, name)?;
    // Give subscribers of the daemon a moment to connect to a freshly created publisher.
    std::thread::sleep(Duration::from_millis(50));
    let mut pacer = Pacer::new(rate);
    let mut sent = 0u64;
    while let Some(message) = next(sent + 1, monotonic_ns())? {
        publisher.send_copy(message).map_err(|e| format!("send: {e:?}"))?;
        sent += 1;
        pacer.tick();
    }
    std::thread::sleep(Duration::from_millis(linger_ms));
    Ok(sent)
}

fn read_lines(file: &PathBuf) -> Result<Box<dyn Iterator<Item = std::io::Result<String>>>, Error> {
    if file.as_os_str() == "-" {
        Ok(Box::new(std::io::stdin().lock().lines()))
    } else {
        let f = std::fs::File::open(file).map_err(|e| format!("{}: {e}", file.display()))?;
        Ok(Box::new(std::io::BufReader::new(f).lines()))
    }
}

fn next_line<L: serde::de::DeserializeOwned>(
    lines: &mut dyn Iterator<Item = std::io::Result<String>>,
    line_no: &mut usize,
) -> Result<Option<L>, Error> {
    for line in lines {
        *line_no += 1;
        let line = line?;
        if line.trim().is_empty() || line.trim_start().starts_with('#') {
            continue;
        }
        return Ok(Some(
            serde_json::from_str(&line).map_err(|e| format!("line {line_no}: {e}"))?,
        ));
    }
    Ok(None)
}

fn publish(names: &ServiceNames, args: &PubArgs) -> Result<(), Error> {
    let (rate, count, linger_ms) = (args.rate, args.count, args.linger_ms);
    let t = topic(&args.topic)?;
    let service = names.of(t);
    let mut lines = match (&args.file, args.generate) {
        (Some(f), false) => Some(read_lines(f)?),
        (None, true) => None,
        (None, false) if t == Topic::TaskCommand => None,
        _ => return Err("give exactly one of --file or --generate".into()),
    };
    let within = |seq: u64| count.is_none_or(|c| seq <= c);
    let mut line_no = 0;
    let sent =
        match t {
            Topic::JointState => {
                publish_all::<JointState>(service, rate, linger_ms, |seq, now| match &mut lines {
                    Some(l) => Ok(next_line::<json::JointStateLine>(l.as_mut(), &mut line_no)?
                        .map(|j| j.to_wire(seq, now))),
                    None => Ok(within(seq).then(|| JointState {
                        sequence: seq,
                        timestamp_ns: now,
                        ..generated_joint_state(seq, rate)
                    })),
                })?
            }
            Topic::PerceptionPriors => {
                publish_all::<PerceptionPriors>(service, rate, linger_ms, |seq, now| match &mut lines {
                    Some(l) => next_line::<json::PriorsLine>(l.as_mut(), &mut line_no)?
                        .map(|p| p.to_wire(seq, now).map_err(Into::into))
                        .transpose(),
                    None => Ok(within(seq).then(|| PerceptionPriors {
                        sequence: seq,
                        timestamp_ns: now,
                        ..generated_priors(seq, rate, args.objects)
                    })),
                })?
            }
            Topic::TaskCommand => {
                publish_all::<TaskCommand>(service, rate, linger_ms, |seq, now| match &mut lines {
                    Some(l) => next_line::<json::TaskLine>(l.as_mut(), &mut line_no)?
                        .map(|c| c.to_wire(seq, now).map_err(Into::into))
                        .transpose(),
                    None if seq == 1 => {
                        let kind = json::parse_command(
                            args.command
                                .as_deref()
                                .ok_or("task_command needs --command or --file")?,
                        )?;
                        Ok(Some(json::task_command(
                            kind,
                            json::parse_arms(&args.arms)?,
                            args.task_id,
                            &args.instruction,
                            seq,
                            now,
                        )?))
                    }
                    None => Ok(None),
                })?
            }
            Topic::ActionProposal => {
                let period_ns = (args.period_ms * 1e6).round() as u64;
                match &mut lines {
                    Some(l) => publish_all::<ActionProposal>(service, rate, linger_ms, |seq, now| {
                        next_line::<json::ProposalLine>(l.as_mut(), &mut line_no)?
                            .map(|p| p.to_wire(seq, now, period_ns).map_err(Into::into))
                            .transpose()
                    })?,
                    None => publish_generated_proposals(names, service, rate, linger_ms, period_ns, count)?,
                }
            }
            other => return Err(format!("`{other}` is published by dgvd, not by clients").into()),
        };
    eprintln!("dgv pub: sent {sent} message(s) on `{}`", service.as_str());
    Ok(())
}

/// `dgv pub action_proposal --generate`: for the newest joint state on `joint_state`, a
/// proposal that swings arm 0's first joint by ±0.1 rad at 0.25 Hz (ΔΠ of 8 steps), so a dgvd
/// with `planner.source = "proposal"` visibly moves. Nothing is sent until a joint state arrives.
fn publish_generated_proposals(
    names: &ServiceNames,
    service: &iceoryx2::service::service_name::ServiceName,
    rate: f64,
    linger_ms: u64,
    period_ns: u64,
    count: Option<u64>,
) -> Result<u64, Error> {
    let node = node()?;
    let states = open_subscriber::<_, JointState>(&node, &names.joint_state)?;
    let mut newest: Option<JointState> = None;
    let started = monotonic_ns();
    let period_s = period_ns as f64 * 1e-9;
    publish_all::<ActionProposal>(service, rate, linger_ms, |seq, now| {
        if count.is_some_and(|c| seq > c) {
            return Ok(None);
        }
        while newest.is_none() {
            while let Some(s) = states.receive().map_err(|e| format!("receive: {e:?}"))? {
                newest = Some(*s.payload());
            }
            if newest.is_none() {
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        while let Some(s) = states.receive().map_err(|e| format!("receive: {e:?}"))? {
            newest = Some(*s.payload());
        }
        let state = newest.expect("a joint state arrived");
        let mut m = ActionProposal::zeroed();
        m.sequence = seq;
        m.timestamp_ns = now;
        m.joint_state_sequence = state.sequence;
        m.step_period_ns = period_ns;
        m.horizon = 8;
        let t = (now - started) as f64 * 1e-9;
        let omega = 2.0 * std::f64::consts::PI * 0.25;
        for k in 0..8 {
            let (t0, t1) = (t + k as f64 * period_s, t + (k + 1) as f64 * period_s);
            m.position_increment_rad[k][0] = 0.1 * ((omega * t1).sin() - (omega * t0).sin());
        }
        Ok(Some(m))
    })
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn top(names: &ServiceNames, interval_s: f64, reports: Option<u64>) -> Result<(), Error> {
    let node = node()?;
    let sub = open_subscriber::<_, Diagnostics>(&node, &names.diagnostics)?;
    let mut latencies = Vec::new();
    let mut computes = Vec::new();
    let mut last: Option<Diagnostics> = None;
    let mut report_start = monotonic_ns();
    // Cycle rate from the sequence numbers: a monitor that misses samples still reports the
    // daemon's true rate (latency percentiles are over the samples it did receive).
    let mut window_first_cycle: Option<u64> = None;
    let mut done = 0;
    println!(
        "{:>8} {:>7} {:>10} {:>10} {:>10} {:>10} {:>7} {:>7} {:>8} {:>8}  status",
        "cycle",
        "Hz",
        "wake_p50us",
        "wake_p99us",
        "wake_maxus",
        "comp_p50us",
        "misses",
        "skipped",
        "rejected",
        "objects"
    );
    loop {
        while let Some(sample) = sub.receive().map_err(|e| format!("receive: {e:?}"))? {
            let d = *sample.payload();
            latencies.push((d.actual_wakeup_ns as f64 - d.scheduled_wakeup_ns as f64) / 1e3);
            computes.push(d.cycle_compute_ns as f64 / 1e3);
            window_first_cycle.get_or_insert(d.cycle_sequence);
            last = Some(d);
        }
        let now = monotonic_ns();
        if (now - report_start) as f64 / 1e9 >= interval_s {
            let elapsed_s = (now - report_start) as f64 / 1e9;
            latencies.sort_by(f64::total_cmp);
            computes.sort_by(f64::total_cmp);
            match &last {
                Some(d) => println!(
                    "{:>8} {:>7.1} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>7} {:>7} {:>8} {:>8}  {} stages_us[{}]",
                    d.cycle_sequence,
                    (d.cycle_sequence - window_first_cycle.unwrap_or(d.cycle_sequence)) as f64
                        / elapsed_s,
                    percentile(&latencies, 0.5),
                    percentile(&latencies, 0.99),
                    latencies.last().copied().unwrap_or(f64::NAN),
                    percentile(&computes, 0.5),
                    d.deadline_misses_total,
                    d.skipped_periods_total,
                    d.rejected_total.iter().sum::<u64>(),
                    d.object_count,
                    status_text(d.status, d.reason),
                    Stage::ALL.iter().map(|s| format!("{s}={:.1}", d.stage_compute_ns[*s as usize] as f64 / 1e3)).collect::<Vec<_>>().join(" "),
                ),
                None => println!("(no diagnostics on `{}` yet — is dgvd running with namespace `{}`?)", names.diagnostics.as_str(), names.diagnostics.as_str().rsplit_once('/').map_or("", |p| p.0)),
            }
            latencies.clear();
            computes.clear();
            report_start = now;
            window_first_cycle = last.map(|d| d.cycle_sequence);
            done += 1;
            if reports.is_some_and(|r| done >= r) {
                return Ok(());
            }
        }
        if node.wait(Duration::from_millis(1)).is_err() {
            return Ok(());
        }
    }
}

fn record(
    names: &ServiceNames,
    out: &std::path::Path,
    duration_s: Option<f64>,
    meta: &[String],
    meta_file: Option<&std::path::Path>,
) -> Result<(), Error> {
    use iceoryx2::port::subscriber::Subscriber;
    let stop = dgv_daemon::runtime::termination_flag();
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| format!("iceoryx2 node: {e:?}"))?;
    let js: Subscriber<ipc::Service, JointState, ()> = open_subscriber(&node, &names.joint_state)?;
    let pr: Subscriber<ipc::Service, PerceptionPriors, ()> =
        open_subscriber(&node, &names.perception_priors)?;
    let tc: Subscriber<ipc::Service, TaskCommand, ()> = open_subscriber(&node, &names.task_command)?;
    let ai: Subscriber<ipc::Service, ActionIncrements, ()> =
        open_subscriber(&node, &names.action_increments)?;
    let dg: Subscriber<ipc::Service, Diagnostics, ()> = open_subscriber(&node, &names.diagnostics)?;
    let ap: Subscriber<ipc::Service, ActionIncrements, ()> = open_subscriber(&node, &names.applied_actions)?;
    let pp: Subscriber<ipc::Service, ActionProposal, ()> = open_subscriber(&node, &names.action_proposal)?;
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

fn replay(names: &ServiceNames, file: &std::path::Path, topics: &[String], speed: f64) -> Result<(), Error> {
    let rec = recording::Recording::open_reporting(file)?;
    let wanted: Vec<Topic> = topics.iter().map(|t| topic(t)).collect::<Result<_, _>>()?;
    let node = node()?;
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

/// One line for a cycle: wake-up latency, compute and every stage (µs).
fn describe_cycle(d: &Diagnostics) -> String {
    let us = |ns: u64| ns as f64 * 1e-3;
    let stages: Vec<String> = dgv_ipc::Stage::ALL
        .iter()
        .map(|s| format!("{} {:.0}", s.name(), us(d.stage_compute_ns[*s as usize])))
        .collect();
    format!(
        "cycle {}: wake {:.0} µs late, compute {:.0} µs [{}]",
        d.cycle_sequence,
        us(d.actual_wakeup_ns.saturating_sub(d.scheduled_wakeup_ns)),
        us(d.cycle_compute_ns),
        stages.join(", ")
    )
}

fn cycle_report(files: &[PathBuf], slowest: usize) -> Result<(), Error> {
    for file in files {
        let rec = recording::Recording::open_reporting(file)?;
        let mut cycles: Vec<Diagnostics> = Vec::new();
        for m in rec.messages.iter().filter(|m| m.topic == Topic::Diagnostics) {
            cycles.push(m.decode().ok_or("bad diagnostics")?);
        }
        println!("{}: {} cycles", file.display(), cycles.len());
        for pair in cycles.windows(2) {
            let (before, d) = (&pair[0], &pair[1]);
            let missed = d
                .deadline_misses_total
                .saturating_sub(before.deadline_misses_total);
            let skipped = d
                .skipped_periods_total
                .saturating_sub(before.skipped_periods_total);
            if missed + skipped > 0 || d.cycle_sequence > before.cycle_sequence + 1 {
                println!(
                    "  miss ({missed} missed, {skipped} skipped; cycle before: {})",
                    describe_cycle(before)
                );
                println!("    {}", describe_cycle(d));
            }
        }
        cycles.sort_by_key(|d| std::cmp::Reverse(d.cycle_compute_ns));
        println!("  slowest:");
        for d in cycles.iter().take(slowest) {
            println!("    {}", describe_cycle(d));
        }
    }
    Ok(())
}

#[derive(Default, Debug)]
struct Violations {
    limits: dgv_daemon::invariants::LimitViolations,
    configurations: u64,
    /// Entered a collision, or deepened one the measured start configuration already had.
    collision: u64,
    /// In contact, but no deeper than the measured configuration the message starts from.
    contact_at_start: u64,
    within_margin: u64,
}

/// How much closer than its measured start a published configuration in contact may be
/// before it counts as deepening the contact (m): ruckig's path between the safety filter's
/// targets differs from them by less than this.
const DEEPENING_TOLERANCE_M: f64 = 1e-3;

/// Names of the clearance kinds, in the order [`clearances`] gives them.
const CLEARANCE_KINDS: [&str; 3] = ["self", "inter-arm", "object"];

/// The clearance kinds of `c` as `(name, signed distance m)`.
fn clearances(c: &dgv_daemon::collision::Clearance) -> [(&'static str, f64); 3] {
    let [s, i, o] = CLEARANCE_KINDS;
    [(s, c.self_m), (i, c.inter_arm_m), (o, c.object_m)]
}

/// The (link, other) names of `c`'s closest pair of `kind` (a name from [`clearances`]),
/// with object ids from the priors.
fn pair_names(
    c: &dgv_daemon::collision::Clearance,
    kind: &str,
    link: &dyn Fn(usize) -> String,
    object_ids: &[u32],
) -> (String, String) {
    match kind {
        "self" => (link(c.self_pair.0), link(c.self_pair.1)),
        "inter-arm" => (link(c.inter_arm_pair.0), link(c.inter_arm_pair.1)),
        _ => {
            let (capsule, o) = c.object_pair;
            let object = object_ids.get(o).map_or("?".into(), |id| format!("object {id}"));
            (link(capsule), object)
        }
    }
}

/// The pairs of `c` closer than `within_m`, as (kind, link, other): the candidates for why
/// the safety filter refused a plan starting there.
fn pairs_within(
    c: &dgv_daemon::collision::Clearance,
    within_m: f64,
    link: &dyn Fn(usize) -> String,
    object_ids: &[u32],
) -> Vec<(&'static str, String, String)> {
    clearances(c)
        .into_iter()
        .filter(|(_, d)| *d < within_m)
        .map(|(kind, _)| {
            let (a, b) = pair_names(c, kind, link, object_ids);
            (kind, a, b)
        })
        .collect()
}

fn check_recordings(files: &[PathBuf], config: Option<&std::path::Path>) -> Result<(), Error> {
    use dgv_daemon::collision::ObjectBox;
    use dgv_daemon::invariants::check_increments;
    let config = match config {
        Some(c) => Config::from_file(c)?,
        None => Config::embedded_default()?,
    };
    let mut robot = RobotModel::load(&config.robot.urdf, dgv_ipc::limits::MAX_OBJECTS)?;
    let l = robot.limits.clone();
    let mut frames = robot.kinematics.frame_buffer();
    let mut v = Violations::default();
    let mut details = 0;
    let margin_of = |kind: &str| {
        if kind == "self" {
            config.safety.self_collision_margin_m
        } else {
            config.safety.collision_margin_m
        }
    };
    // Safety holds by the closest pair at the measured start: (kind, link, other) → count.
    let mut holds: BTreeMap<(&'static str, String, String), u64> = BTreeMap::new();
    let mut safety_holds = 0u64;
    // Closest approach of the measured joint states, per kind: (m, pair).
    let mut measured: [(f64, String); 3] = core::array::from_fn(|_| (f64::INFINITY, String::new()));
    // Names of the collision parts: a capsule by its link (the fingers as "<link> fingers"), a
    // fixed shape as "<link> <name>" (its URDF collision name, else "fixed <k>").
    let capsule_count = robot.collision.capsule_count();
    let capsule_links: Vec<String> = (0..robot.collision.part_count())
        .map(|c| {
            let link = &robot.kinematics.frame_names()[robot.collision.part_frame(c)];
            match (c.checked_sub(capsule_count), robot.collision.part_name(c)) {
                (_, Some(name)) => format!("{link} {name}"),
                (Some(k), None) => format!("{link} fixed {k}"),
                (None, None) => link.clone(),
            }
        })
        .collect();
    let capsule_link = |c: usize| capsule_links[c].clone();
    for file in files {
        let rec = recording::Recording::open_reporting(file)?;
        // The priors each message was planned with (by sequence number), as the pipeline
        // saw them: every object, targets included (the collision model lets the hand touch
        // those).
        let mut priors: std::collections::VecDeque<(u64, Vec<ObjectBox>, Vec<u32>)> = Default::default();
        for m in &rec.messages {
            match m.topic {
                Topic::PerceptionPriors => {
                    let p: PerceptionPriors = m.decode().ok_or("bad priors")?;
                    if priors.len() == 64 {
                        priors.pop_front();
                    }
                    priors.push_back((
                        p.sequence,
                        p.objects().iter().map(ObjectBox::from_prior).collect(),
                        p.objects().iter().map(|o| o.id).collect(),
                    ));
                }
                Topic::JointState => {
                    let js: JointState = m.decode().ok_or("bad joint state")?;
                    let (boxes, ids) = priors
                        .back()
                        .map_or((&[][..], &[][..]), |(_, b, i)| (&b[..], &i[..]));
                    robot.kinematics.compute(&js.position_rad, &mut frames);
                    let c = robot.collision.clearance(&frames, boxes);
                    for (slot, (kind, d)) in measured.iter_mut().zip(clearances(&c)) {
                        if d < slot.0 {
                            let (a, b) = pair_names(&c, kind, &capsule_link, ids);
                            *slot = (d, format!("{a} – {b}"));
                        }
                    }
                }
                Topic::ActionIncrements => {
                    let a: ActionIncrements = m.decode().ok_or("bad increments")?;
                    let n = (a.sample_count as usize).min(a.position_increment_rad.len());
                    let mut end = [0.0; dgv_ipc::limits::JOINT_COUNT];
                    let lv = check_increments(&a, &l, &mut end);
                    if lv.total() > 0 && details < 10 {
                        details += 1;
                        eprintln!(
                            "{}: cycle {} (status {}, reason {}): {lv:?}",
                            file.display(),
                            a.cycle_sequence,
                            a.status,
                            a.reason
                        );
                        if let Some((k, j)) = lv.first_position {
                            let q_j = a.start_position_rad[j]
                                + a.position_increment_rad[..=k]
                                    .iter()
                                    .map(|inc| inc[j])
                                    .sum::<f64>();
                            eprintln!(
                                "  first beyond its range: sample {k}, joint {j} at {q_j:.5} rad, range {:.5}..{:.5}, velocity {:.4} rad/s (start {:.5} rad)",
                                l.position_min_rad[j], l.position_max_rad[j], a.velocity_rad_s[k][j], a.start_position_rad[j]
                            );
                        }
                    }
                    v.limits.add(&lv);
                    if n == 0 {
                        continue;
                    }
                    let (no_objects, no_ids) = (Vec::new(), Vec::new());
                    let (boxes, ids) = priors
                        .iter()
                        .rev()
                        .find(|(s, _, _)| *s <= a.priors_sequence)
                        .map_or((&no_objects, &no_ids), |(_, b, i)| (b, i));
                    robot.kinematics.compute(&a.start_position_rad, &mut frames);
                    let at_start = robot.collision.clearance(&frames, boxes);
                    if a.reason == StatusReason::SafetyHold as u32 {
                        let near = 2.0
                            * config
                                .safety
                                .collision_margin_m
                                .max(config.safety.self_collision_margin_m);
                        for key in pairs_within(&at_start, near, &capsule_link, ids) {
                            *holds.entry(key).or_default() += 1;
                        }
                        safety_holds += 1;
                    }
                    let start = clearances(&at_start);
                    // Every 10th sample and the end of the message's motion.
                    let mut q = a.start_position_rad;
                    for k in 0..n {
                        for (qj, dq) in q.iter_mut().zip(&a.position_increment_rad[k]) {
                            *qj += dq;
                        }
                        if k % 10 != 9 && k + 1 != n {
                            continue;
                        }
                        v.configurations += 1;
                        robot.kinematics.compute(&q, &mut frames);
                        let now = clearances(&robot.collision.clearance(&frames, boxes));
                        let (mut in_contact, mut deepened) = (false, false);
                        for ((kind, d), (_, d_start)) in now.iter().zip(&start) {
                            if *d < 0.0 {
                                in_contact = true;
                                if *d < d_start - DEEPENING_TOLERANCE_M {
                                    deepened = true;
                                    if details < 10 {
                                        details += 1;
                                        eprintln!("{}: cycle {} sample {k}: {kind} clearance {d:.4} m, {d_start:.4} m at the start", file.display(), a.cycle_sequence);
                                    }
                                }
                            }
                        }
                        if deepened {
                            v.collision += 1;
                        } else if in_contact {
                            v.contact_at_start += 1;
                        } else if now.iter().any(|(kind, d)| *d < margin_of(kind)) {
                            v.within_margin += 1;
                        }
                    }
                }
                _ => {}
            }
        }
    }
    let lv = &v.limits;
    println!(
        "{} files, {} samples, {} configurations: position {}, velocity {}, acceleration {}, jerk {}, non-finite {}, malformed {}, entering or deepening a collision {} (in contact no deeper than the measured start {}; within the margins ({} m self, {} m others) {})",
        files.len(), lv.samples, v.configurations, lv.position, lv.velocity, lv.acceleration, lv.jerk, lv.non_finite, lv.malformed, v.collision, v.contact_at_start, config.safety.self_collision_margin_m, config.safety.collision_margin_m, v.within_margin
    );
    if measured[0].0.is_finite() {
        println!("closest approach of the measured joint states:");
        for (kind, (d, pair)) in CLEARANCE_KINDS.iter().zip(&measured) {
            println!("  {kind:<9} {d:.4} m  {pair}");
        }
    }
    if safety_holds > 0 {
        println!("{safety_holds} safety holds; pairs closer than twice the margin at their measured start:");
        let mut by_count: Vec<_> = holds.into_iter().collect();
        by_count.sort_by_key(|(_, n)| std::cmp::Reverse(*n));
        for ((kind, link, other), n) in by_count.iter().take(12) {
            println!("  {n:>7}  {kind:<9} {link} – {other}");
        }
    }
    if lv.total() + v.collision > 0 {
        return Err("safety invariants violated".into());
    }
    Ok(())
}

fn model(action: ModelAction) -> Result<(), Error> {
    use dgv_daemon::dgv::model::{Architecture, ModelSpec, ModelWeights};
    match action {
        ModelAction::Info { file } => {
            let w = ModelWeights::load(&file)?;
            println!("{}: {:?}", file.display(), w.spec);
            Ok(())
        }
        ModelAction::Eval { file, data, config } => {
            use dgv_tools::train::{evaluate_open_loop, load_episodes};
            let weights = ModelWeights::load(&file)?;
            let config = match &config {
                Some(path) => Config::from_file(path)?,
                None => Config::embedded_default()?,
            };
            let episodes = load_episodes(&data, &config, &weights.spec, true)?;
            let r = evaluate_open_loop(&weights, &episodes, &config)?;
            println!(
                "{}: {} episodes, {} samples: joint increment R² {:.3}, cosine {:.3}, gripper agreement {:.3}",
                file.display(),
                episodes.len(),
                r.samples,
                r.joint_r2,
                r.joint_cosine,
                r.gripper_agreement
            );
            Ok(())
        }
        ModelAction::Init {
            out,
            hidden,
            horizon,
            modes,
            window,
            action_std,
            seed,
        } => {
            let spec = ModelSpec {
                architecture: Architecture::Dgv,
                hidden,
                layers: 2,
                window,
                modes,
                horizon,
                decoder_hidden: 4 * hidden,
                temporal: true,
                local_update: true,
                joint_object_edges: true,
            };
            let mut w = ModelWeights::random(spec, seed);
            w.get_mut("norm.action.std").fill(action_std);
            w.save(&out)?;
            println!("wrote untrained random weights to {} ({spec:?})", out.display());
            Ok(())
        }
    }
}

fn run(cli: Cli) -> Result<(), Error> {
    let names = || ServiceNames::new(&cli.namespace);
    match cli.command {
        Command::Schema { json } => {
            schema(json);
            Ok(())
        }
        Command::CheckConfig { file } => check_config(file),
        Command::Echo {
            topic,
            count,
            timeout_s,
        } => echo(&names()?, &topic, count, timeout_s),
        Command::Pub(args) => publish(&names()?, &args),
        Command::Top { interval_s, reports } => top(&names()?, interval_s, reports),
        Command::Model { action } => model(action),
        Command::Train(args) => train(&args),
        Command::CheckRecording { files, config } => check_recordings(&files, config.as_deref()),
        Command::CycleReport { files, slowest } => cycle_report(&files, slowest),
        Command::Record {
            out,
            recover,
            duration_s,
            meta,
            meta_file,
        } => match (&recover[..], out) {
            ([input, output], _) => recover_recording(input, output),
            (_, Some(out)) => record(&names()?, &out, duration_s, &meta, meta_file.as_deref()),
            _ => Err("dgv record: --out or --recover IN OUT".into()),
        },
        Command::Replay { file, topics, speed } => replay(&names()?, &file, &topics, speed),
    }
}

fn train(args: &TrainArgs) -> Result<(), Error> {
    use dgv_daemon::dgv::model::{Architecture, ModelSpec};
    use dgv_tools::train::{self as t, net::LossWeights, TrainOptions, Variant};
    let config = match &args.config {
        Some(path) => Config::from_file(path)?,
        None => Config::embedded_default()?,
    };
    let variant = Variant::parse(&args.variant).ok_or_else(|| {
        format!(
            "--variant `{}` is unknown: allowed full, no-stg, no-dsg, no-joc, no-da, mlp-bc",
            args.variant
        )
    })?;
    for (name, value, lo, hi) in [
        ("--hidden", args.hidden, 1, 1024),
        ("--layers", args.layers, 1, 8),
        ("--modes", args.modes, 1, 64),
        ("--horizon", args.horizon, 1, 64),
        ("--decoder-hidden", args.decoder_hidden, 1, 4096),
        ("--epochs", args.epochs, 1, 100_000),
        ("--patience", args.patience, 1, 100_000),
        ("--batch-episodes", args.batch_episodes, 1, 100_000),
    ] {
        if !(lo..=hi).contains(&value) {
            return Err(format!("{name} = {value} is out of range: allowed {lo}..={hi}").into());
        }
    }
    let spec = variant.apply(ModelSpec {
        architecture: Architecture::Dgv,
        hidden: args.hidden,
        layers: args.layers,
        window: config.graph.window,
        modes: args.modes,
        horizon: args.horizon,
        decoder_hidden: args.decoder_hidden,
        temporal: true,
        local_update: true,
        joint_object_edges: true,
    });
    let options = TrainOptions {
        data: args.data.clone(),
        out: args.out.clone(),
        config,
        spec,
        epochs: args.epochs,
        patience: args.patience,
        learning_rate: args.learning_rate,
        batch_episodes: args.batch_episodes,
        validation_fraction: args.validation_fraction,
        seed: args.seed,
        include_failures: args.include_failures,
        loss_weights: LossWeights {
            refine: args.refine_weight,
            smoothness: args.smoothness_weight,
        },
        clip_norm: args.clip_norm,
        progress: !args.quiet,
    };
    let t_load = std::time::Instant::now();
    let episodes = t::load_episodes(
        &options.data,
        &options.config,
        &options.spec,
        options.include_failures,
    )?;
    let samples: usize = episodes.iter().map(|e| e.len()).sum();
    eprintln!(
        "dgv train: {} episodes, {samples} samples, graphs built in {:.1} s; {spec:?}",
        episodes.len(),
        t_load.elapsed().as_secs_f64()
    );
    let report = t::train(&options, &episodes)?;
    let mean_epoch = report.epochs.iter().map(|r| r.seconds).sum::<f64>() / report.epochs.len() as f64;
    println!(
        "trained {}: {} epochs ({:.1} s/epoch, {:.0} s in all), best epoch {} with validation NLL {:.4}; \
         {} train / {} validation episodes, {} train samples",
        args.out.display(),
        report.epochs.len(),
        mean_epoch,
        report.wall_seconds,
        report.best_epoch,
        report.best_validation_nll,
        report.train_episodes,
        report.validation_episodes,
        report.train_samples
    );
    Ok(())
}

fn main() -> ExitCode {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("dgv: {e}");
            ExitCode::from(2)
        }
    }
}
