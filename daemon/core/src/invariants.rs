//! An independent check of a published [`ActionIncrements`] message against the joint
//! limits: what `dgv check-recording` runs over recorded episodes and the fuzz targets run
//! over every message the planner produces from hostile input. It shares no code with the
//! safety filter that shaped the message, so a bug there is not hidden by the same bug here.
//!
//! Two exceptions, both for a measured state slightly outside the limits, which the input
//! stage accepts (sensor noise, a simulator's soft joint limits) and from which no trajectory
//! can be inside them at once:
//! - a sample beyond a position limit is allowed while it is *closer* to the range than the
//!   sample before it (the start counts as the first): the joint is returning into the range;
//! - in a stopping trajectory (`hold`, `brake`) a sample beyond a position or velocity limit
//!   is allowed while that joint only slows down (its speed does not grow from the previous
//!   sample, nor into the next).
//!
//! Motion that goes further beyond a position limit, or planned motion beyond a velocity
//! limit, gets no exception.
//!
//! ```
//! use dgv_core::invariants::check_increments;
//! use dgv_robot::robot::JointLimits;
//! use dgv_ipc::{ActionIncrements, PlannerStatus};
//!
//! let limits = JointLimits::from_urdf_file("../../configs/robots/dual_panda.urdf".as_ref()).unwrap();
//! let mut message = ActionIncrements::zeroed(); // no samples: nothing to violate
//! message.start_position_rad[3] = -1.5;
//! let mut end = [0.0; 14];
//! assert_eq!(check_increments(&message, &limits, &mut end).total(), 0);
//! assert_eq!(end[3], -1.5);
//! ```

use dgv_ipc::limits::{ARM_COUNT, JOINT_COUNT, MAX_INCREMENT_SAMPLES};
use dgv_ipc::{ActionIncrements, PlannerStatus};

use dgv_robot::robot::JointLimits;

/// Slack on positions (rad) for floating-point summation of the increments.
pub const POSITION_TOLERANCE_RAD: f64 = 1e-6;
/// Relative slack on velocity, acceleration and jerk for finite-difference rounding.
pub const RELATIVE_TOLERANCE: f64 = 1e-3;
/// Relative slack on the stopping distance a plan that cannot stop before a limit may
/// overshoot it by (its start acceleration is estimated from two samples).
pub const STOPPING_SLACK: f64 = 0.05;

/// Violations found, counted per sample and joint (except `malformed`: per message).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LimitViolations {
    /// Samples checked.
    pub samples: u64,
    /// NaN or infinity in a position, increment, velocity or gripper command.
    pub non_finite: u64,
    /// `sample_count` above the message capacity, a zero sample period with samples, or a
    /// gripper command outside [0, 1].
    pub malformed: u64,
    /// Positions outside the joint limits.
    pub position: u64,
    /// Velocities (sent, or implied by the increments) above the limit.
    pub velocity: u64,
    /// Finite-difference accelerations above the limit.
    pub acceleration: u64,
    /// Finite-difference jerks above the limit.
    pub jerk: u64,
    /// `(sample, joint)` of the first position violation, if any.
    pub first_position: Option<(usize, usize)>,
}

impl LimitViolations {
    /// Every violation, of any kind.
    pub fn total(&self) -> u64 {
        self.non_finite + self.malformed + self.position + self.velocity + self.acceleration + self.jerk
    }

    /// Adds another message's counts to these.
    pub fn add(&mut self, other: &LimitViolations) {
        self.samples += other.samples;
        self.non_finite += other.non_finite;
        self.malformed += other.malformed;
        self.position += other.position;
        self.velocity += other.velocity;
        self.acceleration += other.acceleration;
        self.jerk += other.jerk;
        self.first_position = self.first_position.or(other.first_position);
    }
}

/// The shortest distance a joint moving at `speed_rad_s` (≥ 0) with acceleration
/// `acceleration_rad_s2` (positive: speeding up) still travels before it stands still, under
/// `|a| ≤ a_max` and `|jerk| ≤ j_max` (rad): jerk −j_max until the deceleration reaches a_max,
/// hold it, and ramp it back to zero as the speed runs out. Integrated in 1-µs steps.
pub fn stopping_distance_rad(speed_rad_s: f64, acceleration_rad_s2: f64, a_max: f64, j_max: f64) -> f64 {
    const DT_S: f64 = 1e-6;
    let (mut v, mut a, mut x) = (speed_rad_s, acceleration_rad_s2.min(a_max), 0.0);
    // At most ten seconds of braking: bounded for any input.
    for _ in 0..10_000_000 {
        if v <= 0.0 {
            break;
        }
        // Speed that ramping the deceleration back to zero takes off: a² / (2 j).
        let ramp_out = if a < 0.0 { a * a / (2.0 * j_max) } else { 0.0 };
        let jerk = if v <= ramp_out {
            j_max
        } else if a > -a_max {
            -j_max
        } else {
            0.0
        };
        a = (a + jerk * DT_S).clamp(-a_max, a_max);
        v += a * DT_S;
        x += v.max(0.0) * DT_S;
    }
    x
}

/// |x| within `limit` plus the relative tolerance; false for NaN.
fn within(x: f64, limit: f64) -> bool {
    x.abs() <= limit * (1.0 + RELATIVE_TOLERANCE)
}

/// Checks every sample of `message` against `limits`, and writes the configuration at the end
/// of its motion into `end` (for a collision check by the caller). Allocation-free.
pub fn check_increments(
    message: &ActionIncrements,
    limits: &JointLimits,
    end: &mut [f64; JOINT_COUNT],
) -> LimitViolations {
    let mut v = LimitViolations::default();
    let count = message.sample_count as usize;
    if count > MAX_INCREMENT_SAMPLES
        || (count > 0 && message.sample_period_ns == 0)
        || !message.gripper_command.iter().all(|g| (0.0..=1.0).contains(g))
    {
        v.malformed += 1;
    }
    let n = count.min(MAX_INCREMENT_SAMPLES);
    let dt = message.sample_period_ns as f64 * 1e-9;
    let finite = |xs: &[f64]| xs.iter().all(|x| x.is_finite());
    if !finite(&message.start_position_rad) || !finite(&message.gripper_command[..ARM_COUNT]) {
        v.non_finite += 1;
    }
    *end = message.start_position_rad;
    let stopping = message.status != PlannerStatus::Planning.as_u32();
    // Beyond-limit samples of a stop are allowed while the joint only slows down.
    let slowing = |k: usize, j: usize| {
        let speed = |i: usize| message.velocity_rad_s[i][j].abs();
        stopping && (k == 0 || speed(k) <= speed(k - 1)) && (k + 1 >= n || speed(k + 1) <= speed(k))
    };
    let excess = |q: f64, j: usize| {
        (q - limits.position_max_rad[j])
            .max(limits.position_min_rad[j] - q)
            .max(0.0)
    };
    let mut previous_excess: [f64; JOINT_COUNT] = core::array::from_fn(|j| excess(end[j], j));
    // A plan that starts beyond a limit moving outward (MuJoCo's soft limits let a joint
    // overshoot) cannot stop at once under the jerk limit: further out is allowed while
    // the joint brakes, its speed falling at every sample.
    // So may a plan whose start, moving towards a limit, is closer to it than the joint can
    // stop in (MuJoCo's tracking lags the targets kept POSITION_MARGIN_RAD inside): beyond
    // the limit by no more than that stopping distance allows, while it brakes.
    // Evaluated only for a sample beyond a limit (it integrates the braking).
    let overshoot_allowed = |j: usize| {
        if n < 2 || dt <= 0.0 {
            return 0.0;
        }
        let v0 = message.velocity_rad_s[0][j];
        let a_along = (message.velocity_rad_s[1][j] - v0) / dt * v0.signum();
        let reach = message.position_increment_rad[0][j].abs()
            + stopping_distance_rad(
                v0.abs(),
                a_along,
                limits.acceleration_max_rad_s2[j],
                limits.jerk_max_rad_s3[j],
            );
        let room = if v0 > 0.0 {
            limits.position_max_rad[j] - message.start_position_rad[j]
        } else {
            message.start_position_rad[j] - limits.position_min_rad[j]
        };
        // 5 % slack: the start acceleration is a 1-ms finite difference.
        (reach * (1.0 + STOPPING_SLACK) - room).max(0.0)
    };
    let started_beyond = previous_excess.map(|e| e > POSITION_TOLERANCE_RAD);
    let braking = |k: usize, j: usize, beyond: f64, q: f64| {
        // Velocity towards the limit the sample is beyond: falling means braking, or already
        // reversing back into the range.
        let outward = if q > limits.position_max_rad[j] { 1.0 } else { -1.0 };
        let v_out = |i: usize| message.velocity_rad_s[i][j] * outward;
        let slowing_down = if k == 0 {
            n > 1 && v_out(1) < v_out(0)
        } else {
            v_out(k) < v_out(k - 1)
        };
        slowing_down && (started_beyond[j] || beyond <= overshoot_allowed(j) + POSITION_TOLERANCE_RAD)
    };
    let mut braked = [false; JOINT_COUNT];
    let mut previous_velocity: Option<[f64; JOINT_COUNT]> = None;
    let mut previous_acceleration: Option<[f64; JOINT_COUNT]> = None;
    for k in 0..n {
        v.samples += 1;
        let increment = &message.position_increment_rad[k];
        let velocity = message.velocity_rad_s[k];
        if !finite(increment) || !finite(&velocity) {
            v.non_finite += 1;
        }
        let mut acceleration = [0.0; JOINT_COUNT];
        for j in 0..JOINT_COUNT {
            end[j] += increment[j];
            let q = end[j];
            // `within` and `contains` are false for NaN, so NaN counts as a violation.
            let range = limits.position_min_rad[j] - POSITION_TOLERANCE_RAD
                ..=limits.position_max_rad[j] + POSITION_TOLERANCE_RAD;
            let beyond = excess(q, j);
            // Moving back towards the range, or standing where this message's braking ended.
            let returning = beyond < previous_excess[j]
                || (braked[j] && velocity[j] == 0.0 && beyond <= previous_excess[j]);
            previous_excess[j] = beyond;
            let brakes = beyond > 0.0 && braking(k, j, beyond, q);
            braked[j] |= brakes;
            let excused = q.is_finite() && (returning || slowing(k, j) || brakes);
            if !range.contains(&q) && !excused {
                v.position += 1;
                v.first_position.get_or_insert((k, j));
            }
            let v_max = limits.velocity_max_rad_s[j];
            let fast = !within(velocity[j], v_max) || !within(increment[j] / dt, v_max);
            if fast && !(velocity[j].is_finite() && increment[j].is_finite() && slowing(k, j)) {
                v.velocity += 1;
            }
            if let Some(pv) = previous_velocity {
                acceleration[j] = (velocity[j] - pv[j]) / dt;
                if !within(acceleration[j], limits.acceleration_max_rad_s2[j]) {
                    v.acceleration += 1;
                }
                if let Some(pa) = previous_acceleration {
                    let jerk = (acceleration[j] - pa[j]) / dt;
                    if !within(jerk, limits.jerk_max_rad_s3[j]) {
                        v.jerk += 1;
                    }
                }
            }
        }
        if previous_velocity.is_some() {
            previous_acceleration = Some(acceleration);
        }
        previous_velocity = Some(velocity);
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> JointLimits {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/robots/dual_panda.urdf"
        );
        JointLimits::from_urdf_file(path.as_ref()).unwrap()
    }

    fn message(samples: usize, step_rad: f64) -> ActionIncrements {
        let mut m = ActionIncrements::zeroed();
        m.status = PlannerStatus::Planning.as_u32();
        m.start_position_rad = [
            0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785,
        ];
        m.sample_period_ns = 1_000_000;
        m.sample_count = samples as u32;
        for k in 0..samples {
            m.position_increment_rad[k][0] = step_rad;
            m.velocity_rad_s[k][0] = step_rad / 1e-3;
        }
        m
    }

    #[test]
    fn a_slow_constant_motion_passes_and_ends_where_the_increments_sum() {
        let mut end = [0.0; JOINT_COUNT];
        let v = check_increments(&message(50, 1e-4), &limits(), &mut end);
        assert_eq!(v.total(), 0, "{v:?}");
        assert_eq!(v.samples, 50);
        assert!((end[0] - 50.0 * 1e-4).abs() < 1e-12);
    }

    #[test]
    fn each_kind_of_violation_is_counted() {
        let l = limits();
        let mut end = [0.0; JOINT_COUNT];
        // 0.01 rad per ms = 10 rad/s: over every Panda velocity limit, on every sample.
        assert_eq!(check_increments(&message(5, 0.01), &l, &mut end).velocity, 5);
        let mut m = message(3, 1e-4);
        m.velocity_rad_s[1][0] = 0.0; // 0.1 rad/s dropped to 0 in 1 ms: 100 rad/s²
        let v = check_increments(&m, &l, &mut end);
        assert!(v.acceleration >= 1 && v.jerk >= 1, "{v:?}");
        let mut m = message(1, 0.0);
        m.start_position_rad[0] = l.position_max_rad[0] + 0.01;
        assert_eq!(check_increments(&m, &l, &mut end).position, 1);
        let mut m = message(2, 0.0);
        m.position_increment_rad[1][4] = f64::NAN;
        let v = check_increments(&m, &l, &mut end);
        assert_eq!((v.non_finite, v.position, v.velocity), (1, 1, 1));
        let mut m = message(1, 0.0);
        m.sample_count = (MAX_INCREMENT_SAMPLES + 1) as u32;
        m.gripper_command[1] = 1.5;
        assert_eq!(check_increments(&m, &l, &mut end).malformed, 1);
    }

    #[test]
    fn a_motion_from_beyond_a_position_limit_may_return_into_the_range_but_not_go_further() {
        let l = limits();
        let mut end = [0.0; JOINT_COUNT];
        // MuJoCo's soft limits let a wrist stand 0.5 mrad past its range; the plan moves back.
        let mut m = message(8, -1e-4);
        m.start_position_rad[5] = l.position_max_rad[5] + 5e-4;
        for k in 0..8 {
            m.position_increment_rad[k] = [0.0; JOINT_COUNT];
            m.position_increment_rad[k][5] = -1e-4;
            m.velocity_rad_s[k] = [0.0; JOINT_COUNT];
            m.velocity_rad_s[k][5] = -0.1;
        }
        assert_eq!(check_increments(&m, &l, &mut end).total(), 0);
        for k in 0..8 {
            m.position_increment_rad[k][5] = 1e-4;
            m.velocity_rad_s[k][5] = 0.1;
        }
        let v = check_increments(&m, &l, &mut end);
        assert_eq!(v.position, 8, "going further out");
        assert_eq!(v.first_position, Some((0, 5)));
    }

    #[test]
    fn a_plan_starting_beyond_a_limit_moving_outward_may_go_further_only_while_it_brakes() {
        let l = limits();
        let mut end = [0.0; JOINT_COUNT];
        let mut m = message(8, 0.0);
        m.start_position_rad[5] = l.position_max_rad[5] + 1.4e-3;
        for k in 0..8 {
            m.velocity_rad_s[k][5] = 0.008 - 0.001 * k as f64;
            m.position_increment_rad[k][5] = m.velocity_rad_s[k][5] * 1e-3;
        }
        assert_eq!(check_increments(&m, &l, &mut end).total(), 0);
        for k in 0..8 {
            m.velocity_rad_s[k][5] = 0.008;
            m.position_increment_rad[k][5] = 8e-6;
        }
        let v = check_increments(&m, &l, &mut end);
        assert_eq!(v.position, 8, "no braking: {v:?}");
    }

    #[test]
    fn stopping_distance_matches_the_constant_deceleration_case_and_grows_with_outward_acceleration() {
        // Nearly infinite jerk: v² / (2 a).
        let d = stopping_distance_rad(1.0, -10.0, 10.0, 1e9);
        assert!((d - 0.05).abs() < 1e-4, "{d}");
        let from_rest = stopping_distance_rad(0.133, 0.0, 20.0, 10_000.0);
        assert!(from_rest > 0.133 * 0.133 / 40.0, "{from_rest}");
        assert!(stopping_distance_rad(0.133, 15.0, 20.0, 10_000.0) > from_rest);
        assert_eq!(stopping_distance_rad(0.0, 0.0, 20.0, 10_000.0), 0.0);
    }

    #[test]
    fn a_plan_that_cannot_stop_before_a_limit_may_overshoot_it_by_its_stopping_distance_only() {
        let l = limits();
        let mut end = [0.0; JOINT_COUNT];
        // 0.1 mrad from the limit at 0.133 rad/s, braking at 20 rad/s²: it cannot stop in time.
        let mut m = message(12, 0.0);
        m.start_position_rad[5] = l.position_max_rad[5] - 1e-4;
        let mut v: f64 = 0.133;
        for k in 0..12 {
            v -= 20.0 * 1e-3;
            m.velocity_rad_s[k][5] = v.max(0.0);
            m.position_increment_rad[k][5] = v.max(0.0) * 1e-3;
        }
        assert_eq!(check_increments(&m, &l, &mut end).position, 0);
        // The same motion three times as far: beyond what braking explains.
        for k in 0..12 {
            m.position_increment_rad[k][5] *= 3.0;
        }
        assert!(check_increments(&m, &l, &mut end).position > 0);
    }

    #[test]
    fn a_joint_reversing_beyond_a_limit_passes_while_its_outward_velocity_falls() {
        let l = limits();
        let mut end = [0.0; JOINT_COUNT];
        // 0.35 mrad beyond, the first sample still creeps out while the velocity has turned.
        let mut m = message(4, 0.0);
        m.start_position_rad[5] = l.position_max_rad[5] + 3.5e-4;
        let velocities = [-0.0027, -0.02, -0.04, -0.06];
        let increments = [1e-7, -1e-5, -3e-5, -5e-5];
        for k in 0..4 {
            m.velocity_rad_s[k][5] = velocities[k];
            m.position_increment_rad[k][5] = increments[k];
        }
        assert_eq!(check_increments(&m, &l, &mut end).position, 0);
        // Accelerating outward from there is not braking.
        for k in 0..4 {
            m.velocity_rad_s[k][5] = 0.001 * (k + 1) as f64;
            m.position_increment_rad[k][5] = 1e-6 * (k + 1) as f64;
        }
        assert_eq!(check_increments(&m, &l, &mut end).position, 4);
    }

    #[test]
    fn a_stop_may_start_beyond_a_limit_only_while_it_slows_down() {
        let l = limits();
        let mut end = [0.0; JOINT_COUNT];
        let v0 = l.velocity_max_rad_s[0] * 1.05;
        let mut m = message(4, 0.0);
        for k in 0..4 {
            m.velocity_rad_s[k][0] = v0 - 0.001 * k as f64;
            m.position_increment_rad[k][0] = m.velocity_rad_s[k][0] * 1e-3;
        }
        assert!(
            check_increments(&m, &l, &mut end).velocity > 0,
            "planned motion: no exception"
        );
        m.status = PlannerStatus::Brake.as_u32();
        assert_eq!(
            check_increments(&m, &l, &mut end).velocity,
            0,
            "a brake that slows down"
        );
        m.velocity_rad_s[2][0] = v0 + 0.01;
        m.position_increment_rad[2][0] = m.velocity_rad_s[2][0] * 1e-3;
        assert!(
            check_increments(&m, &l, &mut end).velocity > 0,
            "a brake that speeds up"
        );
    }
}
