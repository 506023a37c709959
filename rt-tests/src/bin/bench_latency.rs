//! End-to-end latency through shared memory: this client publishes a JointState and measures
//! the time until the ActionIncrements computed from that very state (matched by sequence
//! number) arrives from a real dgvd process. The loop runs on its own clock, so the latency is
//! the wait for the next wake-up (uniform over one period) plus the cycle's compute; printed
//! beside `period / 2` and the raw iceoryx2 publish→receive time measured in the same run.
//!
//! ```text
//! cargo run --release -p dgv-rt-tests --bin bench-latency -- --rate-hz 1000 --samples 2000 [--model FILE] [--out DIR]
//! ```

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

use dgv_core::clock::monotonic_ns;
use dgv_ipc::{open_publisher, open_subscriber, ActionIncrements, JointState, ServiceNames};
use dgv_rt_tests::{latency_header, LatencySummary};
use iceoryx2::prelude::*;

fn arg<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::args()
        .skip_while(|a| a != name)
        .nth(1)
        .map_or(default, |v| v.parse().ok().expect("a value"))
}

fn main() {
    let rate_hz: f64 = arg("--rate-hz", 1000.0);
    let samples: usize = arg("--samples", 2000);
    let model = dgv_rt_tests::model_path_arg();
    let namespace = format!("latency{}", std::process::id());
    let dir = std::env::temp_dir().join(&namespace);
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("dgvd.toml");
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/robots/dual_panda.urdf");
    let coverage = (200.0 * rate_hz / 1000.0).clamp(1.0, 2.0);
    let mut text = format!("[daemon]\nnamespace = \"{namespace}\"\nrate_hz = {rate_hz}\n[robot]\nurdf = \"{urdf}\"\n[output]\ncoverage_periods = {coverage}\n");
    if let Some(m) = &model {
        text += &format!("[model]\npath = \"{m}\"\n");
    }
    std::fs::write(&config, text).unwrap();
    let exe: PathBuf = std::env::current_exe().unwrap().with_file_name("dgvd");
    let mut dgvd = Some(
        Command::new(exe)
            .arg("--config")
            .arg(&config)
            .stderr(Stdio::null())
            .spawn()
            .expect("dgvd built"),
    );

    let names = ServiceNames::new(&namespace).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let joint = open_publisher::<_, JointState>(&node, &names.joint_state).unwrap();
    let increments = open_subscriber::<_, ActionIncrements>(&node, &names.action_increments).unwrap();
    // Raw transport baseline: publisher and subscriber of a private service in this process.
    let probe_name =
        iceoryx2::service::service_name::ServiceName::new(&format!("{namespace}/probe")).unwrap();
    let probe_pub = open_publisher::<_, JointState>(&node, &probe_name).unwrap();
    let probe_sub = open_subscriber::<_, JointState>(&node, &probe_name).unwrap();
    std::thread::sleep(Duration::from_millis(500));

    let mut end_to_end = Vec::with_capacity(samples);
    let mut transport = Vec::with_capacity(samples);
    let mut lost = 0;
    let mut state = JointState::zeroed();
    state.position_rad = core::array::from_fn(|j| [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785][j % 7]);
    state.arm_valid = [1, 1];
    let mut rng = 0x1234_5678u64;
    for k in 1..=samples as u64 {
        state.sequence = k;
        state.timestamp_ns = monotonic_ns();
        let t0 = monotonic_ns();
        probe_pub.send_copy(state).unwrap();
        while probe_sub.receive().unwrap().is_none() {}
        transport.push(monotonic_ns() - t0);

        state.timestamp_ns = monotonic_ns();
        let t0 = monotonic_ns();
        joint.send_copy(state).unwrap();
        let deadline = t0 + 500_000_000;
        let mut got = false;
        while monotonic_ns() < deadline && !got {
            while let Some(s) = increments.receive().unwrap() {
                if s.payload().joint_state_sequence == k {
                    end_to_end.push(monotonic_ns() - t0);
                    got = true;
                    break;
                }
            }
        }
        lost += (!got) as u32;
        // A random phase against the loop clock.
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        std::thread::sleep(Duration::from_nanos(rng % (1e9 / rate_hz) as u64));
    }
    if let Some(mut child) = dgvd.take() {
        // SAFETY: signal to our child.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let _ = child.wait();
    }
    let e2e = LatencySummary::of(&mut end_to_end);
    let raw = LatencySummary::of(&mut transport);
    let json = serde_json::json!({
        "rate_hz": rate_hz, "lost": lost, "model": model,
        "end_to_end": e2e.to_json(), "transport_same_process": raw.to_json(),
        "median_over_half_period": e2e.p50_ns as f64 / 1e3 / (0.5e6 / rate_hz),
    });
    dgv_rt_tests::write_report(
        &dgv_rt_tests::report_dir(),
        &format!("latency_{rate_hz}hz"),
        &format!("JointState to ActionIncrements, dgvd at {rate_hz} Hz"),
        &json,
        &[("end to end", &end_to_end)],
    );
    let half_period_us = 0.5e6 / rate_hz;
    println!("JointState → matching ActionIncrements through a dgvd at {rate_hz} Hz, {} samples ({lost} lost), model: {}", e2e.count, model.as_deref().unwrap_or("none (hold)"));
    println!("{}", latency_header());
    println!("{}", e2e.row("end to end (client → dgvd → client)"));
    println!("{}", raw.row("iceoryx2 publish → receive, same process"));
    println!(
        "median / (period / 2) = {:.2}; median / raw transport = {:.0}",
        e2e.p50_ns as f64 / 1e3 / half_period_us,
        e2e.p50_ns as f64 / raw.p50_ns.max(1) as f64
    );
}
