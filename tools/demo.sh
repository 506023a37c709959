#!/usr/bin/env bash
# The main job, from a fresh clone: builds dgvd and the tools, creates the Python environment
# if missing, starts dgvd on the embedded default config, drives it over shared memory from a
# Python client playing the arm driver, and prints what came back and the loop's timing.
#
#   bash tools/demo.sh [seconds]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
seconds=${1:-5}
bash tools/setup-python.sh
cargo build --release --quiet -p dgv-daemon -p dgv-tools
bin=target/release
namespace="demo$$"
config=$(mktemp --suffix=.toml)
trap 'rm -f "$config"; kill $dgvd_pid 2>/dev/null || true' EXIT
printf '[daemon]\nnamespace = "%s"\n' "$namespace" > "$config"
# The embedded default plus a private namespace, so the demo never meets a running daemon.
DGV_CONFIG_DIR="$root/configs" "$bin/dgvd" --config "$config" &
dgvd_pid=$!
sleep 0.5
"$bin/dgv" --namespace "$namespace" top --interval-s 1 --reports "$seconds" &
top_pid=$!
.venv/bin/python tools/python/example_client.py --namespace "$namespace" --seconds "$seconds"
wait $top_pid
kill -TERM $dgvd_pid
wait $dgvd_pid
echo "demo done: dgvd exited 0 after its final hold"
