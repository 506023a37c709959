"""The simulated arm driver (dgv_sim.driver): it tracks a 1 kHz trajectory at every physics
substep in a real robosuite episode, continues a message it got no successor for, and the
experts' ΔΠ chunks mean what ActionIncrements says."""
import unittest

import numpy as np

from dgv_sim import env as simenv
from dgv_sim.driver import TrajectoryDriver, chunk_towards, expert_step, local_message
from dgv_sim.expert import LiftExpert

PERIOD_S = 1.0 / simenv.CONTROL_FREQ


def smooth_message(home, t0_s, seconds, amplitude=0.3, hz=0.5):
    """A smooth joint trajectory, every joint home + A·(1 − cos ωt) (at rest at t = 0), sampled
    at 1 kHz from `t0_s`: its increments, velocities and start."""
    w = 2 * np.pi * hz
    t = t0_s + np.arange(1, int(seconds * 1000) + 1) * 1e-3
    start = home + amplitude * (1 - np.cos(w * t0_s))
    pos = home + amplitude * (1 - np.cos(w * t))[:, None]
    vel = np.tile((amplitude * w * np.sin(w * t))[:, None], (1, 14))
    return np.diff(np.vstack([start, pos]), axis=0), vel, start


class TrajectoryDriverTest(unittest.TestCase):
    def test_the_driver_tracks_a_moving_trajectory_within_5_mrad_in_robosuite(self):
        env = simenv.make_env("TwoArmLift", "opposed", seed=0)
        env.reset()
        driver = TrajectoryDriver(env)
        home = simenv.joint_positions(env)
        # One message per control step, as dgvd sends them, each from the driver's own point.
        for step in range(30):  # 1.5 s: the sines are at 0.3 rad
            increments, velocities, start = smooth_message(home, step * PERIOD_S, 0.1)
            driver.accept(start, increments, velocities, 1e-3)
            driver.step([0.0, 0.0])
        e = driver.tracking_error()
        self.assertLess(e["p99"], 0.005, e)
        # The arms really moved (0.3·(1 − cos) rad), and to where the trajectory says.
        travelled = np.abs(simenv.joint_positions(env) - home).max()
        self.assertGreater(travelled, 0.2)
        np.testing.assert_allclose(simenv.joint_positions(env), driver.commanded[0], atol=0.005)

    def test_a_driver_without_a_new_message_goes_on_through_the_last_then_holds(self):
        env = simenv.make_env("TwoArmLift", "opposed", seed=0)
        env.reset()
        driver = TrajectoryDriver(env)
        start = driver.commanded[0]
        # 100 ms at 0.2 rad/s on joint 0, then at rest: two control steps execute all of it.
        increments = np.zeros((100, 14))
        increments[:, 0] = 0.2e-3
        velocities = np.zeros((100, 14))
        velocities[:99, 0] = 0.2
        driver.accept(start, increments, velocities, 1e-3)
        driver.step([0.0, 0.0])
        np.testing.assert_allclose(driver.commanded[0][0], start[0] + 0.01, atol=1e-9)
        self.assertAlmostEqual(driver.commanded[1][0], 0.2)
        driver.step([0.0, 0.0])
        driver.step([0.0, 0.0])
        np.testing.assert_allclose(driver.commanded[0][0], start[0] + 0.02, atol=1e-9)
        self.assertEqual(driver.commanded[1][0], 0.0)

    def test_an_experts_chunk_heads_for_its_target_within_the_limits(self):
        start = (np.zeros(14), np.zeros(14))
        target = np.full(14, 0.1)
        steps = chunk_towards(target, start[0], 8, PERIOD_S)
        path = np.cumsum(steps, axis=0)
        self.assertTrue(np.all(np.diff(path[:, 0]) >= 0), "monotonic towards the target")
        self.assertLess(abs(path[-1, 0] - 0.1), 0.02)
        self.assertTrue(np.all(np.abs(steps) / PERIOD_S <= 2.175))
        # Executed locally, one period moves by the chunk's first step.
        increments, velocities = local_message(start, steps, PERIOD_S)
        np.testing.assert_allclose(increments.sum(axis=0), steps[0], atol=1e-12)

    def test_the_lift_expert_lifts_the_pot_through_the_driver(self):
        env = simenv.make_env("TwoArmLift", "opposed", seed=3, horizon=260)
        env.reset()
        expert = LiftExpert(env)
        driver = TrajectoryDriver(env)
        for _ in range(250):
            expert_step(driver, expert)
            if env._check_success():
                break
        self.assertTrue(env._check_success(), f"last phase {expert.phase}")
        # The decision chunks start each phase at a third of the offset per period, with no
        # ramp from rest: the largest errors (14–17 mrad on seeds 3–5) come in the first steps
        # of the approach and of the descent; elsewhere the arms track within 5 mrad.
        self.assertLess(driver.tracking_error()["p99"], 0.02, driver.tracking_error())
        self.assertLess(driver.tracking_error()["p50"], 0.002, driver.tracking_error())

    def test_skipping_robosuites_arm_controllers_changes_nothing_the_physics_does(self):
        # Their torques are overwritten at every substep; only the time they took is saved.
        runs = []
        for skip in (False, True):
            env = simenv.make_env("TwoArmLift", "opposed", seed=5)
            env.reset()
            expert, driver = LiftExpert(env), TrajectoryDriver(env, skip_arm_controllers=skip)
            states, fingers = [], np.concatenate([r._ref_gripper_joint_pos_indexes["right"] for r in env.robots])
            for _ in range(100):  # through the grasp: the grippers' controllers still run
                expert_step(driver, expert)
                states.append(np.array(env.sim.data.qpos))
            runs.append(np.array(states))
            env.close()
        np.testing.assert_array_equal(runs[0], runs[1])
        self.assertGreater(float(np.ptp(runs[1][:, fingers], axis=0).min()), 0.005, "every finger moved")


if __name__ == "__main__":
    unittest.main()
