//! Collision distances against analytic cases, and the arm model's self / inter-arm /
//! object classes on configurations whose answer is known.

use dgv_robot::collision::{capsule_capsule_m, CapsuleBoxQuery, CollisionModel, ObjectBox, PairClass};
use dgv_robot::kinematics::Kinematics;
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

const TOLERANCE_M: f64 = 1e-6;

fn p(x: f64, y: f64, z: f64) -> Point3<f64> {
    Point3::new(x, y, z)
}

fn cuboid(centre: [f64; 3], yaw: f64, half: [f64; 3]) -> ObjectBox {
    ObjectBox {
        pose: Isometry3::from_parts(
            Vector3::from(centre).into(),
            UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
        ),
        half_extents: Vector3::from(half),
        target: false,
        held_by: None,
        carried: None,
    }
}

#[test]
fn capsule_capsule_distances_equal_the_analytic_values() {
    // Parallel axes 0.5 apart, radii 0.1 each.
    let d = capsule_capsule_m(
        (p(0.0, 0.0, 0.0), p(0.0, 0.0, 1.0)),
        0.1,
        (p(0.5, 0.0, 0.0), p(0.5, 0.0, 1.0)),
        0.1,
    );
    assert!((d - 0.3).abs() < TOLERANCE_M, "{d}");
    // Skew (crossing) axes 0.5 apart.
    let d = capsule_capsule_m(
        (p(-1.0, 0.0, 0.0), p(1.0, 0.0, 0.0)),
        0.1,
        (p(0.0, -1.0, 0.5), p(0.0, 1.0, 0.5)),
        0.1,
    );
    assert!((d - 0.3).abs() < TOLERANCE_M, "{d}");
    // Collinear, end to end with a 0.2 gap between the end points.
    let d = capsule_capsule_m(
        (p(0.0, 0.0, 0.0), p(0.0, 0.0, 1.0)),
        0.05,
        (p(0.0, 0.0, 1.2), p(0.0, 0.0, 2.0)),
        0.05,
    );
    assert!((d - 0.1).abs() < TOLERANCE_M, "{d}");
    // Penetrating: axes 0.05 apart, radii 0.1 → depth 0.15.
    let d = capsule_capsule_m(
        (p(0.0, 0.0, 0.0), p(0.0, 0.0, 1.0)),
        0.1,
        (p(0.05, 0.0, 0.0), p(0.05, 0.0, 1.0)),
        0.1,
    );
    assert!((d + 0.15).abs() < TOLERANCE_M, "{d}");
}

#[test]
fn capsule_box_distances_equal_the_analytic_values() {
    let mut query = CapsuleBoxQuery::new();
    let block = cuboid([0.0, 0.0, 0.0], 0.0, [0.1, 0.2, 0.3]);
    // Above the top face.
    let d = query.signed_distance_m((p(0.0, 0.0, 0.5), p(0.0, 0.0, 1.0)), 0.05, &block);
    assert!((d - 0.15).abs() < TOLERANCE_M, "{d}");
    // Beside a vertical edge: closest feature is the corner line at (0.1, 0.2).
    let d = query.signed_distance_m((p(0.4, 0.6, -0.1), p(0.4, 0.6, 0.1)), 0.1, &block);
    assert!((d - 0.4).abs() < TOLERANCE_M, "{d}");
    // A box turned 90° about z: its y extent becomes 0.1.
    let turned = cuboid([0.0, 0.0, 0.0], std::f64::consts::FRAC_PI_2, [0.1, 0.2, 0.3]);
    let d = query.signed_distance_m((p(-1.0, 0.5, 0.0), p(1.0, 0.5, 0.0)), 0.05, &turned);
    assert!((d - 0.35).abs() < TOLERANCE_M, "{d}");
    // Straight through the centre: the shallowest way out is along x, 0.1 + 0.05.
    let d = query.signed_distance_m((p(0.0, 0.0, -1.0), p(0.0, 0.0, 1.0)), 0.05, &block);
    assert!((d + 0.15).abs() < 1e-4, "{d}");
}

fn model() -> (Kinematics, CollisionModel) {
    model_of("dual_panda.urdf")
}

fn model_of(urdf: &str) -> (Kinematics, CollisionModel) {
    let path = format!("{}/../../configs/robots/{urdf}", env!("CARGO_MANIFEST_DIR"));
    let robot = urdf_rs::read_file(path).unwrap();
    let fk = Kinematics::from_urdf(&robot).unwrap();
    let model = CollisionModel::from_urdf(&robot, &fk, 8).unwrap();
    (fk, model)
}

fn both(arm: [f64; 7]) -> [f64; 14] {
    core::array::from_fn(|i| arm[i % 7])
}

const HOME: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

#[test]
fn the_home_pose_is_free_of_every_collision_class() {
    let (fk, mut model) = model();
    let mut frames = fk.frame_buffer();
    fk.compute(&both(HOME), &mut frames);
    let c = model.clearance(&frames, &[]);
    // Beyond the default 0.02 m margin, so the filter never holds a rotation of the wrist
    // at home (link 6 and the hand, two links apart, are not a checked pair).
    assert!(c.self_m > 0.02, "{c:?}");
    assert!(c.inter_arm_m > 0.3, "{c:?}");
    assert_eq!(c.object_m, f64::INFINITY);
    let (self_pairs, inter_pairs) = model.pair_counts();
    // 13 × 13 capsule pairs (9 links' and 4 fingers' per arm), and each arm's 13 capsules
    // against the other arm's 2 mount shapes.
    assert!(
        self_pairs > 20 && inter_pairs == 169 + 2 * 13 * 2,
        "{self_pairs} self, {inter_pairs} inter-arm pairs"
    );
}

#[test]
fn arms_reaching_for_each_other_collide_across_the_table() {
    let (fk, mut model) = model();
    let mut frames = fk.frame_buffer();
    fk.compute(&both([0.0, 1.5, 0.0, -0.1, 0.0, 1.6, 0.0]), &mut frames);
    let c = model.clearance(&frames, &[]);
    assert!(c.inter_arm_m < 0.0, "{c:?}");
}

#[test]
fn a_fully_folded_elbow_is_a_self_collision() {
    let (fk, mut model) = model();
    let mut frames = fk.frame_buffer();
    fk.compute(&both([0.0, 0.0, 0.0, -3.05, 0.0, 0.5, 0.0]), &mut frames);
    let c = model.clearance(&frames, &[]);
    assert!(c.self_m < 0.0, "{c:?}");
}

#[test]
fn an_obstacle_at_the_hand_collides_but_a_target_there_may_be_grasped() {
    let (fk, mut model) = model();
    let mut frames = fk.frame_buffer();
    fk.compute(&both(HOME), &mut frames);
    let grasp = frames[fk.frame_index("arm0_grasp").unwrap()].translation.vector;
    // A cube between the fingers big enough to reach the hand body (the fingers are not
    // checked against objects: they are what touches a grasped object).
    let mut object = cuboid([grasp.x, grasp.y, grasp.z], 0.0, [0.035, 0.035, 0.035]);
    let c = model.clearance(&frames, &[object]);
    assert!(c.object_m < 0.0, "obstacle in the hand: {c:?}");
    object.target = true;
    let c = model.clearance(&frames, &[object]);
    assert!(
        c.object_m > 0.0,
        "target in the hand is exempt for the hand: {c:?}"
    );
    let hand_capsule = (0..model.capsule_count())
        .find(|&i| fk.frame_names()[model.capsule_frame(i)] == "arm0_hand")
        .unwrap();
    assert!(
        model.link_object_m(hand_capsule, 0) < 0.0,
        "the distance itself is still reported"
    );
}

#[test]
fn the_broad_phase_only_ever_under_estimates_far_distances() {
    let (fk, mut fast) = model();
    let (_, mut exact) = model();
    exact.set_exact_within_m(f64::INFINITY);
    let mut frames = fk.frame_buffer();
    fk.compute(&both(HOME), &mut frames);
    let objects: Vec<ObjectBox> = (0..8)
        .map(|i| {
            cuboid(
                [
                    -1.0 + 0.3 * i as f64,
                    0.4 * (i as f64 * 1.3).sin(),
                    0.9 + 0.1 * i as f64,
                ],
                0.3 * i as f64,
                [0.05, 0.03, 0.04],
            )
        })
        .collect();
    let a = fast.clearance(&frames, &objects);
    let b = exact.clearance(&frames, &objects);
    assert_eq!(a.object_m, b.object_m, "the closest pair is always exact");
    let mut bounded = 0;
    for c in 0..fast.capsule_count() {
        for o in 0..objects.len() {
            let (lower, truth) = (fast.link_object_m(c, o), exact.link_object_m(c, o));
            assert!(lower <= truth + 1e-9, "capsule {c} object {o}: {lower} > {truth}");
            if truth < dgv_robot::collision::DEFAULT_EXACT_WITHIN_M {
                assert!((lower - truth).abs() < 1e-9, "exact inside the cut-off");
            }
            bounded += (lower < truth - 1e-9) as usize;
        }
    }
    assert!(bounded > 0, "some far pairs took the fast path");
}

#[test]
fn a_hand_folded_down_beside_its_base_collides_with_the_pedestal_it_stands_on() {
    let (fk, mut model) = model();
    let mut frames = fk.frame_buffer();
    // Shoulder forward, elbow folded back: arm 0's hand ends low beside its own base.
    let mut q = both(HOME);
    q[..7].copy_from_slice(&[0.0, 1.2, 0.0, -2.5, 0.0, 2.5, 0.785]);
    fk.compute(&q, &mut frames);
    let c = model.clearance(&frames, &[]);
    assert!(c.self_m < -0.05, "{c:?}");
    let (link, part) = c.self_pair;
    assert_eq!(fk.frame_names()[model.part_frame(link)], "arm0_hand");
    assert!(
        part >= model.capsule_count(),
        "the other part is a fixed shape: {c:?}"
    );
    assert_eq!(fk.frame_names()[model.part_frame(part)], "arm0_link0");
    assert_eq!(model.part_name(part), Some("pedestal"));

    // The same robot without its mount sees nothing there: the links keep 3 cm.
    let mut robot = urdf_rs::read_file(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/robots/dual_panda.urdf"
    ))
    .unwrap();
    for link in &mut robot.links {
        link.collision
            .retain(|c| matches!(c.geometry, urdf_rs::Geometry::Capsule { .. }));
    }
    let mut bare = CollisionModel::from_urdf(&robot, &fk, 8).unwrap();
    assert_eq!(bare.part_count(), bare.capsule_count());
    assert!(bare.clearance(&frames, &[]).self_m > 0.02);
}

#[test]
fn fingers_folded_onto_their_own_pedestal_are_a_self_collision_though_objects_may_touch_them() {
    // Arm 0's measured state in a DGV TwoArmHandover episode (seed 103016, joint state 16277)
    // in which MuJoCo found its right finger 1.3 mm inside its pedestal; the hand capsule alone
    // keeps 7 mm from it.
    let (fk, mut model) = model_of("dual_panda_handover.urdf");
    let q = [
        0.7503, 0.5014, -0.0826, -2.689, -0.2893, 2.1942, -0.8545, 0.1222, 0.5448, -0.1894, -2.6121, -0.3978,
        3.4995, 0.4138,
    ];
    let mut frames = fk.frame_buffer();
    fk.compute(&q, &mut frames);
    let c = model.clearance(&frames, &[]);
    assert!(c.self_m < 0.0, "{c:?}");
    let (fingers, other) = c.self_pair;
    assert_eq!(fk.frame_names()[model.part_frame(fingers)], "arm0_hand");
    assert_eq!(model.part_name(fingers), Some("fingers"));
    assert_eq!(fk.frame_names()[model.part_frame(other)], "arm0_link0");
    assert_eq!(model.part_name(other), Some("pedestal"));

    // An obstacle between the fingertips is measured from the hand capsule only.
    let grasp = frames[fk.frame_index("arm0_grasp").unwrap()].translation.vector;
    let between = cuboid([grasp.x, grasp.y, grasp.z], 0.0, [0.008, 0.008, 0.008]);
    let c = model.clearance(&frames, &[between]);
    assert!(c.object_m > 0.005, "{c:?}");
    assert_eq!(model.part_name(c.object_pair.0), None, "the hand, not a finger");
}

#[test]
fn a_held_object_is_not_counted_against_the_links_next_to_its_hand_and_moves_with_the_hand() {
    let (fk, mut model) = model();
    let mut frames = fk.frame_buffer();
    let q = both(HOME);
    fk.compute(&q, &mut frames);
    // A peg-sized box inside arm 0's wrist (link 7, beside link 6).
    let wrist = frames[fk.frame_index("arm0_link7").unwrap()].translation.vector;
    let mut peg = cuboid([wrist.x, wrist.y, wrist.z], 0.0, [0.02, 0.02, 0.02]);
    let c = model.clearance(&frames, &[peg]);
    assert!(c.object_m < 0.0, "a free box in the wrist collides: {c:?}");
    peg.held_by = Some(0);
    let c = model.clearance(&frames, &[peg]);
    assert!(c.object_m > 0.0, "held by arm 0, clear of links 1–5: {c:?}");
    peg.held_by = Some(1);
    let c = model.clearance(&frames, &[peg]);
    assert!(
        c.object_m < 0.0,
        "held by the other arm, arm 0's wrist still collides: {c:?}"
    );

    // Carried from the home pose to one with arm 0 turned about its base: every distance
    // equals that of a free box where the hand has taken it.
    peg.held_by = Some(0);
    model.carry(&frames, core::slice::from_mut(&mut peg));
    let mut turned = q;
    turned[0] = 0.6;
    turned[5] = 2.2;
    fk.compute(&turned, &mut frames);
    let hand = fk.frame_index("arm0_hand").unwrap();
    let home_hand = {
        let mut home_frames = fk.frame_buffer();
        fk.compute(&q, &mut home_frames);
        home_frames[hand]
    };
    let mut moved = peg;
    (moved.held_by, moved.carried) = (None, None);
    moved.pose = frames[hand] * home_hand.inverse() * peg.pose;
    assert!((moved.pose.translation.vector - peg.pose.translation.vector).norm() > 0.1);
    model.clearance(&frames, &[peg]);
    let carried: Vec<f64> = (0..model.capsule_count())
        .map(|c| model.link_object_m(c, 0))
        .collect();
    model.clearance(&frames, &[moved]);
    for (c, d) in carried.iter().enumerate() {
        let arm0_near_hand = {
            let name = &fk.frame_names()[model.capsule_frame(c)];
            name.starts_with("arm0_") && ["link6", "link7", "hand"].iter().any(|l| name.ends_with(l))
        };
        if arm0_near_hand {
            assert_eq!(*d, f64::INFINITY, "capsule {c} is next to the holding hand");
        } else {
            let free = model.link_object_m(c, 0);
            assert!(
                *d == free || (d - free).abs() < 1e-9,
                "capsule {c}: {d} against {free}"
            );
        }
    }
}

/// Which class's closest pair a witness case is about.
#[derive(Clone, Copy)]
enum Class {
    SelfCollision,
    InterArm,
    Object,
}

/// The gradient of a class's distance (m/rad) from the witness of its closest pair, against
/// central differences of the class's distance itself, at `q`; `apart`: the distance there is
/// positive (else a penetration).
fn assert_witness_gradient_matches_differences(
    fk: &Kinematics,
    model: &mut CollisionModel,
    (case, q, objects, class, apart): (&str, [f64; 14], Vec<ObjectBox>, Class, bool),
) {
    model.set_exact_within_m(10.0);
    let mut frames = fk.frame_buffer();
    let distance = |model: &mut CollisionModel, frames: &mut Vec<Isometry3<f64>>, q: &[f64; 14]| {
        fk.compute(q, frames);
        let c = model.clearance(frames, &objects);
        match class {
            Class::SelfCollision => (c.self_m, c.self_pair),
            Class::InterArm => (c.inter_arm_m, c.inter_arm_pair),
            Class::Object => (c.object_m, c.object_pair),
        }
    };
    let (d, pair) = distance(model, &mut frames, &q);
    assert_eq!(d > 0.0, apart, "{case}: d = {d} m");
    let pair_class = match class {
        Class::Object => PairClass::Object,
        _ => PairClass::Robot,
    };
    let analytic = model
        .witness(&frames, &objects, pair_class, pair)
        .expect("a witness")
        .distance_gradient(fk, &frames);
    let h = 1e-6;
    let mut moved = false;
    for j in 0..14 {
        let (mut up, mut down) = (q, q);
        up[j] += h;
        down[j] -= h;
        let (d_up, pair_up) = distance(model, &mut frames, &up);
        let (d_down, pair_down) = distance(model, &mut frames, &down);
        assert_eq!(
            (pair_up, pair_down),
            (pair, pair),
            "{case}: the closest pair stays"
        );
        let differences = (d_up - d_down) / (2.0 * h);
        assert!(
            (analytic[j] - differences).abs() <= 1e-5 + 1e-3 * differences.abs(),
            "{case} (d = {d:.4} m), joint {j}: {:.6} from the witness, {differences:.6} by differences",
            analytic[j]
        );
        moved |= differences.abs() > 1e-3;
    }
    assert!(moved, "{case}: some joint moves the distance");
}

#[test]
fn the_witness_gradient_of_each_kind_of_pair_is_the_distances_rate_of_change() {
    let (fk, mut model) = model();
    // Two capsules of one arm, in penetration: the fully folded elbow.
    let mut folded = both(HOME);
    folded[..7].copy_from_slice(&[0.0, 0.0, 0.0, -3.05, 0.0, 0.5, 0.0]);
    // Two arms, apart and in penetration: a fifth and all of the way from home to reaching
    // across the table for each other.
    let reach = [0.0, 1.5, 0.0, -0.1, 0.0, 1.6, 0.0];
    let reaching: [f64; 14] = core::array::from_fn(|i| {
        HOME[i % 7] + 0.2 * (reach[i % 7] - HOME[i % 7]) + if i == 7 { 0.05 } else { 0.0 }
    });
    let mut crossing = both(reach);
    crossing[7] = 0.05;
    // A capsule and the pedestal fixed to the arm's base.
    let mut beside_base = both(HOME);
    beside_base[..7].copy_from_slice(&[0.0, 1.2, 0.0, -2.5, 0.0, 2.5, 0.785]);
    // A box in the world, apart from the hand and in it; one the other arm's hand carries (both
    // sides move).
    let q = both(HOME);
    let mut frames = fk.frame_buffer();
    fk.compute(&q, &mut frames);
    let wrist = frames[fk.frame_index("arm0_link7").unwrap()].translation.vector;
    let near = cuboid(
        [wrist.x + 0.12, wrist.y + 0.03, wrist.z - 0.02],
        0.3,
        [0.03, 0.04, 0.02],
    );
    let inside = cuboid([wrist.x + 0.01, wrist.y, wrist.z], 0.3, [0.03, 0.04, 0.05]);
    let mut carried = near;
    carried.held_by = Some(1);
    model.carry(&frames, core::slice::from_mut(&mut carried));
    assert!(carried.carried.is_some(), "the box is carried");
    for case in [
        ("folded elbow", folded, vec![], Class::SelfCollision, false),
        ("arms apart", reaching, vec![], Class::InterArm, true),
        ("arms crossing", crossing, vec![], Class::InterArm, false),
        ("pedestal", beside_base, vec![], Class::SelfCollision, false),
        ("box apart", q, vec![near], Class::Object, true),
        ("box met", q, vec![inside], Class::Object, false),
        ("carried box", q, vec![carried], Class::Object, true),
    ] {
        assert_witness_gradient_matches_differences(&fk, &mut model, case);
    }
}
