#!/usr/bin/env python3
"""A trained LeRobot policy (ACT or Diffusion Policy) as an outside policy of dgvd.

It sees what dgvd sees: `dgv observe` (started here) subscribes to `<namespace>/joint_state`
and `<namespace>/perception_priors` and turns each joint state into the observation the
policy was trained on (`dgv export --lerobot`, docs/lerobot.md). The policy runs with its own
pre- and post-processors and LeRobot's own chunking (`select_action`: ACT and Diffusion
Policy infer a chunk, then execute `n_action_steps` of it before the next inference). On each
joint state the runner publishes the rest of the current chunk as an `ActionProposal` on
`<namespace>/action_proposal`; dgvd, started with `planner.source = "proposal"`, executes it
through its safety filter and ruckig. The gripper command is the current step's, closed at
≥ 0.5. A new task id (a task start) resets the policy.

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
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import dgv_ipc  # noqa: E402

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


def queued_actions(policy):
    """The actions LeRobot's `select_action` keeps for the next steps (normalized)."""
    if hasattr(policy, "_action_queue"):  # ACT
        return list(policy._action_queue)
    queues = getattr(policy, "_queues", None)  # Diffusion Policy
    return list(queues["action"]) if queues and "action" in queues else []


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
    args = p.parse_args()
    import torch

    policy, pre, post = load_policy(args.policy)
    observe = [str(args.dgv), "--namespace", args.namespace, "observe", f"--objects={object_slots(policy)}"]
    if args.urdf:
        observe.append(f"--urdf={args.urdf}")
    if args.timeout_s:
        observe.append(f"--timeout-s={args.timeout_s}")
    observer = subprocess.Popen(observe, stdout=subprocess.PIPE, text=True, bufsize=1)
    signal.signal(signal.SIGTERM, lambda *_: observer.terminate())
    node = dgv_ipc.node()
    proposals = dgv_ipc.publisher(node, args.namespace, dgv_ipc.ActionProposal)
    period_ns = int(round(1e9 / args.rate_hz))
    task_id, sequence, inference_ms = None, 0, []
    print(f"lerobot_policy: {policy.config.type} from {args.policy}, proposing on {args.namespace}/action_proposal",
          file=sys.stderr, flush=True)
    try:
        for line in observer.stdout:
            seen = json.loads(line)
            if seen["task_id"] != task_id:
                task_id = seen["task_id"]
                policy.reset()
            t0 = time.monotonic()
            batch = pre({
                "observation.state": torch.tensor(seen["state"], dtype=torch.float32),
                "observation.environment_state": torch.tensor(seen["environment_state"], dtype=torch.float32),
                "task": seen["task"],
            })
            with torch.no_grad():
                now = policy.select_action(batch)
                chunk = [post(a).reshape(-1) for a in [now, *queued_actions(policy)]]
            chunk = chunk[:dgv_ipc.MAX_PROPOSAL_STEPS]
            inference_ms.append((time.monotonic() - t0) * 1e3)
            sequence += 1
            m = dgv_ipc.ActionProposal()
            m.sequence, m.timestamp_ns = sequence, dgv_ipc.monotonic_ns()
            m.joint_state_sequence, m.source_id, m.step_period_ns = seen["joint_state_sequence"], SOURCE_ID, period_ns
            m.set_steps([a[:dgv_ipc.JOINT_COUNT].tolist() for a in chunk])
            for arm in range(dgv_ipc.ARM_COUNT):
                m.gripper_command[arm] = 1.0 if float(chunk[0][dgv_ipc.JOINT_COUNT + arm]) >= 0.5 else 0.0
            proposals.send_copy(m)
    except KeyboardInterrupt:
        pass
    finally:
        observer.terminate()
        observer.wait()
    if inference_ms:
        ms = sorted(inference_ms)
        print(f"lerobot_policy: {len(ms)} proposals, inference p50 {ms[len(ms) // 2]:.1f} ms, "
              f"p99 {ms[int(round((len(ms) - 1) * 0.99))]:.1f} ms", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
