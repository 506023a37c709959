//! Any bytes as a model file: refused with an error naming the tensor or key, or loaded —
//! and a loaded model, however wild its weights, drives the real pipeline (graph, network,
//! safety filter, ruckig) for a few cycles without a panic or an unsafe published message.
#![no_main]

mod common;

use common::*;
use dgv_core::dgv::model::ModelWeights;
use dgv_core::dgv::{graph_settings, DgvPlanner};
use dgv_core::inputs::{InputLimits, InputTracker};
use dgv_core::pipeline::Pipeline;
use dgv_robot::robot::RobotModel;
use dgv_ipc::{ActionIncrements, Arms, TaskCommand, TaskCommandKind};
use libfuzzer_sys::fuzz_target;

const MAX_MODEL_PARAMETERS: usize = 1 << 20;

fuzz_target!(|data: &[u8]| {
    let weights = match ModelWeights::from_bytes(data) {
        Ok(w) => w,
        Err(e) => {
            assert!(!e.to_string().is_empty());
            return;
        }
    };
    let spec = weights.spec;
    let parameters: usize = spec
        .tensor_shapes()
        .iter()
        .map(|(_, s)| s.iter().product::<usize>())
        .sum();
    if parameters > MAX_MODEL_PARAMETERS {
        return; // a valid but large model: slow to fuzz, nothing new to find
    }
    let mut config = config();
    config.graph.window = config.graph.window.min(spec.window);
    config.graph.max_objects = 8;
    let robot = RobotModel::load(&config.robot.urdf, config.graph.max_objects).expect("robot");
    let joints = robot.limits.clone();
    let planner = DgvPlanner::new(
        weights,
        config.graph.window,
        config.graph.max_objects,
        graph_settings(&config),
        robot,
    );
    let robot = RobotModel::load(&config.robot.urdf, config.graph.max_objects).expect("robot");
    let mut pipeline = Pipeline::new(&config, robot, Some(planner));
    let mut tracker = InputTracker::new(InputLimits::new(&config, joints.clone()));
    let mut out = Box::new(ActionIncrements::zeroed());
    let mut now = 1_000_000 * MS;
    tracker
        .offer_task_command(
            &TaskCommand::new(TaskCommandKind::Start, Arms::BOTH, 9, 1, now),
            now,
        )
        .unwrap();
    for cycle in 1..=4 {
        now += 50 * MS;
        tracker.offer_joint_state(&joint_state(cycle, now), now).unwrap();
        tracker.offer_priors(&priors(cycle, now), now).unwrap();
        plan_and_check(&mut pipeline, &tracker, &joints, cycle, now, &mut out);
    }
});
