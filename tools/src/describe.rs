//! Decoding and printing shared by the commands: one line per message, status names, ages.

use dgv_core::clock::monotonic_ns;
use dgv_ipc::limits::{JOINTS_PER_ARM, JOINT_COUNT};
use dgv_ipc::{
    ActionIncrements, ActionProposal, Affordance, Diagnostics, JointState, PerceptionPriors, PlannerStatus,
    RejectReason, StatusReason, TaskCommand, TaskCommandKind,
};

pub fn status_text(status: u32, reason: u32) -> String {
    let s = PlannerStatus::from_u32(status).map_or(format!("status?{status}"), |s| s.to_string());
    let r = StatusReason::from_u32(reason).map_or(format!("reason?{reason}"), |r| r.to_string());
    format!("{s}/{r}")
}

pub fn age_ms(timestamp_ns: u64) -> f64 {
    (monotonic_ns() as f64 - timestamp_ns as f64) / 1e6
}

pub fn round3(values: &[f64]) -> Vec<f64> {
    values.iter().map(|v| (v * 1000.0).round() / 1000.0).collect()
}

pub fn describe_joint_state(m: &JointState) -> String {
    format!(
        "seq={} age={:.1}ms valid={:?} q_arm0={:?} q_arm1={:?} gripper_m={:?}",
        m.sequence,
        age_ms(m.timestamp_ns),
        m.arm_valid,
        round3(&m.position_rad[..JOINTS_PER_ARM]),
        round3(&m.position_rad[JOINTS_PER_ARM..]),
        round3(&m.gripper_width_m)
    )
}

pub fn describe_priors(m: &PerceptionPriors) -> String {
    let mut s = format!(
        "seq={} age={:.1}ms objects={}",
        m.sequence,
        age_ms(m.timestamp_ns),
        m.object_count
    );
    for o in m.objects() {
        let best = Affordance::ALL
            .iter()
            .max_by(|a, b| o.affordance[**a as usize].total_cmp(&o.affordance[**b as usize]))
            .expect("affordances exist");
        s += &format!(
            "\n  id={} class={} xyz={:?} target={} held_by={} alpha={:.2} conf={:.2} top_affordance={}",
            o.id,
            o.class_id,
            round3(&o.pose[..3]),
            o.target,
            match o.held_by {
                0 => "none".to_owned(),
                n => format!("arm{}", n - 1),
            },
            o.alignment,
            o.confidence,
            best
        );
    }
    s
}

pub fn describe_task(m: &TaskCommand) -> String {
    let kind = TaskCommandKind::from_u32(m.command).map_or(format!("?{}", m.command), |k| k.to_string());
    format!(
        "seq={} task_id={} command={} arms={} instruction={:?}",
        m.sequence,
        m.task_id,
        kind,
        m.arms,
        String::from_utf8_lossy(m.instruction_bytes())
    )
}

pub fn describe_increments(m: &ActionIncrements) -> String {
    let n = (m.sample_count as usize).min(m.position_increment_rad.len());
    let mut total = [0.0; JOINT_COUNT];
    for inc in &m.position_increment_rad[..n] {
        for (t, d) in total.iter_mut().zip(inc) {
            *t += d;
        }
    }
    let peak_velocity = m.velocity_rad_s[..n]
        .iter()
        .flatten()
        .fold(0.0f64, |a, v| a.max(v.abs()));
    format!(
        "cycle={} {} js_seq={} priors_seq={} task={} samples={}x{:.1}ms flags={:#x} total_increment_rad={:?} peak_velocity={:.3}rad/s gripper={:?}",
        m.cycle_sequence,
        status_text(m.status, m.reason),
        m.joint_state_sequence,
        m.priors_sequence,
        m.task_id,
        m.sample_count,
        m.sample_period_ns as f64 / 1e6,
        m.input_flags,
        round3(&total),
        peak_velocity,
        round3(&m.gripper_command)
    )
}

pub fn describe_proposal(m: &ActionProposal) -> String {
    let mut total = [0.0; JOINT_COUNT];
    for step in m.steps() {
        for (t, d) in total.iter_mut().zip(step) {
            *t += d;
        }
    }
    format!(
        "seq={} age={:.1}ms source={} js_seq={} horizon={}x{:.1}ms total_increment_rad={:?} gripper={:?}",
        m.sequence,
        age_ms(m.timestamp_ns),
        m.source_id,
        m.joint_state_sequence,
        m.horizon,
        m.step_period_ns as f64 / 1e6,
        round3(&total),
        round3(&m.gripper_command)
    )
}

pub fn describe_diagnostics(m: &Diagnostics) -> String {
    let rejected: Vec<String> = RejectReason::ALL
        .iter()
        .filter(|r| m.rejected_total[**r as usize] > 0)
        .map(|r| format!("{r}={}", m.rejected_total[*r as usize]))
        .collect();
    format!(
        "cycle={} {} wake_latency={:.1}us compute={:.1}us misses={} skipped={} joint_states={} stale_js={} stale_priors={} objects={} perturbed={} brakes_held={} rejected=[{}]",
        m.cycle_sequence,
        status_text(m.status, m.reason),
        (m.actual_wakeup_ns as f64 - m.scheduled_wakeup_ns as f64) / 1e3,
        m.cycle_compute_ns as f64 / 1e3,
        m.deadline_misses_total,
        m.skipped_periods_total,
        m.joint_states_received_total,
        m.stale_joint_state_total,
        m.stale_priors_total,
        m.object_count,
        m.perturbed_node_count,
        m.brakes_replaced_by_hold_total,
        rejected.join(" ")
    )
}
