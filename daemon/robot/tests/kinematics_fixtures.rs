//! Our FK equals an independent implementation — robosuite's MuJoCo model — on random
//! configurations, for every base layout (fixtures from tools/robot/make_fk_fixtures.py).

use std::path::PathBuf;

use dgv_robot::kinematics::Kinematics;
use nalgebra::{Quaternion, UnitQuaternion};
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    q_rad: Vec<f64>,
    frames_xyz_wxyz: std::collections::BTreeMap<String, [f64; 7]>,
}

fn configs() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs/robots")
}

/// Worst position (m) and rotation (rad) error over the frames whose name passes `select`.
fn check(urdf: &str, fixture: &str, select: fn(&str) -> bool) -> (f64, f64, usize) {
    let robot = urdf_rs::read_file(configs().join(urdf)).unwrap();
    let fk = Kinematics::from_urdf(&robot).unwrap();
    let text = std::fs::read_to_string(configs().join("fixtures").join(fixture)).unwrap();
    let fixture: Fixture = serde_json::from_str(&text).unwrap();
    let mut frames = fk.frame_buffer();
    let (mut worst_m, mut worst_rad, mut compared) = (0.0f64, 0.0f64, 0);
    for case in &fixture.cases {
        let q: [f64; 14] = case.q_rad.clone().try_into().unwrap();
        fk.compute(&q, &mut frames);
        for (name, expected) in case.frames_xyz_wxyz.iter().filter(|(n, _)| select(n)) {
            let ours = frames[fk.frame_index(name).unwrap_or_else(|| panic!("no frame {name}"))];
            let dp = (ours.translation.vector
                - nalgebra::Vector3::new(expected[0], expected[1], expected[2]))
            .norm();
            let theirs = UnitQuaternion::from_quaternion(Quaternion::new(
                expected[3],
                expected[4],
                expected[5],
                expected[6],
            ));
            let dr = ours.rotation.angle_to(&theirs);
            worst_m = worst_m.max(dp);
            worst_rad = worst_rad.max(dr);
            compared += 1;
        }
    }
    (worst_m, worst_rad, compared)
}

fn is_link(name: &str) -> bool {
    name.contains("_link")
}

const LAYOUTS: [(&str, &str); 4] = [
    ("dual_panda.urdf", "fk_robosuite_opposed.json"),
    ("dual_panda_parallel.urdf", "fk_robosuite_parallel.json"),
    ("dual_panda_handover.urdf", "fk_robosuite_handover_opposed.json"),
    (
        "dual_panda_handover_parallel.urdf",
        "fk_robosuite_handover_parallel.json",
    ),
];

#[test]
fn link_frames_match_robosuites_mujoco_model_within_a_micrometre_in_every_layout() {
    for (urdf, fixture) in LAYOUTS {
        let (worst_m, worst_rad, compared) = check(urdf, fixture, is_link);
        println!("{urdf}: {compared} link frames, worst position error {worst_m:.3e} m, worst rotation error {worst_rad:.3e} rad");
        assert_eq!(compared, 40 * 16, "link0..7 of both arms in 40 cases");
        assert!(worst_m <= 1e-6, "{urdf}: {worst_m} m");
        assert!(worst_rad <= 1e-6, "{urdf}: {worst_rad} rad");
    }
}

/// robosuite places its hand body 0.1065 m past link7 with quaternion (0.924, 0, 0, -0.383);
/// Franka documents the flange at 0.107 m and the hand at exactly -45°, which our URDF uses.
/// The hand frames therefore agree to 0.5 mm / 0.5 mrad, and no better.
#[test]
fn hand_frames_match_robosuite_up_to_its_rounded_hand_mount() {
    for (urdf, fixture) in LAYOUTS {
        let (worst_m, worst_rad, compared) = check(urdf, fixture, |n| n.ends_with("_hand"));
        println!("{urdf}: {compared} hand frames, worst position error {worst_m:.3e} m, worst rotation error {worst_rad:.3e} rad");
        assert_eq!(compared, 40 * 2);
        assert!(worst_m <= 0.6e-3, "{urdf}: {worst_m} m");
        assert!(worst_rad <= 0.6e-3, "{urdf}: {worst_rad} rad");
    }
}
