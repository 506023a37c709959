"""Closed loop smoke test: dgvd and the robosuite bridge as separate processes over iceoryx2.
The increments dgvd publishes are matched to the bridge's joint states and applied (the arms
move under an untrained random model); the scripted expert lifts the pot despite a
perturbation."""
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import unittest

from dgv_sim import env as simenv

ROOT = pathlib.Path(__file__).resolve().parents[3]
BIN = ROOT / "target" / "release"


def bridge(*args):
    out = subprocess.run([sys.executable, str(ROOT / "tools/python/bridge.py"), *args], capture_output=True, text=True,
                         timeout=600)
    lines = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    return out, lines


class ClosedLoopTest(unittest.TestCase):
    def closed_loop(self, task, *bridge_args):
        """One 20-step episode of `task` driven by a real dgvd (untrained weights) over shared
        memory; checks that its increments arrived for every step and were applied."""
        namespace = f"loop{os.getpid()}"
        with tempfile.TemporaryDirectory() as tmp:
            model = pathlib.Path(tmp) / "random.safetensors"
            subprocess.run([str(BIN / "dgv"), "model", "init", "--out", str(model), "--hidden", "16",
                            "--action-std", "0.01"], check=True, capture_output=True)
            config = pathlib.Path(tmp) / "dgvd.toml"
            config.write_text(
                f'[daemon]\nnamespace = "{namespace}"\n[model]\npath = "{model}"\n'
                f'[robot]\nurdf = "{ROOT / "configs" / simenv.robot_urdf(task, "opposed")}"\n'
                "[realtime]\nlock_memory = false\npriority = 0\n"
            )
            dgvd = subprocess.Popen([str(BIN / "dgvd"), "--config", str(config)], stderr=subprocess.PIPE, text=True)
            try:
                out, episodes = bridge("--planner", "dgvd", "--namespace", namespace, "--max-steps", "20", "--task", task,
                                       *bridge_args)
            finally:
                dgvd.send_signal(signal.SIGTERM)
                _, stderr = dgvd.communicate(timeout=10)
        self.assertEqual(out.returncode, 0, out.stderr[-2000:])
        self.assertEqual(dgvd.returncode, 0, stderr)
        (episode,) = episodes
        self.assertEqual(episode["steps"], 20)
        self.assertEqual(episode["missed_increments"], 0, episode)
        # On a loaded machine a slow simulator step can make the perception emulator's
        # (one-step-latency) priors stale for a cycle: dgvd then holds, as it must.
        statuses = episode["statuses"]
        self.assertGreaterEqual(statuses.get("planning/none", 0), 15, statuses)
        self.assertTrue(set(statuses) <= {"planning/none", "hold/priors_stale", "brake/joint_state_stale"}, statuses)
        self.assertGreater(episode["joint_travel_rad"], 0.01, "the increments were applied")

    def test_dgvd_increments_flow_to_the_simulator_and_are_applied(self):
        self.closed_loop("TwoArmLift", "--perturb")

    def test_dgvd_drives_the_gripperless_arms_of_peg_in_hole(self):
        self.closed_loop("TwoArmPegInHole")

    def test_dgvd_drives_transport_with_its_ten_objects(self):
        self.closed_loop("TwoArmTransport")

    def test_the_scripted_expert_lifts_the_pot_after_a_perturbation(self):
        out, episodes = bridge("--planner", "expert", "--no-ipc", "--perturb", "--seed", "3")
        self.assertEqual(out.returncode, 0, out.stderr[-2000:])
        (episode,) = episodes
        self.assertIsNotNone(episode["perturbation_m"])
        self.assertTrue(episode["success"], episode)
        # The demo's --summary form of the same episode.
        import bridge as bridge_module

        self.assertIn("(opposed), planner expert, seed 3: SUCCESS after", bridge_module.summary(episode))


if __name__ == "__main__":
    unittest.main()
