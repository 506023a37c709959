"""The simulated arm driver: executes dgvd's `ActionIncrements` the way a Panda driver executes a
joint trajectory, and the ΔΠ chunks the scripted experts propose.

`TrajectoryDriver` takes each message as the trajectory it is (samples at the driver's rate,
position and velocity) and, at every MuJoCo substep (robosuite steps its physics at 500 Hz),
commands the trajectory's point at that instant the way a Panda joint impedance controller
with model feed-forward does: τ = M(q)·q̈_d + bias(q, q̇) − passive(q, q̇) + K·(q_d − q) +
D·(q̇_d − q̇), with stiff joint impedance gains (K 2400 … 200 Nm/rad, D 100 … 20 Nm·s/rad), on
the arm actuators (robosuite's own controller still runs the grippers). In free motion the
feed-forward carries the arm along the trajectory; in contact the arm yields like a real Panda
instead of saturating its motors against what it touches. A missed message is not a hold: the
driver goes on through the last message's samples (which end in dgvd's brake), then holds the
last point, as a real driver does. It reports the point it commands (`commanded`, the
`JointState.commanded_*` fields) and the tracking error, measured minus commanded position.

`chunk_towards` turns a joint target (the decision the experts compute each step) into a ΔΠ
chunk (see `ActionIncrements` in ipc/src/messages.rs): a straight path from the plan's start
position that covers the offset to the target evenly over `DECISION_PERIODS` periods, each step
capped at `DECISION_SPEED_FRACTION` of the Panda's velocity limit. It does not depend on the
velocity of whoever drives: continuity from the commanded velocity is ruckig's job in dgvd (and
the Hermite segment's in `local_message`), so the chunk, the demonstrations' label, is a
function of the start position and the decision alone (docs/labels.md).
"""
import mujoco
import numpy as np

from . import env as simenv

# Panda limits per joint, as in the URDFs (tools/robot/make_dual_panda_urdf.py), both arms.
VELOCITY_MAX_RAD_S = np.tile([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61], 2)
ACCELERATION_MAX_RAD_S2 = np.tile([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0], 2)

# Joint impedance per joint, both arms: four times the stiffness of libfranka's joint impedance
# example (600 … 50 Nm/rad), twice its damping. With those gains a grasped pot's weight bent
# the arms by up to 10 mrad; with these, the experts' episodes track within 2.5–3.6 mrad (p99)
# and an arm pressed against something still yields.
STIFFNESS_NM_RAD = np.tile([2400.0, 2400.0, 2400.0, 2400.0, 1000.0, 600.0, 200.0], 2)
DAMPING_NMS_RAD = np.tile([100.0, 100.0, 100.0, 40.0, 40.0, 40.0, 20.0], 2)


class TrajectoryDriver:
    """Tracks dgvd's 1 kHz trajectories on both arms of a robosuite env (see the module doc)."""

    def __init__(self, env, stiffness=STIFFNESS_NM_RAD, damping=DAMPING_NMS_RAD, skip_arm_controllers=True):
        self.env = env
        if skip_arm_controllers:
            # robosuite's own arm controllers would compute torques at every substep that
            # `_pre_action` then overwrites: only the grippers' controllers run.
            for robot in env.robots:
                for arm in robot.arms:
                    robot._enabled_parts[arm] = False
        self.stiffness, self.impedance_damping = np.asarray(stiffness), np.asarray(damping)
        self.qpos_idx = np.concatenate([r._ref_joint_pos_indexes for r in env.robots])
        self.qvel_idx = np.concatenate([r._ref_joint_vel_indexes for r in env.robots])
        self.actuators = np.concatenate([r._ref_arm_joint_actuator_indexes for r in env.robots])
        model = env.sim.model
        self.ctrl_low = model.actuator_ctrlrange[self.actuators, 0].copy()
        self.ctrl_high = model.actuator_ctrlrange[self.actuators, 1].copy()
        self._full_m = np.zeros((model.nv, model.nv))
        self.substep_s = float(model.opt.timestep)
        q = simenv.joint_positions(env)
        # Until the first message the driver holds where the arms are.
        self.commanded = (q.copy(), np.zeros(14), np.zeros(14))
        self._times = np.array([0.0])
        self._positions = q[None, :].copy()
        self._velocities = np.zeros((1, 14))
        self._elapsed_s = 0.0
        self.errors_rad = []  # per substep, the largest |measured − commanded| over the 14 joints
        self.saturated_substeps = 0
        self._substep = 0
        self._original_pre_action = env._pre_action
        env._pre_action = self._pre_action

    def accept(self, start_rad, increments_rad, velocities_rad_s, sample_period_s):
        """A new message: its samples replace what is left of the last one from now on."""
        n = len(increments_rad)
        self._times = np.arange(n + 1) * sample_period_s
        self._positions = np.vstack([start_rad, np.asarray(start_rad) + np.cumsum(increments_rad, axis=0)]) if n else \
            np.asarray(start_rad, dtype=float)[None, :]
        self._velocities = np.vstack([self.commanded[1], velocities_rad_s]) if n else np.zeros((1, 14))
        self._elapsed_s = 0.0

    def point(self, t_s):
        """The commanded position, velocity and acceleration `t_s` into the current message
        (linear between samples; past its end, its last position at rest)."""
        times = self._times
        if t_s > times[-1] + 1e-9:
            return self._positions[-1].copy(), np.zeros(14), np.zeros(14)
        if t_s >= times[-1] - 1e-9:
            return self._positions[-1].copy(), self._velocities[-1].copy(), np.zeros(14)
        k = int(np.searchsorted(times, t_s, side="right") - 1)
        h = times[k + 1] - times[k]
        w = (t_s - times[k]) / h
        p = (1 - w) * self._positions[k] + w * self._positions[k + 1]
        v = (1 - w) * self._velocities[k] + w * self._velocities[k + 1]
        a = (self._velocities[k + 1] - self._velocities[k]) / h
        return p, v, a

    def step(self, gripper_command):
        """One control step of the env (robosuite's substeps), tracking the trajectory."""
        q_hold = self.commanded[0]
        self._substep = 0
        simenv.step_joint_targets(self.env, q_hold, gripper_command)
        self._elapsed_s += self.substep_s * self._substep
        self.commanded = self.point(self._elapsed_s)

    def _pre_action(self, action, policy_step=False):
        # robosuite's controllers (the grippers) first, then the arm torques are ours.
        self._original_pre_action(action, policy_step)
        sim = self.env.sim
        t = self._elapsed_s + self._substep * self.substep_s
        p_d, v_d, a_d = self.point(t)
        q = sim.data.qpos[self.qpos_idx]
        qd = sim.data.qvel[self.qvel_idx]
        self.errors_rad.append(float(np.abs(q - p_d).max()))
        mujoco.mj_fullM(sim.model._model, self._full_m, sim.data.qM)
        m = self._full_m[np.ix_(self.qvel_idx, self.qvel_idx)]
        # qfrc_passive: MuJoCo's joint damping and what else the model applies passively (the
        # wrists carry ~1 Nm of it), which a driver with a good model compensates.
        tau = (m @ a_d + sim.data.qfrc_bias[self.qvel_idx] - sim.data.qfrc_passive[self.qvel_idx]
               + self.stiffness * (p_d - q) + self.impedance_damping * (v_d - qd))
        clipped = np.clip(tau, self.ctrl_low, self.ctrl_high)
        self.saturated_substeps += int(np.any(clipped != tau))
        sim.data.ctrl[self.actuators] = clipped
        self._substep += 1

    def tracking_error(self):
        """p50, p99 and max of the per-substep tracking error (rad) so far."""
        if not self.errors_rad:
            return dict(p50=float("nan"), p99=float("nan"), max=float("nan"))
        e = np.sort(np.array(self.errors_rad))
        def pick(p):
            return float(e[int(round((len(e) - 1) * p))])
        return dict(p50=pick(0.5), p99=pick(0.99), max=float(e[-1]))


# The proposal law (docs/labels.md): the offset to the decided target is covered evenly over
# this many periods ...
DECISION_PERIODS = 3
# ... each step at most this fraction of the velocity limit times the period.
DECISION_SPEED_FRACTION = 0.6


def chunk_towards(q_target, start_rad, horizon, period_s):
    """ΔΠ (horizon × 14, rad) from the plan's start position `start_rad` towards the joint target
    `q_target`: per joint, equal steps of (q_target − start) / `DECISION_PERIODS`, each capped at
    `DECISION_SPEED_FRACTION` · v_max · `period_s`, until the target is reached, then zero. No
    velocity enters: the same decision from the same start gives the same chunk whoever drives."""
    offset = np.asarray(q_target, dtype=float) - np.asarray(start_rad, dtype=float)
    cap = DECISION_SPEED_FRACTION * VELOCITY_MAX_RAD_S * period_s
    step = np.minimum(np.abs(offset) / DECISION_PERIODS, cap)
    remaining = np.abs(offset)
    steps = np.zeros((horizon, 14))
    for k in range(horizon):
        taken = np.minimum(step, remaining)
        steps[k] = np.sign(offset) * taken
        remaining = remaining - taken
    return steps


def local_message(start, steps, period_s, sample_s=0.001):
    """The trajectory through a ΔΠ chunk's first step that a driver executes without dgvd
    (the β-mixture of DAgger, expert development): cubic Hermite from the commanded point (p, v) to Π(T) at the
    chunk's central-difference velocity, sampled every `sample_s` — no limits, no safety filter."""
    p0, v0 = np.asarray(start[0]), np.asarray(start[1])
    p1 = p0 + steps[0]
    v1 = (steps[0] + steps[1]) / (2 * period_s) if len(steps) > 1 else np.zeros(14)
    n = int(round(period_s / sample_s))
    s = np.arange(1, n + 1)[:, None] / n
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    pos = h00 * p0 + h10 * period_s * v0 + h01 * p1 + h11 * period_s * v1
    dh00, dh10, dh01, dh11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    vel = (dh00 * p0 + dh01 * p1) / period_s + dh10 * v0 + dh11 * v1
    return np.diff(np.vstack([p0, pos]), axis=0), vel


def expert_step(driver, expert, horizon=8, period_s=1.0 / simenv.CONTROL_FREQ):
    """One control step of a scripted expert without dgvd: its target as a ΔΠ chunk, the
    chunk's first step executed by `driver`."""
    q_target, gripper = expert.act()
    start = driver.commanded
    driver.accept(start[0], *local_message(start, chunk_towards(q_target, start[0], horizon, period_s), period_s), 0.001)
    driver.step(gripper)
