//! `dgv train`: behavioural cloning of the DGV model (paper §4.4) with candle on the CPU.
//!
//! Recorded episodes ([`crate::dataset`]) are replayed through the daemon's own graph stage; the
//! network ([`net`]) is trained on the GMM negative log-likelihood of the normalized action
//! chunk, an L2 term that trains the MLP refinement toward the label, and the paper's L2
//! penalty on successive increments of the refined chunk. The split is by episode, the action
//! and feature normalization are fitted on the training episodes and stored in the model file,
//! `--seed` fixes initialization, split and batch order (so a run is deterministic), the best
//! epoch by validation NLL is kept (and written as soon as it is reached) and training stops after `patience` epochs without
//! improvement. Loss curves go to `<out>.csv` (one line per finished epoch) and `<out>.png`, a summary to `<out>.json`.
//!
//! Variants: the full model and the paper's ablations (w/o STG: no temporal attention; w/o
//! DSG: no GAT local update, perturbed objects enter only at the periodic rebuild; w/o JOC: no
//! joint–object edges; w/o DA: one GMM mode), and the MLP-BC baseline (the newest step's
//! features flattened through two ReLU layers, same GMM head and refinement).

pub mod net;

use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use dgv_core::config::Config;
use dgv_core::dgv::graph_settings;
use dgv_core::dgv::model::{ModelSpec, ModelWeights};
use dgv_robot::robot::RobotModel;

use crate::dataset::{episode_files, DatasetError, Episode};
use crate::plot::{Chart, Series};
use net::{loss, Batch, LossWeights, Normalization, TrainNet};

/// Which model the run trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// Every component.
    Full,
    /// w/o STG: no temporal attention.
    NoTemporal,
    /// w/o DSG: no GAT local subgraph update.
    NoLocalUpdate,
    /// w/o JOC: no joint–object edges.
    NoJointObject,
    /// w/o DA: a single GMM mode.
    SingleMode,
    /// The MLP-BC baseline (same inputs flattened, same GMM head).
    MlpBc,
}

impl Variant {
    /// Parses `full`, `no-stg`, `no-dsg`, `no-joc`, `no-da`, `mlp-bc`.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "full" => Self::Full,
            "no-stg" => Self::NoTemporal,
            "no-dsg" => Self::NoLocalUpdate,
            "no-joc" => Self::NoJointObject,
            "no-da" => Self::SingleMode,
            "mlp-bc" => Self::MlpBc,
            _ => return None,
        })
    }

    /// The spec of this variant from the full model's dimensions.
    pub fn apply(self, mut spec: ModelSpec) -> ModelSpec {
        match self {
            Self::Full => {}
            Self::NoTemporal => spec.temporal = false,
            Self::NoLocalUpdate => spec.local_update = false,
            Self::NoJointObject => spec.joint_object_edges = false,
            Self::SingleMode => spec.modes = 1,
            Self::MlpBc => spec.architecture = dgv_core::dgv::model::Architecture::MlpBc,
        }
        spec
    }
}

/// Everything a training run needs.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// Episode files or directories of them.
    pub data: Vec<PathBuf>,
    /// Output model file.
    pub out: PathBuf,
    /// Config (graph settings, window, max objects, URDF) — the one dgvd will run with.
    pub config: Config,
    /// Model dimensions and variant.
    pub spec: ModelSpec,
    /// Most epochs.
    pub epochs: usize,
    /// Stop after this many epochs without a better validation NLL.
    pub patience: usize,
    /// AdamW learning rate (the first epoch's, under a schedule).
    pub learning_rate: f64,
    /// How the learning rate changes over the epochs.
    pub learning_rate_schedule: LearningRateSchedule,
    /// Write the last epoch's weights instead of those with the best validation NLL.
    pub keep_last_epoch: bool,
    /// Episodes per optimizer step.
    pub batch_episodes: usize,
    /// Fraction of episodes held out for validation.
    pub validation_fraction: f64,
    /// Seed of initialization, split and batch order.
    pub seed: u64,
    /// Also train on failed episodes.
    pub include_failures: bool,
    /// The episodes' labels are the next steps' decisions
    /// ([`Episode::label_with_next_steps`]), not each step's decision chunk (recorded in the
    /// summary).
    pub next_step_labels: bool,
    /// Objective weights.
    pub loss_weights: LossWeights,
    /// Global gradient-norm clip.
    pub clip_norm: f64,
    /// Print a progress line on stderr.
    pub progress: bool,
}

/// How the learning rate changes over a run's epochs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LearningRateSchedule {
    /// The same rate every epoch.
    Constant,
    /// Half a cosine from the rate down to 0 over `epochs` (epoch e of E:
    /// `lr · (1 + cos(π·(e − 1)/E)) / 2`).
    Cosine,
}

impl LearningRateSchedule {
    /// `constant` or `cosine`.
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "constant" => Some(Self::Constant),
            "cosine" => Some(Self::Cosine),
            _ => None,
        }
    }

    /// The rate of epoch `epoch` (from 1) of `epochs`, starting from `learning_rate`.
    ///
    /// ```
    /// use dgv_tools::train::LearningRateSchedule::*;
    /// assert_eq!(Constant.rate(1e-3, 7, 10), 1e-3);
    /// assert_eq!(Cosine.rate(1e-3, 1, 10), 1e-3);
    /// assert!((Cosine.rate(1e-3, 6, 10) - 0.5e-3).abs() < 1e-12);
    /// ```
    pub fn rate(self, learning_rate: f64, epoch: usize, epochs: usize) -> f64 {
        match self {
            Self::Constant => learning_rate,
            Self::Cosine => {
                let progress = (epoch.saturating_sub(1)) as f64 / epochs.max(1) as f64;
                learning_rate * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos())
            }
        }
    }
}

/// Why a run failed.
#[derive(Debug)]
pub enum TrainError {
    /// The dataset.
    Data(DatasetError),
    /// A bad option.
    Option(String),
    /// candle.
    Tensor(candle_core::Error),
    /// Writing outputs.
    Io(PathBuf, std::io::Error),
}

impl fmt::Display for TrainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Data(e) => write!(f, "dataset: {e}"),
            Self::Option(e) => write!(f, "{e}"),
            Self::Tensor(e) => write!(f, "tensor: {e}"),
            Self::Io(p, e) => write!(f, "{}: {e}", p.display()),
        }
    }
}

impl std::error::Error for TrainError {}

impl From<candle_core::Error> for TrainError {
    fn from(e: candle_core::Error) -> Self {
        Self::Tensor(e)
    }
}

impl From<DatasetError> for TrainError {
    fn from(e: DatasetError) -> Self {
        Self::Data(e)
    }
}

/// One epoch's figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochRecord {
    /// 1-based.
    pub epoch: usize,
    /// Mean training objective.
    pub train_loss: f64,
    /// Mean training NLL (per action dimension).
    pub train_nll: f64,
    /// Validation NLL (per action dimension).
    pub validation_nll: f64,
    /// Validation refinement L2 (normalized units).
    pub validation_refine: f64,
    /// Wall time of the epoch (s).
    pub seconds: f64,
}

/// What a run produced.
#[derive(Debug, Clone)]
pub struct TrainReport {
    /// Per-epoch figures.
    pub epochs: Vec<EpochRecord>,
    /// The kept epoch.
    pub best_epoch: usize,
    /// Its validation NLL.
    pub best_validation_nll: f64,
    /// Episodes used for training / validation, and samples.
    pub train_episodes: usize,
    /// Validation episodes.
    pub validation_episodes: usize,
    /// Training samples.
    pub train_samples: usize,
    /// Whole run (s).
    pub wall_seconds: f64,
    /// The trained weights (also written to `out`).
    pub weights: ModelWeights,
}

/// `config` as dgvd runs a model of `spec`: its ablation switches and (at most) its window.
pub fn config_for_spec(config: &Config, spec: &ModelSpec) -> Config {
    let mut config = config.clone();
    config.model.temporal = Some(spec.temporal);
    config.model.local_update = Some(spec.local_update);
    config.model.joint_object_edges = Some(spec.joint_object_edges);
    config.model.joint_velocity = Some(spec.joint_velocity);
    config.model.grasp_offset = Some(spec.grasp_offset);
    config.graph.window = spec.window.min(config.graph.window);
    config
}

/// Loads the episodes of `data` (files or directories) replayed through the graph stage the
/// config implies for `spec` (the ablation switches change the graph); failed episodes only
/// with `include_failures`.
pub fn load_episodes(
    data: &[PathBuf],
    config: &Config,
    spec: &ModelSpec,
    include_failures: bool,
) -> Result<Vec<Episode>, TrainError> {
    let config = config_for_spec(config, spec);
    let settings = graph_settings(&config);
    let mut episodes = Vec::new();
    for path in episode_files(data)? {
        let robot = RobotModel::load(&config.robot.urdf, config.graph.max_objects)
            .map_err(|e| TrainError::Option(format!("robot.urdf: {e}")))?;
        let e = Episode::load(&path, robot, spec.window, config.graph.max_objects, settings)?;
        if e.success || include_failures {
            episodes.push(e);
        }
    }
    if episodes.is_empty() {
        return Err(TrainError::Data(DatasetError::Empty("no usable episode".into())));
    }
    Ok(episodes)
}

/// SplitMix64: seeded shuffles.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            let j = (self.next() % (i as u64 + 1)) as usize;
            v.swap(i, j);
        }
    }
}

fn scalar(t: &Tensor) -> Result<f64, TrainError> {
    Ok(t.to_dtype(DType::F64)?.to_scalar::<f64>()?)
}

/// Scales every gradient so the global norm is at most `max_norm`; returns the norm before.
pub fn clip_gradients(
    grads: &mut candle_core::backprop::GradStore,
    vars: &[candle_core::Var],
    max_norm: f64,
) -> Result<f64, TrainError> {
    let mut total = 0.0;
    for v in vars {
        if let Some(g) = grads.get(v.as_tensor()) {
            total += scalar(&g.sqr()?.sum_all()?)?;
        }
    }
    let norm = total.sqrt();
    if norm > max_norm && norm.is_finite() {
        let scale = max_norm / norm;
        for v in vars {
            if let Some(g) = grads.get(v.as_tensor()) {
                let scaled = (g * scale)?;
                grads.insert(v.as_tensor(), scaled);
            }
        }
    }
    Ok(norm)
}

/// Trains on already loaded `episodes` (see [`load_episodes`]) and writes the model file and
/// the curves.
pub fn train(options: &TrainOptions, episodes: &[Episode]) -> Result<TrainReport, TrainError> {
    let started = Instant::now();
    let spec = options.spec;
    if episodes.len() < 2 {
        return Err(TrainError::Data(DatasetError::Empty(format!(
            "{} usable episodes (need ≥ 2: one to train, one to validate)",
            episodes.len()
        ))));
    }
    if options.batch_episodes == 0 {
        return Err(TrainError::Option("--batch-episodes must be ≥ 1".into()));
    }
    if !(0.0..1.0).contains(&options.validation_fraction) {
        return Err(TrainError::Option(format!(
            "--validation-fraction = {} is out of range: allowed [0, 1)",
            options.validation_fraction
        )));
    }
    let mut rng = Rng(options.seed);
    let mut order: Vec<usize> = (0..episodes.len()).collect();
    rng.shuffle(&mut order);
    let validation_count =
        ((episodes.len() as f64 * options.validation_fraction).round() as usize).clamp(1, episodes.len() - 1);
    let (validation_ids, train_ids) = order.split_at(validation_count);
    let train_set: Vec<&Episode> = train_ids.iter().map(|&i| &episodes[i]).collect();
    let validation_set: Vec<&Episode> = validation_ids.iter().map(|&i| &episodes[i]).collect();
    let train_samples: usize = train_set.iter().map(|e| e.len()).sum();

    let norm = Normalization::fit(&train_set, spec.horizon);
    let mut weights = ModelWeights::random(spec, options.seed);
    norm.store(&mut weights);
    let device = Device::Cpu;
    let net = TrainNet::new(&weights, DType::F32, &device)?;
    let vars = net.all_vars();
    let mut optimizer = AdamW::new(
        vars.clone(),
        ParamsAdamW {
            lr: options.learning_rate,
            weight_decay: 1e-4,
            ..Default::default()
        },
    )?;
    let validation_batches: Vec<Batch> = validation_set
        .chunks(options.batch_episodes.max(8))
        .map(|chunk| Batch::new(chunk, &spec, &norm, DType::F32, &device))
        .collect::<Result<_, _>>()?;

    let csv_path = with_extension(&options.out, ".csv");
    if let Some(dir) = options.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| TrainError::Io(dir.into(), e))?;
    }
    let io_csv = |e| TrainError::Io(csv_path.clone(), e);
    let mut csv = std::fs::File::create(&csv_path).map_err(io_csv)?;
    writeln!(
        csv,
        "epoch,train_loss,train_nll,validation_nll,validation_refine,seconds"
    )
    .map_err(io_csv)?;
    let mut records = Vec::new();
    let mut best = (f64::INFINITY, 0usize);
    let mut best_weights = weights.clone();
    for epoch in 1..=options.epochs {
        let t_epoch = Instant::now();
        optimizer.set_learning_rate(options.learning_rate_schedule.rate(
            options.learning_rate,
            epoch,
            options.epochs,
        ));
        let mut shuffled = train_set.clone();
        rng.shuffle(&mut shuffled);
        let (mut sum_loss, mut sum_nll, mut seen) = (0.0, 0.0, 0usize);
        let batches = shuffled.len().div_ceil(options.batch_episodes);
        for (k, chunk) in shuffled.chunks(options.batch_episodes).enumerate() {
            let batch = Batch::new(chunk, &spec, &norm, DType::F32, &device)?;
            let forward = net.forward(&batch)?;
            let l = loss(&forward, &batch, spec.horizon, options.loss_weights)?;
            let mut grads = l.total.backward()?;
            clip_gradients(&mut grads, &vars, options.clip_norm)?;
            optimizer.step(&grads)?;
            let n = batch.samples;
            sum_loss += scalar(&l.total)? * n as f64;
            sum_nll += scalar(&l.nll)? * n as f64;
            seen += n;
            if options.progress {
                let done = (k + 1) * 30 / batches;
                eprint!(
                    "\repoch {epoch:>3}/{} [{}{}] {:>3}/{batches} loss {:+.4}   ",
                    options.epochs,
                    "#".repeat(done),
                    ".".repeat(30 - done),
                    k + 1,
                    sum_loss / seen as f64
                );
            }
        }
        let (mut v_nll, mut v_refine, mut v_n) = (0.0, 0.0, 0usize);
        for batch in &validation_batches {
            let forward = net.forward(batch)?;
            let l = loss(&forward, batch, spec.horizon, options.loss_weights)?;
            v_nll += scalar(&l.nll)? * batch.samples as f64;
            v_refine += scalar(&l.refine)? * batch.samples as f64;
            v_n += batch.samples;
        }
        let record = EpochRecord {
            epoch,
            train_loss: sum_loss / seen.max(1) as f64,
            train_nll: sum_nll / seen.max(1) as f64,
            validation_nll: v_nll / v_n.max(1) as f64,
            validation_refine: v_refine / v_n.max(1) as f64,
            seconds: t_epoch.elapsed().as_secs_f64(),
        };
        if options.progress {
            eprintln!(
                "\repoch {epoch:>3}/{}: train loss {:+.4} nll {:+.4} | val nll {:+.4} refine {:.4} | {:.1} s{}",
                options.epochs,
                record.train_loss,
                record.train_nll,
                record.validation_nll,
                record.validation_refine,
                record.seconds,
                if record.validation_nll < best.0 { " *" } else { "" }
            );
        }
        writeln!(
            csv,
            "{},{:.6},{:.6},{:.6},{:.6},{:.3}",
            record.epoch,
            record.train_loss,
            record.train_nll,
            record.validation_nll,
            record.validation_refine,
            record.seconds
        )
        .map_err(io_csv)?;
        records.push(record);
        if !record.validation_nll.is_finite() {
            return Err(TrainError::Option(format!(
                "validation NLL became {} at epoch {epoch}: lower --learning-rate",
                record.validation_nll
            )));
        }
        let improved = record.validation_nll < best.0;
        if improved {
            best = (record.validation_nll, epoch);
        }
        if improved || options.keep_last_epoch {
            net.store(&mut best_weights)?;
            // An interrupted run still leaves its model.
            best_weights
                .save(&options.out)
                .map_err(|e| TrainError::Io(options.out.clone(), e))?;
        }
        if !improved && epoch - best.1 >= options.patience {
            break;
        }
    }
    let report = TrainReport {
        epochs: records,
        best_epoch: best.1,
        best_validation_nll: best.0,
        train_episodes: train_set.len(),
        validation_episodes: validation_set.len(),
        train_samples,
        wall_seconds: started.elapsed().as_secs_f64(),
        weights: best_weights,
    };
    write_outputs(options, &report)?;
    Ok(report)
}

fn with_extension(path: &Path, ext: &str) -> PathBuf {
    let mut p = path.as_os_str().to_owned();
    p.push(ext);
    PathBuf::from(p)
}

fn write_outputs(options: &TrainOptions, report: &TrainReport) -> Result<(), TrainError> {
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |e| TrainError::Io(p, e)
    };
    report.weights.save(&options.out).map_err(io(&options.out))?;
    let png = with_extension(&options.out, ".png");
    let chart = Chart::new("dgv train: nll per action dim", "epoch", "nll")
        .series(Series::line(
            "train",
            report
                .epochs
                .iter()
                .map(|r| (r.epoch as f64, r.train_nll))
                .collect(),
        ))
        .series(Series::line(
            "validation",
            report
                .epochs
                .iter()
                .map(|r| (r.epoch as f64, r.validation_nll))
                .collect(),
        ));
    std::fs::write(&png, chart.to_png(640, 400)).map_err(io(&png))?;
    let json = with_extension(&options.out, ".json");
    let summary = serde_json::json!({
        "model": options.out.display().to_string(),
        "spec": format!("{:?}", options.spec),
        "seed": options.seed,
        "learning_rate": options.learning_rate,
        "learning_rate_schedule": format!("{:?}", options.learning_rate_schedule),
        "checkpoint": if options.keep_last_epoch { "last" } else { "best" },
        "labels": if options.next_step_labels { "next-steps" } else { "decision" },
        "data": options.data.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "train_episodes": report.train_episodes,
        "validation_episodes": report.validation_episodes,
        "train_samples": report.train_samples,
        "epochs_run": report.epochs.len(),
        "best_epoch": report.best_epoch,
        "best_validation_nll": report.best_validation_nll,
        "mean_epoch_seconds": report.epochs.iter().map(|r| r.seconds).sum::<f64>() / report.epochs.len().max(1) as f64,
        "wall_seconds": report.wall_seconds,
    });
    std::fs::write(&json, serde_json::to_string_pretty(&summary).expect("json")).map_err(io(&json))?;
    Ok(())
}

/// Open-loop agreement of a model with recorded episodes, computed through the daemon's own
/// planner (the runtime path, incremental): for the first step of every chunk, the coefficient
/// of determination R² of the joint increments, the mean cosine between predicted and
/// recorded increments per arm, and how often the gripper command is on the recorded side of
/// 0.5.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OpenLoopReport {
    /// Samples compared.
    pub samples: usize,
    /// R² of the 14 joint increments of the chunk's first step.
    pub joint_r2: f64,
    /// Mean cosine similarity of each arm's first increment with the label.
    pub joint_cosine: f64,
    /// Gripper commands on the right side of 0.5.
    pub gripper_agreement: f64,
    /// Per arm: mean cosine of its first increment with the label.
    pub arm_cosine: [f64; 2],
    /// Per arm: median of |predicted| / |label| of its first increment (1: the learner moves
    /// as fast as the demonstration; below 1 it crawls).
    pub arm_speed_ratio: [f64; 2],
    /// Per tenth of an episode (by step index), both arms: mean cosine.
    pub cosine_by_tenth: [f64; 10],
    /// R² of the copycat baseline: each step's label predicted by the previous step's label
    /// (what a policy that repeats its last motion scores open loop).
    pub previous_step_r2: f64,
    /// Mean cosine of the copycat baseline, per arm.
    pub previous_step_cosine: f64,
}

/// Runs `episodes` (loaded for `weights.spec`) through a [`DgvPlanner`] built as dgvd builds it.
pub fn evaluate_open_loop(
    weights: &ModelWeights,
    episodes: &[Episode],
    config: &Config,
) -> Result<OpenLoopReport, TrainError> {
    use dgv_core::dgv::DgvPlanner;
    use dgv_ipc::limits::{JOINTS_PER_ARM, JOINT_COUNT};
    let config = config_for_spec(config, &weights.spec);
    let robot = || {
        RobotModel::load(&config.robot.urdf, config.graph.max_objects)
            .map_err(|e| TrainError::Option(format!("robot.urdf: {e}")))
    };
    let mut planner = DgvPlanner::from_config(&config, weights.clone(), robot()?)
        .map_err(|e| TrainError::Option(e.to_string()))?;
    let mut label = vec![0.0f32; weights.spec.action_len()];
    let (mut n, mut sum, mut sum_sq, mut sse) = (0usize, [0.0f64; JOINT_COUNT], [0.0f64; JOINT_COUNT], 0.0);
    let (mut cosine, mut arms, mut gripper_ok) = (0.0, 0usize, 0usize);
    let (mut arm_cos, mut arm_n) = ([0.0f64; 2], [0usize; 2]);
    let mut ratios: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    let (mut tenth_cos, mut tenth_n) = ([0.0f64; 10], [0usize; 10]);
    let (mut copy_sse, mut copy_cos, mut copy_arms) = (0.0f64, 0.0f64, 0usize);
    let mut previous = [0.0f32; JOINT_COUNT];
    for e in episodes {
        planner.reset();
        for t in 0..e.len() {
            let priors = e.priors_index[t].map(|i| &e.priors_messages[i]);
            let chunk = planner.tick(&e.joint_states[t], priors, true);
            e.label(t, weights.spec.horizon, &mut label);
            if t > 0 {
                copy_sse += (0..JOINT_COUNT)
                    .map(|j| ((label[j] - previous[j]) as f64).powi(2))
                    .sum::<f64>();
                for arm in 0..2 {
                    let r = arm * JOINTS_PER_ARM..(arm + 1) * JOINTS_PER_ARM;
                    let (y, p) = (&label[r.clone()], &previous[r]);
                    let dot: f64 = y.iter().zip(p).map(|(a, b)| (a * b) as f64).sum();
                    let ny: f64 = y.iter().map(|a| (a * a) as f64).sum::<f64>().sqrt();
                    let np: f64 = p.iter().map(|a| (a * a) as f64).sum::<f64>().sqrt();
                    if ny > 1e-9 && np > 1e-9 {
                        copy_cos += dot / (ny * np);
                        copy_arms += 1;
                    }
                }
            }
            previous.copy_from_slice(&label[..JOINT_COUNT]);
            for j in 0..JOINT_COUNT {
                let (y, p) = (label[j] as f64, chunk.actions[j] as f64);
                sum[j] += y;
                sum_sq[j] += y * y;
                sse += (y - p).powi(2);
            }
            for arm in 0..2 {
                let r = arm * JOINTS_PER_ARM..(arm + 1) * JOINTS_PER_ARM;
                let (y, p) = (&label[r.clone()], &chunk.actions[r]);
                let dot: f64 = y.iter().zip(p).map(|(a, b)| (a * b) as f64).sum();
                let ny: f64 = y.iter().map(|a| (a * a) as f64).sum::<f64>().sqrt();
                let np: f64 = p.iter().map(|a| (a * a) as f64).sum::<f64>().sqrt();
                if ny > 1e-9 && np > 1e-9 {
                    let c = dot / (ny * np);
                    cosine += c;
                    arms += 1;
                    arm_cos[arm] += c;
                    arm_n[arm] += 1;
                    let tenth = (t * 10 / e.len()).min(9);
                    tenth_cos[tenth] += c;
                    tenth_n[tenth] += 1;
                }
                // Below 1 mrad per period the arm is all but still: its direction says little.
                if ny > 1e-3 {
                    ratios[arm].push(np / ny);
                }
                let g = JOINT_COUNT + arm;
                gripper_ok += usize::from((label[g] > 0.5) == (chunk.actions[g] > 0.5));
            }
            n += 1;
        }
    }
    let sst: f64 = (0..JOINT_COUNT)
        .map(|j| sum_sq[j] - sum[j] * sum[j] / n.max(1) as f64)
        .sum();
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    Ok(OpenLoopReport {
        samples: n,
        joint_r2: 1.0 - sse / sst.max(1e-12),
        joint_cosine: cosine / arms.max(1) as f64,
        gripper_agreement: gripper_ok as f64 / (2 * n).max(1) as f64,
        arm_cosine: [0, 1].map(|a| arm_cos[a] / arm_n[a].max(1) as f64),
        arm_speed_ratio: [median(&mut ratios[0]), median(&mut ratios[1])],
        cosine_by_tenth: std::array::from_fn(|k| tenth_cos[k] / tenth_n[k].max(1) as f64),
        // Over the same samples less each episode's first (which has no previous step).
        previous_step_r2: 1.0 - copy_sse / sst.max(1e-12),
        previous_step_cosine: copy_cos / copy_arms.max(1) as f64,
    })
}
