"""DART's execution noise (`dgv_sim.dart.DartNoise`): the offset it adds to an expert's joint
target has the stated spread while driven, decays while quiet, leaves a closed hand's arm alone
and keeps the target inside the joint ranges less the experts' margin; and `record_demos.py
--dart-noise-rad` records an expert-driven episode through a real dgvd and robosuite whose
executed steps leave the expert's labels while the labels stay the expert's."""
import json
import pathlib
import subprocess
import sys
import tempfile
import unittest

import numpy as np

from dgv_sim.dart import DartNoise
from dgv_sim.expert import LIMIT_MARGIN_RAD

LOWER = np.full(14, -2.0)
UPPER = np.full(14, 2.0)
OPEN = np.zeros(2)
ZERO_Q = np.zeros(14)


def offsets(noise, steps, gripper=OPEN, q=ZERO_Q):
    return np.array([noise.perturbed(q, gripper) - q for _ in range(steps)])


class DartNoiseTest(unittest.TestCase):
    def test_driven_steps_have_the_stated_spread_and_quiet_steps_decay(self):
        noise = DartNoise(LOWER, UPPER, 0.04, 4.0, np.random.default_rng(3))
        burst = DartNoise.BURST_STEPS
        o = offsets(noise, 2 * burst * 400).reshape(400, 2, burst, 14)
        # The last driven step of each burst: near the stationary spread (the burst starts
        # from the decayed offset, 1 − e^(−2·8/4) of the stationary variance).
        self.assertAlmostEqual(float(o[:, 0, -1].std()), 0.04, delta=0.004)
        # Each quiet window multiplies the offset by e^(−1/τ) per step, with no new noise.
        ratio = np.abs(o[:, 1, -1]) / np.abs(o[:, 0, -1])
        np.testing.assert_allclose(ratio, np.exp(-burst / 4.0), rtol=1e-9)

    def test_an_arm_whose_gripper_is_closed_gets_its_target_unchanged(self):
        noise = DartNoise(LOWER, UPPER, 0.04, 4.0, np.random.default_rng(5))
        q = np.linspace(-1.0, 1.0, 14)
        for _ in range(20):
            out = noise.perturbed(q, np.array([1.0, 0.0]))
            np.testing.assert_array_equal(out[:7], q[:7])
        self.assertGreater(float(np.abs(out[7:] - q[7:]).max()), 0.0)

    def test_a_target_at_a_joint_limit_stays_inside_the_range_less_the_margin(self):
        noise = DartNoise(LOWER, UPPER, 0.1, 4.0, np.random.default_rng(7))
        for _ in range(50):
            out = noise.perturbed(UPPER.copy(), OPEN)
            self.assertTrue(np.all(out <= UPPER - LIMIT_MARGIN_RAD))
            self.assertTrue(np.all(out >= LOWER + LIMIT_MARGIN_RAD))
        self.assertLess(float(out.min()), float(UPPER[0] - LIMIT_MARGIN_RAD))


ROOT = pathlib.Path(__file__).resolve().parents[3]


class DartRecordingTest(unittest.TestCase):
    def run_record(self, out, *extra):
        return subprocess.run([sys.executable, str(ROOT / "tools/python/record_demos.py"), "--task", "TwoArmLift",
                               "--episodes", "1", "--first-seed", "0", "--trace", "--out", out, *extra],
                              capture_output=True, text=True, timeout=600)

    def test_a_dart_episode_executes_noisy_steps_and_keeps_the_experts_labels(self):
        with tempfile.TemporaryDirectory() as out:
            run = self.run_record(out, "--dart-noise-rad", "0.02")
            self.assertEqual(run.returncode, 0, run.stderr[-2000:])
            self.assertTrue((pathlib.Path(out) / "episode_00000.mcap").exists())
            rows = json.loads((pathlib.Path(out) / "trace_00000.json").read_text())
        open_steps = [a for r in rows if r["label_gripper"] == [0.0, 0.0] for a in r["arms"] if a["cosine"] is not None]
        # The executed steps follow the labels (the expert still drives) but not exactly (the
        # noise): most agree in direction, a good share by clearly less than the whole.
        cosines = sorted(a["cosine"] for a in open_steps)
        self.assertGreater(cosines[len(cosines) // 2], 0.8)
        self.assertLess(cosines[len(cosines) // 10], 0.995)
        self.assertEqual({r["phase"] for r in rows} - {"approach", "descend", "grasp", "lift"}, set())

    def test_dart_noise_out_of_range_is_refused_naming_the_flag(self):
        with tempfile.TemporaryDirectory() as out:
            run = self.run_record(out, "--dart-noise-rad", "0.5")
        self.assertEqual(run.returncode, 2)
        self.assertIn("--dart-noise-rad 0.5 is out of range: allowed 0..=0.2 rad", run.stderr)


if __name__ == "__main__":
    unittest.main()
