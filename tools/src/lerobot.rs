//! The observation and action of a LeRobot policy, one source for the exporter
//! (`dgv export --lerobot`) and the live observer (`dgv observe`) that feeds a LeRobot policy
//! driving dgvd (`tools/python/lerobot_policy.py`). The features are documented in
//! `docs/lerobot.md`.
//!
//! - `observation.state` ([`STATE_DIMS`]): the 14 measured joint positions (rad), the 2
//!   gripper widths (m), then per arm the grasp frame's position (m, world) and the first two
//!   columns of its rotation matrix (a continuous orientation, no wrap).
//! - `observation.environment_state` ([`environment_dims`]): the first `objects` objects of the
//!   newest priors, [`OBJECT_DIMS`] each (zero rows where there are fewer), then each hand's
//!   geometry against its nearest graspable object ([`hand_geometry`](dgv_core::dgv::graph::hand_geometry)).
//! - `action` ([`ACTION_DIMS`]): the label the DGV trainer fits for the step's first period
//!   ([`Episode::label`]): 14 joint position increments (rad per control period) and the 2
//!   gripper commands in [0, 1].
//!
//! ```
//! use dgv_tools::lerobot::{environment_dims, STATE_DIMS};
//! assert_eq!(STATE_DIMS, 14 + 2 + 2 * 9);
//! assert_eq!(environment_dims(4), 4 * 27 + 10);
//! ```

use dgv_core::dgv::graph::{GraphStep, HAND_GEOMETRY_DIMS, JOINT_FEATURES, JOINT_NODES_PER_ARM};
use dgv_core::dgv::model::ACTION_DIMS as DGV_ACTION_DIMS;
use dgv_ipc::codes::Affordance;
use dgv_ipc::limits::{AFFORDANCE_COUNT, ARM_COUNT, JOINTS_PER_ARM, JOINT_COUNT};
use dgv_ipc::{JointState, ObjectPrior, PerceptionPriors};
use nalgebra::UnitQuaternion;

use crate::dataset::Episode;

/// Values per hand pose: position (3) and the rotation matrix's first two columns (6).
pub const HAND_POSE_DIMS: usize = 9;
/// Width of `observation.state`.
pub const STATE_DIMS: usize = JOINT_COUNT + ARM_COUNT + ARM_COUNT * HAND_POSE_DIMS;
/// Values per object in `observation.environment_state`: present, class id, held_by, position
/// (3, m), quaternion `[qx qy qz qw]` with qw ≥ 0 (4), box (6, m), affordances (8), target,
/// alignment, confidence.
pub const OBJECT_DIMS: usize = 3 + 7 + 6 + AFFORDANCE_COUNT + 3;
/// Width of `action`: the DGV trainer's label row.
pub const ACTION_DIMS: usize = DGV_ACTION_DIMS;
/// Object slots when none are asked for.
pub const DEFAULT_OBJECTS: u16 = 4;

/// Width of `observation.environment_state` with `objects` object slots.
pub const fn environment_dims(objects: usize) -> usize {
    objects * OBJECT_DIMS + HAND_GEOMETRY_DIMS
}

/// `observation.state` of `state`, whose graph step (FK of the same state) is `step`.
pub fn observation_state(state: &JointState, step: &GraphStep, out: &mut [f32; STATE_DIMS]) {
    for (o, &q) in out.iter_mut().zip(&state.position_rad) {
        *o = q as f32;
    }
    for arm in 0..ARM_COUNT {
        out[JOINT_COUNT + arm] = state.gripper_width_m[arm] as f32;
        let node = arm * JOINT_NODES_PER_ARM + JOINTS_PER_ARM;
        let f = &step.joint_features[node * JOINT_FEATURES..node * JOINT_FEATURES + 6];
        let rotation =
            UnitQuaternion::from_euler_angles(f[3] as f64, f[4] as f64, f[5] as f64).to_rotation_matrix();
        let m = rotation.matrix();
        let pose = &mut out[JOINT_COUNT + ARM_COUNT + arm * HAND_POSE_DIMS..][..HAND_POSE_DIMS];
        pose[..3].copy_from_slice(&f[..3]);
        for c in 0..2 {
            for r in 0..3 {
                pose[3 + 3 * c + r] = m[(r, c)] as f32;
            }
        }
    }
}

/// `observation.environment_state`: the first `out.len() / OBJECT_DIMS` objects of `priors`
/// (rounded down; zero rows past the message's objects), then `step`'s hand geometry.
pub fn environment_state(priors: Option<&PerceptionPriors>, step: &GraphStep, out: &mut [f32]) {
    let objects = (out.len() - HAND_GEOMETRY_DIMS) / OBJECT_DIMS;
    out.fill(0.0);
    let seen = priors.map_or(&[][..], |p| p.objects());
    for (row, prior) in out.chunks_exact_mut(OBJECT_DIMS).take(objects).zip(seen) {
        object_row(prior, row);
    }
    out[objects * OBJECT_DIMS..].copy_from_slice(&step.hand_geometry);
}

fn object_row(prior: &ObjectPrior, row: &mut [f32]) {
    let sign = if prior.pose[6] < 0.0 { -1.0 } else { 1.0 };
    let mut k = 0;
    let mut put = |v: f64| {
        row[k] = v as f32;
        k += 1;
    };
    put(1.0);
    put(prior.class_id as f64);
    put(prior.held_by as f64);
    prior.pose[..3].iter().for_each(|&v| put(v));
    prior.pose[3..].iter().for_each(|&v| put(sign * v));
    prior.box_m.iter().for_each(|&v| put(v));
    prior.affordance.iter().for_each(|&v| put(v));
    put(prior.target as f64);
    put(prior.alignment);
    put(prior.confidence);
}

/// The names of `observation.state`'s values, in order.
pub fn state_names() -> Vec<String> {
    let mut names: Vec<String> = (0..JOINT_COUNT)
        .map(|j| format!("arm{}_joint{}_rad", j / JOINTS_PER_ARM, j % JOINTS_PER_ARM + 1))
        .collect();
    names.extend((0..ARM_COUNT).map(|a| format!("arm{a}_gripper_width_m")));
    for a in 0..ARM_COUNT {
        names.extend(["x_m", "y_m", "z_m"].map(|c| format!("arm{a}_grasp_{c}")));
        for c in ["x", "y"] {
            names.extend(["x", "y", "z"].map(|r| format!("arm{a}_grasp_axis_{c}_{r}")));
        }
    }
    names
}

/// The names of `observation.environment_state`'s values with `objects` object slots.
pub fn environment_names(objects: usize) -> Vec<String> {
    let mut fields: Vec<String> = [
        "present", "class_id", "held_by", "x_m", "y_m", "z_m", "qx", "qy", "qz", "qw",
    ]
    .map(String::from)
    .to_vec();
    fields.extend(["min_x_m", "min_y_m", "min_z_m", "max_x_m", "max_y_m", "max_z_m"].map(String::from));
    fields.extend(Affordance::ALL.iter().map(|a| format!("affordance_{}", a.name())));
    fields.extend(["target", "alignment", "confidence"].map(String::from));
    let mut names = Vec::with_capacity(environment_dims(objects));
    for o in 0..objects {
        names.extend(fields.iter().map(|f| format!("object{o}_{f}")));
    }
    for a in 0..ARM_COUNT {
        names.extend(
            ["x", "y", "z", "sin_2yaw", "cos_2yaw"].map(|c| format!("arm{a}_to_nearest_graspable_{c}")),
        );
    }
    names
}

/// The names of `action`'s values.
pub fn action_names() -> Vec<String> {
    let mut names: Vec<String> = (0..JOINT_COUNT)
        .map(|j| {
            format!(
                "arm{}_joint{}_increment_rad",
                j / JOINTS_PER_ARM,
                j % JOINTS_PER_ARM + 1
            )
        })
        .collect();
    names.extend((0..ARM_COUNT).map(|a| format!("arm{a}_gripper_command")));
    names
}

/// One episode's frames: `observation.state`, `observation.environment_state` and `action`,
/// one row per control step.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeFrames {
    /// `observation.state` rows.
    pub state: Vec<[f32; STATE_DIMS]>,
    /// `observation.environment_state` rows.
    pub environment_state: Vec<Vec<f32>>,
    /// `action` rows.
    pub action: Vec<[f32; ACTION_DIMS]>,
}

/// The frames of `episode` with `objects` object slots.
pub fn episode_frames(episode: &Episode, objects: usize) -> EpisodeFrames {
    let mut frames = EpisodeFrames {
        state: Vec::with_capacity(episode.len()),
        environment_state: Vec::with_capacity(episode.len()),
        action: Vec::with_capacity(episode.len()),
    };
    for t in 0..episode.len() {
        let step = &episode.steps[t];
        let mut state = [0.0; STATE_DIMS];
        observation_state(&episode.joint_states[t], step, &mut state);
        let priors = episode.priors_index[t].map(|i| &episode.priors_messages[i]);
        let mut environment = vec![0.0; environment_dims(objects)];
        environment_state(priors, step, &mut environment);
        let mut action = [0.0; ACTION_DIMS];
        episode.label(t, 1, &mut action);
        frames.state.push(state);
        frames.environment_state.push(environment);
        frames.action.push(action);
    }
    frames
}

#[cfg(test)]
mod tests {
    use super::*;
    use dgv_core::config::Config;
    use dgv_core::dgv::{graph_settings, GraphStage};
    use dgv_robot::robot::RobotModel;

    fn stage() -> GraphStage {
        let config = Config::embedded_default().unwrap();
        let robot = RobotModel::load(&config.robot.urdf, config.graph.max_objects).unwrap();
        GraphStage::new(1, config.graph.max_objects, graph_settings(&config), robot)
    }

    fn handle(id: u32, x: f64, qw: f64) -> ObjectPrior {
        let mut o = ObjectPrior::zeroed();
        o.id = id;
        o.class_id = 2;
        o.pose = [x, 0.1, 0.9, 0.0, 0.0, qw.signum() * (1.0 - qw * qw).sqrt(), qw];
        o.affordance[Affordance::Graspable as usize] = 0.95;
        o.confidence = 0.8;
        o
    }

    #[test]
    fn every_value_has_a_name() {
        assert_eq!(state_names().len(), STATE_DIMS);
        assert_eq!(environment_names(3).len(), environment_dims(3));
        assert_eq!(action_names().len(), ACTION_DIMS);
    }

    #[test]
    fn the_state_holds_the_joints_the_widths_and_orthonormal_grasp_frames() {
        let mut js = JointState::zeroed();
        js.position_rad = [
            0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.1, -0.6, 0.0, -2.2, 0.0, 1.6, 0.7,
        ];
        js.gripper_width_m = [0.08, 0.02];
        let mut stage = stage();
        let step = stage.push(&js, None);
        let mut state = [0.0; STATE_DIMS];
        observation_state(&js, step, &mut state);
        for (value, q) in state.iter().zip(js.position_rad) {
            assert_eq!(*value, q as f32);
        }
        assert_eq!(&state[JOINT_COUNT..JOINT_COUNT + 2], &[0.08, 0.02]);
        for arm in 0..ARM_COUNT {
            let pose = &state[JOINT_COUNT + ARM_COUNT + arm * HAND_POSE_DIMS..][..HAND_POSE_DIMS];
            let (x, y) = (&pose[3..6], &pose[6..9]);
            let dot = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(p, q)| p * q).sum::<f32>();
            assert!(
                (dot(x, x) - 1.0).abs() < 1e-5 && (dot(y, y) - 1.0).abs() < 1e-5 && dot(x, y).abs() < 1e-5
            );
        }
        // The two arms' hands are apart.
        let (a, b) = (&state[16..19], &state[25..28]);
        assert!(a.iter().zip(b).map(|(p, q)| (p - q).powi(2)).sum::<f32>().sqrt() > 0.2);
    }

    #[test]
    fn objects_fill_their_slots_in_order_with_a_canonical_quaternion_then_the_hand_geometry() {
        let mut priors = PerceptionPriors::zeroed();
        priors.object_count = 3;
        priors.objects[0] = handle(1, 0.0, 0.6);
        priors.objects[1] = handle(2, 0.2, -0.6); // the same rotation as +q
        priors.objects[2] = handle(3, 0.4, 1.0);
        let mut js = JointState::zeroed();
        js.position_rad[3] = -2.0;
        js.position_rad[10] = -2.0;
        let mut stage = stage();
        let step = stage.push(&js, Some(&priors));
        let mut env = vec![1.0; environment_dims(2)];
        environment_state(Some(&priors), step, &mut env);
        assert_eq!(&env[..3], &[1.0, 2.0, 0.0]);
        assert_eq!(env[3], 0.0);
        assert_eq!(env[OBJECT_DIMS + 3], 0.2);
        // q and −q: one encoding.
        assert_eq!(&env[6..10], &env[OBJECT_DIMS + 6..OBJECT_DIMS + 10]);
        assert!(env[OBJECT_DIMS + 9] > 0.0);
        assert_eq!(&env[2 * OBJECT_DIMS..], &step.hand_geometry[..]);
        assert!(step.hand_geometry.iter().any(|&v| v != 0.0));
        // Fewer objects than slots: zero rows.
        let mut wide = vec![1.0; environment_dims(5)];
        environment_state(Some(&priors), step, &mut wide);
        assert!(wide[3 * OBJECT_DIMS..5 * OBJECT_DIMS].iter().all(|&v| v == 0.0));
    }
}
