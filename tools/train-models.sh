#!/usr/bin/env bash
# Reproduces the shipped models: records the TwoArmLift demonstrations (scripted expert,
# perturbations, seeds 0..199; resumable) and trains the full DGV model, the MLP-BC baseline
# and, with --ablations, the paper's four ablations, into configs/models/.
#
#   bash tools/train-models.sh [--ablations] [--epochs N]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
ablations=0
epochs=60
while [ $# -gt 0 ]; do
  case "$1" in
    --ablations) ablations=1 ;;
    --epochs) epochs=$2; shift ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
bash tools/setup-python.sh
cargo build --release --quiet -p dgv-daemon -p dgv-tools
.venv/bin/python tools/python/record_demos.py --task TwoArmLift --episodes 200 --out data/lift
variants=(full mlp-bc)
if [ $ablations = 1 ]; then variants+=(no-stg no-dsg no-joc no-da); fi
for v in "${variants[@]}"; do
  name=dgv_lift
  [ "$v" != full ] && name="dgv_lift_${v//-/_}"
  extra=()
  [ "$v" = mlp-bc ] && extra=(--hidden 128)
  target/release/dgv train data/lift --variant "$v" "${extra[@]}" --epochs "$epochs" --patience 10 --seed 1 \
    --out "configs/models/$name.safetensors"
done
