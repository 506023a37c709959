"""The scripted experts keep dgvd's clearances: a demonstration recorded through the live topics
(`record_demos.py`, real `dgv record` process) and checked by `dgv check-recording` against
the task's collision model never brings the measured arms closer than the margins dgvd's
safety filter keeps. A demonstration that does teaches a policy motions the filter refuses."""
import pathlib
import re
import subprocess
import sys
import tempfile
import unittest

ROOT = pathlib.Path(__file__).resolve().parents[2]
DGV = ROOT / "target" / "release" / "dgv"
# The embedded default's margins (daemon/src/config.rs, configs/dual_panda.toml).
SELF_MARGIN_M = 0.005
OTHERS_MARGIN_M = 0.02


def closest_approaches(output):
    """{kind: metres} from check-recording's "closest approach of the measured joint states"."""
    found = {}
    for kind, metres in re.findall(r"^\s+(self|inter-arm|object)\s+(-?[0-9.]+) m", output, re.M):
        found[kind] = float(metres)
    return found


class ExpertClearanceTest(unittest.TestCase):
    def assert_keeps_clearances(self, task, seed, config):
        with tempfile.TemporaryDirectory() as out:
            run = subprocess.run([sys.executable, str(ROOT / "tools/python/record_demos.py"), "--task", task,
                                  "--episodes", "1", "--first-seed", str(seed), "--out", out],
                                 capture_output=True, text=True, timeout=600)
            self.assertEqual(run.returncode, 0, run.stderr[-2000:])
            self.assertIn("1 new successes", run.stdout)
            recordings = sorted(pathlib.Path(out).glob("episode_*.mcap"))
            self.assertEqual(len(recordings), 1)
            args = [str(DGV), "check-recording", str(recordings[0])] + (["--config", str(ROOT / config)] if config else [])
            check = subprocess.run(args, capture_output=True, text=True, timeout=120)
            self.assertEqual(check.returncode, 0, check.stderr[-2000:])
            closest = closest_approaches(check.stdout + check.stderr)
            self.assertEqual(set(closest), {"self", "inter-arm", "object"}, check.stdout)
            self.assertGreaterEqual(closest["self"], SELF_MARGIN_M, f"seed {seed}: {closest}")
            self.assertGreaterEqual(closest["inter-arm"], OTHERS_MARGIN_M, f"seed {seed}: {closest}")
            self.assertGreaterEqual(closest["object"], OTHERS_MARGIN_M, f"seed {seed}: {closest}")

    def test_the_parser_reads_the_closest_approach_lines(self):
        text = ("closest approach of the measured joint states:\n  self      0.0102 m  arm0_link5 – arm0_hand\n"
                "  inter-arm -0.0030 m  arm0_hand – arm1_hand\n  object    0.0342 m  arm0_hand – object 10\n")
        self.assertEqual(closest_approaches(text), {"self": 0.0102, "inter-arm": -0.003, "object": 0.0342})

    def test_the_handover_expert_keeps_dgvds_clearances(self):
        self.assert_keeps_clearances("TwoArmHandover", 7, "configs/handover.toml")

    def test_the_lift_expert_keeps_dgvds_clearances(self):
        self.assert_keeps_clearances("TwoArmLift", 3, None)


if __name__ == "__main__":
    unittest.main()
