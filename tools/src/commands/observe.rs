//! `dgv observe`: the observation a LeRobot policy sees, live — one JSON line per joint state
//! on stdout, built by the exporter's own code ([`dgv_tools::lerobot`]) from the joint states
//! and priors dgvd sees, with the running task's id and instruction (the newest task start).
//! `tools/python/lerobot_policy.py` reads it.

use super::Error;
use super::{node, with_access};
use dgv_ipc::access::{Access, WithService};

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use dgv_core::clock::monotonic_ns;
use dgv_core::config::Config;
use dgv_core::dgv::GraphStage;
use dgv_ipc::{
    open_subscriber, JointState, PerceptionPriors, ServiceNames, TaskCommand, TaskCommandKind, Topic,
};
use dgv_robot::robot::RobotModel;
use dgv_tools::lerobot;

/// The arguments of `dgv observe`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Config whose robot model (URDF) and graph settings the observation uses; the embedded
    /// default if absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The robot model (URDF) itself, instead of the config's.
    #[arg(long, conflicts_with = "config")]
    pub urdf: Option<PathBuf>,
    /// Object slots in `environment_state` (as the dataset the policy was trained on).
    #[arg(long, default_value_t = lerobot::DEFAULT_OBJECTS, value_parser = clap::value_parser!(u16).range(1..=64))]
    pub objects: u16,
    /// How long after a joint state the priors of the same step may still arrive (ms): the
    /// observation takes the newest priors at that point.
    #[arg(long, default_value_t = 2.0)]
    pub priors_wait_ms: f64,
    /// Give up after this many seconds without a joint state.
    #[arg(long)]
    pub timeout_s: Option<f64>,
}

pub fn exec(names: &ServiceNames, access: &Access, args: &Args) -> Result<(), Error> {
    let config = match &args.config {
        Some(c) => Config::from_file(c)?,
        None => Config::embedded_default()?,
    };
    let urdf = args.urdf.clone().unwrap_or_else(|| config.robot.urdf.clone());
    let robot = RobotModel::load(&urdf, config.graph.max_objects)?;
    let stage = GraphStage::new(
        1,
        config.graph.max_objects,
        dgv_core::dgv::graph_settings(&config),
        robot,
    );
    with_access(access, Observe { names, args, stage })
}

struct Observe<'a> {
    names: &'a ServiceNames,
    args: &'a Args,
    stage: GraphStage,
}

impl WithService for Observe<'_> {
    type Output = Result<(), Error>;

    fn run<S: iceoryx2::service::Service>(mut self, _: &iceoryx2::config::Config) -> Self::Output {
        let node = node::<S>()?;
        let joints = open_subscriber::<_, JointState>(&node, self.names.of(Topic::JointState))?;
        let priors_sub =
            open_subscriber::<_, PerceptionPriors>(&node, self.names.of(Topic::PerceptionPriors))?;
        let tasks = open_subscriber::<_, TaskCommand>(&node, self.names.of(Topic::TaskCommand))?;
        let receive = |e| format!("receive: {e:?}");
        let mut priors: Option<PerceptionPriors> = None;
        let (mut task, mut task_id) = (String::new(), 0u64);
        let mut state = [0.0f32; lerobot::STATE_DIMS];
        let mut environment = vec![0.0f32; lerobot::environment_dims(usize::from(self.args.objects))];
        let mut last = monotonic_ns();
        let stdout = std::io::stdout();
        loop {
            while let Some(sample) = tasks.receive().map_err(receive)? {
                let c = sample.payload();
                if c.command == TaskCommandKind::Start.as_u32() {
                    task = String::from_utf8_lossy(c.instruction_bytes()).into_owned();
                    task_id = c.task_id;
                }
            }
            let mut newest: Option<JointState> = None;
            while let Some(sample) = joints.receive().map_err(receive)? {
                newest = Some(*sample.payload());
            }
            if let Some(js) = newest {
                // The bridge and a driver publish a step's priors right after its joint state.
                std::thread::sleep(Duration::from_secs_f64(self.args.priors_wait_ms.max(0.0) / 1e3));
                while let Some(sample) = priors_sub.receive().map_err(receive)? {
                    priors = Some(*sample.payload());
                }
                let step = self.stage.push(&js, priors.as_ref());
                lerobot::observation_state(&js, step, &mut state);
                lerobot::environment_state(priors.as_ref(), step, &mut environment);
                let line = serde_json::json!({
                    "joint_state_sequence": js.sequence,
                    "timestamp_ns": js.timestamp_ns,
                    "task_id": task_id,
                    "task": task,
                    "state": &state[..],
                    "environment_state": environment,
                });
                let mut out = stdout.lock();
                if writeln!(out, "{line}").and_then(|_| out.flush()).is_err() {
                    return Ok(()); // the reader is gone
                }
                last = monotonic_ns();
            }
            if self
                .args
                .timeout_s
                .is_some_and(|t| (monotonic_ns() - last) as f64 / 1e9 > t)
            {
                return Err(format!(
                    "dgv observe: no joint state for {} s",
                    self.args.timeout_s.unwrap_or_default()
                )
                .into());
            }
            if node.wait(Duration::from_millis(1)).is_err() {
                return Ok(());
            }
        }
    }
}
