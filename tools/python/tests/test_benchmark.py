"""The benchmark starts dgvd on each model as it was trained: dgvd takes the ablation switches
from the model's metadata (the config the tools write leaves them out, `dgv_sim.daemon_config`)
and refuses a config that sets one against the model.

    .venv/bin/python -m unittest tools/python/tests/test_benchmark.py
"""
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import unittest
import uuid

import benchmark
from dgv_sim import daemon_config

ROOT = pathlib.Path(__file__).resolve().parents[3]

NO_STG = ROOT / "configs" / "models" / "ablation" / "dgv_handover_no_stg.safetensors"


def assert_dgvd_starts(test, model, settings=None, why="dgvd runs"):
    """Starts dgvd as the benchmark does (Handover, opposed), checks it is still running, then
    stops it and removes its config."""
    proc, cfg = benchmark.start_dgvd(str(model), f"bench_test_{uuid.uuid4().hex[:8]}", "TwoArmHandover", "opposed",
                                     settings)
    try:
        test.assertIsNone(proc.poll(), why)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        os.unlink(cfg)


class ModelSwitchesTest(unittest.TestCase):
    def test_dgvd_runs_an_ablation_model_with_its_own_switches_and_refuses_a_contrary_one(self):
        urdf = "robots/dual_panda_handover.urdf"
        text = daemon_config.dgvd_config("bench_test_cfg", NO_STG, ROOT / "configs" / urdf)
        self.assertNotIn("temporal", text)
        assert_dgvd_starts(self, NO_STG, why="dgvd runs the w/o STG model with the switches of its file")
        with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
            f.write(f'[daemon]\nnamespace = "bench_test_{uuid.uuid4().hex[:8]}"\n[model]\npath = "{NO_STG}"\n'
                    f'temporal = true\n[robot]\nurdf = "{ROOT / "configs" / urdf}"\n')
        try:
            run = subprocess.run([str(benchmark.DGVD), "--config", f.name], capture_output=True, text=True,
                                 timeout=30, env=dict(os.environ, DGV_CONFIG_DIR=str(ROOT / "configs")))
        finally:
            os.unlink(f.name)
        self.assertNotEqual(run.returncode, 0)
        self.assertIn("temporal", run.stderr)


class ModelSettingsTest(unittest.TestCase):
    def test_a_rows_sampling_seed_reaches_the_dgvd_it_starts_and_a_bad_setting_is_refused(self):
        row = benchmark.parse_config(f"sampled={NO_STG};sampling_seed=7")
        self.assertEqual((row["name"], row["settings"]), ("sampled", {"sampling_seed": 7}))
        text = daemon_config.dgvd_config("bench_test_cfg", NO_STG, ROOT / "configs" / "robots/dual_panda_handover.urdf",
                                         model_settings=row["settings"])
        model_table = text.split("[model]\n", 1)[1].split("[robot]", 1)[0]
        self.assertIn("sampling_seed = 7\n", model_table)
        assert_dgvd_starts(self, row["model"], row["settings"], why="dgvd runs with the sampling seed")
        for bad, names in ((";temperature=2", "sampling_seed=VALUE"), (";sampling_seed=x", "sampling_seed")):
            with self.assertRaises(SystemExit) as refused:
                benchmark.parse_config(f"bad={NO_STG}{bad}")
            self.assertIn(names, str(refused.exception))


class LeRobotRowTest(unittest.TestCase):
    def test_a_lerobot_rows_execute_steps_reaches_its_runner_and_a_bad_value_is_refused(self):
        with tempfile.TemporaryDirectory() as policy:
            (pathlib.Path(policy) / "config.json").write_text("{}")
            row = benchmark.parse_config(f"act=lerobot:{policy};execute_steps=3")
            self.assertEqual((row["lerobot"], row["runner"]), (policy, {"execute_steps": 3}))
            self.assertEqual(benchmark.parse_config(f"act=lerobot:{policy}")["runner"], {})
            for bad in (";execute_steps=0", ";execute_steps=x", ";temperature=2"):
                with self.assertRaises(SystemExit) as refused:
                    benchmark.parse_config(f"act=lerobot:{policy}{bad}")
                self.assertIn("execute_steps=K", str(refused.exception))


class TaskConfigTest(unittest.TestCase):
    def test_the_tools_dgvd_keeps_the_margins_of_the_tasks_config(self):
        """The handover's dgvd keeps configs/handover.toml's inter-arm margin (the one
        `dgv check-recording --config configs/handover.toml` checks), and dgvd accepts it."""
        safety = benchmark.simenv.safety_config("TwoArmHandover", ROOT / "configs")
        self.assertEqual(safety, {"inter_arm_margin_m": 0.01})
        self.assertEqual(benchmark.simenv.safety_config("TwoArmLift", ROOT / "configs"), {})
        text = daemon_config.dgvd_config("bench_test_cfg", None, ROOT / "configs" / "robots/dual_panda_handover.urdf",
                                         safety)
        self.assertIn("[safety]\ninter_arm_margin_m = 0.01\n", text)
        with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
            f.write(text.replace("0.01", "0.9"))
        try:
            run = subprocess.run([str(benchmark.DGVD), "--config", f.name, "--check"], capture_output=True, text=True,
                                 timeout=30, env=dict(os.environ, DGV_CONFIG_DIR=str(ROOT / "configs")))
        finally:
            os.unlink(f.name)
        self.assertNotEqual(run.returncode, 0, "dgvd reads the key the tools write")
        self.assertIn("safety.inter_arm_margin_m", run.stderr)


class FoxgloveFormTest(unittest.TestCase):
    def test_a_recorded_episode_gets_its_foxglove_form_beside_it(self):
        with tempfile.TemporaryDirectory() as d:
            out, rec = pathlib.Path(d) / "table", pathlib.Path(d) / "rec"
            run = subprocess.run([sys.executable, str(ROOT / "tools" / "python" / "benchmark.py"), "--out", str(out),
                                  "--config", "expert", "--task", "TwoArmPegInHole", "--seeds", "1", "--episodes", "1",
                                  "--workers", "1", "--record", str(rec), "--foxglove"],
                                 capture_output=True, text=True, timeout=600)
            self.assertEqual(run.returncode, 0, run.stderr[-2000:])
            recording = rec / "expert-via-dgvd_TwoArmPegInHole_100000.mcap"
            form = recording.with_suffix(".foxglove.mcap")
            self.assertTrue(recording.exists() and form.exists(), sorted(p.name for p in rec.iterdir()))
            self.assertNotIn("dgv export", run.stderr)
            from mcap.reader import make_reader
            with form.open("rb") as f:
                topics = {channel.topic for channel in make_reader(f).get_summary().channels.values()}
            self.assertTrue({"/tf", "/robot/shapes", "/objects", "/joints/measured", "/dgv/plan"} <= topics, topics)

    def test_foxglove_without_record_is_refused(self):
        run = subprocess.run([sys.executable, str(ROOT / "tools" / "python" / "benchmark.py"), "--out", "/tmp/unused",
                              "--task", "TwoArmLift", "--foxglove"], capture_output=True, text=True, timeout=60)
        self.assertNotEqual(run.returncode, 0)
        self.assertIn("--foxglove writes the Foxglove form of --record", run.stderr)


class KeepRowsTest(unittest.TestCase):
    def test_a_rerun_task_replaces_its_row_and_the_other_rows_of_the_earlier_table_stay(self):
        shipped = json.loads((ROOT / "configs" / "models" / "benchmark_expert_via_dgvd.json").read_text())
        lift = next(r for r in shipped if r["task"] == "TwoArmLift")
        episode = dict(config="expert-via-dgvd", task="TwoArmLift", layout="opposed", perturb=True, group=0, seed=100000,
                       success=False, steps=250, stages_reached={}, tracking_error_rad=dict(p50=1e-3, p99=2e-3, max=3e-3))
        with tempfile.TemporaryDirectory() as d:
            out = pathlib.Path(d)
            (out / "episodes.jsonl").write_text(json.dumps(episode) + "\n")
            run = subprocess.run([sys.executable, str(ROOT / "tools" / "python" / "benchmark.py"), "--out", str(out),
                                  "--report-only", "--keep-rows",
                                  str(ROOT / "configs" / "models" / "benchmark_expert_via_dgvd.json")],
                                 capture_output=True, text=True, timeout=120)
            self.assertEqual(run.returncode, 0, run.stderr[-2000:])
            rows = json.loads((out / "results.json").read_text())
        self.assertEqual(sorted(r["task"] for r in rows), sorted(r["task"] for r in shipped), "one row per task, as before")
        rerun = next(r for r in rows if r["task"] == "TwoArmLift")
        self.assertEqual((rerun["episodes"], rerun["success_mean_pct"]), (1, 0.0), "the Lift row is this run's")
        self.assertNotEqual(lift["episodes"], 1)
        self.assertEqual([r for r in rows if r["task"] != "TwoArmLift"], [r for r in shipped if r["task"] != "TwoArmLift"])

    def test_a_file_that_is_not_a_table_is_refused_naming_it(self):
        with tempfile.TemporaryDirectory() as d:
            bad = pathlib.Path(d) / "bad.json"
            bad.write_text('[{"task": "TwoArmLift"}]')
            run = subprocess.run([sys.executable, str(ROOT / "tools" / "python" / "benchmark.py"), "--out", d,
                                  "--report-only", "--keep-rows", str(bad)], capture_output=True, text=True, timeout=60)
        self.assertNotEqual(run.returncode, 0)
        self.assertIn(f"--keep-rows {bad}: not a results.json", run.stderr)


if __name__ == "__main__":
    unittest.main()
