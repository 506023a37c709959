//! `dgv schema`: Print the wire layout of every message.

use super::Error;

/// The arguments of `dgv schema`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// As JSON: sizes, offsets, element types and shapes, then the constants both languages
    /// use (limits, QoS, codes, flags, validation bounds, dgvd's gripper width and joint-limit
    /// margin), the one source the Python mirror is checked against.
    #[arg(long)]
    pub json: bool,
}

pub fn exec(args: &Args) -> Result<(), Error> {
    schema(args.json);
    Ok(())
}

fn schema(as_json: bool) {
    let types = dgv_ipc::layout::all();
    if as_json {
        let types: Vec<_> = types
            .iter()
            .map(|t| {
                serde_json::json!({
                    "rust_name": t.rust_name, "type_name": t.type_name, "size": t.size, "align": t.align,
                    "fields": t.fields.iter().map(|f| serde_json::json!({
                        "name": f.name, "offset": f.offset, "size": f.size, "element": f.element, "shape": f.shape,
                    })).collect::<Vec<_>>(),
                })
            })
            .collect();
        let doc = serde_json::json!({
            "contract_version": dgv_ipc::CONTRACT_VERSION,
            "types": types,
            "constants": constants(),
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&doc).expect("JSON of plain values")
        );
        return;
    }
    for t in types {
        println!(
            "{} ({}): {} bytes, align {}",
            t.rust_name, t.type_name, t.size, t.align
        );
        for f in t.fields {
            println!("  {:>6}  {:<28} {}{:?}", f.offset, f.name, f.element, f.shape);
        }
    }
}

/// `{name: wire value}` of every code of a wire-code enum.
macro_rules! codes {
    ($ty:ty) => {
        <$ty>::ALL
            .iter()
            .map(|c| (c.name().to_string(), serde_json::json!(c.as_u32())))
            .collect::<serde_json::Map<_, _>>()
    };
}

/// The constants of the contract and of dgvd that clients mirror.
fn constants() -> serde_json::Value {
    use dgv_ipc::codes::*;
    use dgv_ipc::limits::*;
    use dgv_ipc::qos;
    serde_json::json!({
        "limits": {
            "ARM_COUNT": ARM_COUNT, "JOINTS_PER_ARM": JOINTS_PER_ARM, "JOINT_COUNT": JOINT_COUNT,
            "MAX_OBJECTS": MAX_OBJECTS, "AFFORDANCE_COUNT": AFFORDANCE_COUNT,
            "MAX_INCREMENT_SAMPLES": MAX_INCREMENT_SAMPLES, "MAX_PROPOSAL_STEPS": MAX_PROPOSAL_STEPS,
            "INSTRUCTION_CAPACITY": INSTRUCTION_CAPACITY, "STAGE_COUNT": STAGE_COUNT,
            "REJECT_REASON_COUNT": REJECT_REASON_COUNT, "SAFETY_REASON_COUNT": SAFETY_REASON_COUNT,
        },
        "qos": {
            "MAX_PUBLISHERS": qos::MAX_PUBLISHERS, "MAX_SUBSCRIBERS": qos::MAX_SUBSCRIBERS,
            "MAX_NODES": qos::MAX_NODES, "HISTORY_SIZE": qos::HISTORY_SIZE,
            "SUBSCRIBER_BUFFER_SIZE": qos::SUBSCRIBER_BUFFER_SIZE,
        },
        "codes": {
            "planner_status": codes!(PlannerStatus),
            "status_reason": codes!(StatusReason),
            "task_command": codes!(TaskCommandKind),
            "reject_reason": codes!(RejectReason),
            "safety_reason": codes!(SafetyReason),
            "stage": codes!(Stage),
            "affordance": codes!(Affordance),
        },
        "arms": {"left": Arms::LEFT, "right": Arms::RIGHT, "both": Arms::BOTH},
        "input_flags": {
            "priors_inherited": InputFlags::PRIORS_INHERITED,
            "priors_missing": InputFlags::PRIORS_MISSING,
            "joint_state_stale": InputFlags::JOINT_STATE_STALE,
            "no_task": InputFlags::NO_TASK,
            "overrun": InputFlags::OVERRUN,
            "plan_from_measured": InputFlags::PLAN_FROM_MEASURED,
        },
        "validation": {
            "max_gripper_width_m": dgv_ipc::MAX_GRIPPER_WIDTH_M,
            "max_object_extent_m": dgv_ipc::MAX_OBJECT_EXTENT_M,
            "quaternion_norm_tolerance": dgv_ipc::QUATERNION_NORM_TOLERANCE,
        },
        "management": {"global_segment_bytes": dgv_ipc::GLOBAL_MANAGEMENT_SEGMENT_BYTES},
        "dgvd": {
            "gripper_open_width_m": dgv_core::hold::GRIPPER_OPEN_WIDTH_M,
            "position_margin_rad": dgv_core::safety::POSITION_MARGIN_RAD,
        },
    })
}
