"""The Lift expert turns each hand to the handle by whichever of the two finger-symmetric turns
leaves the wrist nearer the middle of its range: a choice that does not flip between two
directions for hands whose needed turn is near a quarter turn (what a policy of the state
cannot copy), and that keeps the wrist away from its limits."""
import unittest

import numpy as np

from dgv_sim import env as simenv
from dgv_sim.expert import LiftExpert, eef_mat, finger_turn, turned_by


def wrist(env, i):
    """Robot i's last joint: position (rad), range and the sign of its axis's world z."""
    model, data = env.sim.model._model, env.sim.data._data
    joint = env.sim.model.joint_name2id(env.robots[i].robot_joints[-1])
    return float(data.qpos[model.jnt_qposadr[joint]]), model.jnt_range[joint], np.sign(data.xaxis[joint][2])


def turn_of(before, after):
    """The turn about world z (rad) from rotation `before` to `after`."""
    r = after @ before.T
    return float(np.arctan2(r[1, 0], r[0, 0]))


class LiftExpertWristTest(unittest.TestCase):
    def test_the_grasp_turn_leaves_the_wrist_nearer_its_middle_than_the_other_symmetric_turn(self):
        differed = 0
        for seed in range(6):
            env = simenv.make_env("TwoArmLift", "opposed", seed=seed)
            env.reset()
            expert = LiftExpert(env)
            handles = expert.handles()
            centre = np.array(env.sim.data.site_xpos[env.pot_center_id])
            for i in range(2):
                mat = eef_mat(env, i)
                chosen = turn_of(mat, expert.grasp_orientation(i, handles[i]))
                smaller = finger_turn(mat, handles[i][:2] - centre[:2])
                other = smaller - np.pi if smaller > 0 else smaller + np.pi
                self.assertTrue(min(abs(chosen - smaller), abs(chosen - other)) < 1e-9, (seed, i, chosen, smaller))
                # Both turns put the fingers across the handle bar.
                for turn in (smaller, other):
                    fingers = turned_by(mat, turn)[:2, 0]
                    across = (handles[i][:2] - centre[:2]) / np.linalg.norm(handles[i][:2] - centre[:2])
                    self.assertAlmostEqual(abs(float(fingers @ across) / np.linalg.norm(fingers)), 1.0, places=6)
                q, (lo, hi), sign = wrist(env, i)
                middle = 0.5 * (lo + hi)
                unchosen = other if abs(chosen - smaller) < 1e-9 else smaller
                self.assertLessEqual(abs(q + sign * chosen - middle), abs(q + sign * unchosen - middle), (seed, i))
                differed += abs(chosen - smaller) > 1e-9
            env.close()
        # On these seeds the smaller turn would have taken some wrists the other way.
        self.assertGreater(differed, 0)


if __name__ == "__main__":
    unittest.main()
