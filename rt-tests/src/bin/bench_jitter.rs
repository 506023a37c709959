//! Jitter of the real dgvd loop (a dgvd process: pipeline + model + IPC), side by side with
//! `cyclictest` at the same priority and interval in the same invocation. On a VM the kernel
//! is the floor, so `dgvd p99 / cyclictest p99` is the figure that means something.
//!
//! ```text
//! cargo run --release -p dgv-rt-tests --bin bench-jitter -- --rate-hz 1000 --seconds 10 [--model FILE] [--json out.json] [--png out.png] [--stress-cpus N]
//! ```
//! Needs `cyclictest` (Debian package rt-tests) and, for SCHED_FIFO, root or LimitRTPRIO.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

use dgv_core::clock::monotonic_ns;
use dgv_ipc::{
    open_publisher, open_subscriber, Arms, Diagnostics, JointState, ServiceNames, Stage, TaskCommand,
    TaskCommandKind,
};
use dgv_rt_tests::{model_path_arg, LatencySummary};
use iceoryx2::prelude::*;

fn arg<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::args()
        .skip_while(|a| a != name)
        .nth(1)
        .map_or(default, |v| v.parse().ok().expect("a value"))
}

fn opt(name: &str) -> Option<String> {
    std::env::args().skip_while(|a| a != name).nth(1)
}

fn sibling(binary: &str) -> PathBuf {
    std::env::current_exe()
        .expect("exe")
        .parent()
        .expect("dir")
        .join(binary)
}

/// Starts cyclictest; [`cyclictest_samples`] reads its histogram when it exits.
fn start_cyclictest(priority: i32, interval_us: u64, seconds: u64) -> Result<std::process::Child, String> {
    let (p, i, d) = (
        priority.to_string(),
        interval_us.to_string(),
        format!("{seconds}s"),
    );
    Command::new("cyclictest")
        .args(["-m", "-q", "-p", &p, "-i", &i, "-D", &d, "-h", "20000", "-t", "1"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cyclictest: {e} (install Debian's rt-tests)"))
}

/// cyclictest's per-wake-up latencies (µs) from its histogram.
fn cyclictest_samples(child: std::process::Child) -> Result<Vec<u64>, String> {
    let out = child.wait_with_output().map_err(|e| format!("cyclictest: {e}"))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let mut samples = Vec::new();
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        let mut parts = line.split_whitespace();
        if let (Some(bucket), Some(count)) = (parts.next(), parts.next()) {
            if let (Ok(b), Ok(c)) = (bucket.parse::<u64>(), count.parse::<u64>()) {
                samples.extend(std::iter::repeat_n(b, c as usize));
            }
        }
    }
    if samples.is_empty() {
        return Err(format!(
            "cyclictest produced no histogram: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    Ok(samples)
}

fn main() {
    let rate_hz: f64 = arg("--rate-hz", 20.0);
    let seconds: u64 = arg("--seconds", 10);
    let priority: i32 = arg("--priority", 80);
    let warmup_cycles = (rate_hz * arg("--warmup-s", 1.0f64)).ceil() as u64;
    let namespace = format!("jitter{}", std::process::id());
    let dir = std::env::temp_dir().join(&namespace);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let config = dir.join("dgvd.toml");
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/robots/dual_panda.urdf");
    let coverage = (200.0 * rate_hz / 1000.0).clamp(1.0, 2.0);
    let mut text = format!(
        "[daemon]\nnamespace = \"{namespace}\"\nrate_hz = {rate_hz}\n[robot]\nurdf = \"{urdf}\"\n[realtime]\npriority = {priority}\n[output]\ncoverage_periods = {coverage}\n"
    );
    if let Some(model) = model_path_arg() {
        text += &format!("[model]\npath = \"{model}\"\n");
    }
    std::fs::write(&config, text).expect("config");
    let mut dgvd = Some(
        Command::new(sibling("dgvd"))
            .arg("--config")
            .arg(&config)
            .stderr(std::fs::File::create(dir.join("dgvd.log")).expect("dgvd log"))
            .spawn()
            .expect("dgvd (build it: cargo build --release -p dgvd)"),
    );

    // Optional background load for both phases: `stress-ng --cpu N` (apt install stress-ng).
    let stress_workers: usize = arg("--stress-cpus", 0usize);
    let mut stress = (stress_workers > 0).then(|| {
        Command::new("stress-ng")
            .args([
                "--cpu",
                &stress_workers.to_string(),
                "--timeout",
                &format!("{}s", 2 * seconds + 10),
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("stress-ng (apt install stress-ng)")
    });

    let names = ServiceNames::new(&namespace).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let joint = open_publisher::<_, JointState>(&node, &names.joint_state).unwrap();
    let task = open_publisher::<_, TaskCommand>(&node, &names.task_command).unwrap();
    let diagnostics = open_subscriber::<_, Diagnostics>(&node, &names.diagnostics).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    task.send_copy(TaskCommand::new(
        TaskCommandKind::Start,
        Arms::BOTH,
        1,
        1,
        monotonic_ns(),
    ))
    .unwrap();

    let home = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    let (mut wake, mut compute, mut stages) = (Vec::new(), Vec::new(), vec![Vec::new(); 8]);
    let (mut first, mut last): (Option<Diagnostics>, Option<Diagnostics>) = (None, None);
    let mut cyclic: Result<Vec<u64>, String> = Err("not run".into());
    let mut seq = 0;
    // The client's load (a 1 kHz joint-state driver, a diagnostics monitor) runs during the
    // dgvd phase and again, unchanged, during the cyclictest phase.
    for phase in 0..2 {
        let interval_us = (1e6 / rate_hz).round() as u64;
        let cyclic_child = if phase == 1 {
            Some(start_cyclictest(priority, interval_us, seconds))
        } else {
            None
        };
        let end = monotonic_ns() + seconds * 1_000_000_000;
        let mut next_state = monotonic_ns();
        while monotonic_ns() < end {
            if monotonic_ns() >= next_state {
                seq += 1;
                let mut s = JointState::zeroed();
                s.sequence = seq;
                s.timestamp_ns = monotonic_ns();
                s.position_rad = core::array::from_fn(|j| home[j % 7]);
                s.arm_valid = [1, 1];
                s.gripper_width_m = [0.04, 0.04];
                joint.send_copy(s).unwrap();
                next_state += 1_000_000; // a 1 kHz driver
            }
            while let Some(sample) = diagnostics.receive().unwrap() {
                let d = *sample.payload();
                // The first second is start-up (first touches of every buffer, iceoryx2
                // connections): counted in the totals, left out of the percentiles.
                if d.cycle_sequence < warmup_cycles {
                    continue;
                }
                wake.push(d.actual_wakeup_ns.saturating_sub(d.scheduled_wakeup_ns));
                compute.push(d.cycle_compute_ns);
                for (s, v) in stages.iter_mut().zip(d.stage_compute_ns) {
                    s.push(v);
                }
                first.get_or_insert(d);
                last = Some(d);
            }
            std::thread::sleep(Duration::from_micros(50));
        }
        if let Some(mut child) = dgvd.take() {
            // SAFETY: signal to our child.
            unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
            let _ = child.wait();
        } else {
            cyclic = cyclic_child.expect("started").and_then(cyclictest_samples);
        }
    }
    let (Some(first), Some(last)) = (first, last) else {
        let log = std::fs::read_to_string(dir.join("dgvd.log")).unwrap_or_default();
        eprintln!("no diagnostics arrived from dgvd; its log:\n{log}");
        std::process::exit(1);
    };
    let cycles = last.cycle_sequence - first.cycle_sequence + 1;
    let misses = last.deadline_misses_total - first.deadline_misses_total;
    let skipped = last.skipped_periods_total - first.skipped_periods_total;

    if let Some(mut child) = stress.take() {
        let _ = child.kill();
        let _ = child.wait();
        println!("background load: stress-ng --cpu {stress_workers} during both phases");
    }
    let interval_us = (1e6 / rate_hz).round() as u64;
    let wake_samples = wake.clone();
    let ours = LatencySummary::of(&mut wake);
    let comp = LatencySummary::of(&mut compute);
    println!("dgvd at {rate_hz} Hz for {seconds} s, SCHED_FIFO {priority}: {cycles} cycles, {} diagnostics sampled, {misses} deadline misses, {skipped} periods skipped", wake.len());
    println!("{}", dgv_rt_tests::latency_header());
    println!("{}", ours.row("dgvd wake-up latency (actual - scheduled)"));
    println!("{}", comp.row("dgvd cycle compute"));
    for (stage, samples) in Stage::ALL.iter().zip(stages.iter_mut()) {
        let s = LatencySummary::of(samples);
        if s.max_ns > 0 {
            println!("{}", s.row(&format!("  stage {stage}")));
        }
    }
    let mut json = serde_json::json!({
        "rate_hz": rate_hz, "seconds": seconds, "priority": priority, "stress_cpus": stress_workers, "cycles": cycles, "deadline_misses": misses, "skipped_periods": skipped,
        "dgvd_wake_us": {"p50": ours.p50_ns as f64 / 1e3, "p99": ours.p99_ns as f64 / 1e3, "p999": ours.p999_ns as f64 / 1e3, "max": ours.max_ns as f64 / 1e3},
        "dgvd_compute_us": {"p50": comp.p50_ns as f64 / 1e3, "p99": comp.p99_ns as f64 / 1e3, "max": comp.max_ns as f64 / 1e3},
    });
    let mut cyclic_samples = Vec::new();
    match cyclic {
        Ok(mut us) => {
            let mut ns: Vec<u64> = us.drain(..).map(|u| u * 1000).collect();
            cyclic_samples = ns.clone();
            let c = LatencySummary::of(&mut ns);
            println!(
                "{}",
                c.row(&format!("cyclictest -p {priority} -i {interval_us} (same run)"))
            );
            let ratio = ours.p99_ns as f64 / c.p99_ns.max(1000) as f64;
            println!("dgvd p99 / cyclictest p99 = {ratio:.2} (cyclictest resolution 1 µs)");
            json["cyclictest_us"] = serde_json::json!({"p50": c.p50_ns / 1000, "p99": c.p99_ns / 1000, "p999": c.p999_ns / 1000, "max": c.max_ns / 1000});
            json["p99_ratio"] = serde_json::json!(ratio);
        }
        Err(e) => println!("cyclictest not run: {e}"),
    }
    if let Some(path) = opt("--json") {
        std::fs::write(&path, serde_json::to_string_pretty(&json).unwrap()).expect("write json");
    }
    if let Some(path) = opt("--png") {
        let mut series: Vec<(&str, &[u64])> = vec![("dgvd wake-up", &wake_samples)];
        if !cyclic_samples.is_empty() {
            series.push(("cyclictest", &cyclic_samples));
        }
        dgv_rt_tests::histogram_png(
            path.as_ref(),
            &format!("wake-up latency at {rate_hz} hz, {seconds} s"),
            &series,
        )
        .expect("write png");
        println!("histogram: {path}");
    }
}
