//! `dgv check-recording` finds limit and collision violations in recordings, and passes clean
//! ones.

use std::process::Command;

use dgv_ipc::{ActionIncrements, Topic};
use dgv_recording::Recorder;

const HOME: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

fn recording(name: &str, message: ActionIncrements) -> std::path::PathBuf {
    let path = std::env::temp_dir().join(format!("dgv-check-{}-{name}.mcap", std::process::id()));
    let mut r = Recorder::create(&path, &Default::default()).unwrap();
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

fn folded(samples: u32, elbow_rad_s: f64) -> ActionIncrements {
    let mut m = at_home(samples);
    m.start_position_rad[3] = -2.95; // elbow folded onto the upper arm
    m.start_position_rad[1] = 0.0;
    m.start_position_rad[5] = 0.5;
    for k in 0..samples as usize {
        m.position_increment_rad[k][3] = elbow_rad_s * 1e-3;
        m.velocity_rad_s[k][3] = elbow_rad_s;
    }
    m
}

#[test]
fn a_motion_that_deepens_a_self_collision_is_reported() {
    let (ok, report) = check(&recording("folding", folded(100, -1.0)));
    assert!(!ok, "{report}");
    assert!(
        report.contains("entering or deepening a collision 10"),
        "{report}"
    );
}

#[test]
fn a_hold_in_a_measured_configuration_already_in_contact_passes_and_is_counted_as_such() {
    let (ok, report) = check(&recording("folded-hold", folded(10, 0.0)));
    assert!(ok, "{report}");
    assert!(
        report.contains("in contact no deeper than the measured start 1;"),
        "{report}"
    );
}

#[test]
fn cycle_report_names_the_cycle_that_missed_and_its_slowest_stage() {
    use dgv_ipc::{Diagnostics, Stage};
    let path = std::env::temp_dir().join(format!("dgv-cycles-{}.mcap", std::process::id()));
    let mut r = Recorder::create(&path, &Default::default()).unwrap();
    for cycle in 1..=3u64 {
        let mut d = Diagnostics::zeroed();
        d.cycle_sequence = cycle;
        d.cycle_compute_ns = 300_000;
        if cycle == 3 {
            d.deadline_misses_total = 1;
            d.skipped_periods_total = 1;
            d.cycle_compute_ns = 70_000_000;
            d.stage_compute_ns[Stage::Gnn as usize] = 69_000_000;
        }
        r.write(Topic::Diagnostics, &d, cycle).unwrap();
    }
    r.finish(Default::default()).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_dgv"))
        .args(["cycle-report", "--slowest", "1"])
        .arg(&path)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{report}");
    assert!(report.contains("3 cycles"), "{report}");
    assert!(report.contains("miss (1 missed, 1 skipped"), "{report}");
    assert!(report.contains("cycle 3: wake 0 µs late, compute 70000 µs [inputs 0, graph_window 0, subgraph_update 0, gnn 69000"), "{report}");
    assert_eq!(
        report.matches("cycle 3:").count(),
        2,
        "the miss and the slowest: {report}"
    );
}

#[test]
fn a_safety_hold_is_attributed_to_the_pair_it_was_close_to_and_measured_states_get_their_closest_approach() {
    use dgv_core::config::Config;
    use dgv_ipc::{JointState, ObjectPrior, PerceptionPriors, StatusReason};
    use dgv_robot::robot::RobotModel;
    let config = Config::embedded_default().unwrap();
    let robot = RobotModel::load(&config.robot.urdf, dgv_ipc::limits::MAX_OBJECTS).unwrap();
    let mut frames = robot.kinematics.frame_buffer();
    let home: [f64; 14] = core::array::from_fn(|j| HOME[j % 7]);
    robot.kinematics.compute(&home, &mut frames);
    let grasp = frames[robot.kinematics.frame_index("arm0_grasp").unwrap()].translation;
    // A 2-cm obstacle cube between arm 0's fingers: closer to the hand than the margin.
    let mut priors = PerceptionPriors::zeroed();
    priors.sequence = 1;
    priors.object_count = 1;
    priors.objects[0] = ObjectPrior {
        id: 7,
        pose: [grasp.x, grasp.y, grasp.z, 0.0, 0.0, 0.0, 1.0],
        box_m: [-0.01, -0.01, -0.01, 0.01, 0.01, 0.01],
        ..ObjectPrior::zeroed()
    };
    let mut state = JointState::zeroed();
    state.position_rad = home;
    let mut hold = at_home(10);
    hold.reason = StatusReason::SafetyHold as u32;
    hold.priors_sequence = 1;
    let path = std::env::temp_dir().join(format!("dgv-check-{}-hold.mcap", std::process::id()));
    let mut r = Recorder::create(&path, &Default::default()).unwrap();
    r.write(Topic::PerceptionPriors, &priors, 1).unwrap();
    r.write(Topic::JointState, &state, 2).unwrap();
    r.write(Topic::ActionIncrements, &hold, 3).unwrap();
    r.finish(Default::default()).unwrap();
    let (ok, report) = check(&path);
    assert!(ok, "{report}");
    assert!(report.contains("1 safety holds"), "{report}");
    assert!(report.contains("object    arm0_hand – object 7"), "{report}");
    assert!(
        report.contains("closest approach of the measured joint states"),
        "{report}"
    );
    assert!(report.contains("arm0_hand – object 7"), "{report}");
}

/// A message planned from a commanded start (elbow −2.95 rad, folded into the upper arm) that
/// folds 0.03 rad further on a smooth profile, and the joint state it was planned from.
fn folding_from_commanded(measured_elbow_rad: f64) -> (dgv_ipc::JointState, ActionIncrements) {
    let mut m = folded(200, 0.0);
    m.joint_state_sequence = 5;
    let (v_max, period_s) = (0.3, 0.2);
    let mut previous = 0.0;
    for k in 0..200usize {
        let t = (k + 1) as f64 * 1e-3;
        // Position of v(t) = v_max (1 − cos 2πt/T) / 2, integrated.
        let x = v_max / 2.0
            * (t - period_s / (2.0 * std::f64::consts::PI)
                * (2.0 * std::f64::consts::PI * t / period_s).sin());
        m.position_increment_rad[k][3] = -(x - previous);
        m.velocity_rad_s[k][3] = -v_max / 2.0 * (1.0 - (2.0 * std::f64::consts::PI * t / period_s).cos());
        previous = x;
    }
    let mut js = dgv_ipc::JointState::zeroed();
    js.sequence = 5;
    js.position_rad = m.start_position_rad;
    js.position_rad[3] = measured_elbow_rad;
    (js, m)
}

fn recording_with_state(
    name: &str,
    state: Option<dgv_ipc::JointState>,
    message: ActionIncrements,
) -> std::path::PathBuf {
    let path = std::env::temp_dir().join(format!("dgv-check-{}-{name}.mcap", std::process::id()));
    let mut r = Recorder::create(&path, &Default::default()).unwrap();
    if let Some(js) = state {
        r.write(Topic::JointState, &js, 1).unwrap();
    }
    r.write(Topic::ActionIncrements, &message, 2).unwrap();
    r.finish(Default::default()).unwrap();
    path
}

#[test]
fn a_plan_from_the_commanded_point_is_judged_against_the_measured_state_it_was_planned_from() {
    // The arm is measured folded deeper (−3.0 rad) than the plan ever goes: no deepening.
    let (js, m) = folding_from_commanded(-3.0);
    let (ok, report) = check(&recording_with_state("commanded-deeper-measured", Some(js), m));
    assert!(ok, "{report}");
    // Without the joint state the message's own start is the reference: the fold deepens it.
    let (ok, report) = check(&recording_with_state("commanded-no-state", None, m));
    assert!(!ok, "{report}");
    assert!(
        !report.contains("entering or deepening a collision 0 "),
        "{report}"
    );
}
