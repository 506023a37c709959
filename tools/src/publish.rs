//! What `dgv pub` sends: input messages read from JSON lines ([`crate::json`]) or generated,
//! stamped with a sequence number and the send time, and published at a fixed rate.
//!
//! ```
//! use dgv_tools::publish::{generated_joint_state, generated_priors};
//! // The generator's joint state sways around Franka's ready pose, within 0.1 rad.
//! let state = generated_joint_state(10, 100.0);
//! assert!((state.position_rad[3] + 2.356).abs() <= 0.1 + 1e-9);
//! assert_eq!(generated_priors(10, 100.0, 3).object_count, 3);
//! ```

use std::fmt;
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::time::Duration;

use dgv_core::clock::{monotonic_ns, sleep_until_ns};
use dgv_ipc::limits::{JOINTS_PER_ARM, JOINT_COUNT};
use dgv_ipc::{
    open_publisher, open_subscriber, ActionProposal, Affordance, JointState, PerceptionPriors, ServiceNames,
    TaskCommand, Topic,
};
use iceoryx2::prelude::*;

use crate::json;

/// Why a publication stopped.
#[derive(Debug)]
pub enum PublishError {
    /// The JSON-lines file could not be opened or read.
    Read {
        /// The file.
        path: PathBuf,
        /// What failed.
        error: std::io::Error,
    },
    /// A line is not a message of the topic.
    Line {
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        message: String,
    },
    /// The request cannot be served (which source, a missing field, a dgvd-only topic).
    Request(String),
    /// iceoryx2 refused a port or a send.
    Transport(String),
}

impl fmt::Display for PublishError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Read { path, error } => write!(f, "{}: {error}", path.display()),
            Self::Line { line, message } => write!(f, "line {line}: {message}"),
            Self::Request(message) => f.write_str(message),
            Self::Transport(message) => write!(f, "iceoryx2: {message}"),
        }
    }
}

impl std::error::Error for PublishError {}

/// Where the messages come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    /// JSON lines, one message per line (`-`: stdin).
    Lines(PathBuf),
    /// Plausible messages made up here ([`generated_joint_state`], [`generated_priors`],
    /// [`generated_proposal`]).
    Generate,
    /// Neither: the one task command of [`Publication::task`].
    Arguments,
}

/// A task command given as arguments.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskArgs {
    /// start, stop, hold or reset.
    pub command: Option<String>,
    /// left, right or both.
    pub arms: String,
    /// Task id.
    pub task_id: u64,
    /// Instruction text.
    pub instruction: String,
}

/// One `dgv pub` run.
#[derive(Debug, Clone, PartialEq)]
pub struct Publication {
    /// The topic.
    pub topic: Topic,
    /// Where its messages come from.
    pub source: Source,
    /// Messages per second.
    pub rate_hz: f64,
    /// Stop after this many generated messages (`None`: until interrupted).
    pub count: Option<u64>,
    /// Objects per generated priors message.
    pub objects: usize,
    /// The task command of [`Source::Arguments`].
    pub task: TaskArgs,
    /// Keep the publisher alive this long after the last message (ms).
    pub linger_ms: u64,
    /// action_proposal: step period (ms); must be dgvd's planning period.
    pub period_ms: f64,
}

/// Franka's "ready" pose, both arms.
const HOME_RAD: [f64; JOINTS_PER_ARM] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

/// The generator's joint state number `k` at `rate` Hz: both arms sway within 0.1 rad of
/// Franka's ready pose, grippers half open.
pub fn generated_joint_state(k: u64, rate: f64) -> JointState {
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

/// The generator's priors number `k` at `rate` Hz: `objects` boxes on a circle around the
/// table's centre, the first a graspable target that drifts by 2 cm.
pub fn generated_priors(k: u64, rate: f64, objects: usize) -> PerceptionPriors {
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

/// The generator's proposal for the newest joint state `state`, `elapsed_s` after the first:
/// 8 steps of `period_ns` that swing arm 0's first joint by ±0.1 rad at 0.25 Hz, so a dgvd
/// with `planner.source = "proposal"` visibly moves.
pub fn generated_proposal(state: &JointState, elapsed_s: f64, period_ns: u64) -> ActionProposal {
    let mut m = ActionProposal::zeroed();
    m.joint_state_sequence = state.sequence;
    m.step_period_ns = period_ns;
    m.horizon = 8;
    let period_s = period_ns as f64 * 1e-9;
    let omega = 2.0 * std::f64::consts::PI * 0.25;
    for k in 0..8 {
        let (t0, t1) = (
            elapsed_s + k as f64 * period_s,
            elapsed_s + (k + 1) as f64 * period_s,
        );
        m.position_increment_rad[k][0] = 0.1 * ((omega * t1).sin() - (omega * t0).sin());
    }
    m
}

/// Publishes `publication` on the services of `names` through `node`; returns the messages
/// sent.
pub fn publish<S: iceoryx2::service::Service>(
    node: &Node<S>,
    names: &ServiceNames,
    publication: &Publication,
) -> Result<u64, PublishError> {
    let p = publication;
    let service = names.of(p.topic);
    let mut lines = match &p.source {
        Source::Lines(path) => Some(Lines::open(path)?),
        Source::Generate => None,
        Source::Arguments if p.topic == Topic::TaskCommand => None,
        Source::Arguments => {
            return Err(PublishError::Request(
                "give exactly one of --file or --generate".into(),
            ))
        }
    };
    let within = |seq: u64| p.count.is_none_or(|c| seq <= c);
    let (rate, linger_ms) = (p.rate_hz, p.linger_ms);
    match p.topic {
        Topic::JointState => {
            publish_all::<S, JointState>(node, service, rate, linger_ms, |seq, now| match &mut lines {
                Some(l) => Ok(l.next::<json::JointStateLine>()?.map(|j| j.to_wire(seq, now))),
                None => Ok(within(seq).then(|| JointState {
                    sequence: seq,
                    timestamp_ns: now,
                    ..generated_joint_state(seq, rate)
                })),
            })
        }
        Topic::PerceptionPriors => {
            publish_all::<S, PerceptionPriors>(node, service, rate, linger_ms, |seq, now| match &mut lines {
                Some(l) => match l.next::<json::PriorsLine>()? {
                    Some(line) => line.to_wire(seq, now).map(Some).map_err(|e| l.error(e)),
                    None => Ok(None),
                },
                None => Ok(within(seq).then(|| PerceptionPriors {
                    sequence: seq,
                    timestamp_ns: now,
                    ..generated_priors(seq, rate, p.objects)
                })),
            })
        }
        Topic::TaskCommand => {
            publish_all::<S, TaskCommand>(node, service, rate, linger_ms, |seq, now| match &mut lines {
                Some(l) => match l.next::<json::TaskLine>()? {
                    Some(line) => line.to_wire(seq, now).map(Some).map_err(|e| l.error(e)),
                    None => Ok(None),
                },
                None if seq == 1 => task_command(&p.task, seq, now).map(Some),
                None => Ok(None),
            })
        }
        Topic::ActionProposal => {
            let period_ns = (p.period_ms * 1e6).round() as u64;
            match &mut lines {
                Some(l) => {
                    publish_all::<S, ActionProposal>(node, service, rate, linger_ms, |seq, now| {
                        match l.next::<json::ProposalLine>()? {
                            Some(line) => line
                                .to_wire(seq, now, period_ns)
                                .map(Some)
                                .map_err(|e| l.error(e)),
                            None => Ok(None),
                        }
                    })
                }
                None => publish_generated_proposals(node, names, p, period_ns),
            }
        }
        other => Err(PublishError::Request(format!(
            "`{other}` is published by dgvd, not by clients"
        ))),
    }
}

/// The task command of `task`, stamped.
fn task_command(task: &TaskArgs, seq: u64, now: u64) -> Result<TaskCommand, PublishError> {
    let request = PublishError::Request;
    let kind = json::parse_command(
        task.command
            .as_deref()
            .ok_or_else(|| request("task_command needs --command or --file".into()))?,
    )
    .map_err(request)?;
    let arms = json::parse_arms(&task.arms).map_err(request)?;
    json::task_command(kind, arms, task.task_id, &task.instruction, seq, now).map_err(request)
}

/// Generated proposals ([`generated_proposal`]) for the newest joint state on `joint_state`;
/// nothing is sent until a joint state arrives.
fn publish_generated_proposals<S: iceoryx2::service::Service>(
    node: &Node<S>,
    names: &ServiceNames,
    p: &Publication,
    period_ns: u64,
) -> Result<u64, PublishError> {
    let states = open_subscriber::<_, JointState>(node, &names.joint_state)
        .map_err(|e| PublishError::Transport(e.to_string()))?;
    let receive_newest = |newest: &mut Option<JointState>| -> Result<(), PublishError> {
        while let Some(s) = states
            .receive()
            .map_err(|e| PublishError::Transport(format!("receive: {e:?}")))?
        {
            *newest = Some(*s.payload());
        }
        Ok(())
    };
    let mut newest: Option<JointState> = None;
    let started = monotonic_ns();
    let service = names.of(Topic::ActionProposal);
    publish_all::<S, ActionProposal>(node, service, p.rate_hz, p.linger_ms, |seq, now| {
        if p.count.is_some_and(|c| seq > c) {
            return Ok(None);
        }
        receive_newest(&mut newest)?;
        while newest.is_none() {
            std::thread::sleep(Duration::from_millis(5));
            receive_newest(&mut newest)?;
        }
        let state = newest.expect("a joint state arrived");
        let elapsed_s = (now - started) as f64 * 1e-9;
        Ok(Some(ActionProposal {
            sequence: seq,
            timestamp_ns: now,
            ..generated_proposal(&state, elapsed_s, period_ns)
        }))
    })
}

/// Sleeps to a fixed rate.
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

/// Sends `next(sequence, now_ns)` on `name` at `rate` Hz until it returns `None`; returns how
/// many were sent.
fn publish_all<S: iceoryx2::service::Service, T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<S>,
    name: &iceoryx2::service::service_name::ServiceName,
    rate: f64,
    linger_ms: u64,
    mut next: impl FnMut(u64, u64) -> Result<Option<T>, PublishError>,
) -> Result<u64, PublishError> {
    let publisher = open_publisher::<_, T>(node, name).map_err(|e| PublishError::Transport(e.to_string()))?;
    // Give subscribers of the daemon a moment to connect to a freshly created publisher.
    std::thread::sleep(Duration::from_millis(50));
    let mut pacer = Pacer::new(rate);
    let mut sent = 0u64;
    while let Some(message) = next(sent + 1, monotonic_ns())? {
        publisher
            .send_copy(message)
            .map_err(|e| PublishError::Transport(format!("send: {e:?}")))?;
        sent += 1;
        pacer.tick();
    }
    std::thread::sleep(Duration::from_millis(linger_ms));
    Ok(sent)
}

/// JSON lines with their line numbers.
struct Lines {
    path: PathBuf,
    lines: Box<dyn Iterator<Item = std::io::Result<String>>>,
    line_no: usize,
}

impl Lines {
    fn open(path: &Path) -> Result<Self, PublishError> {
        let lines: Box<dyn Iterator<Item = std::io::Result<String>>> = if path.as_os_str() == "-" {
            Box::new(std::io::stdin().lock().lines())
        } else {
            let f = std::fs::File::open(path).map_err(|error| PublishError::Read {
                path: path.to_path_buf(),
                error,
            })?;
            Box::new(std::io::BufReader::new(f).lines())
        };
        Ok(Self {
            path: path.to_path_buf(),
            lines,
            line_no: 0,
        })
    }

    /// The next message line (blank lines and `#` comments skipped), parsed.
    fn next<L: serde::de::DeserializeOwned>(&mut self) -> Result<Option<L>, PublishError> {
        while let Some(line) = self.lines.next() {
            self.line_no += 1;
            let line = line.map_err(|error| PublishError::Read {
                path: self.path.clone(),
                error,
            })?;
            if line.trim().is_empty() || line.trim_start().starts_with('#') {
                continue;
            }
            return serde_json::from_str(&line).map(Some).map_err(|e| self.error(e));
        }
        Ok(None)
    }

    /// An error about the line just read.
    fn error(&self, message: impl ToString) -> PublishError {
        PublishError::Line {
            line: self.line_no,
            message: message.to_string(),
        }
    }
}
