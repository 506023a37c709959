#!/usr/bin/env bash
# The main job, from a fresh clone: builds dgvd and the tools, creates the Python environment
# if missing, starts dgvd on the embedded default config, and runs one TwoArmLift episode in
# robosuite (MuJoCo physics) with a mid-episode target displacement, dgvd in the loop over
# shared memory. Prints success, dgvd's cycle timing and safety interventions.
#
#   bash tools/demo.sh [seed]
#
# With the trained model shipped in configs/models/dgv_lift_full.safetensors, dgvd drives the arms.
# Without one the scripted expert proposes ΔΠ chunks and dgvd executes them
# (planner.source = "proposal").
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
seed=${1:-0}
bash tools/setup-python.sh
cargo build --release --quiet -p dgvd -p dgv-tools
namespace="demo$$"
config=$(mktemp --suffix=.toml)
model="$root/configs/models/dgv_lift_full.safetensors"
trap 'rm -f "$config"; kill $dgvd_pid 2>/dev/null || true' EXIT
printf '[daemon]\nnamespace = "%s"\n' "$namespace" > "$config"
if [ -f "$model" ]; then
  # The ablation switches come from the model file itself.
  printf '[model]\npath = "%s"\n' "$model" >> "$config"
  planner=dgvd
else
  echo "demo: no trained model in configs/models/: the scripted expert proposes, dgvd executes"
  printf '[planner]\nsource = "proposal"\n' >> "$config"
  planner=expert
fi
DGV_CONFIG_DIR="$root/configs" target/release/dgvd --config "$config" &
dgvd_pid=$!
sleep 0.5
log=$(mktemp)
if ! (cd tools/python && "$root/.venv/bin/python" bridge.py --planner "$planner" --namespace "$namespace" \
  --task TwoArmLift --layout opposed --perturb --seed "$seed" --summary 2>"$log"); then
  echo "demo: the bridge failed:" >&2
  tail -20 "$log" >&2
  exit 1
fi
rm -f "$log"
kill -TERM $dgvd_pid
wait $dgvd_pid
echo "demo done: dgvd exited 0 after its final hold"
