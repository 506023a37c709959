//! `dgv` — command-line clients of the dgvd shared-memory contract. This file parses the
//! command line and dispatches; each subcommand is a module of `commands/`, named after it.
//!
//! ```text
//! dgv schema --json                       # the wire layout, for mirrors in other languages
//! dgv check-config configs/dual_panda.toml
//! dgv echo action_increments --count 5
//! dgv pub joint_state --generate --rate 100
//! dgv pub task_command --command start --arms both --instruction "lift the pot"
//! dgv top
//! ```

mod commands;
mod describe;

use std::process::ExitCode;

use clap::{CommandFactory, Parser, Subcommand};
use commands::Error;
use dgv_ipc::access::Access;
use dgv_ipc::ServiceNames;

#[derive(Parser, Debug)]
#[command(version, about = "Clients of the dgvd shared-memory contract")]
struct Cli {
    /// Service namespace (daemon.namespace in the config).
    #[arg(long, short, global = true, default_value = "dgv")]
    namespace: String,
    /// The deployment directory of a dgvd with the group access model (`access.directory` in
    /// its config); unset: iceoryx2's owner-only files (a dgvd of this user).
    #[arg(long, global = true, env = "DGV_ACCESS_DIR")]
    access_dir: Option<std::path::PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print the wire layout of every message.
    Schema(commands::schema::Args),
    /// Validate a config (merged over the embedded default) and the robot model it names.
    CheckConfig(commands::check_config::Args),
    /// Print messages of a topic, decoded.
    Echo(commands::echo::Args),
    /// Publish joint states, priors or task commands (from JSON lines or a generator).
    Pub(commands::publish::Args),
    /// Record every topic into one MCAP file (until SIGINT/SIGTERM or --duration-s).
    Record(commands::record::Args),
    /// Publish a recording back onto the topics, with its original timing.
    Replay(commands::replay::Args),
    /// Safety invariants over recordings: every published sample within the URDF's position,
    /// velocity, acceleration and jerk limits (`dgv_core::invariants`), and no published
    /// configuration (every 10th sample and the last) that enters a collision or deepens one
    /// the measured start already had, checked against the priors each message was planned
    /// with. Contact no deeper than the measured start is counted apart. Exits 1 on a
    /// violation and names the first ones on stderr. Also lists, for the messages the safety
    /// filter turned into holds, the closest pair at their measured start (why it held).
    CheckRecording(commands::check_recording::Args),
    /// The cycles of recordings' diagnostics that missed their deadline and the slowest
    /// ones, each with its wake-up latency and compute per stage: which stage a miss came from.
    CycleReport(commands::cycle_report::Args),
    /// Model files: `info FILE`, or `init --out FILE` (random, untrained weights for tests).
    Model(commands::model::Args),
    /// Train a DGV model (behavioural cloning, candle CPU) on recorded episodes.
    #[cfg(feature = "train")]
    Train(commands::train::Args),
    /// Live cycle statistics from the daemon's diagnostics.
    Top(commands::top::Args),
    /// Recordings in another tool's form: `--foxglove IN OUT` (link frames, robot shapes,
    /// object boxes, measured / commanded / planned joints, plan status, diagnostics) or
    /// `--lerobot REC… OUT` (episodes as a LeRobot v3 dataset).
    Export(commands::export::Args),
    /// The observation a LeRobot policy sees, live: one JSON line per joint state (`state`,
    /// `environment_state`, as `dgv export --lerobot` writes them).
    Observe(commands::observe::Args),
    /// Serve a running dgvd's topics live to Foxglove (WebSocket, 127.0.0.1:8765 by default).
    #[cfg(feature = "foxglove")]
    Foxglove(commands::foxglove::Args),
    /// Write the manual pages (roff, from these definitions): dgv.1 and one dgv-<command>.1
    /// per subcommand, into DIR; what the Debian package installs.
    #[command(hide = true)]
    Manpages(commands::manpages::Args),
}

fn run(cli: Cli) -> Result<(), Error> {
    let names = || ServiceNames::new(&cli.namespace);
    let access = Access::from_directory(cli.access_dir.as_deref());
    let owner_only = |what: &str| -> Result<(), Error> {
        match access {
            Access::Owner => Ok(()),
            Access::Group(_) => Err(format!(
                "`dgv {what}` speaks the owner access model only; run it without --access-dir"
            )
            .into()),
        }
    };
    match cli.command {
        Command::Schema(args) => commands::schema::exec(&args),
        Command::CheckConfig(args) => commands::check_config::exec(&args),
        Command::Echo(args) => commands::echo::exec(&names()?, &access, &args),
        Command::Pub(args) => commands::publish::exec(&names()?, &access, &args),
        Command::Record(args) => commands::record::exec(names, &access, &args),
        Command::Replay(args) => {
            owner_only("replay")?;
            commands::replay::exec(&names()?, &args)
        }
        Command::CheckRecording(args) => commands::check_recording::exec(&args),
        Command::CycleReport(args) => commands::cycle_report::exec(&args),
        Command::Model(args) => commands::model::exec(args),
        #[cfg(feature = "train")]
        Command::Train(args) => commands::train::exec(&args),
        Command::Top(args) => commands::top::exec(&names()?, &access, &args),
        Command::Export(args) => commands::export::exec(&args),
        Command::Observe(args) => commands::observe::exec(&names()?, &access, &args),
        Command::Manpages(args) => commands::manpages::exec(Cli::command(), &args),
        #[cfg(feature = "foxglove")]
        Command::Foxglove(args) => {
            owner_only("foxglove")?;
            commands::foxglove::exec(&names()?, &args)
        }
    }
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
