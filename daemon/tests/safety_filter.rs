//! The safety filter never lets a limit or collision violation through: each limit class and
//! each collision class is provoked and the output checked independently. The time
//! parameterization's samples respect the limits too.

// Joint-indexed loops over parallel limit arrays read better than zipped iterators here.
#![allow(clippy::needless_range_loop)]

use dgv_core::clock::monotonic_ns;
use dgv_core::config::Config;
use dgv_core::inputs::{InputLimits, InputTracker};
use dgv_core::pipeline::{CycleContext, Pipeline, PlanReport};
use dgv_core::plan_check::{parameterize_checked, PathCheck, PlanRefusal};
use dgv_core::safety::{CollisionMargins, FilteredChunk, SafetyFilter, POSITION_MARGIN_RAD};
use dgv_core::time_parameterization::{commanded_path, PlanStart, TimeParameterizer};
use dgv_ipc::{
    open_publisher, open_subscriber, ActionIncrements, Diagnostics, JointState, PerceptionPriors,
    PlannerStatus, SafetyReason, ServiceNames, StatusReason,
};
use dgv_robot::collision::{CollisionModel, ObjectBox};
use dgv_robot::kinematics::Kinematics;
use dgv_robot::robot::{JointLimits, RobotModel};
use iceoryx2::prelude::*;
use nalgebra::{Isometry3, Vector3};
use std::time::{Duration, Instant};

mod common;
use common::{spawn_dgvd, terminate, write_config};

const URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/robots/dual_panda.urdf");
const HOME: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
const MARGIN_M: f64 = 0.02;
const DT: f64 = 0.05;

fn both(arm: [f64; 7]) -> [f64; 14] {
    core::array::from_fn(|i| arm[i % 7])
}

fn setup() -> (SafetyFilter, JointLimits, Kinematics) {
    let robot = urdf_rs::read_file(URDF).unwrap();
    let fk = Kinematics::from_urdf(&robot).unwrap();
    let collision = CollisionModel::from_urdf(&robot, &fk, 8).unwrap();
    let limits = JointLimits::from_urdf(&robot).unwrap();
    (
        SafetyFilter::new(
            limits.clone(),
            CollisionMargins::uniform(MARGIN_M),
            fk.clone(),
            collision,
            32,
        ),
        limits,
        fk,
    )
}

fn count(chunk: &FilteredChunk, reason: SafetyReason) -> u32 {
    chunk.interventions[reason as usize]
}

/// Largest finite-difference velocity / acceleration / jerk ratio to the limits.
fn ratios(start: &[f64; 14], targets: &[[f64; 14]], limits: &JointLimits, dt: f64) -> (f64, f64, f64) {
    let mut previous = *start;
    let (mut rv, mut ra, mut rj) = (0.0f64, 0.0f64, 0.0f64);
    let mut velocities: Vec<[f64; 14]> = Vec::new();
    for t in targets {
        velocities.push(core::array::from_fn(|j| (t[j] - previous[j]) / dt));
        previous = *t;
    }
    let accelerations: Vec<[f64; 14]> = velocities
        .windows(2)
        .map(|w| core::array::from_fn(|j| (w[1][j] - w[0][j]) / dt))
        .collect();
    for j in 0..14 {
        for v in &velocities {
            rv = rv.max(v[j].abs() / limits.velocity_max_rad_s[j]);
        }
        for a in &accelerations {
            ra = ra.max(a[j].abs() / limits.acceleration_max_rad_s2[j]);
        }
        for w in accelerations.windows(2) {
            rj = rj.max(((w[1][j] - w[0][j]) / dt).abs() / limits.jerk_max_rad_s3[j]);
        }
    }
    (rv, ra, rj)
}

#[test]
fn targets_beyond_position_limits_are_clamped_inside_them() {
    let (mut filter, limits, _) = setup();
    let start = both(HOME);
    let mut chunk = vec![[0.0; 14]; 4];
    chunk[0][3] = 2.4; // joint 4 upper limit is -0.0698: -2.356 + 2.4 is beyond it
    let out = filter.filter(&start, &chunk, 10.0, &[]);
    assert_eq!(count(out, SafetyReason::PositionLimit), 1);
    for t in &out.targets_rad[..out.steps] {
        for j in 0..14 {
            assert!(t[j] <= limits.position_max_rad[j] - POSITION_MARGIN_RAD + 1e-12);
            assert!(t[j] >= limits.position_min_rad[j] + POSITION_MARGIN_RAD - 1e-12);
        }
    }
}

#[test]
fn fast_jerky_chunks_are_slowed_until_velocity_acceleration_and_jerk_hold() {
    let (mut filter, limits, _) = setup();
    let start = both(HOME);
    for (name, chunk, dt, reason) in [
        ("velocity", vec![[0.2; 14]; 6], DT, SafetyReason::VelocityLimit),
        (
            "acceleration",
            (0..8)
                .map(|k| [if k % 2 == 0 { 0.05 } else { -0.05 }; 14])
                .collect::<Vec<_>>(),
            DT,
            SafetyReason::AccelerationLimit,
        ),
        (
            "jerk",
            (0..8)
                .map(|k| [[0.0, 2e-6, 0.0, -2e-6][k % 4]; 14])
                .collect::<Vec<_>>(),
            0.001,
            SafetyReason::JerkLimit,
        ),
    ] {
        let (rv, ra, rj) = ratios(&start, &chunk, &limits, dt);
        let over = match reason {
            SafetyReason::VelocityLimit => rv,
            SafetyReason::AccelerationLimit => ra,
            _ => rj,
        };
        assert!(over > 1.0, "{name}: the chunk must violate its limit ({over})");
        let out = filter.filter(&start, &chunk, dt, &[]);
        assert_eq!(count(out, reason), 1, "{name}: {:?}", out.interventions);
        assert_eq!(out.steps, chunk.len(), "{name}: slowed, not shortened");
        let (rv, ra, rj) = ratios(&start, &out.targets_rad[..out.steps], &limits, dt);
        assert!(
            rv <= 1.0 + 1e-9 && ra <= 1.0 + 1e-9 && rj <= 1.0 + 1e-9,
            "{name}: {rv} {ra} {rj}"
        );
    }
}

fn path(joint: usize, step: f64, steps: usize) -> Vec<[f64; 14]> {
    (0..steps)
        .map(|_| core::array::from_fn(|j| if j == joint { step } else { 0.0 }))
        .collect()
}

#[test]
fn a_chunk_that_would_hit_the_other_arm_is_cut_before_the_contact() {
    let (mut filter, _, _) = setup();
    // Both arms stretched towards each other: joint 2 of each arm swings forward step by step.
    let start = both([0.0, 0.2, 0.0, -0.3, 0.0, 1.6, 0.0]);
    let chunk: Vec<[f64; 14]> = (0..30)
        .map(|_| core::array::from_fn(|j| if j % 7 == 1 { 0.05 } else { 0.0 }))
        .collect();
    let out = filter.filter(&start, &chunk, 10.0, &[]);
    assert_eq!(
        count(out, SafetyReason::InterArmCollision),
        1,
        "{:?}",
        out.interventions
    );
    assert!(
        out.steps > 0 && out.steps < chunk.len(),
        "cut inside the chunk: {}",
        out.steps
    );
    let last = out.targets_rad[out.steps - 1];
    let (mut check, _, _) = setup();
    let at_last = check.filter(&last, &[], DT, &[]).clearance_now;
    assert!(at_last.inter_arm_m >= MARGIN_M, "{at_last:?}");
}

#[test]
fn a_chunk_that_folds_an_arm_into_itself_is_cut_before_the_contact() {
    let (mut filter, _, _) = setup();
    let start = both([0.0, 0.0, 0.0, -2.0, 0.0, 0.5, 0.0]);
    let chunk = path(3, -0.1, 12); // elbow closes towards -3.05
    let out = filter.filter(&start, &chunk, 10.0, &[]);
    assert_eq!(
        count(out, SafetyReason::SelfCollision),
        1,
        "{:?}",
        out.interventions
    );
    assert!(out.steps < chunk.len());
}

#[test]
fn the_self_collision_margin_is_kept_apart_from_the_inter_arm_and_object_margin() {
    // Fold the wrist (joint 6) from where the hand is more than 0.03 m from the forearm to
    // where it is between 0.005 and 0.012 m: held under a uniform 0.02 m margin, passed with
    // 0.005 m for self collision.
    let (mut probe, limits, fk) = setup();
    let wrist = |q6: f64| both([HOME[0], HOME[1], HOME[2], HOME[3], HOME[4], q6, HOME[6]]);
    let self_m =
        |probe: &mut SafetyFilter, q6: f64| probe.filter(&wrist(q6), &[], DT, &[]).clearance_now.self_m;
    let mut from = HOME[5];
    while self_m(&mut probe, from) > 0.03 && from > limits.position_min_rad[5] {
        from -= 0.01;
    }
    let mut to = from;
    while self_m(&mut probe, to) > 0.012 && to > limits.position_min_rad[5] {
        to -= 0.002;
    }
    let (d_from, d_to) = (self_m(&mut probe, from), self_m(&mut probe, to));
    assert!(
        d_from > 0.02 && d_to > 0.005 && d_to <= 0.012,
        "{from}: {d_from} m, {to}: {d_to} m"
    );
    let start = wrist(from);
    let chunk = path(5, (to - from) / 10.0, 10);
    let robot = urdf_rs::read_file(URDF).unwrap();
    let collision = || CollisionModel::from_urdf(&robot, &fk, 8).unwrap();
    let mut uniform = SafetyFilter::new(
        limits.clone(),
        CollisionMargins::uniform(0.02),
        fk.clone(),
        collision(),
        32,
    );
    let out = uniform.filter(&start, &chunk, 10.0, &[]);
    assert_eq!(
        count(out, SafetyReason::SelfCollision),
        1,
        "{:?}",
        out.interventions
    );
    let margins = CollisionMargins {
        self_m: 0.005,
        inter_arm_m: 0.02,
        object_m: 0.02,
    };
    let mut split = SafetyFilter::new(limits, margins, fk.clone(), collision(), 32);
    let out = split.filter(&start, &chunk, 10.0, &[]);
    assert_eq!(
        count(out, SafetyReason::SelfCollision),
        0,
        "{:?}",
        out.interventions
    );
    assert_eq!(out.steps, chunk.len());
}

#[test]
fn an_obstacle_in_the_hands_path_stops_the_chunk_and_a_target_there_does_not() {
    let (mut filter, _, fk) = setup();
    let start = both(HOME);
    let chunk = path(0, 0.05, 20); // arm0 swings about its base
                                   // Where the grasp point will be after 10 steps.
    let mut q = start;
    q[0] += 0.5;
    let mut frames = fk.frame_buffer();
    fk.compute(&q, &mut frames);
    let hand = frames[fk.frame_index("arm0_grasp").unwrap()].translation.vector;
    let mut obstacle = ObjectBox {
        pose: Isometry3::translation(hand.x, hand.y, hand.z),
        half_extents: Vector3::new(0.03, 0.03, 0.03),
        target: false,
        held_by: None,
        carried: None,
    };
    let out = filter.filter(&start, &chunk, 10.0, &[obstacle]);
    assert_eq!(
        count(out, SafetyReason::ObjectCollision),
        1,
        "{:?}",
        out.interventions
    );
    assert!(out.steps <= 10, "{}", out.steps);
    // The same box as a target: the hand may reach it (the chunk ends there, at the grasp).
    obstacle.target = true;
    let out = filter.filter(&start, &chunk[..10], 10.0, &[obstacle]);
    assert_eq!(
        count(out, SafetyReason::ObjectCollision),
        0,
        "the hand may reach a target"
    );
    assert_eq!(out.steps, 10);
}

#[test]
fn non_finite_proposals_hold() {
    let (mut filter, _, _) = setup();
    let mut chunk = vec![[0.01; 14]; 3];
    chunk[1][5] = f64::NAN;
    let out = filter.filter(&both(HOME), &chunk, DT, &[]);
    assert_eq!(out.steps, 0);
    assert_eq!(count(out, SafetyReason::NonFiniteOutput), 1);
}

#[test]
fn moving_away_from_an_existing_contact_is_allowed() {
    let (mut filter, _, _) = setup();
    let start = both([0.0, 0.0, 0.0, -3.05, 0.0, 0.5, 0.0]); // folded: in self-contact
    let chunk = path(3, 0.1, 5); // opening the elbow
    let out = filter.filter(&start, &chunk, 10.0, &[]);
    assert!(out.clearance_now.self_m < MARGIN_M);
    assert_eq!(
        count(out, SafetyReason::SelfCollision),
        0,
        "{:?}",
        out.interventions
    );
    assert_eq!(out.steps, 5);
}

fn state(position: [f64; 14], velocity: [f64; 14]) -> JointState {
    let mut s = JointState::zeroed();
    s.position_rad = position;
    s.velocity_rad_s = velocity;
    s.arm_valid = [1, 1];
    s
}

/// Velocities (from samples) within limits and accelerations within limits (+ sampling slack).
fn assert_samples_within_limits(
    out: &ActionIncrements,
    limits: &JointLimits,
    dt: f64,
    initial_velocity: &[f64; 14],
) {
    let n = out.sample_count as usize;
    let mut previous_v = *initial_velocity;
    for k in 0..n {
        for j in 0..14 {
            let v = out.velocity_rad_s[k][j];
            assert!(
                v.abs() <= limits.velocity_max_rad_s[j].max(initial_velocity[j].abs()) + 1e-9,
                "sample {k} joint {j}: v {v}"
            );
            let a = (v - previous_v[j]) / dt;
            assert!(
                a.abs() <= limits.acceleration_max_rad_s2[j] * 1.0001 + 1e-6,
                "sample {k} joint {j}: a {a}"
            );
            let dp = out.position_increment_rad[k][j];
            assert!(
                dp.abs() <= limits.velocity_max_rad_s[j].max(initial_velocity[j].abs()) * dt * 1.0001,
                "sample {k}: increment {dp}"
            );
        }
        previous_v = out.velocity_rad_s[k];
    }
}

#[test]
fn ruckig_samples_reach_the_target_within_the_limits() {
    let (_, limits, _) = setup();
    let dt = 0.001;
    let mut timing = TimeParameterizer::new(limits.clone(), dt, 200);
    let start = both(HOME);
    let mut target = start;
    for t in target.iter_mut().step_by(3) {
        *t += 0.05;
    }
    let mut out = ActionIncrements::zeroed();
    let duration = timing
        .to_target(&state(start, [0.0; 14]), &target, 0.1, &mut out)
        .unwrap();
    assert!((0.1 - 1e-12..0.2).contains(&duration), "{duration}");
    assert_samples_within_limits(&out, &limits, dt, &[0.0; 14]);
    let reached: [f64; 14] = core::array::from_fn(|j| {
        start[j]
            + out.position_increment_rad[..200]
                .iter()
                .map(|i| i[j])
                .sum::<f64>()
    });
    for j in 0..14 {
        assert!((reached[j] - target[j]).abs() < 1e-9, "joint {j}");
    }
}

#[test]
fn the_brake_stops_a_moving_arm_within_the_acceleration_and_jerk_limits() {
    let (_, limits, _) = setup();
    let dt = 0.001;
    let mut timing = TimeParameterizer::new(limits.clone(), dt, 200);
    let velocity: [f64; 14] = core::array::from_fn(|j| if j % 2 == 0 { 1.0 } else { -0.8 });
    let mut out = ActionIncrements::zeroed();
    let duration = timing.brake(&state(both(HOME), velocity), &mut out).unwrap();
    assert!(duration > 0.05 && duration < 0.2, "{duration}");
    assert_samples_within_limits(&out, &limits, dt, &velocity);
    let last = out.velocity_rad_s[199];
    assert!(
        last.iter().all(|v| v.abs() < 1e-9),
        "at rest after {duration} s: {last:?}"
    );
}

/// A box whose nearest face is `gap_m` beyond the surface of arm 0's hand at `q`, in the
/// direction the hand moves when joint 0 turns positively.
fn box_ahead_of_the_hand(fk: &Kinematics, q: &[f64; 14], gap_m: f64) -> ObjectBox {
    let mut frames = fk.frame_buffer();
    fk.compute(q, &mut frames);
    let hand = frames[fk.frame_index("arm0_grasp").unwrap()].translation.vector;
    let mut ahead = *q;
    ahead[0] += 0.01;
    fk.compute(&ahead, &mut frames);
    let direction = (frames[fk.frame_index("arm0_grasp").unwrap()].translation.vector - hand).normalize();
    let half = 0.02;
    let centre = hand + direction * (gap_m + half);
    ObjectBox {
        pose: Isometry3::translation(centre.x, centre.y, centre.z),
        half_extents: Vector3::new(half, half, half),
        target: false,
        held_by: None,
        carried: None,
    }
}

/// `parameterize_checked` with two coverage periods of 50 ms against `obstacle`: the result
/// and the interventions it counted.
fn send(
    filter: &mut SafetyFilter,
    timing: &mut TimeParameterizer,
    check: &mut PathCheck,
    state: &JointState,
    obstacle: &ObjectBox,
    message: &mut ActionIncrements,
) -> (Result<usize, PlanRefusal>, [u32; 8]) {
    let mut dropped = [0; 8];
    let result = parameterize_checked(
        filter,
        timing,
        check,
        &PlanStart::measured(state),
        2,
        0.05,
        &[*obstacle],
        message,
        &mut dropped,
    );
    (result, dropped)
}

#[test]
fn a_plan_is_sent_only_if_its_samples_and_the_brake_after_it_keep_the_margin() {
    let (mut filter, limits, fk) = setup();
    let (sample_s, period_s, samples) = (0.001, 0.05, 100);
    let mut timing = TimeParameterizer::new(limits.clone(), sample_s, samples);
    let mut check = PathCheck::new(&limits, samples, sample_s);
    let start = both(HOME);
    // Joint 0 of arm 0 swings at 2 rad/s; the policy asks to stop where the arm is, which is
    // clear, but no jerk-limited motion can stop there: it overshoots by ~0.13 rad (v²/2a).
    let mut velocity = [0.0; 14];
    velocity[0] = 2.0;
    // The filter's clearance is exact only where it decides (within the margin): the gap is
    // measured with a model of its own.
    let robot = urdf_rs::read_file(URDF).unwrap();
    let mut gauge = CollisionModel::from_urdf(&robot, &fk, 8).unwrap();
    let mut frames = fk.frame_buffer();
    let mut clearance_of = |q: [f64; 14], obstacle| {
        fk.compute(&q, &mut frames);
        gauge.clearance(&frames, &[obstacle]).object_m
    };
    let mut gap = 0.2;
    let mut obstacle = box_ahead_of_the_hand(&fk, &start, gap);
    while clearance_of(start, obstacle) > 2.0 * MARGIN_M {
        gap -= 0.005;
        obstacle = box_ahead_of_the_hand(&fk, &start, gap);
    }
    let chunk = vec![[0.0; 14]; 4];
    let out = filter.filter(&start, &chunk, period_s, &[obstacle]);
    assert_eq!(
        out.steps, 4,
        "the targets themselves are clear: {:?}",
        out.interventions
    );
    let now_m = out.clearance_now.object_m;
    assert!(now_m > MARGIN_M, "{now_m}");

    // Unchecked, the commanded samples would come closer than the margin.
    let moving = state(start, velocity);
    let mut message = ActionIncrements::zeroed();
    timing
        .to_target(&moving, &start, 2.0 * period_s, &mut message)
        .unwrap();
    let mut path = vec![[0.0; 14]; samples];
    let n = commanded_path(&message, 1, &mut path);
    assert_eq!(
        filter.check_path(&path[..n], &[obstacle]),
        Some(SafetyReason::ObjectCollision),
        "the scenario must overshoot into the margin"
    );

    let (refused, dropped) = send(
        &mut filter,
        &mut timing,
        &mut check,
        &moving,
        &obstacle,
        &mut message,
    );
    assert_eq!(
        refused,
        Err(PlanRefusal::Collision(SafetyReason::ObjectCollision))
    );
    assert_eq!(dropped[SafetyReason::ObjectCollision as usize], 1);

    // A message of 10 ms whose own samples stay clear is refused for the brake that would
    // follow it at the next cycle (the path a hold then takes).
    let mut short_timing = TimeParameterizer::new(limits.clone(), sample_s, 10);
    let mut short_check = PathCheck::new(&limits, 10, sample_s);
    short_timing
        .to_target(&moving, &start, 2.0 * period_s, &mut message)
        .unwrap();
    let n = commanded_path(&message, 1, &mut path);
    assert_eq!(n, 10);
    assert_eq!(
        filter.check_path(&path[..n], &[obstacle]),
        None,
        "10 ms of samples are clear"
    );
    let (refused, _) = send(
        &mut filter,
        &mut short_timing,
        &mut short_check,
        &moving,
        &obstacle,
        &mut message,
    );
    assert_eq!(
        refused,
        Err(PlanRefusal::Collision(SafetyReason::ObjectCollision))
    );

    // At rest the same plan is sent whole.
    let resting = state(start, [0.0; 14]);
    let (sent, dropped) = send(
        &mut filter,
        &mut timing,
        &mut check,
        &resting,
        &obstacle,
        &mut message,
    );
    assert_eq!(sent, Ok(2));
    assert_eq!(dropped, [0; 8]);
}

#[test]
fn the_brake_path_is_sampled_to_standstill_even_when_its_buffer_is_short() {
    let (_, limits, _) = setup();
    let mut timing = TimeParameterizer::new(limits.clone(), 0.001, 100);
    let mut velocity = [0.0; 14];
    velocity[0] = 2.0;
    let start = both(HOME);
    let mut message = ActionIncrements::zeroed();
    // Plan "stay here" from 2 rad/s and brake from 1 ms in: ~0.13 rad further on.
    timing
        .to_target(&state(start, velocity), &start, 0.1, &mut message)
        .unwrap();
    let mut long = vec![[0.0; 14]; 200];
    let mut short = vec![[0.0; 14]; 4];
    let n_long = timing.brake_path(0.001, 0.01, &mut long).unwrap();
    timing
        .to_target(&state(start, velocity), &start, 0.1, &mut message)
        .unwrap();
    let n_short = timing.brake_path(0.001, 0.01, &mut short).unwrap();
    assert!(n_long > 10, "{n_long}");
    assert_eq!(n_short, 4);
    let stop = long[n_long - 1][0] - start[0];
    assert!((0.1..0.2).contains(&stop), "stopped {stop} rad further");
    assert!(
        (short[3][0] - long[n_long - 1][0]).abs() < 1e-9,
        "both end at standstill"
    );
}

/// Arm 0 reaching forward and down, arm 1 at home.
fn arm0_reaching() -> [f64; 14] {
    let arm0 = [0.0, 0.3, 0.0, -1.8, 0.0, 2.1, 0.785];
    core::array::from_fn(|j| if j < 7 { arm0[j] } else { HOME[j - 7] })
}

/// A 0.3 m × 0.3 m slab under arm 0's hand, raised until arm 0 at `q` is `clearance_m` from it.
fn slab_under_arm0(filter: &mut SafetyFilter, fk: &Kinematics, q: &[f64; 14], clearance_m: f64) -> ObjectBox {
    let mut frames = fk.frame_buffer();
    fk.compute(q, &mut frames);
    let hand = frames[fk.frame_index("arm0_grasp").unwrap()].translation.vector;
    let slab = |top_z: f64| ObjectBox {
        pose: Isometry3::translation(hand.x, hand.y, top_z - 0.05),
        half_extents: Vector3::new(0.15, 0.15, 0.05),
        target: false,
        held_by: None,
        carried: None,
    };
    let mut top = hand.z - 0.5;
    while filter
        .filter(q, &[], DT, &[slab(top + 0.001)])
        .clearance_now
        .object_m
        > clearance_m
    {
        top += 0.001;
    }
    slab(top)
}

#[test]
fn a_first_step_into_a_margin_is_slid_along_it_instead_of_held() {
    let (mut filter, _, fk) = setup();
    let start = arm0_reaching();
    let slab = slab_under_arm0(&mut filter, &fk, &start, 0.025);
    // Arm 0 swings about its vertical base axis (along the slab) and reaches down (into it).
    let mut step = [0.0; 14];
    step[0] = 0.05;
    step[1] = 0.08;
    step[3] = 0.08;
    let chunk = vec![step; 3];
    let out = filter.filter(&start, &chunk, DT, &[slab]);
    assert_eq!(
        count(out, SafetyReason::ObjectCollision),
        1,
        "{:?}",
        out.interventions
    );
    assert_eq!(out.steps, 1, "slid, not held");
    let slid = out.targets_rad[0];
    assert!(
        (slid[0] - start[0] - 0.05).abs() < 0.01,
        "the motion along the slab is kept: joint 0 moved {}",
        slid[0] - start[0]
    );
    assert_eq!(
        slid[7..],
        start[7..],
        "joints the proposal does not move stay put"
    );
    let (mut check, _, _) = setup();
    let at_slid = check.filter(&slid, &[], DT, &[slab]).clearance_now.object_m;
    assert!(at_slid >= MARGIN_M, "{at_slid}");
}

#[test]
fn a_step_straight_into_a_margin_is_shortened_to_its_boundary() {
    let (mut filter, _, fk) = setup();
    let start = arm0_reaching();
    let slab = slab_under_arm0(&mut filter, &fk, &start, 0.03);
    let chunk = path(1, 0.1, 2); // the shoulder reaches down
    let out = filter.filter(&start, &chunk, DT, &[slab]);
    assert_eq!(
        count(out, SafetyReason::ObjectCollision),
        1,
        "{:?}",
        out.interventions
    );
    assert_eq!(out.steps, 1);
    let slid = out.targets_rad[0];
    assert!(
        slid[1] > start[1] && slid[1] < start[1] + 0.1,
        "{}",
        slid[1] - start[1]
    );
    let (mut check, _, _) = setup();
    let at_slid = check.filter(&slid, &[], DT, &[slab]).clearance_now.object_m;
    assert!((MARGIN_M..0.03).contains(&at_slid), "{at_slid}");
}

#[test]
fn an_arm_measured_beyond_the_position_box_is_not_allowed_deeper_than_it_is() {
    let (mut filter, limits, fk) = setup();
    // Arm 0's base joint pushed past the box the filter keeps targets in (the limit less
    // POSITION_MARGIN_RAD), still inside the URDF limit.
    let mut measured = both(HOME);
    measured[0] = limits.position_max_rad[0] - 0.004;
    let mut clamped = measured;
    clamped[0] = limits.position_max_rad[0] - POSITION_MARGIN_RAD;
    // An obstacle on the side the clamp into the box turns the hand towards, 10 mm away (inside
    // the 20 mm margin): the clamped start is closer to it than the arm really is.
    let mut frames = fk.frame_buffer();
    fk.compute(&measured, &mut frames);
    let hand = frames[fk.frame_index("arm0_grasp").unwrap()].translation.vector;
    fk.compute(&clamped, &mut frames);
    let direction = (frames[fk.frame_index("arm0_grasp").unwrap()].translation.vector - hand).normalize();
    let mut gap_m = 0.0;
    let mut obstacle = box_ahead_of_the_hand(&fk, &measured, 0.0);
    while filter.set_reference(&measured, &[obstacle]).object_m < 0.01 {
        gap_m += 0.0005;
        obstacle.pose = Isometry3::translation(
            hand.x + direction.x * (gap_m + 0.02),
            hand.y + direction.y * (gap_m + 0.02),
            hand.z + direction.z * (gap_m + 0.02),
        );
    }
    let at_measured = filter.set_reference(&measured, &[obstacle]).object_m;
    let at_clamped = filter.set_reference(&clamped, &[obstacle]).object_m;
    assert!(
        at_clamped < at_measured - 5e-4,
        "the clamp turns towards the obstacle: {at_clamped} vs {at_measured}"
    );
    // The policy proposes to stay: its targets are the clamped start, deeper than the arm is.
    let out = filter.filter(&measured, &vec![[0.0; 14]; 4], DT, &[obstacle]);
    assert_eq!(count(out, SafetyReason::PositionLimit), 0);
    assert_eq!(
        count(out, SafetyReason::ObjectCollision),
        1,
        "{:?}",
        out.interventions
    );
    assert_eq!(
        out.steps, 0,
        "held: every target would come closer than the arm is"
    );
}

/// Priors holding `slab` as an obstacle.
fn slab_priors(slab: &ObjectBox, sequence: u64, timestamp_ns: u64) -> PerceptionPriors {
    let mut priors = PerceptionPriors::zeroed();
    priors.sequence = sequence;
    priors.timestamp_ns = timestamp_ns;
    priors.object_count = 1;
    let centre = slab.pose.translation.vector;
    let half = slab.half_extents;
    priors.objects[0].id = 1;
    priors.objects[0].pose = [centre.x, centre.y, centre.z, 0.0, 0.0, 0.0, 1.0];
    priors.objects[0].box_m = [-half.x, -half.y, -half.z, half.x, half.y, half.z];
    priors.objects[0].confidence = 0.9;
    priors
}

/// A stop (`status`, from the model-less pipeline on the default config) while arm 0, its hand
/// `clearance_m` from a slab under it, moves its shoulder at `shoulder_rad_s` (positive: down,
/// towards the slab): the message, the safety interventions counted, the commanded
/// configurations' clearance to the slab and the measured one.
fn stop_over_slab(
    clearance_m: f64,
    shoulder_rad_s: f64,
    status: PlannerStatus,
) -> (ActionIncrements, PlanReport, Vec<f64>, f64) {
    let (mut filter, _, fk) = setup();
    let measured = arm0_reaching();
    let slab = slab_under_arm0(&mut filter, &fk, &measured, clearance_m);
    let config = Config::embedded_default().unwrap();
    let limits = JointLimits::from_urdf_file(&config.robot.urdf).unwrap();
    let mut inputs = InputTracker::new(InputLimits::new(&config, limits));
    let robot = RobotModel::load(&config.robot.urdf, config.graph.max_objects).unwrap();
    let mut pipeline = Pipeline::new(&config, robot, None);
    let now = 1_000_000_000;
    let mut velocity = [0.0; 14];
    velocity[1] = shoulder_rad_s;
    let mut s = state(measured, velocity);
    s.sequence = 1;
    s.timestamp_ns = now;
    inputs.offer_joint_state(&s, now).unwrap();
    inputs.offer_priors(&slab_priors(&slab, 1, now), now).unwrap();
    let cycle = CycleContext {
        cycle_sequence: 1,
        t0_ns: now,
        now_ns: now,
    };
    let mut out = ActionIncrements::zeroed();
    let report = match status {
        // No task: the pipeline holds by itself.
        PlannerStatus::Hold => pipeline.plan(&cycle, &inputs, &mut out),
        _ => pipeline.stop(&cycle, &inputs, &mut out, status, StatusReason::JointStateStale),
    };
    assert_eq!(report.status, status);
    let mut path = vec![[0.0; 14]; out.sample_count as usize];
    let n = commanded_path(&out, 1, &mut path);
    let clearances = path[..n]
        .iter()
        .map(|q| filter.set_reference(q, &[slab]).object_m)
        .collect();
    let at_measured = filter.set_reference(&measured, &[slab]).object_m;
    (out, report, clearances, at_measured)
}

#[test]
fn a_stop_whose_brake_would_run_deeper_into_a_contact_holds_the_measured_position() {
    for status in [PlannerStatus::Hold, PlannerStatus::Brake] {
        let (out, report, clearances, at_measured) = stop_over_slab(-0.005, 0.34, status);
        let interventions = report.safety_interventions;
        assert!(at_measured < -0.004, "{at_measured}");
        let deepest = clearances.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(
            deepest >= at_measured - 1e-6,
            "{status:?}: commanded {deepest} m, measured {at_measured} m"
        );
        assert!(
            out.position_increment_rad[..out.sample_count as usize]
                .iter()
                .all(|d| d.iter().all(|x| *x == 0.0)),
            "{status:?}: the measured position is held"
        );
        assert_eq!(
            interventions[SafetyReason::ObjectCollision as usize],
            1,
            "{status:?}: counted {interventions:?}"
        );
        assert!(
            report.brake_replaced_by_hold,
            "{status:?}: reported as a replaced brake"
        );
    }
}

#[test]
fn a_stop_moving_out_of_a_contact_still_brakes() {
    for status in [PlannerStatus::Hold, PlannerStatus::Brake] {
        let (out, report, clearances, at_measured) = stop_over_slab(-0.005, -0.34, status);
        let end = *clearances.last().unwrap();
        assert!(
            end > at_measured + 1e-4,
            "{status:?}: braked out to {end} m from {at_measured} m"
        );
        assert!(
            out.velocity_rad_s[0][1] < -0.3,
            "{status:?}: the brake starts at the measured velocity"
        );
        assert_eq!(report.safety_interventions, [0; 8], "{status:?}");
        assert!(!report.brake_replaced_by_hold, "{status:?}");
    }
}

#[test]
fn a_stop_whose_brake_only_comes_into_a_margin_still_brakes() {
    // 8 mm above the slab, inside the 20 mm margin: the brake from 0.34 rad/s ends closer, but
    // clear of it; holding the measured position instead would be a velocity step.
    for status in [PlannerStatus::Hold, PlannerStatus::Brake] {
        let (out, report, clearances, at_measured) = stop_over_slab(0.008, 0.34, status);
        let end = *clearances.last().unwrap();
        assert!(
            end < at_measured - 1e-3 && end > 0.0,
            "{status:?}: braked to {end} m from {at_measured} m"
        );
        assert!(out.velocity_rad_s[0][1] > 0.3, "{status:?}");
        assert_eq!(report.safety_interventions, [0; 8], "{status:?}");
        assert!(!report.brake_replaced_by_hold, "{status:?}");
    }
}

/// `dgvd` (a real process, no task: it holds) fed arm 0 5 mm into a slab with the shoulder at
/// `shoulder_rad_s`, for 1 s over shared memory: its diagnostics and increments.
fn dgvd_over_slab(shoulder_rad_s: f64, name: &str) -> (Vec<Diagnostics>, Vec<ActionIncrements>) {
    let (mut filter, _, fk) = setup();
    let measured = arm0_reaching();
    let slab = slab_under_arm0(&mut filter, &fk, &measured, -0.005);
    let namespace = format!("test{}_{name}", std::process::id());
    let config = write_config(
        name,
        &format!(
            "[daemon]\nnamespace = \"{namespace}\"\nrate_hz = 50\n[robot]\nurdf = \"{URDF}\"\n\
             [realtime]\nlock_memory = false\npriority = 0\n"
        ),
    );
    let mut dgvd = spawn_dgvd(&config);
    let names = ServiceNames::new(&namespace).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let joint_pub = open_publisher::<_, JointState>(&node, &names.joint_state).unwrap();
    let priors_pub = open_publisher::<_, PerceptionPriors>(&node, &names.perception_priors).unwrap();
    let increments = open_subscriber::<_, ActionIncrements>(&node, &names.action_increments).unwrap();
    let diagnostics = open_subscriber::<_, Diagnostics>(&node, &names.diagnostics).unwrap();
    let mut velocity = [0.0; 14];
    velocity[1] = shoulder_rad_s;
    let (mut diag, mut received) = (Vec::new(), Vec::new());
    let start = Instant::now();
    let mut sequence = 0;
    while start.elapsed() < Duration::from_millis(1000) {
        sequence += 1;
        let mut s = state(measured, velocity);
        s.sequence = sequence;
        s.timestamp_ns = monotonic_ns();
        joint_pub.send_copy(s).unwrap();
        priors_pub
            .send_copy(slab_priors(&slab, sequence, monotonic_ns()))
            .unwrap();
        while let Some(s) = increments.receive().unwrap() {
            received.push(*s.payload());
        }
        while let Some(s) = diagnostics.receive().unwrap() {
            diag.push(*s.payload());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let stderr = terminate(&mut dgvd);
    assert!(diag.len() >= 10, "{} diagnostics: {stderr}", diag.len());
    (diag, received)
}

#[test]
fn dgvd_reports_each_brake_it_replaced_by_a_hold_in_its_diagnostics() {
    let (diag, received) = dgvd_over_slab(0.34, "brake_into");
    let last = diag.last().unwrap();
    assert!(
        last.brakes_replaced_by_hold_total >= 5,
        "{} replaced brakes in {} cycles",
        last.brakes_replaced_by_hold_total,
        diag.len()
    );
    assert!(
        last.safety_interventions_total[SafetyReason::ObjectCollision as usize]
            >= last.brakes_replaced_by_hold_total as u64,
        "each is an object-collision intervention too: {:?}",
        last.safety_interventions_total
    );
    let with_state: Vec<_> = received.iter().filter(|m| m.joint_state_sequence > 0).collect();
    assert!(!with_state.is_empty());
    for m in with_state {
        assert!(
            m.position_increment_rad[..m.sample_count as usize]
                .iter()
                .all(|d| d.iter().all(|x| *x == 0.0)),
            "cycle {}: the measured position is held",
            m.cycle_sequence
        );
    }

    let (diag, _) = dgvd_over_slab(-0.34, "brake_out");
    let last = diag.last().unwrap();
    assert_eq!(
        last.brakes_replaced_by_hold_total, 0,
        "moving out of the contact, it brakes"
    );
}

/// A reproducible path: from `start`, `samples` configurations, each `step_rad` (per joint, in
/// a direction that drifts) from the last.
fn wandering_path(start: &[f64; 14], samples: usize, step_rad: f64, seed: &mut u64) -> Vec<[f64; 14]> {
    let mut next = || {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut direction: [f64; 14] = core::array::from_fn(|_| next());
    let mut q = *start;
    (0..samples)
        .map(|_| {
            for j in 0..14 {
                direction[j] = 0.8 * direction[j] + 0.2 * next();
                q[j] += step_rad * direction[j];
            }
            q
        })
        .collect()
}

#[test]
fn the_path_check_that_skips_configurations_answers_as_checking_every_one() {
    let (mut filter, _, fk) = setup();
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let (mut paths, mut flagged, mut skipped_queries) = (0, 0, 0i64);
    for start in [both(HOME), arm0_reaching()] {
        for gap_m in [0.0, 0.01, 0.03, 0.08, 0.2] {
            let obstacle = box_ahead_of_the_hand(&fk, &start, gap_m);
            let mut carried = obstacle;
            carried.pose = Isometry3::translation(0.0, 0.0, 0.0);
            carried.held_by = Some(1);
            for objects in [vec![obstacle], vec![obstacle, carried]] {
                let mut objects = objects;
                filter.carry_held(&start, &mut objects);
                for step_rad in [0.001, 0.004, 0.02] {
                    for _ in 0..6 {
                        let path = wandering_path(&start, 40, step_rad, &mut seed);
                        filter.set_reference(&start, &objects);
                        let before = filter.collision().queries();
                        let fast = filter.check_path(&path, &objects);
                        let middle = filter.collision().queries();
                        let every = filter.check_every_configuration(&path, &objects);
                        let after = filter.collision().queries();
                        assert_eq!(fast, every, "start {start:?}, gap {gap_m}, step {step_rad}");
                        paths += 1;
                        flagged += usize::from(every.is_some());
                        skipped_queries += (after - middle) as i64 - (middle - before) as i64;
                    }
                }
            }
        }
    }
    eprintln!("{flagged} of {paths} paths flagged; skipping saved {skipped_queries} queries");
    // Both answers occur, and skipping saves work.
    assert!(
        flagged > 10 && flagged < paths - 10,
        "{flagged} of {paths} flagged"
    );
    assert!(skipped_queries > 0, "{skipped_queries}");
}

#[test]
fn a_chunk_plan_cut_short_is_the_plan_of_the_shorter_chunk() {
    let (_, limits, _) = setup();
    let (dt, period_s) = (0.001, 0.02);
    let mut seed = 77u64;
    let start = PlanStart {
        position_rad: both(HOME),
        velocity_rad_s: [0.05; 14],
        acceleration_rad_s2: [0.0; 14],
    };
    for step_rad in [0.002, 0.01] {
        let targets = wandering_path(&start.position_rad, 8, step_rad, &mut seed);
        let mut cut = TimeParameterizer::new(limits.clone(), dt, 200).with_chunk_samples(200);
        let mut cut_out = ActionIncrements::zeroed();
        cut.along_chunk(&start, &targets, 8, period_s, &mut cut_out)
            .unwrap();
        for m in (1..8).rev() {
            let before = cut.calculations();
            let cut_takeover = cut.shorten_chunk(m, &mut cut_out).unwrap();
            assert_eq!(cut.calculations() - before, 1, "only the brake is planned again");
            let mut fresh = TimeParameterizer::new(limits.clone(), dt, 200).with_chunk_samples(200);
            let mut fresh_out = ActionIncrements::zeroed();
            let fresh_takeover = fresh
                .along_chunk(&start, &targets, m, period_s, &mut fresh_out)
                .unwrap();
            assert_eq!(cut_takeover, fresh_takeover, "{m} steps");
            let n = fresh_out.sample_count as usize;
            assert_eq!(cut_out.sample_count as usize, n, "{m} steps");
            assert_eq!(cut_out.start_position_rad, fresh_out.start_position_rad);
            assert_eq!(
                cut_out.position_increment_rad[..n],
                fresh_out.position_increment_rad[..n],
                "{m} steps"
            );
            assert_eq!(
                cut_out.velocity_rad_s[..n],
                fresh_out.velocity_rad_s[..n],
                "{m} steps"
            );
        }
    }
}
