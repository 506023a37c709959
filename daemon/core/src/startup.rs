//! Start-up: loads the robot model (twice: the planner and the safety filter each own one)
//! and the model file, checks them against the config and sizes the [`Pipeline`]. What
//! `dgvd` runs before its loop and what `dgvd --check` runs alone.

use std::fmt;

use dgv_robot::robot::{JointLimits, RobotModel, RobotModelError};

use crate::config::{Config, ConfigError, PlannerSource};
use crate::dgv::model::{ModelError, ModelWeights};
use crate::dgv::DgvPlanner;
use crate::pipeline::Pipeline;

/// Why the pipeline could not be built.
#[derive(Debug)]
pub enum BuildError {
    /// The robot description is unusable.
    Robot(RobotModelError),
    /// The model file is unusable.
    Model(ModelError),
    /// The config does not fit the model file.
    Config(ConfigError),
}

impl fmt::Display for BuildError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BuildError::Robot(e) => write!(f, "{e}"),
            BuildError::Model(e) => write!(f, "{e}"),
            BuildError::Config(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for BuildError {}

/// The pipeline `config` describes, and the joint limits it plans within.
pub fn build_pipeline(config: &Config) -> Result<(Pipeline, JointLimits), BuildError> {
    let load = || RobotModel::load(&config.robot.urdf, config.graph.max_objects).map_err(BuildError::Robot);
    let robot = load()?;
    let limits = robot.limits.clone();
    let planner = match (&config.model.path, config.planner.source) {
        (None, _) | (_, PlannerSource::Proposal) => None,
        (Some(path), PlannerSource::Model) => {
            let weights = ModelWeights::load(path).map_err(BuildError::Model)?;
            Some(DgvPlanner::from_config(config, weights, load()?).map_err(BuildError::Config)?)
        }
    };
    Ok((Pipeline::new(config, robot, planner), limits))
}
