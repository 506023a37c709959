//! `dgv check-config`: Validate a config and the robot model it names.

use super::Error;

use std::path::PathBuf;

use dgv_core::config::Config;
use dgv_robot::robot::RobotModel;

/// The arguments of `dgv check-config`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Config file; the embedded default when absent.
    pub file: Option<PathBuf>,
}

pub fn exec(args: &Args) -> Result<(), Error> {
    check_config(args.file.clone())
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
