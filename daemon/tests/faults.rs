//! Faults with real processes: a joint-state publisher that dies, a dgvd that is SIGKILLed
//! and restarted.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use dgv_core::clock::monotonic_ns;
use dgv_ipc::{
    open_publisher, open_subscriber, ActionIncrements, JointState, PlannerStatus, ServiceNames, StatusReason,
};
use iceoryx2::prelude::*;

/// These tests measure the loop; one at a time, so that one's load is not another's fault.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn config(name: &str, namespace: &str, extra: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dgv-fault-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("dgvd.toml");
    let urdf = repo().join("configs/robots/dual_panda.urdf");
    std::fs::write(
        &path,
        format!("[daemon]\nnamespace = \"{namespace}\"\nrate_hz = 50.0\n[robot]\nurdf = \"{}\"\n[realtime]\nlock_memory = false\npriority = 0\n{extra}", urdf.display()),
    )
    .unwrap();
    path
}

fn dgvd(config: &PathBuf) -> Child {
    Command::new(env!("CARGO_BIN_EXE_dgvd"))
        .arg("--config")
        .arg(config)
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// A dgvd run until it exits by itself: its exit code and stderr.
fn dgvd_to_exit(config: &PathBuf) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_dgvd"))
        .arg("--config")
        .arg(config)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A joint-state publisher in its own process (the `dgv` tool's generator).
fn driver(namespace: &str) -> Child {
    let dgv = PathBuf::from(env!("CARGO_BIN_EXE_dgvd")).with_file_name("dgv");
    Command::new(dgv)
        .args([
            "-n",
            namespace,
            "pub",
            "joint_state",
            "--generate",
            "--rate",
            "200",
        ])
        .stderr(Stdio::null())
        .spawn()
        .expect("dgv built next to dgvd (cargo build --release -p dgv-tools)")
}

fn kill9(child: &mut Child) {
    let _ = child.kill();
    let _ = child.wait();
}

/// What `project` makes of every message `sub` receives over `d`.
fn received_for<T: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend, R>(
    sub: &iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    d: Duration,
    project: impl Fn(&T) -> R,
) -> Vec<R> {
    let end = Instant::now() + d;
    let mut seen = Vec::new();
    while Instant::now() < end {
        while let Some(s) = sub.receive().unwrap() {
            seen.push(project(s.payload()));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    seen
}

fn statuses_for(
    sub: &iceoryx2::port::subscriber::Subscriber<ipc::Service, ActionIncrements, ()>,
    d: Duration,
) -> Vec<(u64, PlannerStatus, StatusReason)> {
    received_for(sub, d, |m: &ActionIncrements| {
        (
            monotonic_ns(),
            PlannerStatus::from_u32(m.status).unwrap(),
            StatusReason::from_u32(m.reason).unwrap(),
        )
    })
}

#[test]
fn a_dead_joint_state_publisher_makes_dgvd_brake_and_planning_resumes_when_it_returns() {
    let _serial = serial();
    let ns = format!("fault{}_js", std::process::id());
    let mut daemon = dgvd(&config("js", &ns, "[inputs]\njoint_state_max_age_ms = 30.0\n"));
    let names = ServiceNames::new(&ns).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let increments = open_subscriber::<_, ActionIncrements>(&node, &names.action_increments).unwrap();
    let mut js = driver(&ns);
    let before = statuses_for(&increments, Duration::from_millis(800));
    assert!(
        before.iter().rev().take(10).all(|s| s.2 == StatusReason::NoTask),
        "alive: {:?}",
        before.last()
    );

    kill9(&mut js);
    let killed_at = monotonic_ns();
    let after = statuses_for(&increments, Duration::from_millis(500));
    let first_brake = after
        .iter()
        .find(|s| s.1 == PlannerStatus::Brake)
        .expect("dgvd brakes");
    assert_eq!(first_brake.2, StatusReason::JointStateStale);
    // Stale after 30 ms; at 50 Hz the next cycle sees it: within 30 + 20 ms (+ scheduling slack).
    let delay_ms = (first_brake.0 - killed_at) as f64 / 1e6;
    println!("braked {delay_ms:.1} ms after the joint-state publisher was killed (stale limit 30 ms, period 20 ms)");
    assert!(
        delay_ms < 30.0 + 20.0 + 40.0,
        "braked {delay_ms:.1} ms after the publisher died"
    );
    assert!(after.iter().rev().take(5).all(|s| s.1 == PlannerStatus::Brake));

    // A new driver process (sequence numbers start over) is accepted.
    let mut js = driver(&ns);
    let resumed = statuses_for(&increments, Duration::from_millis(800));
    assert!(
        resumed.iter().rev().take(5).all(|s| s.2 == StatusReason::NoTask),
        "resumed: {:?}",
        resumed.last()
    );
    kill9(&mut js);
    kill9(&mut daemon);
}

#[test]
fn clients_keep_their_ports_across_a_dgvd_sigkill_and_restart_which_removes_the_stale_shared_memory() {
    let _serial = serial();
    let ns = format!("fault{}_restart", std::process::id());
    let cfg = config("restart", &ns, "");
    let mut daemon = dgvd(&cfg);
    let names = ServiceNames::new(&ns).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let joint = open_publisher::<_, JointState>(&node, &names.joint_state).unwrap();
    let increments = open_subscriber::<_, ActionIncrements>(&node, &names.action_increments).unwrap();
    let mut sequence = 0;
    let mut run_for = |d: Duration| {
        let end = Instant::now() + d;
        let mut received = Vec::new();
        while Instant::now() < end {
            sequence += 1;
            let mut s = JointState::zeroed();
            s.sequence = sequence;
            s.timestamp_ns = monotonic_ns();
            s.position_rad = core::array::from_fn(|j| [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785][j % 7]);
            s.arm_valid = [1, 1];
            joint.send_copy(s).unwrap();
            while let Some(m) = increments.receive().unwrap() {
                received.push(m.payload().joint_state_sequence);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        received
    };
    assert!(
        run_for(Duration::from_millis(600)).iter().any(|&s| s > 0),
        "first dgvd answers"
    );
    kill9(&mut daemon); // SIGKILL: no cleanup, no final hold
    assert!(
        run_for(Duration::from_millis(300)).len() <= 4,
        "nothing new while dgvd is dead"
    );
    assert!(
        dgv_ipc::count_dead_nodes::<ipc::Service>(iceoryx2::config::Config::global_config()) >= 1,
        "the killed dgvd left its node's shared memory behind"
    );
    let mut daemon = dgvd(&cfg);
    let after = run_for(Duration::from_millis(1200));
    assert!(
        after.iter().filter(|&&s| s > 0).count() >= 10,
        "the restarted dgvd reaches the same ports: {} increments",
        after.len()
    );
    assert_eq!(
        dgv_ipc::count_dead_nodes::<ipc::Service>(iceoryx2::config::Config::global_config()),
        0,
        "the restarted dgvd removed the stale shared memory"
    );
    kill9(&mut daemon);
}

#[test]
fn when_priors_stop_the_last_objects_are_kept_and_flagged_then_dgvd_holds() {
    let _serial = serial();
    use dgv_ipc::{Arms, InputFlags, PerceptionPriors, TaskCommand, TaskCommandKind};
    let ns = format!("fault{}_priors", std::process::id());
    let mut daemon = dgvd(&config(
        "priors",
        &ns,
        "[inputs]\npriors_max_age_ms = 100.0\npriors_hold_after_ms = 300.0\n",
    ));
    let names = ServiceNames::new(&ns).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let priors = open_publisher::<_, PerceptionPriors>(&node, &names.perception_priors).unwrap();
    let task = open_publisher::<_, TaskCommand>(&node, &names.task_command).unwrap();
    let increments = open_subscriber::<_, ActionIncrements>(&node, &names.action_increments).unwrap();
    let mut js = driver(&ns);
    std::thread::sleep(Duration::from_millis(300));
    task.send_copy(TaskCommand::new(
        TaskCommandKind::Start,
        Arms::BOTH,
        0,
        1,
        monotonic_ns(),
    ))
    .unwrap();
    for k in 1..=20 {
        let mut p = PerceptionPriors::zeroed();
        p.sequence = k;
        p.timestamp_ns = monotonic_ns();
        priors.send_copy(p).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    let stopped = monotonic_ns();
    let mut log = Vec::new();
    let end = Instant::now() + Duration::from_millis(600);
    while Instant::now() < end {
        while let Some(s) = increments.receive().unwrap() {
            let m = s.payload();
            log.push((
                (monotonic_ns() - stopped) as f64 / 1e6,
                m.input_flags,
                StatusReason::from_u32(m.reason).unwrap(),
            ));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    kill9(&mut js);
    kill9(&mut daemon);
    let fresh = log.iter().filter(|l| l.0 < 40.0);
    assert!(
        fresh
            .clone()
            .all(|l| l.1 & InputFlags::PRIORS_INHERITED == 0 && l.2 == StatusReason::NoModel),
        "fresh: {log:?}"
    );
    let inherited = log.iter().filter(|l| (150.0..280.0).contains(&l.0));
    assert!(
        inherited.clone().count() > 3
            && inherited
                .clone()
                .all(|l| l.1 & InputFlags::PRIORS_INHERITED != 0 && l.2 == StatusReason::NoModel),
        "inherited: {log:?}"
    );
    let old = log.iter().filter(|l| l.0 > 380.0);
    assert!(
        old.clone().count() > 3 && old.clone().all(|l| l.2 == StatusReason::PriorsStale),
        "too old: {log:?}"
    );
}

#[test]
fn a_subscriber_that_never_reads_does_not_disturb_the_loop() {
    let _serial = serial();
    use dgv_ipc::Diagnostics;
    let ns = format!("fault{}_slow", std::process::id());
    let mut daemon = dgvd(&config("slow", &ns, ""));
    let names = ServiceNames::new(&ns).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    // Subscribed to everything dgvd publishes, never receiving: its buffers fill and overflow.
    let _stuck_increments = open_subscriber::<_, ActionIncrements>(&node, &names.action_increments).unwrap();
    let _stuck_diagnostics = open_subscriber::<_, Diagnostics>(&node, &names.diagnostics).unwrap();
    let monitor_node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let diagnostics = open_subscriber::<_, Diagnostics>(&monitor_node, &names.diagnostics).unwrap();
    let end = Instant::now() + Duration::from_millis(1500);
    let (mut first, mut last) = (None, None);
    while Instant::now() < end {
        while let Some(s) = diagnostics.receive().unwrap() {
            let d = *s.payload();
            first.get_or_insert(d);
            last = Some(d);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    kill9(&mut daemon);
    let (first, last) = (first.expect("diagnostics"), last.expect("diagnostics"));
    let cycles = last.cycle_sequence - first.cycle_sequence;
    // 1.5 s at 50 Hz: ~75 cycles; the stuck subscriber's full buffers cost the loop nothing.
    assert!(cycles >= 50, "{cycles} cycles");
    assert!(
        last.deadline_misses_total - first.deadline_misses_total <= 2,
        "misses: {}",
        last.deadline_misses_total - first.deadline_misses_total
    );
}

#[test]
fn under_cpu_overload_misses_are_counted_and_periods_skipped_never_run_late_in_a_burst() {
    let _serial = serial();
    use dgv_ipc::Diagnostics;
    let ns = format!("fault{}_load", std::process::id());
    // 1 kHz without real-time priority, so the load below really competes with the loop.
    let cfg = config("load", &ns, "");
    std::fs::write(
        &cfg,
        std::fs::read_to_string(&cfg)
            .unwrap()
            .replace("rate_hz = 50.0", "rate_hz = 1000.0"),
    )
    .unwrap();
    let mut daemon = dgvd(&cfg);
    let names = ServiceNames::new(&ns).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let increments = open_subscriber::<_, ActionIncrements>(&node, &names.action_increments).unwrap();
    let diagnostics = open_subscriber::<_, Diagnostics>(&node, &names.diagnostics).unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let burners: Vec<_> = (0..4)
        .map(|_| {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let mut x = 0u64;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
                }
                x
            })
        })
        .collect();
    let mut t0s = Vec::new();
    let (mut first, mut last) = (None, None);
    let end = Instant::now() + Duration::from_millis(2000);
    while Instant::now() < end {
        while let Some(s) = increments.receive().unwrap() {
            t0s.push((s.payload().cycle_sequence, s.payload().t0_ns));
        }
        while let Some(s) = diagnostics.receive().unwrap() {
            let d = *s.payload();
            first.get_or_insert(d);
            last = Some(d);
        }
        std::thread::yield_now();
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    for b in burners {
        b.join().unwrap();
    }
    kill9(&mut daemon);
    // Consecutive cycles start whole periods apart, never closer: no catch-up burst.
    let period = 1_000_000;
    for w in t0s.windows(2) {
        if w[1].0 == w[0].0 + 1 {
            let gap = w[1].1 - w[0].1;
            assert!(
                gap >= period && gap % period == 0,
                "cycles {} → {}: t0 gap {gap} ns",
                w[0].0,
                w[1].0
            );
        }
    }
    let (first, last) = (first.unwrap(), last.unwrap());
    let misses = last.deadline_misses_total - first.deadline_misses_total;
    let skipped = last.skipped_periods_total - first.skipped_periods_total;
    println!(
        "under load: {} cycles, {misses} deadline misses, {skipped} periods skipped",
        last.cycle_sequence - first.cycle_sequence
    );
    assert!(skipped >= misses, "every miss skips at least one period");
}

/// Diagnostics cycles received over `d`.
fn diagnostics_cycles(
    sub: &iceoryx2::port::subscriber::Subscriber<ipc::Service, dgv_ipc::Diagnostics, ()>,
    d: Duration,
) -> Vec<u64> {
    received_for(sub, d, |m: &dgv_ipc::Diagnostics| m.cycle_sequence)
}

#[test]
fn a_second_dgvd_on_a_live_namespace_exits_non_zero_naming_it_and_the_first_keeps_running() {
    let _serial = serial();
    let ns = format!("fault{}_master", std::process::id());
    let cfg = config("master", &ns, "");
    let mut first = dgvd(&cfg);
    let names = ServiceNames::new(&ns).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    std::thread::sleep(Duration::from_millis(400));
    let diagnostics = open_subscriber::<_, dgv_ipc::Diagnostics>(&node, &names.diagnostics).unwrap();
    let before = diagnostics_cycles(&diagnostics, Duration::from_millis(300));
    assert!(!before.is_empty(), "the first dgvd publishes diagnostics");

    let (code, stderr) = dgvd_to_exit(&cfg);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("namespace `{ns}` already has a planner")),
        "{stderr}"
    );
    assert!(
        stderr.contains(&format!("pid {}", first.id())),
        "names the holder: {stderr}"
    );

    let after = diagnostics_cycles(&diagnostics, Duration::from_millis(400));
    assert!(
        after.len() >= 10 && after.first() > before.last(),
        "the first dgvd's cycles go on: {} after, last before {:?}",
        after.len(),
        before.last()
    );
    assert!(first.try_wait().unwrap().is_none(), "the first dgvd still runs");
    kill9(&mut first);
}

#[test]
fn after_a_sigkill_a_new_dgvd_takes_the_namespace_within_two_seconds() {
    let _serial = serial();
    let ns = format!("fault{}_takeover", std::process::id());
    let cfg = config("takeover", &ns, "");
    let mut first = dgvd(&cfg);
    std::thread::sleep(Duration::from_millis(500));
    assert!(first.try_wait().unwrap().is_none());
    kill9(&mut first); // SIGKILL: no cleanup
    let killed_at = Instant::now();
    let mut second = dgvd(&cfg);
    let names = ServiceNames::new(&ns).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let diagnostics = open_subscriber::<_, dgv_ipc::Diagnostics>(&node, &names.diagnostics).unwrap();
    let mut answered = None;
    while killed_at.elapsed() < Duration::from_secs(2) {
        if !diagnostics_cycles(&diagnostics, Duration::from_millis(50)).is_empty() {
            answered = Some(killed_at.elapsed());
            break;
        }
        assert!(second.try_wait().unwrap().is_none(), "the new dgvd exited");
    }
    assert!(
        answered.is_some(),
        "no diagnostics from the new dgvd within 2 s of the SIGKILL"
    );
    kill9(&mut second);
}

#[test]
fn dgvd_refuses_a_namespace_whose_increments_another_process_already_publishes() {
    let _serial = serial();
    let ns = format!("fault{}_rogue", std::process::id());
    let names = ServiceNames::new(&ns).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let rogue = open_publisher::<_, ActionIncrements>(&node, &names.action_increments).unwrap();
    let (code, stderr) = dgvd_to_exit(&config("rogue", &ns, ""));
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("already has another publisher"), "{stderr}");
    assert_eq!(
        dgv_ipc::publisher_count::<_, ActionIncrements>(&node, &names.action_increments).unwrap(),
        1,
        "the refused dgvd left no publisher behind"
    );
    drop(rogue);
}

#[test]
fn a_driver_side_echo_warns_when_increments_have_two_publishers() {
    let _serial = serial();
    let ns = format!("fault{}_twopub", std::process::id());
    let mut daemon = dgvd(&config("twopub", &ns, ""));
    std::thread::sleep(Duration::from_millis(400));
    let names = ServiceNames::new(&ns).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let dgv = PathBuf::from(env!("CARGO_BIN_EXE_dgvd")).with_file_name("dgv");
    let echo = |extra_publisher: bool| {
        let _rogue = extra_publisher
            .then(|| open_publisher::<_, ActionIncrements>(&node, &names.action_increments).unwrap());
        let out = Command::new(&dgv)
            .args(["-n", &ns, "echo", "action_increments", "--count", "1"])
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    assert!(!echo(false).contains("publishers"), "one planner: no warning");
    let warned = echo(true);
    assert!(
        warned.contains("has 2 publishers: more than one planner"),
        "{warned}"
    );
    kill9(&mut daemon);
}
