//! Replaying a recorded episode (robosuite, scripted expert, perturbation; recorded with
//! `dgv record`) through the pipeline twice gives byte-identical ActionIncrements.

use std::path::Path;

use dgv_core::config::Config;
use dgv_core::dgv::model::{Architecture, ModelSpec};
use dgv_core::pipeline::CycleContext;
use dgv_ipc::{ActionIncrements, ActionProposal, PlannerStatus, Topic};
use dgv_recording::Recording;
use dgv_rt_tests::replay::{offer_recorded_input, Replay};

const FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/lift_expert_seed3.mcap");
const CONTACT_FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/fixtures/lift_dgv_contact_seed100000.mcap"
);
const SHIPPED_MODEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../configs/models/dgv_lift.safetensors"
);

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
    replay_with(recording, model, true).0
}

/// The published increments (and how many planned), and the cycles with a safety intervention.
fn replay_with(recording: &Recording, model: &Path, pair_culling: bool) -> ((Vec<Vec<u8>>, usize), usize) {
    let config = Config::from_toml_str(&format!("[model]\npath = \"{}\"\n", model.display()), None).unwrap();
    let mut replay = Replay::new(&config).unwrap();
    replay.pipeline.set_pair_culling(pair_culling);
    let mut intervened = 0;
    let mut published = Vec::new();
    let mut planned = 0;
    // Time is the recording's own (log time), so the replay does not depend on the clock.
    replay
        .plan_recorded_cycles(recording, false, |report, out, _| {
            planned += (report.status == PlannerStatus::Planning) as usize;
            intervened += report.safety_interventions.iter().any(|&n| n > 0) as usize;
            published.push(bytes(out).to_vec());
            // Each cycle plans into a zeroed message: nothing of the last one can carry over.
            *out = ActionIncrements::zeroed();
        })
        .unwrap_or_else(|t| panic!("a {t} that does not decode"));
    ((published, planned), intervened)
}

#[test]
fn culling_the_pairs_out_of_reach_changes_no_increment_of_a_contact_rich_episode() {
    // The shipped Lift model's episode with holds, slides and cuts near the pot.
    let recording = Recording::open(Path::new(CONTACT_FIXTURE)).unwrap();
    let model = Path::new(SHIPPED_MODEL);
    let ((culled, planned), intervened) = replay_with(&recording, model, true);
    let ((every, _), _) = replay_with(&recording, model, false);
    assert!(
        planned >= 200 && intervened >= 40,
        "{planned} planned, {intervened} with interventions"
    );
    assert_eq!(culled.len(), every.len());
    for (k, (a, b)) in culled.iter().zip(&every).enumerate() {
        assert!(a == b, "cycle {k} differs");
    }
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
        joint_velocity: true,
        grasp_offset: false,
        hand_geometry: false,
        bernoulli_gripper: false,
        readout_layers: 0,
        object_slots: false,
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

#[test]
fn a_recorded_proposal_replayed_through_the_proposal_path_reproduces_the_recorded_increments() {
    // The fixture was recorded with the scripted expert proposing and dgvd executing: it holds
    // the proposals, the joint states with the driver's commanded point, and dgvd's plans.
    let recording = Recording::open(Path::new(FIXTURE)).unwrap();
    let config = Config::from_toml_str("[planner]\nsource = \"proposal\"\n", None).unwrap();
    let Replay {
        mut pipeline,
        mut inputs,
        mut out,
    } = Replay::new(&config).unwrap();
    let (mut compared, mut recorded_plans) = (0, 0);
    for m in &recording.messages {
        let now = m.log_time_ns;
        if offer_recorded_input(&mut inputs, m)
            .unwrap_or_else(|t| panic!("a {t} that does not decode"))
            .is_some()
        {
            continue;
        }
        match m.topic {
            Topic::ActionProposal => {
                let _ = inputs.offer_proposal(&m.decode::<ActionProposal>().unwrap(), now);
            }
            Topic::ActionIncrements => {
                let recorded: ActionIncrements = m.decode().unwrap();
                if recorded.status != PlannerStatus::Planning.as_u32() {
                    continue;
                }
                recorded_plans += 1;
                // dgvd planned from these inputs only if the recorder saw them in its order.
                let same_inputs = inputs.joint_state().map(|s| s.sequence)
                    == Some(recorded.joint_state_sequence)
                    && inputs.priors().map(|p| p.sequence) == Some(recorded.priors_sequence);
                if !same_inputs {
                    continue;
                }
                let cycle = CycleContext {
                    cycle_sequence: recorded.cycle_sequence,
                    t0_ns: recorded.t0_ns,
                    now_ns: recorded.t0_ns,
                };
                *out = ActionIncrements::zeroed();
                let report = pipeline.plan(&cycle, &inputs, &mut out);
                assert_eq!(
                    report.status,
                    PlannerStatus::Planning,
                    "cycle {}",
                    recorded.cycle_sequence
                );
                assert_eq!(out.start_position_rad, recorded.start_position_rad);
                assert_eq!(out.sample_count, recorded.sample_count);
                assert_eq!(out.gripper_command, recorded.gripper_command);
                let n = out.sample_count as usize;
                assert_eq!(
                    out.position_increment_rad[..n],
                    recorded.position_increment_rad[..n],
                    "cycle {}",
                    recorded.cycle_sequence
                );
                assert_eq!(out.velocity_rad_s[..n], recorded.velocity_rad_s[..n]);
                compared += 1;
            }
            _ => {}
        }
    }
    assert!(recorded_plans >= 80, "{recorded_plans} recorded plans");
    assert!(
        compared * 2 >= recorded_plans,
        "only {compared} of {recorded_plans} plans had their inputs in recorded order"
    );
}
