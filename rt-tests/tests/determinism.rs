//! Replaying a recorded episode (robosuite, scripted expert, perturbation; recorded with
//! `dgv record`) through the pipeline twice gives byte-identical ActionIncrements.

use std::path::Path;

use dgv_daemon::config::Config;
use dgv_daemon::dgv::model::{Architecture, ModelSpec};
use dgv_daemon::inputs::{InputLimits, InputTracker};
use dgv_daemon::pipeline::CycleContext;
use dgv_daemon::runtime::build_pipeline;
use dgv_ipc::{ActionIncrements, JointState, PerceptionPriors, TaskCommand, Topic};
use dgv_tools::recording::Recording;

const FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/lift_expert_seed3.mcap");

fn bytes(m: &ActionIncrements) -> &[u8] {
    // SAFETY: repr(C) plain numbers without padding.
    unsafe {
        std::slice::from_raw_parts(
            (m as *const ActionIncrements).cast::<u8>(),
            size_of::<ActionIncrements>(),
        )
    }
}

fn replay(recording: &Recording, model: &Path) -> (Vec<Vec<u8>>, usize) {
    let config = Config::from_toml_str(&format!("[model]\npath = \"{}\"\n", model.display()), None).unwrap();
    let (mut pipeline, limits) = build_pipeline(&config).unwrap();
    let mut inputs = InputTracker::new(InputLimits::new(&config, limits));
    let mut out = Box::new(ActionIncrements::zeroed());
    let mut published = Vec::new();
    let mut planned = 0;
    for (cycle, m) in recording.messages.iter().enumerate() {
        // Time is the recording's own (log time), so the replay does not depend on the clock.
        let now = m.log_time_ns;
        match m.topic {
            Topic::JointState => {
                let _ = inputs.offer_joint_state(&m.decode::<JointState>().unwrap(), now);
            }
            Topic::PerceptionPriors => {
                let _ = inputs.offer_priors(&m.decode::<PerceptionPriors>().unwrap(), now);
                continue;
            }
            Topic::TaskCommand => {
                let _ = inputs.offer_task_command(&m.decode::<TaskCommand>().unwrap(), now);
                continue;
            }
            _ => continue,
        }
        *out = ActionIncrements::zeroed();
        let report = pipeline.plan(
            &CycleContext {
                cycle_sequence: cycle as u64,
                t0_ns: now,
                now_ns: now,
            },
            &inputs,
            &mut out,
        );
        planned += (report.status == dgv_ipc::PlannerStatus::Planning) as usize;
        published.push(bytes(&out).to_vec());
    }
    (published, planned)
}

#[test]
fn replaying_a_recorded_episode_twice_gives_byte_identical_increments() {
    let recording = Recording::open(Path::new(FIXTURE)).unwrap();
    assert_eq!(
        recording.metadata.get("task").map(String::as_str),
        Some("TwoArmLift")
    );
    let spec = ModelSpec {
        architecture: Architecture::Dgv,
        hidden: 32,
        layers: 2,
        window: 8,
        modes: 5,
        horizon: 8,
        decoder_hidden: 64,
        temporal: true,
        local_update: true,
        joint_object_edges: true,
    };
    let model = dgv_rt_tests::random_model_file(spec, 21, 0.01, "determinism");
    let (first, planned) = replay(&recording, &model);
    let (second, _) = replay(&recording, &model);
    assert!(first.len() >= 80, "{} cycles", first.len());
    assert!(planned >= 40, "the planning path ran: {planned}");
    assert_eq!(first.len(), second.len());
    for (k, (a, b)) in first.iter().zip(&second).enumerate() {
        assert!(a == b, "cycle {k} differs");
    }
}
