"""DAgger's Lift labeller is a function of the state alone: driven without dgvd (robosuite's real
physics, the simulated driver), a fresh `LiftStateExpert` built at any step labels exactly what
the one that drove the episode labels, it closes a gripper only with the hand at its handle,
and it lifts the pot (robosuite's success check)."""
import pathlib
import sys
import unittest

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from dgv_sim import env as simenv  # noqa: E402
from dgv_sim.driver import TrajectoryDriver, expert_step  # noqa: E402
from dgv_sim.expert import LiftStateExpert, eef_pos  # noqa: E402


class LiftStateExpertTest(unittest.TestCase):
    def test_the_label_depends_on_the_state_only_and_the_grippers_close_at_the_handles(self):
        env = simenv.make_env("TwoArmLift", "opposed", seed=3, horizon=400)
        env.reset()
        expert, driver = LiftStateExpert(env), TrajectoryDriver(env)
        phases, success = set(), False
        for step in range(300):
            q_target, grip = expert.act()
            fresh_target, fresh_grip = LiftStateExpert(env).act()
            np.testing.assert_array_equal(q_target, fresh_target, err_msg=f"step {step}")
            np.testing.assert_array_equal(grip, fresh_grip, err_msg=f"step {step}")
            phases.add(expert.phase)
            handles = expert.handles()
            for arm in range(2):
                if grip[arm] > 0 and not all(expert.held()):
                    self.assertLess(np.linalg.norm(eef_pos(env, arm) - handles[arm]), 0.02, f"step {step}, arm {arm}")
            expert_step(driver, expert)
            if env._check_success():
                success = True
                break
        env.close()
        self.assertTrue(success, f"phases seen: {sorted(phases)}")
        self.assertIn("lift/lift", phases)


if __name__ == "__main__":
    unittest.main()
