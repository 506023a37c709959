#!/usr/bin/env bash
# Creates (or completes) a Python environment from pinned requirements: by default the
# project's .venv from tools/python/requirements.txt; `setup-python.sh VENV REQUIREMENTS`
# (paths relative to the checkout) for another one (tools/setup-lerobot.sh). Idempotent: a
# complete environment, made from the same requirements file, is left as it is.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv="$root/${1:-.venv}"
req="$root/${2:-tools/python/requirements.txt}"
stamp="$venv/.requirements.sha256"
# The default environment also holds dgv's own Python package (tools/python/pyproject.toml),
# installed editable: its console scripts (dgv-bench, dgv-record-demos, dgv-bridge) run the
# checkout's code.
package=
[ -z "${1:-}" ] && package="$root/tools/python"
want=$(cat "$req" ${package:+"$package/pyproject.toml"} | sha256sum | cut -d' ' -f1)
if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi
python3 -m venv "$venv"
"$venv/bin/pip" install --quiet --disable-pip-version-check -r "$req"
if [ -n "$package" ]; then
  "$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps -e "$package"
fi
echo "$want" > "$stamp"
echo "python environment ready: $venv"
