//! `dgv export --foxglove` on a committed recording: every message of every channel of the
//! result decodes with its channel's schema, and the frames, boxes and joint values equal
//! what the source messages give.

use std::collections::HashMap;
use std::path::PathBuf;
use std::process::Command;

use dgv_ipc::{ActionIncrements, JointState, PerceptionPriors, PlannerStatus, Topic};
use dgv_recording::Recording;
use dgv_robot::robot::RobotModel;
use foxglove::messages::{FrameTransforms, JointStates, SceneUpdate};
use foxglove::Decode;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Checks `value` against the subset of JSON Schema the exporter writes: objects with
/// properties and required keys, numbers, strings, arrays of numbers.
fn conforms(value: &serde_json::Value, schema: &serde_json::Value) -> Result<(), String> {
    match schema["type"].as_str() {
        Some("object") => {
            let object = value.as_object().ok_or(format!("{value} is not an object"))?;
            for key in schema["required"].as_array().into_iter().flatten() {
                let key = key.as_str().unwrap();
                if !object.contains_key(key) {
                    return Err(format!("missing `{key}` in {value}"));
                }
            }
            for (key, property) in schema["properties"].as_object().into_iter().flatten() {
                if let Some(v) = object.get(key) {
                    conforms(v, property).map_err(|e| format!("{key}: {e}"))?;
                }
            }
            Ok(())
        }
        Some("number") => value
            .as_f64()
            .map(|_| ())
            .ok_or(format!("{value} is not a number")),
        Some("string") => value
            .as_str()
            .map(|_| ())
            .ok_or(format!("{value} is not a string")),
        Some("array") => {
            let items = value.as_array().ok_or(format!("{value} is not an array"))?;
            items.iter().try_for_each(|item| conforms(item, &schema["items"]))
        }
        other => Err(format!("schema type {other:?}")),
    }
}

#[test]
fn an_exported_recording_decodes_with_foxglove_schemas_and_carries_the_source_values() {
    let source = repo().join("rt-tests/fixtures/lift_expert_seed3.mcap");
    let out = std::env::temp_dir().join(format!("dgv-foxglove-export-{}.mcap", std::process::id()));
    let run = Command::new(env!("CARGO_BIN_EXE_dgv"))
        .arg("export")
        .arg("--foxglove")
        .arg(&source)
        .arg(&out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));

    // The source, by log time.
    let rec = Recording::open(&source).unwrap();
    let states: HashMap<u64, JointState> = rec
        .messages
        .iter()
        .filter(|m| m.topic == Topic::JointState)
        .map(|m| (m.log_time_ns, m.decode::<JointState>().unwrap()))
        .collect();
    let priors: HashMap<u64, PerceptionPriors> = rec
        .messages
        .iter()
        .filter(|m| m.topic == Topic::PerceptionPriors)
        .map(|m| (m.log_time_ns, m.decode::<PerceptionPriors>().unwrap()))
        .collect();
    let plans: Vec<(u64, ActionIncrements)> = rec.decoded(Topic::ActionIncrements);
    assert!(states.len() > 50 && !priors.is_empty() && plans.len() > 50);
    let robot = RobotModel::load(&repo().join("configs/robots/dual_panda.urdf"), 64).unwrap();
    let mut frames = robot.kinematics.frame_buffer();
    let frame_names = robot.kinematics.frame_names().to_vec();

    let bytes = std::fs::read(&out).unwrap();
    let mut decoded: HashMap<String, usize> = HashMap::new();
    let mut total = 0;
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        total += 1;
        let channel = &message.channel;
        let schema = channel.schema.as_ref().expect("every channel has a schema");
        let (t, data) = (message.log_time, &message.data[..]);
        match (schema.name.as_str(), channel.topic.as_str()) {
            ("foxglove.FrameTransforms", "/tf") => {
                let tf = FrameTransforms::decode(data).unwrap();
                let state = states[&t];
                robot.kinematics.compute(&state.position_rad, &mut frames);
                assert_eq!(tf.transforms.len(), frames.len());
                for (transform, (frame, name)) in tf.transforms.iter().zip(frames.iter().zip(&frame_names)) {
                    assert_eq!(
                        (&transform.parent_frame_id[..], &transform.child_frame_id),
                        ("world", name)
                    );
                    let p = transform.translation.unwrap();
                    let d = (nalgebra::Vector3::new(p.x, p.y, p.z) - frame.translation.vector).norm();
                    assert!(d < 1e-12, "{name}: {d} m from dgvd's FK");
                    let q = transform.rotation.unwrap();
                    let angle = frame
                        .rotation
                        .angle_to(&nalgebra::UnitQuaternion::from_quaternion(
                            nalgebra::Quaternion::new(q.w, q.x, q.y, q.z),
                        ));
                    assert!(angle < 1e-9, "{name}: turned {angle} rad from dgvd's FK");
                }
            }
            ("foxglove.SceneUpdate", "/objects") => {
                let update = SceneUpdate::decode(data).unwrap();
                let p = priors[&t];
                assert_eq!(update.entities.len(), p.object_count as usize);
                for (entity, object) in update.entities.iter().zip(p.objects()) {
                    assert_eq!(entity.id, format!("object-{}", object.id));
                    let cube = &entity.cubes[0];
                    let size = cube.size.unwrap();
                    let b = &object.box_m;
                    for (s, expected) in
                        [size.x, size.y, size.z]
                            .iter()
                            .zip([b[3] - b[0], b[4] - b[1], b[5] - b[2]])
                    {
                        assert!(
                            (s - expected).abs() < 1e-12,
                            "object {} size {s} against {expected}",
                            object.id
                        );
                    }
                    // The boxes are centred on their poses in these priors.
                    let c = cube.pose.unwrap().position.unwrap();
                    let centre_offset = nalgebra::Vector3::new(b[0] + b[3], b[1] + b[4], b[2] + b[5]).norm();
                    let d = (nalgebra::Vector3::new(c.x, c.y, c.z)
                        - nalgebra::Vector3::new(object.pose[0], object.pose[1], object.pose[2]))
                    .norm();
                    assert!(d < 1e-9 + centre_offset, "object {} centre {d} m off", object.id);
                }
            }
            ("foxglove.SceneUpdate", "/robot/shapes") => {
                let update = SceneUpdate::decode(data).unwrap();
                assert_eq!(update.entities.len(), robot.collision.part_count());
                for entity in &update.entities {
                    assert!(
                        frame_names.contains(&entity.frame_id) && entity.frame_locked,
                        "{}",
                        entity.frame_id
                    );
                    assert!(!(entity.cylinders.is_empty() && entity.cubes.is_empty()));
                }
            }
            ("foxglove.JointStates", topic) => {
                let joints = JointStates::decode(data).unwrap();
                let positions: Vec<f64> = joints.joints.iter().map(|j| j.position.unwrap()).collect();
                assert_eq!(positions.len(), 14);
                let expected = match topic {
                    "/joints/measured" => states[&t].position_rad,
                    "/joints/commanded" => states[&t].commanded_position_rad,
                    "/joints/planned" => {
                        // A point of the newest plan that arrived a whole number of 10 ms before
                        // it: the plan's start plus its increments up to there.
                        let (arrival, plan) = plans
                            .iter()
                            .rev()
                            .find(|(at, _)| *at < t && (t - at) % 10_000_000 == 0)
                            .unwrap();
                        let k = ((t - arrival) / plan.sample_period_ns) as usize;
                        let mut q = plan.start_position_rad;
                        for step in &plan.position_increment_rad[..k] {
                            q.iter_mut().zip(step).for_each(|(qj, dq)| *qj += dq);
                        }
                        q
                    }
                    other => panic!("unexpected joint states topic {other}"),
                };
                for (j, (got, want)) in positions.iter().zip(expected).enumerate() {
                    assert!(
                        (got - want).abs() < 1e-9,
                        "{topic} joint {j}: {got} against {want}"
                    );
                }
            }
            (name, topic) if channel.message_encoding == "json" => {
                assert_eq!(schema.encoding, "jsonschema", "{topic}");
                let schema: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
                let value: serde_json::Value = serde_json::from_slice(data).unwrap();
                conforms(&value, &schema).unwrap_or_else(|e| panic!("{topic} ({name}): {e}"));
                if topic == "/dgv/plan" {
                    let plan = plans.iter().find(|(at, _)| *at == t).map(|(_, p)| p).unwrap();
                    assert_eq!(value["cycle"], plan.cycle_sequence);
                    assert_eq!(
                        value["status_name"],
                        PlannerStatus::from_u32(plan.status).unwrap().name()
                    );
                    assert_eq!(value["gripper_command"][1], plan.gripper_command[1]);
                }
            }
            (name, topic) => panic!("{topic}: schema {name} is not one the export writes"),
        }
        *decoded.entry(channel.topic.clone()).or_default() += 1;
    }
    assert_eq!(decoded.values().sum::<usize>(), total);
    for topic in [
        "/tf",
        "/robot/shapes",
        "/objects",
        "/joints/measured",
        "/joints/planned",
        "/dgv/plan",
        "/dgv/diagnostics",
    ] {
        assert!(
            decoded.get(topic).copied().unwrap_or(0) > 0,
            "{topic}: no messages ({decoded:?})"
        );
    }
    assert_eq!(decoded["/tf"], states.len());
    assert_eq!(decoded["/dgv/plan"], plans.len());
    let _ = std::fs::remove_file(&out);
}

/// Every message path of the layout names a topic the export writes and, for the JSON topics,
/// a field of its schema, so each panel has something to show.
#[test]
fn the_foxglove_layout_shows_only_fields_the_export_writes() {
    let layout: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(repo().join("tools/foxglove/dgv-layout.json")).unwrap(),
    )
    .unwrap();
    let mut paths = Vec::new();
    for panel in layout["configById"].as_object().unwrap().values() {
        for p in panel["paths"].as_array().into_iter().flatten() {
            paths.push(p["value"].as_str().unwrap().to_owned());
        }
        if let Some(t) = panel["topicPath"].as_str() {
            paths.push(t.to_owned());
        }
    }
    assert!(paths.len() > 20, "{paths:?}");
    let schemas = [
        ("/dgv/plan", dgv_tools::foxglove::plan_schema()),
        ("/dgv/diagnostics", dgv_tools::foxglove::diagnostics_schema()),
        ("/dgv/task", dgv_tools::foxglove::task_schema()),
    ];
    for path in &paths {
        let (topic, fields) = path.split_once('.').unwrap_or((path, ""));
        if let Some((_, schema)) = schemas.iter().find(|(t, _)| *t == topic) {
            let mut node = schema;
            for field in fields.split('.').filter(|f| !f.is_empty()) {
                let name = field.split('[').next().unwrap();
                node = &node["properties"][name];
                assert!(!node.is_null(), "{path}: no field `{name}` in {topic}'s schema");
                if field.contains('[') {
                    node = &node["items"];
                }
            }
        } else {
            assert!(
                ["/joints/measured", "/joints/planned", "/joints/commanded"].contains(&topic)
                    && fields.starts_with("joints["),
                "{path}: not a topic the export writes"
            );
        }
    }
}
