"""The benchmark starts dgvd with each model's ablation switches: dgvd refuses a config whose
`[model]` switches differ from the model's metadata, so an ablation model (here w/o STG) only
runs because benchmark.py (and record_demos.py) copy them over (`dgv_sim.daemon_config`).

    .venv/bin/python -m unittest tools/python/test_benchmark.py
"""
import os
import pathlib
import subprocess
import sys
import tempfile
import unittest
import uuid

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools" / "python"))
import benchmark  # noqa: E402
from dgv_sim import daemon_config  # noqa: E402

NO_STG = ROOT / "configs" / "models" / "ablation" / "dgv_handover_no_stg.safetensors"


class ModelSwitchesTest(unittest.TestCase):
    def test_an_ablation_models_switches_are_read_from_its_metadata(self):
        self.assertEqual(daemon_config.model_switches(NO_STG),
                         {"temporal": "false", "local_update": "true", "joint_object_edges": "true"})

    def test_dgvd_runs_an_ablation_model_with_its_switches_and_refuses_it_without(self):
        urdf = "robots/dual_panda_handover.urdf"
        proc, cfg = benchmark.start_dgvd(str(NO_STG), f"bench_test_{uuid.uuid4().hex[:8]}", urdf)
        try:
            self.assertIsNone(proc.poll(), "dgvd runs the w/o STG model")
        finally:
            proc.terminate()
            proc.wait(timeout=10)
            os.unlink(cfg)
        with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
            f.write(f'[daemon]\nnamespace = "bench_test_{uuid.uuid4().hex[:8]}"\n[model]\npath = "{NO_STG}"\n'
                    f'[robot]\nurdf = "{ROOT / "configs" / urdf}"\n')
        try:
            run = subprocess.run([str(benchmark.DGVD), "--config", f.name], capture_output=True, text=True,
                                 timeout=30, env=dict(os.environ, DGV_CONFIG_DIR=str(ROOT / "configs")))
        finally:
            os.unlink(f.name)
        self.assertNotEqual(run.returncode, 0)
        self.assertIn("temporal", run.stderr)


if __name__ == "__main__":
    unittest.main()
