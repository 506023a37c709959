#!/usr/bin/env bash
# The whole benchmark suite, as an operator runs it on the robot PC before trusting dgvd with
# the arms. Every bench prints p50/p99/p99.9/max and writes JSON + PNG into OUT.
#   bash rt-tests/run-suite.sh [SECONDS] [OUT] [--stress N]   # jitter phases SECONDS each (60)
# --stress N runs the jitter benches a second time under `stress-ng --cpu N`.
# Needs cyclictest and stress-ng (apt install rt-tests stress-ng) and root (or the systemd
# unit's RLIMIT_RTPRIO) for SCHED_FIFO.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
seconds=${1:-60}
out=${2:-results/rt}
stress=0
[ "${3:-}" = --stress ] && stress=${4:-2}
mkdir -p "$out"
need() { command -v "$1" >/dev/null || { apt-get update -qq && apt-get install -y -qq "$2" >/dev/null; }; }
need cyclictest rt-tests
cargo build --release --quiet -p dgvd -p dgv-rt-tests
bin=target/release
model="$root/configs/models/dgv_lift.safetensors"
jitter() { # name rate extra...
  local name=$1 rate=$2
  shift 2
  echo "== jitter $name"
  "$bin/bench-jitter" --rate-hz "$rate" --seconds "$seconds" --model "$model" \
    --json "$out/jitter_$name.json" --png "$out/jitter_$name.png" "$@"
}
jitter 20hz 20
jitter 1khz 1000
if [ "$stress" -gt 0 ]; then
  need stress-ng stress-ng
  jitter 20hz_stress 20 --stress-cpus "$stress"
  jitter 1khz_stress 1000 --stress-cpus "$stress"
fi
echo "== latency"
"$bin/bench-latency" --rate-hz 20 --samples 600 --model "$model" --out "$out"
"$bin/bench-latency" --rate-hz 1000 --samples 5000 --model "$model" --out "$out"
echo "== scaling"
"$bin/bench-dgv" --out "$out"
echo "== reference"
"$bin/bench-reference" --model "$model" --out "$out"
echo "== whole cycle on recorded inputs"
"$bin/bench-cycle" --model "$model" --out "$out"
echo "suite done: $out"
