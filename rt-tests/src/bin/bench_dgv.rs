//! DGV tick cost against objects {4, 16, 32, 64} × window W {2, 4, 8, 16}: the incremental path
//! (only the new step encoded, older steps from cache) next to a full recompute of the window
//! in the same process, their ratio, and the least-squares slope (µs per object) of both per
//! window; `scaling.json` and `scaling.png` (medians against objects) go to `--out DIR`
//! (default `results/rt/`).
//!
//! ```text
//! cargo run --release -p dgv-rt-tests --bin bench-dgv [-- --ticks 300 --hidden 64 --out DIR]
//! ```
//! Model: random weights of the shipped shape (D = 64, L = 2, M = 5, H = 8, decoder 256);
//! timing does not depend on the values. Perturbations: the target jumps every 10 ticks.

use dgv_core::clock::monotonic_ns;
use dgv_core::dgv::graph::GraphSettings;
use dgv_core::dgv::model::{Architecture, ModelSpec, ModelWeights};
use dgv_core::dgv::DgvPlanner;
use dgv_ipc::{JointState, PerceptionPriors};
use dgv_robot::robot::RobotModel;
use dgv_rt_tests::LatencySummary;
use dgv_tools::plot::{Chart, Series};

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
        joint_velocity: true,
        grasp_offset: false,
        hand_geometry: false,
        bernoulli_gripper: false,
        readout_layers: 0,
        object_slots: false,
    };
    let settings = GraphSettings {
        perturbation_threshold: 0.05,
        operating_distance_m: 0.25,
        local_update: true,
        joint_object_edges: true,
        joint_velocity: true,
        grasp_offset: false,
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
    println!("dgv tick (FK + graph step + δ_v + GAT + GCN + temporal attention + GMM + refinement), {ticks} ticks per cell, D = {hidden}, kernel {}", dgv_core::dgv::linalg::kernel_name());
    println!(
        "{:>7} {:>3} | {:>12} {:>12} | {:>12} {:>12} | {:>8}",
        "objects", "W", "cached p50", "cached p99", "full p50", "full p99", "full/cached"
    );
    let mut cells = Vec::new();
    for objects in [4, 16, 32, 64] {
        for window in [2, 4, 8, 16] {
            let cached = measure(window, objects, ticks, hidden, true);
            let full = measure(window, objects, ticks, hidden, false);
            let ratio = full.p50_ns as f64 / cached.p50_ns.max(1) as f64;
            println!(
                "{objects:>7} {window:>3} | {:>10.1}µs {:>10.1}µs | {:>10.1}µs {:>10.1}µs | {ratio:>8.2}",
                cached.p50_ns as f64 / 1e3,
                cached.p99_ns as f64 / 1e3,
                full.p50_ns as f64 / 1e3,
                full.p99_ns as f64 / 1e3
            );
            cells.push((objects, window, cached, full, ratio));
        }
    }
    // Least-squares slope of the median tick against objects, per window (µs per object).
    let slope = |window: usize, pick: fn(&(usize, usize, LatencySummary, LatencySummary, f64)) -> u64| {
        let points: Vec<(f64, f64)> = cells
            .iter()
            .filter(|c| c.1 == window)
            .map(|c| (c.0 as f64, pick(c) as f64 / 1e3))
            .collect();
        let n = points.len() as f64;
        let (mx, my) = (
            points.iter().map(|p| p.0).sum::<f64>() / n,
            points.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
        let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
        (sxy / sxx, points)
    };
    let mut json_slopes = Vec::new();
    let mut chart = Chart::new("dgv tick median vs objects", "objects", "tick p50 us");
    for window in [2, 4, 8, 16] {
        let (cached_slope, cached_points) = slope(window, |c| c.2.p50_ns);
        let (full_slope, full_points) = slope(window, |c| c.3.p50_ns);
        println!(
            "W = {window:>2}: slope cached {cached_slope:.2} µs/object, full recompute {full_slope:.2} µs/object ({:.1}×)",
            full_slope / cached_slope
        );
        json_slopes.push(serde_json::json!({
            "window": window, "cached_us_per_object": cached_slope, "full_us_per_object": full_slope,
        }));
        chart = chart
            .series(Series::line(&format!("cached W={window}"), cached_points))
            .series(Series::line(&format!("full W={window}"), full_points));
    }
    let json = serde_json::json!({
        "ticks_per_cell": ticks, "hidden": hidden, "kernel": dgv_core::dgv::linalg::kernel_name(),
        "cells": cells.iter().map(|(objects, window, cached, full, ratio)| serde_json::json!({
            "objects": objects, "window": window, "cached": cached.to_json(), "full": full.to_json(),
            "full_over_cached_p50": ratio,
        })).collect::<Vec<_>>(),
        "slopes": json_slopes,
    });
    let dir = dgv_rt_tests::report_dir();
    std::fs::write(
        dir.join("scaling.json"),
        serde_json::to_string_pretty(&json).unwrap(),
    )
    .expect("write JSON");
    std::fs::write(dir.join("scaling.png"), chart.to_png(800, 420)).expect("write PNG");
    println!("wrote {0}/scaling.json and {0}/scaling.png", dir.display());
}
