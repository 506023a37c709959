#!/usr/bin/env python3
"""LeRobot's side of `dgv export --lerobot`: reads the exporter's JSON lines on stdin (a header
with the fps and the feature names, then one episode a line) and writes them as a LeRobot v3
dataset in OUT with LeRobot's own writer (`LeRobotDataset.create`, `add_frame`,
`save_episode`, `finalize`). Runs in the LeRobot environment (`.venv-lerobot`, made by
`bash tools/setup-lerobot.sh`); `dgv export --lerobot REC… OUT` starts it. The features are
described in docs/lerobot.md.
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

FEATURES = ("observation.state", "observation.environment_state", "action")
# The exporter's keys of each feature's rows.
ROWS = {"observation.state": "state", "observation.environment_state": "environment_state", "action": "action"}


def features(names):
    return {key: dict(dtype="float32", shape=(len(names[key]),), names=list(names[key])) for key in FEATURES}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", type=Path, help="the new dataset's directory")
    p.add_argument("--repo-id", default=None, help="the dataset's repo_id (default local/<OUT's name>)")
    args = p.parse_args()
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    header = json.loads(sys.stdin.readline())
    fps = float(header["fps"])
    if fps != round(fps) or fps <= 0:
        print(f"lerobot_dataset: fps {fps} is not a positive whole number (LeRobot's fps is an integer)",
              file=sys.stderr)
        return 2
    dataset = LeRobotDataset.create(repo_id=args.repo_id or f"local/{args.out.name}", fps=int(fps),
                                    features=features(header["names"]), root=args.out, robot_type="dual_panda",
                                    use_videos=False)
    episodes = 0
    for line in sys.stdin:
        episode = json.loads(line)
        rows = {key: np.asarray(episode[ROWS[key]], dtype=np.float32) for key in FEATURES}
        task = episode["task"] or "(no instruction)"
        for t in range(len(rows["action"])):
            dataset.add_frame({**{key: rows[key][t] for key in FEATURES}, "task": task})
        dataset.save_episode()
        episodes += 1
    dataset.finalize()
    if episodes == 0:
        print("lerobot_dataset: no episodes", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
