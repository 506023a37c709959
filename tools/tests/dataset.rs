//! Episodes for training are what the episode itself published: the history a recorder
//! receives on joining (each topic's newest sample from before it started) is left out.

use std::path::PathBuf;

use dgv_core::config::Config;
use dgv_core::dgv::graph_settings;
use dgv_ipc::{ActionIncrements, Arms, JointState, TaskCommand, TaskCommandKind, Topic};
use dgv_recording::Recorder;
use dgv_robot::robot::RobotModel;
use dgv_tools::dataset::Episode;

const HOME: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

fn joint_state(sequence: u64, t_ns: u64, offset_rad: f64) -> JointState {
    let mut js = JointState::zeroed();
    js.sequence = sequence;
    js.timestamp_ns = t_ns;
    js.position_rad = core::array::from_fn(|j| HOME[j % 7] + offset_rad);
    js.arm_valid = [1, 1];
    js
}

fn applied(state: &JointState, t0_ns: u64, gripper: [f64; 2]) -> ActionIncrements {
    let mut a = ActionIncrements::zeroed();
    a.joint_state_sequence = state.sequence;
    a.t0_ns = t0_ns;
    a.start_position_rad = state.position_rad;
    a.sample_count = 1;
    a.position_increment_rad[0] = [0.001; 14];
    a.gripper_command = gripper;
    a
}

fn start(t_ns: u64, instruction: &str) -> TaskCommand {
    let mut c = TaskCommand::new(TaskCommandKind::Start, Arms::BOTH, 1, t_ns, t_ns);
    assert!(c.set_instruction(instruction));
    c
}

#[test]
fn the_previous_episodes_last_samples_a_recorder_receives_on_joining_are_not_training_samples() {
    let path: PathBuf = std::env::temp_dir().join(format!("dgv-dataset-{}.mcap", std::process::id()));
    let mut r = Recorder::create(&path, &Default::default()).unwrap();
    // History from the previous episode, published a second before this one started, then
    // this episode's own messages: its start command, three steps.
    let old = joint_state(900, 1_000_000, 0.3);
    r.write(
        Topic::TaskCommand,
        &start(500_000, "the previous task"),
        2_000_000_000,
    )
    .unwrap();
    r.write(Topic::JointState, &old, 2_000_000_000).unwrap();
    r.write(
        Topic::AppliedActions,
        &applied(&old, 1_000_000, [0.0, 1.0]),
        2_000_000_000,
    )
    .unwrap();
    let t0 = 2_000_000_000;
    r.write(Topic::TaskCommand, &start(t0, "lift the pot"), t0)
        .unwrap();
    let mut fresh = Vec::new();
    for k in 0..3u64 {
        let t = t0 + 1_000_000 + k * 50_000_000;
        let js = joint_state(k + 1, t, 0.01 * k as f64);
        r.write(Topic::JointState, &js, t).unwrap();
        r.write(Topic::AppliedActions, &applied(&js, t, [1.0, 1.0]), t + 1_000)
            .unwrap();
        fresh.push(js);
    }
    r.finish(Default::default()).unwrap();

    let config = Config::embedded_default().unwrap();
    let robot = RobotModel::load(&config.robot.urdf, config.graph.max_objects).unwrap();
    let episode = Episode::load(&path, robot, 8, config.graph.max_objects, graph_settings(&config)).unwrap();
    std::fs::remove_file(&path).ok();
    assert_eq!(episode.len(), 3, "only this episode's steps");
    assert_eq!(episode.instruction, "lift the pot");
    assert_eq!(episode.joint_states[0].sequence, 1);
    assert!(
        episode.gripper.iter().all(|g| *g == [1.0, 1.0]),
        "{:?}",
        episode.gripper
    );
}
