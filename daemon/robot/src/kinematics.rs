//! Forward kinematics of both arms over nalgebra, from the URDF chains, allocation-free per
//! call.
//!
//! Each arm's chain is the URDF path from `world` to `arm{a}_grasp`; every link on it gets a
//! world-frame pose (`arm{a}_link0..7`, `_flange`, `_hand`, `_grasp` in the shipped URDF).
//!
//! ```
//! use dgv_robot::kinematics::Kinematics;
//! let robot = urdf_rs::read_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/robots/dual_panda.urdf")).unwrap();
//! let fk = Kinematics::from_urdf(&robot).unwrap();
//! let mut frames = fk.frame_buffer();
//! fk.compute(&[0.0; 14], &mut frames);
//! let link1 = frames[fk.frame_index("arm0_link1").unwrap()];
//! assert!((link1.translation.z - (0.912 + 0.333)).abs() < 1e-12);
//! ```

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use dgv_ipc::limits::{ARM_COUNT, JOINTS_PER_ARM, JOINT_COUNT};

use crate::robot_description::RobotModelError;

/// One joint on a chain, producing the pose of its child link.
#[derive(Debug, Clone)]
struct Step {
    /// Index of the parent link's frame; `None` for the world.
    parent: Option<usize>,
    /// Joint origin in the parent frame.
    origin: Isometry3<f64>,
    /// Revolute axis and the joint-state index driving it; `None` for fixed joints.
    revolute: Option<(Unit<Vector3<f64>>, usize)>,
}

/// Forward kinematics of both arms.
#[derive(Debug, Clone)]
pub struct Kinematics {
    steps: Vec<Step>,
    names: Vec<String>,
    arm_of_frame: Vec<usize>,
}

fn isometry(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = pose.xyz.0;
    let [r, p, yaw] = pose.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, p, yaw),
    )
}

/// Name of the end link of arm `arm`'s chain.
pub fn grasp_link(arm: usize) -> String {
    format!("arm{arm}_grasp")
}

impl Kinematics {
    /// Builds the chains of both arms from a parsed URDF.
    pub fn from_urdf(robot: &urdf_rs::Robot) -> Result<Self, RobotModelError> {
        let mut steps = Vec::new();
        let mut names: Vec<String> = Vec::new();
        let mut arm_of_frame = Vec::new();
        for arm in 0..ARM_COUNT {
            // Walk from the grasp link up to the world, then replay downwards.
            let mut chain = Vec::new();
            let mut link = grasp_link(arm);
            while link != "world" {
                let joint = robot
                    .joints
                    .iter()
                    .find(|j| j.child.link == link)
                    .ok_or_else(|| RobotModelError::MissingJoint {
                        joint: format!("(a joint whose child is `{link}`, on the chain to world)"),
                    })?;
                chain.push(joint);
                link = joint.parent.link.clone();
                if chain.len() > 64 {
                    return Err(RobotModelError::MissingJoint {
                        joint: format!("(chain of arm{arm} does not reach `world`)"),
                    });
                }
            }
            chain.reverse();
            for joint in chain {
                let parent = names.iter().position(|n| *n == joint.parent.link);
                let revolute = match joint.joint_type {
                    urdf_rs::JointType::Fixed => None,
                    urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                        let index = (0..JOINT_COUNT)
                            .find(|&i| crate::robot_description::joint_name(i) == joint.name)
                            .filter(|i| i / JOINTS_PER_ARM == arm)
                            .ok_or_else(|| RobotModelError::BadLimit {
                                joint: joint.name.clone(),
                                limit: "name",
                                problem: format!("is a revolute joint on arm{arm}'s chain but not one of arm{arm}_joint1..7"),
                            })?;
                        let axis = Vector3::from(joint.axis.xyz.0);
                        let axis = Unit::try_new(axis, 1e-9).ok_or_else(|| RobotModelError::BadLimit {
                            joint: joint.name.clone(),
                            limit: "axis",
                            problem: "is zero".into(),
                        })?;
                        Some((axis, index))
                    }
                    _ => {
                        return Err(RobotModelError::BadLimit {
                            joint: joint.name.clone(),
                            limit: "type",
                            problem: "must be fixed, revolute or continuous".into(),
                        })
                    }
                };
                steps.push(Step {
                    parent,
                    origin: isometry(&joint.origin),
                    revolute,
                });
                names.push(joint.child.link.clone());
                arm_of_frame.push(arm);
            }
        }
        Ok(Self {
            steps,
            names,
            arm_of_frame,
        })
    }

    /// Number of frames computed (links on both chains).
    pub fn frame_count(&self) -> usize {
        self.steps.len()
    }

    /// Link name of each frame.
    pub fn frame_names(&self) -> &[String] {
        &self.names
    }

    /// Index of a link's frame.
    pub fn frame_index(&self, link: &str) -> Option<usize> {
        self.names.iter().position(|n| n == link)
    }

    /// Which arm a frame belongs to.
    pub fn arm_of_frame(&self, frame: usize) -> usize {
        self.arm_of_frame[frame]
    }

    /// A buffer of the right size for [`compute`](Self::compute) (allocate at start-up).
    pub fn frame_buffer(&self) -> Vec<Isometry3<f64>> {
        vec![Isometry3::identity(); self.steps.len()]
    }

    /// Raises `lever_arm_m[j]`, for every revolute joint j on the chain to `frame`, to a bound
    /// on how far from joint j's axis a point within `extent_m` of `frame`'s origin can lie, in
    /// any configuration: `extent_m` plus the lengths of the link offsets between them. A
    /// change Δq then moves such a point by at most Σ_j `lever_arm_m[j]`·|Δq_j|.
    pub fn bound_lever_arms(&self, frame: usize, extent_m: f64, lever_arm_m: &mut [f64; JOINT_COUNT]) {
        let mut frame = frame;
        let mut length_m = extent_m;
        loop {
            let step = &self.steps[frame];
            if let Some((_, j)) = step.revolute {
                lever_arm_m[j] = lever_arm_m[j].max(length_m);
            }
            length_m += step.origin.translation.vector.norm();
            match step.parent {
                Some(parent) => frame = parent,
                None => break,
            }
        }
    }

    /// Adds `scale` × the rate at which `point` (world, fixed to `frame`) moves along
    /// `direction` per unit rate of each revolute joint on the chain to `frame`, at the
    /// configuration whose poses are `frames`: `out[j] += scale · direction · (axis_j × (point −
    /// origin_j))`, axis and origin in the world frame. The other joints are left alone. With
    /// a pair's witness points and normal this is the gradient of its distance (m/rad).
    pub fn add_point_gradient(
        &self,
        frames: &[Isometry3<f64>],
        frame: usize,
        point: &Point3<f64>,
        direction: &Vector3<f64>,
        scale: f64,
        out: &mut [f64; JOINT_COUNT],
    ) {
        let mut frame = frame;
        loop {
            let step = &self.steps[frame];
            if let Some((axis, j)) = step.revolute {
                // The joint turns frame `frame` about `axis` in its own coordinates, which
                // the turn leaves where it is.
                let pose = &frames[frame];
                let axis_world = pose.rotation * axis.into_inner();
                let lever = point - Point3::from(pose.translation.vector);
                out[j] += scale * direction.dot(&axis_world.cross(&lever));
            }
            match step.parent {
                Some(parent) => frame = parent,
                None => break,
            }
        }
    }

    /// World poses of every frame for joint positions `q_rad`. `frames` must have
    /// [`frame_count`](Self::frame_count) entries. Allocates nothing.
    pub fn compute(&self, q_rad: &[f64; JOINT_COUNT], frames: &mut [Isometry3<f64>]) {
        assert_eq!(frames.len(), self.steps.len(), "frame buffer size");
        for (i, step) in self.steps.iter().enumerate() {
            let parent = step.parent.map_or(Isometry3::identity(), |p| frames[p]);
            let mut pose = parent * step.origin;
            if let Some((axis, index)) = step.revolute {
                pose *= UnitQuaternion::from_axis_angle(&axis, q_rad[index]);
            }
            frames[i] = pose;
        }
    }
}

/// A pose as the paper's joint-node feature f⁴: `[x, y, z, roll, pitch, yaw]` (m, rad).
pub fn pose_xyz_rpy(pose: &Isometry3<f64>) -> [f64; 6] {
    let (roll, pitch, yaw) = pose.rotation.euler_angles();
    let t = pose.translation.vector;
    [t.x, t.y, t.z, roll, pitch, yaw]
}
