//! `dgvd` as a real process: inputs from this test process over iceoryx2, increments and
//! diagnostics back, SIGTERM → final hold → exit 0; bad configs → non-zero exit naming the key.

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

use dgv_core::clock::monotonic_ns;
use dgv_ipc::{
    open_publisher, open_subscriber, ActionIncrements, Arms, Diagnostics, JointState, PlannerStatus,
    ServiceNames, StatusReason, TaskCommand, TaskCommandKind,
};
use iceoryx2::prelude::*;

mod common;
use common::{spawn_dgvd, terminate, write_config};

const RATE_HZ: f64 = 50.0;
const PERIOD_NS: u64 = 20_000_000;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn home_state(sequence: u64) -> JointState {
    let mut s = JointState::zeroed();
    s.sequence = sequence;
    s.timestamp_ns = monotonic_ns();
    let home = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    for j in 0..14 {
        s.position_rad[j] = home[j % 7];
    }
    s.gripper_width_m = [0.08, 0.0];
    s.arm_valid = [1, 1];
    s
}

#[test]
fn dgvd_publishes_increments_and_diagnostics_at_its_rate_and_holds_on_sigterm() {
    let namespace = format!("test{}_loop", std::process::id());
    let urdf = repo().join("configs/robots/dual_panda.urdf");
    let config = write_config(
        "loop",
        &format!(
            "[daemon]\nnamespace = \"{namespace}\"\nrate_hz = {RATE_HZ}\n[robot]\nurdf = \"{}\"\n\
             [realtime]\nlock_memory = false\npriority = 0\n",
            urdf.display()
        ),
    );
    let mut dgvd = spawn_dgvd(&config);

    let names = ServiceNames::new(&namespace).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let joint_pub = open_publisher::<_, JointState>(&node, &names.joint_state).unwrap();
    let task_pub = open_publisher::<_, TaskCommand>(&node, &names.task_command).unwrap();
    let increments = open_subscriber::<_, ActionIncrements>(&node, &names.action_increments).unwrap();
    let diagnostics = open_subscriber::<_, Diagnostics>(&node, &names.diagnostics).unwrap();

    let mut received: Vec<ActionIncrements> = Vec::new();
    let mut diag: Vec<Diagnostics> = Vec::new();
    let mut sequence = 0;
    let mut task_sent = false;
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(1500) {
        sequence += 1;
        joint_pub.send_copy(home_state(sequence)).unwrap();
        if !task_sent && start.elapsed() > Duration::from_millis(500) {
            let mut c = TaskCommand::new(TaskCommandKind::Start, Arms::BOTH, 42, 1, monotonic_ns());
            c.set_instruction("lift the pot");
            task_pub.send_copy(c).unwrap();
            task_sent = true;
        }
        while let Some(s) = increments.receive().unwrap() {
            received.push(*s.payload());
        }
        while let Some(s) = diagnostics.receive().unwrap() {
            diag.push(*s.payload());
        }
        std::thread::sleep(Duration::from_millis(2));
    }

    // SIGTERM: the daemon finishes its cycle, publishes a final hold and exits 0.
    let stderr = terminate(&mut dgvd);
    while let Some(s) = increments.receive().unwrap() {
        received.push(*s.payload());
    }

    // At 50 Hz for 1.5 s, ~75 cycles; allow a loaded machine to lose a good part of them.
    assert!(
        received.len() >= 30,
        "only {} increments: {stderr}",
        received.len()
    );
    let last = received.last().unwrap();
    assert_eq!(PlannerStatus::from_u32(last.status), Some(PlannerStatus::Hold));
    assert_eq!(StatusReason::from_u32(last.reason), Some(StatusReason::Shutdown));

    let cycles = &received[..received.len() - 1];
    for pair in cycles.windows(2) {
        assert_eq!(
            pair[1].cycle_sequence,
            pair[0].cycle_sequence + 1,
            "cycles are consecutive"
        );
        let dt = pair[1].t0_ns - pair[0].t0_ns;
        assert_eq!(dt % PERIOD_NS, 0, "plans start on the period grid");
        assert!(pair[1].joint_state_sequence >= pair[0].joint_state_sequence);
    }
    let on_grid = cycles
        .windows(2)
        .filter(|p| p[1].t0_ns - p[0].t0_ns == PERIOD_NS)
        .count();
    assert!(
        on_grid * 10 >= (cycles.len() - 1) * 9,
        "periods skipped too often"
    );
    // Every plan names an input it was computed from, never a future one.
    for inc in cycles.iter().filter(|i| i.joint_state_sequence > 0) {
        assert!(inc.joint_state_sequence <= sequence);
        assert_eq!(inc.sample_count, 40, "2 periods at 1 kHz");
        assert_eq!(inc.sample_period_ns, 1_000_000);
        assert_eq!(inc.start_position_rad, home_state(0).position_rad);
        assert!(inc.position_increment_rad[..40]
            .iter()
            .flatten()
            .all(|d| *d == 0.0));
    }
    let reasons: Vec<_> = cycles
        .iter()
        .map(|i| StatusReason::from_u32(i.reason).unwrap())
        .collect();
    assert!(reasons.contains(&StatusReason::NoTask), "before the task started");
    let after_start = cycles.iter().find(|i| i.task_id == 42).expect("task start seen");
    assert_eq!(
        StatusReason::from_u32(after_start.reason),
        Some(StatusReason::NoModel)
    );
    assert_eq!(
        after_start.gripper_command,
        [0.0, 1.0],
        "open and closed grippers held"
    );

    // Diagnostics: one per cycle, same sequence numbers, counting the accepted inputs.
    assert!(!diag.is_empty());
    for d in &diag {
        let inc = cycles.iter().find(|i| i.cycle_sequence == d.cycle_sequence);
        if let Some(inc) = inc {
            assert_eq!(d.status, inc.status);
            assert_eq!(d.reason, inc.reason);
        }
        assert!(d.actual_wakeup_ns >= d.scheduled_wakeup_ns);
    }
    let last_diag = diag.last().unwrap();
    assert!(last_diag.joint_states_received_total > 0);
    assert_eq!(last_diag.task_commands_received_total, 1);
    assert_eq!(last_diag.rejected_total.iter().sum::<u64>(), 0);
}

#[test]
fn dgvd_refuses_a_bad_config_with_the_key_and_a_nonzero_exit() {
    for (name, body, expected) in [
        (
            "range",
            "[daemon]\nrate_hz = 0.5\n",
            "`daemon.rate_hz` = 0.5 is out of range: allowed 1..=1000",
        ),
        (
            "unknown",
            "[realtime]\npriorty = 3\n",
            "unknown config key `realtime.priorty`",
        ),
        ("missing", "[robot]\nurdf = \"nope.urdf\"\n", "`robot.urdf`: file"),
        (
            "type",
            "[graph]\nwindow = \"8\"\n",
            "`graph.window` must be an integer",
        ),
    ] {
        let config = write_config(name, body);
        let out = Command::new(env!("CARGO_BIN_EXE_dgvd"))
            .arg("--config")
            .arg(&config)
            .arg("--check")
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {stderr}");
        assert!(stderr.contains(expected), "{name}: {stderr}");
    }
}

#[test]
fn dgvd_refuses_a_urdf_the_planner_cannot_use_naming_the_joint() {
    let text = std::fs::read_to_string(repo().join("configs/robots/dual_panda.urdf")).unwrap();
    let dir = std::env::temp_dir().join(format!("dgv-test-{}-urdf", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, urdf, expected) in [
        ("nojerk", text.replace(" version=\"1.2\"", ""), "arm0_joint1"),
        (
            "nojoint",
            text.replace("arm1_joint6", "arm1_jointX"),
            "arm1_joint6",
        ),
        ("garbage", "<robot".to_owned(), "cannot be read"),
    ] {
        let path = dir.join(format!("{name}.urdf"));
        std::fs::write(&path, urdf).unwrap();
        let config = write_config(name, &format!("[robot]\nurdf = \"{}\"\n", path.display()));
        let out = Command::new(env!("CARGO_BIN_EXE_dgvd"))
            .arg("--config")
            .arg(&config)
            .arg("--check")
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {stderr}");
        assert!(stderr.contains(expected), "{name}: {stderr}");
    }
}

#[test]
fn the_shared_memory_dgvd_creates_is_not_accessible_to_other_users() {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let cfg = write_config(
        "permissions",
        &format!("[daemon]\nnamespace = \"perm{}\"\n", std::process::id()),
    );
    let started = std::time::SystemTime::now() - Duration::from_secs(1);
    let mut dgvd = spawn_dgvd(&cfg);
    std::thread::sleep(Duration::from_millis(800));
    let mut checked = 0;
    for dir in ["/dev/shm", "/tmp/iceoryx2/services", "/tmp/iceoryx2/nodes"] {
        let Ok(entries) = std::fs::read_dir(dir) else {
            continue;
        };
        for entry in entries.flatten() {
            let Ok(meta) = entry.metadata() else { continue };
            let ours = meta.uid() == unsafe { libc::geteuid() };
            let new = meta.modified().is_ok_and(|m| m >= started);
            if !(ours && new && entry.file_name().to_string_lossy().starts_with("iox2_")) {
                continue;
            }
            let mode = meta.permissions().mode();
            assert_eq!(
                mode & 0o007,
                0,
                "{} is open to other users: {mode:o}",
                entry.path().display()
            );
            checked += 1;
        }
    }
    unsafe { libc::kill(dgvd.id() as i32, libc::SIGTERM) };
    dgvd.wait().unwrap();
    assert!(
        checked >= 5,
        "dgvd's five services have shared memory files ({checked} found)"
    );
}

#[test]
fn dgvd_refuses_a_corrupt_or_mismatched_model_file_naming_the_problem() {
    let shipped = std::fs::read(repo().join("configs/models/dgv_lift.safetensors")).unwrap();
    let dir = std::env::temp_dir().join(format!("dgv-test-{}-models", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A NaN in the last tensor's data (the data follow the 8-byte length and the JSON header).
    let mut nan = shipped.clone();
    let n = nan.len();
    nan[n - 4..].copy_from_slice(&f32::NAN.to_le_bytes());
    for (name, bytes, extra, expected) in [
        (
            "truncated",
            shipped[..shipped.len() / 2].to_vec(),
            "",
            "model file is not a valid safetensors file",
        ),
        ("nan", nan, "", "contains NaN or infinity"),
        (
            "mismatch",
            shipped.clone(),
            "temporal = false\n",
            "`model.temporal` = false is out of range",
        ),
        (
            "empty",
            Vec::new(),
            "",
            "model file is not a valid safetensors file",
        ),
    ] {
        let path = dir.join(format!("{name}.safetensors"));
        std::fs::write(&path, bytes).unwrap();
        let config = write_config(
            &format!("model-{name}"),
            &format!("[model]\npath = \"{}\"\n{extra}", path.display()),
        );
        let out = Command::new(env!("CARGO_BIN_EXE_dgvd"))
            .arg("--config")
            .arg(&config)
            .arg("--check")
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {stderr}");
        assert!(stderr.contains(expected), "{name}: {stderr}");
    }
}
