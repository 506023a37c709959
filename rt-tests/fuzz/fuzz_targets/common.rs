//! Shared by the fuzz targets: the embedded default config, its robot, nominal messages, and
//! the check that a planned message is safe.
#![allow(dead_code)]

use dgv_core::config::Config;
use dgv_core::inputs::InputTracker;
use dgv_core::invariants::check_increments;
use dgv_core::pipeline::{CycleContext, Pipeline};
use dgv_robot::robot::JointLimits;
use dgv_ipc::limits::JOINT_COUNT;
use dgv_ipc::{ActionIncrements, JointState, PerceptionPriors};

pub const MS: u64 = 1_000_000;
pub const HOME_RAD: [f64; JOINT_COUNT] = [
    0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785,
];

pub fn config() -> Config {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");
    std::env::set_var("DGV_CONFIG_DIR", dir);
    Config::embedded_default().expect("embedded default config")
}

pub fn joint_state(sequence: u64, timestamp_ns: u64) -> JointState {
    let mut s = JointState::zeroed();
    s.sequence = sequence;
    s.timestamp_ns = timestamp_ns;
    s.position_rad = HOME_RAD;
    s.gripper_width_m = [0.04, 0.04];
    s.arm_valid = [1, 1];
    s
}

pub fn priors(sequence: u64, timestamp_ns: u64) -> PerceptionPriors {
    let mut p = PerceptionPriors::zeroed();
    p.sequence = sequence;
    p.timestamp_ns = timestamp_ns;
    p.object_count = 3;
    for (i, o) in p.objects.iter_mut().take(3).enumerate() {
        o.id = i as u32 + 1;
        o.class_id = 1;
        o.pose = [0.1 * i as f64, 0.0, 0.85, 0.0, 0.0, 0.0, 1.0];
        o.box_m = [-0.03, -0.03, -0.03, 0.03, 0.03, 0.03];
        o.affordance[0] = 0.9;
        o.alignment = 0.8;
        o.confidence = 0.9;
        o.target = (i == 0) as u8;
    }
    p
}

/// Overwrites 8-byte windows of `message` with the given values: `patches` is a run of
/// (offset u16 LE, 8 value bytes) records.
pub fn patch<T: Copy>(message: &mut T, patches: &[u8]) {
    let size = std::mem::size_of::<T>();
    // SAFETY: `T` is one of the wire messages, made only of integers and floats, so any
    // bytes written into it form a valid value; every write stays inside `size`.
    let bytes = unsafe { std::slice::from_raw_parts_mut((message as *mut T).cast::<u8>(), size) };
    for p in patches.chunks_exact(10) {
        let offset = (u16::from_le_bytes([p[0], p[1]]) as usize) % (size - 7);
        bytes[offset..offset + 8].copy_from_slice(&p[2..10]);
    }
}

/// Plans one cycle and panics (a fuzz finding) if the published message breaks a limit.
pub fn plan_and_check(
    pipeline: &mut Pipeline,
    inputs: &InputTracker,
    limits: &JointLimits,
    cycle: u64,
    now_ns: u64,
    out: &mut ActionIncrements,
) {
    pipeline.plan(
        &CycleContext {
            cycle_sequence: cycle,
            t0_ns: now_ns,
            now_ns,
        },
        inputs,
        out,
    );
    let mut end = [0.0; JOINT_COUNT];
    let v = check_increments(out, limits, &mut end);
    assert_eq!(
        v.total(),
        0,
        "unsafe message published: {v:?}; status {} reason {}, {} samples, start {:?}, first velocity {:?}",
        out.status,
        out.reason,
        out.sample_count,
        out.start_position_rad,
        out.velocity_rad_s[0]
    );
}
