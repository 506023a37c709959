//! `bench-cycle` replays the committed contact-rich episode through the real pipeline and ends
//! with the one JSON line the rt-tests README quotes: the whole cycle, every stage and the
//! candle ratio. The fixture is what the figures claim it is: cycles that plan, holds, and
//! cycles where the safety filter stepped in.

use std::process::Command;

#[test]
fn bench_cycle_replays_the_contact_rich_fixture_and_ends_with_its_json_line() {
    let dir = std::env::temp_dir().join(format!("bench_cycle_test_{}", std::process::id()));
    let run = Command::new(env!("CARGO_BIN_EXE_bench-cycle"))
        .args(["--repeats", "1", "--out"])
        .arg(&dir)
        .output()
        .expect("run bench-cycle");
    let _ = std::fs::remove_dir_all(&dir);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let last = stdout.lines().last().expect("output");
    let json: serde_json::Value = serde_json::from_str(last).expect("the last line is JSON");
    for key in ["p50", "p99", "max"] {
        let v = json["cycle_us"][key].as_f64().unwrap_or(f64::NAN);
        assert!(v > 0.0, "cycle_us.{key} = {v}");
    }
    for stage in ["graph_window", "gnn", "safety_filter", "time_parameterization"] {
        assert!(
            json["stages_us"][stage]["p50"].as_f64().unwrap_or(0.0) > 0.0,
            "{stage}: {last}"
        );
    }
    assert!(json["candle_ratio_p50"].as_f64().unwrap_or(0.0) > 0.0, "{last}");
    assert_eq!(json["cycles"], 250, "one cycle per recorded joint state");
    assert!(json["planning_cycles"].as_u64().unwrap() >= 200, "{last}");
    assert!(
        json["stop_cycles"].as_u64().unwrap() >= 1,
        "the fixture holds: {last}"
    );
    assert!(
        json["cycles_with_interventions"].as_u64().unwrap() >= 20,
        "the filter steps in: {last}"
    );
}
