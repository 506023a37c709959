//! Time parameterization: the jerk-limited trajectory (ruckig, 14 DoF) from the measured state
//! to a target, sampled at the driver's rate into [`ActionIncrements`]. Also the brake: from
//! the measured velocity to standstill as fast as the acceleration and jerk limits allow, and
//! the configurations a plan will command ([`commanded_path`], [`TimeParameterizer::brake_path`])
//! for the safety filter to check.

use dgv_ipc::limits::JOINT_COUNT;
use dgv_ipc::{ActionIncrements, JointState};

use crate::robot::JointLimits;
use crate::ruckig_shim::{ControlInterface, Ruckig, RuckigInput, RuckigResult, Synchronization};

/// Samples ruckig trajectories into driver-rate increments. Sized at start-up.
pub struct TimeParameterizer {
    otg: Ruckig<JOINT_COUNT>,
    limits: JointLimits,
    sample_period_s: f64,
    samples: usize,
}

impl TimeParameterizer {
    /// `samples` samples per message, `sample_period_s` apart.
    pub fn new(limits: JointLimits, sample_period_s: f64, samples: usize) -> Self {
        Self {
            otg: Ruckig::<JOINT_COUNT>::new(sample_period_s),
            limits,
            sample_period_s,
            samples,
        }
    }

    /// Input from the state (`position`, `velocity`, `acceleration`) with the joint limits.
    fn input_from(
        &self,
        position: &[f64; JOINT_COUNT],
        velocity: &[f64; JOINT_COUNT],
        acceleration: &[f64; JOINT_COUNT],
    ) -> RuckigInput<JOINT_COUNT> {
        let l = &self.limits;
        let mut input = RuckigInput::at_rest(
            position,
            &l.velocity_max_rad_s,
            &l.acceleration_max_rad_s2,
            &l.jerk_max_rad_s3,
        );
        input.current_velocity = *velocity;
        input.current_acceleration = *acceleration;
        input
    }

    /// Input braking from that state to standstill, each joint as fast as it can.
    fn brake_input(
        &self,
        position: &[f64; JOINT_COUNT],
        velocity: &[f64; JOINT_COUNT],
        acceleration: &[f64; JOINT_COUNT],
    ) -> RuckigInput<JOINT_COUNT> {
        let mut input = self.input_from(position, velocity, acceleration);
        input.control_interface = ControlInterface::Velocity as i32;
        input.synchronization = Synchronization::None as i32;
        input
    }

    /// Plans from `measured` to `target_rad`, reached at rest in at least `min_duration_s`,
    /// and writes the samples (start position = measured). Returns the trajectory duration.
    pub fn to_target(
        &mut self,
        measured: &JointState,
        target_rad: &[f64; JOINT_COUNT],
        min_duration_s: f64,
        out: &mut ActionIncrements,
    ) -> Result<f64, RuckigResult> {
        let mut input = self.input_from(
            &measured.position_rad,
            &measured.velocity_rad_s,
            &[0.0; JOINT_COUNT],
        );
        input.target_position = *target_rad;
        input.minimum_duration = min_duration_s;
        self.plan_and_sample(&input, measured, out)
    }

    /// Brakes from the measured velocity to standstill, each joint as fast as it can.
    pub fn brake(&mut self, measured: &JointState, out: &mut ActionIncrements) -> Result<f64, RuckigResult> {
        let input = self.brake_input(
            &measured.position_rad,
            &measured.velocity_rad_s,
            &[0.0; JOINT_COUNT],
        );
        self.plan_and_sample(&input, measured, out)
    }

    /// The configurations of the brake from the last planned trajectory's state at `from_s`
    /// to standstill, every `stride_s` (coarser where `path` could not hold the whole brake),
    /// ending with the standstill configuration. Returns how many were written to `path`.
    pub fn brake_path(
        &mut self,
        from_s: f64,
        stride_s: f64,
        path: &mut [[f64; JOINT_COUNT]],
    ) -> Result<usize, RuckigResult> {
        if path.is_empty() {
            return Ok(0);
        }
        let (p, v, a) = self.otg.at_time(from_s);
        let input = self.brake_input(&p, &v, &a);
        let (result, duration) = self.otg.calculate(&input);
        if !result.is_ok() {
            return Err(result);
        }
        let stride_s = stride_s.max(duration / path.len() as f64);
        let mut n = 0;
        let mut t = stride_s;
        while t < duration && n + 1 < path.len() {
            path[n] = self.otg.at_time(t).0;
            n += 1;
            t += stride_s;
        }
        path[n] = self.otg.at_time(duration).0;
        Ok(n + 1)
    }

    /// Position of the last planned trajectory (a plan, a brake or a brake path) at `time_s`;
    /// at its duration, where it comes to rest.
    pub fn position_at(&self, time_s: f64) -> [f64; JOINT_COUNT] {
        self.otg.at_time(time_s).0
    }

    fn plan_and_sample(
        &mut self,
        input: &RuckigInput<JOINT_COUNT>,
        measured: &JointState,
        out: &mut ActionIncrements,
    ) -> Result<f64, RuckigResult> {
        let (result, duration) = self.otg.calculate(input);
        if !result.is_ok() {
            return Err(result);
        }
        out.start_position_rad = measured.position_rad;
        let mut previous = measured.position_rad;
        let n = self.samples.min(out.position_increment_rad.len());
        for k in 0..n {
            let (p, v, _) = self.otg.at_time((k + 1) as f64 * self.sample_period_s);
            for j in 0..JOINT_COUNT {
                out.position_increment_rad[k][j] = p[j] - previous[j];
            }
            out.velocity_rad_s[k] = v;
            previous = p;
        }
        out.sample_count = n as u32;
        Ok(duration)
    }
}

/// The absolute configurations `out` commands, every `stride`-th sample and the last one,
/// written to `path`; returns how many were written.
pub fn commanded_path(out: &ActionIncrements, stride: usize, path: &mut [[f64; JOINT_COUNT]]) -> usize {
    let n = (out.sample_count as usize).min(out.position_increment_rad.len());
    let stride = stride.max(1);
    let mut q = out.start_position_rad;
    let mut written = 0;
    for (k, increment) in out.position_increment_rad[..n].iter().enumerate() {
        for (qj, dj) in q.iter_mut().zip(increment) {
            *qj += dj;
        }
        if ((k + 1) % stride == 0 || k + 1 == n) && written < path.len() {
            path[written] = q;
            written += 1;
        }
    }
    written
}
