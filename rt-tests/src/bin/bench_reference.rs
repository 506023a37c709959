//! The runtime against the trainer's framework on the same model and inputs: per planning
//! cycle, dgvd's allocation-free `DgvPlanner::tick` (graph stage + incremental inference)
//! next to candle (CPU, batch 1) computing the same ΔΠ from the same graphs — the W-step
//! window of the cycle as one batch, which is what a framework has to do without dgvd's
//! per-step cache. Both run on the committed robosuite episode; the ratio is the figure. The
//! dgvd time includes its graph stage (FK, collision, edges); candle gets the graphs already
//! built and is timed from them (index tensors) to ΔΠ, so the ratio favours candle.
//!
//! ```text
//! cargo run --release -p dgv-rt-tests --bin bench-reference [-- --model configs/models/dgv_lift.safetensors --repeats 5 --out DIR]
//! ```

use std::path::Path;

use candle_core::{DType, Device};
use dgv_daemon::clock::monotonic_ns;
use dgv_daemon::config::Config;
use dgv_daemon::dgv::model::ModelWeights;
use dgv_daemon::dgv::{graph_settings, DgvPlanner};
use dgv_daemon::robot::RobotModel;
use dgv_rt_tests::LatencySummary;
use dgv_tools::train::config_for_spec;
use dgv_tools::train::dataset::Episode;
use dgv_tools::train::net::{Batch, Normalization, TrainNet};

const FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/lift_expert_seed3.mcap");
const MODEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../configs/models/dgv_lift.safetensors"
);

fn opt(name: &str) -> Option<String> {
    std::env::args().skip_while(|a| a != name).nth(1)
}

fn main() {
    let model = opt("--model").unwrap_or_else(|| MODEL.into());
    let repeats: usize = opt("--repeats").map_or(5, |r| r.parse().expect("a number"));
    let weights = ModelWeights::load(Path::new(&model)).expect("model file");
    let spec = weights.spec;
    let config = config_for_spec(&Config::embedded_default().expect("config"), &spec);
    let robot = || RobotModel::load(&config.robot.urdf, config.graph.max_objects).expect("urdf");
    let episode = Episode::load(
        Path::new(FIXTURE),
        robot(),
        spec.window,
        config.graph.max_objects,
        graph_settings(&config),
    )
    .expect("fixture");
    let norm = Normalization::from_weights(&weights);
    let net = TrainNet::new(&weights, DType::F32, &Device::Cpu).expect("candle net");

    let (mut runtime, mut reference) = (Vec::new(), Vec::new());
    for _ in 0..repeats {
        let mut planner = DgvPlanner::from_config(&config, weights.clone(), robot()).expect("planner");
        for t in 0..episode.len() {
            let priors = episode.priors_index[t].map(|i| &episode.priors_messages[i]);
            let t0 = monotonic_ns();
            let chunk = planner.tick(&episode.joint_states[t], priors, true);
            std::hint::black_box(chunk.actions[0]);
            runtime.push(monotonic_ns() - t0);

            // candle: the window ending at t as one episode-batch; the newest row is ΔΠ(t).
            let from = (t + 1).saturating_sub(spec.window);
            let mut window = episode.clone();
            window.steps = episode.steps[from..=t].to_vec();
            window.proprio = episode.proprio[from..=t].to_vec();
            window.measured_rad = episode.measured_rad[from..=t].to_vec();
            window.step_rad = episode.step_rad[from..=t].to_vec();
            window.gripper = episode.gripper[from..=t].to_vec();
            let t1 = monotonic_ns();
            let batch = Batch::new(&[&window], &spec, &norm, DType::F32, &Device::Cpu).expect("batch");
            let forward = net.forward(&batch).expect("forward");
            let last: Vec<f32> = forward.refined.get(window.len() - 1).unwrap().to_vec1().unwrap();
            std::hint::black_box(last[0]);
            reference.push(monotonic_ns() - t1);
        }
    }
    let r = LatencySummary::of(&mut runtime);
    let c = LatencySummary::of(&mut reference);
    println!(
        "{} cycles of {} ({:?}), W={}",
        r.count,
        Path::new(FIXTURE).file_name().unwrap().to_string_lossy(),
        spec.architecture,
        spec.window
    );
    println!("{}", dgv_rt_tests::latency_header());
    println!("{}", r.row("dgvd DgvPlanner::tick (graph + incremental GNN)"));
    println!("{}", c.row("candle batch 1 (window graphs → ΔΠ)"));
    let (p50_ratio, p99_ratio) = (
        c.p50_ns as f64 / r.p50_ns.max(1) as f64,
        c.p99_ns as f64 / r.p99_ns.max(1) as f64,
    );
    println!("candle / dgvd: p50 {p50_ratio:.1}×, p99 {p99_ratio:.1}×");
    let json = serde_json::json!({
        "model": model, "architecture": format!("{:?}", spec.architecture), "window": spec.window,
        "dgvd_tick": r.to_json(), "candle_batch1": c.to_json(),
        "candle_over_dgvd_p50": p50_ratio, "candle_over_dgvd_p99": p99_ratio,
    });
    dgv_rt_tests::write_report(
        &dgv_rt_tests::report_dir(),
        "reference",
        "dgvd tick vs candle batch 1, same weights",
        &json,
        &[("dgvd", &runtime), ("candle", &reference)],
    );
}
