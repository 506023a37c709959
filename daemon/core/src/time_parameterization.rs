//! Time parameterization: the jerk-limited trajectory (ruckig, 14 DoF) that executes a ΔΠ chunk
//! from the plan's start ([`TimeParameterizer::along_chunk`]: through `Π(t0 + k·T)` at
//! `t0 + k·T`, then a brake), or goes from a state to a target at rest, sampled at the driver's
//! rate into [`ActionIncrements`]. Also the brake: from the measured velocity to standstill as
//! fast as the acceleration and jerk limits allow, and the configurations a plan will command
//! ([`commanded_path`], [`TimeParameterizer::brake_path`]) for the safety filter to check.

use dgv_ipc::limits::{JOINT_COUNT, MAX_PROPOSAL_STEPS};
use dgv_ipc::{ActionIncrements, JointState};

use crate::ruckig_shim::{ControlInterface, Ruckig, RuckigInput, RuckigResult, Synchronization};
use dgv_robot::robot::JointLimits;

/// A point of a trajectory: where a plan starts, or where the next cycle takes over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanStart {
    /// Joint positions (rad).
    pub position_rad: [f64; JOINT_COUNT],
    /// Joint velocities (rad/s).
    pub velocity_rad_s: [f64; JOINT_COUNT],
    /// Joint accelerations (rad/s²).
    pub acceleration_rad_s2: [f64; JOINT_COUNT],
}

impl PlanStart {
    /// The measured position and velocity, at zero acceleration.
    pub fn measured(state: &JointState) -> Self {
        Self {
            position_rad: state.position_rad,
            velocity_rad_s: state.velocity_rad_s,
            acceleration_rad_s2: [0.0; JOINT_COUNT],
        }
    }

    /// Where a plan from `state` starts (see [`ActionIncrements`]): the driver's commanded point
    /// when every arm reports one within `max_deviation_rad` of the measured position on every
    /// joint, else the measured state. The flag says the measured state was used.
    ///
    /// ```
    /// use dgv_core::time_parameterization::PlanStart;
    /// let mut state = dgv_ipc::JointState::zeroed();
    /// state.position_rad = [0.5; 14];
    /// state.commanded_position_rad = [0.503; 14];
    /// state.commanded_valid = [1, 1];
    /// assert_eq!(PlanStart::of(&state, 0.02), (PlanStart { position_rad: [0.503; 14], ..PlanStart::measured(&state) }, false));
    /// assert_eq!(PlanStart::of(&state, 0.001), (PlanStart::measured(&state), true));
    /// ```
    pub fn of(state: &JointState, max_deviation_rad: f64) -> (Self, bool) {
        let close = (0..JOINT_COUNT)
            .all(|j| (state.commanded_position_rad[j] - state.position_rad[j]).abs() <= max_deviation_rad);
        if state.has_commanded() && close {
            (
                Self {
                    position_rad: state.commanded_position_rad,
                    velocity_rad_s: state.commanded_velocity_rad_s,
                    acceleration_rad_s2: state.commanded_acceleration_rad_s2,
                },
                false,
            )
        } else {
            (Self::measured(state), true)
        }
    }
}

/// The velocity a chunk is passed through at is kept to this fraction of the limit (ruckig
/// needs room to reach it exactly).
pub const THROUGH_VELOCITY_FRACTION: f64 = 0.98;

/// Where step k of the last [`TimeParameterizer::along_chunk`] plan ended.
#[derive(Debug, Clone, Copy)]
struct StepEnd {
    /// The planned state at the step's end.
    state: PlanStart,
    /// Samples written up to it.
    written: usize,
    /// The position of the last of them (what the next increment is taken from).
    last_sample_rad: [f64; JOINT_COUNT],
}

/// Samples ruckig trajectories into driver-rate increments. Sized at start-up.
pub struct TimeParameterizer {
    otg: Ruckig<JOINT_COUNT>,
    /// Brake paths' own trajectory, so checking one keeps the plan it brakes from.
    brake_otg: Ruckig<JOINT_COUNT>,
    limits: JointLimits,
    sample_period_s: f64,
    samples: usize,
    chunk_samples: usize,
    calculations: u64,
    /// The last chunk plan's steps, for [`shorten_chunk`](Self::shorten_chunk).
    step_ends: [StepEnd; MAX_PROPOSAL_STEPS],
    planned_steps: usize,
}

impl TimeParameterizer {
    /// `samples` samples per message, `sample_period_s` apart (a chunk's plan too, unless
    /// [`with_chunk_samples`](Self::with_chunk_samples) gives it more).
    pub fn new(limits: JointLimits, sample_period_s: f64, samples: usize) -> Self {
        Self {
            otg: Ruckig::<JOINT_COUNT>::new(sample_period_s),
            brake_otg: Ruckig::<JOINT_COUNT>::new(sample_period_s),
            limits,
            sample_period_s,
            samples,
            chunk_samples: samples,
            calculations: 0,
            step_ends: [StepEnd {
                state: PlanStart {
                    position_rad: [0.0; JOINT_COUNT],
                    velocity_rad_s: [0.0; JOINT_COUNT],
                    acceleration_rad_s2: [0.0; JOINT_COUNT],
                },
                written: 0,
                last_sample_rad: [0.0; JOINT_COUNT],
            }; MAX_PROPOSAL_STEPS],
            planned_steps: 0,
        }
    }

    /// Lets [`along_chunk`](Self::along_chunk) write up to `samples` samples (its periods and
    /// the brake after them).
    pub fn with_chunk_samples(mut self, samples: usize) -> Self {
        self.chunk_samples = samples;
        self
    }

    /// ruckig calculations since start-up (the pipeline bounds them per cycle).
    pub fn calculations(&self) -> u64 {
        self.calculations
    }

    fn calculate(&mut self, input: &RuckigInput<JOINT_COUNT>) -> (RuckigResult, f64) {
        self.calculations += 1;
        self.otg.calculate(input)
    }

    /// Input from the state `from` with the joint limits.
    fn input_from(&self, from: &PlanStart) -> RuckigInput<JOINT_COUNT> {
        let l = &self.limits;
        let mut input = RuckigInput::at_rest(
            &from.position_rad,
            &l.velocity_max_rad_s,
            &l.acceleration_max_rad_s2,
            &l.jerk_max_rad_s3,
        );
        input.current_velocity = from.velocity_rad_s;
        input.current_acceleration = from.acceleration_rad_s2;
        input
    }

    /// Input braking from `from` to standstill, each joint as fast as it can.
    fn brake_input(&self, from: &PlanStart) -> RuckigInput<JOINT_COUNT> {
        let mut input = self.input_from(from);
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
        let duration_s = self.plan_to_target(measured, target_rad, min_duration_s)?;
        self.write_planned(measured, out);
        Ok(duration_s)
    }

    /// [`to_target`](Self::to_target) without writing: the trajectory becomes the last
    /// planned one, for [`planned_path`](Self::planned_path) and
    /// [`write_planned`](Self::write_planned).
    pub fn plan_to_target(
        &mut self,
        measured: &JointState,
        target_rad: &[f64; JOINT_COUNT],
        min_duration_s: f64,
    ) -> Result<f64, RuckigResult> {
        let mut input = self.input_from(&PlanStart::measured(measured));
        input.target_position = *target_rad;
        input.minimum_duration = min_duration_s;
        self.plan(&input)
    }

    /// Writes the trajectory that executes the first `steps` of `targets_rad` (the chunk's
    /// absolute positions Π(t0 + k·T), k = 1 …) from `start`: it passes through each at its
    /// time, with the chunk's own velocity there (central difference, within the limits; zero
    /// after the chunk's last step), then brakes to standstill in the rest of the message
    /// (as many samples as it holds). A step the limits do not allow in `period_s` is not
    /// reached: the plan takes the state ruckig reaches at the step's time and goes on from
    /// there. Returns the planned state one period in, where the next cycle takes over.
    pub fn along_chunk(
        &mut self,
        start: &PlanStart,
        targets_rad: &[[f64; JOINT_COUNT]],
        steps: usize,
        period_s: f64,
        out: &mut ActionIncrements,
    ) -> Result<PlanStart, RuckigResult> {
        let steps = steps.min(targets_rad.len()).min(MAX_PROPOSAL_STEPS);
        let per_step = ((period_s / self.sample_period_s).round() as usize).max(1);
        let capacity = self.chunk_samples.min(out.position_increment_rad.len());
        out.start_position_rad = start.position_rad;
        let mut previous = start.position_rad;
        let mut written = 0;
        let mut state = *start;
        self.planned_steps = 0;
        for k in 0..steps {
            let before = if k == 0 {
                start.position_rad
            } else {
                targets_rad[k - 1]
            };
            let mut input = self.input_from(&state);
            input.target_position = targets_rad[k];
            if let Some(after) = targets_rad.get(k + 1) {
                for j in 0..JOINT_COUNT {
                    let v_max = self.limits.velocity_max_rad_s[j] * THROUGH_VELOCITY_FRACTION;
                    input.target_velocity[j] =
                        ((after[j] - before[j]) / (2.0 * period_s)).clamp(-v_max, v_max);
                }
            }
            input.minimum_duration = period_s;
            let (result, _) = self.calculate(&input);
            if !result.is_ok() {
                return Err(result);
            }
            for i in 1..=per_step.min(capacity - written) {
                let t = if i == per_step {
                    period_s
                } else {
                    i as f64 * self.sample_period_s
                };
                let (p, v, _) = self.otg.at_time(t);
                write_sample(out, written, &mut previous, &p, &v);
                written += 1;
            }
            state = self.state_at(period_s);
            self.step_ends[k] = StepEnd {
                state,
                written,
                last_sample_rad: previous,
            };
            self.planned_steps = k + 1;
        }
        self.brake_after(&state, written, previous, out)?;
        // With no step planned the next cycle takes over where the plan starts.
        Ok(if steps == 0 {
            *start
        } else {
            self.step_ends[0].state
        })
    }

    /// The last [`along_chunk`](Self::along_chunk) plan cut to its first `steps` steps and
    /// braked from there: what `along_chunk` with `steps` writes, without planning the steps
    /// again. `steps` must be at least 1 and at most the plan's.
    pub fn shorten_chunk(
        &mut self,
        steps: usize,
        out: &mut ActionIncrements,
    ) -> Result<PlanStart, RuckigResult> {
        assert!(
            (1..=self.planned_steps).contains(&steps),
            "shorten_chunk: {steps} steps of {}",
            self.planned_steps
        );
        let end = self.step_ends[steps - 1];
        self.planned_steps = steps;
        self.brake_after(&end.state, end.written, end.last_sample_rad, out)?;
        Ok(self.step_ends[0].state)
    }

    /// The brake after a chunk's steps (`written` samples so far, the last at `previous`), so
    /// that a driver that gets no further message comes to rest.
    fn brake_after(
        &mut self,
        state: &PlanStart,
        mut written: usize,
        mut previous: [f64; JOINT_COUNT],
        out: &mut ActionIncrements,
    ) -> Result<(), RuckigResult> {
        let capacity = self.chunk_samples.min(out.position_increment_rad.len());
        let (result, duration) = self.calculate(&self.brake_input(state));
        if !result.is_ok() {
            return Err(result);
        }
        let mut t = 0.0;
        while t < duration && written < capacity {
            t += self.sample_period_s;
            let (p, v, _) = self.otg.at_time(t.min(duration));
            let v = if t >= duration { [0.0; JOINT_COUNT] } else { v };
            write_sample(out, written, &mut previous, &p, &v);
            written += 1;
        }
        out.sample_count = written as u32;
        Ok(())
    }

    /// The planned state of the last trajectory (a plan or a brake; brake paths have their own)
    /// at `time_s`.
    pub fn state_at(&self, time_s: f64) -> PlanStart {
        let (p, v, a) = self.otg.at_time(time_s);
        PlanStart {
            position_rad: p,
            velocity_rad_s: v,
            acceleration_rad_s2: a,
        }
    }

    /// Brakes from the measured velocity to standstill, each joint as fast as it can.
    pub fn brake(&mut self, measured: &JointState, out: &mut ActionIncrements) -> Result<f64, RuckigResult> {
        let duration_s = self.plan_brake(measured)?;
        self.write_planned(measured, out);
        Ok(duration_s)
    }

    /// [`brake`](Self::brake) without writing (see [`plan_to_target`](Self::plan_to_target)).
    pub fn plan_brake(&mut self, measured: &JointState) -> Result<f64, RuckigResult> {
        let input = self.brake_input(&PlanStart::measured(measured));
        self.plan(&input)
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
        let from = self.state_at(from_s);
        self.brake_path_from(&from, stride_s, path)
    }

    /// [`brake_path`](Self::brake_path) from the state `from`.
    pub fn brake_path_from(
        &mut self,
        from: &PlanStart,
        stride_s: f64,
        path: &mut [[f64; JOINT_COUNT]],
    ) -> Result<usize, RuckigResult> {
        if path.is_empty() {
            return Ok(0);
        }
        self.calculations += 1;
        let (result, duration) = self.brake_otg.calculate(&self.brake_input(from));
        if !result.is_ok() {
            return Err(result);
        }
        let stride_s = stride_s.max(duration / path.len() as f64);
        let mut n = 0;
        let mut t = stride_s;
        while t < duration && n + 1 < path.len() {
            path[n] = self.brake_otg.at_time(t).0;
            n += 1;
            t += stride_s;
        }
        path[n] = self.brake_otg.at_time(duration).0;
        Ok(n + 1)
    }

    /// Position of the last planned trajectory (a plan or a brake) at `time_s`;
    /// at its duration, where it comes to rest.
    pub fn position_at(&self, time_s: f64) -> [f64; JOINT_COUNT] {
        self.otg.at_time(time_s).0
    }

    /// Calculates the trajectory of `input`; returns its duration.
    fn plan(&mut self, input: &RuckigInput<JOINT_COUNT>) -> Result<f64, RuckigResult> {
        let (result, duration) = self.calculate(input);
        if result.is_ok() {
            Ok(duration)
        } else {
            Err(result)
        }
    }

    /// Writes the message's samples of the last planned trajectory (a brake or a plan to a
    /// target, from `measured`) into `out`: start position, increments, velocities and the
    /// sample count.
    pub fn write_planned(&self, measured: &JointState, out: &mut ActionIncrements) {
        out.start_position_rad = measured.position_rad;
        let mut previous = measured.position_rad;
        let n = self.samples.min(out.position_increment_rad.len());
        for k in 0..n {
            let (p, v, _) = self.otg.at_time((k + 1) as f64 * self.sample_period_s);
            write_sample(out, k, &mut previous, &p, &v);
        }
        out.sample_count = n as u32;
    }

    /// The configurations [`write_planned`](Self::write_planned) would command, every
    /// `stride`-th sample and the last one (as [`commanded_path`] reads them from a message);
    /// returns how many were written to `path`.
    pub fn planned_path(&self, stride: usize, path: &mut [[f64; JOINT_COUNT]]) -> usize {
        let stride = stride.max(1);
        let mut written = 0;
        for k in 0..self.samples {
            if ((k + 1) % stride == 0 || k + 1 == self.samples) && written < path.len() {
                path[written] = self.otg.at_time((k + 1) as f64 * self.sample_period_s).0;
                written += 1;
            }
        }
        written
    }
}

/// Writes sample `k` of `out` (position `p`, velocity `v`) as the increment from `previous`,
/// which becomes `p`.
fn write_sample(
    out: &mut ActionIncrements,
    k: usize,
    previous: &mut [f64; JOINT_COUNT],
    p: &[f64; JOINT_COUNT],
    v: &[f64; JOINT_COUNT],
) {
    for j in 0..JOINT_COUNT {
        out.position_increment_rad[k][j] = p[j] - previous[j];
    }
    out.velocity_rad_s[k] = *v;
    *previous = *p;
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
