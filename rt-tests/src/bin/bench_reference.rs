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

use dgv_rt_tests::reference::tick_against_candle;
use dgv_rt_tests::LatencySummary;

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
    let mut times = tick_against_candle(Path::new(&model), Path::new(FIXTURE), repeats).unwrap_or_else(|e| {
        eprintln!("bench-reference: {e}");
        std::process::exit(2);
    });
    let spec = times.spec;
    let r = LatencySummary::of(&mut times.dgvd_ns);
    let c = LatencySummary::of(&mut times.candle_ns);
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
        &[("dgvd", &times.dgvd_ns), ("candle", &times.candle_ns)],
    );
}
