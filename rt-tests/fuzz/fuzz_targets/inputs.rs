//! Hostile input streams: any sequence of joint states, priors and task commands — raw bytes
//! as a client could write them into shared memory, or valid messages with fields
//! overwritten — through dgvd's input stage, planning a cycle after each. Claims: no panic,
//! what is accepted is valid, and no published message breaks a joint limit.
#![no_main]

mod common;

use std::sync::{Mutex, OnceLock};

use common::*;
use dgv_core::inputs::{InputLimits, InputTracker};
use dgv_core::pipeline::Pipeline;
use dgv_robot::robot::{JointLimits, RobotModel};
use dgv_ipc::{ActionIncrements, Arms, JointState, PerceptionPriors, TaskCommand, TaskCommandKind};
use libfuzzer_sys::fuzz_target;

struct World {
    limits: InputLimits,
    joints: JointLimits,
    pipeline: Pipeline,
    out: Box<ActionIncrements>,
}

fn world() -> &'static Mutex<World> {
    static WORLD: OnceLock<Mutex<World>> = OnceLock::new();
    WORLD.get_or_init(|| {
        let config = config();
        let robot = RobotModel::load(&config.robot.urdf, config.graph.max_objects).expect("robot");
        let joints = robot.limits.clone();
        Mutex::new(World {
            limits: InputLimits::new(&config, joints.clone()),
            joints,
            pipeline: Pipeline::new(&config, robot, None),
            out: Box::new(ActionIncrements::zeroed()),
        })
    })
}

fn take<'a>(data: &mut &'a [u8], n: usize) -> Option<&'a [u8]> {
    (data.len() >= n).then(|| {
        let (head, tail) = data.split_at(n);
        *data = tail;
        head
    })
}

fn message<T: Copy>(data: &mut &[u8], raw: bool, nominal: T) -> Option<T> {
    if raw {
        let bytes = take(data, std::mem::size_of::<T>())?;
        let mut m = nominal;
        patch_all(&mut m, bytes);
        Some(m)
    } else {
        let n = (*take(data, 1)?.first()? % 8) as usize;
        let mut m = nominal;
        patch(&mut m, take(data, 10 * n)?);
        Some(m)
    }
}

fn patch_all<T: Copy>(message: &mut T, bytes: &[u8]) {
    // SAFETY: as in `patch`: wire messages accept any bytes; the lengths are equal.
    let dst = unsafe { std::slice::from_raw_parts_mut((message as *mut T).cast::<u8>(), bytes.len()) };
    dst.copy_from_slice(bytes);
}

fuzz_target!(|data: &[u8]| {
    let mut guard = world().lock().unwrap();
    let w = &mut *guard;
    let mut tracker = InputTracker::new(w.limits.clone());
    let mut now = 1_000_000 * MS;
    let mut cycle = 1;
    // No inputs yet: this also ends whatever task the previous input left in the pipeline.
    plan_and_check(&mut w.pipeline, &tracker, &w.joints, cycle, now, &mut w.out);
    let mut data = data;
    let mut sequence = 1;
    while let Some(&[kind, advance_ms]) = take(&mut data, 2).map(|b| <&[u8; 2]>::try_from(b).unwrap()) {
        now += advance_ms as u64 * MS;
        sequence += 1;
        let raw = kind & 0x80 != 0;
        match kind % 3 {
            0 => {
                let Some(m) = message(&mut data, raw, joint_state(sequence, now)) else {
                    break;
                };
                let verdict = tracker.offer_joint_state(&m, now);
                if verdict.is_ok() {
                    let s: &JointState = tracker.joint_state().expect("accepted state is kept");
                    assert!(s.validate().is_ok());
                }
            }
            1 => {
                let Some(m) = message(&mut data, raw, priors(sequence, now)) else {
                    break;
                };
                if tracker.offer_priors(&m, now).is_ok() {
                    let p: &PerceptionPriors = tracker.priors().expect("accepted priors are kept");
                    assert!(p.validate(w.limits.max_objects).is_ok());
                }
            }
            _ => {
                let kinds = [
                    TaskCommandKind::Start,
                    TaskCommandKind::Hold,
                    TaskCommandKind::Stop,
                ];
                let nominal =
                    TaskCommand::new(kinds[(advance_ms % 3) as usize], Arms::BOTH, 9, sequence, now);
                let Some(m) = message(&mut data, raw, nominal) else {
                    break;
                };
                let _ = tracker.offer_task_command(&m, now);
            }
        }
        cycle += 1;
        plan_and_check(&mut w.pipeline, &tracker, &w.joints, cycle, now, &mut w.out);
    }
});
