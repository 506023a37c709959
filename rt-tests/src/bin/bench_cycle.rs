//! The whole cycle on recorded closed-loop inputs: the joint states, perception priors and
//! task commands of a benchmark episode, offered to dgvd's input tracker and planned by the
//! real pipeline (graph window → perturbation + local subgraph update → GNN → safety filter →
//! ruckig → action increments), in the recording's order and with its log times. A cycle is
//! timed from offering its joint state to the planned message; the stages are the pipeline's
//! own per-stage times. The default input is a committed episode of the shipped Lift model
//! with the target displaced (`fixtures/lift_dgv_contact_seed100000.mcap`): it holds, is
//! slowed and cut by the safety filter near the pot and the other arm. The candle ratio is
//! `bench-reference`'s measurement (candle batch 1 over dgvd's GNN tick) on the same
//! recording and weights.
//!
//! ```text
//! cargo run --release -p dgv-rt-tests --bin bench-cycle [-- --recording FILE --model FILE --repeats 5 --out DIR --coverage-periods P]
//! ```
//!
//! The last line printed is one JSON object:
//! `{"cycle_us": {"p50", "p99", "max"}, "stages_us": {STAGE: {"p50", "p99", "max"}}, "candle_ratio_p50", …}`,
//! with `baseline_no_culling_cycle_us`: the same replay with the safety filter querying every
//! pair (`Pipeline::set_pair_culling(false)`), run alternately with the real one.

use std::path::Path;

use dgv_core::config::Config;
use dgv_ipc::{PlannerStatus, Stage};
use dgv_recording::Recording;
use dgv_rt_tests::reference::tick_against_candle;
use dgv_rt_tests::replay::Replay;
use dgv_rt_tests::LatencySummary;

const FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/fixtures/lift_dgv_contact_seed100000.mcap"
);
const MODEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../configs/models/dgv_lift.safetensors"
);

fn opt(name: &str) -> Option<String> {
    std::env::args().skip_while(|a| a != name).nth(1)
}

fn fail(message: String) -> ! {
    eprintln!("bench-cycle: {message}");
    std::process::exit(2);
}

/// What the replay saw, besides the times.
#[derive(Default)]
struct CycleKinds {
    planning: usize,
    stops: usize,
    with_interventions: usize,
}

fn main() {
    let recording_path = opt("--recording").unwrap_or_else(|| FIXTURE.into());
    let model = dgv_rt_tests::model_path_arg().unwrap_or_else(|| {
        std::fs::canonicalize(MODEL).map_or_else(|_| MODEL.into(), |p| p.display().to_string())
    });
    let repeats: usize = opt("--repeats").map_or(5, |r| {
        r.parse()
            .unwrap_or_else(|_| fail(format!("--repeats {r}: a number")))
    });
    let recording = Recording::open(Path::new(&recording_path))
        .unwrap_or_else(|e| fail(format!("{recording_path}: {e}")));
    // `output.coverage_periods` for the replay (the embedded config's when absent): how many
    // planning periods each message covers, so how many chunk steps ruckig plans per cycle.
    let coverage = opt("--coverage-periods").map_or(String::new(), |p| {
        let periods: f64 = p
            .parse()
            .unwrap_or_else(|_| fail(format!("--coverage-periods {p}: a number")));
        format!("[output]\ncoverage_periods = {periods:?}\n")
    });
    let config = Config::from_toml_str(&format!("[model]\npath = \"{model}\"\n{coverage}"), None)
        .unwrap_or_else(|e| fail(format!("config: {e}")));

    let mut main_pass = Pass::default();
    let mut baseline = Pass::default();
    for repeat in 0..repeats {
        // The baseline (every pair queried) alternates with the real pipeline, so both see the
        // same machine.
        for culling in if repeat % 2 == 0 {
            [true, false]
        } else {
            [false, true]
        } {
            let pass = if culling { &mut main_pass } else { &mut baseline };
            replay(&recording, &config, culling, pass);
        }
    }
    let Pass {
        cycle_ns,
        mut stage_ns,
        kinds,
        mut queries,
        mut calculations,
    } = main_pass;
    if cycle_ns.is_empty() {
        fail(format!("{recording_path}: no joint states to plan from"));
    }
    let mut reference = tick_against_candle(Path::new(&model), Path::new(&recording_path), repeats)
        .unwrap_or_else(|e| fail(format!("candle reference: {e}")));
    let dgvd_tick = LatencySummary::of(&mut reference.dgvd_ns);
    let candle = LatencySummary::of(&mut reference.candle_ns);
    let candle_ratio_p50 = candle.p50_ns as f64 / dgvd_tick.p50_ns.max(1) as f64;

    let cycles = cycle_ns.len() / repeats.max(1);
    println!(
        "{cycles} cycles of {} × {repeats}: {} planning, {} stops, {} with safety interventions (per pass)",
        Path::new(&recording_path)
            .file_name()
            .unwrap_or_default()
            .to_string_lossy(),
        kinds.planning / repeats.max(1),
        kinds.stops / repeats.max(1),
        kinds.with_interventions / repeats.max(1)
    );
    println!("{}", dgv_rt_tests::latency_header());
    let whole = LatencySummary::of(&mut cycle_ns.clone());
    println!("{}", whole.row("whole cycle (joint state offered → increments)"));
    let unculled = LatencySummary::of(&mut baseline.cycle_ns.clone());
    println!("{}", unculled.row("  baseline: every pair queried (no culling)"));
    let us = |ns: u64| ns as f64 / 1e3;
    let summary_json = |s: &LatencySummary| serde_json::json!({"p50": us(s.p50_ns), "p99": us(s.p99_ns), "max": us(s.max_ns)});
    let mut stages = serde_json::Map::new();
    for (stage, samples) in Stage::ALL.iter().zip(stage_ns.iter_mut()) {
        let s = LatencySummary::of(samples);
        println!("{}", s.row(&format!("  {}", stage.name())));
        stages.insert(stage.name().to_string(), summary_json(&s));
    }
    println!("{}", dgvd_tick.row("GNN tick alone (DgvPlanner::tick)"));
    println!("{}", candle.row("candle batch 1, same weights and inputs"));
    println!("candle / dgvd tick: p50 {candle_ratio_p50:.1}×");
    let culling_ratio_p50 = unculled.p50_ns as f64 / whole.p50_ns.max(1) as f64;
    println!(
        "baseline without pair culling / whole cycle: p50 {culling_ratio_p50:.2}×, p99 {:.2}×",
        unculled.p99_ns as f64 / whole.p99_ns.max(1) as f64
    );
    let work = |counts: &mut Vec<u32>| {
        counts.sort_unstable();
        let pick = |p: f64| counts[((counts.len() - 1) as f64 * p).round() as usize];
        serde_json::json!({"p50": pick(0.5), "p99": pick(0.99), "max": pick(1.0)})
    };
    let work_json = serde_json::json!({
        "clearance_queries": work(&mut queries),
        "ruckig_calculations": work(&mut calculations),
    });
    println!(
        "work per cycle (p50 / p99 / max): clearance queries {q}, ruckig calculations {r}",
        q = format_work(&work_json["clearance_queries"]),
        r = format_work(&work_json["ruckig_calculations"])
    );
    let json = serde_json::json!({
        "cycle_us": summary_json(&whole),
        "stages_us": stages,
        "candle_ratio_p50": candle_ratio_p50,
        "baseline_no_culling_cycle_us": summary_json(&unculled),
        "cycles": cycles, "repeats": repeats,
        "planning_cycles": kinds.planning / repeats.max(1), "stop_cycles": kinds.stops / repeats.max(1),
        "cycles_with_interventions": kinds.with_interventions / repeats.max(1),
        "work_per_cycle": work_json,
        "recording": recording_path, "model": model,
    });
    dgv_rt_tests::write_report(
        &dgv_rt_tests::report_dir(),
        "cycle",
        "whole cycle on recorded inputs",
        &json,
        &[("whole cycle", &cycle_ns)],
    );
    println!("{json}");
}

/// One replay's samples.
#[derive(Default)]
struct Pass {
    cycle_ns: Vec<u64>,
    stage_ns: Vec<Vec<u64>>,
    kinds: CycleKinds,
    /// Per cycle: clearance queries, ruckig calculations.
    queries: Vec<u32>,
    calculations: Vec<u32>,
}

/// Replays `recording` once through a fresh pipeline (pair culling `culling`) into `pass`.
fn replay(recording: &Recording, config: &Config, culling: bool, pass: &mut Pass) {
    let mut replay = Replay::new(config).unwrap_or_else(|e| fail(format!("pipeline: {e}")));
    replay.pipeline.set_pair_culling(culling);
    pass.stage_ns.resize(Stage::ALL.len(), Vec::new());
    replay
        .plan_recorded_cycles(recording, false, |report, _, elapsed_ns| {
            pass.cycle_ns.push(elapsed_ns);
            for (samples, ns) in pass.stage_ns.iter_mut().zip(report.stage_compute_ns) {
                samples.push(ns);
            }
            if report.status == PlannerStatus::Planning {
                pass.kinds.planning += 1;
            } else {
                pass.kinds.stops += 1;
            }
            pass.kinds.with_interventions += report.safety_interventions.iter().any(|&n| n > 0) as usize;
            pass.queries.push(report.clearance_queries);
            pass.calculations.push(report.ruckig_calculations);
        })
        .unwrap_or_else(|topic| fail(format!("a recorded {topic} that does not decode")));
}

fn format_work(w: &serde_json::Value) -> String {
    format!("{} / {} / {}", w["p50"], w["p99"], w["max"])
}
