#!/usr/bin/env bash
# Creates (or completes) the LeRobot environment in .venv-lerobot from the pinned
# tools/python/requirements-lerobot.txt: lerobot 0.4.4 and torch 2.10 for the LeRobot baselines
# (`dgv export --lerobot`, lerobot-train, tools/python/lerobot_policy.py). A second environment
# because lerobot needs numpy 2 and the simulation numpy 1.26. Idempotent. About 8 GB (torch's
# wheels bring CUDA libraries, unused on CPU).
set -euo pipefail
exec bash "$(dirname "$0")/setup-python.sh" .venv-lerobot tools/python/requirements-lerobot.txt
