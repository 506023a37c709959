"""`record_demos.py --trace`: a DAgger episode with the learner driving every step (`--mix 0`,
the shipped Lift model in a real dgvd, robosuite's physics) writes one trace row per step with
the executed ΔΠ step beside the shadow expert's label, the expert's phase and each hand's offset
from its handle; and the recording itself is still written."""
import json
import pathlib
import subprocess
import sys
import tempfile
import unittest

ROOT = pathlib.Path(__file__).resolve().parents[3]
MODEL = ROOT / "configs" / "models" / "dgv_lift_state.safetensors"


class DaggerTraceTest(unittest.TestCase):
    def test_a_traced_dagger_episode_has_one_row_per_step_beside_the_experts_label(self):
        with tempfile.TemporaryDirectory() as out:
            run = subprocess.run([sys.executable, str(ROOT / "tools/python/record_demos.py"), "--task", "TwoArmLift",
                                  "--model", str(MODEL), "--mix", "0", "--trace", "--episodes", "1",
                                  "--first-seed", "100000", "--out", out], capture_output=True, text=True, timeout=600)
            self.assertEqual(run.returncode, 0, run.stderr[-2000:])
            steps = int(run.stdout.split(" in ")[1].split(" steps")[0])
            self.assertEqual(len(list(pathlib.Path(out).glob("episode_100000.mcap"))), 1)
            rows = json.loads((pathlib.Path(out) / "trace_100000.json").read_text())
        self.assertEqual([r["step"] for r in rows], list(range(steps)))
        self.assertTrue({r["phase"] for r in rows} <= {"approach", "descend", "grasp", "lift"}, rows[0])
        self.assertEqual(rows[0]["phase"], "approach")
        moved = 0
        for r in rows:
            self.assertEqual([len(v) for v in r["hand_to_handle_m"]], [3, 3])
            for arm in r["arms"]:
                if arm["cosine"] is not None:
                    self.assertLessEqual(abs(arm["cosine"]), 1.0 + 1e-9)
                moved += arm["step_rad"] > 1e-4
        # The learner moves the arms (--mix 0: every executed step is dgvd's, none the expert's).
        self.assertGreater(moved, steps)


if __name__ == "__main__":
    unittest.main()
