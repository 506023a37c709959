//! Safety invariants over recordings (`dgv check-recording`): every published sample within
//! the URDF's position, velocity, acceleration and jerk limits ([`dgv_core::invariants`]),
//! and no published configuration (every 10th sample and the last) that enters a collision or
//! deepens one the measured start already had, checked against the priors each message was
//! planned with. Contact no deeper than the measured start is counted apart. For the messages
//! the safety filter turned into holds, the closest pairs at their measured start say why.
//!
//! ```no_run
//! use dgv_core::config::Config;
//! use dgv_tools::safety_check::check_recordings;
//!
//! let config = Config::embedded_default().unwrap();
//! let report = check_recordings(&["episode.mcap".into()], &config).unwrap();
//! println!("{report}");
//! assert_eq!(report.violations(), 0);
//! ```

use std::collections::{BTreeMap, VecDeque};
use std::fmt;
use std::path::{Path, PathBuf};

use dgv_core::config::Config;
use dgv_core::invariants::{check_increments, LimitViolations};
use dgv_core::safety::CollisionMargins;
use dgv_ipc::limits::{JOINT_COUNT, MAX_OBJECTS};
use dgv_ipc::{ActionIncrements, JointState, PerceptionPriors, StatusReason, Topic};
use dgv_robot::collision::{Clearance, ObjectBox};
use dgv_robot::robot::{RobotModel, RobotModelError};

use dgv_recording::{Recording, RecordingError};

/// How much closer than its measured start a published configuration in contact may be
/// before it counts as deepening the contact (m): ruckig's path between the safety filter's
/// targets differs from them by less than this.
const DEEPENING_TOLERANCE_M: f64 = 1e-3;

/// Names of the clearance kinds, in the order [`clearances`] gives them.
const CLEARANCE_KINDS: [&str; 3] = ["self", "inter-arm", "object"];

/// Violations described in full (the first ones); the rest are counted only.
const MAX_DETAILS: usize = 10;

/// Why the recordings could not be checked.
#[derive(Debug)]
pub enum CheckError {
    /// The config's robot model is unusable.
    Robot(RobotModelError),
    /// A recording cannot be read.
    Recording(RecordingError),
    /// A message of `topic` in `file` does not decode as its type.
    Malformed {
        /// The recording.
        file: PathBuf,
        /// The message's topic.
        topic: Topic,
    },
}

impl fmt::Display for CheckError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CheckError::Robot(e) => write!(f, "{e}"),
            CheckError::Recording(e) => write!(f, "{e}"),
            CheckError::Malformed { file, topic } => {
                write!(
                    f,
                    "{}: a `{topic}` message does not decode as its type",
                    file.display()
                )
            }
        }
    }
}

impl std::error::Error for CheckError {}

/// What [`check_recordings`] found.
#[derive(Debug)]
pub struct SafetyReport {
    /// Recordings checked.
    pub files: usize,
    /// Samples outside the limits, by kind.
    pub limits: LimitViolations,
    /// Published configurations checked for collision.
    pub configurations: u64,
    /// Entered a collision, or deepened one the measured start configuration already had.
    pub collision: u64,
    /// In contact, but no deeper than the measured configuration the message starts from.
    pub contact_at_start: u64,
    /// Closer than a safety margin, not in contact.
    pub within_margin: u64,
    /// The margins checked against.
    pub margins: CollisionMargins,
    /// Closest approach of the measured joint states per kind (self, inter-arm, object):
    /// distance (m) and the pair.
    pub measured_closest: [(f64, String); 3],
    /// Messages the safety filter turned into holds.
    pub safety_holds: u64,
    /// Pairs closer than twice the largest margin at a safety hold's measured start:
    /// (kind, link, other) → holds.
    pub hold_pairs: BTreeMap<(&'static str, String, String), u64>,
    /// The first violations, in words.
    pub details: Vec<String>,
}

impl SafetyReport {
    /// Samples beyond a limit plus configurations entering or deepening a collision.
    pub fn violations(&self) -> u64 {
        self.limits.total() + self.collision
    }
}

impl fmt::Display for SafetyReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (lv, m) = (&self.limits, &self.margins);
        writeln!(
            f,
            "{} files, {} samples, {} configurations: position {}, velocity {}, acceleration {}, jerk {}, non-finite {}, malformed {}, entering or deepening a collision {} (in contact no deeper than the measured start {}; within the margins ({} m self, {} m inter-arm, {} m object) {})",
            self.files, lv.samples, self.configurations, lv.position, lv.velocity, lv.acceleration, lv.jerk, lv.non_finite, lv.malformed, self.collision, self.contact_at_start, m.self_m, m.inter_arm_m, m.object_m, self.within_margin
        )?;
        if self.measured_closest[0].0.is_finite() {
            writeln!(f, "closest approach of the measured joint states:")?;
            for (kind, (d, pair)) in CLEARANCE_KINDS.iter().zip(&self.measured_closest) {
                writeln!(f, "  {kind:<9} {d:.4} m  {pair}")?;
            }
        }
        if self.safety_holds > 0 {
            writeln!(
                f,
                "{} safety holds; pairs closer than twice the margin at their measured start:",
                self.safety_holds
            )?;
            let mut by_count: Vec<_> = self.hold_pairs.iter().collect();
            by_count.sort_by_key(|(_, n)| std::cmp::Reverse(**n));
            for ((kind, link, other), n) in by_count.iter().take(12) {
                writeln!(f, "  {n:>7}  {kind:<9} {link} – {other}")?;
            }
        }
        Ok(())
    }
}

/// The clearance kinds of `c` as `(name, signed distance m)`.
fn clearances(c: &Clearance) -> [(&'static str, f64); 3] {
    let [s, i, o] = CLEARANCE_KINDS;
    [(s, c.self_m), (i, c.inter_arm_m), (o, c.object_m)]
}

/// The (link, other) names of `c`'s closest pair of `kind` (a name from [`clearances`]),
/// with object ids from the priors.
fn pair_names(
    c: &Clearance,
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
    c: &Clearance,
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

/// Adds a violation in words, while fewer than [`MAX_DETAILS`] are; `text` runs only then.
fn push_detail(details: &mut Vec<String>, text: impl FnOnce() -> String) {
    if details.len() < MAX_DETAILS {
        details.push(text());
    }
}

/// Names of the collision parts: a capsule by its link (the fingers as "<link> fingers"), a
/// fixed shape as "<link> <name>" (its URDF collision name, else "fixed <k>").
fn part_names(robot: &RobotModel) -> Vec<String> {
    let capsule_count = robot.collision.capsule_count();
    (0..robot.collision.part_count())
        .map(|c| {
            let link = &robot.kinematics.frame_names()[robot.collision.part_frame(c)];
            match (c.checked_sub(capsule_count), robot.collision.part_name(c)) {
                (_, Some(name)) => format!("{link} {name}"),
                (Some(k), None) => format!("{link} fixed {k}"),
                (None, None) => link.clone(),
            }
        })
        .collect()
}

/// Checks `files` against the robot model and safety margins of `config`.
pub fn check_recordings(files: &[PathBuf], config: &Config) -> Result<SafetyReport, CheckError> {
    let robot = RobotModel::load(&config.robot.urdf, MAX_OBJECTS).map_err(CheckError::Robot)?;
    let mut check = Checker::new(robot, CollisionMargins::from_config(&config.safety), files.len());
    for file in files {
        let rec = Recording::open_reporting(file).map_err(CheckError::Recording)?;
        check.recording(file, &rec)?;
    }
    Ok(check.report)
}

/// The state of one check: the robot model, its frames and the report so far.
struct Checker {
    robot: RobotModel,
    frames: Vec<nalgebra::Isometry3<f64>>,
    part_names: Vec<String>,
    report: SafetyReport,
}

impl Checker {
    fn new(robot: RobotModel, margins: CollisionMargins, files: usize) -> Self {
        let frames = robot.kinematics.frame_buffer();
        let part_names = part_names(&robot);
        Self {
            robot,
            frames,
            part_names,
            report: SafetyReport {
                files,
                limits: LimitViolations::default(),
                configurations: 0,
                collision: 0,
                contact_at_start: 0,
                within_margin: 0,
                margins,
                measured_closest: core::array::from_fn(|_| (f64::INFINITY, String::new())),
                safety_holds: 0,
                hold_pairs: BTreeMap::new(),
                details: Vec::new(),
            },
        }
    }

    fn recording(&mut self, file: &Path, rec: &Recording) -> Result<(), CheckError> {
        let malformed = |topic| CheckError::Malformed {
            file: file.to_owned(),
            topic,
        };
        // The priors each message was planned with (by sequence number), as the pipeline saw
        // them: every object, targets included (the collision model lets the hand touch those).
        let mut priors: VecDeque<(u64, Vec<ObjectBox>, Vec<u32>)> = VecDeque::new();
        // The newest joint states by sequence: a message planned from the driver's commanded
        // point is judged, as dgvd's filter judges it, against the arms' measured state.
        let mut states: VecDeque<(u64, [f64; JOINT_COUNT])> = VecDeque::new();
        for m in &rec.messages {
            match m.topic {
                Topic::PerceptionPriors => {
                    let p: PerceptionPriors = m.decode().ok_or_else(|| malformed(m.topic))?;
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
                    let js: JointState = m.decode().ok_or_else(|| malformed(m.topic))?;
                    if states.len() == 256 {
                        states.pop_front();
                    }
                    states.push_back((js.sequence, js.position_rad));
                    let (boxes, ids) = priors
                        .back()
                        .map_or((&[][..], &[][..]), |(_, b, i)| (&b[..], &i[..]));
                    self.measured(&js.position_rad, boxes, ids);
                }
                Topic::ActionIncrements => {
                    let a: ActionIncrements = m.decode().ok_or_else(|| malformed(m.topic))?;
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
                    self.published(file, &a, &measured_start, boxes, ids);
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// A measured joint state: the closest approach so far, per kind.
    fn measured(&mut self, q: &[f64; JOINT_COUNT], boxes: &[ObjectBox], ids: &[u32]) {
        self.robot.kinematics.compute(q, &mut self.frames);
        let c = self.robot.collision.clearance(&self.frames, boxes);
        let names = &self.part_names;
        let link = |p: usize| names[p].clone();
        for (slot, (kind, d)) in self.report.measured_closest.iter_mut().zip(clearances(&c)) {
            if d < slot.0 {
                let (a, b) = pair_names(&c, kind, &link, ids);
                *slot = (d, format!("{a} – {b}"));
            }
        }
    }

    /// A published message: its samples against the limits, its configurations against
    /// collision, from the measured state it was planned at.
    fn published(
        &mut self,
        file: &Path,
        a: &ActionIncrements,
        measured_start: &[f64; JOINT_COUNT],
        boxes: &[ObjectBox],
        ids: &[u32],
    ) {
        let l = &self.robot.limits;
        let n = (a.sample_count as usize).min(a.position_increment_rad.len());
        let mut end = [0.0; JOINT_COUNT];
        let lv = check_increments(a, l, &mut end);
        if lv.total() > 0 {
            push_detail(&mut self.report.details, || {
                let mut text = format!(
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
                    text += &format!(
                        "\n  first beyond its range: sample {k}, joint {j} at {q_j:.5} rad, range {:.5}..{:.5}, velocity {:.4} rad/s (start {:.5} rad)",
                        l.position_min_rad[j], l.position_max_rad[j], a.velocity_rad_s[k][j], a.start_position_rad[j]
                    );
                }
                text
            });
        }
        self.report.limits.add(&lv);
        if n == 0 {
            return;
        }
        self.robot.kinematics.compute(measured_start, &mut self.frames);
        // Held objects move with their hands through the message, as in dgvd.
        let mut boxes = boxes.to_vec();
        self.robot.collision.carry(&self.frames, &mut boxes);
        let at_start = self.robot.collision.clearance(&self.frames, &boxes);
        let margins = self.report.margins;
        if a.reason == StatusReason::SafetyHold as u32 {
            let names = &self.part_names;
            let link = |p: usize| names[p].clone();
            for key in pairs_within(&at_start, 2.0 * margins.largest_m(), &link, ids) {
                *self.report.hold_pairs.entry(key).or_default() += 1;
            }
            self.report.safety_holds += 1;
        }
        let start = clearances(&at_start);
        let margin_of = |kind: &str| match kind {
            "self" => margins.self_m,
            "inter-arm" => margins.inter_arm_m,
            _ => margins.object_m,
        };
        // Every 10th sample and the end of the message's motion.
        let mut q = a.start_position_rad;
        for k in 0..n {
            for (qj, dq) in q.iter_mut().zip(&a.position_increment_rad[k]) {
                *qj += dq;
            }
            if k % 10 != 9 && k + 1 != n {
                continue;
            }
            self.report.configurations += 1;
            self.robot.kinematics.compute(&q, &mut self.frames);
            let now = clearances(&self.robot.collision.clearance(&self.frames, &boxes));
            let (mut in_contact, mut deepened) = (false, false);
            for ((kind, d), (_, d_start)) in now.iter().zip(&start) {
                if *d < 0.0 {
                    in_contact = true;
                    if *d < d_start - DEEPENING_TOLERANCE_M {
                        deepened = true;
                        push_detail(&mut self.report.details, || {
                            format!(
                                "{}: cycle {} sample {k}: {kind} clearance {d:.4} m, {d_start:.4} m at the measured start",
                                file.display(),
                                a.cycle_sequence
                            )
                        });
                    }
                }
            }
            if deepened {
                self.report.collision += 1;
            } else if in_contact {
                self.report.contact_at_start += 1;
            } else if now.iter().any(|(kind, d)| *d < margin_of(kind)) {
                self.report.within_margin += 1;
            }
        }
    }
}
