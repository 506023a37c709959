//! dgvd's GNN tick against the trainer's framework (candle, CPU, batch 1) on the same weights
//! and the steps of one recorded episode: the figure behind `bench-reference` and the candle
//! ratio of `bench-cycle`.

use std::path::Path;

use candle_core::{DType, Device};
use dgv_core::clock::monotonic_ns;
use dgv_core::config::Config;
use dgv_core::dgv::model::{ModelSpec, ModelWeights};
use dgv_core::dgv::{graph_settings, DgvPlanner};
use dgv_robot::robot::RobotModel;
use dgv_tools::dataset::Episode;
use dgv_tools::train::config_for_spec;
use dgv_tools::train::net::{Batch, Normalization, TrainNet};

/// Per-tick times (ns) of both, over `repeats` passes of the episode.
pub struct TickTimes {
    /// The model's dimensions.
    pub spec: ModelSpec,
    /// `DgvPlanner::tick`: graph stage + incremental inference, per recorded step.
    pub dgvd_ns: Vec<u64>,
    /// candle: the W-step window of the step as one batch, from its graphs to ΔΠ.
    pub candle_ns: Vec<u64>,
}

/// Times dgvd's `DgvPlanner::tick` and candle on the model file `model` and the joint
/// states and priors of the recording `recording`. dgvd's time includes its graph stage (FK,
/// collision, edges); candle gets the graphs already built, so the ratio favours candle.
pub fn tick_against_candle(model: &Path, recording: &Path, repeats: usize) -> Result<TickTimes, String> {
    let weights = ModelWeights::load(model).map_err(|e| format!("{}: {e}", model.display()))?;
    let spec = weights.spec;
    let config = config_for_spec(&Config::embedded_default().map_err(|e| e.to_string())?, &spec);
    let robot = || RobotModel::load(&config.robot.urdf, config.graph.max_objects).map_err(|e| e.to_string());
    let episode = Episode::load(
        recording,
        robot()?,
        spec.window,
        config.graph.max_objects,
        graph_settings(&config),
    )
    .map_err(|e| format!("{}: {e}", recording.display()))?;
    let norm = Normalization::from_weights(&weights);
    let net = TrainNet::new(&weights, DType::F32, &Device::Cpu).map_err(|e| e.to_string())?;
    let (mut dgvd_ns, mut candle_ns) = (Vec::new(), Vec::new());
    for _ in 0..repeats {
        let mut planner =
            DgvPlanner::from_config(&config, weights.clone(), robot()?).map_err(|e| e.to_string())?;
        for t in 0..episode.len() {
            let priors = episode.priors_index[t].map(|i| &episode.priors_messages[i]);
            let t0 = monotonic_ns();
            let chunk = planner.tick(&episode.joint_states[t], priors, true);
            std::hint::black_box(chunk.actions[0]);
            dgvd_ns.push(monotonic_ns() - t0);

            // candle: the window ending at t as one episode-batch; the newest row is ΔΠ(t).
            let from = (t + 1).saturating_sub(spec.window);
            let mut window = episode.clone();
            window.steps = episode.steps[from..=t].to_vec();
            window.proprio = episode.proprio[from..=t].to_vec();
            window.measured_rad = episode.measured_rad[from..=t].to_vec();
            window.step_rad = episode.step_rad[from..=t].to_vec();
            window.decision_rad = episode.decision_rad[from..=t].to_vec();
            window.gripper = episode.gripper[from..=t].to_vec();
            let t1 = monotonic_ns();
            let batch =
                Batch::new(&[&window], &spec, &norm, DType::F32, &Device::Cpu).map_err(|e| e.to_string())?;
            let forward = net.forward(&batch).map_err(|e| e.to_string())?;
            let last: Vec<f32> = forward
                .refined
                .get(window.len() - 1)
                .and_then(|row| row.to_vec1())
                .map_err(|e| e.to_string())?;
            std::hint::black_box(last[0]);
            candle_ns.push(monotonic_ns() - t1);
        }
    }
    Ok(TickTimes {
        spec,
        dgvd_ns,
        candle_ns,
    })
}
