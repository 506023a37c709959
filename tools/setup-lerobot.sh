#!/usr/bin/env bash
# Creates (or completes) the LeRobot environment in .venv-lerobot from the pinned
# tools/python/requirements-lerobot.txt: lerobot 0.4.4 and torch 2.10 for the LeRobot baselines
# (`dgv export --lerobot`, lerobot-train, tools/python/lerobot_policy.py). A second environment
# because lerobot needs numpy 2 and the simulation numpy 1.26. Idempotent. About 8 GB (torch's
# wheels bring CUDA libraries, unused on CPU).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv="$root/.venv-lerobot"
req="$root/tools/python/requirements-lerobot.txt"
stamp="$venv/.requirements.sha256"
want=$(sha256sum "$req" | cut -d' ' -f1)
if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi
python3 -m venv "$venv"
"$venv/bin/pip" install --quiet --disable-pip-version-check -r "$req"
echo "$want" > "$stamp"
echo "LeRobot environment ready: $venv"
