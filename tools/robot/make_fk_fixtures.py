#!/usr/bin/env python3
"""Forward-kinematics fixtures from an independent implementation: robosuite 1.5.2's MuJoCo
model of the two Pandas (TwoArmLift and TwoArmHandover, "opposed" and "parallel"). For random joint
configurations within the limits it sets qpos, runs mj_forward and records the world pose of
every link body. The Rust FK test (daemon/tests/kinematics_fixtures.rs) compares against these.

    .venv/bin/python tools/robot/make_fk_fixtures.py   # rewrites configs/robots/fixtures/*.json
"""
import json
import pathlib

import numpy as np
import robosuite as suite

Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
CONFIGS_PER_LAYOUT = 40
# Our link name -> robosuite body name (per arm index a).
BODIES = {f"link{i}": f"robot{{a}}_link{i}" for i in range(8)}
BODIES["hand"] = "robot{a}_right_hand"


def main():
    out_dir = pathlib.Path(__file__).resolve().parents[2] / "configs" / "robots" / "fixtures"
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(20261212)
    for task, layout, name in [("TwoArmLift", "opposed", "opposed"), ("TwoArmLift", "parallel", "parallel"),
                               ("TwoArmHandover", "opposed", "handover_opposed"),
                               ("TwoArmHandover", "parallel", "handover_parallel")]:
        env = suite.make(
            task, robots=["Panda", "Panda"], env_configuration=layout,
            has_renderer=False, has_offscreen_renderer=False, use_camera_obs=False, control_freq=20,
        )
        env.reset()
        sim = env.sim
        cases = []
        for _ in range(CONFIGS_PER_LAYOUT):
            q = [float(rng.uniform(lo, hi)) for _ in range(2) for lo, hi in zip(Q_MIN, Q_MAX)]
            for a, robot in enumerate(env.robots):
                sim.data.qpos[robot._ref_joint_pos_indexes] = q[7 * a: 7 * a + 7]
            sim.forward()
            frames = {}
            for a in range(2):
                for ours, theirs in BODIES.items():
                    bid = sim.model.body_name2id(theirs.format(a=a))
                    pos = sim.data.body_xpos[bid]
                    quat = sim.data.body_xquat[bid]  # w x y z
                    frames[f"arm{a}_{ours}"] = [float(v) for v in list(pos) + list(quat)]
            cases.append({"q_rad": q, "frames_xyz_wxyz": frames})
        doc = {
            "source": f"robosuite 1.5.2 / MuJoCo, {task}, env_configuration={layout}",
            "generator": "tools/robot/make_fk_fixtures.py",
            "cases": cases,
        }
        (out_dir / f"fk_robosuite_{name}.json").write_text(json.dumps(doc, indent=1) + "\n")
        env.close()


if __name__ == "__main__":
    main()
