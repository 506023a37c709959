//! The real-time loop allocates nothing after start-up: counted, not argued.

use dgv_core::clock::{monotonic_ns, Wakeup};
use dgv_core::config::Config;
use dgv_core::inputs::{InputLimits, InputTracker};
use dgv_core::pipeline::{CycleContext, Pipeline};
use dgv_ipc::{
    open_publisher, ActionIncrements, ActionProposal, Arms, JointState, PerceptionPriors, ServiceNames,
    TaskCommand, TaskCommandKind,
};
use dgv_robot::robot::JointLimits;
use dgv_rt_tests::{count_allocations, CountingAllocator};
use dgvd::rt_pool::{self, RtPoolAllocator};
use dgvd::runtime::Daemon;
use iceoryx2::prelude::*;

// The pool allocator dgvd installs, over the counting allocator: what reaches the counter is
// what reaches the system allocator. Threads that do not opt in go straight through.
#[global_allocator]
static ALLOCATOR: RtPoolAllocator<CountingAllocator> = RtPoolAllocator::new(CountingAllocator);

const CYCLES: u64 = 10_000;
const OBJECTS: usize = 16;
const PERIOD_NS: u64 = 50_000_000;

fn joint_state(k: u64, t_ns: u64) -> JointState {
    let mut s = JointState::zeroed();
    s.sequence = k;
    s.timestamp_ns = t_ns;
    for j in 0..14 {
        s.position_rad[j] =
            [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785][j % 7] + 0.01 * ((k + j as u64) as f64 * 0.1).sin();
    }
    s.gripper_width_m = [0.04, 0.04];
    s.arm_valid = [1, 1];
    s
}

/// 16 objects; every 50th message the target jumps 10 cm (a perturbation) and every 200th an
/// object vanishes or reappears.
fn priors(k: u64, t_ns: u64) -> PerceptionPriors {
    let mut p = PerceptionPriors::zeroed();
    p.sequence = k;
    p.timestamp_ns = t_ns;
    p.object_count = if (k / 200).is_multiple_of(2) {
        OBJECTS as u32
    } else {
        OBJECTS as u32 - 1
    };
    for (i, o) in p.objects[..OBJECTS].iter_mut().enumerate() {
        o.id = i as u32 + 1;
        let jump = if i == 0 && !(k / 50).is_multiple_of(2) {
            0.1
        } else {
            0.0
        };
        o.pose = [0.1 * i as f64 + jump, 0.0, 0.85, 0.0, 0.0, 0.0, 1.0];
        o.box_m = [-0.02, -0.02, -0.02, 0.02, 0.02, 0.02];
        o.alignment = if i == 0 { 0.9 } else { 0.1 };
        o.confidence = 0.9;
        o.target = (i == 0) as u8;
        // Two graspable objects: the grasp-offset features search them every cycle.
        o.affordance[0] = if i < 2 { 0.9 } else { 0.2 };
    }
    p
}

fn task(k: u64, t_ns: u64) -> TaskCommand {
    let kind = if !k.is_multiple_of(2) {
        TaskCommandKind::Start
    } else {
        TaskCommandKind::Hold
    };
    let mut c = TaskCommand::new(kind, Arms::BOTH, k, k, t_ns);
    c.set_instruction("lift the pot with both arms");
    c
}

#[test]
fn the_daemon_cycle_allocates_nothing_over_10000_cycles_with_16_objects_and_perturbations() {
    let config = Config::embedded_default().unwrap();
    let limits = JointLimits::from_urdf_file(&config.robot.urdf).unwrap();
    let mut inputs = InputTracker::new(InputLimits::new(&config, limits.clone()));
    let mut pipeline = Pipeline::new(
        &config,
        dgv_robot::robot::RobotModel::load(&config.robot.urdf, 32).unwrap(),
        None,
    );
    let mut out = Box::new(ActionIncrements::zeroed());
    // Messages are built outside the counted region, as they arrive in shared memory.
    let t0 = 10 * PERIOD_NS;
    let messages: Vec<_> = (1..=CYCLES)
        .map(|k| {
            let t = t0 + k * PERIOD_NS;
            (joint_state(k, t), priors(k, t), task(k / 100 + 1, t))
        })
        .collect();

    let mut reasons_seen = [false; 16];
    let (_, count) = count_allocations(|| {
        for (k, (js, pr, tc)) in messages.iter().enumerate() {
            let now = js.timestamp_ns + 1_000;
            let _ = inputs.offer_joint_state(js, now);
            if k % 2 == 0 {
                let _ = inputs.offer_priors(pr, now);
            }
            if k % 100 == 0 {
                let _ = inputs.offer_task_command(tc, now);
            }
            // Every 1000th cycle the joint state goes stale: the brake path runs too.
            let now = if k % 1000 == 999 {
                now + 200 * 1_000_000
            } else {
                now
            };
            let report = pipeline.plan(
                &CycleContext {
                    cycle_sequence: k as u64 + 1,
                    t0_ns: now,
                    now_ns: now,
                },
                &inputs,
                &mut out,
            );
            reasons_seen[report.reason as usize] = true;
        }
    });
    assert_eq!(
        count.allocations, 0,
        "daemon code allocated {count:?} over {CYCLES} cycles"
    );
    assert_eq!(inputs.joint_states_received_total, CYCLES);
    assert!(
        reasons_seen.iter().filter(|&&r| r).count() >= 3,
        "several planner paths ran"
    );
}

#[test]
fn forward_kinematics_of_both_arms_allocates_nothing() {
    let config = Config::embedded_default().unwrap();
    let robot = urdf_rs::read_file(&config.robot.urdf).unwrap();
    let fk = dgv_robot::kinematics::Kinematics::from_urdf(&robot).unwrap();
    let mut frames = fk.frame_buffer();
    let states: Vec<_> = (1..=CYCLES).map(|k| joint_state(k, 0).position_rad).collect();
    let (checksum, count) = count_allocations(|| {
        let mut checksum = 0.0;
        for q in &states {
            fk.compute(q, &mut frames);
            checksum += dgv_robot::kinematics::pose_xyz_rpy(&frames[frames.len() - 1])[0];
        }
        checksum
    });
    assert_eq!(count.allocations, 0, "{count:?}");
    assert!(checksum.is_finite());
}

#[test]
fn collision_distances_with_16_objects_allocate_nothing() {
    use dgv_robot::collision::{CollisionModel, ObjectBox};
    let config = Config::embedded_default().unwrap();
    let robot = urdf_rs::read_file(&config.robot.urdf).unwrap();
    let fk = dgv_robot::kinematics::Kinematics::from_urdf(&robot).unwrap();
    let mut model = CollisionModel::from_urdf(&robot, &fk, 64).unwrap();
    let mut frames = fk.frame_buffer();
    // Objects sweep through the workspace, so separated, touching and penetrating pairs occur.
    let scenes: Vec<(JointState, Vec<ObjectBox>)> = (1..=1000u64)
        .map(|k| {
            let p = priors(k, 0);
            let mut boxes: Vec<_> = p.objects().iter().map(ObjectBox::from_prior).collect();
            for (i, b) in boxes.iter_mut().enumerate() {
                b.pose.translation.vector.y = -0.6 + 1.2 * ((k as f64 * 0.01 + i as f64 * 0.1) % 1.0);
                b.pose.translation.vector.z = 1.0 + 0.3 * ((k + i as u64) as f64 * 0.05).sin();
            }
            (joint_state(k, 0), boxes)
        })
        .collect();
    let (penetrating, count) = count_allocations(|| {
        let mut penetrating = 0;
        for _ in 0..10 {
            for (state, boxes) in &scenes {
                fk.compute(&state.position_rad, &mut frames);
                let c = model.clearance(&frames, boxes);
                penetrating += (c.object_m < 0.0) as u32;
            }
        }
        penetrating
    });
    assert_eq!(count.allocations, 0, "{count:?}");
    assert!(penetrating > 0, "the sweep exercised penetrating (EPA) queries");
}

#[test]
fn the_safety_filter_allocates_nothing() {
    use dgv_core::safety::{CollisionMargins, SafetyFilter};
    use dgv_robot::collision::{CollisionModel, ObjectBox};
    let config = Config::embedded_default().unwrap();
    let robot = urdf_rs::read_file(&config.robot.urdf).unwrap();
    let fk = dgv_robot::kinematics::Kinematics::from_urdf(&robot).unwrap();
    let collision = CollisionModel::from_urdf(&robot, &fk, 64).unwrap();
    let limits = JointLimits::from_urdf(&robot).unwrap();
    let mut filter = SafetyFilter::new(limits, CollisionMargins::uniform(0.02), fk, collision, 16);
    let cases: Vec<_> = (1..=500u64)
        .map(|k| {
            let boxes: Vec<_> = priors(k, 0).objects().iter().map(ObjectBox::from_prior).collect();
            let chunk: Vec<[f64; 14]> = (0..8)
                .map(|s| core::array::from_fn(|j| 0.02 * ((k + s + j as u64) as f64).sin()))
                .collect();
            (joint_state(k, 0).position_rad, chunk, boxes)
        })
        .collect();
    let (interventions, count) = count_allocations(|| {
        let mut interventions = 0;
        for (start, chunk, boxes) in &cases {
            interventions += filter.filter(start, chunk, 0.05, boxes).intervened() as u32;
        }
        interventions
    });
    assert_eq!(count.allocations, 0, "{count:?}");
    assert!(interventions > 0, "some chunks were corrected");
}

fn assert_inference_allocates_nothing(architecture: dgv_core::dgv::model::Architecture) {
    use dgv_core::dgv::graph::GraphSettings;
    use dgv_core::dgv::model::{ModelSpec, ModelWeights};
    use dgv_core::dgv::DgvPlanner;
    let config = Config::embedded_default().unwrap();
    let robot = dgv_robot::robot::RobotModel::load(&config.robot.urdf, 32).unwrap();
    let spec = ModelSpec {
        architecture,
        hidden: 32,
        layers: 2,
        window: 8,
        modes: 5,
        horizon: 8,
        decoder_hidden: 64,
        temporal: true,
        local_update: true,
        joint_object_edges: true,
        joint_velocity: true,
        grasp_offset: true,
        hand_geometry: true,
        bernoulli_gripper: true,
        readout_layers: 2,
        object_slots: true,
    };
    let settings = GraphSettings {
        perturbation_threshold: 0.05,
        operating_distance_m: 0.25,
        local_update: true,
        joint_object_edges: true,
        joint_velocity: true,
        grasp_offset: true,
        rebuild_period: 10,
    };
    let mut planner = DgvPlanner::new(ModelWeights::random(spec, 5), 8, 32, settings, robot);
    let inputs: Vec<_> = (1..=CYCLES).map(|k| (joint_state(k, 0), priors(k, 0))).collect();
    planner.tick(&inputs[0].0, Some(&inputs[0].1), true);
    let (perturbed, count) = count_allocations(|| {
        let mut perturbed = 0;
        for (state, p) in &inputs {
            let chunk = planner.tick(state, Some(p), true);
            assert!(chunk.actions[0].is_finite());
            perturbed += planner.window().step(0).perturbed_count();
        }
        perturbed
    });
    assert_eq!(count.allocations, 0, "{architecture:?}: {count:?}");
    assert!(perturbed >= 100, "perturbations happened: {perturbed}");
}

#[test]
fn dgv_inference_allocates_nothing_over_10000_ticks_with_16_objects_w8_and_perturbations() {
    assert_inference_allocates_nothing(dgv_core::dgv::model::Architecture::Dgv);
}

#[test]
fn mlp_bc_inference_allocates_nothing_over_10000_ticks() {
    assert_inference_allocates_nothing(dgv_core::dgv::model::Architecture::MlpBc);
}

#[test]
fn the_planning_pipeline_with_a_model_allocates_nothing_over_10000_cycles() {
    assert_model_pipeline_allocates_nothing("");
}

#[test]
fn the_planning_pipeline_with_temporal_ensembling_allocates_nothing_over_10000_cycles() {
    assert_model_pipeline_allocates_nothing("ensemble_chunks = 8\nensemble_decay = 0.3\n");
}

/// 10,000 planning cycles of a random model (horizon 8), `model_keys` added to `[model]`.
fn assert_model_pipeline_allocates_nothing(model_keys: &str) {
    use dgv_core::dgv::model::{Architecture, ModelSpec};
    let spec = ModelSpec {
        architecture: Architecture::Dgv,
        hidden: 32,
        layers: 2,
        window: 8,
        modes: 5,
        horizon: 8,
        decoder_hidden: 64,
        temporal: true,
        local_update: true,
        joint_object_edges: true,
        joint_velocity: true,
        grasp_offset: false,
        hand_geometry: false,
        bernoulli_gripper: false,
        readout_layers: 0,
        object_slots: false,
    };
    // Each test its own file: they run in parallel.
    let tag = if model_keys.is_empty() {
        "alloc"
    } else {
        "alloc-ensemble"
    };
    let path = dgv_rt_tests::random_model_file(spec, 9, 0.01, tag);
    let config = Config::from_toml_str(
        &format!("[model]\npath = \"{}\"\n{model_keys}", path.display()),
        None,
    )
    .unwrap();
    let (mut pipeline, limits) = dgv_core::startup::build_pipeline(&config).unwrap();
    let mut inputs = InputTracker::new(InputLimits::new(&config, limits));
    let mut out = Box::new(ActionIncrements::zeroed());
    let t0 = 10 * PERIOD_NS;
    let messages: Vec<_> = (1..=CYCLES)
        .map(|k| (joint_state(k, t0 + k * PERIOD_NS), priors(k, t0 + k * PERIOD_NS)))
        .collect();
    inputs.offer_task_command(&task(1, 0), 0).unwrap();
    let (planned, count) = count_allocations(|| {
        let mut planned = 0;
        for (k, (js, pr)) in messages.iter().enumerate() {
            let now = js.timestamp_ns + 1_000;
            let _ = inputs.offer_joint_state(js, now);
            let _ = inputs.offer_priors(pr, now);
            let r = pipeline.plan(
                &CycleContext {
                    cycle_sequence: k as u64 + 1,
                    t0_ns: now,
                    now_ns: now,
                },
                &inputs,
                &mut out,
            );
            planned += (r.status == dgv_ipc::PlannerStatus::Planning) as u32;
        }
        planned
    });
    assert_eq!(count.allocations, 0, "{count:?}");
    assert!(planned as u64 > CYCLES / 2, "the planning path ran: {planned}");
}

#[test]
fn the_proposal_path_allocates_nothing_over_10000_cycles() {
    let config = Config::from_toml_str("[planner]\nsource = \"proposal\"\n", None).unwrap();
    let (mut pipeline, limits) = dgv_core::startup::build_pipeline(&config).unwrap();
    let mut inputs = InputTracker::new(InputLimits::new(&config, limits));
    let mut out = Box::new(ActionIncrements::zeroed());
    let t0 = 10 * PERIOD_NS;
    let messages: Vec<_> = (1..=CYCLES)
        .map(|k| {
            let t = t0 + k * PERIOD_NS;
            // The driver tracks the joint state's own position as its commanded point; every
            // 100th cycle the policy's proposal refers to a joint state dgvd has not received.
            let mut js = joint_state(k, t);
            js.commanded_position_rad = js.position_rad;
            js.commanded_valid = [1, 1];
            let mut p = ActionProposal::zeroed();
            p.sequence = k;
            p.timestamp_ns = t;
            p.joint_state_sequence = if k % 100 == 0 { k + 1_000_000 } else { k };
            p.step_period_ns = PERIOD_NS;
            p.horizon = 16;
            p.gripper_command = [0.5, 0.5];
            for (i, step) in p.position_increment_rad[..16].iter_mut().enumerate() {
                step[(k as usize + i) % 14] = 0.004;
            }
            (js, priors(k, t), p)
        })
        .collect();
    inputs.offer_task_command(&task(1, 0), 0).unwrap();
    let (planned, count) = count_allocations(|| {
        let mut planned = 0;
        for (k, (js, pr, p)) in messages.iter().enumerate() {
            let now = js.timestamp_ns + 1_000;
            let _ = inputs.offer_proposal(p, now);
            let _ = inputs.offer_joint_state(js, now);
            let _ = inputs.offer_priors(pr, now);
            let r = pipeline.plan(
                &CycleContext {
                    cycle_sequence: k as u64 + 1,
                    t0_ns: now,
                    now_ns: now,
                },
                &inputs,
                &mut out,
            );
            planned += (r.status == dgv_ipc::PlannerStatus::Planning) as u32;
        }
        planned
    });
    assert_eq!(count.allocations, 0, "{count:?}");
    assert!(planned as u64 > CYCLES / 2, "the proposal path ran: {planned}");
}

/// A real `Daemon` in its own namespace with live publishers of every input: runs the
/// start-up cycle (0) and then `CYCLES` cycles, each counted with the counting allocator and
/// handed to `cycle` with its index. With `pool`, this thread allocates from the real-time
/// pool during the cycles (not during the set-up), as dgvd's loop thread does. Returns the
/// daemon and the pool's counters right after the last cycle (the publishers still alive).
fn run_whole_cycles(
    name: &str,
    pool: bool,
    mut cycle: impl FnMut(u64, dgv_rt_tests::AllocationCount),
) -> (Daemon, rt_pool::PoolStats) {
    let namespace = format!("rt{}_{name}", std::process::id());
    let config = Config::from_toml_str(
        &format!("[daemon]\nnamespace = \"{namespace}\"\n[realtime]\nlock_memory = false\npriority = 0\n"),
        None,
    )
    .unwrap();
    let mut daemon = Daemon::new(&config).unwrap();
    let names = ServiceNames::new(&namespace).unwrap();
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let joint_pub = open_publisher::<_, JointState>(&node, &names.joint_state).unwrap();
    let priors_pub = open_publisher::<_, PerceptionPriors>(&node, &names.perception_priors).unwrap();
    let task_pub = open_publisher::<_, TaskCommand>(&node, &names.task_command).unwrap();
    task_pub.send_copy(task(1, monotonic_ns())).unwrap();
    rt_pool::use_pool_on_this_thread(pool);
    for k in 0..=CYCLES {
        let now = monotonic_ns();
        joint_pub.send_copy(joint_state(k + 1, now)).unwrap();
        if k % 2 == 0 {
            priors_pub.send_copy(priors(k, now)).unwrap();
        }
        let wake = Wakeup {
            scheduled_ns: now,
            actual_ns: now,
            slept_fully: true,
        };
        let ((), count) = count_allocations(|| daemon.run_cycle(wake));
        cycle(k, count);
    }
    let stats = rt_pool::stats();
    rt_pool::use_pool_on_this_thread(false);
    (daemon, stats)
}

#[test]
fn the_whole_cycle_with_iceoryx2_allocates_only_iceoryx2s_48_byte_loan_bookkeeping() {
    assert_eq!(rt_pool::stats().served, 0, "the pool is off on this thread");
    // Cycle 0 is start-up: iceoryx2 sets up the connections to the peers that exist now (about
    // 110 allocations, 5.6 KB). A peer that connects later costs the same once, in the loop.
    let mut total = dgv_rt_tests::AllocationCount::default();
    let (daemon, _) = run_whole_cycles("alloc", false, |k, count| {
        if k == 0 {
            println!("start-up cycle incl. iceoryx2 connection set-up: {count:?}");
            return;
        }
        if count.allocations != 2 && std::env::var_os("DGV_DEBUG_ALLOC").is_some() {
            eprintln!("cycle {k}: {count:?}");
        }
        total.allocations += count.allocations;
        total.bytes += count.bytes;
    });
    println!(
        "whole cycle incl. iceoryx2: {} allocations / {} bytes over {CYCLES} cycles ({:.2} per cycle, 2 loans per cycle)",
        total.allocations,
        total.bytes,
        total.allocations as f64 / CYCLES as f64
    );
    assert_eq!(daemon.inputs().joint_states_received_total, CYCLES + 1);
    assert_eq!(daemon.publish_failures(), 0);
    // docs/dependency-facts.md: iceoryx2 0.10 `loan_uninit` makes one 48-byte allocation per loan; the cycle
    // loans twice (increments, diagnostics). Anything beyond that would be ours.
    assert!(total.allocations <= 2 * CYCLES, "{total:?}");
    assert_eq!(total.bytes, 48 * total.allocations, "{total:?}");
}

#[test]
fn with_the_rt_pool_the_whole_cycle_makes_no_system_allocation_and_the_pool_never_grows() {
    let mut system = dgv_rt_tests::AllocationCount::default();
    let mut after_warm_up = rt_pool::PoolStats::default();
    let before = rt_pool::stats();
    // As dgvd's loop thread does: every allocation of this thread goes to the pool.
    let (daemon, end) = run_whole_cycles("pool", true, |k, count| {
        if k == 0 {
            // Start-up (iceoryx2's connection set-up) also lands in the pool.
            after_warm_up = rt_pool::stats();
            return;
        }
        system.allocations += count.allocations;
        system.bytes += count.bytes;
    });
    println!(
        "rt pool over {CYCLES} cycles: {} allocations served from the pool (the loop's 2 loans per cycle, \
         and the test's own publishers' 1.5), system allocator calls in the loop {}, \
         pool in use {} B after start-up and {} B at the end, high-water {} B, fallbacks {}",
        end.served - after_warm_up.served,
        system.allocations,
        after_warm_up.in_use_bytes,
        end.in_use_bytes,
        end.high_water_bytes,
        end.fallbacks
    );
    assert_eq!(
        system.allocations, 0,
        "system allocator calls in the loop: {system:?}"
    );
    assert!(
        end.served - after_warm_up.served >= 2 * CYCLES,
        "the loans went through the pool: {end:?}"
    );
    assert_eq!(
        end.in_use_bytes, after_warm_up.in_use_bytes,
        "the pool does not grow: {end:?}"
    );
    assert_eq!(
        end.fallbacks, before.fallbacks,
        "no allocation fell back: {end:?}"
    );
    assert!(
        end.high_water_bytes <= after_warm_up.high_water_bytes + 2 * 48,
        "{end:?} vs {after_warm_up:?}"
    );
    assert_eq!(daemon.publish_failures(), 0);
}
