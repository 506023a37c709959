//! # dgv-robot — what the planner knows about the arms
//!
//! Loaded once at start-up from one URDF: joint limits ([`robot_description`]), forward
//! kinematics of both chains ([`kinematics`]), the link-capsule collision model and its
//! queries ([`collision`], with the segment–box distance in [`segment_box`]). [`robot`]
//! bundles the three. Nothing here allocates after loading, and nothing here knows IPC.
//!
//! ```
//! use dgv_robot::robot::RobotModel;
//!
//! let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/robots/dual_panda.urdf");
//! let robot = RobotModel::load(urdf.as_ref(), 8).unwrap();
//! // Panda joint 4 bends one way only.
//! assert!(robot.limits.position_max_rad[3] < 0.0);
//! ```

pub mod collision;
pub mod kinematics;
pub mod robot;
pub mod robot_description;
pub mod segment_box;
