//! The DGV core: δ_v and the GAT fusion on hand-computed cases, the window ring, the
//! incremental (cached) path against a full recompute, the ablation switches, model files.

use dgv_core::dgv::graph::{perturbation_metric, EdgeKind, GraphSettings, JOINT_NODES, OBJECT_FEATURES};
use dgv_core::dgv::linalg::Dense;
use dgv_core::dgv::model::{Architecture, ModelError, ModelSpec, ModelWeights};
use dgv_core::dgv::network::gat_fuse;
use dgv_core::dgv::DgvPlanner;
use dgv_ipc::{JointState, PerceptionPriors};
use dgv_robot::robot::RobotModel;

const URDF: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../configs/robots/dual_panda.urdf"
);
const HOME: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

fn spec() -> ModelSpec {
    ModelSpec {
        architecture: Architecture::Dgv,
        hidden: 24,
        layers: 2,
        window: 8,
        modes: 4,
        horizon: 4,
        decoder_hidden: 48,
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

fn settings() -> GraphSettings {
    GraphSettings {
        perturbation_threshold: 0.05,
        operating_distance_m: 0.25,
        local_update: true,
        joint_object_edges: true,
        joint_velocity: true,
        grasp_offset: false,
        rebuild_period: 10,
    }
}

fn planner(spec: ModelSpec, settings: GraphSettings, window: usize) -> DgvPlanner {
    DgvPlanner::new(
        ModelWeights::random(spec, 7),
        window,
        32,
        settings,
        RobotModel::load(URDF.as_ref(), 32).unwrap(),
    )
}

fn state(k: u64) -> JointState {
    let mut s = JointState::zeroed();
    s.sequence = k;
    for j in 0..14 {
        s.position_rad[j] = HOME[j % 7] + 0.2 * ((k as f64) * 0.05 + j as f64).sin();
        s.velocity_rad_s[j] = 0.01 * ((k as f64) * 0.05 + j as f64).cos();
    }
    s.gripper_width_m = [0.04, 0.02];
    s.arm_valid = [1, 1];
    s
}

/// 16 objects near the arms' workspace; every 10 steps the target jumps 10 cm; object 5
/// vanishes at step 20 and returns at step 30; object 99 appears at step 25.
fn priors(k: u64) -> PerceptionPriors {
    let mut p = PerceptionPriors::zeroed();
    p.sequence = k;
    let mut n = 0;
    for i in 0..16u32 {
        if i == 5 && (20..30).contains(&k) {
            continue;
        }
        let o = &mut p.objects[n];
        o.id = i + 1;
        let jump = if i == 0 && (k / 10) % 2 == 1 { 0.1 } else { 0.0 };
        let noise = 0.002 * ((k + i as u64) as f64).sin();
        o.pose = [
            -0.3 + 0.04 * i as f64 + jump + noise,
            0.15 * ((i % 5) as f64 - 2.0),
            0.95,
            0.0,
            0.0,
            0.0,
            1.0,
        ];
        o.box_m = [-0.03, -0.03, -0.03, 0.03, 0.03, 0.03];
        o.affordance[0] = if i == 0 { 0.9 } else { 0.2 };
        o.alignment = if i == 0 { 0.9 } else { 0.1 };
        o.confidence = 0.9;
        o.target = (i == 0) as u8;
        n += 1;
    }
    if k >= 25 {
        let o = &mut p.objects[n];
        o.id = 99;
        o.pose = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        o.box_m = [-0.05, -0.05, -0.05, 0.05, 0.05, 0.05];
        o.confidence = 0.8;
        n += 1;
    }
    p.object_count = n as u32;
    p
}

#[test]
fn the_perturbation_metric_matches_a_hand_computed_case() {
    let mut before = [0.0f32; OBJECT_FEATURES];
    before[6] = 1.0; // qw
    before[7..13].copy_from_slice(&[-0.1, -0.1, -0.1, 0.1, 0.1, 0.1]);
    before[22] = 0.5; // α
    let mut now = before;
    now[0] += 0.03;
    now[1] += 0.04; // ‖Δp‖ = 0.05
    now[6] = -1.0; // -q is the same rotation: contributes 0
    now[10] += 0.02; // ‖Δf¹‖ = 0.02
    now[13] += 0.3;
    now[14] += 0.4; // ‖Δf²‖ = 0.5
    now[21] = 1.0; // Δf³ = 1
    now[22] = 0.7; // Δα = 0.2
    let delta = perturbation_metric(&now, &before);
    assert!((delta - 1.77).abs() < 1e-6, "{delta}");
    assert_eq!(perturbation_metric(&before, &before), 0.0);
}

#[test]
fn the_gat_fusion_matches_a_hand_computed_case() {
    // D = 2, W = I, a = [1, 0 | 0, 1]: e_vj = LeakyReLU(x_v[0] + h_j[1]).
    let w = Dense::new(&[1.0, 0.0, 0.0, 1.0], None, 2, 2);
    let a = [1.0, 0.0, 0.0, 1.0];
    let x_v = [1.0f32, 0.0];
    let h = [[0.0f32, 1.0], [0.0, -3.0]];
    let (mut wh, mut scores, mut out) = ([0.0; 6], [0.0; 3], [0.0; 2]);
    let n = gat_fuse(
        &x_v,
        &mut h.iter().map(|r| &r[..]),
        &w,
        &a,
        &mut wh,
        &mut scores,
        &mut out,
    );
    assert_eq!(n, 3);
    // e = [1 + 0, 1 + 1, LeakyReLU(1 - 3) = -0.4]
    let e = [1.0f64, 2.0, -0.4];
    let z: f64 = e.iter().map(|v| v.exp()).sum();
    let alpha: Vec<f64> = e.iter().map(|v| v.exp() / z).collect();
    let fused = [alpha[0] * 1.0, alpha[1] * 1.0 + alpha[2] * -3.0];
    let elu = |v: f64| if v > 0.0 { v } else { v.exp() - 1.0 };
    let expected = [1.0 + elu(fused[0]), 0.0 + elu(fused[1])];
    for i in 0..2 {
        assert!(
            (out[i] as f64 - expected[i]).abs() < 1e-6,
            "{out:?} vs {expected:?}"
        );
        assert!((scores[i] as f64 - alpha[i]).abs() < 1e-6);
    }
}

#[test]
fn the_window_drops_its_oldest_step() {
    let mut p = planner(spec(), settings(), 3);
    for k in 1..=5 {
        p.tick(&state(k), Some(&priors(k)), true);
    }
    let w = p.window();
    assert_eq!((w.len(), w.capacity(), w.pushed()), (3, 3, 5));
    // Joint node 0's sin q encodes the step: newest is step 5, oldest kept is step 3.
    for (lag, k) in [(0, 5), (1, 4), (2, 3)] {
        let q = state(k).position_rad[0];
        assert!(
            (w.step(lag).joint_features[8] - q.sin() as f32).abs() < 1e-6,
            "lag {lag}"
        );
    }
}

fn run_pair(spec: ModelSpec, settings: GraphSettings, steps: u64) -> (u64, usize, usize) {
    let mut cached = planner(spec, settings, 6);
    let mut full = planner(spec, settings, 6);
    let (mut worst, mut perturbed, mut counts) = (0.0f32, 0usize, std::collections::BTreeSet::new());
    for k in 1..=steps {
        let (s, pr) = (state(k), priors(k));
        let a = cached.tick(&s, Some(&pr), true).clone();
        let b = full.tick(&s, Some(&pr), false).clone();
        for (x, y) in a.actions.iter().zip(&b.actions) {
            assert!(x.is_finite());
            worst = worst.max((x - y).abs());
        }
        assert_eq!(a.mode, b.mode);
        perturbed += cached.window().step(0).perturbed_count();
        counts.insert(cached.window().step(0).object_count);
    }
    assert!(worst <= 1e-6, "cached vs full: {worst}");
    (steps, perturbed, counts.len())
}

#[test]
fn the_cached_path_equals_a_full_recompute_with_perturbations_appearing_and_vanishing_objects() {
    let (_, perturbed, distinct_counts) = run_pair(spec(), settings(), 45);
    assert!(perturbed >= 4, "target jumps, appearance, return: {perturbed}");
    assert!(distinct_counts >= 3, "object counts changed: {distinct_counts}");
    // And for every ablation.
    run_pair(
        ModelSpec {
            temporal: false,
            ..spec()
        },
        settings(),
        30,
    );
    run_pair(
        ModelSpec {
            local_update: false,
            ..spec()
        },
        GraphSettings {
            local_update: false,
            ..settings()
        },
        30,
    );
    run_pair(
        ModelSpec {
            joint_object_edges: false,
            ..spec()
        },
        GraphSettings {
            joint_object_edges: false,
            ..settings()
        },
        30,
    );
    run_pair(ModelSpec { modes: 1, ..spec() }, settings(), 30);
}

#[test]
fn without_joint_object_edges_no_joint_object_edge_exists() {
    let mut with = planner(spec(), settings(), 4);
    let mut without = planner(
        spec(),
        GraphSettings {
            joint_object_edges: false,
            ..settings()
        },
        4,
    );
    // Put an object right at arm 0's grasp point.
    let mut fk_frames = with.robot().kinematics.frame_buffer();
    with.robot()
        .kinematics
        .compute(&state(1).position_rad, &mut fk_frames);
    let g = fk_frames[with.robot().kinematics.frame_index("arm0_grasp").unwrap()]
        .translation
        .vector;
    let mut p = priors(1);
    p.objects[1].pose[..3].copy_from_slice(&[g.x, g.y, g.z]);
    with.tick(&state(1), Some(&p), true);
    without.tick(&state(1), Some(&p), true);
    let joint_object = |pl: &DgvPlanner| {
        pl.window()
            .step(0)
            .edges
            .iter()
            .filter(|e| matches!(e.kind, EdgeKind::ObjectToJoint | EdgeKind::JointToObject))
            .count()
    };
    assert!(joint_object(&with) > 0);
    assert_eq!(joint_object(&without), 0);
}

/// Outputs at step 50 after two different histories with the same object set (so only the
/// temporal path can tell them apart).
fn after_histories(spec: ModelSpec) -> (Vec<f32>, Vec<f32>) {
    let mut a = planner(spec, settings(), 4);
    let mut b = planner(spec, settings(), 4);
    for k in 31..=33 {
        a.tick(&state(k), Some(&priors(k)), true);
        b.tick(&state(k + 100), Some(&priors(k + 100)), true);
    }
    let x = a.tick(&state(50), Some(&priors(50)), true).actions.clone();
    let y = b.tick(&state(50), Some(&priors(50)), true).actions.clone();
    (x, y)
}

#[test]
fn without_temporal_modelling_the_history_does_not_matter() {
    let (x, y) = after_histories(ModelSpec {
        temporal: false,
        ..spec()
    });
    assert_eq!(x, y);
    let (x, y) = after_histories(spec());
    assert_ne!(x, y, "with temporal attention it does");
}

#[test]
fn without_the_local_update_a_jumped_target_is_taken_in_only_at_the_rebuild() {
    let s = GraphSettings {
        local_update: false,
        rebuild_period: 4,
        ..settings()
    };
    let mut p = planner(
        ModelSpec {
            local_update: false,
            ..spec()
        },
        s,
        4,
    );
    let mut pr = priors(0);
    let x0 = pr.objects[0].pose[0];
    p.tick(&state(1), Some(&pr), true); // step 0: a rebuild
    pr.objects[0].pose[0] = x0 + 0.1;
    for k in 2..=4 {
        p.tick(&state(k), Some(&pr), true);
        let seen = p.window().step(0).object(0)[0] as f64;
        assert!((seen - x0).abs() < 1e-6, "step {k}: the old position lingers");
    }
    p.tick(&state(5), Some(&pr), true); // pushed = 4: rebuild
    let seen = p.window().step(0).object(0)[0] as f64;
    assert!((seen - (x0 + 0.1)).abs() < 1e-6, "taken in at the rebuild");
    // With the local update it is taken in (and fused) at once.
    let mut q = planner(spec(), settings(), 4);
    let mut pr = priors(0);
    q.tick(&state(1), Some(&pr), true);
    pr.objects[0].pose[0] += 0.1;
    q.tick(&state(2), Some(&pr), true);
    assert!(q.window().step(0).perturbed[0]);
    assert!((q.window().step(0).object(0)[0] as f64 - pr.objects[0].pose[0]).abs() < 1e-6);
    assert_eq!(
        q.window().step(0).object_count + JOINT_NODES,
        q.window().step(0).node_count()
    );
}

#[test]
fn model_files_round_trip_and_bad_ones_are_refused_by_name() {
    let weights = ModelWeights::random(spec(), 3);
    let bytes = weights.to_bytes();
    assert_eq!(ModelWeights::from_bytes(&bytes).unwrap(), weights);

    // Metadata that disagrees with the tensors (same header length: "12" → "24").
    let mut wrong = ModelWeights::random(ModelSpec { hidden: 12, ..spec() }, 3).to_bytes();
    let at = wrong
        .windows(17)
        .position(|w| w == b"\"dgv.hidden\":\"12\"")
        .expect("metadata entry");
    wrong[at + 14..at + 16].copy_from_slice(b"24");
    match ModelWeights::from_bytes(&wrong) {
        Err(ModelError::Tensor { name, problem }) => assert!(
            problem.contains("has shape") && problem.contains("expected"),
            "{name}: {problem}"
        ),
        other => panic!("{other:?}"),
    }
    let err = ModelWeights::from_bytes(b"not a model").unwrap_err();
    assert!(matches!(err, ModelError::Format(_)), "{err}");
    let mut nan = weights.clone();
    nan.get_mut("gat.weight")[3] = f32::NAN;
    let err = ModelWeights::from_bytes(&nan.to_bytes()).unwrap_err();
    assert_eq!(
        err.to_string(),
        "model tensor `gat.weight` contains NaN or infinity"
    );
    let mut zero_std = weights;
    zero_std.get_mut("norm.action.std")[0] = 0.0;
    let err = ModelWeights::from_bytes(&zero_std.to_bytes()).unwrap_err();
    assert!(err.to_string().contains("norm.action.std"), "{err}");
}

#[test]
fn without_joint_velocity_the_joint_nodes_carry_no_velocity() {
    let s = state(3);
    let velocities = |settings: GraphSettings| -> Vec<f32> {
        let mut p = planner(spec(), settings, 4);
        p.push(&s, Some(&priors(3)));
        let step = p.window().step(0);
        (0..7).map(|j| step.joint_features[j * 12 + 10]).collect()
    };
    let with = velocities(settings());
    assert!(
        with.iter()
            .zip(&s.velocity_rad_s)
            .all(|(f, v)| (*f as f64 - v).abs() < 1e-6),
        "{with:?}"
    );
    assert!(with.iter().any(|f| *f != 0.0));
    let without = velocities(GraphSettings {
        joint_velocity: false,
        ..settings()
    });
    assert!(without.iter().all(|f| *f == 0.0), "{without:?}");
}

#[test]
fn with_grasp_offset_each_grasp_node_holds_its_offset_to_the_nearest_graspable_object() {
    let s = state(3);
    let mut pr = priors(3);
    pr.objects[7].affordance[0] = 0.95; // a second graspable object (id 8)
    let offsets = |settings: GraphSettings, priors: Option<&PerceptionPriors>| -> Vec<[f32; 2]> {
        let mut p = planner(spec(), settings, 4);
        p.push(&s, priors);
        let step = p.window().step(0);
        [7, 15]
            .iter()
            .map(|node| {
                [
                    step.joint_features[node * 12 + 9],
                    step.joint_features[node * 12 + 10],
                ]
            })
            .collect()
    };
    let on = GraphSettings {
        grasp_offset: true,
        ..settings()
    };
    let got = offsets(on, Some(&pr));
    let mut p = planner(spec(), on, 4);
    p.push(&s, Some(&pr));
    let step = p.window().step(0);
    for (arm, node) in [7usize, 15].into_iter().enumerate() {
        let hand = &step.joint_features[node * 12..node * 12 + 3];
        let offset = |o: usize| {
            let f = step.object(o);
            let (dx, dy, dz) = (hand[0] - f[0], hand[1] - f[1], hand[2] - f[2]);
            (
                (dx * dx + dy * dy + dz * dz).sqrt(),
                [(dx * dx + dy * dy).sqrt(), dz],
            )
        };
        let graspable: Vec<usize> = (0..step.object_count)
            .filter(|&o| step.object(o)[13] >= 0.5)
            .collect();
        assert_eq!(graspable.len(), 2);
        let nearest = graspable
            .iter()
            .map(|&o| offset(o))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap()
            .1;
        let got = got[arm];
        assert!(
            (got[0] - nearest[0]).abs() < 1e-5 && (got[1] - nearest[1]).abs() < 1e-5,
            "arm {arm}: {got:?} against {nearest:?}"
        );
        assert!(got[0] > 0.0 && got[0] < 1.0, "arm {arm}: {got:?}");
    }
    // No graspable object in view: the limit; switched off: zero, as before the switch.
    assert!(offsets(on, None).iter().all(|o| *o == [1.0, 0.0]));
    assert!(offsets(settings(), Some(&pr)).iter().all(|o| *o == [0.0, 0.0]));
}

#[test]
fn each_arms_hand_geometry_is_the_graspable_object_nearest_its_base_seen_from_its_grasp_frame() {
    use dgv_core::dgv::graph::{HAND_GEOMETRY_PER_ARM, HAND_GEOMETRY_SCALE_M};
    use nalgebra::{Rotation3, Vector3};
    let s = state(3);
    let robot = RobotModel::load(URDF.as_ref(), 32).unwrap();
    let mut frames = robot.kinematics.frame_buffer();
    robot.kinematics.compute(&s.position_rad, &mut frames);
    let base = |arm: usize| {
        frames[robot.kinematics.frame_index(&format!("arm{arm}_link0")).unwrap()]
            .translation
            .vector
    };
    let mut pr = priors(3);
    pr.objects[7].affordance[0] = 0.95; // a second graspable object (id 8)
                                        // Turn it 30° about z: its yaw enters the encoding.
    let half = 15f64.to_radians();
    pr.objects[7].pose[5] = half.sin();
    pr.objects[7].pose[6] = half.cos();
    let mut p = planner(spec(), settings(), 4);
    p.push(&s, Some(&pr));
    let step = p.window().step(0).clone();
    let mut hand_nearer_another = false;
    for (arm, node) in [7usize, 15].into_iter().enumerate() {
        let f = &step.joint_features[node * 12..node * 12 + 6];
        let hand = Vector3::new(f[0] as f64, f[1] as f64, f[2] as f64);
        let rotation = Rotation3::from_euler_angles(f[3] as f64, f[4] as f64, f[5] as f64);
        let g = &step.hand_geometry[arm * HAND_GEOMETRY_PER_ARM..(arm + 1) * HAND_GEOMETRY_PER_ARM];
        // Back into the world: the hand plus the grasp-frame vector lands on an object ...
        let seen =
            hand + rotation * Vector3::new(g[0] as f64, g[1] as f64, g[2] as f64) * HAND_GEOMETRY_SCALE_M;
        let graspable: Vec<usize> = (0..step.object_count)
            .filter(|&o| step.object(o)[13] >= 0.5)
            .collect();
        assert_eq!(graspable.len(), 2);
        let nearest_to = |from: Vector3<f64>| {
            let distance = |o: usize| {
                let f = step.object(o);
                (Vector3::new(f[0] as f64, f[1] as f64, f[2] as f64) - from).norm()
            };
            *graspable
                .iter()
                .min_by(|a, b| distance(**a).total_cmp(&distance(**b)))
                .unwrap()
        };
        let nearest = nearest_to(base(arm));
        // Here arm 0's hand is nearer the other part: the base, not the hand, decides.
        hand_nearer_another |= nearest_to(hand) != nearest;
        let o = step.object(nearest);
        let object = Vector3::new(o[0] as f64, o[1] as f64, o[2] as f64);
        assert!(
            (seen - object).norm() < 1e-5,
            "arm {arm}: {seen:?} against {object:?}"
        );
        // ... and the yaw pair is twice the object's yaw against the grasp frame's x axis.
        let object_yaw = if nearest == 7 { 2.0 * half } else { 0.0 };
        let x = rotation * Vector3::x();
        let relative = object_yaw - x.y.atan2(x.x);
        assert!(
            (g[3] as f64 - (2.0 * relative).sin()).abs() < 1e-5,
            "arm {arm}: {g:?}"
        );
        assert!(
            (g[4] as f64 - (2.0 * relative).cos()).abs() < 1e-5,
            "arm {arm}: {g:?}"
        );
    }
    assert!(hand_nearer_another, "the case tells the base from the hand");
    // Without a graspable object in view: all zero (no angle gives sin = cos = 0).
    let mut p = planner(spec(), settings(), 4);
    p.push(&s, None);
    assert!(p.window().step(0).hand_geometry.iter().all(|v| *v == 0.0));
}

#[test]
fn a_model_file_without_the_hand_geometry_and_gripper_keys_reads_as_trained_without_them() {
    // An older file: neither key.
    let bytes = ModelWeights::random(spec(), 3).to_bytes();
    let old = without_metadata_entry(&bytes, b"\"dgv.hand_geometry\":\"false\"");
    let old = without_metadata_entry(&old, b"\"dgv.gripper\":\"gmm\"");
    let spec_read = ModelWeights::from_bytes(&old).unwrap().spec;
    assert!(!spec_read.hand_geometry && !spec_read.bernoulli_gripper);
    // Both on round-trip; a file that claims neither but carries their tensors is refused,
    // naming the first tensor whose shape gives it away.
    let on = ModelSpec {
        hand_geometry: true,
        bernoulli_gripper: true,
        ..spec()
    };
    let bytes = ModelWeights::random(on, 3).to_bytes();
    let read = ModelWeights::from_bytes(&bytes).unwrap().spec;
    assert!(read.hand_geometry && read.bernoulli_gripper);
    let stripped = without_metadata_entry(&bytes, b"\"dgv.hand_geometry\":\"true\"");
    let e = ModelWeights::from_bytes(&stripped).unwrap_err().to_string();
    assert!(e.starts_with("model tensor `") && e.contains("expected"), "{e}");
}

#[test]
fn object_slots_round_trip_a_file_without_the_key_has_none_and_mlp_bc_refuses_them() {
    let with = ModelSpec {
        object_slots: true,
        ..spec()
    };
    let bytes = ModelWeights::random(with, 3).to_bytes();
    assert!(ModelWeights::from_bytes(&bytes).unwrap().spec.object_slots);
    let old = without_metadata_entry(
        &ModelWeights::random(spec(), 3).to_bytes(),
        b"\"dgv.object_slots\":\"false\"",
    );
    assert!(!ModelWeights::from_bytes(&old).unwrap().spec.object_slots);
    // The readout is wider with the slots: a file that hides them is refused by shape.
    let stripped = without_metadata_entry(&bytes, b"\"dgv.object_slots\":\"true\"");
    let e = ModelWeights::from_bytes(&stripped).unwrap_err().to_string();
    assert!(e.starts_with("model tensor `"), "{e}");
    let mlp = ModelSpec {
        architecture: Architecture::MlpBc,
        object_slots: true,
        ..spec()
    };
    let e = ModelWeights::from_bytes(&ModelWeights::random(mlp, 3).to_bytes()).unwrap_err();
    assert_eq!(
        e.to_string(),
        "model metadata `dgv.object_slots` must be false for architecture mlp_bc"
    );
}

#[test]
fn readout_layers_round_trip_and_a_file_without_the_key_has_none() {
    let with = ModelSpec {
        readout_layers: 2,
        ..spec()
    };
    let bytes = ModelWeights::random(with, 3).to_bytes();
    assert_eq!(ModelWeights::from_bytes(&bytes).unwrap().spec.readout_layers, 2);
    let plain = ModelWeights::random(spec(), 3).to_bytes();
    let old = without_metadata_entry(&plain, b"\"dgv.readout_layers\":\"0\"");
    assert_eq!(ModelWeights::from_bytes(&old).unwrap().spec.readout_layers, 0);
    // A file that claims none but carries the layers is refused, naming a layer's tensor.
    let stripped = without_metadata_entry(&bytes, b"\"dgv.readout_layers\":\"2\"");
    let e = ModelWeights::from_bytes(&stripped).unwrap_err().to_string();
    assert!(e.starts_with("model tensor `readout.mlp."), "{e}");
    // Out of range: the key and the allowed range are named.
    let key = b"\"dgv.readout_layers\":\"2\"";
    let at = bytes
        .windows(key.len())
        .position(|w| w == key)
        .expect("metadata entry");
    let mut too_many = bytes.clone();
    too_many[at + key.len() - 2] = b'9';
    let e = ModelWeights::from_bytes(&too_many).unwrap_err().to_string();
    assert_eq!(e, "model metadata `dgv.readout_layers` = 9 is out of range 0..=4");
}

/// `bytes` with the metadata entry `key` blanked. The metadata's order in the JSON header is
/// not fixed: the entry and the comma that separates it from its neighbour become spaces (same
/// length, so the offsets stay valid).
fn without_metadata_entry(bytes: &[u8], key: &[u8]) -> Vec<u8> {
    let at = bytes
        .windows(key.len())
        .position(|w| w == key)
        .expect("metadata entry");
    let (start, end) = if bytes[at + key.len()] == b',' {
        (at, at + key.len() + 1)
    } else {
        assert_eq!(bytes[at - 1], b',', "the entry has a neighbour");
        (at - 1, at + key.len())
    };
    let mut out = bytes.to_vec();
    out[start..end].fill(b' ');
    out
}

#[test]
fn a_model_file_without_the_grasp_offset_key_was_trained_without_it() {
    let on = ModelSpec {
        grasp_offset: true,
        ..spec()
    };
    let bytes = ModelWeights::random(on, 3).to_bytes();
    assert!(ModelWeights::from_bytes(&bytes).unwrap().spec.grasp_offset);
    let old = without_metadata_entry(&bytes, b"\"dgv.grasp_offset\":\"true\"");
    assert!(!ModelWeights::from_bytes(&old).unwrap().spec.grasp_offset);
}

#[test]
fn a_model_file_without_the_joint_velocity_key_was_trained_with_velocities() {
    let bytes = ModelWeights::random(spec(), 3).to_bytes();
    let old = without_metadata_entry(&bytes, b"\"dgv.joint_velocity\":\"true\"");
    let weights = ModelWeights::from_bytes(&old).unwrap();
    assert!(weights.spec.joint_velocity);
    let off = ModelWeights::random(
        ModelSpec {
            joint_velocity: false,
            ..spec()
        },
        3,
    )
    .to_bytes();
    assert!(!ModelWeights::from_bytes(&off).unwrap().spec.joint_velocity);
}

#[test]
fn the_ensembled_plan_is_the_mean_of_what_the_last_chunks_proposed_for_each_period() {
    let (h, dims) = (spec().horizon, 16);
    let mut plain = planner(spec(), settings(), 8);
    let mut blended = planner(spec(), settings(), 8);
    blended.set_ensemble(h, 0.0);
    let mut chunks: Vec<Vec<f32>> = Vec::new();
    for k in 1..=6u64 {
        let p = priors(k);
        chunks.push(plain.tick(&state(k), Some(&p), true).actions.clone());
        blended.push(&state(k), Some(&p));
        let got = blended.infer_blended(&state(k), k).to_vec();
        for step in 0..h {
            let ages = (0..h - step).filter(|&a| a < chunks.len());
            let n = ages.clone().count() as f32;
            for c in 0..dims {
                let want: f32 = ages
                    .clone()
                    .map(|a| chunks[chunks.len() - 1 - a][(step + a) * dims + c])
                    .sum::<f32>()
                    / n;
                let value = got[step * dims + c];
                assert!(
                    (value - want).abs() <= 1e-5 * want.abs().max(1.0),
                    "cycle {k} step {step} value {c}: {value} against {want}"
                );
            }
        }
    }
    // A reset (new task) forgets the kept chunks: the plan is the newest chunk again.
    blended.reset();
    plain.reset();
    let p = priors(7);
    let newest = plain.tick(&state(7), Some(&p), true).actions.clone();
    blended.push(&state(7), Some(&p));
    assert_eq!(blended.infer_blended(&state(7), 7), &newest[..]);
}
