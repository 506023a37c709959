#!/usr/bin/env python3
"""Example outside policy using dgvd as its real-time safety and time-parameterization layer.

A policy (a VLA server, ACT, teleoperation, a scripted expert) computes ΔΠ chunks at its own
rate and publishes them as ActionProposal on `<namespace>/action_proposal`; dgvd, started
with `planner.source = "proposal"`, runs the newest one through its safety filter and ruckig
and publishes ActionIncrements for the arm drivers. Step k of a chunk is the change of the
planned joint position over the k-th planning period after the joint state the chunk was
computed from (relative to that state's commanded position); a chunk computed from an older
state is re-aligned by dgvd, which skips the steps already elapsed.

This example plays both the policy (a slow swing of arm 0's shoulder, 5 Hz proposals of 16
steps) and a driver that reports joint states following dgvd's plans, and prints what dgvd
does:

    printf '[planner]\\nsource = "proposal"\\n' > /tmp/proposal.toml
    target/release/dgvd --config /tmp/proposal.toml &
    .venv/bin/python tools/python/example_policy.py --seconds 3

Exits non-zero when dgvd planned no motion from the proposals.
"""
import argparse
import math
import sys
import time

import iceoryx2 as iox
import numpy as np

import dgv_ipc

HOME = np.tile([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785], 2)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--namespace", default="dgv")
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--rate-hz", type=float, default=20.0, help="dgvd's daemon.rate_hz (the step period)")
    p.add_argument("--policy-hz", type=float, default=5.0, help="how often the policy proposes")
    args = p.parse_args()
    period_s = 1.0 / args.rate_hz

    iox.set_log_level_from_env_or(iox.LogLevel.Error)
    node = dgv_ipc.node()
    joints = dgv_ipc.publisher(node, args.namespace, dgv_ipc.JointState)
    tasks = dgv_ipc.publisher(node, args.namespace, dgv_ipc.TaskCommand)
    proposals = dgv_ipc.publisher(node, args.namespace, dgv_ipc.ActionProposal)
    plans = dgv_ipc.subscriber(node, args.namespace, dgv_ipc.ActionIncrements)
    time.sleep(0.2)

    task = dgv_ipc.TaskCommand()
    task.sequence, task.timestamp_ns, task.task_id = 1, dgv_ipc.monotonic_ns(), 9
    task.command, task.arms = dgv_ipc.TASK_START, dgv_ipc.ARM_BOTH
    task.set_instruction("swing the left shoulder")
    tasks.send_copy(task)

    # The driver: it follows dgvd's newest plan (1 kHz samples from t0) and reports its point.
    plan = None  # (t_received, positions, velocities)
    commanded, velocity = HOME.copy(), np.zeros(14)
    statuses, moved, sequence, proposal_sequence = {}, 0.0, 0, 0
    next_proposal = time.monotonic()
    end = time.monotonic() + args.seconds
    while time.monotonic() < end:
        now = time.monotonic()
        if plan is not None:
            t_received, positions, velocities = plan
            k = min(int((now - t_received) * 1000), len(positions) - 1)
            commanded, velocity = positions[k], velocities[k]
        sequence += 1
        state = dgv_ipc.JointState()
        state.sequence, state.timestamp_ns = sequence, dgv_ipc.monotonic_ns()
        for j in range(14):
            state.position_rad[j] = state.commanded_position_rad[j] = float(commanded[j])
            state.velocity_rad_s[j] = state.commanded_velocity_rad_s[j] = float(velocity[j])
        state.arm_valid[0] = state.arm_valid[1] = 1
        state.commanded_valid[0] = state.commanded_valid[1] = 1
        if now >= next_proposal:
            # The policy: 16 steps of a 0.2 rad swing of arm 0's shoulder at 0.25 Hz.
            proposal_sequence += 1
            m = dgv_ipc.ActionProposal()
            m.sequence, m.timestamp_ns, m.joint_state_sequence = proposal_sequence, dgv_ipc.monotonic_ns(), sequence
            m.source_id, m.step_period_ns = 42, int(round(period_s * 1e9))
            steps = np.zeros((16, 14))
            w = 2 * math.pi * 0.25
            t = now - (end - args.seconds)
            for k in range(16):
                steps[k, 0] = 0.2 * (math.sin(w * (t + (k + 1) * period_s)) - math.sin(w * (t + k * period_s)))
            m.set_steps(steps)
            proposals.send_copy(m)
            next_proposal += 1.0 / args.policy_hz
        joints.send_copy(state)
        while (sample := plans.receive()) is not None:
            msg = sample.payload().contents
            key = f"{dgv_ipc.PLANNER_STATUS.get(msg.status)}/{dgv_ipc.STATUS_REASON.get(msg.reason)}"
            statuses[key] = statuses.get(key, 0) + 1
            n = int(msg.sample_count)
            if n:
                inc = np.array([msg.position_increment_rad[i][:] for i in range(n)])
                positions = np.array(msg.start_position_rad[:]) + np.cumsum(inc, axis=0)
                velocities = np.array([msg.velocity_rad_s[i][:] for i in range(n)])
                plan = (time.monotonic(), positions, velocities)
                if msg.status == 1:
                    moved = max(moved, float(np.abs(positions[:, 0] - HOME[0]).max()))
        time.sleep(0.005)
    print(f"dgvd statuses: {statuses}; arm 0 shoulder swung up to {moved:.3f} rad")
    return 0 if moved > 0.01 else 1


if __name__ == "__main__":
    sys.exit(main())
