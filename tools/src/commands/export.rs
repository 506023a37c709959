//! `dgv export`: recordings in the form another tool reads — `--foxglove IN OUT` (one
//! recording, the form Foxglove decodes) or `--lerobot REC… OUT` (episodes as a LeRobot
//! dataset, [`dgv_tools::lerobot`]).

#[cfg(feature = "foxglove")]
use dgv_recording as recording;
#[cfg(feature = "foxglove")]
use dgv_tools::foxglove::FoxgloveChannels;

use super::Error;

use std::path::PathBuf;

use dgv_core::config::Config;
use dgv_robot::robot::RobotModel;

/// The arguments of `dgv export`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Write Foxglove's well-known schemas (frames, scene, joint states) and JSON: IN OUT.
    #[arg(long, num_args = 2, value_names = ["IN", "OUT"], required_unless_present = "lerobot")]
    pub foxglove: Vec<PathBuf>,
    /// Write the episodes of recordings (files or directories) as a LeRobot dataset (v3, no
    /// videos) in the new directory OUT, through LeRobot's own writer
    /// (`tools/python/lerobot_dataset.py`): REC… OUT.
    #[arg(long, num_args = 2.., value_names = ["REC", "OUT"], conflicts_with = "foxglove")]
    pub lerobot: Vec<PathBuf>,
    /// With --lerobot: object slots in `observation.environment_state`.
    #[arg(long, default_value_t = dgv_tools::lerobot::DEFAULT_OBJECTS, value_parser = clap::value_parser!(u16).range(1..=64))]
    pub objects: u16,
    /// With --lerobot: export failed episodes too (by default only robosuite's successes,
    /// as `dgv train`).
    #[arg(long)]
    pub include_failures: bool,
    /// With --lerobot: the Python that has `lerobot` (the README's `.venv-lerobot`); default
    /// `$DGV_LEROBOT_PYTHON`, else `.venv-lerobot/bin/python` of the checkout this binary was
    /// built in.
    #[arg(long)]
    pub python: Option<PathBuf>,
    /// Config whose robot model (URDF) gives the link frames and shapes; the embedded default
    /// if absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The robot model (URDF) itself, instead of the config's.
    #[arg(long, conflicts_with = "config")]
    pub urdf: Option<PathBuf>,
}

pub fn exec(args: &Args) -> Result<(), Error> {
    let config = match &args.config {
        Some(c) => Config::from_file(c)?,
        None => Config::embedded_default()?,
    };
    let urdf = args.urdf.as_ref().unwrap_or(&config.robot.urdf);
    if let Some((output, recordings)) = args.lerobot.split_last() {
        return export_lerobot(args, &config, urdf, recordings, output);
    }
    let [input, output] = &args.foxglove[..] else {
        return Err("dgv export: --foxglove IN OUT".into());
    };
    export_foxglove(urdf, input, output)
}

#[cfg(not(feature = "foxglove"))]
fn export_foxglove(_: &std::path::Path, _: &std::path::Path, _: &std::path::Path) -> Result<(), Error> {
    Err("dgv export --foxglove: this dgv was built without the `foxglove` feature".into())
}

#[cfg(feature = "foxglove")]
fn export_foxglove(
    urdf: &std::path::Path,
    input: &std::path::Path,
    output: &std::path::Path,
) -> Result<(), Error> {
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
#[cfg(feature = "foxglove")]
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

/// `--lerobot`: the frames go to LeRobot's writer as JSON lines on its standard input (a
/// header with the fps and the feature names, then one episode a line); it creates, fills
/// and finalizes the dataset.
fn export_lerobot(
    args: &Args,
    config: &Config,
    urdf: &std::path::Path,
    recordings: &[PathBuf],
    output: &std::path::Path,
) -> Result<(), Error> {
    use std::io::Write;
    if output.exists() {
        return Err(format!(
            "dgv export --lerobot: OUT {} exists (LeRobot creates a new dataset)",
            output.display()
        )
        .into());
    }
    let objects = usize::from(args.objects);
    let (python, writer) = lerobot_writer(args.python.as_deref())?;
    let settings = dgv_core::dgv::graph_settings(config);
    let max_objects = config.graph.max_objects;
    let mut child = std::process::Command::new(&python)
        .arg(&writer)
        .arg(output)
        .stdin(std::process::Stdio::piped())
        .spawn()
        .map_err(|e| format!("dgv export --lerobot: {}: {e}", python.display()))?;
    let mut stdin = std::io::BufWriter::new(child.stdin.take().ok_or("no stdin")?);
    let header = serde_json::json!({
        "fps": config.daemon.rate_hz,
        "names": {
            "observation.state": dgv_tools::lerobot::state_names(),
            "observation.environment_state": dgv_tools::lerobot::environment_names(objects),
            "action": dgv_tools::lerobot::action_names(),
        },
    });
    writeln!(stdin, "{header}")?;
    let (mut episodes, mut frames, mut skipped) = (0, 0, 0);
    for path in dgv_tools::dataset::episode_files(recordings)? {
        let robot = RobotModel::load(urdf, max_objects)?;
        let episode = dgv_tools::dataset::Episode::load(&path, robot, 1, max_objects, settings)?;
        if !episode.success && !args.include_failures {
            skipped += 1;
            continue;
        }
        let f = dgv_tools::lerobot::episode_frames(&episode, objects);
        let line = serde_json::json!({
            "source": path.display().to_string(),
            "task": episode.instruction,
            "success": episode.success,
            "state": f.state.iter().map(|r| &r[..]).collect::<Vec<_>>(),
            "environment_state": f.environment_state,
            "action": f.action.iter().map(|r| &r[..]).collect::<Vec<_>>(),
        });
        if writeln!(stdin, "{line}").is_err() {
            break; // the writer failed; its status says why
        }
        episodes += 1;
        frames += f.action.len();
    }
    drop(stdin);
    let status = child.wait()?;
    if !status.success() {
        return Err(format!(
            "dgv export --lerobot: LeRobot's writer {} failed ({status})",
            writer.display()
        )
        .into());
    }
    eprintln!(
        "dgv export: {episodes} episodes, {frames} frames → {} (LeRobot v3; {skipped} failed episodes left out)",
        output.display()
    );
    Ok(())
}

/// The Python with `lerobot` and the writer script.
fn lerobot_writer(python: Option<&std::path::Path>) -> Result<(PathBuf, PathBuf), Error> {
    // target/<profile>/dgv → the checkout.
    let checkout = std::env::current_exe()?
        .parent()
        .and_then(|p| p.parent())
        .and_then(|p| p.parent())
        .map(PathBuf::from)
        .unwrap_or_default();
    let python = python
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("DGV_LEROBOT_PYTHON").map(PathBuf::from))
        .unwrap_or_else(|| checkout.join(".venv-lerobot/bin/python"));
    let writer = checkout.join("tools/python/lerobot_dataset.py");
    if !writer.is_file() {
        return Err(format!(
            "dgv export --lerobot: LeRobot's writer {} is missing (run the dgv built in a checkout)",
            writer.display()
        )
        .into());
    }
    if !python.exists() {
        return Err(format!(
            "dgv export --lerobot: {} is missing: bash tools/setup-lerobot.sh creates it, or pass --python",
            python.display()
        )
        .into());
    }
    Ok((python, writer))
}
