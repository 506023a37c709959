//! Input acceptance (ordering, limits, staleness) and the planner's fallback decisions.

use dgv_core::config::Config;
use dgv_core::inputs::{InputLimits, InputTracker};
use dgv_core::pipeline::{CycleContext, Pipeline};
use dgv_ipc::{
    ActionIncrements, Arms, InputFlags, JointState, PerceptionPriors, PlannerStatus, RejectReason,
    StatusReason, TaskCommand, TaskCommandKind,
};
use dgv_robot::robot::JointLimits;

const MS: u64 = 1_000_000;

fn tracker() -> (InputTracker, Pipeline) {
    let config = Config::embedded_default().unwrap();
    let limits = JointLimits::from_urdf_file(&config.robot.urdf).unwrap();
    (
        InputTracker::new(InputLimits::new(&config, limits.clone())),
        Pipeline::new(
            &config,
            dgv_robot::robot::RobotModel::load(&config.robot.urdf, 32).unwrap(),
            None,
        ),
    )
}

fn state(sequence: u64, timestamp_ns: u64) -> JointState {
    let mut s = JointState::zeroed();
    s.sequence = sequence;
    s.timestamp_ns = timestamp_ns;
    s.position_rad = [
        0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785,
    ];
    s.arm_valid = [1, 1];
    s
}

fn command(kind: TaskCommandKind, sequence: u64, timestamp_ns: u64) -> TaskCommand {
    TaskCommand::new(kind, Arms::BOTH, 9, sequence, timestamp_ns)
}

fn plan(pipeline: &mut Pipeline, inputs: &InputTracker, now_ns: u64) -> (PlannerStatus, StatusReason, u32) {
    let mut out = ActionIncrements::zeroed();
    let r = pipeline.plan(
        &CycleContext {
            cycle_sequence: 1,
            t0_ns: now_ns,
            now_ns,
        },
        inputs,
        &mut out,
    );
    assert_eq!(out.status, r.status.as_u32());
    (r.status, r.reason, r.input_flags)
}

#[test]
fn duplicates_backward_timestamps_and_future_stamps_are_rejected_and_counted() {
    let (mut t, _) = tracker();
    let now = 1_000 * MS;
    assert_eq!(t.offer_joint_state(&state(5, now - 10 * MS), now), Ok(()));
    assert_eq!(
        t.offer_joint_state(&state(5, now - 5 * MS), now),
        Err(RejectReason::SequenceDuplicate)
    );
    assert_eq!(
        t.offer_joint_state(&state(6, now - 20 * MS), now),
        Err(RejectReason::TimestampBackwards)
    );
    assert_eq!(
        t.offer_joint_state(&state(7, now + 100 * MS), now),
        Err(RejectReason::TimestampInFuture)
    );
    assert_eq!(t.rejected_total[RejectReason::SequenceDuplicate as usize], 1);
    assert_eq!(t.rejected_total[RejectReason::TimestampBackwards as usize], 1);
    assert_eq!(t.rejected_total[RejectReason::TimestampInFuture as usize], 1);
    assert_eq!(
        t.joint_state().unwrap().sequence,
        5,
        "the last good state is kept"
    );
}

#[test]
fn sequence_gaps_are_counted_and_a_restarted_publisher_is_accepted() {
    let (mut t, _) = tracker();
    let now = 1_000 * MS;
    t.offer_joint_state(&state(10, now - 30 * MS), now).unwrap();
    t.offer_joint_state(&state(13, now - 20 * MS), now).unwrap();
    assert_eq!(t.sequence_gaps_total, 2);
    // A driver restart: sequence starts over, timestamps move on.
    assert_eq!(t.offer_joint_state(&state(1, now - 10 * MS), now), Ok(()));
}

#[test]
fn joint_positions_and_velocities_beyond_the_urdf_limits_are_rejected() {
    let (mut t, _) = tracker();
    let now = 1_000 * MS;
    let mut s = state(1, now);
    s.position_rad[3] = -0.01; // joint 4 upper limit is -0.0698
    assert_eq!(t.offer_joint_state(&s, now), Err(RejectReason::JointOutOfLimits));
    let mut s = state(1, now);
    s.velocity_rad_s[12] = 3.5; // 2.61 rad/s limit
    assert_eq!(
        t.offer_joint_state(&s, now),
        Err(RejectReason::JointVelocityOutOfLimits)
    );
}

#[test]
fn the_planner_falls_back_in_order_missing_stale_rejected_task_hold_model() {
    let (mut t, mut p) = tracker();
    let now = 1_000 * MS;
    let status_reason = |t: &InputTracker, p: &mut Pipeline, now| {
        let (s, r, _) = plan(p, t, now);
        (s, r)
    };
    assert_eq!(
        status_reason(&t, &mut p, now),
        (PlannerStatus::Hold, StatusReason::JointStateMissing)
    );

    t.offer_joint_state(&state(1, now - 500 * MS), now).unwrap();
    assert_eq!(
        status_reason(&t, &mut p, now),
        (PlannerStatus::Brake, StatusReason::JointStateStale)
    );

    let mut bad = state(2, now);
    bad.position_rad[0] = f64::NAN;
    assert!(t.offer_joint_state(&bad, now).is_err());
    t.offer_joint_state(&state(3, now - 500 * MS + 1), now).unwrap();
    let mut bad = state(4, now);
    bad.position_rad[0] = 10.0;
    assert!(t.offer_joint_state(&bad, now).is_err());
    let now = now - 400 * MS;
    assert_eq!(
        status_reason(&t, &mut p, now),
        (PlannerStatus::Brake, StatusReason::JointStateRejected)
    );

    t.offer_joint_state(&state(5, now), now).unwrap();
    assert_eq!(
        status_reason(&t, &mut p, now),
        (PlannerStatus::Hold, StatusReason::NoTask)
    );

    let mut invalid_arm = state(6, now);
    invalid_arm.arm_valid = [1, 0];
    t.offer_joint_state(&invalid_arm, now).unwrap();
    assert_eq!(
        status_reason(&t, &mut p, now),
        (PlannerStatus::Brake, StatusReason::ArmInvalid)
    );
    t.offer_joint_state(&state(7, now), now).unwrap();

    t.offer_task_command(&command(TaskCommandKind::Start, 1, now), now)
        .unwrap();
    assert_eq!(
        status_reason(&t, &mut p, now),
        (PlannerStatus::Hold, StatusReason::NoModel)
    );
    t.offer_task_command(&command(TaskCommandKind::Hold, 2, now), now)
        .unwrap();
    assert_eq!(
        status_reason(&t, &mut p, now),
        (PlannerStatus::Hold, StatusReason::OperatorHold)
    );
    t.offer_task_command(&command(TaskCommandKind::Start, 3, now), now)
        .unwrap();

    let mut priors = PerceptionPriors::zeroed();
    priors.sequence = 1;
    priors.timestamp_ns = now;
    t.offer_priors(&priors, now).unwrap();
    let (_, _, flags) = plan(&mut p, &t, now + 600 * MS);
    assert_ne!(
        flags & InputFlags::PRIORS_INHERITED,
        0,
        "old priors are inherited and flagged"
    );
    t.offer_joint_state(&state(8, now + 6_000 * MS), now + 6_000 * MS)
        .unwrap();
    assert_eq!(
        status_reason(&t, &mut p, now + 6_000 * MS),
        (PlannerStatus::Hold, StatusReason::PriorsStale)
    );

    t.offer_task_command(&command(TaskCommandKind::Stop, 4, now), now)
        .unwrap();
    assert!(!t.task().active);
}

#[test]
fn a_hold_commands_the_measured_position_with_zero_increments() {
    let (mut t, mut p) = tracker();
    let now = 1_000 * MS;
    let mut s = state(1, now);
    s.gripper_width_m = [0.04, 0.08];
    t.offer_joint_state(&s, now).unwrap();
    let mut out = ActionIncrements::zeroed();
    out.position_increment_rad[3][2] = 1.0; // garbage from a previous use of the buffer
    p.plan(
        &CycleContext {
            cycle_sequence: 3,
            t0_ns: now,
            now_ns: now,
        },
        &t,
        &mut out,
    );
    assert_eq!(out.start_position_rad, s.position_rad);
    assert_eq!(out.sample_count, 100);
    assert!(out.position_increment_rad.iter().flatten().all(|d| *d == 0.0));
    assert_eq!(out.gripper_command, [0.5, 0.0]);
    assert_eq!(out.joint_state_sequence, 1);
    assert_eq!(out.cycle_sequence, 3);
}

#[test]
fn a_sequence_number_at_u64_max_then_a_restarted_publisher_is_accepted_without_overflow() {
    // Found by the `inputs` fuzz target: the gap after u64::MAX overflowed.
    let (mut t, _) = tracker();
    let now = 1_000 * MS;
    t.offer_joint_state(&state(u64::MAX, now), now).unwrap();
    t.offer_joint_state(&state(1, now + MS), now + MS).unwrap();
    t.offer_joint_state(&state(u64::MAX - 1, now + 2 * MS), now + 2 * MS)
        .unwrap();
    t.offer_joint_state(&state(u64::MAX, now + 3 * MS), now + 3 * MS)
        .unwrap();
    assert_eq!(t.joint_state().unwrap().sequence, u64::MAX);
}

/// The configuration `out` commands at its last sample.
fn commanded_end(out: &ActionIncrements) -> [f64; 14] {
    let mut q = out.start_position_rad;
    for increment in &out.position_increment_rad[..out.sample_count as usize] {
        for j in 0..14 {
            q[j] += increment[j];
        }
    }
    q
}

fn max_deviation(a: &[f64; 14], b: &[f64; 14]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn a_streak_of_holds_keeps_the_arms_where_it_began_while_a_load_drags_them() {
    let (mut t, mut p) = tracker();
    let limits = JointLimits::from_urdf_file(&Config::embedded_default().unwrap().robot.urdf).unwrap();
    let mut out = ActionIncrements::zeroed();
    let mut hold_at = |t: &mut InputTracker, p: &mut Pipeline, k: u64, position: [f64; 14]| {
        let now = 1_000 * MS + k * 50 * MS;
        let mut s = state(k, now);
        s.position_rad = position;
        t.offer_joint_state(&s, now).unwrap();
        let r = p.plan(
            &CycleContext {
                cycle_sequence: k,
                t0_ns: now,
                now_ns: now,
            },
            t,
            &mut out,
        );
        assert_eq!((r.status, r.reason), (PlannerStatus::Hold, StatusReason::NoTask));
        // A streak's first hold (and one after a move) brakes: one ruckig calculation; a
        // return plans once and brakes from its takeover point once, and is sent as checked.
        let returns = k > 1 && k != 5;
        assert_eq!(r.ruckig_calculations, if returns { 2 } else { 1 }, "cycle {k}");
        assert_eq!(
            out.start_position_rad, position,
            "every message starts at the measured state"
        );
        let mut previous = [0.0; 14];
        for v in &out.velocity_rad_s[..out.sample_count as usize] {
            for j in 0..14 {
                assert!(v[j].abs() <= limits.velocity_max_rad_s[j] + 1e-9);
                assert!(
                    ((v[j] - previous[j]) / 1e-3).abs() <= limits.acceleration_max_rad_s2[j] * 1.001 + 1e-6
                );
            }
            previous = *v;
        }
        commanded_end(&out)
    };
    let begun = state(0, 0).position_rad;
    assert_eq!(
        hold_at(&mut t, &mut p, 1, begun),
        begun,
        "at rest: held where it is"
    );
    // A load drags the shoulders down a few milliradians per cycle: each hold commands back
    // to where the streak began, instead of to where the arm has sagged to.
    for (k, sag_rad) in [(2, 0.004), (3, 0.009), (4, 0.012)] {
        let mut sagged = begun;
        sagged[1] += sag_rad;
        sagged[8] -= sag_rad;
        let end = hold_at(&mut t, &mut p, k, sagged);
        assert!(max_deviation(&end, &begun) < 1e-9, "cycle {k}: commanded {end:?}");
    }
    // Moved farther than a drift (0.1 rad): the hold starts again where the arm is.
    let mut moved = begun;
    moved[1] += 0.1;
    assert_eq!(hold_at(&mut t, &mut p, 5, moved), moved);
    let mut sagged = moved;
    sagged[1] += 0.003;
    assert!(max_deviation(&hold_at(&mut t, &mut p, 6, sagged), &moved) < 1e-9);
}

#[test]
fn a_hold_that_began_beyond_the_position_box_keeps_the_arm_at_the_box() {
    let (mut t, mut p) = tracker();
    let limits = JointLimits::from_urdf_file(&Config::embedded_default().unwrap().robot.urdf).unwrap();
    // Arm 0's base joint at rest 4 mrad inside its URDF limit, 6 mrad beyond the box targets
    // are kept in (the limit less POSITION_MARGIN_RAD).
    let mut beyond = state(0, 0).position_rad;
    beyond[0] = limits.position_max_rad[0] - 0.004;
    let mut out = ActionIncrements::zeroed();
    let mut ends = Vec::new();
    for k in 1..=3u64 {
        let now = 1_000 * MS + k * 50 * MS;
        let mut s = state(k, now);
        s.position_rad = beyond;
        t.offer_joint_state(&s, now).unwrap();
        p.plan(
            &CycleContext {
                cycle_sequence: k,
                t0_ns: now,
                now_ns: now,
            },
            &t,
            &mut out,
        );
        ends.push(commanded_end(&out));
    }
    assert_eq!(ends[0], beyond, "the first hold holds where the arm is");
    let mut at_edge = beyond;
    at_edge[0] = limits.position_max_rad[0] - dgv_core::safety::POSITION_MARGIN_RAD;
    for end in &ends[1..] {
        assert!(
            max_deviation(end, &at_edge) < 1e-9,
            "later holds keep it at the box: {end:?}"
        );
    }
}

fn proposal_from(joint_state_sequence: u64, sequence: u64, timestamp_ns: u64) -> dgv_ipc::ActionProposal {
    let mut p = dgv_ipc::ActionProposal::zeroed();
    p.sequence = sequence;
    p.timestamp_ns = timestamp_ns;
    p.joint_state_sequence = joint_state_sequence;
    p.step_period_ns = 50 * MS;
    p.horizon = 8;
    p
}

#[test]
fn a_proposal_from_a_joint_state_dgvd_never_received_is_placed_in_time_between_its_neighbours() {
    let (mut inputs, _) = tracker();
    let t0 = 1_000 * MS;
    inputs
        .offer_task_command(&command(TaskCommandKind::Start, 1, t0), t0)
        .unwrap();
    // A 1 kHz driver; dgvd received only every 10th state (its subscriber keeps the newest).
    for k in (10..=300u64).step_by(10) {
        inputs
            .offer_joint_state(&state(k, t0 + k * MS), t0 + k * MS)
            .unwrap();
    }
    let now = t0 + 300 * MS;
    // Computed from state 155 (never received): 145 ms before the newest → 3 steps elapsed.
    inputs.offer_proposal(&proposal_from(155, 1, now), now).unwrap();
    let usable = inputs.usable_proposal(now).unwrap();
    assert_eq!(usable.elapsed_steps, 3);
    // From a state older than any dgvd remembers of this run: outdated.
    inputs
        .offer_proposal(&proposal_from(3, 2, now + 1), now + 1)
        .unwrap();
    assert_eq!(
        inputs.usable_proposal(now + 1).unwrap_err(),
        dgv_ipc::StatusReason::ProposalOutdated
    );
    // A restarted driver counts from 1 again; its state 5 is not the old run's.
    for k in 1..=5u64 {
        let t = now + 10 * MS + k * MS;
        inputs.offer_joint_state(&state(k, t), t).unwrap();
    }
    let later = now + 20 * MS;
    inputs.offer_proposal(&proposal_from(5, 3, later), later).unwrap();
    assert_eq!(inputs.usable_proposal(later).unwrap().elapsed_steps, 0);
    // Too old a proposal holds as stale.
    let much_later = later + 300 * MS;
    assert_eq!(
        inputs.usable_proposal(much_later).unwrap_err(),
        dgv_ipc::StatusReason::ProposalStale
    );
}

/// What a consumer reads of `out`: the header, the stop, and the first `sample_count` samples.
fn commanded(out: &ActionIncrements) -> String {
    let n = out.sample_count as usize;
    format!(
        "{} {} {} {:?} {:?} {n} {:?} {:?}",
        out.cycle_sequence,
        out.status,
        out.reason,
        out.start_position_rad,
        out.gripper_command,
        &out.position_increment_rad[..n],
        &out.velocity_rad_s[..n]
    )
}

#[test]
fn a_stop_commands_the_same_whatever_the_message_buffer_held_before() {
    // A hold streak that brakes an arm in motion, holds it, then returns it from a sag: each
    // message is written whole by the stop path, so a loaned buffer's old contents never leak.
    let run = |garbage: bool| {
        let (mut t, mut p) = tracker();
        let mut messages = Vec::new();
        for k in 1..=4u64 {
            let now = 1_000 * MS + k * 50 * MS;
            let mut s = state(k, now);
            if k == 1 {
                s.velocity_rad_s[1] = 0.4;
                s.velocity_rad_s[10] = -0.3;
            }
            if k >= 3 {
                s.position_rad[1] += 0.004 * (k - 2) as f64;
            }
            s.gripper_width_m = [0.03, 0.07];
            t.offer_joint_state(&s, now).unwrap();
            let mut out = ActionIncrements::zeroed();
            if garbage {
                out.status = 7;
                out.reason = 99;
                out.start_position_rad = [f64::NAN; 14];
                out.gripper_command = [0.9, 0.1];
                out.sample_count = 3;
                for k in 0..out.position_increment_rad.len() {
                    out.position_increment_rad[k] = [f64::NAN; 14];
                    out.velocity_rad_s[k] = [1.0; 14];
                }
            }
            let cycle = CycleContext {
                cycle_sequence: k,
                t0_ns: now,
                now_ns: now,
            };
            let r = p.plan(&cycle, &t, &mut out);
            assert_eq!((r.status, r.reason), (PlannerStatus::Hold, StatusReason::NoTask));
            messages.push(commanded(&out));
        }
        messages
    };
    let clean = run(false);
    assert!(!clean.iter().any(|m| m.contains("NaN")));
    assert_eq!(run(true), clean);
}
