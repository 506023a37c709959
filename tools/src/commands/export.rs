//! `dgv export --foxglove`: A recording in the form Foxglove decodes.

use dgv_tools::foxglove::FoxgloveChannels;
use dgv_tools::recording;

use super::Error;

use std::path::PathBuf;

use dgv_daemon::config::Config;
use dgv_daemon::robot::RobotModel;

/// The arguments of `dgv export`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Write Foxglove's well-known schemas (frames, scene, joint states) and JSON: IN OUT.
    #[arg(long, num_args = 2, value_names = ["IN", "OUT"], required = true)]
    pub foxglove: Vec<PathBuf>,
    /// Config whose robot model (URDF) gives the link frames and shapes; the embedded default
    /// if absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The robot model (URDF) itself, instead of the config's.
    #[arg(long, conflicts_with = "config")]
    pub urdf: Option<PathBuf>,
}

pub fn exec(args: &Args) -> Result<(), Error> {
    let [input, output] = &args.foxglove[..] else {
        return Err("dgv export: --foxglove IN OUT".into());
    };
    let config = match &args.config {
        Some(c) => Config::from_file(c)?,
        None => Config::embedded_default()?,
    };
    let urdf = args.urdf.as_ref().unwrap_or(&config.robot.urdf);
    let robot = RobotModel::load(urdf, dgv_ipc::limits::MAX_OBJECTS)?;
    let rec = recording::Recording::open_reporting(input)?;
    let written = export(&rec, robot, output)?;
    eprintln!(
        "dgv export: {} of {} messages → {} (Foxglove: open the file, then tools/foxglove/dgv-layout.json)",
        written,
        rec.messages.len(),
        output.display()
    );
    Ok(())
}

/// Writes `rec` in Foxglove's form to `output`; returns the number of source messages
/// converted.
pub fn export(
    rec: &recording::Recording,
    robot: RobotModel,
    output: &std::path::Path,
) -> Result<usize, Error> {
    let ctx = foxglove::Context::new();
    let file = std::fs::File::create(output).map_err(|e| format!("{}: {e}", output.display()))?;
    let mcap = ctx
        .mcap_writer()
        .create(std::io::BufWriter::new(file))
        .map_err(|e| format!("{}: {e}", output.display()))?;
    let mut channels = FoxgloveChannels::new(&ctx, robot);
    let mut written = 0;
    for m in &rec.messages {
        written += usize::from(channels.log_bytes(m.topic, &m.data, m.log_time_ns));
    }
    mcap.close().map_err(|e| format!("{}: {e}", output.display()))?;
    Ok(written)
}
