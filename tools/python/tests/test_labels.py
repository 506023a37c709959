"""The demonstrations' labels are the expert's decisions (docs/labels.md): a decision chunk from
the commanded position towards the joint target the expert chose, with no velocity in it. A
recording made through a real dgvd and robosuite is reproduced from its recorded joint states
and the expert's decisions alone, and a DAgger label points the expert's way whatever the
velocity of the policy that drives."""
import json
import pathlib
import subprocess
import sys
import tempfile
import unittest

import numpy as np

import bridge
import dgv_ipc
from dgv_sim.driver import DECISION_PERIODS, DECISION_SPEED_FRACTION, VELOCITY_MAX_RAD_S, chunk_towards

ROOT = pathlib.Path(__file__).resolve().parents[3]
PERIOD_S = bridge.PERIOD_S


class DecisionChunkTest(unittest.TestCase):
    def test_the_chunk_covers_the_offset_in_equal_steps_within_the_speed_cap(self):
        start = np.linspace(-0.5, 0.5, 14)
        offset = np.array([0.03, -0.06, 0.0, 0.3, -0.3, 0.009, -0.0003] * 2)
        steps = chunk_towards(start + offset, start, 8, PERIOD_S)
        cap = DECISION_SPEED_FRACTION * VELOCITY_MAX_RAD_S * PERIOD_S
        np.testing.assert_allclose(steps.sum(axis=0), offset, atol=1e-12)  # reached within 8 periods
        self.assertTrue(np.all(np.abs(steps) <= cap + 1e-15))
        # A small offset: DECISION_PERIODS equal steps, then the arm stays.
        np.testing.assert_allclose(steps[:DECISION_PERIODS, 0], offset[0] / DECISION_PERIODS, atol=1e-15)
        np.testing.assert_array_equal(steps[DECISION_PERIODS:, 0], 0.0)
        # A large one: steps at the cap until the remainder.
        np.testing.assert_allclose(steps[:4, 3], cap[3], atol=1e-15)

    def test_a_dagger_label_points_the_experts_way_at_any_driving_velocity(self):
        position = np.zeros(14)
        decision = np.full(14, 0.02)  # the expert wants +0.02 rad on every joint
        labels = []
        for v in (-2.0, -0.4, 0.0, 0.4, 2.0):
            commanded = (position, np.full(14, v), np.zeros(14))
            steps, gripper = bridge.decision_label(decision, [1.0, 0.0], commanded)
            self.assertTrue(np.all(steps[0] > 0), f"driving at {v} rad/s: first step {steps[0][:3]}")
            np.testing.assert_array_equal(gripper, [1.0, 0.0])
            labels.append(steps)
        for steps in labels[1:]:
            np.testing.assert_array_equal(steps, labels[0])


class RecordedLabelsTest(unittest.TestCase):
    def test_a_recorded_demonstrations_labels_are_its_decisions_from_the_commanded_positions(self):
        with tempfile.TemporaryDirectory() as out:
            run = subprocess.run([sys.executable, str(ROOT / "tools/python/record_demos.py"), "--task", "TwoArmLift",
                                  "--episodes", "1", "--first-seed", "3", "--trace", "--out", out],
                                 capture_output=True, text=True, timeout=600)
            self.assertEqual(run.returncode, 0, run.stderr[-2000:])
            path = pathlib.Path(out) / "episode_00003.mcap"
            trace = json.loads((pathlib.Path(out) / "trace_00003.json").read_text())
            states, applied = {}, []
            for topic, _, data in dgv_ipc.recorded_messages(path, topics=["joint_state", "applied_actions"]):
                if topic == "joint_state":
                    s = dgv_ipc.JointState.from_buffer_copy(data)
                    states[s.sequence] = s
                else:
                    applied.append(dgv_ipc.ActionIncrements.from_buffer_copy(data))
        decisions = {r["joint_state_sequence"]: r for r in trace}
        self.assertGreater(len(applied), 50)
        self.assertGreaterEqual(len(applied), len(decisions) - 2)
        fastest = 0.0
        for a in applied:
            state = states[a.joint_state_sequence]
            row = decisions[a.joint_state_sequence]
            commanded = np.array(state.commanded_position_rad[:])
            np.testing.assert_array_equal(np.array(a.start_position_rad[:]), commanded)
            n = int(a.sample_count)
            self.assertEqual(n, bridge.PROPOSAL_HORIZON)
            recorded = np.array([a.position_increment_rad[k][:] for k in range(n)])
            expected = chunk_towards(np.array(row["decision_rad"]), commanded, n, PERIOD_S)
            np.testing.assert_allclose(recorded, expected, rtol=0, atol=1e-12)
            np.testing.assert_array_equal(np.array(a.gripper_command[:]), row["label_gripper"])
            fastest = max(fastest, float(np.abs(state.commanded_velocity_rad_s[:]).max()))
        # The arms moved while the labels were taken: a label with a velocity term would differ.
        self.assertGreater(fastest, 0.1)


if __name__ == "__main__":
    unittest.main()
