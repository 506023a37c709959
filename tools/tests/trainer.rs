//! The trainer against the runtime, and its gradient guards, on a recorded robosuite episode
//! (scripted expert with a mid-episode target displacement: `rt-tests/fixtures/`).

#![allow(clippy::needless_range_loop)]

use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use dgv_core::config::Config;
use dgv_core::dgv::graph_settings;
use dgv_core::dgv::model::{Architecture, ModelSpec, ModelWeights};
use dgv_core::dgv::DgvPlanner;
use dgv_robot::robot::RobotModel;
use dgv_tools::dataset::Episode;
use dgv_tools::train::net::{denormalized_actions, loss, Batch, LossWeights, Normalization, TrainNet};
use dgv_tools::train::{train, LearningRateSchedule, TrainOptions};

const FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../rt-tests/fixtures/lift_expert_seed3.mcap"
);

fn spec(hidden: usize, modes: usize, horizon: usize) -> ModelSpec {
    ModelSpec {
        architecture: Architecture::Dgv,
        hidden,
        layers: 2,
        window: 8,
        modes,
        horizon,
        decoder_hidden: 2 * hidden,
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

fn config() -> Config {
    Config::embedded_default().expect("embedded config")
}

fn robot(config: &Config) -> RobotModel {
    RobotModel::load(&config.robot.urdf, config.graph.max_objects).expect("urdf")
}

fn episode(spec: &ModelSpec) -> Episode {
    let mut c = config();
    c.model.local_update = Some(spec.local_update);
    c.model.joint_object_edges = Some(spec.joint_object_edges);
    Episode::load(
        Path::new(FIXTURE),
        robot(&c),
        spec.window,
        c.graph.max_objects,
        graph_settings(&c),
    )
    .expect("fixture episode")
}

const LOSS: LossWeights = LossWeights {
    refine: 1.0,
    smoothness: 0.1,
};

/// Runs the episode through the daemon's planner (incremental path) and the trainer's forward
/// pass with the same weights; returns the largest |ΔΠ| difference (rad) and mode agreement.
fn runtime_vs_trainer(spec: ModelSpec, seed: u64) -> (f32, usize, usize) {
    let e = episode(&spec);
    let norm = Normalization::fit(&[&e], spec.horizon);
    let mut weights = ModelWeights::random(spec, seed);
    norm.store(&mut weights);

    let c = config();
    let mut settings = graph_settings(&c);
    settings.local_update = spec.local_update;
    settings.joint_object_edges = spec.joint_object_edges;
    let mut planner = DgvPlanner::new(
        weights.clone(),
        spec.window,
        c.graph.max_objects,
        settings,
        robot(&c),
    );
    let net = TrainNet::new(&weights, DType::F32, &Device::Cpu).unwrap();
    let batch = Batch::new(&[&e], &spec, &norm, DType::F32, &Device::Cpu).unwrap();
    if spec.local_update && spec.architecture == Architecture::Dgv {
        assert!(
            batch.perturbed_objects() > 0,
            "the fixture exercises the GAT local update"
        );
    }
    let forward = net.forward(&batch).unwrap();
    let trained = denormalized_actions(&forward, &norm).unwrap();

    let (mut worst, mut same_mode) = (0.0f32, 0);
    for t in 0..e.len() {
        let priors = e.priors_index[t].map(|i| &e.priors_messages[i]);
        let chunk = planner.tick(&e.joint_states[t], priors, true);
        if chunk.mode == forward.mode[t] as usize {
            same_mode += 1;
            for (a, b) in chunk.actions.iter().zip(&trained[t]) {
                worst = worst.max((a - b).abs());
            }
        }
    }
    (worst, same_mode, e.len())
}

#[test]
fn trainer_forward_equals_the_runtime_planner_within_1e_5() {
    for (name, s) in [
        ("full", spec(16, 3, 4)),
        (
            "no-stg",
            ModelSpec {
                temporal: false,
                ..spec(16, 3, 4)
            },
        ),
        (
            "no-dsg",
            ModelSpec {
                local_update: false,
                ..spec(16, 3, 4)
            },
        ),
        (
            "no-joc",
            ModelSpec {
                joint_object_edges: false,
                ..spec(16, 3, 4)
            },
        ),
        ("no-da", spec(16, 1, 4)),
        (
            "mlp-bc",
            ModelSpec {
                architecture: Architecture::MlpBc,
                ..spec(32, 3, 4)
            },
        ),
        (
            "full + hand geometry",
            ModelSpec {
                hand_geometry: true,
                ..spec(16, 3, 4)
            },
        ),
        (
            "full + Bernoulli gripper",
            ModelSpec {
                bernoulli_gripper: true,
                ..spec(16, 3, 4)
            },
        ),
        (
            "no-stg + hand geometry + object slots",
            ModelSpec {
                temporal: false,
                hand_geometry: true,
                object_slots: true,
                ..spec(16, 3, 4)
            },
        ),
        (
            "full + object slots, no hand geometry",
            ModelSpec {
                object_slots: true,
                ..spec(16, 3, 4)
            },
        ),
        (
            "full + hand geometry + 2 readout layers",
            ModelSpec {
                hand_geometry: true,
                bernoulli_gripper: true,
                readout_layers: 2,
                ..spec(16, 3, 4)
            },
        ),
        (
            "mlp-bc + hand geometry",
            ModelSpec {
                architecture: Architecture::MlpBc,
                hand_geometry: true,
                ..spec(32, 3, 4)
            },
        ),
    ] {
        let (worst, same_mode, steps) = runtime_vs_trainer(s, 7);
        println!("{name}: {steps} steps, most likely mode equal on {same_mode}, max |ΔΠ_runtime − ΔΠ_trainer| = {worst:.3e} rad");
        assert!(
            same_mode * 100 >= steps * 99,
            "{name}: the mode differs on {} of {steps} steps",
            steps - same_mode
        );
        assert!(worst <= 1e-5, "{name}: runtime and trainer differ by {worst:e}");
    }
}

#[test]
fn the_fixture_episode_gives_both_arms_a_graspable_object_for_the_object_slots() {
    // Else the object-slot parity cases above would compare zeros only.
    let e = episode(&spec(16, 3, 4));
    let both = e
        .steps
        .iter()
        .filter(|st| st.hand_objects.iter().all(Option::is_some))
        .count();
    assert!(both * 2 >= e.len(), "{both} of {} steps", e.len());
}

fn assert_every_parameter_has_gradient(s: ModelSpec) {
    let e = episode(&s);
    let norm = Normalization::fit(&[&e], s.horizon);
    let mut w = ModelWeights::random(s, 3);
    norm.store(&mut w);
    let net = TrainNet::new(&w, DType::F32, &Device::Cpu).unwrap();
    let batch = Batch::new(&[&e], &s, &norm, DType::F32, &Device::Cpu).unwrap();
    let f = net.forward(&batch).unwrap();
    let l = loss(&f, &batch, s.horizon, LOSS).unwrap();
    let grads = l.total.backward().unwrap();
    let mut dead = Vec::new();
    for (name, var) in &net.vars {
        let g = grads.get(var.as_tensor());
        let norm = g.map_or(0.0, |g| {
            g.sqr().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap()
        });
        if !(norm > 0.0 && norm.is_finite()) {
            dead.push(format!("{name} (|g|² = {norm})"));
        }
    }
    assert!(
        dead.is_empty(),
        "{:?}: parameters without gradient: {dead:?}",
        s.architecture
    );
    assert_eq!(
        net.vars.len(),
        s.tensor_shapes().len() - 6,
        "every tensor but the 6 norm.* is trained"
    );
}

#[test]
fn every_parameter_receives_a_nonzero_gradient() {
    assert_every_parameter_has_gradient(spec(16, 3, 4));
    assert_every_parameter_has_gradient(ModelSpec {
        hand_geometry: true,
        bernoulli_gripper: true,
        readout_layers: 2,
        object_slots: true,
        ..spec(16, 3, 4)
    });
    assert_every_parameter_has_gradient(ModelSpec {
        architecture: Architecture::MlpBc,
        ..spec(32, 3, 4)
    });
}

#[test]
fn analytic_gradients_match_finite_differences_on_a_tiny_model() {
    let s = ModelSpec {
        decoder_hidden: 8,
        ..spec(4, 2, 2)
    };
    let mut e = episode(&s);
    // A short stretch around the perturbation keeps the f64 check fast.
    let first = e
        .steps
        .iter()
        .position(|st| st.perturbed_count() > 0)
        .expect("perturbed step");
    let from = first.saturating_sub(4);
    let to = (first + 6).min(e.len());
    for v in [
        &mut e.proprio as &mut dyn TruncateRange,
        &mut e.measured_rad,
        &mut e.step_rad,
        &mut e.decision_rad,
        &mut e.gripper,
    ] {
        v.keep(from, to);
    }
    e.steps = e.steps[from..to].to_vec();
    let norm = Normalization::fit(&[&e], s.horizon);
    let mut w = ModelWeights::random(s, 11);
    norm.store(&mut w);
    let net = TrainNet::new(&w, DType::F64, &Device::Cpu).unwrap();
    let batch = Batch::new(&[&e], &s, &norm, DType::F64, &Device::Cpu).unwrap();
    assert!(batch.perturbed_objects() > 0);
    let objective = |net: &TrainNet| -> f64 {
        let f = net.forward(&batch).unwrap();
        loss(&f, &batch, s.horizon, LOSS)
            .unwrap()
            .total
            .to_scalar::<f64>()
            .unwrap()
    };
    let f = net.forward(&batch).unwrap();
    let grads = loss(&f, &batch, s.horizon, LOSS)
        .unwrap()
        .total
        .backward()
        .unwrap();
    let eps = 1e-6;
    let (mut checked, mut worst) = (0, 0.0f64);
    for (name, var) in &net.vars {
        let analytic: Vec<f64> = grads
            .get(var.as_tensor())
            .expect("gradient")
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap();
        let original = var.as_tensor().copy().unwrap();
        let shape = original.shape().clone();
        let values: Vec<f64> = original.flatten_all().unwrap().to_vec1().unwrap();
        // Three entries per tensor: first, middle, last.
        for &i in &[0, values.len() / 2, values.len() - 1] {
            let probe = |delta: f64| {
                let mut v = values.clone();
                v[i] += delta;
                var.set(&Tensor::from_vec(v, shape.clone(), &Device::Cpu).unwrap())
                    .unwrap();
                objective(&net)
            };
            let numeric = (probe(eps) - probe(-eps)) / (2.0 * eps);
            var.set(&original).unwrap();
            let error = (numeric - analytic[i]).abs() / (numeric.abs() + analytic[i].abs()).max(1e-4);
            assert!(
                error < 1e-3,
                "{name}[{i}]: analytic {:.6e} vs finite difference {numeric:.6e}",
                analytic[i]
            );
            worst = worst.max(error);
            checked += 1;
        }
    }
    println!("{checked} gradient entries checked, worst relative error {worst:.2e}");
}

trait TruncateRange {
    fn keep(&mut self, from: usize, to: usize);
}

impl<T: Clone> TruncateRange for Vec<T> {
    fn keep(&mut self, from: usize, to: usize) {
        *self = self[from..to].to_vec();
    }
}

fn options(out: PathBuf, spec: ModelSpec, epochs: usize, seed: u64) -> TrainOptions {
    TrainOptions {
        data: vec![PathBuf::from(FIXTURE)],
        out,
        config: config(),
        spec,
        epochs,
        patience: epochs,
        learning_rate: 3e-3,
        learning_rate_schedule: LearningRateSchedule::Constant,
        keep_last_epoch: false,
        batch_episodes: 1,
        validation_fraction: 0.5,
        seed,
        next_step_labels: false,
        include_failures: false,
        loss_weights: LOSS,
        clip_norm: 5.0,
        progress: false,
    }
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dgv-trainer-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn one_episode_overfits_below_the_nll_bound() {
    let s = spec(16, 3, 4);
    let e = episode(&s);
    // The same episode trains and validates: the validation NLL is the training fit.
    let episodes = vec![e.clone(), e];
    let o = options(temp("overfit.safetensors"), s, 150, 5);
    let report = train(&o, &episodes).unwrap();
    let first = report.epochs[0].validation_nll;
    println!(
        "NLL per action dim: epoch 1 {first:.3} → best {:.3} (epoch {})",
        report.best_validation_nll, report.best_epoch
    );
    assert!(
        report.best_validation_nll < 0.0,
        "did not overfit: {}",
        report.best_validation_nll
    );
    assert!(
        report.best_validation_nll < first - 1.0,
        "NLL fell by less than 1 nat per dimension"
    );
    // The file dgvd loads holds the trained weights.
    let loaded = ModelWeights::load(&o.out).unwrap();
    assert_eq!(loaded, report.weights);
}

#[test]
fn the_same_seed_trains_the_same_weights() {
    let s = spec(8, 2, 2);
    let e = episode(&s);
    let episodes = vec![e.clone(), e];
    let a = temp("seed_a.safetensors");
    let b = temp("seed_b.safetensors");
    train(&options(a.clone(), s, 3, 9), &episodes).unwrap();
    train(&options(b.clone(), s, 3, 9), &episodes).unwrap();
    // Tensors and spec (the safetensors metadata map has no fixed order, so bytes may differ).
    assert_eq!(ModelWeights::load(&a).unwrap(), ModelWeights::load(&b).unwrap());
    let csv = std::fs::read_to_string(a.with_extension("safetensors.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4, "header + 3 epochs:\n{csv}");
    let png = std::fs::read(a.with_extension("safetensors.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}

#[test]
fn the_last_checkpoint_keeps_the_last_epoch_and_the_best_one_the_best_validation_epoch() {
    let s = spec(8, 2, 2);
    let e = episode(&s);
    // One episode trains, the other (a shorter cut of it) validates: their NLLs part ways.
    let mut cut = e.clone();
    let to = cut.len() / 3;
    for v in [
        &mut cut.proprio as &mut dyn TruncateRange,
        &mut cut.measured_rad,
        &mut cut.step_rad,
        &mut cut.decision_rad,
        &mut cut.gripper,
    ] {
        v.keep(0, to);
    }
    cut.steps.truncate(to);
    let episodes = vec![cut, e];
    let epochs = 16;
    let last_run = |name: &str, epochs: usize, seed: u64| {
        let path = temp(name);
        let mut o = options(path.clone(), s, epochs, seed);
        o.keep_last_epoch = true;
        let report = train(&o, &episodes).unwrap();
        assert_eq!(ModelWeights::load(&path).unwrap(), report.weights);
        report.weights
    };
    // A seed whose validation NLL is best before the last epoch (the training keeps fitting).
    let (seed, best) = (1..=8)
        .map(|seed| {
            let o = options(temp("checkpoint_best.safetensors"), s, epochs, seed);
            (seed, train(&o, &episodes).unwrap())
        })
        .find(|(_, best)| best.best_epoch < epochs)
        .expect("a run whose best validation epoch is not its last");
    let best_weights = ModelWeights::load(&temp("checkpoint_best.safetensors")).unwrap();
    assert_eq!(best_weights, best.weights);
    // The best file is what training with the last checkpoint writes after the best epoch …
    assert_eq!(
        last_run("checkpoint_to_best.safetensors", best.best_epoch, seed),
        best_weights
    );
    // … and after all the epochs it writes their last.
    assert_ne!(
        last_run("checkpoint_last.safetensors", epochs, seed),
        best_weights,
        "best epoch {} of {epochs}",
        best.best_epoch
    );
}

#[test]
fn a_decision_chunk_labels_its_own_step_and_an_executed_step_labels_the_steps_after_it() {
    let s = spec(8, 2, 4);
    let mut e = episode(&s);
    assert!(
        e.decision_rad.iter().all(|c| c.is_empty()),
        "the fixture predates decision chunks"
    );
    let h = 4;
    let mut label = vec![0.0f32; h * 16];
    // Executed steps: position k of step t's label is the step executed over period t + k.
    e.label(10, h, &mut label);
    for k in 0..h {
        assert_eq!(label[k * 16], e.step_rad[10 + k][0] as f32);
        assert_eq!(label[k * 16 + 14], e.gripper[10 + k][0] as f32);
    }
    // A decision chunk of 3 periods: its own steps, then zero, with its gripper command.
    let chunk: Vec<[f64; 14]> = (1..=3).map(|k| [0.01 * k as f64; 14]).collect();
    e.decision_rad[10] = chunk.clone();
    e.label(10, h, &mut label);
    for k in 0..h {
        let want = chunk.get(k).map_or(0.0, |c| c[5] as f32);
        assert_eq!(label[k * 16 + 5], want, "period {k}");
        assert_eq!(label[k * 16 + 15], e.gripper[10][1] as f32);
    }
}

#[test]
fn next_step_labels_take_each_later_steps_first_decision_step_instead_of_the_chunk() {
    let s = spec(8, 2, 4);
    let mut e = episode(&s);
    let h = 4;
    for t in 0..e.len() {
        e.decision_rad[t] = vec![[0.5 + t as f64; 14], [9.0; 14]];
        e.step_rad[t] = e.decision_rad[t][0];
    }
    let mut label = vec![0.0f32; h * 16];
    e.label(10, h, &mut label);
    assert_eq!(label[16], 9.0, "a decision chunk labels its own second period");
    e.label_with_next_steps();
    e.label(10, h, &mut label);
    for k in 0..h {
        assert_eq!(label[k * 16 + 3], (0.5 + (10 + k) as f64) as f32, "period {k}");
        assert_eq!(label[k * 16 + 14], e.gripper[10 + k][0] as f32);
    }
}
