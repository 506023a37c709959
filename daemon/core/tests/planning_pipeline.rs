//! The pipeline with a DGV model: priors + joint states → graph window → local update → GNN →
//! safety filter → ruckig → ActionIncrements, and the start-up checks of model files.

// Joint-indexed loops over parallel limit arrays read better than zipped iterators here.
#![allow(clippy::needless_range_loop)]

use dgv_core::config::{AblationSwitches, Config};
use dgv_core::dgv::model::{Architecture, ModelSpec, ModelWeights};
use dgv_core::inputs::{InputLimits, InputTracker};
use dgv_core::pipeline::{CycleContext, Pipeline};
use dgv_core::startup::{build_pipeline, BuildError};
use dgv_ipc::{
    ActionIncrements, Arms, JointState, PerceptionPriors, PlannerStatus, StatusReason, TaskCommand,
    TaskCommandKind,
};

const MS: u64 = 1_000_000;
const HOME: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

fn spec() -> ModelSpec {
    ModelSpec {
        architecture: Architecture::Dgv,
        hidden: 16,
        layers: 2,
        window: 8,
        modes: 3,
        horizon: 4,
        decoder_hidden: 32,
        temporal: true,
        local_update: true,
        joint_object_edges: true,
        joint_velocity: true,
        grasp_offset: false,
        hand_geometry: false,
        bernoulli_gripper: false,
        readout_layers: 0,
        object_slots: false,
    }
}

fn model_file(name: &str, spec: ModelSpec, scale_actions: f32) -> std::path::PathBuf {
    let mut w = ModelWeights::random(spec, 11);
    for v in w.get_mut("norm.action.std") {
        *v = scale_actions;
    }
    let path = std::env::temp_dir().join(format!("dgv-{}-{name}.safetensors", std::process::id()));
    w.save(&path).unwrap();
    path
}

fn config_with(model: &std::path::Path, extra: &str) -> Result<Config, dgv_core::config::ConfigError> {
    Config::from_toml_str(&format!("[model]\npath = \"{}\"\n{extra}", model.display()), None)
}

fn state(k: u64, t: u64) -> JointState {
    let mut s = JointState::zeroed();
    s.sequence = k;
    s.timestamp_ns = t;
    s.position_rad = core::array::from_fn(|j| HOME[j % 7]);
    s.gripper_width_m = [0.04, 0.04];
    s.arm_valid = [1, 1];
    s
}

fn priors(k: u64, t: u64) -> PerceptionPriors {
    let mut p = PerceptionPriors::zeroed();
    p.sequence = k;
    p.timestamp_ns = t;
    p.object_count = 3;
    for (i, o) in p.objects[..3].iter_mut().enumerate() {
        o.id = i as u32 + 1;
        o.pose = [
            0.1 * i as f64 + if k > 20 { 0.1 } else { 0.0 },
            0.0,
            0.85,
            0.0,
            0.0,
            0.0,
            1.0,
        ];
        o.box_m = [-0.03, -0.03, -0.03, 0.03, 0.03, 0.03];
        o.confidence = 0.9;
        o.alignment = 0.5;
        o.target = (i == 0) as u8;
    }
    p
}

#[test]
fn with_a_model_the_pipeline_plans_within_the_limits_and_reports_every_stage() {
    let path = model_file("plan", spec(), 0.02);
    let config = config_with(&path, "").unwrap();
    let (mut pipeline, limits) = build_pipeline(&config).unwrap();
    let mut inputs = InputTracker::new(InputLimits::new(&config, limits.clone()));
    inputs
        .offer_task_command(&TaskCommand::new(TaskCommandKind::Start, Arms::BOTH, 3, 1, 0), 0)
        .unwrap();
    let mut out = ActionIncrements::zeroed();
    let mut perturbed_seen = 0;
    for k in 1..=40u64 {
        let t = 1_000 * MS + k * 50 * MS;
        inputs.offer_joint_state(&state(k, t), t).unwrap();
        inputs.offer_priors(&priors(k, t), t).unwrap();
        let report = pipeline.plan(
            &CycleContext {
                cycle_sequence: k,
                t0_ns: t,
                now_ns: t,
            },
            &inputs,
            &mut out,
        );
        assert_eq!(
            report.status,
            PlannerStatus::Planning,
            "cycle {k}: {:?}",
            report.reason
        );
        assert_eq!(PlannerStatus::from_u32(out.status), Some(PlannerStatus::Planning));
        // Two periods through the chunk, then the brake to standstill.
        let n = out.sample_count as usize;
        assert!((100..=200).contains(&n), "{n} samples");
        assert!(out.velocity_rad_s[n - 1].iter().all(|v| *v == 0.0));
        perturbed_seen += report.perturbed_node_count;
        assert!(report.stage_compute_ns[dgv_ipc::Stage::Gnn as usize] > 0);
        assert!(report.stage_compute_ns[dgv_ipc::Stage::TimeParameterization as usize] > 0);
        // Published samples: velocities and accelerations within the URDF limits.
        let mut previous = [0.0; 14];
        for s in 0..out.sample_count as usize {
            for j in 0..14 {
                let v = out.velocity_rad_s[s][j];
                assert!(v.abs() <= limits.velocity_max_rad_s[j] + 1e-9);
                assert!(((v - previous[j]) / 1e-3).abs() <= limits.acceleration_max_rad_s2[j] * 1.001 + 1e-6);
            }
            previous = out.velocity_rad_s[s];
        }
        assert!(out.gripper_command.iter().all(|g| (0.0..=1.0).contains(g)));
    }
    assert!(
        perturbed_seen >= 3,
        "the objects' jump at cycle 21 was detected: {perturbed_seen}"
    );
}

#[test]
fn a_single_arm_task_leaves_the_other_arm_still() {
    let path = model_file("onearm", spec(), 0.05);
    let config = config_with(&path, "").unwrap();
    let (mut pipeline, limits) = build_pipeline(&config).unwrap();
    let mut inputs = InputTracker::new(InputLimits::new(&config, limits));
    inputs
        .offer_task_command(&TaskCommand::new(TaskCommandKind::Start, Arms::RIGHT, 0, 1, 0), 0)
        .unwrap();
    let mut out = ActionIncrements::zeroed();
    let mut moved = 0.0f64;
    for k in 1..=5u64 {
        let t = 1_000 * MS + k * 50 * MS;
        inputs.offer_joint_state(&state(k, t), t).unwrap();
        pipeline.plan(
            &CycleContext {
                cycle_sequence: k,
                t0_ns: t,
                now_ns: t,
            },
            &inputs,
            &mut out,
        );
        for s in 0..out.sample_count as usize {
            assert!(
                out.position_increment_rad[s][..7].iter().all(|d| *d == 0.0),
                "arm 0 not in the task"
            );
            moved += out.position_increment_rad[s][7..]
                .iter()
                .map(|d| d.abs())
                .sum::<f64>();
        }
    }
    assert!(moved > 0.0, "arm 1 moves");
}

#[test]
fn a_config_that_leaves_the_ablation_switches_unset_runs_the_model_as_it_was_trained() {
    let trained = ModelSpec {
        temporal: false,
        joint_velocity: false,
        grasp_offset: true,
        ..spec()
    };
    let file = model_file("unset", trained, 0.02);
    let config = config_with(&file, "").unwrap();
    assert_eq!(config.model.temporal, None);
    assert!(
        build_pipeline(&config).is_ok(),
        "the switches come from the model file"
    );
    // The graph is built as the model was trained: no velocities, the grasp offset on.
    let switches = config.model.switches_over(AblationSwitches {
        temporal: trained.temporal,
        local_update: trained.local_update,
        joint_object_edges: trained.joint_object_edges,
        joint_velocity: trained.joint_velocity,
        grasp_offset: trained.grasp_offset,
    });
    let settings = dgv_core::dgv::graph_settings_with(&config, switches);
    assert!(!settings.joint_velocity && settings.grasp_offset);
    // A switch that is set must still be a boolean.
    let err = config_with(&file, "temporal = 1").expect_err("refused");
    assert!(err.to_string().contains("`model.temporal`"), "{err}");
}

#[test]
fn a_model_file_that_disagrees_with_the_config_is_refused_naming_the_key() {
    let no_stg = model_file(
        "nostg",
        ModelSpec {
            temporal: false,
            ..spec()
        },
        0.02,
    );
    let err = build_pipeline(&config_with(&no_stg, "temporal = true").unwrap())
        .err()
        .expect("refused");
    assert!(matches!(err, BuildError::Config(_)), "{err}");
    assert!(
        err.to_string()
            .contains("`model.temporal` = true is out of range: allowed false only"),
        "{err}"
    );
    assert!(build_pipeline(&config_with(&no_stg, "temporal = false").unwrap()).is_ok());

    let no_velocity = model_file(
        "novel",
        ModelSpec {
            joint_velocity: false,
            ..spec()
        },
        0.02,
    );
    let err = build_pipeline(&config_with(&no_velocity, "joint_velocity = true").unwrap())
        .err()
        .expect("refused");
    assert!(
        err.to_string()
            .contains("`model.joint_velocity` = true is out of range: allowed false only"),
        "{err}"
    );
    assert!(build_pipeline(&config_with(&no_velocity, "joint_velocity = false").unwrap()).is_ok());

    // Velocities and the grasp offset are node features MLP-BC reads too: a mismatch is
    // refused for either architecture.
    for architecture in [Architecture::Dgv, Architecture::MlpBc] {
        for (key, trained) in [
            (
                "joint_velocity",
                ModelSpec {
                    architecture,
                    joint_velocity: false,
                    ..spec()
                },
            ),
            (
                "grasp_offset",
                ModelSpec {
                    architecture,
                    grasp_offset: true,
                    ..spec()
                },
            ),
        ] {
            let file = model_file(key, trained, 0.02);
            let trained_value = key == "grasp_offset";
            let contrary = format!("{key} = {}", !trained_value);
            let err = build_pipeline(&config_with(&file, &contrary).unwrap())
                .err()
                .expect("refused");
            assert!(
                err.to_string().contains(&format!(
                    "`model.{key}` = {} is out of range: allowed {trained_value} only",
                    !trained_value
                )),
                "{architecture:?}: {err}"
            );
            let matching = format!("{key} = {trained_value}");
            assert!(build_pipeline(&config_with(&file, &matching).unwrap()).is_ok());
        }
    }

    let small = model_file("small", ModelSpec { window: 4, ..spec() }, 0.02);
    let err = build_pipeline(&config_with(&small, "").unwrap())
        .err()
        .expect("refused");
    assert!(
        err.to_string()
            .contains("`graph.window` = 8 is out of range: allowed 1..=4"),
        "{err}"
    );

    let horizon = spec().horizon;
    let err = build_pipeline(
        &config_with(
            &no_stg,
            &format!("temporal = false\nensemble_chunks = {}", horizon + 1),
        )
        .unwrap(),
    )
    .err()
    .expect("refused");
    assert!(
        err.to_string().contains(&format!(
            "`model.ensemble_chunks` = {} is out of range: allowed 1..={horizon} (the model's horizon",
            horizon + 1
        )),
        "{err}"
    );

    let corrupt = std::env::temp_dir().join(format!("dgv-{}-corrupt.safetensors", std::process::id()));
    std::fs::write(&corrupt, b"\x10\x00\x00\x00\x00\x00\x00\x00{not json at all}").unwrap();
    let err = build_pipeline(&config_with(&corrupt, "").unwrap())
        .err()
        .expect("refused");
    assert!(
        err.to_string()
            .starts_with("model file is not a valid safetensors file"),
        "{err}"
    );
}

#[test]
fn without_a_model_the_pipeline_still_holds() {
    let config = Config::embedded_default().unwrap();
    let (mut pipeline, limits) = build_pipeline(&config).unwrap();
    let inputs = InputTracker::new(InputLimits::new(&config, limits));
    let mut out = ActionIncrements::zeroed();
    let r = pipeline.plan(
        &CycleContext {
            cycle_sequence: 1,
            t0_ns: 0,
            now_ns: 0,
        },
        &inputs,
        &mut out,
    );
    assert_eq!(
        (r.status, r.reason),
        (PlannerStatus::Hold, StatusReason::JointStateMissing)
    );
    let _ = Pipeline::samples_per_message(&pipeline);
}
