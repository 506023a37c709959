//! `dgv check-recording`: Safety invariants over recordings.

use dgv_tools::recording;

use super::Error;

use std::collections::BTreeMap;
use std::path::PathBuf;

use dgv_daemon::config::Config;
use dgv_daemon::robot::RobotModel;
use dgv_ipc::{ActionIncrements, JointState, PerceptionPriors, StatusReason, Topic};

/// The arguments of `dgv check-recording`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// .mcap files.
    pub files: Vec<PathBuf>,
    /// Config whose robot model (URDF) is checked against; the embedded default if absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

pub fn exec(args: &Args) -> Result<(), Error> {
    check_recordings(&args.files, args.config.as_deref())
}

#[derive(Default, Debug)]
struct Violations {
    limits: dgv_daemon::invariants::LimitViolations,
    configurations: u64,
    /// Entered a collision, or deepened one the measured start configuration already had.
    collision: u64,
    /// In contact, but no deeper than the measured configuration the message starts from.
    contact_at_start: u64,
    within_margin: u64,
}

/// How much closer than its measured start a published configuration in contact may be
/// before it counts as deepening the contact (m): ruckig's path between the safety filter's
/// targets differs from them by less than this.
const DEEPENING_TOLERANCE_M: f64 = 1e-3;

/// Names of the clearance kinds, in the order [`clearances`] gives them.
const CLEARANCE_KINDS: [&str; 3] = ["self", "inter-arm", "object"];

/// The clearance kinds of `c` as `(name, signed distance m)`.
fn clearances(c: &dgv_daemon::collision::Clearance) -> [(&'static str, f64); 3] {
    let [s, i, o] = CLEARANCE_KINDS;
    [(s, c.self_m), (i, c.inter_arm_m), (o, c.object_m)]
}

/// The (link, other) names of `c`'s closest pair of `kind` (a name from [`clearances`]),
/// with object ids from the priors.
fn pair_names(
    c: &dgv_daemon::collision::Clearance,
    kind: &str,
    link: &dyn Fn(usize) -> String,
    object_ids: &[u32],
) -> (String, String) {
    match kind {
        "self" => (link(c.self_pair.0), link(c.self_pair.1)),
        "inter-arm" => (link(c.inter_arm_pair.0), link(c.inter_arm_pair.1)),
        _ => {
            let (capsule, o) = c.object_pair;
            let object = object_ids.get(o).map_or("?".into(), |id| format!("object {id}"));
            (link(capsule), object)
        }
    }
}

/// The pairs of `c` closer than `within_m`, as (kind, link, other): the candidates for why
/// the safety filter refused a plan starting there.
fn pairs_within(
    c: &dgv_daemon::collision::Clearance,
    within_m: f64,
    link: &dyn Fn(usize) -> String,
    object_ids: &[u32],
) -> Vec<(&'static str, String, String)> {
    clearances(c)
        .into_iter()
        .filter(|(_, d)| *d < within_m)
        .map(|(kind, _)| {
            let (a, b) = pair_names(c, kind, link, object_ids);
            (kind, a, b)
        })
        .collect()
}

fn check_recordings(files: &[PathBuf], config: Option<&std::path::Path>) -> Result<(), Error> {
    use dgv_daemon::collision::ObjectBox;
    use dgv_daemon::invariants::check_increments;
    let config = match config {
        Some(c) => Config::from_file(c)?,
        None => Config::embedded_default()?,
    };
    let mut robot = RobotModel::load(&config.robot.urdf, dgv_ipc::limits::MAX_OBJECTS)?;
    let l = robot.limits.clone();
    let mut frames = robot.kinematics.frame_buffer();
    let mut v = Violations::default();
    let mut details = 0;
    let margins = dgv_daemon::safety::CollisionMargins::from_config(&config.safety);
    let margin_of = |kind: &str| match kind {
        "self" => margins.self_m,
        "inter-arm" => margins.inter_arm_m,
        _ => margins.object_m,
    };
    // Safety holds by the closest pair at the measured start: (kind, link, other) → count.
    let mut holds: BTreeMap<(&'static str, String, String), u64> = BTreeMap::new();
    let mut safety_holds = 0u64;
    // Closest approach of the measured joint states, per kind: (m, pair).
    let mut measured: [(f64, String); 3] = core::array::from_fn(|_| (f64::INFINITY, String::new()));
    // Names of the collision parts: a capsule by its link (the fingers as "<link> fingers"), a
    // fixed shape as "<link> <name>" (its URDF collision name, else "fixed <k>").
    let capsule_count = robot.collision.capsule_count();
    let capsule_links: Vec<String> = (0..robot.collision.part_count())
        .map(|c| {
            let link = &robot.kinematics.frame_names()[robot.collision.part_frame(c)];
            match (c.checked_sub(capsule_count), robot.collision.part_name(c)) {
                (_, Some(name)) => format!("{link} {name}"),
                (Some(k), None) => format!("{link} fixed {k}"),
                (None, None) => link.clone(),
            }
        })
        .collect();
    let capsule_link = |c: usize| capsule_links[c].clone();
    for file in files {
        let rec = recording::Recording::open_reporting(file)?;
        // The priors each message was planned with (by sequence number), as the pipeline
        // saw them: every object, targets included (the collision model lets the hand touch
        // those).
        let mut priors: std::collections::VecDeque<(u64, Vec<ObjectBox>, Vec<u32>)> = Default::default();
        // The newest joint states by sequence: a message planned from the driver's commanded
        // point is judged, as dgvd's filter judges it, against the arms' measured state.
        let mut states: std::collections::VecDeque<(u64, [f64; dgv_ipc::limits::JOINT_COUNT])> =
            Default::default();
        for m in &rec.messages {
            match m.topic {
                Topic::PerceptionPriors => {
                    let p: PerceptionPriors = m.decode().ok_or("bad priors")?;
                    if priors.len() == 64 {
                        priors.pop_front();
                    }
                    priors.push_back((
                        p.sequence,
                        p.objects().iter().map(ObjectBox::from_prior).collect(),
                        p.objects().iter().map(|o| o.id).collect(),
                    ));
                }
                Topic::JointState => {
                    let js: JointState = m.decode().ok_or("bad joint state")?;
                    if states.len() == 256 {
                        states.pop_front();
                    }
                    states.push_back((js.sequence, js.position_rad));
                    let (boxes, ids) = priors
                        .back()
                        .map_or((&[][..], &[][..]), |(_, b, i)| (&b[..], &i[..]));
                    robot.kinematics.compute(&js.position_rad, &mut frames);
                    let c = robot.collision.clearance(&frames, boxes);
                    for (slot, (kind, d)) in measured.iter_mut().zip(clearances(&c)) {
                        if d < slot.0 {
                            let (a, b) = pair_names(&c, kind, &capsule_link, ids);
                            *slot = (d, format!("{a} – {b}"));
                        }
                    }
                }
                Topic::ActionIncrements => {
                    let a: ActionIncrements = m.decode().ok_or("bad increments")?;
                    let n = (a.sample_count as usize).min(a.position_increment_rad.len());
                    let mut end = [0.0; dgv_ipc::limits::JOINT_COUNT];
                    let lv = check_increments(&a, &l, &mut end);
                    if lv.total() > 0 && details < 10 {
                        details += 1;
                        eprintln!(
                            "{}: cycle {} (status {}, reason {}): {lv:?}",
                            file.display(),
                            a.cycle_sequence,
                            a.status,
                            a.reason
                        );
                        if let Some((k, j)) = lv.first_position {
                            let q_j = a.start_position_rad[j]
                                + a.position_increment_rad[..=k]
                                    .iter()
                                    .map(|inc| inc[j])
                                    .sum::<f64>();
                            eprintln!(
                                "  first beyond its range: sample {k}, joint {j} at {q_j:.5} rad, range {:.5}..{:.5}, velocity {:.4} rad/s (start {:.5} rad)",
                                l.position_min_rad[j], l.position_max_rad[j], a.velocity_rad_s[k][j], a.start_position_rad[j]
                            );
                        }
                    }
                    v.limits.add(&lv);
                    if n == 0 {
                        continue;
                    }
                    let (no_objects, no_ids) = (Vec::new(), Vec::new());
                    let (boxes, ids) = priors
                        .iter()
                        .rev()
                        .find(|(s, _, _)| *s <= a.priors_sequence)
                        .map_or((&no_objects, &no_ids), |(_, b, i)| (b, i));
                    let measured_start = states
                        .iter()
                        .rev()
                        .find(|(sequence, _)| *sequence == a.joint_state_sequence)
                        .map_or(a.start_position_rad, |(_, q)| *q);
                    robot.kinematics.compute(&measured_start, &mut frames);
                    // Held objects move with their hands through the message, as in dgvd.
                    let mut boxes = boxes.clone();
                    robot.collision.carry(&frames, &mut boxes);
                    let at_start = robot.collision.clearance(&frames, &boxes);
                    if a.reason == StatusReason::SafetyHold as u32 {
                        let near = 2.0 * margins.largest_m();
                        for key in pairs_within(&at_start, near, &capsule_link, ids) {
                            *holds.entry(key).or_default() += 1;
                        }
                        safety_holds += 1;
                    }
                    let start = clearances(&at_start);
                    // Every 10th sample and the end of the message's motion.
                    let mut q = a.start_position_rad;
                    for k in 0..n {
                        for (qj, dq) in q.iter_mut().zip(&a.position_increment_rad[k]) {
                            *qj += dq;
                        }
                        if k % 10 != 9 && k + 1 != n {
                            continue;
                        }
                        v.configurations += 1;
                        robot.kinematics.compute(&q, &mut frames);
                        let now = clearances(&robot.collision.clearance(&frames, &boxes));
                        let (mut in_contact, mut deepened) = (false, false);
                        for ((kind, d), (_, d_start)) in now.iter().zip(&start) {
                            if *d < 0.0 {
                                in_contact = true;
                                if *d < d_start - DEEPENING_TOLERANCE_M {
                                    deepened = true;
                                    if details < 10 {
                                        details += 1;
                                        eprintln!("{}: cycle {} sample {k}: {kind} clearance {d:.4} m, {d_start:.4} m at the measured start", file.display(), a.cycle_sequence);
                                    }
                                }
                            }
                        }
                        if deepened {
                            v.collision += 1;
                        } else if in_contact {
                            v.contact_at_start += 1;
                        } else if now.iter().any(|(kind, d)| *d < margin_of(kind)) {
                            v.within_margin += 1;
                        }
                    }
                }
                _ => {}
            }
        }
    }
    let lv = &v.limits;
    println!(
        "{} files, {} samples, {} configurations: position {}, velocity {}, acceleration {}, jerk {}, non-finite {}, malformed {}, entering or deepening a collision {} (in contact no deeper than the measured start {}; within the margins ({} m self, {} m inter-arm, {} m object) {})",
        files.len(), lv.samples, v.configurations, lv.position, lv.velocity, lv.acceleration, lv.jerk, lv.non_finite, lv.malformed, v.collision, v.contact_at_start, margins.self_m, margins.inter_arm_m, margins.object_m, v.within_margin
    );
    if measured[0].0.is_finite() {
        println!("closest approach of the measured joint states:");
        for (kind, (d, pair)) in CLEARANCE_KINDS.iter().zip(&measured) {
            println!("  {kind:<9} {d:.4} m  {pair}");
        }
    }
    if safety_holds > 0 {
        println!("{safety_holds} safety holds; pairs closer than twice the margin at their measured start:");
        let mut by_count: Vec<_> = holds.into_iter().collect();
        by_count.sort_by_key(|(_, n)| std::cmp::Reverse(*n));
        for ((kind, link, other), n) in by_count.iter().take(12) {
            println!("  {n:>7}  {kind:<9} {link} – {other}");
        }
    }
    if lv.total() + v.collision > 0 {
        return Err("safety invariants violated".into());
    }
    Ok(())
}
