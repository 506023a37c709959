#!/usr/bin/env python3
"""A trained LeRobot policy (ACT or Diffusion Policy) as an outside policy of dgvd.

It sees what dgvd sees: `dgv observe` (started here) subscribes to `<namespace>/joint_state`
and `<namespace>/perception_priors` and turns each joint state into the observation the
policy was trained on (`dgv export --lerobot`, docs/lerobot.md). The policy runs with its own
pre- and post-processors and LeRobot's chunking: it infers a chunk (`predict_action_chunk`;
Diffusion Policy over its last `n_obs_steps` observations) and executes `n_action_steps`
periods of it before it infers again, from the newest observation (one that arrived while it
inferred is skipped). The chunk goes to `<namespace>/action_proposal` as an `ActionProposal`
computed from its joint state; dgvd, started with `planner.source = "proposal"`, skips the
periods already elapsed and executes the rest through its safety filter and ruckig, so an
inference that takes several periods costs no steps (Diffusion Policy proposes its whole
trained horizon, executing its `n_action_steps` of it). Between inferences the runner publishes
the same chunk with the gripper command of the current period (closed at ≥ 0.5). A new task
id (a task start) resets the policy.

    .venv-lerobot/bin/python tools/python/lerobot_policy.py --policy DIR/pretrained_model \\
        --namespace dgv --urdf configs/robots/dual_panda.urdf

Runs in the LeRobot environment (`bash tools/setup-lerobot.sh`). Stops on SIGTERM / SIGINT or
when `dgv observe` ends; `--timeout-s` ends it after that long without a joint state.
"""
import argparse
import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import dgv_ipc

ROOT = Path(__file__).resolve().parents[2]
# ActionProposal.source_id of a LeRobot policy.
SOURCE_ID = 0x4C52  # "LR"
OBJECT_DIMS, HAND_GEOMETRY_DIMS = 27, 10


def load_policy(path: Path):
    """The policy of a `pretrained_model` directory with its pre- and post-processors."""
    import torch
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    torch.set_num_threads(1)
    config = PreTrainedConfig.from_pretrained(path)
    config.device = "cpu"
    policy = get_policy_class(config.type).from_pretrained(path, config=config)
    policy.eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(path))
    return policy, pre, post


def observation_batch(policy, pre, state, environment_state, task):
    """One observation (`observation.state`, `observation.environment_state` as lists, the
    instruction) as the policy's pre-processed batch; a Diffusion Policy's window of
    observations takes it in as well."""
    import torch
    from lerobot.policies.utils import populate_queues

    batch = pre({
        "observation.state": torch.as_tensor(state, dtype=torch.float32),
        "observation.environment_state": torch.as_tensor(environment_state, dtype=torch.float32),
        "task": task,
    })
    # The pre-processor adds empty transition keys (an `action` among them).
    batch = {key: value for key, value in batch.items() if key.startswith("observation.")}
    if hasattr(policy, "_queues"):  # Diffusion Policy: its window of observations
        policy._queues = populate_queues(policy._queues, batch)
    return batch


def infer_chunk(policy, post, batch):
    """The chunk the policy infers from `batch` (`observation_batch`), post-processed:
    `[T × 16]` numpy, per step the 14 joint increments (rad) and the 2 gripper commands."""
    import torch

    with torch.no_grad():
        chunk = post(policy.predict_action_chunk(batch))
    return chunk.reshape(-1, dgv_ipc.JOINT_COUNT + dgv_ipc.ARM_COUNT).numpy()


class NewestLine:
    """The newest JSON line of a stream, read by a thread of its own: `get()` waits for a line
    newer than the last one it returned and gives it with the number of lines skipped since
    (None at the end of the stream)."""

    def __init__(self, stream):
        self.cond, self.line, self.count, self.taken, self.ended = threading.Condition(), None, 0, 0, False
        threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream):
        for text in stream:
            with self.cond:
                self.line, self.count = text, self.count + 1
                self.cond.notify()
        with self.cond:
            self.ended = True
            self.cond.notify()

    def get(self):
        with self.cond:
            self.cond.wait_for(lambda: self.count > self.taken or self.ended)
            if self.count == self.taken:
                return None
            missed, self.taken = self.count - self.taken - 1, self.count
            return json.loads(self.line), missed


def object_slots(policy) -> int:
    """The object slots of the policy's `observation.environment_state`."""
    width = policy.config.input_features["observation.environment_state"].shape[0]
    objects, rest = divmod(width - HAND_GEOMETRY_DIMS, OBJECT_DIMS)
    if rest or objects < 1:
        raise ValueError(f"observation.environment_state has {width} values: not objects × {OBJECT_DIMS} + "
                         f"{HAND_GEOMETRY_DIMS} (a dataset of `dgv export --lerobot`)")
    return objects


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", type=Path, required=True, help="a trained policy's pretrained_model directory")
    p.add_argument("--namespace", default="dgv")
    p.add_argument("--urdf", type=Path, help="the robot model dgvd runs (default: the embedded config's)")
    p.add_argument("--rate-hz", type=float, default=20.0, help="dgvd's daemon.rate_hz (the step period)")
    p.add_argument("--dgv", type=Path, default=ROOT / "target" / "release" / "dgv")
    p.add_argument("--timeout-s", type=float, default=None)
    p.add_argument("--execute-steps", type=int, default=None,
                   help="periods of each chunk executed before the next inference (default: the policy's n_action_steps)")
    args = p.parse_args()
    if args.execute_steps is not None and args.execute_steps < 1:
        p.error(f"--execute-steps {args.execute_steps}: allowed 1 or more")
    policy, pre, post = load_policy(args.policy)
    observe = [str(args.dgv), "--namespace", args.namespace, "observe", f"--objects={object_slots(policy)}"]
    if args.urdf:
        observe.append(f"--urdf={args.urdf}")
    if args.timeout_s:
        observe.append(f"--timeout-s={args.timeout_s}")
    observer = subprocess.Popen(observe, stdout=subprocess.PIPE, text=True, bufsize=1)
    signal.signal(signal.SIGTERM, lambda *_: observer.terminate())
    newest = NewestLine(observer.stdout)
    node = dgv_ipc.node()
    proposals = dgv_ipc.publisher(node, args.namespace, dgv_ipc.ActionProposal)
    period_ns = int(round(1e9 / args.rate_hz))
    execute = policy.config.n_action_steps if args.execute_steps is None else args.execute_steps
    if policy.config.type == "diffusion":
        # Propose the whole horizon the model was trained on (from the newest observation on):
        # an inference that takes longer than the executed steps (about 0.25 s here) still
        # leaves dgvd steps to execute until the next chunk arrives.
        policy.config.n_action_steps = policy.config.horizon - policy.config.n_obs_steps + 1
    task_id, sequence, inference_ms, skipped = None, 0, [], 0
    chunk, origin = None, None  # the current chunk (T × 16) and the joint state it was computed from
    print(f"lerobot_policy: {policy.config.type} from {args.policy}, proposing on {args.namespace}/action_proposal",
          file=sys.stderr, flush=True)
    try:
        while (line := newest.get()) is not None:
            seen, missed = line
            skipped += missed
            if seen["task_id"] != task_id:
                task_id, chunk = seen["task_id"], None
                policy.reset()
            batch = observation_batch(policy, pre, seen["state"], seen["environment_state"], seen["task"])
            k = None if chunk is None else seen["joint_state_sequence"] - origin
            if k is None or k >= execute:
                t0 = time.monotonic()
                chunk = infer_chunk(policy, post, batch)[:dgv_ipc.MAX_PROPOSAL_STEPS]
                origin, k = seen["joint_state_sequence"], 0
                inference_ms.append((time.monotonic() - t0) * 1e3)
            sequence += 1
            m = dgv_ipc.ActionProposal()
            m.sequence, m.timestamp_ns = sequence, dgv_ipc.monotonic_ns()
            m.joint_state_sequence, m.source_id, m.step_period_ns = origin, SOURCE_ID, period_ns
            m.set_steps(chunk[:, :dgv_ipc.JOINT_COUNT])
            now = chunk[min(k, len(chunk) - 1)]
            for arm in range(dgv_ipc.ARM_COUNT):
                m.gripper_command[arm] = 1.0 if float(now[dgv_ipc.JOINT_COUNT + arm]) >= 0.5 else 0.0
            proposals.send_copy(m)
    except KeyboardInterrupt:
        pass
    finally:
        observer.terminate()
        observer.wait()
    if inference_ms:
        ms = sorted(inference_ms)
        print(f"lerobot_policy: {sequence} proposals, {len(ms)} inferences, inference p50 {ms[len(ms) // 2]:.1f} ms, "
              f"p99 {ms[int(round((len(ms) - 1) * 0.99))]:.1f} ms, {skipped} observations skipped", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
