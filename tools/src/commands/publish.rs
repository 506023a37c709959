//! `dgv pub`: Publish joint states, priors, task commands or proposals.

use super::Error;
use super::{node, topic, with_access};
use crate::json;
use dgv_ipc::access::{Access, WithService};

use std::io::BufRead;
use std::path::PathBuf;
use std::time::Duration;

use dgv_core::clock::{monotonic_ns, sleep_until_ns};
use dgv_ipc::limits::{JOINTS_PER_ARM, JOINT_COUNT};
use dgv_ipc::{
    open_publisher, open_subscriber, ActionProposal, Affordance, JointState, PerceptionPriors, ServiceNames,
    TaskCommand, Topic,
};
use iceoryx2::prelude::*;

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
    with_access(access, Publish { names, args })
}

struct Publish<'a> {
    names: &'a ServiceNames,
    args: &'a Args,
}

impl WithService for Publish<'_> {
    type Output = Result<(), Error>;

    fn run<S: iceoryx2::service::Service>(self, _: &iceoryx2::config::Config) -> Self::Output {
        publish::<S>(self.names, self.args)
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

fn publish_all<S: iceoryx2::service::Service, T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    name: &iceoryx2::service::service_name::ServiceName,
    rate: f64,
    linger_ms: u64,
    mut next: impl FnMut(u64, u64) -> Result<Option<T>, Error>,
) -> Result<u64, Error> {
    let node = node::<S>()?;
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

fn publish<S: iceoryx2::service::Service>(names: &ServiceNames, args: &Args) -> Result<(), Error> {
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
    let sent = match t {
        Topic::JointState => {
            publish_all::<S, JointState>(service, rate, linger_ms, |seq, now| match &mut lines {
                Some(l) => {
                    Ok(next_line::<json::JointStateLine>(l.as_mut(), &mut line_no)?
                        .map(|j| j.to_wire(seq, now)))
                }
                None => Ok(within(seq).then(|| JointState {
                    sequence: seq,
                    timestamp_ns: now,
                    ..generated_joint_state(seq, rate)
                })),
            })?
        }
        Topic::PerceptionPriors => {
            publish_all::<S, PerceptionPriors>(service, rate, linger_ms, |seq, now| match &mut lines {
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
            publish_all::<S, TaskCommand>(service, rate, linger_ms, |seq, now| match &mut lines {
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
                Some(l) => publish_all::<S, ActionProposal>(service, rate, linger_ms, |seq, now| {
                    next_line::<json::ProposalLine>(l.as_mut(), &mut line_no)?
                        .map(|p| p.to_wire(seq, now, period_ns).map_err(Into::into))
                        .transpose()
                })?,
                None => publish_generated_proposals::<S>(names, service, rate, linger_ms, period_ns, count)?,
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
fn publish_generated_proposals<S: iceoryx2::service::Service>(
    names: &ServiceNames,
    service: &iceoryx2::service::service_name::ServiceName,
    rate: f64,
    linger_ms: u64,
    period_ns: u64,
    count: Option<u64>,
) -> Result<u64, Error> {
    let node = node::<S>()?;
    let states = open_subscriber::<_, JointState>(&node, &names.joint_state)?;
    let mut newest: Option<JointState> = None;
    let started = monotonic_ns();
    let period_s = period_ns as f64 * 1e-9;
    publish_all::<S, ActionProposal>(service, rate, linger_ms, |seq, now| {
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
