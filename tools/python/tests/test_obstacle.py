"""The appearing obstacle (paper's perturbations): a real box in robosuite's physics that is put
on the table beside the target mid-episode and taken away later; the perception emulator reports
it only while it stands there, as a non-target obstacle; a target displacement keeps clear of it;
the scripted expert still lifts the pot; a task without a table refuses it, naming the task."""
import unittest

import numpy as np

from dgv_sim import env as simenv
from dgv_sim.driver import TrajectoryDriver, expert_step
from dgv_sim.expert import LiftExpert, eef_pos
from dgv_sim.perception import PerceptionEmulator, PerceptionSettings
from dgv_sim.perturb import ObstacleEvents, _lands_on_robot, displace_target, target_joint

QUIET = PerceptionSettings(position_noise_m=0.0, dropout=0.0, latency_steps=0, false_detection_rate=0.0)


def reported(env, task):
    msg = PerceptionEmulator(env, task, QUIET).observe()
    return [o for o in msg.objects[: msg.object_count] if o.id == 20]


class ObstacleTest(unittest.TestCase):
    def test_it_appears_beside_the_target_is_reported_while_there_and_vanishes(self):
        for task in simenv.OBSTACLE_TASKS:
            with self.subTest(task=task):
                env = simenv.make_env(task, "opposed", seed=4, obstacle=True)
                env.reset()
                events = ObstacleEvents(env, task, np.random.default_rng(4))
                self.assertEqual(reported(env, task), [], "parked: not in the priors")
                seen = {}
                for step in range(events.vanish_step + 1):
                    event = events.step(step)
                    if event:
                        seen[event] = step
                    if event == "appeared":
                        (obstacle,) = reported(env, task)
                        self.assertEqual(obstacle.target, 0)
                        np.testing.assert_allclose(list(obstacle.pose[:3]), events.position, atol=1e-6)
                        np.testing.assert_allclose(list(obstacle.box_m[3:6]), simenv.OBSTACLE_HALF_M)
                        target = np.array(env.sim.data.get_joint_qpos(target_joint(env, task))[:2])
                        self.assertGreaterEqual(np.linalg.norm(events.position[:2] - target),
                                                ObstacleEvents.TARGET_CLEARANCE_M)
                        for arm in range(2):
                            self.assertGreaterEqual(np.linalg.norm(events.position[:2] - eef_pos(env, arm)[:2]),
                                                    ObstacleEvents.HAND_CLEARANCE_M)
                        # It stands on the table: a physics step later it is still there.
                        env.sim.step()
                        np.testing.assert_allclose(env.sim.data.body_xpos[env.obstacle_body_id], events.position, atol=2e-3)
                self.assertEqual(seen, {"appeared": events.appear_step, "vanished": events.vanish_step})
                self.assertEqual(reported(env, task), [], "taken away: not in the priors any more")
                env.close()

    def test_a_target_displacement_keeps_clear_of_a_standing_obstacle(self):
        env = simenv.make_env("TwoArmLift", "opposed", seed=2, obstacle=True)
        rng = np.random.default_rng(2)
        for _ in range(10):
            env.reset()
            events = ObstacleEvents(env, "TwoArmLift", rng)
            events.step(events.appear_step)
            displace_target(env, "TwoArmLift", rng, keep_clear_of=events.position)
            pot = np.array(env.sim.data.get_joint_qpos(target_joint(env, "TwoArmLift"))[:2])
            self.assertGreaterEqual(np.linalg.norm(pot - events.position[:2]), 0.2 - 1e-9)
        env.close()

    def test_a_displaced_target_is_never_put_down_inside_a_hand(self):
        # Seed 102001's hands 30 steps in come down beside the handles, where the benchmark's
        # displacement happens: about half of the raw 5–15 cm moves land the pot on a hand.
        env = simenv.make_env("TwoArmLift", "opposed", seed=102001)
        env.reset()
        driver, expert = TrajectoryDriver(env), LiftExpert(env)
        for _ in range(30):
            expert_step(driver, expert)
        joint = target_joint(env, "TwoArmLift")
        start = np.array(env.sim.data.get_joint_qpos(joint))
        raw = [np.random.default_rng(k) for k in range(30)]
        raw_hits = sum(_lands_on_robot(env, joint, start, np.array([d * np.cos(a), d * np.sin(a), 0.0]))
                       for d, a in ((r.uniform(0.05, 0.15), r.uniform(0, 2 * np.pi)) for r in raw))
        self.assertGreater(raw_hits, 5, "the state puts hands beside the pot")
        state = (env.sim.data.qpos.copy(), env.sim.data.qvel.copy())
        for k in range(20):
            env.sim.data.qpos[:], env.sim.data.qvel[:] = state
            env.sim.forward()
            delta = displace_target(env, "TwoArmLift", np.random.default_rng(k))
            self.assertFalse(_lands_on_robot(env, joint, start, delta), f"draw {k}: {delta}")
        env.close()

    def test_the_scripted_expert_lifts_the_pot_with_the_obstacle(self):
        env = simenv.make_env("TwoArmLift", "opposed", seed=6, obstacle=True, horizon=260)
        env.reset()
        events = ObstacleEvents(env, "TwoArmLift", np.random.default_rng(6))
        expert = LiftExpert(env)
        driver = TrajectoryDriver(env)
        for step in range(250):
            events.step(step)
            expert_step(driver, expert)
            if env._check_success():
                break
        self.assertTrue(events.appeared)
        self.assertTrue(env._check_success(), f"not lifted in 250 steps (phase {expert.phase})")
        env.close()

    def test_a_task_without_a_table_refuses_it_naming_the_task(self):
        with self.assertRaisesRegex(ValueError, "TwoArmPegInHole"):
            simenv.make_env("TwoArmPegInHole", "opposed", seed=0, obstacle=True)


if __name__ == "__main__":
    unittest.main()
