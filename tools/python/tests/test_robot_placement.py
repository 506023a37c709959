"""Every task and layout the bridge runs gives dgvd a URDF whose arm bases stand where robosuite
puts them: the base joints' origins equal robosuite's base bodies (position and yaw), read off
env.sim for each of the four tasks in both layouts.

    .venv/bin/python -m unittest tools/python/tests/test_robot_placement.py
"""
import math
import pathlib
import sys
import unittest
import xml.etree.ElementTree as ET

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "tools" / "python"))
from dgv_sim import env as simenv  # noqa: E402


def urdf_bases(path):
    """(x, y, z, yaw) of arm0's and arm1's base joints."""
    joints = {j.get("name"): j for j in ET.parse(path).getroot().iter("joint")}
    bases = []
    for arm in ("arm0", "arm1"):
        origin = joints[f"{arm}_base_joint"].find("origin")
        xyz = [float(v) for v in origin.get("xyz").split()]
        roll, pitch, yaw = (float(v) for v in origin.get("rpy").split())
        assert roll == 0.0 and pitch == 0.0, f"{path}: {arm} base is not upright"
        bases.append((*xyz, yaw))
    return bases


def robosuite_bases(env):
    bases = []
    for robot in env.robots:
        body = env.sim.model.body_name2id(robot.robot_model.root_body)
        w, x, y, z = env.sim.data.body_xquat[body]
        assert abs(x) < 1e-9 and abs(y) < 1e-9, "robosuite base is not upright"
        bases.append((*env.sim.data.body_xpos[body], 2.0 * math.atan2(z, w)))
    return bases


class RobotPlacementTest(unittest.TestCase):
    def test_every_task_and_layout_has_a_urdf_with_robosuites_base_placements(self):
        for task in simenv.TASKS:
            for layout in simenv.LAYOUTS:
                with self.subTest(task=task, layout=layout):
                    path = ROOT / "configs" / simenv.robot_urdf(task, layout)
                    self.assertTrue(path.exists(), path)
                    env = simenv.make_env(task, layout, seed=0)
                    env.reset()
                    expected = robosuite_bases(env)
                    env.close()
                    for arm, (ours, theirs) in enumerate(zip(urdf_bases(path), expected)):
                        np.testing.assert_allclose(ours[:3], theirs[:3], atol=1e-6, err_msg=f"{path.name} arm{arm} position")
                        dyaw = (ours[3] - theirs[3] + math.pi) % (2 * math.pi) - math.pi
                        self.assertLess(abs(dyaw), 1e-6, f"{path.name} arm{arm} yaw {ours[3]} vs {theirs[3]}")

    def test_a_urdf_with_a_base_moved_4_cm_is_caught(self):
        # The check itself, on the mistake it exists for: TwoArmPegInHole run on the TwoArmLift
        # file (bases at ±0.56 m instead of ±0.6 m).
        env = simenv.make_env("TwoArmPegInHole", "opposed", seed=0)
        env.reset()
        expected = robosuite_bases(env)
        env.close()
        lift = urdf_bases(ROOT / "configs" / simenv.robot_urdf("TwoArmLift", "opposed"))
        self.assertGreater(abs(lift[0][1] - expected[0][1]), 0.03)


if __name__ == "__main__":
    unittest.main()
