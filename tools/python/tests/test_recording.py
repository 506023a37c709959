"""The Python side reads a recording whose recorder was killed (real `dgv pub` and `dgv record`
processes, SIGKILL) up to its last complete chunk, as the Rust readers do: the same messages
that `dgv record --recover` keeps."""
import contextlib
import io
import os
import pathlib
import subprocess
import tempfile
import time
import unittest

import dgv_ipc

ROOT = pathlib.Path(__file__).resolve().parents[3]
DGV = ROOT / "target" / "release" / "dgv"


class KilledRecorderTest(unittest.TestCase):
    def test_a_killed_recording_is_read_up_to_its_last_complete_chunk(self):
        namespace = f"pyrec{os.getpid()}"
        with tempfile.TemporaryDirectory() as d:
            path = pathlib.Path(d) / "killed.mcap"
            pub = subprocess.Popen([str(DGV), "-n", namespace, "pub", "joint_state", "--generate", "--rate", "100"],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            try:
                time.sleep(0.5)
                rec = subprocess.Popen([str(DGV), "-n", namespace, "record", "--out", str(path)],
                                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                time.sleep(3.3)
                rec.kill()
                rec.wait()
            finally:
                pub.kill()
                pub.wait()
            warning = io.StringIO()
            with contextlib.redirect_stderr(warning):
                states = [dgv_ipc.JointState.from_buffer_copy(data)
                          for _, _, data in dgv_ipc.recorded_messages(path, topics=["joint_state"])]
            self.assertIn("truncated", warning.getvalue())
            self.assertGreaterEqual(len(states), 180, warning.getvalue())
            for a, b in zip(states, states[1:]):
                self.assertEqual(b.sequence, a.sequence + 1)

            recovered = pathlib.Path(d) / "recovered.mcap"
            subprocess.run([str(DGV), "record", "--recover", str(path), str(recovered)], check=True,
                           capture_output=True)
            again = io.StringIO()
            with contextlib.redirect_stderr(again):
                whole = [m for m in dgv_ipc.recorded_messages(recovered, topics=["joint_state"])]
            self.assertEqual(again.getvalue(), "")
            self.assertEqual([bytes(d) for _, _, d in whole][: len(states)], [bytes(s) for s in states])
            self.assertEqual(len(whole), len(states))


if __name__ == "__main__":
    unittest.main()
