#!/usr/bin/env python3
"""Open-loop agreement of a trained LeRobot policy with a LeRobot dataset, in the terms of
`dgv model eval`: for every frame, the first step of the chunk the policy infers from that
frame's observation against the frame's `action` (the DGV trainer's first-period label,
`dgv export --lerobot`). Prints the joint-increment R² (pooled over the 14 joints) and each
arm's mean cosine.

    .venv-lerobot/bin/python tools/python/lerobot_eval.py --policy DIR/pretrained_model --dataset DS_DIR

`DS_DIR` is a dataset `dgv export --lerobot` wrote (held-out recordings for a held-out check).
Runs in the LeRobot environment (`bash tools/setup-lerobot.sh`).
"""
import argparse
import sys
from pathlib import Path

import dgv_ipc
from lerobot_policy import infer_chunk, load_policy, observation_batch


def agreement(labels, predicted):
    """(R² pooled over the joints, [mean cosine of arm 0, arm 1]) of `predicted` against
    `labels` (both `[frames × 14]`, rad per period)."""
    import numpy as np

    y, p = np.asarray(labels, dtype=np.float64), np.asarray(predicted, dtype=np.float64)
    r2 = 1.0 - ((y - p) ** 2).sum() / max(((y - y.mean(0)) ** 2).sum(), 1e-12)
    cosines = []
    for arm in range(dgv_ipc.ARM_COUNT):
        r = slice(arm * dgv_ipc.JOINTS_PER_ARM, (arm + 1) * dgv_ipc.JOINTS_PER_ARM)
        ny, npred = np.linalg.norm(y[:, r], axis=1), np.linalg.norm(p[:, r], axis=1)
        moving = (ny > 1e-9) & (npred > 1e-9)
        cosines.append(float(((y[moving, r] * p[moving, r]).sum(1) / (ny[moving] * npred[moving])).mean()))
    return float(r2), cosines


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", type=Path, required=True, help="a trained policy's pretrained_model directory")
    p.add_argument("--dataset", type=Path, required=True, help="a dataset written by `dgv export --lerobot`")
    args = p.parse_args()
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    policy, pre, post = load_policy(args.policy)
    dataset = LeRobotDataset("local/eval", root=args.dataset)
    labels, predicted, episode = [], [], None
    for i in range(len(dataset)):
        frame = dataset[i]
        if frame["episode_index"] != episode:
            episode = frame["episode_index"]
            policy.reset()
        batch = observation_batch(policy, pre, frame["observation.state"], frame["observation.environment_state"],
                                  frame["task"])
        chunk = infer_chunk(policy, post, batch)
        labels.append(frame["action"].numpy()[:dgv_ipc.JOINT_COUNT])
        predicted.append(chunk[0, :dgv_ipc.JOINT_COUNT])
    r2, cosines = agreement(labels, predicted)
    print(f"{args.policy}: {len(labels)} frames: joint increment R² {r2:.3f}, "
          f"cosine per arm {cosines[0]:.3f} / {cosines[1]:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
