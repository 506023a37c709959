//! Benchmarks of the physical layer, each next to a baseline run in the same process:
//! forward kinematics of both arms, the collision sweep (self + inter-arm + 16 objects), and
//! ruckig per call (our allocation-free shim vs the official `ruckig` crate), and sending a
//! plan: ruckig to the target with its samples checked and the brake after it (vs ruckig and
//! sampling alone, the unchecked path).
//!
//! ```text
//! cargo run --release -p dgv-rt-tests --bin bench-robot [-- --iterations 20000]
//! ```
//! These machines are shared VMs: read the medians and the ratios, not single maxima.

use dgv_core::clock::monotonic_ns;
use dgv_core::plan_check::{parameterize_checked, PathCheck};
use dgv_core::ruckig_shim::{Ruckig, RuckigInput};
use dgv_core::safety::{CollisionMargins, SafetyFilter};
use dgv_core::time_parameterization::{PlanStart, TimeParameterizer};
use dgv_ipc::{ActionIncrements, JointState};
use dgv_robot::collision::{CollisionModel, ObjectBox};
use dgv_robot::kinematics::Kinematics;
use dgv_rt_tests::{latency_header, LatencySummary};
use nalgebra::{Isometry3, Vector3};

const URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/robots/dual_panda.urdf");
const HOME: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

fn time<R>(iterations: usize, mut f: impl FnMut(usize) -> R) -> (LatencySummary, f64) {
    let mut samples = Vec::with_capacity(iterations);
    let mut checksum = 0.0;
    for k in 0..iterations {
        let t0 = monotonic_ns();
        let r = f(k);
        let t1 = monotonic_ns();
        samples.push(t1 - t0);
        checksum += std::hint::black_box(&r) as *const R as usize as f64 * 0.0;
    }
    (LatencySummary::of(&mut samples), checksum)
}

fn configuration(k: usize) -> [f64; 14] {
    core::array::from_fn(|j| HOME[j % 7] + 0.3 * ((k * 13 + j * 7) as f64 * 0.01).sin())
}

fn main() {
    let iterations = std::env::args()
        .skip_while(|a| a != "--iterations")
        .nth(1)
        .map_or(20_000, |v| v.parse().expect("--iterations N"));
    let robot = urdf_rs::read_file(URDF).expect("shipped URDF");
    let fk = Kinematics::from_urdf(&robot).expect("kinematics");
    let mut collision = CollisionModel::from_urdf(&robot, &fk, 64).expect("collision model");
    let mut frames = fk.frame_buffer();
    println!(
        "{iterations} iterations per row; {} FK frames, {} capsules, pairs (self, inter-arm) = {:?}",
        fk.frame_count(),
        collision.capsule_count(),
        collision.pair_counts()
    );
    println!("{}", latency_header());

    let (fk_summary, _) = time(iterations, |k| {
        fk.compute(&configuration(k), &mut frames);
        frames[frames.len() - 1].translation.x
    });
    println!("{}", fk_summary.row("FK, both arms (22 frames)"));

    let objects: Vec<ObjectBox> = (0..16)
        .map(|i| ObjectBox {
            pose: Isometry3::translation(-0.3 + 0.04 * i as f64, 0.2 * ((i % 5) as f64 - 2.0), 0.95),
            half_extents: Vector3::new(0.03, 0.03, 0.03),
            target: i == 0,
            held_by: None,
            carried: None,
        })
        .collect();
    let (sweep, _) = time(iterations, |k| {
        fk.compute(&configuration(k), &mut frames);
        collision.clearance(&frames, &objects).object_m
    });
    println!("{}", sweep.row("FK + collision sweep, 16 objects"));
    // FK + the self and inter-arm part of the sweep (no objects) of `model`.
    let sweep_without_objects = |model: &mut CollisionModel, frames: &mut Vec<Isometry3<f64>>| {
        time(iterations, |k| {
            fk.compute(&configuration(k), frames);
            model.clearance(frames, &[]).self_m
        })
        .0
    };
    let no_objects = sweep_without_objects(&mut collision, &mut frames);
    println!(
        "{}",
        no_objects.row("FK + collision sweep, self + inter-arm only")
    );
    // Baseline for the mount shapes (pedestal cylinder, controller box): the same robot with
    // its link capsules only.
    let mut capsules_only = robot.clone();
    for link in &mut capsules_only.links {
        link.collision
            .retain(|c| matches!(c.geometry, urdf_rs::Geometry::Capsule { .. }));
    }
    let mut bare = CollisionModel::from_urdf(&capsules_only, &fk, 64).expect("collision model");
    let bare_sweep = sweep_without_objects(&mut bare, &mut frames);
    println!(
        "{}",
        bare_sweep.row("  same, link capsules only (no mount shapes)")
    );
    println!(
        "  mount shapes / capsules only at p50: {:.2}",
        no_objects.p50_ns as f64 / bare_sweep.p50_ns as f64
    );

    // Baseline: parry's generic one-shot `query::distance` (dyn dispatch, fresh GJK state per
    // call) on the same capsule–box pairs the sweep checks.
    let capsules: Vec<parry3d_f64::shape::Capsule> = {
        fk.compute(&configuration(0), &mut frames);
        (0..collision.capsule_count())
            .map(|c| {
                let p = frames[collision.capsule_frame(c)].translation.vector;
                parry3d_f64::shape::Capsule::new(
                    parry3d_f64::math::Vector::new(p.x, p.y, p.z - 0.05),
                    parry3d_f64::math::Vector::new(p.x, p.y, p.z + 0.05),
                    0.06,
                )
            })
            .collect()
    };
    let cuboid = parry3d_f64::shape::Cuboid::new(parry3d_f64::math::Vector::new(0.03, 0.03, 0.03));
    let mut query = dgv_robot::collision::CapsuleBoxQuery::new();
    let pairs = capsules.len() * objects.len();
    let (ours_pairs, _) = time(iterations / 10, |_| {
        let mut m = f64::INFINITY;
        for c in &capsules {
            for o in &objects {
                let s = &c.segment;
                let a = nalgebra::Point3::new(s.a.x, s.a.y, s.a.z);
                let b = nalgebra::Point3::new(s.b.x, s.b.y, s.b.z);
                m = m.min(query.signed_distance_m((a, b), c.radius, o));
            }
        }
        m
    });
    let (generic_pairs, _) = time(iterations / 10, |_| {
        let mut m = f64::INFINITY;
        for c in &capsules {
            for o in &objects {
                let t = o.pose.translation.vector;
                let pose =
                    parry3d_f64::math::Pose::from_translation(parry3d_f64::math::Vector::new(t.x, t.y, t.z));
                m = m.min(
                    parry3d_f64::query::distance(&parry3d_f64::math::Pose::IDENTITY, c, &pose, &cuboid)
                        .map_or(f64::NAN, |d| d.distance),
                );
            }
        }
        m
    });
    println!(
        "{}",
        ours_pairs.row(&format!("{pairs} capsule-box pairs, persistent GJK/EPA"))
    );
    println!(
        "{}",
        generic_pairs.row(&format!("{pairs} capsule-box pairs, parry::query::distance"))
    );

    // ruckig: 7 and 14 DoF, shim vs crate on the same problems.
    let problem = |k: usize, n: usize| -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let p: Vec<f64> = (0..n).map(|i| ((k * 7 + i) as f64 * 0.37).sin()).collect();
        let v: Vec<f64> = (0..n).map(|i| 0.5 * ((k + i) as f64 * 0.11).cos()).collect();
        let t: Vec<f64> = (0..n).map(|i| ((k * 3 + i) as f64 * 0.21).cos()).collect();
        (p, v, t)
    };
    let mut shim7 = Ruckig::<7>::new(0.001);
    let mut shim14 = Ruckig::<14>::new(0.001);
    let mut input7 = RuckigInput::<7>::at_rest(&[0.0; 7], &[2.175; 7], &[10.0; 7], &[5000.0; 7]);
    let mut input14 = RuckigInput::<14>::at_rest(&[0.0; 14], &[2.175; 14], &[10.0; 14], &[5000.0; 14]);
    let problems7: Vec<_> = (0..iterations).map(|k| problem(k, 7)).collect();
    let problems14: Vec<_> = (0..iterations).map(|k| problem(k, 14)).collect();
    let (s7, _) = time(iterations, |k| {
        let (p, v, t) = &problems7[k];
        input7.current_position.copy_from_slice(p);
        input7.current_velocity.copy_from_slice(v);
        input7.target_position.copy_from_slice(t);
        shim7.calculate(&input7).1
    });
    let (s14, _) = time(iterations, |k| {
        let (p, v, t) = &problems14[k];
        input14.current_position.copy_from_slice(p);
        input14.current_velocity.copy_from_slice(v);
        input14.target_position.copy_from_slice(t);
        shim14.calculate(&input14).1
    });
    let crate_run = |n: usize, problems: &[(Vec<f64>, Vec<f64>, Vec<f64>)]| {
        let mut otg = ruckig::Ruckig::new_direct(n, 0.001);
        let mut traj = ruckig::Trajectory::new_direct(n);
        let mut input = ruckig::InputParameter::new(n);
        input.max_velocity = vec![2.175; n];
        input.max_acceleration = vec![10.0; n];
        input.max_jerk = vec![5000.0; n];
        time(problems.len(), |k| {
            let (p, v, t) = &problems[k];
            input.current_position.clone_from(p);
            input.current_velocity.clone_from(v);
            input.target_position.clone_from(t);
            otg.calculate(&mut input, &mut traj);
            traj.get_duration()
        })
        .0
    };
    let c7 = crate_run(7, &problems7);
    let c14 = crate_run(14, &problems14);
    println!("{}", s7.row("ruckig calculate, 7 DoF, dgv shim"));
    println!("{}", c7.row("ruckig calculate, 7 DoF, ruckig crate"));
    println!("{}", s14.row("ruckig calculate, 14 DoF, dgv shim"));
    println!("{}", c14.row("ruckig calculate, 14 DoF, ruckig crate"));

    // Sending a plan at dgvd's defaults: 100 samples of 1 ms, 2 periods of 50 ms.
    let limits = dgv_robot::robot::JointLimits::from_urdf(&robot).expect("limits");
    let (sample_s, period_s, samples) = (0.001, 0.05, 100);
    let mut timing = TimeParameterizer::new(limits.clone(), sample_s, samples);
    let mut check = PathCheck::new(&limits, samples, sample_s);
    let mut filter = SafetyFilter::new(
        limits,
        CollisionMargins {
            self_m: 0.005,
            inter_arm_m: 0.02,
            object_m: 0.02,
        },
        fk.clone(),
        {
            // As dgvd sizes it: exact within the operating distance (0.25 m) + 0.05 m.
            let mut model = CollisionModel::from_urdf(&robot, &fk, 64).expect("collision model");
            model.set_exact_within_m(0.30);
            model
        },
        8,
    );
    let mut message = ActionIncrements::zeroed();
    let plan_inputs = |k: usize| {
        let mut state = JointState::zeroed();
        state.position_rad = configuration(k);
        state.velocity_rad_s = core::array::from_fn(|j| 0.3 * ((k + j) as f64 * 0.11).cos());
        let chunk: Vec<[f64; 14]> = (0..2)
            .map(|s| core::array::from_fn(|j| 0.01 * (s + 1) as f64 * ((k * 3 + j) as f64 * 0.21).cos()))
            .collect();
        (state, chunk)
    };
    let problems: Vec<_> = (0..iterations / 10).map(plan_inputs).collect();
    let (unchecked, _) = time(problems.len(), |k| {
        let (state, chunk) = &problems[k];
        let steps = filter
            .filter(&state.position_rad, chunk, period_s, &objects)
            .steps;
        let target = filter.target(steps.max(1) - 1);
        timing
            .to_target(state, &target, 2.0 * period_s, &mut message)
            .map_or(0.0, |d| d)
    });
    let mut sent = 0;
    let (checked, _) = time(problems.len(), |k| {
        let (state, chunk) = &problems[k];
        filter.filter(&state.position_rad, chunk, period_s, &objects);
        let mut dropped = [0; 8];
        let r = parameterize_checked(
            &mut filter,
            &mut timing,
            &mut check,
            &PlanStart::measured(state),
            2,
            period_s,
            &objects,
            &mut message,
            &mut dropped,
        );
        sent += r.is_ok() as usize;
        r.map_or(0, |m| m)
    });
    println!(
        "{}",
        unchecked.row("filter + ruckig to target, samples unchecked")
    );
    println!("{}", checked.row("filter + ruckig + samples and brake checked"));
    println!("  ({sent} of {} plans sent after the check)", problems.len());

    let ratio = |a: &LatencySummary, b: &LatencySummary| a.p50_ns as f64 / b.p50_ns.max(1) as f64;
    println!();
    println!("median ratios: persistent GJK / parry::query::distance = {:.2}; shim / crate: 7 DoF {:.2}, 14 DoF {:.2}; checked / unchecked plan {:.2}", ratio(&ours_pairs, &generic_pairs), ratio(&s7, &c7), ratio(&s14, &c14), ratio(&checked, &unchecked));
}
