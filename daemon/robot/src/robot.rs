//! The robot model the planner loads once at start-up: limits, kinematics and the collision
//! model, all from one URDF. The description they share (joint names, limits, the loading
//! error) is in [`crate::robot_description`], below all three.

use std::path::Path;

pub use crate::robot_description::{joint_name, JointLimits, RobotModelError};

/// Everything the planner knows about the arms, loaded once at start-up from the URDF.
pub struct RobotModel {
    /// Joint limits.
    pub limits: JointLimits,
    /// Forward kinematics of both chains.
    pub kinematics: crate::kinematics::Kinematics,
    /// Link capsules and the pairs to check.
    pub collision: crate::collision::CollisionModel,
}

impl RobotModel {
    /// Parses `path` and builds limits, kinematics and the collision model (sized for
    /// `max_objects` objects). Any part the planner needs but the file lacks is an error naming
    /// the joint or link.
    pub fn load(path: &Path, max_objects: usize) -> Result<Self, RobotModelError> {
        let robot = urdf_rs::read_file(path).map_err(|e| RobotModelError::Parse {
            path: path.display().to_string(),
            error: e.to_string(),
        })?;
        let limits = JointLimits::from_urdf(&robot)?;
        let kinematics = crate::kinematics::Kinematics::from_urdf(&robot)?;
        let collision = crate::collision::CollisionModel::from_urdf(&robot, &kinematics, max_objects)?;
        Ok(Self {
            limits,
            kinematics,
            collision,
        })
    }
}
