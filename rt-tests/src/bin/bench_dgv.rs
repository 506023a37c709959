//! DGV tick cost against objects {4, 16, 32, 64} × window W {4, 8, 16}: the incremental path
//! (only the new step encoded, older steps from cache) next to a full recompute of the window
//! in the same process, and their ratio.
//!
//! ```text
//! cargo run --release -p dgv-rt-tests --bin bench-dgv [-- --ticks 300 --hidden 64]
//! ```
//! Model: random weights of the shipped shape (D = 64, L = 2, M = 5, H = 8, decoder 256);
//! timing does not depend on the values. Perturbations: the target jumps every 10 ticks.

use dgv_daemon::clock::monotonic_ns;
use dgv_daemon::dgv::graph::GraphSettings;
use dgv_daemon::dgv::model::{Architecture, ModelSpec, ModelWeights};
use dgv_daemon::dgv::DgvPlanner;
use dgv_daemon::robot::RobotModel;
use dgv_ipc::{JointState, PerceptionPriors};
use dgv_rt_tests::LatencySummary;

const URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/robots/dual_panda.urdf");
const HOME: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

fn arg(name: &str, default: usize) -> usize {
    std::env::args()
        .skip_while(|a| a != name)
        .nth(1)
        .map_or(default, |v| v.parse().expect("a number"))
}

fn state(k: u64) -> JointState {
    let mut s = JointState::zeroed();
    s.position_rad = core::array::from_fn(|j| HOME[j % 7] + 0.2 * (k as f64 * 0.05 + j as f64).sin());
    s.gripper_width_m = [0.04, 0.04];
    s.arm_valid = [1, 1];
    s
}

fn priors(k: u64, objects: usize) -> PerceptionPriors {
    let mut p = PerceptionPriors::zeroed();
    p.object_count = objects as u32;
    for (i, o) in p.objects[..objects].iter_mut().enumerate() {
        o.id = i as u32 + 1;
        let jump = if i == 0 && (k / 10) % 2 == 1 { 0.1 } else { 0.0 };
        let (x, y) = (
            -0.4 + 0.8 * ((i * 37) % 64) as f64 / 64.0,
            -0.4 + 0.8 * ((i * 11) % 64) as f64 / 64.0,
        );
        o.pose = [x + jump, y, 0.9, 0.0, 0.0, 0.0, 1.0];
        o.box_m = [-0.03, -0.03, -0.03, 0.03, 0.03, 0.03];
        o.confidence = 0.9;
        o.target = (i == 0) as u8;
    }
    p
}

fn measure(window: usize, objects: usize, ticks: usize, hidden: usize, incremental: bool) -> LatencySummary {
    let spec = ModelSpec {
        architecture: Architecture::Dgv,
        hidden,
        layers: 2,
        window: 16,
        modes: 5,
        horizon: 8,
        decoder_hidden: 256,
        temporal: true,
        local_update: true,
        joint_object_edges: true,
    };
    let settings = GraphSettings {
        perturbation_threshold: 0.05,
        operating_distance_m: 0.25,
        local_update: true,
        joint_object_edges: true,
        rebuild_period: 10,
    };
    let robot = RobotModel::load(URDF.as_ref(), 64).expect("URDF");
    let mut planner = DgvPlanner::new(ModelWeights::random(spec, 1), window, 64, settings, robot);
    let inputs: Vec<_> = (0..(ticks + window) as u64)
        .map(|k| (state(k), priors(k, objects)))
        .collect();
    let mut samples = Vec::with_capacity(ticks);
    for (k, (s, p)) in inputs.iter().enumerate() {
        let t0 = monotonic_ns();
        let chunk = planner.tick(s, Some(p), incremental);
        std::hint::black_box(chunk.actions[0]);
        let t1 = monotonic_ns();
        if k >= window {
            samples.push(t1 - t0);
        }
    }
    LatencySummary::of(&mut samples)
}

fn main() {
    let ticks = arg("--ticks", 300);
    let hidden = arg("--hidden", 64);
    println!("dgv tick (FK + graph step + δ_v + GAT + GCN + temporal attention + GMM + refinement), {ticks} ticks per cell, D = {hidden}, kernel {}", dgv_daemon::dgv::linalg::kernel_name());
    println!(
        "{:>7} {:>3} | {:>12} {:>12} | {:>12} {:>12} | {:>8}",
        "objects", "W", "cached p50", "cached p99", "full p50", "full p99", "full/cached"
    );
    let mut ratios = Vec::new();
    for objects in [4, 16, 32, 64] {
        for window in [4, 8, 16] {
            let cached = measure(window, objects, ticks, hidden, true);
            let full = measure(window, objects, ticks, hidden, false);
            let ratio = full.p50_ns as f64 / cached.p50_ns.max(1) as f64;
            ratios.push((objects, window, ratio, cached.p50_ns));
            println!(
                "{objects:>7} {window:>3} | {:>10.1}µs {:>10.1}µs | {:>10.1}µs {:>10.1}µs | {ratio:>8.2}",
                cached.p50_ns as f64 / 1e3,
                cached.p99_ns as f64 / 1e3,
                full.p50_ns as f64 / 1e3,
                full.p99_ns as f64 / 1e3
            );
        }
    }
    // Slope of the cached median against objects at W = 8 (µs per object).
    let at8: Vec<_> = ratios.iter().filter(|r| r.1 == 8).collect();
    let slope =
        (at8.last().unwrap().3 as f64 - at8[0].3 as f64) / 1e3 / (at8.last().unwrap().0 - at8[0].0) as f64;
    println!("cached tick slope at W = 8: {slope:.2} µs per object");
}
