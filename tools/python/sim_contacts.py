#!/usr/bin/env python3
"""Where the simulated robot really touched: replays the measured joint states (arm joints and
finger opening) of recordings in MuJoCo and lists the deepest contact MuJoCo's own collision
geometry finds between a robot geom and a robot, mount or table geom, per pair of bodies.

dgvd's collision model is capsules that contain the simulated meshes, so a capsule distance
below zero need not be a contact; this says which ones were. Objects stay where reset put
them (the recordings carry priors, not poses), so contacts with them are not listed. Pairs
already in contact at reset are left out.

    .venv/bin/python tools/python/sim_contacts.py --task TwoArmHandover \\
        results/handover_main10_rec/DGV_*.mcap
"""
import argparse
import pathlib
import sys

import numpy as np

import dgv_ipc
from dgv_sim import env as simenv

# Body-name prefixes of what is listed (everything else, the task's objects, is not).
OWNERS = (("robot0_", "arm0"), ("gripper0_", "arm0"), ("robot1_", "arm1"), ("gripper1_", "arm1"),
          ("mount", "mount"), ("table", "table"))


def owner(name):
    """"arm0", "arm1", "mount", "table" or None for a body name."""
    return next((who for prefix, who in OWNERS if prefix in name), None)


class ContactProbe:
    """A task's MuJoCo model, posed at joint states one at a time."""

    def __init__(self, task, layout="opposed"):
        import mujoco

        self._mj = mujoco
        self.env = simenv.make_env(task, layout, seed=0)
        self.env.reset()
        self.model, self.data = self.env.sim.model._model, self.env.sim.data._data
        self.arm_joints = [i for r in self.env.robots for i in r._ref_joint_pos_indexes]
        self.fingers = [r._ref_gripper_joint_pos_indexes["right"] for r in self.env.robots]
        names = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, b) or "" for b in range(self.model.nbody)]
        self.body_of_geom = [names[b] for b in self.model.geom_bodyid]
        mujoco.mj_forward(self.model, self.data)
        self.at_reset = set(self._pairs())

    def _pairs(self):
        out = {}
        for k in range(self.data.ncon):
            c = self.data.contact[k]
            a, b = self.body_of_geom[c.geom1], self.body_of_geom[c.geom2]
            who = (owner(a), owner(b))
            if None in who or not any(w.startswith("arm") for w in who):
                continue
            key = tuple(sorted((a, b)))
            out[key] = min(out.get(key, np.inf), float(c.dist))
        return out

    def contacts(self, position_rad, gripper_width_m):
        """{(body, body): signed distance (m, negative: depth)} of the robot's contacts at
        this state, without the pairs in contact at reset."""
        self.data.qpos[self.arm_joints] = np.asarray(position_rad, dtype=float)
        for joints, width in zip(self.fingers, gripper_width_m):
            if joints is not None:
                self.data.qpos[joints] = [width / 2, -width / 2]
        self._mj.mj_forward(self.model, self.data)
        return {k: d for k, d in self._pairs().items() if k not in self.at_reset}

    def close(self):
        self.env.close()


def joint_states(path):
    """The JointState messages of one recording (a truncated one up to its last complete chunk)."""
    for _, _, data in dgv_ipc.recorded_messages(path, topics=["joint_state"]):
        yield dgv_ipc.JointState.from_buffer_copy(data)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", required=True, help=f"one of {', '.join(simenv.TASKS)}")
    p.add_argument("--layout", default="opposed")
    p.add_argument("--top", type=int, default=15, help="pairs listed")
    p.add_argument("files", nargs="+", help=".mcap recordings (dgv record, benchmark.py --record)")
    args = p.parse_args()
    if args.task not in simenv.TASKS:
        p.error(f"--task {args.task!r}: allowed {', '.join(simenv.TASKS)}")
    probe = ContactProbe(args.task, args.layout)
    deepest, states = {}, 0
    for path in sorted(args.files):
        for s in joint_states(path):
            states += 1
            for pair, dist in probe.contacts(s.position_rad[:14], s.gripper_width_m[:2]).items():
                if dist < deepest.get(pair, (np.inf, ""))[0]:
                    deepest[pair] = (dist, f"{pathlib.Path(path).name}, joint state {s.sequence}")
    probe.close()
    print(f"{len(args.files)} recordings, {states} measured states; {len(deepest)} body pairs in contact "
          f"(pairs touching at reset left out: {sorted(probe.at_reset) or 'none'})")
    for (a, b), (dist, where) in sorted(deepest.items(), key=lambda kv: kv[1][0])[: args.top]:
        print(f"  {dist * 1000:7.1f} mm  {a} – {b}  ({where})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
