"""The scripted experts keep dgvd's clearances: a demonstration recorded through the live topics
(`record_demos.py`, real `dgv record` process) and checked by `dgv check-recording` against
the task's collision model never brings the measured arms closer than the margins dgvd's
safety filter keeps for that task (the ones check-recording reads from the task's config and
prints). A demonstration that does teaches a policy motions the filter refuses."""
import pathlib
import re
import subprocess
import sys
import tempfile
import unittest

ROOT = pathlib.Path(__file__).resolve().parents[3]
DGV = ROOT / "target" / "release" / "dgv"
def margins(output):
    """{kind: metres} of the margins check-recording checked against ("within the margins
    (0.005 m self, 0.01 m inter-arm, 0.02 m object)")."""
    m = re.search(r"within the margins \(([0-9.]+) m self, ([0-9.]+) m inter-arm, ([0-9.]+) m object\)", output)
    return dict(zip(("self", "inter-arm", "object"), map(float, m.groups()))) if m else {}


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
            kept = margins(check.stdout + check.stderr)
            self.assertEqual(set(closest), {"self", "inter-arm", "object"}, check.stdout)
            self.assertEqual(set(kept), set(closest), check.stdout)
            for kind, margin in kept.items():
                self.assertGreaterEqual(closest[kind], margin, f"seed {seed}: {closest}, margins {kept}")

    def test_the_parser_reads_the_closest_approach_lines(self):
        text = ("closest approach of the measured joint states:\n  self      0.0102 m  arm0_link5 – arm0_hand\n"
                "  inter-arm -0.0030 m  arm0_hand – arm1_hand\n  object    0.0342 m  arm0_hand – object 10\n")
        self.assertEqual(closest_approaches(text), {"self": 0.0102, "inter-arm": -0.003, "object": 0.0342})
        summary = "within the margins (0.005 m self, 0.01 m inter-arm, 0.02 m object) 0)"
        self.assertEqual(margins(summary), {"self": 0.005, "inter-arm": 0.01, "object": 0.02})

    def test_the_handover_expert_keeps_dgvds_clearances(self):
        self.assert_keeps_clearances("TwoArmHandover", 7, "configs/handover.toml")

    def test_the_lift_expert_keeps_dgvds_clearances(self):
        self.assert_keeps_clearances("TwoArmLift", 3, None)


if __name__ == "__main__":
    unittest.main()
