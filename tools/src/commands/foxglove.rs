//! `dgv foxglove`: A running dgvd's topics served live to Foxglove over its WebSocket protocol.

use dgv_tools::foxglove::FoxgloveChannels;

use super::Error;

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::Duration;

use dgv_core::config::Config;
use dgv_ipc::{
    open_subscriber, ActionIncrements, Diagnostics, JointState, PerceptionPriors, ServiceNames, TaskCommand,
    Topic,
};
use dgv_robot::robot::RobotModel;
use iceoryx2::prelude::*;

/// The arguments of `dgv foxglove`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Address to listen on; only this machine by default.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// Port to listen on (0: any free port, printed at start).
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
    /// Config whose robot model (URDF) gives the link frames and shapes; the embedded default
    /// if absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

pub fn exec(names: &ServiceNames, args: &Args) -> Result<(), Error> {
    use iceoryx2::port::subscriber::Subscriber;
    let config = match &args.config {
        Some(c) => Config::from_file(c)?,
        None => Config::embedded_default()?,
    };
    let robot = RobotModel::load(&config.robot.urdf, dgv_ipc::limits::MAX_OBJECTS)?;
    let stop = dgv_core::signal::termination_flag();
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

    let ctx = foxglove::Context::new();
    let server = foxglove::WebSocketServer::new()
        .name("dgvd")
        .context(&ctx)
        .bind(args.host.clone(), args.port)
        .start_blocking()
        .map_err(|e| format!("dgv foxglove: listening on {}:{}: {e}", args.host, args.port))?;
    let mut channels = FoxgloveChannels::new(&ctx, robot);
    eprintln!(
        "dgv foxglove: serving dgvd's topics on ws://{}:{} (Foxglove: Open connection → Foxglove WebSocket)",
        args.host,
        server.port()
    );
    macro_rules! drain {
        ($sub:expr, $topic:expr) => {
            while let Some(sample) = $sub.receive().map_err(|e| format!("receive: {e:?}"))? {
                channels.log_message($topic, sample.payload(), wall_clock_ns());
            }
        };
    }
    while !stop.load(Ordering::Relaxed) {
        drain!(js, Topic::JointState);
        drain!(pr, Topic::PerceptionPriors);
        drain!(tc, Topic::TaskCommand);
        drain!(ai, Topic::ActionIncrements);
        drain!(dg, Topic::Diagnostics);
        std::thread::sleep(Duration::from_millis(1));
    }
    server.stop().wait_blocking();
    Ok(())
}

/// Live messages carry the wall clock, so Foxglove shows the time of day.
fn wall_clock_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}
