"""The LeRobot path (docs/lerobot.md): `dgv export --lerobot` writes recordings as a dataset that
LeRobot's own `LeRobotDataset` opens, frame for frame equal to the recorded samples; and a
LeRobot policy trained on it for a few steps drives a real episode through dgvd
(`lerobot_policy.py`, `benchmark.py --config NAME=lerobot:DIR`). The LeRobot side runs in
.venv-lerobot (`bash tools/setup-lerobot.sh`), as in use."""
import json
import pathlib
import subprocess
import sys
import tempfile
import unittest

import numpy as np
from mcap.reader import make_reader

import dgv_ipc

ROOT = pathlib.Path(__file__).resolve().parents[3]
DGV = ROOT / "target" / "release" / "dgv"
LEROBOT_PYTHON = ROOT / ".venv-lerobot" / "bin" / "python"
FIXTURE = ROOT / "rt-tests" / "fixtures" / "lift_expert_seed3.mcap"
URDF = ROOT / "configs" / "robots" / "dual_panda.urdf"
OBJECTS, OBJECT_DIMS = 4, 27

# Runs in .venv-lerobot: the dataset as LeRobot reads it, as JSON.
READ_DATASET = """
import json, sys
from lerobot.datasets.lerobot_dataset import LeRobotDataset
d = LeRobotDataset("local/test", root=sys.argv[1])
keys = ("observation.state", "observation.environment_state", "action")
frames = [d[i] for i in range(len(d))]
print(json.dumps(dict(fps=d.fps, episodes=d.num_episodes, features={k: list(d.features[k]["shape"]) for k in keys},
                      tasks=sorted({f["task"] for f in frames}),
                      episode_index=[int(f["episode_index"]) for f in frames],
                      **{k: [f[k].tolist() for f in frames] for k in keys})))
"""


def recorded_samples(path):
    """Per applied action, the joint state it was computed from, the newest priors before it
    and the action itself, read straight from the MCAP file."""
    states, priors, samples = {}, None, []
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            topic = channel.topic.rsplit("/", 1)[-1]
            if topic == "joint_state":
                js = dgv_ipc.JointState.from_buffer_copy(message.data)
                states[js.sequence] = js
            elif topic == "perception_priors":
                priors = dgv_ipc.PerceptionPriors.from_buffer_copy(message.data)
            elif topic == "applied_actions":
                applied = dgv_ipc.ActionIncrements.from_buffer_copy(message.data)
                if applied.joint_state_sequence in states:
                    samples.append((states[applied.joint_state_sequence], priors, applied))
    return samples


def object_row(o):
    sign = -1.0 if o.pose[6] < 0 else 1.0
    return ([1.0, o.class_id, o.held_by, *o.pose[:3], *(sign * v for v in o.pose[3:]), *o.box_m, *o.affordance,
             o.target, o.alignment, o.confidence])


def export(recordings, out):
    run = subprocess.run([str(DGV), "export", "--lerobot", *map(str, recordings), str(out), "--urdf", str(URDF),
                          f"--objects={OBJECTS}"], capture_output=True, text=True, timeout=300)
    if run.returncode != 0:
        raise AssertionError(f"dgv export --lerobot failed: {run.stderr[-3000:]}")
    read = subprocess.run([str(LEROBOT_PYTHON), "-c", READ_DATASET, str(out)], capture_output=True, text=True,
                          timeout=300)
    if read.returncode != 0:
        raise AssertionError(f"LeRobotDataset could not open {out}: {read.stderr[-3000:]}")
    return json.loads(read.stdout)


class LeRobotExportTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        tmp = pathlib.Path(cls.tmp.name)
        # A fresh demonstration (decision chunks, docs/labels.md) beside the older fixture
        # (one executed step per applied action).
        run = subprocess.run([sys.executable, str(ROOT / "tools/python/record_demos.py"), "--task", "TwoArmLift",
                              "--episodes", "1", "--first-seed", "5", "--out", str(tmp / "demo")],
                             capture_output=True, text=True, timeout=600)
        if run.returncode != 0:
            raise AssertionError(f"record_demos.py failed: {run.stderr[-2000:]}")
        cls.recordings = [FIXTURE, tmp / "demo" / "episode_00005.mcap"]
        cls.dataset_dir = tmp / "dataset"
        cls.dataset = export(cls.recordings, cls.dataset_dir)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_the_dataset_opens_with_lerobot_and_each_frame_equals_the_recorded_sample(self):
        d = self.dataset
        self.assertEqual(d["fps"], 20)
        self.assertEqual(d["episodes"], 2)
        self.assertEqual(d["features"], {"observation.state": [34], "action": [16],
                                         "observation.environment_state": [OBJECTS * OBJECT_DIMS + 10]})
        self.assertEqual(d["tasks"], ["lift the pot with both arms by its handles"])
        # In the order `dgv export` takes them: by path.
        expected = [s for path in sorted(self.recordings) for s in recorded_samples(path)]
        self.assertEqual(len(d["action"]), len(expected))
        f32 = lambda xs: np.asarray(xs, dtype=np.float32)  # noqa: E731
        chunks = 0
        for i, (js, priors, applied) in enumerate(expected):
            state, env, action = (np.asarray(d[k][i], dtype=np.float32)
                                  for k in ("observation.state", "observation.environment_state", "action"))
            np.testing.assert_array_equal(state[:14], f32(js.position_rad[:]), f"frame {i}: joint positions")
            np.testing.assert_array_equal(state[14:16], f32(js.gripper_width_m[:]), f"frame {i}: gripper widths")
            # The DGV trainer's label for the step's first period, in both recording kinds.
            np.testing.assert_array_equal(action[:14], f32(applied.position_increment_rad[0][:]), f"frame {i}: ΔΠ")
            np.testing.assert_array_equal(action[14:], f32(applied.gripper_command[:]), f"frame {i}: gripper")
            chunks += applied.sample_count >= 2
            seen = list(priors.objects[:min(priors.object_count, OBJECTS)])
            for o in range(OBJECTS):
                row = env[o * OBJECT_DIMS:(o + 1) * OBJECT_DIMS]
                np.testing.assert_array_equal(row, f32(object_row(seen[o]) if o < len(seen) else [0.0] * OBJECT_DIMS),
                                              f"frame {i}: object slot {o}")
            self.assert_hands_see_their_nearest_handle(i, state, env, priors)
        self.assertGreater(chunks, 0, "the fresh demonstration's labels are decision chunks")
        self.assertLess(chunks, len(expected), "the fixture's labels are executed steps")

    def assert_hands_see_their_nearest_handle(self, i, state, env, priors):
        """Each hand pose (position + two rotation columns) and its hand-geometry vector put a
        graspable object of the frame's priors where the priors say it is (all zero when the
        priors hold none: the emulator drops objects now and then)."""
        graspable = np.array([o.pose[:3] for o in priors.objects[:priors.object_count] if o.affordance[0] >= 0.5])
        for arm in range(2):
            pose = state[16 + 9 * arm:16 + 9 * (arm + 1)].astype(np.float64)
            x, y = pose[3:6], pose[6:9]
            np.testing.assert_allclose([x @ x, y @ y, x @ y], [1, 1, 0], atol=1e-5, err_msg=f"frame {i}: rotation")
            rotation = np.column_stack([x, y, np.cross(x, y)])
            geometry = env[OBJECTS * OBJECT_DIMS + 5 * arm:][:5].astype(np.float64)
            if len(graspable) == 0:
                np.testing.assert_array_equal(geometry, 0.0, f"frame {i}, arm {arm}: no graspable object")
                continue
            seen_at = pose[:3] + rotation @ (0.1 * geometry[:3])
            self.assertLess(np.min(np.linalg.norm(graspable - seen_at, axis=1)), 1e-4, f"frame {i}, arm {arm}")
            self.assertAlmostEqual(float(geometry[3:] @ geometry[3:]), 1.0, places=4)

    def test_a_policy_trained_for_a_few_steps_drives_an_episode_through_dgvd(self):
        tmp = pathlib.Path(self.tmp.name)
        train = subprocess.run([str(ROOT / ".venv-lerobot" / "bin" / "lerobot-train"), "--dataset.repo_id=local/test",
                                f"--dataset.root={self.dataset_dir}", "--policy.type=act", "--policy.device=cpu",
                                "--policy.push_to_hub=false", "--policy.dim_model=32", "--policy.n_heads=2",
                                "--policy.dim_feedforward=64", "--policy.n_encoder_layers=1",
                                "--policy.n_vae_encoder_layers=1", "--policy.chunk_size=10",
                                "--policy.n_action_steps=5", "--batch_size=8", "--steps=10", "--save_freq=10",
                                "--wandb.enable=false", "--num_workers=0", "--eval_freq=0",
                                f"--output_dir={tmp / 'act'}"], capture_output=True, text=True, timeout=600)
        self.assertEqual(train.returncode, 0, train.stderr[-3000:])
        policy = tmp / "act" / "checkpoints" / "last" / "pretrained_model"
        run = subprocess.run([sys.executable, str(ROOT / "tools/python/benchmark.py"), "--out", str(tmp / "bench"),
                              "--config", f"ACT-test=lerobot:{policy}", "--task", "TwoArmLift", "--seeds", "1",
                              "--episodes", "1", "--workers", "1", "--max-steps", "60",
                              "--record", str(tmp / "rec")], capture_output=True, text=True, timeout=600)
        self.assertEqual(run.returncode, 0, run.stderr[-3000:])
        episode = json.loads((tmp / "bench" / "episodes.jsonl").read_text().splitlines()[0])
        self.assertEqual(episode["missed_increments"], 0)
        # dgvd planned from the policy's proposals (a hold until the first one arrives).
        self.assertGreater(episode["statuses"].get("planning/none", 0), 30, episode["statuses"])
        self.assertGreater(episode["joint_travel_rad"], 0.01)
        recording, = (tmp / "rec").glob("*.mcap")
        horizons, origins = [], []
        with open(recording, "rb") as f:
            for _, channel, message in make_reader(f).iter_messages():
                if channel.topic.rsplit("/", 1)[-1] == "action_proposal":
                    p = dgv_ipc.ActionProposal.from_buffer_copy(message.data)
                    self.assertEqual(p.source_id, 0x4C52)
                    horizons.append(p.horizon)
                    origins.append(p.joint_state_sequence)
        self.assertGreater(len(horizons), 30)
        # ACT's whole chunk (10 steps), inferred anew every 5 periods (its n_action_steps) from
        # the joint state then: dgvd skips the periods elapsed since.
        self.assertEqual(set(horizons), {10})
        gaps = np.diff(sorted(set(origins)))
        self.assertTrue(len(gaps) > 5 and np.median(gaps) == 5 and gaps.min() >= 5, gaps)
        check = subprocess.run([str(DGV), "check-recording", str(recording)], capture_output=True, text=True,
                               timeout=300)
        self.assertEqual(check.returncode, 0, check.stderr[-2000:])
        # `;execute_steps=K` infers every K periods instead of every n_action_steps.
        run = subprocess.run([sys.executable, str(ROOT / "tools/python/benchmark.py"), "--out", str(tmp / "bench2"),
                              "--config", f"ACT-test=lerobot:{policy};execute_steps=2", "--task", "TwoArmLift",
                              "--seeds", "1", "--episodes", "1", "--workers", "1", "--max-steps", "40",
                              "--record", str(tmp / "rec2")], capture_output=True, text=True, timeout=600)
        self.assertEqual(run.returncode, 0, run.stderr[-3000:])
        recording, = (tmp / "rec2").glob("*.mcap")
        with open(recording, "rb") as f:
            origins = sorted({dgv_ipc.ActionProposal.from_buffer_copy(m.data).joint_state_sequence
                              for _, c, m in make_reader(f).iter_messages()
                              if c.topic.rsplit("/", 1)[-1] == "action_proposal"})
        gaps = np.diff(origins)
        self.assertTrue(len(gaps) > 5 and np.median(gaps) == 2 and gaps.min() >= 2, gaps)
        # The open-loop check reads every frame of the dataset through the policy.
        evaluated = subprocess.run([str(LEROBOT_PYTHON), str(ROOT / "tools/python/lerobot_eval.py"), "--policy",
                                    str(policy), "--dataset", str(self.dataset_dir)], capture_output=True, text=True,
                                   timeout=600)
        self.assertEqual(evaluated.returncode, 0, evaluated.stderr[-2000:])
        said = evaluated.stdout.strip()
        self.assertRegex(said, r": \d+ frames: joint increment R² -?\d+\.\d+, cosine per arm")
        self.assertIn(f": {len(self.dataset['episode_index'])} frames:", said)


if __name__ == "__main__":
    unittest.main()
