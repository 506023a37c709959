//! dgv's messages in the form Foxglove decodes: its well-known schemas (frames, scene
//! primitives, joint states) where one fits, JSON with a JSON schema for the rest. One
//! [`FoxgloveChannels`] serves both `dgv export --foxglove` (an MCAP writer on its context)
//! and `dgv foxglove` (a WebSocket server on its context).
//!
//! | topic | schema | from |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransforms` | every link frame, by dgvd's FK of the measured joint state |
//! | `/robot/shapes` | `foxglove.SceneUpdate` | the URDF's collision capsules and mount shapes in their link frames (once a second) |
//! | `/objects` | `foxglove.SceneUpdate` | the perception priors' boxes: targets green, obstacles orange, held objects blue |
//! | `/joints/measured` | `foxglove.JointStates` | measured position and velocity |
//! | `/joints/commanded` | `foxglove.JointStates` | the driver's commanded point |
//! | `/joints/planned` | `foxglove.JointStates` | dgvd's plan through its first planning period, every 10 ms |
//! | `/dgv/plan` | JSON | status, reason, gripper commands, horizon of each published plan |
//! | `/dgv/diagnostics` | JSON | compute time per stage, wake-up latency, safety interventions per reason |
//! | `/dgv/task` | JSON | task commands |
//!
//! ```
//! use dgv_tools::foxglove::FoxgloveChannels;
//! let robot = dgv_robot::robot::RobotModel::load(
//!     std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/robots/dual_panda.urdf")),
//!     8,
//! )
//! .unwrap();
//! let ctx = foxglove::Context::new();
//! let mut channels = FoxgloveChannels::new(&ctx, robot);
//! let state = dgv_ipc::JointState::zeroed();
//! channels.log_message(dgv_ipc::Topic::JointState, &state, 1_000_000);
//! ```

use std::sync::Arc;

use dgv_ipc::limits::{ARM_COUNT, JOINT_COUNT};
use dgv_ipc::{
    ActionIncrements, Diagnostics, JointState, PerceptionPriors, PlannerStatus, RejectReason, SafetyReason,
    Stage, StatusReason, TaskCommand, TaskCommandKind, Topic,
};
use dgv_robot::collision::PartShape;
use dgv_robot::robot::{joint_name, RobotModel};

use dgv_recording::WireMessage;
use foxglove::messages::{
    Color, CubePrimitive, CylinderPrimitive, Duration, FrameTransform, FrameTransforms, JointStates, Pose,
    Quaternion, SceneEntity, SceneEntityDeletion, SceneUpdate, SpherePrimitive, TextPrimitive, Timestamp,
    Vector3,
};
use foxglove::{Channel, Context, PartialMetadata, RawChannel, Schema};
use nalgebra::{Isometry3, Point3, UnitQuaternion};

/// The world frame every link frame and object box is given in.
pub const WORLD_FRAME: &str = "world";

/// Topics of the JSON channels and their JSON schemas.
const PLAN_TOPIC: &str = "/dgv/plan";
const DIAGNOSTICS_TOPIC: &str = "/dgv/diagnostics";
const TASK_TOPIC: &str = "/dgv/task";

/// How often the robot's shapes are sent again (ns): a client that joins late, or a player
/// that seeks, finds them within this time.
const ROBOT_SHAPES_EVERY_NS: u64 = 1_000_000_000;

/// Spacing of the planned points written per plan (ns).
const PLANNED_EVERY_NS: u64 = 10_000_000;

/// The Foxglove channels of one session and the robot model that turns joint states into link
/// frames.
pub struct FoxgloveChannels {
    robot: RobotModel,
    frames: Vec<Isometry3<f64>>,
    frame_names: Vec<String>,
    joint_names: Vec<String>,
    tf: Channel<FrameTransforms>,
    shapes: Channel<SceneUpdate>,
    objects: Channel<SceneUpdate>,
    measured: Channel<JointStates>,
    commanded: Channel<JointStates>,
    planned: Channel<JointStates>,
    plan: Arc<RawChannel>,
    diagnostics: Arc<RawChannel>,
    task: Arc<RawChannel>,
    shapes_sent_ns: Option<u64>,
    last_plan_ns: Option<u64>,
    previous_safety_totals: Option<[u64; dgv_ipc::limits::SAFETY_REASON_COUNT]>,
}

impl FoxgloveChannels {
    /// Opens every channel on `ctx`; `robot` gives the link frames and shapes.
    pub fn new(ctx: &Arc<Context>, robot: RobotModel) -> Self {
        let json = |topic: &str, name: &str, schema: serde_json::Value| {
            ctx.channel_builder(topic)
                .message_encoding("json")
                .schema(Schema::new(name, "jsonschema", schema.to_string().into_bytes()))
                .build_raw()
                .expect("a JSON channel with a schema is always valid")
        };
        Self {
            frames: robot.kinematics.frame_buffer(),
            frame_names: robot.kinematics.frame_names().to_vec(),
            joint_names: (0..JOINT_COUNT).map(joint_name).collect(),
            robot,
            tf: ctx.channel_builder("/tf").build(),
            shapes: ctx.channel_builder("/robot/shapes").build(),
            objects: ctx.channel_builder("/objects").build(),
            measured: ctx.channel_builder("/joints/measured").build(),
            commanded: ctx.channel_builder("/joints/commanded").build(),
            planned: ctx.channel_builder("/joints/planned").build(),
            plan: json(PLAN_TOPIC, "dgv.Plan", plan_schema()),
            diagnostics: json(DIAGNOSTICS_TOPIC, "dgv.Diagnostics", diagnostics_schema()),
            task: json(TASK_TOPIC, "dgv.Task", task_schema()),
            shapes_sent_ns: None,
            last_plan_ns: None,
            previous_safety_totals: None,
        }
    }

    /// Logs the Foxglove form of one dgv message (raw `repr(C)` bytes of `topic`'s type) at
    /// `log_time_ns`. Bytes of the wrong size for the topic are skipped (`false`).
    pub fn log_bytes(&mut self, topic: Topic, data: &[u8], log_time_ns: u64) -> bool {
        match topic {
            Topic::JointState => decode::<JointState>(data).map(|m| self.joint_state(&m, log_time_ns)),
            Topic::PerceptionPriors => decode::<PerceptionPriors>(data).map(|m| self.priors(&m, log_time_ns)),
            Topic::ActionIncrements => {
                decode::<ActionIncrements>(data).map(|m| self.increments(&m, log_time_ns))
            }
            Topic::Diagnostics => decode::<Diagnostics>(data).map(|m| self.diagnostics(&m, log_time_ns)),
            Topic::TaskCommand => decode::<TaskCommand>(data).map(|m| self.task(&m, log_time_ns)),
            // What the driver applied and outside proposals are dgvd's inputs and echoes; the
            // plan and the measured state show them.
            Topic::AppliedActions | Topic::ActionProposal => Some(()),
        }
        .is_some()
    }

    /// Logs the Foxglove form of a decoded message of `topic` at `log_time_ns`.
    pub fn log_message<T: WireMessage>(&mut self, topic: Topic, message: &T, log_time_ns: u64) -> bool {
        // SAFETY: a WireMessage is plain `repr(C)` data, read here as its bytes.
        let bytes = unsafe { std::slice::from_raw_parts((message as *const T).cast::<u8>(), size_of::<T>()) };
        self.log_bytes(topic, bytes, log_time_ns)
    }

    fn joint_state(&mut self, m: &JointState, t_ns: u64) {
        let stamp = timestamp(t_ns);
        self.robot.kinematics.compute(&m.position_rad, &mut self.frames);
        let transforms = self
            .frames
            .iter()
            .zip(&self.frame_names)
            .map(|(pose, name)| FrameTransform {
                timestamp: Some(stamp),
                parent_frame_id: WORLD_FRAME.into(),
                child_frame_id: name.clone(),
                translation: Some(vector(&pose.translation.vector)),
                rotation: Some(quaternion(&pose.rotation)),
            })
            .collect();
        self.tf.log_with_time(&FrameTransforms { transforms }, t_ns);
        self.measured.log_with_time(
            &self.joints(stamp, &m.position_rad, Some(&m.velocity_rad_s)),
            t_ns,
        );
        if m.commanded_valid.contains(&1) {
            self.commanded.log_with_time(
                &self.joints(
                    stamp,
                    &m.commanded_position_rad,
                    Some(&m.commanded_velocity_rad_s),
                ),
                t_ns,
            );
        }
        if self
            .shapes_sent_ns
            .is_none_or(|s| t_ns >= s + ROBOT_SHAPES_EVERY_NS)
        {
            self.shapes_sent_ns = Some(t_ns);
            let update = self.robot_shapes(stamp);
            self.shapes.log_with_time(&update, t_ns);
        }
    }

    fn joints(
        &self,
        stamp: Timestamp,
        position_rad: &[f64; JOINT_COUNT],
        velocity: Option<&[f64; JOINT_COUNT]>,
    ) -> JointStates {
        JointStates {
            timestamp: Some(stamp),
            joints: (0..JOINT_COUNT)
                .map(|j| foxglove::messages::JointState {
                    name: self.joint_names[j].clone(),
                    position: Some(position_rad[j]),
                    velocity: velocity.map(|v| v[j]),
                    acceleration: None,
                    effort: None,
                })
                .collect(),
        }
    }

    /// Every collision part as primitives in its link frame: a capsule as a cylinder and two
    /// spheres, a mount box as a cube, a mount cylinder as a cylinder.
    fn robot_shapes(&self, stamp: Timestamp) -> SceneUpdate {
        let collision = &self.robot.collision;
        let mut entities: Vec<SceneEntity> = Vec::new();
        for part in 0..collision.part_count() {
            let frame = collision.part_frame(part);
            let mut entity = SceneEntity {
                timestamp: Some(stamp),
                frame_id: self.frame_names[frame].clone(),
                id: format!("part-{part}"),
                lifetime: None,
                frame_locked: true,
                ..Default::default()
            };
            let color = Some(if part < collision.capsule_count() {
                rgba(0.75, 0.77, 0.8, 0.9)
            } else {
                rgba(0.35, 0.37, 0.4, 0.9)
            });
            match collision.part_shape(part) {
                PartShape::Capsule { a, b, radius_m } => {
                    let axis = b - a;
                    let length = axis.norm();
                    let turn = UnitQuaternion::rotation_between(&nalgebra::Vector3::z(), &axis)
                        .unwrap_or_else(|| {
                            UnitQuaternion::from_euler_angles(core::f64::consts::PI, 0.0, 0.0)
                        });
                    let centre = Point3::from((a.coords + b.coords) * 0.5);
                    entity.cylinders.push(CylinderPrimitive {
                        pose: Some(pose(&Isometry3::from_parts(centre.coords.into(), turn))),
                        size: Some(Vector3 {
                            x: 2.0 * radius_m,
                            y: 2.0 * radius_m,
                            z: length,
                        }),
                        bottom_scale: 1.0,
                        top_scale: 1.0,
                        color,
                    });
                    for end in [a, b] {
                        entity.spheres.push(SpherePrimitive {
                            pose: Some(pose(&Isometry3::translation(end.x, end.y, end.z))),
                            size: Some(Vector3 {
                                x: 2.0 * radius_m,
                                y: 2.0 * radius_m,
                                z: 2.0 * radius_m,
                            }),
                            color,
                        });
                    }
                }
                PartShape::Box {
                    pose: p,
                    half_extents_m: h,
                } => entity.cubes.push(CubePrimitive {
                    pose: Some(pose(&p)),
                    size: Some(Vector3 {
                        x: 2.0 * h.x,
                        y: 2.0 * h.y,
                        z: 2.0 * h.z,
                    }),
                    color,
                }),
                PartShape::Cylinder {
                    pose: p,
                    radius_m,
                    half_height_m,
                } => {
                    // Foxglove's cylinder axis is its local z, the collision model's y.
                    let z_to_y = UnitQuaternion::from_euler_angles(-core::f64::consts::FRAC_PI_2, 0.0, 0.0);
                    entity.cylinders.push(CylinderPrimitive {
                        pose: Some(pose(&(p * z_to_y))),
                        size: Some(Vector3 {
                            x: 2.0 * radius_m,
                            y: 2.0 * radius_m,
                            z: 2.0 * half_height_m,
                        }),
                        bottom_scale: 1.0,
                        top_scale: 1.0,
                        color,
                    });
                }
            }
            entities.push(entity);
        }
        SceneUpdate {
            deletions: Vec::new(),
            entities,
        }
    }

    fn priors(&mut self, m: &PerceptionPriors, t_ns: u64) {
        let stamp = timestamp(t_ns);
        let entities = m
            .objects()
            .iter()
            .map(|o| {
                let b = &o.box_m;
                let centre = [(b[0] + b[3]) * 0.5, (b[1] + b[4]) * 0.5, (b[2] + b[5]) * 0.5];
                let size = Vector3 {
                    x: b[3] - b[0],
                    y: b[4] - b[1],
                    z: b[5] - b[2],
                };
                let p = &o.pose;
                let object = Isometry3::from_parts(
                    nalgebra::Vector3::new(p[0], p[1], p[2]).into(),
                    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(p[6], p[3], p[4], p[5])),
                );
                let box_pose = object * Isometry3::translation(centre[0], centre[1], centre[2]);
                let color = match (o.held_by, o.target) {
                    (1.., _) => rgba(0.2, 0.45, 0.95, 0.55),
                    (0, 1) => rgba(0.2, 0.8, 0.3, 0.55),
                    _ => rgba(0.95, 0.55, 0.15, 0.45),
                };
                let label = box_pose * nalgebra::Point3::new(0.0, 0.0, size.z * 0.5 + 0.03);
                SceneEntity {
                    timestamp: Some(stamp),
                    frame_id: WORLD_FRAME.into(),
                    id: format!("object-{}", o.id),
                    lifetime: Some(Duration::default()),
                    frame_locked: false,
                    metadata: vec![
                        kv("id", o.id),
                        kv("class_id", o.class_id),
                        kv("target", o.target),
                        kv("held_by", o.held_by),
                        kv("alignment", o.alignment),
                        kv("confidence", o.confidence),
                    ],
                    cubes: vec![CubePrimitive {
                        pose: Some(pose(&box_pose)),
                        size: Some(size),
                        color: Some(color),
                    }],
                    texts: vec![TextPrimitive {
                        pose: Some(pose(&Isometry3::translation(label.x, label.y, label.z))),
                        billboard: true,
                        font_size: 12.0,
                        scale_invariant: true,
                        color: Some(rgba(1.0, 1.0, 1.0, 1.0)),
                        text: format!(
                            "{} (class {}){}",
                            o.id,
                            o.class_id,
                            if o.target == 1 { " target" } else { "" }
                        ),
                    }],
                    ..Default::default()
                }
            })
            .collect();
        // Each update replaces the last: objects that left the list disappear.
        let all = SceneEntityDeletion {
            timestamp: Some(stamp),
            r#type: foxglove::messages::scene_entity_deletion::Type::All as i32,
            id: String::new(),
        };
        self.objects.log_with_time(
            &SceneUpdate {
                deletions: vec![all],
                entities,
            },
            t_ns,
        );
    }

    fn increments(&mut self, m: &ActionIncrements, t_ns: u64) {
        let n = (m.sample_count as usize).min(m.position_increment_rad.len());
        let period_ns = m.sample_period_ns.max(1);
        // The plan through its first planning period (the part that runs before the next plan
        // takes over: the time since the last plan arrived, 50 ms before there was one), then
        // the JSON record.
        let planning_period_ns = self.last_plan_ns.map_or(50_000_000, |last| {
            t_ns.saturating_sub(last).clamp(10_000_000, 200_000_000)
        });
        self.last_plan_ns = Some(t_ns);
        let first_period = (planning_period_ns / period_ns).max(1) as usize;
        let every = (PLANNED_EVERY_NS / period_ns).max(1) as usize;
        let mut q = m.start_position_rad;
        for k in 0..n.min(first_period) {
            for (qj, dq) in q.iter_mut().zip(&m.position_increment_rad[k]) {
                *qj += dq;
            }
            if (k + 1) % every == 0 {
                // On the log's clock (the recorder's, or the wall clock live), from the
                // message's arrival: its t0 is dgvd's monotonic clock.
                let at_ns = t_ns + (k as u64 + 1) * period_ns;
                let v = &m.velocity_rad_s[k];
                self.planned
                    .log_with_time(&self.joints(timestamp(at_ns), &q, Some(v)), at_ns);
            }
        }
        let record = serde_json::json!({
            "cycle": m.cycle_sequence,
            "joint_state_sequence": m.joint_state_sequence,
            "priors_sequence": m.priors_sequence,
            "task_id": m.task_id,
            "status": m.status,
            "status_name": PlannerStatus::from_u32(m.status).map_or("unknown", |s| s.name()),
            "reason": m.reason,
            "reason_name": StatusReason::from_u32(m.reason).map_or("unknown", |r| r.name()),
            "input_flags": m.input_flags,
            "horizon_s": n as f64 * period_ns as f64 * 1e-9,
            "gripper_command": m.gripper_command,
        });
        log_json(&self.plan, &record, t_ns);
    }

    fn diagnostics(&mut self, m: &Diagnostics, t_ns: u64) {
        let stages: serde_json::Map<String, serde_json::Value> = Stage::ALL
            .iter()
            .map(|s| {
                (
                    s.name().to_owned(),
                    (m.stage_compute_ns[*s as usize] as f64 * 1e-3).into(),
                )
            })
            .collect();
        let per_reason = |totals: &[u64]| -> serde_json::Map<String, serde_json::Value> {
            SafetyReason::ALL
                .iter()
                .map(|r| (r.name().to_owned(), totals[*r as usize].into()))
                .collect()
        };
        let this_cycle: Vec<u64> = match self.previous_safety_totals {
            Some(previous) => m
                .safety_interventions_total
                .iter()
                .zip(previous)
                .map(|(now, before)| now.saturating_sub(before))
                .collect(),
            None => vec![0; m.safety_interventions_total.len()],
        };
        self.previous_safety_totals = Some(m.safety_interventions_total);
        let rejected: serde_json::Map<String, serde_json::Value> = RejectReason::ALL
            .iter()
            .map(|r| (r.name().to_owned(), m.rejected_total[*r as usize].into()))
            .collect();
        let record = serde_json::json!({
            "cycle": m.cycle_sequence,
            "cycle_compute_us": m.cycle_compute_ns as f64 * 1e-3,
            "wake_latency_us": m.actual_wakeup_ns.saturating_sub(m.scheduled_wakeup_ns) as f64 * 1e-3,
            "stage_compute_us": stages,
            "safety_interventions": per_reason(&this_cycle),
            "safety_interventions_total": per_reason(&m.safety_interventions_total),
            "rejected_total": rejected,
            "deadline_misses_total": m.deadline_misses_total,
            "status_name": PlannerStatus::from_u32(m.status).map_or("unknown", |s| s.name()),
            "reason_name": StatusReason::from_u32(m.reason).map_or("unknown", |r| r.name()),
            "object_count": m.object_count,
            "perturbed_node_count": m.perturbed_node_count,
        });
        log_json(&self.diagnostics, &record, t_ns);
    }

    fn task(&mut self, m: &TaskCommand, t_ns: u64) {
        let record = serde_json::json!({
            "task_id": m.task_id,
            "kind": TaskCommandKind::from_u32(m.command).map_or("unknown", |k| k.name()),
            "arms": m.arms,
            "instruction": String::from_utf8_lossy(m.instruction_bytes()),
        });
        log_json(&self.task, &record, t_ns);
    }
}

fn decode<T: WireMessage>(data: &[u8]) -> Option<T> {
    (data.len() == size_of::<T>()).then(|| {
        // SAFETY: the size matches and every bit pattern is a valid value of the contract's
        // plain-number types; read_unaligned copes with any alignment.
        unsafe { std::ptr::read_unaligned(data.as_ptr().cast::<T>()) }
    })
}

fn log_json(channel: &RawChannel, value: &serde_json::Value, t_ns: u64) {
    let bytes = serde_json::to_vec(value).expect("a JSON value always serializes");
    channel.log_with_meta(&bytes, PartialMetadata::with_log_time(t_ns));
}

fn timestamp(t_ns: u64) -> Timestamp {
    Timestamp::new((t_ns / 1_000_000_000) as u32, (t_ns % 1_000_000_000) as u32)
}

fn vector(v: &nalgebra::Vector3<f64>) -> Vector3 {
    Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn quaternion(q: &UnitQuaternion<f64>) -> Quaternion {
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

fn pose(p: &Isometry3<f64>) -> Pose {
    Pose {
        position: Some(vector(&p.translation.vector)),
        orientation: Some(quaternion(&p.rotation)),
    }
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

fn kv(key: &str, value: impl ToString) -> foxglove::messages::KeyValuePair {
    foxglove::messages::KeyValuePair {
        key: key.into(),
        value: value.to_string(),
    }
}

/// A JSON schema object with the given `(name, type)` properties, all required.
fn object_schema(title: &str, properties: &[(&str, serde_json::Value)]) -> serde_json::Value {
    let props: serde_json::Map<String, serde_json::Value> = properties
        .iter()
        .map(|(k, v)| ((*k).to_owned(), v.clone()))
        .collect();
    let required: Vec<&str> = properties.iter().map(|(k, _)| *k).collect();
    serde_json::json!({"title": title, "type": "object", "properties": props, "required": required})
}

fn numbers_by_name(names: impl Iterator<Item = &'static str>) -> serde_json::Value {
    let props: serde_json::Map<String, serde_json::Value> = names
        .map(|n| (n.to_owned(), serde_json::json!({"type": "number"})))
        .collect();
    serde_json::json!({"type": "object", "properties": props})
}

/// The JSON schema of `/dgv/plan`.
pub fn plan_schema() -> serde_json::Value {
    let n = || serde_json::json!({"type": "number"});
    let s = || serde_json::json!({"type": "string"});
    object_schema(
        "dgv.Plan",
        &[
            ("cycle", n()),
            ("joint_state_sequence", n()),
            ("priors_sequence", n()),
            ("task_id", n()),
            ("status", n()),
            ("status_name", s()),
            ("reason", n()),
            ("reason_name", s()),
            ("input_flags", n()),
            ("horizon_s", n()),
            (
                "gripper_command",
                serde_json::json!({"type": "array", "items": {"type": "number"}, "minItems": ARM_COUNT, "maxItems": ARM_COUNT}),
            ),
        ],
    )
}

/// The JSON schema of `/dgv/diagnostics`.
pub fn diagnostics_schema() -> serde_json::Value {
    let n = || serde_json::json!({"type": "number"});
    let s = || serde_json::json!({"type": "string"});
    let safety = || numbers_by_name(SafetyReason::ALL.iter().map(|r| r.name()));
    object_schema(
        "dgv.Diagnostics",
        &[
            ("cycle", n()),
            ("cycle_compute_us", n()),
            ("wake_latency_us", n()),
            (
                "stage_compute_us",
                numbers_by_name(Stage::ALL.iter().map(|s| s.name())),
            ),
            ("safety_interventions", safety()),
            ("safety_interventions_total", safety()),
            (
                "rejected_total",
                numbers_by_name(RejectReason::ALL.iter().map(|r| r.name())),
            ),
            ("deadline_misses_total", n()),
            ("status_name", s()),
            ("reason_name", s()),
            ("object_count", n()),
            ("perturbed_node_count", n()),
        ],
    )
}

/// The JSON schema of `/dgv/task`.
pub fn task_schema() -> serde_json::Value {
    let n = || serde_json::json!({"type": "number"});
    let s = || serde_json::json!({"type": "string"});
    object_schema(
        "dgv.Task",
        &[
            ("task_id", n()),
            ("kind", s()),
            ("arms", n()),
            ("instruction", s()),
        ],
    )
}
