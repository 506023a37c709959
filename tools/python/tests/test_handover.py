"""TwoArmHandover pieces: the scripted expert hands the hammer over in robosuite's physics,
the perturbation keeps the hammer on the (narrow) table, and the perception emulator reports
the handle, the head and the table where the simulator has them."""
import unittest

import numpy as np

from dgv_sim import env as simenv
from dgv_sim.driver import TrajectoryDriver, expert_step
from dgv_sim.expert import HandoverExpert
from dgv_sim.perception import AFF, PerceptionEmulator, PerceptionSettings
from dgv_sim.perturb import displace_target, table_half_extent

QUIET = PerceptionSettings(position_noise_m=0.0, dropout=0.0, latency_steps=0, false_detection_rate=0.0)


class HandoverTest(unittest.TestCase):
    def test_scripted_expert_hands_the_hammer_over_to_arm_1(self):
        env = simenv.make_env("TwoArmHandover", "opposed", seed=101, horizon=310)
        env.reset()
        expert = HandoverExpert(env)
        driver = TrajectoryDriver(env)
        for _step in range(300):
            expert_step(driver, expert)
            if env._check_success():
                break
        self.assertTrue(env._check_success(), f"no handover in 300 steps (last phase {expert.phase})")
        arm0_grasps, arm1_grasps_handle, _, _ = env._get_task_info()
        self.assertTrue(arm1_grasps_handle and not arm0_grasps)

    def test_displacement_keeps_the_hammer_on_the_table(self):
        env = simenv.make_env("TwoArmHandover", "opposed", seed=3)
        rng = np.random.default_rng(0)
        centre, half = np.array(env.table_offset[:2]), table_half_extent(env)
        for _ in range(20):
            env.reset()
            delta = displace_target(env, "TwoArmHandover", rng)
            self.assertGreaterEqual(np.linalg.norm(delta), 0.05 - 1e-9)
            pos = np.array(env.sim.data.get_joint_qpos(env.hammer.joints[0]))[:2]
            self.assertTrue(np.all(np.abs(pos - centre) <= half + 1e-9), f"hammer at {pos} is off the table")
            self.assert_every_part_over_the_table(env, centre, half)

    def assert_every_part_over_the_table(self, env, centre, half):
        model = env.sim.model._model
        root = model.body_rootid[env.sim.model.body_name2id(env.hammer.root_body)]
        for g in range(model.ngeom):
            if model.body_rootid[model.geom_bodyid[g]] == root:
                xy = env.sim.data.geom_xpos[g][:2]
                self.assertTrue(np.all(np.abs(xy - centre) <= half + 1e-9),
                                f"{model.geom(g).name} at {xy} hangs over the table's edge")

    def test_a_long_hammer_displaced_near_the_edge_does_not_hang_over_it(self):
        # Benchmark seed 103030: its draw kept the hammer's centre on the table but not its
        # head; the 0.2-m hammer tipped off and arm 0 reached for it on the floor.
        seed = 103030
        env = simenv.make_env("TwoArmHandover", "opposed", seed=seed)
        env.reset()
        rng = np.random.default_rng(seed)
        rng.integers(15, 35)  # the episode draws its displacement step first (bridge.run_episode)
        displace_target(env, "TwoArmHandover", rng)
        self.assert_every_part_over_the_table(env, np.array(env.table_offset[:2]), table_half_extent(env))

    def test_priors_carry_both_handle_halves_the_head_and_the_table_at_their_simulated_poses(self):
        env = simenv.make_env("TwoArmHandover", "opposed", seed=5)
        env.reset()
        msg = PerceptionEmulator(env, "TwoArmHandover", QUIET).observe()
        self.assertEqual([o.id for o in msg.objects[: msg.object_count]], [2, 3, 4, 10])
        halves = [msg.objects[0], msg.objects[2]]
        np.testing.assert_allclose(np.mean([list(h.pose[:3]) for h in halves], axis=0), env._handle_xpos, atol=1e-9)
        gap = np.linalg.norm(np.subtract(halves[0].pose[:3], halves[1].pose[:3]))
        self.assertAlmostEqual(gap, env.hammer.handle_length / 2, places=6)
        for h in halves:
            self.assertEqual(h.target, 1)
            self.assertAlmostEqual(h.box_m[5], env.hammer.handle_length / 4, places=6)
            self.assertGreater(h.affordance[AFF["graspable"]], 0.5)
            self.assertAlmostEqual(float(np.linalg.norm(list(h.pose[3:7]))), 1.0, places=9)
        self.assertLess(msg.objects[1].affordance[AFF["graspable"]], 0.5)  # the head
        table = msg.objects[3]
        self.assertAlmostEqual(table.box_m[4], 0.15, places=9)  # the 0.3 m wide table

    def test_each_arm_s_grasp_point_lies_in_the_handle_half_nearest_its_base(self):
        # What a policy's hand geometry points each arm at (the part nearest the arm's base)
        # is where the expert takes the handle, for hammers lying any way on the table.
        env = simenv.make_env("TwoArmHandover", "opposed", seed=7)
        bases = [np.array(env.sim.data.body_xpos[env.sim.model.body_name2id(r.robot_model.root_body)])
                 for r in env.robots]
        for seed in range(12):
            env.reset()
            displace_target(env, "TwoArmHandover", np.random.default_rng(seed))
            expert = HandoverExpert(env)
            msg = PerceptionEmulator(env, "TwoArmHandover", QUIET).observe()
            halves = [np.array(o.pose[:3]) for o in msg.objects[: msg.object_count] if o.id in (2, 4)]
            for arm, grasp in enumerate(expert.grasp_points()[:2]):
                nearest_base = np.argmin([np.linalg.norm(bases[arm] - c) for c in halves])
                nearest_grasp = np.argmin([np.linalg.norm(grasp - c) for c in halves])
                self.assertEqual(nearest_base, nearest_grasp, f"seed {seed}, arm {arm}")

    def test_the_hammer_is_reported_held_by_the_hand_that_grasps_its_handle(self):
        env = simenv.make_env("TwoArmHandover", "opposed", seed=101, horizon=310)
        env.reset()
        expert, driver = HandoverExpert(env), TrajectoryDriver(env)
        perception = PerceptionEmulator(env, "TwoArmHandover", QUIET)
        seen = set()
        for _step in range(300):
            expert_step(driver, expert)
            msg = perception.observe()
            seen.add(tuple(o.held_by for o in msg.objects[: msg.object_count] if o.id in (2, 3, 4)))
            if env._check_success():
                break
        self.assertTrue(env._check_success())
        self.assertEqual(seen, {(0, 0, 0), (1, 1, 1), (2, 2, 2)})


if __name__ == "__main__":
    unittest.main()
