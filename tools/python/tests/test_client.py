"""A Python client and a real dgvd process exchange messages through iceoryx2 shared memory."""
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import unittest

ROOT = pathlib.Path(__file__).resolve().parents[3]
DGVD = os.environ.get("DGVD_BIN", str(ROOT / "target" / "release" / "dgvd"))


def run_client_beside_dgvd(script, namespace, seconds, extra_config=""):
    """Starts a real dgvd on `namespace` (plus `extra_config` TOML), runs the client `script`
    against it for `seconds`, stops dgvd with SIGTERM: the client's result and dgvd's
    (return code, stderr)."""
    with tempfile.TemporaryDirectory() as tmp:
        config = pathlib.Path(tmp) / "dgvd.toml"
        config.write_text(
            f'[daemon]\nnamespace = "{namespace}"\n{extra_config}'
            f'[robot]\nurdf = "{ROOT / "configs/robots/dual_panda.urdf"}"\n'
            "[realtime]\nlock_memory = false\npriority = 0\n"
        )
        dgvd = subprocess.Popen([DGVD, "--config", str(config)], stderr=subprocess.PIPE, text=True)
        try:
            out = subprocess.run(
                [sys.executable, str(ROOT / "tools/python" / script), "--namespace", namespace, "--seconds", str(seconds)],
                capture_output=True, text=True, timeout=60,
            )
        finally:
            dgvd.send_signal(signal.SIGTERM)
            _, stderr = dgvd.communicate(timeout=10)
    return out, (dgvd.returncode, stderr)


class PythonClientTest(unittest.TestCase):
    def test_example_client_gets_increments_computed_from_its_joint_states(self):
        out, (rc, stderr) = run_client_beside_dgvd("example_client.py", f"pytest{os.getpid()}", 1.5)
        self.assertEqual(out.returncode, 0, out.stdout + out.stderr)
        self.assertIn("hold/no_model", out.stdout, "task started, no model: hold")
        self.assertEqual(rc, 0, stderr)
        self.assertIn("final hold published", stderr)

    def test_an_outside_policy_drives_the_arms_through_dgvd_with_proposals(self):
        out, (rc, stderr) = run_client_beside_dgvd("example_policy.py", f"pypolicy{os.getpid()}", 2,
                                                   '[planner]\nsource = "proposal"\n')
        self.assertEqual(out.returncode, 0, out.stdout + out.stderr)
        self.assertIn("planning/none", out.stdout)
        self.assertEqual(rc, 0, stderr)

if __name__ == "__main__":
    unittest.main()
