//! `dgv check-recording` finds limit and collision violations in recordings, and passes clean
//! ones.

use std::process::Command;

use dgv_ipc::{ActionIncrements, Topic};
use dgv_tools::recording::Recorder;

const HOME: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

fn recording(name: &str, message: ActionIncrements) -> std::path::PathBuf {
    let path = std::env::temp_dir().join(format!("dgv-check-{}-{name}.mcap", std::process::id()));
    let mut r = Recorder::create(&path).unwrap();
    r.write(Topic::ActionIncrements, &message, 1).unwrap();
    r.finish(Default::default()).unwrap();
    path
}

fn check(path: &std::path::Path) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_dgv"))
        .arg("check-recording")
        .arg(path)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
    )
}

fn at_home(samples: u32) -> ActionIncrements {
    let mut m = ActionIncrements::zeroed();
    m.start_position_rad = core::array::from_fn(|j| HOME[j % 7]);
    m.sample_period_ns = 1_000_000;
    m.sample_count = samples;
    m
}

#[test]
fn a_clean_hold_passes() {
    let (ok, report) = check(&recording("clean", at_home(10)));
    assert!(ok, "{report}");
    assert!(report.contains("10 samples"), "{report}");
}

#[test]
fn a_sample_faster_than_the_velocity_limit_is_reported() {
    let mut m = at_home(3);
    m.position_increment_rad[1][0] = 0.01; // 10 rad/s at 1 kHz
    m.velocity_rad_s[1][0] = 10.0;
    let (ok, report) = check(&recording("fast", m));
    assert!(!ok);
    assert!(report.contains("velocity 1"), "{report}");
    assert!(report.contains("acceleration 2"), "{report}");
}

#[test]
fn a_configuration_in_self_collision_is_reported() {
    let mut m = at_home(1);
    m.start_position_rad[3] = -3.05; // elbow folded
    m.start_position_rad[1] = 0.0;
    m.start_position_rad[5] = 0.5;
    let (ok, report) = check(&recording("folded", m));
    assert!(!ok);
    assert!(report.contains("in collision 1"), "{report}");
}
