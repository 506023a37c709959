//! `dgv train`: Train a DGV model on recorded episodes.

use super::Error;

use std::path::PathBuf;

use dgv_core::config::Config;

/// Arguments of `dgv train`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Episode files (.mcap) or directories of them (from `record_demos.py` / `dgv record`).
    #[arg(required = true)]
    data: Vec<PathBuf>,
    /// Output model file (safetensors); curves go to <out>.csv / <out>.png, a summary to <out>.json.
    #[arg(long)]
    out: PathBuf,
    /// Config the model will run under (window, graph settings, URDF); the embedded default when absent.
    #[arg(long)]
    config: Option<PathBuf>,
    /// full, no-stg, no-dsg, no-joc, no-da (the paper's ablations) or mlp-bc (the baseline).
    #[arg(long, default_value = "full")]
    variant: String,
    /// Zero the joint nodes' velocity features (with the no-stg variant: a policy of the
    /// current state alone, which cannot copy the previous motion).
    #[arg(long)]
    no_joint_velocity: bool,
    /// Give each grasp node its horizontal distance and height to the nearest graspable object
    /// (features 9 and 10; the model's metadata `dgv.grasp_offset`, dgvd's `model.grasp_offset`).
    #[arg(long)]
    grasp_offset: bool,
    /// Give the readout each arm's grasp node in a slot of its own and both hands' geometry
    /// against their nearest graspable objects: the vector in the grasp frame and the relative
    /// yaw, continuously encoded (the model's metadata `dgv.hand_geometry`; dgvd reads it from
    /// the model file, no config key).
    #[arg(long)]
    hand_geometry: bool,
    /// Decide each gripper with a Bernoulli head of its own, trained with cross-entropy
    /// (closed where P ≥ 0.5; the model's metadata `dgv.gripper = bernoulli`), instead of the
    /// GMM's gripper dimensions.
    #[arg(long)]
    bernoulli_gripper: bool,
    /// What step k of a chunk label is: `decision` (step k of the expert's decision chunk at
    /// t, docs/labels.md) or `next-steps` (the first step of the decision at t + k: the path
    /// the expert went on to follow, as the LeRobot baselines are labelled).
    #[arg(long, default_value = "decision")]
    labels: String,
    /// Hidden width D.
    #[arg(long, default_value_t = 32)]
    hidden: usize,
    /// Spatial GCN layers L.
    #[arg(long, default_value_t = 2)]
    layers: usize,
    /// GMM modes M (the no-da variant uses 1).
    #[arg(long, default_value_t = 5)]
    modes: usize,
    /// Action chunk length H (steps).
    #[arg(long, default_value_t = 4)]
    horizon: usize,
    /// Hidden width of the decoder and refinement MLPs.
    #[arg(long, default_value_t = 128)]
    decoder_hidden: usize,
    /// ReLU layers of width `--decoder-hidden` between the DGV graph readout and the heads
    /// (the model's metadata `dgv.readout_layers`; 0 for MLP-BC, which has its own two).
    #[arg(long, default_value_t = 0)]
    readout_layers: usize,
    /// The DGV readout also gets each arm's nearest graspable object (the node its hand
    /// geometry describes) in a slot of its own (the model's metadata `dgv.object_slots`).
    #[arg(long)]
    object_slots: bool,
    /// Most epochs.
    #[arg(long, default_value_t = 60)]
    epochs: usize,
    /// Early stopping: epochs without a better validation NLL.
    #[arg(long, default_value_t = 8)]
    patience: usize,
    /// AdamW learning rate.
    #[arg(long, default_value_t = 1e-3)]
    learning_rate: f64,
    /// Learning-rate schedule over the epochs: constant, or cosine (from --learning-rate
    /// down to 0 at --epochs).
    #[arg(long, default_value = "constant")]
    lr_schedule: String,
    /// Which epoch's weights the model file gets: best (the best validation NLL) or last.
    #[arg(long, default_value = "best")]
    checkpoint: String,
    /// Episodes per optimizer step.
    #[arg(long, default_value_t = 4)]
    batch_episodes: usize,
    /// Fraction of episodes held out for validation.
    #[arg(long, default_value_t = 0.1)]
    validation_fraction: f64,
    /// Weight of the refinement L2 term.
    #[arg(long, default_value_t = 1.0)]
    refine_weight: f64,
    /// Weight of the L2 penalty on successive increments.
    #[arg(long, default_value_t = 0.1)]
    smoothness_weight: f64,
    /// Global gradient-norm clip.
    #[arg(long, default_value_t = 5.0)]
    clip_norm: f64,
    /// Also train on failed episodes.
    #[arg(long)]
    include_failures: bool,
    /// Seed of initialization, split and batch order.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}
pub fn exec(args: &Args) -> Result<(), Error> {
    train(args)
}

fn train(args: &Args) -> Result<(), Error> {
    use dgv_core::dgv::model::{Architecture, ModelSpec, MAX_READOUT_LAYERS};
    use dgv_tools::train::{self as t, net::LossWeights, TrainOptions, Variant};
    let config = match &args.config {
        Some(path) => Config::from_file(path)?,
        None => Config::embedded_default()?,
    };
    let variant = Variant::parse(&args.variant).ok_or_else(|| {
        format!(
            "--variant `{}` is unknown: allowed full, no-stg, no-dsg, no-joc, no-da, mlp-bc",
            args.variant
        )
    })?;
    let learning_rate_schedule = t::LearningRateSchedule::parse(&args.lr_schedule).ok_or_else(|| {
        format!(
            "--lr-schedule `{}` is unknown: allowed constant, cosine",
            args.lr_schedule
        )
    })?;
    let next_step_labels = match args.labels.as_str() {
        "decision" => false,
        "next-steps" => true,
        other => return Err(format!("--labels `{other}` is unknown: allowed decision, next-steps").into()),
    };
    let keep_last_epoch = match args.checkpoint.as_str() {
        "best" => false,
        "last" => true,
        other => return Err(format!("--checkpoint `{other}` is unknown: allowed best, last").into()),
    };
    for (name, value, lo, hi) in [
        ("--hidden", args.hidden, 1, 1024),
        ("--layers", args.layers, 1, 8),
        ("--modes", args.modes, 1, 64),
        ("--horizon", args.horizon, 1, 64),
        ("--decoder-hidden", args.decoder_hidden, 1, 4096),
        ("--epochs", args.epochs, 1, 100_000),
        ("--patience", args.patience, 1, 100_000),
        ("--batch-episodes", args.batch_episodes, 1, 100_000),
        ("--readout-layers", args.readout_layers, 0, MAX_READOUT_LAYERS),
    ] {
        if !(lo..=hi).contains(&value) {
            return Err(format!("{name} = {value} is out of range: allowed {lo}..={hi}").into());
        }
    }
    let spec = variant.apply(ModelSpec {
        architecture: Architecture::Dgv,
        hidden: args.hidden,
        layers: args.layers,
        window: config.graph.window,
        modes: args.modes,
        horizon: args.horizon,
        decoder_hidden: args.decoder_hidden,
        temporal: true,
        local_update: true,
        joint_object_edges: true,
        joint_velocity: !args.no_joint_velocity,
        grasp_offset: args.grasp_offset,
        hand_geometry: args.hand_geometry,
        bernoulli_gripper: args.bernoulli_gripper,
        readout_layers: args.readout_layers,
        object_slots: args.object_slots,
    });
    if spec.architecture == Architecture::MlpBc && spec.object_slots {
        return Err("--object-slots is for the DGV variants: MLP-BC reads its objects in fixed slots".into());
    }
    if spec.architecture == Architecture::MlpBc && spec.readout_layers > 0 {
        return Err(format!(
            "--readout-layers = {} is out of range for --variant mlp-bc: allowed 0 (MLP-BC has its own two layers)",
            spec.readout_layers
        )
        .into());
    }
    let options = TrainOptions {
        data: args.data.clone(),
        out: args.out.clone(),
        config,
        spec,
        epochs: args.epochs,
        patience: args.patience,
        learning_rate: args.learning_rate,
        learning_rate_schedule,
        keep_last_epoch,
        batch_episodes: args.batch_episodes,
        validation_fraction: args.validation_fraction,
        seed: args.seed,
        include_failures: args.include_failures,
        next_step_labels,
        loss_weights: LossWeights {
            refine: args.refine_weight,
            smoothness: args.smoothness_weight,
        },
        clip_norm: args.clip_norm,
        progress: !args.quiet,
    };
    let t_load = std::time::Instant::now();
    let mut episodes = t::load_episodes(
        &options.data,
        &options.config,
        &options.spec,
        options.include_failures,
    )?;
    if next_step_labels {
        episodes.iter_mut().for_each(|e| e.label_with_next_steps());
    }
    let samples: usize = episodes.iter().map(|e| e.len()).sum();
    eprintln!(
        "dgv train: {} episodes, {samples} samples, graphs built in {:.1} s; {spec:?}",
        episodes.len(),
        t_load.elapsed().as_secs_f64()
    );
    let report = t::train(&options, &episodes)?;
    let mean_epoch = report.epochs.iter().map(|r| r.seconds).sum::<f64>() / report.epochs.len() as f64;
    println!(
        "trained {}: {} epochs ({:.1} s/epoch, {:.0} s in all), best epoch {} with validation NLL {:.4}; \
         {} train / {} validation episodes, {} train samples",
        args.out.display(),
        report.epochs.len(),
        mean_epoch,
        report.wall_seconds,
        report.best_epoch,
        report.best_validation_nll,
        report.train_episodes,
        report.validation_episodes,
        report.train_samples
    );
    Ok(())
}
