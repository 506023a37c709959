"""TwoArmPegInHole pieces: the arms carry no grippers (actions are 14 joint targets), the
scripted expert inserts the peg in robosuite's physics in both layouts, the perception
emulator reports the peg and the plate where the simulator has them (and no table: the arena
is empty), and a perturbation, which this task does not have, is refused before an episode."""
import types
import unittest

import numpy as np

import bridge
from dgv_sim import env as simenv
from dgv_sim.driver import TrajectoryDriver, expert_step
from dgv_sim.expert import PegInHoleExpert
from dgv_sim.perception import PerceptionEmulator, PerceptionSettings


def box_frame(obj):
    """Centre, rotation (columns: box axes) and half extents of a PerceptionPriors object."""
    x, y, z, w = obj.pose[3:7]
    rot = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    return np.array(obj.pose[:3]), rot, np.array(obj.box_m[3:6])


def box_corners(sim, geom):
    """The eight corners of box geom `geom` where the simulator has it."""
    mat = np.array(sim.data.geom_xmat[geom]).reshape(3, 3)
    size = sim.model.geom_size[geom]
    return [sim.data.geom_xpos[geom] + mat @ (size * np.array([sx, sy, sz]))
            for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]


def inside(obj, points, tolerance=1e-6):
    centre, rot, half = box_frame(obj)
    local = (np.asarray(points) - centre) @ rot
    return bool(np.all(np.abs(local) <= half + tolerance))


class PegInHoleTest(unittest.TestCase):
    def test_scripted_expert_inserts_the_peg_in_both_layouts(self):
        for layout in simenv.LAYOUTS:
            with self.subTest(layout=layout):
                env = simenv.make_env("TwoArmPegInHole", layout, seed=7, horizon=260)
                env.reset()
                self.assertFalse(simenv.has_grippers(env))
                expert = PegInHoleExpert(env)
                driver = TrajectoryDriver(env)
                for _ in range(250):
                    expert_step(driver, expert)
                    if env._check_success():
                        break
                self.assertTrue(env._check_success(), f"not inserted in 250 steps (phase {expert.phase})")
                self.assertTrue(all(simenv.task_stages(env, "TwoArmPegInHole").values()))
                env.close()

    def test_priors_carry_the_peg_and_the_plate_at_their_simulated_poses(self):
        env = simenv.make_env("TwoArmPegInHole", "opposed", seed=5)
        env.reset()
        quiet = PerceptionSettings(position_noise_m=0.0, dropout=0.0, latency_steps=0, false_detection_rate=0.0)
        msg = PerceptionEmulator(env, "TwoArmPegInHole", quiet).observe()
        self.assertEqual(msg.object_count, 2, "peg and plate, no table")
        peg, plate = msg.objects[0], msg.objects[1]
        self.assertEqual((peg.target, plate.target), (1, 1))
        self.assertEqual((peg.held_by, plate.held_by), (1, 2), "each held by its arm's hand (1 + arm index)")
        sim = env.sim
        # The peg's axis end points (its cylinder spans ± half-length along body z).
        mat = np.array(sim.data.body_xmat[env.peg_body_id]).reshape(3, 3)
        centre = np.array(sim.data.body_xpos[env.peg_body_id])
        radius, half_length = env.peg.size
        ends = [centre + s * half_length * mat[:, 2] for s in (-1, 1)]
        self.assertTrue(inside(peg, ends))
        self.assertFalse(inside(peg, [centre + (half_length + 0.01) * mat[:, 2]]), "the box is not oversized")
        # Every corner of every bar of the plate (its collision boxes; the visual copies are alike).
        corners = []
        for g in range(sim.model.ngeom):
            body = sim.model.geom_bodyid[g]
            on_plate = body == env.hole_body_id or sim.model.body_parentid[body] == env.hole_body_id
            collides = sim.model.geom_contype[g] != 0 or sim.model.geom_conaffinity[g] != 0
            if sim.model.geom_type[g] != 6 or not on_plate or not collides:
                continue
            corners += box_corners(sim, g)
        self.assertEqual(len(corners), 4 * 8, "the plate's four bars")
        self.assertTrue(inside(plate, corners))

    def test_a_perturbed_episode_is_refused_naming_the_task(self):
        args = types.SimpleNamespace(task="TwoArmPegInHole", layout="opposed", max_steps=5, noise_m=0.0,
                                     perturb=True, planner="expert", increment_timeout_s=0.1)
        with self.assertRaisesRegex(ValueError, "TwoArmPegInHole"):
            bridge.run_episode(args, None, 0, 1)


if __name__ == "__main__":
    unittest.main()
