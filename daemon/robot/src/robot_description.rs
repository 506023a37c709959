//! The robot description below kinematics and collision: joint names, the limits of both
//! arms read from the URDF, and the error of a URDF that cannot drive the planner.
//!
//! Joint `j` (1-based in the URDF) of arm `a` is the joint named `arm{a}_joint{j}`; a missing
//! joint or a missing limit is a [`RobotModelError`] naming it.

use std::fmt;
use std::path::Path;

use dgv_ipc::limits::{ARM_COUNT, JOINTS_PER_ARM, JOINT_COUNT};

/// Position, velocity, acceleration and jerk limits of the 14 joints.
#[derive(Debug, Clone, PartialEq)]
pub struct JointLimits {
    /// Lower position limit (rad).
    pub position_min_rad: [f64; JOINT_COUNT],
    /// Upper position limit (rad).
    pub position_max_rad: [f64; JOINT_COUNT],
    /// Velocity limit (rad/s).
    pub velocity_max_rad_s: [f64; JOINT_COUNT],
    /// Acceleration limit (rad/s²).
    pub acceleration_max_rad_s2: [f64; JOINT_COUNT],
    /// Jerk limit (rad/s³).
    pub jerk_max_rad_s3: [f64; JOINT_COUNT],
}

/// A URDF that cannot drive the planner.
#[derive(Debug, Clone, PartialEq)]
pub enum RobotModelError {
    /// Unreadable or not URDF.
    Parse {
        /// The file.
        path: String,
        /// The parser's message.
        error: String,
    },
    /// A joint the planner needs is absent.
    MissingJoint {
        /// Its expected name.
        joint: String,
    },
    /// A joint lacks a limit, or has an unusable one.
    BadLimit {
        /// The joint.
        joint: String,
        /// Which limit (`lower`/`upper`, `velocity`, `acceleration`, `jerk`).
        limit: &'static str,
        /// What is wrong.
        problem: String,
    },
}

impl fmt::Display for RobotModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RobotModelError::Parse { path, error } => {
                write!(f, "robot URDF {path} cannot be read: {error}")
            }
            RobotModelError::MissingJoint { joint } => {
                write!(
                    f,
                    "robot URDF has no joint `{joint}` (expected arm0_joint1..arm1_joint7)"
                )
            }
            RobotModelError::BadLimit {
                joint,
                limit,
                problem,
            } => write!(
                f,
                "robot URDF joint `{joint}`: limit `{limit}` {problem} (acceleration and jerk \
                 need <robot version=\"1.2\">)"
            ),
        }
    }
}

impl std::error::Error for RobotModelError {}

/// Name of joint `index` (0..14) in the URDF.
pub fn joint_name(index: usize) -> String {
    format!(
        "arm{}_joint{}",
        index / JOINTS_PER_ARM,
        index % JOINTS_PER_ARM + 1
    )
}

impl JointLimits {
    /// Reads the limits of `arm0_joint1..7` and `arm1_joint1..7` from a URDF file.
    pub fn from_urdf_file(path: &Path) -> Result<Self, RobotModelError> {
        let robot = urdf_rs::read_file(path).map_err(|e| RobotModelError::Parse {
            path: path.display().to_string(),
            error: e.to_string(),
        })?;
        Self::from_urdf(&robot)
    }

    /// Reads the limits from a parsed URDF.
    pub fn from_urdf(robot: &urdf_rs::Robot) -> Result<Self, RobotModelError> {
        let mut limits = JointLimits {
            position_min_rad: [0.0; JOINT_COUNT],
            position_max_rad: [0.0; JOINT_COUNT],
            velocity_max_rad_s: [0.0; JOINT_COUNT],
            acceleration_max_rad_s2: [0.0; JOINT_COUNT],
            jerk_max_rad_s3: [0.0; JOINT_COUNT],
        };
        for index in 0..ARM_COUNT * JOINTS_PER_ARM {
            let name = joint_name(index);
            let joint = robot
                .joints
                .iter()
                .find(|j| j.name == name)
                .ok_or_else(|| RobotModelError::MissingJoint { joint: name.clone() })?;
            let l = &joint.limit;
            let bad = |limit: &'static str, problem: &str| RobotModelError::BadLimit {
                joint: name.clone(),
                limit,
                problem: problem.to_owned(),
            };
            if !(l.lower.is_finite() && l.upper.is_finite() && l.lower < l.upper) {
                return Err(bad("lower/upper", "must be finite with lower < upper"));
            }
            for (value, limit) in [
                (l.velocity, "velocity"),
                (l.acceleration, "acceleration"),
                (l.jerk, "jerk"),
            ] {
                if !(value.is_finite() && value > 0.0) {
                    return Err(bad(limit, "is missing or not a positive finite number"));
                }
            }
            limits.position_min_rad[index] = l.lower;
            limits.position_max_rad[index] = l.upper;
            limits.velocity_max_rad_s[index] = l.velocity;
            limits.acceleration_max_rad_s2[index] = l.acceleration;
            limits.jerk_max_rad_s3[index] = l.jerk;
        }
        Ok(limits)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped_urdf() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/robots/dual_panda.urdf")
    }

    #[test]
    fn the_shipped_urdf_yields_franka_limits_including_acceleration_and_jerk() {
        let l = JointLimits::from_urdf_file(&shipped_urdf()).unwrap();
        assert_eq!(l.position_min_rad[3], -3.0718);
        assert_eq!(l.position_max_rad[7 + 5], 3.7525);
        assert_eq!(l.velocity_max_rad_s[6], 2.61);
        assert_eq!(l.acceleration_max_rad_s2[1], 7.5);
        assert_eq!(l.jerk_max_rad_s3[13], 10000.0);
    }

    #[test]
    fn a_urdf_without_version_1_2_loses_jerk_and_is_refused_naming_the_joint() {
        let text = std::fs::read_to_string(shipped_urdf())
            .unwrap()
            .replace(" version=\"1.2\"", "");
        let robot = urdf_rs::read_from_string(&text).unwrap();
        let err = JointLimits::from_urdf(&robot).unwrap_err();
        assert!(err.to_string().contains("arm0_joint1"), "{err}");
        assert!(err.to_string().contains("acceleration"), "{err}");
    }

    #[test]
    fn a_missing_joint_is_refused_by_name() {
        let text = std::fs::read_to_string(shipped_urdf())
            .unwrap()
            .replace("arm1_joint4", "arm1_jointX");
        let robot = urdf_rs::read_from_string(&text).unwrap();
        let err = JointLimits::from_urdf(&robot).unwrap_err();
        assert_eq!(
            err,
            RobotModelError::MissingJoint {
                joint: "arm1_joint4".into()
            }
        );
    }
}
