"""TwoArmTransport pieces: the scripted expert does the whole task in robosuite's physics (lid
off, trash into its bin, the hammer handed over and put into the target bin), the perception
emulator reports the hammer (payload), the start bin's lid and its handle, the trash cube, the
three bins and the two tables where the simulator has them, and the task stages start
unreached."""
import unittest

import numpy as np
from test_peg_in_hole import box_corners, inside

from dgv_sim import env as simenv
from dgv_sim.driver import TrajectoryDriver, expert_step
from dgv_sim.expert import TransportExpert
from dgv_sim.perception import BIN_PART_IDS, PerceptionEmulator, PerceptionSettings, bin_parts

QUIET = PerceptionSettings(position_noise_m=0.0, dropout=0.0, latency_steps=0, false_detection_rate=0.0)


class TransportTest(unittest.TestCase):
    def test_scripted_expert_clears_the_lid_and_the_trash_and_hands_the_hammer_into_its_bin(self):
        steps = simenv.DEFAULT_MAX_STEPS["TwoArmTransport"]
        env = simenv.make_env("TwoArmTransport", "opposed", seed=2, horizon=steps + 10)
        env.reset()
        expert = TransportExpert(env)
        driver = TrajectoryDriver(env)
        first = {}
        for step in range(steps):
            expert_step(driver, expert)
            for stage, reached in simenv.task_stages(env, "TwoArmTransport").items():
                if reached:
                    first.setdefault(stage, step)
            if env._check_success():
                break
        self.assertTrue(env._check_success(), f"not done in {steps} steps (phases {expert.phase}, stages {first})")
        self.assertLess(first["lid_off_start_bin"], first["payload_out_of_start_bin"], "the lid comes off first")
        self.assertLess(first["payload_out_of_start_bin"], first["payload_in_target_bin"])
        self.assertIn("trash_in_trash_bin", first)
        self.assertEqual(expert.phase[0], "retreat", "arm 0 let go: the hammer went from hand to hand")
        env.close()

    def test_priors_report_the_lid_held_by_the_hand_that_lifts_it_and_nothing_held_before(self):
        env = simenv.make_env("TwoArmTransport", "opposed", seed=2)
        env.reset()
        expert, driver = TransportExpert(env), TrajectoryDriver(env)
        perception = PerceptionEmulator(env, "TwoArmTransport", QUIET)
        held_before, held_lifting = set(), []
        for _ in range(120):
            expert_step(driver, expert)
            msg = perception.observe()
            objects = {o.id: o for o in msg.objects[: msg.object_count]}
            if expert.phase[0] in ("lid_approach", "lid_descend"):
                held_before |= {oid for oid, o in objects.items() if o.held_by}
            if expert.phase[0] == "lid_aside":
                held_lifting.append((objects[4].held_by, objects[5].held_by, objects[2].held_by))
        self.assertEqual(held_before, set(), "nothing is held before a hand closes on it")
        self.assertTrue(held_lifting, "the expert carries the lid aside within 120 steps")
        self.assertTrue(all(h == (1, 1, 0) for h in held_lifting),
                        f"lid and its handle held by arm 0, hammer free: {held_lifting}")
        env.close()

    def test_priors_carry_payload_lid_trash_bins_and_tables_where_the_simulator_has_them(self):
        env = simenv.make_env("TwoArmTransport", "opposed", seed=3)
        env.reset()
        sim, t = env.sim, env.transport
        msg = PerceptionEmulator(env, "TwoArmTransport", QUIET).observe()
        objects = {o.id: o for o in msg.objects[: msg.object_count]}
        parts = {b: [oid for oid in objects if BIN_PART_IDS + 5 * b <= oid < BIN_PART_IDS + 5 * b + 5] for b in range(3)}
        self.assertEqual(sorted(o for o in objects if o < BIN_PART_IDS), [2, 3, 4, 5, 6, 10, 11])
        np.testing.assert_allclose(list(objects[2].pose[:3]), sim.data.geom_xpos[sim.model.geom_name2id("payload_handle")])
        np.testing.assert_allclose(list(objects[5].pose[:3]), t.lid_handle_pos)
        np.testing.assert_allclose(list(objects[6].pose[:3]), t.trash_pos)
        # A bin is its base and four walls: each of its colliding boxes is one reported part.
        for b, name in enumerate(("start_bin", "target_bin", "trash_bin")):
            geoms = bin_parts(sim, sim.model.body_name2id(t.objects[name].root_body))
            self.assertEqual(len(geoms), 5, f"{name}: base and four walls")
            self.assertEqual(len(parts[b]), 5, name)
            for g in geoms:
                self.assertTrue(any(inside(objects[oid], box_corners(sim, g), tolerance=1e-3) for oid in parts[b]),
                                f"{name}: geom {g}")
        for oid in (10, 11):
            self.assertEqual(objects[oid].target, 0, "tables are obstacles")
            top = objects[oid].pose[2] + objects[oid].box_m[5]
            self.assertAlmostEqual(top, env.table_offsets[0][2], places=9)
        self.assertFalse(any(simenv.task_stages(env, "TwoArmTransport").values()))
        env.close()


if __name__ == "__main__":
    unittest.main()
