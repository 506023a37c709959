#!/usr/bin/env bash
# dgvd's wake-up latency and cycle compute with `dgv foxglove` serving a subscribed client
# against the same without it: dgvd with the shipped model at 20 Hz, joint states from
# `dgv pub --generate` at 100 Hz, each run recorded for SECONDS and reported by
# `dgv cycle-report`. Usage: bash tools/foxglove/bridge-overhead.sh [SECONDS]
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$root"
seconds=${1:-30}
cargo build --release --quiet -p dgvd -p dgv-tools --example foxglove_client
out=$(mktemp -d)
pids=()
trap 'kill ${pids[@]} 2>/dev/null || true; rm -rf "$out"' EXIT
run() {  # run NAME WITH_BRIDGE
  local ns="fgload$$$1" config="$out/$1.toml"
  printf '[daemon]\nnamespace = "%s"\nrate_hz = 20.0\n[model]\npath = "%s"\n' "$ns" "$root/configs/models/dgv_lift.safetensors" > "$config"
  DGV_CONFIG_DIR="$root/configs" target/release/dgvd --config "$config" 2>/dev/null & pids+=($!)
  local dgvd=$!
  sleep 1
  target/release/dgv -n "$ns" pub joint_state --generate --rate 100 2>/dev/null & pids+=($!)
  local driver=$!
  target/release/dgv -n "$ns" pub task_command --command start --arms both --instruction "lift the pot" 2>/dev/null
  if [ "$2" = yes ]; then
    target/release/dgv -n "$ns" foxglove --port 0 2> "$out/bridge.log" & pids+=($!)
    local bridge=$!
    sleep 1
    local url; url=$(grep -o 'ws://[0-9.:]*' "$out/bridge.log")
    target/release/examples/foxglove_client "$url" "$((seconds + 2))" > "$out/client.txt" & pids+=($!)
    sleep 1
  fi
  target/release/dgv -n "$ns" record --out "$out/$1.mcap" --duration-s "$seconds" 2>/dev/null
  echo "== $1 (bridge: $2)"
  target/release/dgv cycle-report --slowest 0 "$out/$1.mcap" | sed -n 2p
  if [ "$2" = yes ]; then wait "${pids[-1]}"; sed 's/^/   client: /' "$out/client.txt"; kill "$bridge"; fi
  kill "$driver" "$dgvd"; wait "$dgvd" 2>/dev/null || true
}
run without no
run with yes
