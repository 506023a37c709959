#!/usr/bin/env python3
"""Example shared-memory client of dgvd in Python: plays an arm driver that publishes joint
states at 100 Hz, starts a task, and reads the action increments dgvd publishes back.

    target/release/dgvd &                       # in one shell
    .venv/bin/python tools/python/example_client.py --seconds 2

Exits non-zero when no increments arrived (so it doubles as a smoke test).
"""
import argparse
import sys
import time

import iceoryx2 as iox

import dgv_ipc

HOME = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--namespace", default="dgv")
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--instruction", default="lift the pot with both arms")
    args = parser.parse_args()

    iox.set_log_level_from_env_or(iox.LogLevel.Error)
    node = dgv_ipc.node()
    joint_pub = dgv_ipc.publisher(node, args.namespace, dgv_ipc.JointState)
    task_pub = dgv_ipc.publisher(node, args.namespace, dgv_ipc.TaskCommand)
    increments = dgv_ipc.subscriber(node, args.namespace, dgv_ipc.ActionIncrements)

    task = dgv_ipc.TaskCommand()
    task.sequence, task.timestamp_ns, task.task_id = 1, dgv_ipc.monotonic_ns(), 7
    task.command, task.arms = dgv_ipc.TASK_START, dgv_ipc.ARM_BOTH
    task.set_instruction(args.instruction)
    task_sent = False

    received, statuses, last_js = 0, {}, 0
    sequence = 0
    end = time.monotonic() + args.seconds
    while time.monotonic() < end:
        sequence += 1
        state = dgv_ipc.JointState()
        state.sequence, state.timestamp_ns = sequence, dgv_ipc.monotonic_ns()
        for j in range(dgv_ipc.JOINT_COUNT):
            state.position_rad[j] = HOME[j % 7]
        state.gripper_width_m[0] = state.gripper_width_m[1] = 0.04
        state.arm_valid[0] = state.arm_valid[1] = 1
        joint_pub.send_copy(state)
        if not task_sent and sequence > 20:
            task_pub.send_copy(task)
            task_sent = True
        while True:
            sample = increments.receive()
            if sample is None:
                break
            msg = sample.payload().contents
            received += 1
            last_js = msg.joint_state_sequence
            key = f"{dgv_ipc.PLANNER_STATUS.get(msg.status, msg.status)}/{dgv_ipc.STATUS_REASON.get(msg.reason, msg.reason)}"
            statuses[key] = statuses.get(key, 0) + 1
        time.sleep(0.01)

    print(f"published {sequence} joint states; received {received} ActionIncrements "
          f"(last computed from joint state #{last_js}); statuses {statuses}")
    return 0 if received > 0 and last_js > 0 else 1


if __name__ == "__main__":
    sys.exit(main())
