//! Safety filter: turns a proposed chunk of joint increments into targets that respect the
//! URDF limits and keep the collision margin — or shortens the chunk, or holds. It never
//! passes a violation through, and it counts every intervention per [`SafetyReason`].
//!
//! In order: non-finite proposals are refused (hold); absolute targets are clamped to the
//! position limits (minus a margin); the chunk is scaled towards the measured position so its
//! finite-difference velocity, acceleration and jerk stay within the limits; each step's
//! configuration is checked for self, inter-arm and arm–object clearance, and the chunk ends
//! before the first step that comes closer than its [`CollisionMargins`] (unless it moves
//! *away* from a contact that the measured configuration already has). When already the first
//! step would cross a margin, that step is slid along it instead (the part of its motion
//! into the margin projected out, re-checked exactly), and only a step that cannot be slid
//! is held. The transition from the measured state into the first target is left to ruckig,
//! which is exact for jerk limits; what ruckig then commands, and the brake from where the next cycle takes over, are checked again
//! with [`SafetyFilter::check_path`], so a plan is only sent if stopping after it is safe too.

use dgv_ipc::limits::{JOINTS_PER_ARM, JOINT_COUNT, SAFETY_REASON_COUNT};
use dgv_ipc::SafetyReason;
use nalgebra::Isometry3;

use dgv_robot::collision::{Clearance, CollisionModel, ObjectBox, PairClass};
use dgv_robot::kinematics::Kinematics;
use dgv_robot::robot::JointLimits;

/// Targets stay this far inside the position limits (rad).
pub const POSITION_MARGIN_RAD: f64 = 0.01;
/// A step counts as "moving away" from an existing contact only by at least this much (m).
pub const IMPROVEMENT_M: f64 = 1e-4;
/// A slid step aims this far outside the margin (or the measured distance, when already
/// inside it), so the linearization's error does not take it back in (m).
pub const SLIDE_CLEARANCE_M: f64 = 5e-4;
/// Projections tried before a step that cannot be slid is held.
pub const SLIDE_ITERATIONS: usize = 3;
/// A yes/no check (does a configuration cross a margin?) computes distances exactly only up
/// to the largest margin plus [`IMPROVEMENT_M`] plus this (m): beyond it the bounding spheres' lower bound decides
/// the same way, for a fraction of the cost.
const DECISION_EXACT_SLACK_M: f64 = 0.01;
/// [`SafetyFilter::check_path`] skips a configuration only when the motion bound from the
/// last one it checked stays this much inside that one's slack (m): room for the distance
/// queries' own rounding, so the skipped configurations are those an exact check passes.
const SKIP_TOLERANCE_M: f64 = 1e-4;

/// What the filter let through.
#[derive(Debug, Clone)]
pub struct FilteredChunk {
    /// Absolute joint targets per step (rad); the first `steps` are valid.
    pub targets_rad: Vec<[f64; JOINT_COUNT]>,
    /// Valid steps (0: hold).
    pub steps: usize,
    /// Interventions of this call, per [`SafetyReason`].
    pub interventions: [u32; SAFETY_REASON_COUNT],
    /// The factor the chunk was slowed by (1: not slowed).
    pub slowdown: f64,
    /// Clearance at the measured configuration: exact where it decides against the margins,
    /// a lower bound beyond (see [`CollisionModel::set_exact_within_m`]).
    pub clearance_now: Clearance,
}

impl FilteredChunk {
    /// Whether anything was changed.
    pub fn intervened(&self) -> bool {
        self.interventions.iter().any(|&n| n > 0)
    }
}

/// The clearances the filter keeps (m): between links of one arm, between the arms, and
/// between an arm and an object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionMargins {
    /// Between links of the same arm (`safety.self_collision_margin_m`).
    pub self_m: f64,
    /// Between the two arms (`safety.inter_arm_margin_m`).
    pub inter_arm_m: f64,
    /// Between an arm and an object (`safety.collision_margin_m`).
    pub object_m: f64,
}

impl CollisionMargins {
    /// The same margin for every class.
    pub fn uniform(margin_m: f64) -> Self {
        Self {
            self_m: margin_m,
            inter_arm_m: margin_m,
            object_m: margin_m,
        }
    }

    /// The margins of a config's `[safety]` table.
    pub fn from_config(safety: &crate::config::SafetySection) -> Self {
        Self {
            self_m: safety.self_collision_margin_m,
            inter_arm_m: safety.inter_arm_margin_m,
            object_m: safety.collision_margin_m,
        }
    }

    /// The largest of the three.
    pub fn largest_m(&self) -> f64 {
        self.self_m.max(self.inter_arm_m).max(self.object_m)
    }
}

/// The filter with its preallocated scratch.
pub struct SafetyFilter {
    limits: JointLimits,
    margins: CollisionMargins,
    fk: Kinematics,
    collision: CollisionModel,
    /// Exact distances up to this for the slide's gradients (the model's setting, m).
    exact_within_m: f64,
    frames: Vec<Isometry3<f64>>,
    /// Per joint, how far from its axis the arms' geometry can lie (m): bounds the motion
    /// between two configurations of a path ([`check_path`](Self::check_path)).
    lever_arm_m: [f64; JOINT_COUNT],
    /// Whether a sequence of checks leaves out the pairs out of its reach (on by default).
    pair_culling: bool,
    out: FilteredChunk,
}

/// The box targets are kept in for joint `j`: its position limits less [`POSITION_MARGIN_RAD`].
fn position_box(limits: &JointLimits, j: usize) -> (f64, f64) {
    (
        limits.position_min_rad[j] + POSITION_MARGIN_RAD,
        limits.position_max_rad[j] - POSITION_MARGIN_RAD,
    )
}

/// The distance of `reason`'s class in `c` and that class's margin.
fn class_distance(c: &Clearance, reason: SafetyReason, margins: CollisionMargins) -> (f64, f64) {
    match reason {
        SafetyReason::SelfCollision => (c.self_m, margins.self_m),
        SafetyReason::InterArmCollision => (c.inter_arm_m, margins.inter_arm_m),
        _ => (c.object_m, margins.object_m),
    }
}

fn collision_reason(now: &Clearance, step: &Clearance, margins: CollisionMargins) -> Option<SafetyReason> {
    let violates = |d: f64, d_now: f64, margin: f64| d < margin && d < d_now - IMPROVEMENT_M;
    if violates(step.self_m, now.self_m, margins.self_m) {
        Some(SafetyReason::SelfCollision)
    } else if violates(step.inter_arm_m, now.inter_arm_m, margins.inter_arm_m) {
        Some(SafetyReason::InterArmCollision)
    } else if violates(step.object_m, now.object_m, margins.object_m) {
        Some(SafetyReason::ObjectCollision)
    } else {
        None
    }
}

/// Per class (self, inter-arm, arm–object), how far `step`'s distance lies above the
/// threshold [`collision_reason`] holds it to (m): how much it may shrink before a violation.
fn clearance_slack_m(now: &Clearance, step: &Clearance, margins: CollisionMargins) -> [f64; 3] {
    let slack = |d: f64, d_now: f64, margin: f64| d - margin.min(d_now - IMPROVEMENT_M);
    [
        slack(step.self_m, now.self_m, margins.self_m),
        slack(step.inter_arm_m, now.inter_arm_m, margins.inter_arm_m),
        slack(step.object_m, now.object_m, margins.object_m),
    ]
}

/// Per class, a bound on how much its distances change from `from` to `to` (m). Each arm's
/// points move by at most D_a = Σ_j `lever_arm_m[j]`·|Δq_j| over its joints, and a pair's
/// distance changes by at most its two sides' motion: two links of one arm 2·D_a, the two
/// arms D_0 + D_1, an arm and a fixed object D_a, an arm and a carried object (`carrying`)
/// up to 2·max D_a.
fn motion_bound_m(
    lever_arm_m: &[f64; JOINT_COUNT],
    from: &[f64; JOINT_COUNT],
    to: &[f64; JOINT_COUNT],
    carrying: bool,
) -> [f64; 3] {
    let arm = |range: core::ops::Range<usize>| -> f64 {
        range.map(|j| lever_arm_m[j] * (to[j] - from[j]).abs()).sum()
    };
    let (d0, d1) = (arm(0..JOINTS_PER_ARM), arm(JOINTS_PER_ARM..JOINT_COUNT));
    let most = d0.max(d1);
    [2.0 * most, d0 + d1, if carrying { 2.0 * most } else { most }]
}

/// Per class, the most any of `rest` lies from `reference` in motion ([`motion_bound_m`] with
/// `skipper`'s lever arms).
fn reach_m(skipper: &Skipper, reference: &[f64; JOINT_COUNT], rest: &[[f64; JOINT_COUNT]]) -> [f64; 3] {
    let mut reach_m = [0.0f64; 3];
    for q in rest {
        let moved_m = motion_bound_m(&skipper.lever_arm_m, reference, q, skipper.carrying);
        for c in 0..3 {
            reach_m[c] = reach_m[c].max(moved_m[c]);
        }
    }
    reach_m
}

/// The configurations a sequence of checks may skip: those whose motion from the last one
/// checked stays, for every class, inside that one's slack ([`SafetyFilter::check_path`]).
struct Skipper {
    lever_arm_m: [f64; JOINT_COUNT],
    carrying: bool,
    last: Option<([f64; JOINT_COUNT], [f64; 3])>,
}

impl Skipper {
    /// Whether `q` keeps every threshold because the last checked configuration kept each by
    /// more than the motion between them.
    fn skips(&self, q: &[f64; JOINT_COUNT]) -> bool {
        self.last.is_some_and(|(from, slack_m)| {
            let moved_m = motion_bound_m(&self.lever_arm_m, &from, q, self.carrying);
            (0..3).all(|c| moved_m[c] < slack_m[c] - SKIP_TOLERANCE_M)
        })
    }

    /// `q` was checked and kept every threshold with `clearance`.
    fn checked(
        &mut self,
        q: &[f64; JOINT_COUNT],
        now: &Clearance,
        clearance: &Clearance,
        margins: CollisionMargins,
    ) {
        self.last = Some((*q, clearance_slack_m(now, clearance, margins)));
    }
}

impl SafetyFilter {
    /// A filter for chunks of up to `max_steps` steps.
    pub fn new(
        limits: JointLimits,
        margins: CollisionMargins,
        fk: Kinematics,
        collision: CollisionModel,
        max_steps: usize,
    ) -> Self {
        let frames = fk.frame_buffer();
        let infinity = Clearance {
            self_m: f64::INFINITY,
            self_pair: (0, 0),
            inter_arm_m: f64::INFINITY,
            inter_arm_pair: (0, 0),
            object_m: f64::INFINITY,
            object_pair: (0, 0),
        };
        Self {
            lever_arm_m: collision.lever_arm_bounds_m(&fk),
            pair_culling: true,
            limits,
            margins,
            fk,
            exact_within_m: collision.exact_within_m(),
            collision: {
                let mut collision = collision;
                collision.keep_object_table(false);
                collision
            },
            frames,
            out: FilteredChunk {
                targets_rad: vec![[0.0; JOINT_COUNT]; max_steps],
                steps: 0,
                interventions: [0; SAFETY_REASON_COUNT],
                slowdown: 1.0,
                clearance_now: infinity,
            },
        }
    }

    /// Whether [`filter`](Self::filter) and [`check_path`](Self::check_path) leave out of
    /// their queries the pairs too far away to decide (on by default; the same answers
    /// either way, off only to measure what culling saves).
    pub fn set_pair_culling(&mut self, on: bool) {
        self.pair_culling = on;
    }

    /// The collision model.
    pub fn collision(&self) -> &CollisionModel {
        &self.collision
    }

    /// Valid steps of the last [`filter`](Self::filter) call.
    pub fn steps(&self) -> usize {
        self.out.steps
    }

    /// The valid targets of the last [`filter`](Self::filter) call (rad).
    pub fn targets(&self) -> &[[f64; JOINT_COUNT]] {
        &self.out.targets_rad[..self.out.steps]
    }

    /// Target `k` of the last [`filter`](Self::filter) call (rad).
    pub fn target(&self, k: usize) -> [f64; JOINT_COUNT] {
        self.out.targets_rad[k]
    }

    /// The clearance at `q`, exact where a class's distance decides against `margins`
    /// ([`collision_reason`]); beyond that a lower bound.
    fn clearance_at(
        &mut self,
        q: &[f64; JOINT_COUNT],
        objects: &[ObjectBox],
        margins: CollisionMargins,
    ) -> Clearance {
        self.clearance_within(q, objects, self.decision_exact_within_m(margins))
    }

    /// Up to where [`clearance_at`](Self::clearance_at) is exact for `margins` (m).
    fn decision_exact_within_m(&self, margins: CollisionMargins) -> f64 {
        self.exact_within_m
            .min(margins.largest_m() + IMPROVEMENT_M + DECISION_EXACT_SLACK_M)
    }

    /// The clearance at `q`, exact up to the model's setting (the slide's start, whose
    /// closest pairs its gradient is taken from).
    fn clearance_exact_at(&mut self, q: &[f64; JOINT_COUNT], objects: &[ObjectBox]) -> Clearance {
        self.clearance_within(q, objects, self.exact_within_m)
    }

    /// The clearance at `q`, exact up to `exact_within_m`.
    fn clearance_within(
        &mut self,
        q: &[f64; JOINT_COUNT],
        objects: &[ObjectBox],
        exact_within_m: f64,
    ) -> Clearance {
        self.fk.compute(q, &mut self.frames);
        self.collision.set_exact_within_m(exact_within_m);
        self.collision.clearance(&self.frames, objects)
    }

    /// `q_rad` clamped into the box targets are kept in (the position limits less
    /// [`POSITION_MARGIN_RAD`]).
    pub fn inside_position_box(&self, q_rad: &[f64; JOINT_COUNT]) -> [f64; JOINT_COUNT] {
        core::array::from_fn(|j| {
            let (lo, hi) = position_box(&self.limits, j);
            q_rad[j].clamp(lo, hi)
        })
    }

    /// Fixes the held objects of `objects` in their hands' frames at the measured
    /// configuration `measured_rad`, so the configurations a plan passes through carry them
    /// ([`CollisionModel::carry`]).
    pub fn carry_held(&mut self, measured_rad: &[f64; JOINT_COUNT], objects: &mut [ObjectBox]) {
        if objects.iter().any(|o| o.held_by.is_some()) {
            self.fk.compute(measured_rad, &mut self.frames);
            self.collision.carry(&self.frames, objects);
        }
    }

    /// Makes the arms' configuration `measured_rad` the reference [`check_path`](Self::check_path)
    /// compares against (as [`filter`](Self::filter) does), for paths planned without a
    /// proposal (a hold's return); returns its clearance.
    pub fn set_reference(&mut self, measured_rad: &[f64; JOINT_COUNT], objects: &[ObjectBox]) -> Clearance {
        self.out.clearance_now = self.clearance_at(measured_rad, objects, self.margins);
        self.out.clearance_now
    }

    /// Checks configurations the arms will pass through (in time order: a plan's samples, the
    /// brake that may follow it) against the margins, relative to the clearance measured by the
    /// last [`filter`](Self::filter) call. Returns the class of the first configuration that
    /// comes closer than its margin and closer than the measured one; `None` when all keep it.
    ///
    /// A configuration is skipped where the last one checked kept every class's threshold by
    /// more than that class's distances can have changed since: no point of an arm (or of an
    /// object it carries) moves further than Σ_j r_j·|Δq_j| over the arm's joints, r_j the
    /// joint's lever-arm bound, and a distance changes by at most its two sides' motion. The
    /// answer is the one checking every configuration gives
    /// ([`check_every_configuration`](Self::check_every_configuration)).
    pub fn check_path(&mut self, path: &[[f64; JOINT_COUNT]], objects: &[ObjectBox]) -> Option<SafetyReason> {
        self.check_path_within(path, objects, self.margins)
    }

    /// [`check_path`](Self::check_path) against `margins` instead of the configured ones
    /// (zero margins: only entering or deepening a contact counts).
    pub fn check_path_within(
        &mut self,
        path: &[[f64; JOINT_COUNT]],
        objects: &[ObjectBox],
        margins: CollisionMargins,
    ) -> Option<SafetyReason> {
        let now = self.out.clearance_now;
        let mut skipper = self.skipper(objects);
        let mut culling = false;
        let mut found = None;
        for (k, q) in path.iter().enumerate() {
            if skipper.skips(q) {
                continue;
            }
            let clearance = self.clearance_at(q, objects, margins);
            if let Some(reason) = collision_reason(&now, &clearance, margins) {
                found = Some(reason);
                break;
            }
            skipper.checked(q, &now, &clearance, margins);
            if self.pair_culling && !culling && k + 1 < path.len() {
                let reach = reach_m(&skipper, q, &path[k + 1..]);
                culling = self.cull_pairs_beyond(reach, margins);
            }
        }
        self.collision.keep_all_pairs();
        found
    }

    /// After a full query, leaves out of the next queries every pair that was further from
    /// its class's threshold there than `reach_m` (the most the configurations queried next
    /// lie from it in motion, [`reach_m`]): such a pair cannot come within the threshold
    /// there, so it cannot decide. Returns whether pairs are culled (until
    /// [`CollisionModel::keep_all_pairs`]).
    fn cull_pairs_beyond(&mut self, reach_m: [f64; 3], margins: CollisionMargins) -> bool {
        // Beyond the exact distance every threshold lies below, plus the tolerance for rounding.
        let beyond_m = self.decision_exact_within_m(margins) + SKIP_TOLERANCE_M;
        self.collision
            .keep_pairs_within(reach_m.map(|reach| beyond_m + reach))
    }

    /// A [`Skipper`] with nothing checked yet, its lever arms raised for the carried objects.
    fn skipper(&self, objects: &[ObjectBox]) -> Skipper {
        let mut skipper = Skipper {
            lever_arm_m: self.lever_arm_m,
            carrying: false,
            last: None,
        };
        for object in objects {
            if let Some(carried) = object.carried {
                let extent_m = carried.in_hand.translation.vector.norm() + object.half_extents.norm();
                self.fk
                    .bound_lever_arms(carried.frame, extent_m, &mut skipper.lever_arm_m);
                skipper.carrying = true;
            }
        }
        skipper
    }

    /// [`check_path`](Self::check_path) without skipping: every configuration is checked (the
    /// reference the skipping is tested against).
    pub fn check_every_configuration(
        &mut self,
        path: &[[f64; JOINT_COUNT]],
        objects: &[ObjectBox],
    ) -> Option<SafetyReason> {
        let (now, margins) = (self.out.clearance_now, self.margins);
        path.iter().find_map(|q| {
            let clearance = self.clearance_at(q, objects, margins);
            collision_reason(&now, &clearance, margins)
        })
    }

    /// Filters `increments_rad` (per step, from the measured position `measured_rad`; a step
    /// lasts `step_period_s`) against the limits and `objects`.
    pub fn filter(
        &mut self,
        measured_rad: &[f64; JOINT_COUNT],
        increments_rad: &[[f64; JOINT_COUNT]],
        step_period_s: f64,
        objects: &[ObjectBox],
    ) -> &FilteredChunk {
        self.filter_from(measured_rad, measured_rad, increments_rad, step_period_s, objects)
    }

    /// [`filter`](Self::filter) for a chunk that starts at `start_rad` (the plan's start: the
    /// driver's commanded position), with the clearance a step must keep measured at the arms'
    /// measured configuration `measured_rad`.
    pub fn filter_from(
        &mut self,
        start_rad: &[f64; JOINT_COUNT],
        measured_rad: &[f64; JOINT_COUNT],
        increments_rad: &[[f64; JOINT_COUNT]],
        step_period_s: f64,
        objects: &[ObjectBox],
    ) -> &FilteredChunk {
        let steps = increments_rad.len().min(self.out.targets_rad.len());
        self.out.interventions = [0; SAFETY_REASON_COUNT];
        self.out.slowdown = 1.0;
        self.out.steps = 0;
        let l = &self.limits;
        let clamp = |j: usize, q: f64| {
            let (lo, hi) = position_box(l, j);
            q.clamp(lo, hi)
        };
        let start = self.inside_position_box(start_rad);

        if increments_rad[..steps].iter().flatten().any(|d| !d.is_finite()) {
            self.out.interventions[SafetyReason::NonFiniteOutput as usize] += 1;
            return &self.out;
        }

        // Absolute targets, clamped to the position limits.
        let mut q = start;
        let mut clamped = false;
        for (k, increment) in increments_rad[..steps].iter().enumerate() {
            for j in 0..JOINT_COUNT {
                let wanted = q[j] + increment[j];
                q[j] = clamp(j, wanted);
                clamped |= q[j] != wanted;
            }
            self.out.targets_rad[k] = q;
        }
        if clamped {
            self.out.interventions[SafetyReason::PositionLimit as usize] += 1;
        }

        // Finite-difference velocity, acceleration and jerk within the chunk.
        let dt = step_period_s;
        let (mut rv, mut ra, mut rj) = (0.0f64, 0.0f64, 0.0f64);
        let mut previous = start;
        let (mut v_prev, mut a_prev) = ([0.0; JOINT_COUNT], [0.0; JOINT_COUNT]);
        for k in 0..steps {
            let target = self.out.targets_rad[k];
            for j in 0..JOINT_COUNT {
                let v = (target[j] - previous[j]) / dt;
                rv = rv.max(v.abs() / l.velocity_max_rad_s[j]);
                if k >= 1 {
                    let a = (v - v_prev[j]) / dt;
                    ra = ra.max(a.abs() / l.acceleration_max_rad_s2[j]);
                    if k >= 2 {
                        rj = rj.max(((a - a_prev[j]) / dt).abs() / l.jerk_max_rad_s3[j]);
                    }
                    a_prev[j] = a;
                }
                v_prev[j] = v;
            }
            previous = target;
        }
        for (ratio, reason) in [
            (rv, SafetyReason::VelocityLimit),
            (ra, SafetyReason::AccelerationLimit),
            (rj, SafetyReason::JerkLimit),
        ] {
            if ratio > 1.0 {
                self.out.interventions[reason as usize] += 1;
            }
        }
        let slowdown = rv.max(ra).max(rj).max(1.0);
        if slowdown > 1.0 {
            // Scaling every offset from the start by 1/s scales v, a and j by 1/s, and keeps
            // the targets inside the (convex) position box that contains the start.
            for target in &mut self.out.targets_rad[..steps] {
                for j in 0..JOINT_COUNT {
                    target[j] = start[j] + (target[j] - start[j]) / slowdown;
                }
            }
            self.out.slowdown = slowdown;
        }

        // Collision, step by step: stop before the first step that violates the margin.
        // The reference is where the arm is, not its clamp into the position box: a measured
        // state beyond the box (pushed past it) would otherwise hide how deep it already is.
        // A step within the motion bound of the last configuration checked (the measured one
        // first) keeps the margins without a query of its own (see `check_path`).
        let now = self.clearance_at(measured_rad, objects, self.margins);
        self.out.clearance_now = now;
        let mut skipper = self.skipper(objects);
        skipper.checked(measured_rad, &now, &now, self.margins);
        // The pairs out of the chunk's reach from the measured configuration are not queried.
        if self.pair_culling && steps > 0 {
            let reach = reach_m(&skipper, measured_rad, &self.out.targets_rad[..steps]);
            self.cull_pairs_beyond(reach, self.margins);
        }
        let mut safe_steps = steps;
        for k in 0..steps {
            let target = self.out.targets_rad[k];
            if skipper.skips(&target) {
                continue;
            }
            let clearance = self.clearance_at(&target, objects, self.margins);
            if let Some(reason) = collision_reason(&now, &clearance, self.margins) {
                self.out.interventions[reason as usize] += 1;
                safe_steps = k;
                break;
            }
            skipper.checked(&target, &now, &clearance, self.margins);
        }
        self.collision.keep_all_pairs();
        // Already the first step crosses a margin: rather than hold (a policy that keeps
        // proposing the same step would stay held for good), slide that step along the margin.
        if safe_steps == 0 && steps > 0 {
            let moving: [bool; JOINT_COUNT] =
                core::array::from_fn(|j| increments_rad[..steps].iter().any(|inc| inc[j] != 0.0));
            let first = self.out.targets_rad[0];
            if let Some(slid) = self.slide_along_margin(&start, &first, &now, &moving, dt, objects) {
                self.out.targets_rad[0] = slid;
                safe_steps = 1;
            }
        }
        self.out.steps = safe_steps;
        &self.out
    }

    /// `first` with the part of its motion from `start` that would cross a margin removed:
    /// while a class is violated, the step is moved along the gradient of that class's
    /// distance at `start` (over the `moving` joints only; from the witness points of its
    /// closest pair there, [`CollisionModel::witness`], and the joint axes) by the distance still
    /// missing, towards the boundary just outside the margin — or, where the measured
    /// configuration is already inside it, onto not coming any closer. The result is checked exactly for every class
    /// and kept within the position and per-step velocity limits; `None` when no such step is
    /// found within [`SLIDE_ITERATIONS`] (the caller holds).
    fn slide_along_margin(
        &mut self,
        start: &[f64; JOINT_COUNT],
        first: &[f64; JOINT_COUNT],
        now: &Clearance,
        moving: &[bool; JOINT_COUNT],
        dt: f64,
        objects: &[ObjectBox],
    ) -> Option<[f64; JOINT_COUNT]> {
        let margins = self.margins;
        let mut step: [f64; JOINT_COUNT] = core::array::from_fn(|j| first[j] - start[j]);
        // The gradient at start of the class last projected for (the same class again reuses it).
        let mut gradient_of: Option<SafetyReason> = None;
        let mut gradient = [0.0; JOINT_COUNT];
        for _ in 0..SLIDE_ITERATIONS {
            let q: [f64; JOINT_COUNT] = core::array::from_fn(|j| start[j] + step[j]);
            let clearance = self.clearance_at(&q, objects, margins);
            let Some(reason) = collision_reason(now, &clearance, margins) else {
                return Some(q);
            };
            let (d_now, margin) = class_distance(now, reason, margins);
            if gradient_of != Some(reason) {
                // The gradient of the class's distance at `start` (the measured configuration
                // clamped into the position box), over the `moving` joints: from the witness
                // points of the class's closest pair there and the joint axes.
                let at_start = self.clearance_exact_at(start, objects);
                let (class, pair) = match reason {
                    SafetyReason::SelfCollision => (PairClass::Robot, at_start.self_pair),
                    SafetyReason::InterArmCollision => (PairClass::Robot, at_start.inter_arm_pair),
                    _ => (PairClass::Object, at_start.object_pair),
                };
                let witness = self.collision.witness(&self.frames, objects, class, pair)?;
                gradient = witness.distance_gradient(&self.fk, &self.frames);
                for (g, &m) in gradient.iter_mut().zip(moving) {
                    if !m {
                        *g = 0.0;
                    }
                }
                gradient_of = Some(reason);
            }
            let norm2: f64 = gradient.iter().map(|g| g * g).sum();
            if norm2 < 1e-12 {
                return None;
            }
            // Newton-like on the exact distance at the current step, with the gradient at start.
            let required = d_now.min(margin) + SLIDE_CLEARANCE_M;
            let actual = class_distance(&clearance, reason, margins).0;
            let correction = (required - actual).max(0.0) / norm2;
            let l = &self.limits;
            let mut ratio = 1.0f64;
            for j in 0..JOINT_COUNT {
                step[j] += correction * gradient[j];
                let (lo, hi) = position_box(l, j);
                step[j] = (start[j] + step[j]).clamp(lo, hi) - start[j];
                ratio = ratio.max(step[j].abs() / (l.velocity_max_rad_s[j] * dt));
            }
            for s in &mut step {
                *s /= ratio;
            }
        }
        let q: [f64; JOINT_COUNT] = core::array::from_fn(|j| start[j] + step[j]);
        let clearance = self.clearance_at(&q, objects, margins);
        collision_reason(now, &clearance, margins).is_none().then_some(q)
    }
}
