//! `planner.source = "proposal"` with a real dgvd process: a driver (this test) publishes joint
//! states with its commanded point and an outside policy (this test too) publishes ΔΠ chunks on
//! `action_proposal`; dgvd executes them through the safety filter and ruckig, holds with its
//! own reason when they go stale or refer to a joint state it no longer knows, and counts the
//! bad ones as rejected.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use dgv_core::clock::monotonic_ns;
use dgv_ipc::limits::JOINT_COUNT;
use dgv_ipc::{
    open_publisher, open_subscriber, ActionIncrements, ActionProposal, Arms, Diagnostics, JointState,
    PlannerStatus, RejectReason, ServiceNames, StatusReason, TaskCommand, TaskCommandKind,
};
use iceoryx2::prelude::*;

mod common;
use common::{spawn_dgvd, terminate, write_config};

const PERIOD_NS: u64 = 50_000_000;
const HOME: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
/// ΔΠ of joint 0 of arm 1 per step (rad): 0.2 rad/s.
const STEP_RAD: f64 = 0.01;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The driver's report: it tracks `commanded` perfectly (measured = commanded).
fn joint_state(sequence: u64, commanded: &[f64; JOINT_COUNT], velocity: &[f64; JOINT_COUNT]) -> JointState {
    let mut s = JointState::zeroed();
    s.sequence = sequence;
    s.timestamp_ns = monotonic_ns();
    s.position_rad = *commanded;
    s.velocity_rad_s = *velocity;
    s.commanded_position_rad = *commanded;
    s.commanded_velocity_rad_s = *velocity;
    s.arm_valid = [1, 1];
    s.commanded_valid = [1, 1];
    s
}

fn proposal(sequence: u64, joint_state_sequence: u64) -> ActionProposal {
    let mut p = ActionProposal::zeroed();
    p.sequence = sequence;
    p.timestamp_ns = monotonic_ns();
    p.joint_state_sequence = joint_state_sequence;
    p.source_id = 7;
    p.step_period_ns = PERIOD_NS;
    p.horizon = 8;
    p.gripper_command = [0.0, 1.0];
    for step in &mut p.position_increment_rad[..8] {
        step[7] = STEP_RAD;
    }
    p
}

/// The position the message commands at the end of its first planning period.
fn after_one_period(m: &ActionIncrements) -> [f64; JOINT_COUNT] {
    let per_period = (PERIOD_NS / m.sample_period_ns) as usize;
    let mut q = m.start_position_rad;
    for inc in &m.position_increment_rad[..per_period.min(m.sample_count as usize)] {
        for (qj, d) in q.iter_mut().zip(inc) {
            *qj += d;
        }
    }
    q
}

#[test]
fn dgvd_executes_proposals_holds_when_they_go_stale_and_rejects_bad_ones() {
    let namespace = format!("test{}_proposal", std::process::id());
    let urdf = repo().join("configs/robots/dual_panda.urdf");
    let config = write_config(
        "proposal",
        &format!(
            "[daemon]\nnamespace = \"{namespace}\"\n[planner]\nsource = \"proposal\"\n\
             [inputs]\nproposal_max_age_ms = 200.0\n[robot]\nurdf = \"{}\"\n\
             [realtime]\nlock_memory = false\npriority = 0\n",
            urdf.display()
        ),
    );
    let mut dgvd = spawn_dgvd(&config);
    let names = ServiceNames::new(&namespace).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let joints = open_publisher::<_, JointState>(&node, &names.joint_state).unwrap();
    let tasks = open_publisher::<_, TaskCommand>(&node, &names.task_command).unwrap();
    let proposals = open_publisher::<_, ActionProposal>(&node, &names.action_proposal).unwrap();
    let increments = open_subscriber::<_, ActionIncrements>(&node, &names.action_increments).unwrap();
    let diagnostics = open_subscriber::<_, Diagnostics>(&node, &names.diagnostics).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    tasks
        .send_copy(TaskCommand::new(
            TaskCommandKind::Start,
            Arms::BOTH,
            5,
            1,
            monotonic_ns(),
        ))
        .unwrap();

    let mut commanded = [0.0; JOINT_COUNT];
    for j in 0..JOINT_COUNT {
        commanded[j] = HOME[j % 7];
    }
    let mut velocity = [0.0; JOINT_COUNT];
    let (mut sequence, mut proposal_sequence, mut bad_sent) = (0u64, 0u64, 0u32);
    let mut last_message: Option<ActionIncrements> = None;
    let mut phase_messages: [Vec<ActionIncrements>; 3] = Default::default();
    let mut last_diagnostics = Diagnostics::zeroed();
    let start = Instant::now();
    // Phase 0 (0–1.5 s): a fresh proposal from every joint state. Phase 1 (1.5–2.2 s): the
    // policy stops. Phase 2 (2.2–2.9 s): it proposes from a joint state dgvd no longer knows,
    // and now and then a proposal with horizon 0.
    while start.elapsed() < Duration::from_millis(2900) {
        let phase = match start.elapsed().as_millis() {
            0..1500 => 0,
            1500..2200 => 1,
            _ => 2,
        };
        // The driver follows the newest message: the commanded point 5 ms in, as its report
        // (a message without samples leaves it where it is).
        if let Some(m) = last_message.take().filter(|m| m.sample_count > 0) {
            let mut q = m.start_position_rad;
            for inc in &m.position_increment_rad[..5.min(m.sample_count as usize)] {
                for (qj, d) in q.iter_mut().zip(inc) {
                    *qj += d;
                }
            }
            commanded = q;
            velocity = if m.sample_count >= 5 {
                m.velocity_rad_s[4]
            } else {
                [0.0; JOINT_COUNT]
            };
        }
        sequence += 1;
        match phase {
            0 => {
                proposal_sequence += 1;
                proposals
                    .send_copy(proposal(proposal_sequence, sequence))
                    .unwrap();
            }
            2 => {
                proposal_sequence += 1;
                // From joint state 1, older than every state dgvd still remembers.
                let mut p = proposal(proposal_sequence, 1);
                // In runs of ten (50 ms, a cycle): dgvd's subscriber keeps only the newest
                // four, so a lone bad proposal could be overwritten before dgvd reads it.
                if proposal_sequence % 20 >= 10 || bad_sent < 3 {
                    p.horizon = 0;
                    bad_sent += 1;
                }
                proposals.send_copy(p).unwrap();
            }
            _ => {}
        }
        joints
            .send_copy(joint_state(sequence, &commanded, &velocity))
            .unwrap();
        std::thread::sleep(Duration::from_millis(5));
        while let Some(s) = increments.receive().unwrap() {
            let m = *s.payload();
            phase_messages[phase].push(m);
            last_message = Some(m);
        }
        while let Some(s) = diagnostics.receive().unwrap() {
            last_diagnostics = *s.payload();
        }
    }
    // Diagnostics report the rejections of the cycles after them: wait for a few more.
    let settle = Instant::now();
    while settle.elapsed() < Duration::from_millis(1000)
        && last_diagnostics.rejected_total[RejectReason::ProposalOutOfRange as usize] == 0
    {
        while let Some(s) = diagnostics.receive().unwrap() {
            last_diagnostics = *s.payload();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let stderr = terminate(&mut dgvd);

    let planning: Vec<&ActionIncrements> = phase_messages[0]
        .iter()
        .filter(|m| m.status == PlannerStatus::Planning.as_u32())
        .collect();
    assert!(
        planning.len() >= 15,
        "{} of {} phase-0 messages plan ({:?}): {stderr}",
        planning.len(),
        phase_messages[0].len(),
        phase_messages[0]
            .iter()
            .map(|m| (m.status, m.reason, m.joint_state_sequence))
            .collect::<Vec<_>>(),
    );
    eprintln!(
        "rejected {:?} received {}",
        last_diagnostics.rejected_total, last_diagnostics.joint_states_received_total
    );
    for m in &planning {
        // Each plan starts at the commanded point the driver reported.
        assert_eq!(m.input_flags & dgv_ipc::InputFlags::PLAN_FROM_MEASURED, 0);
        assert_eq!(m.gripper_command, [0.0, 1.0]);
        // Only the proposed joint moves; the message ends at rest (in the brake).
        let n = m.sample_count as usize;
        assert!(n > 100 && n <= 200, "{n} samples");
        assert!(m.velocity_rad_s[n - 1].iter().all(|v| *v == 0.0));
        let moved = after_one_period(m);
        for j in (0..JOINT_COUNT).filter(|&j| j != 7) {
            assert!(
                (moved[j] - m.start_position_rad[j]).abs() < 1e-9,
                "joint {j} moved"
            );
        }
    }
    // Once up to speed, one period of the plan is the proposed ΔΠ step.
    let steady = planning[planning.len() - 3];
    let step = after_one_period(steady)[7] - steady.start_position_rad[7];
    assert!(
        (step - STEP_RAD).abs() < 2e-4,
        "one period moved {step} rad, proposed {STEP_RAD}"
    );

    let reasons = |phase: usize| -> Vec<StatusReason> {
        phase_messages[phase]
            .iter()
            .filter_map(|m| StatusReason::from_u32(m.reason))
            .collect()
    };
    assert!(
        reasons(1).contains(&StatusReason::ProposalStale),
        "no proposal_stale after the policy stopped: {:?}",
        reasons(1)
    );
    let late = &reasons(2)[reasons(2).len() / 2..];
    assert!(
        late.iter()
            .all(|r| *r == StatusReason::ProposalStale || *r == StatusReason::ProposalOutdated),
        "proposals from an unknown joint state: {late:?}"
    );
    assert!(late.contains(&StatusReason::ProposalOutdated), "{late:?}");
    assert!(
        last_diagnostics.rejected_total[RejectReason::ProposalOutOfRange as usize] >= 1,
        "horizon 0 counted: {:?}",
        last_diagnostics.rejected_total
    );
}
