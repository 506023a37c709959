#!/usr/bin/env bash
# Builds the fuzz targets with libFuzzer's coverage instrumentation and runs each one.
#   bash rt-tests/fuzz/run.sh                 # 20 s per target (what CI runs)
#   bash rt-tests/fuzz/run.sh 600             # 10 min per target
#   RUNS=10000000 bash rt-tests/fuzz/run.sh 0 inputs   # a fixed number of executions
#   MAX_LEN=1024 …                            # shorter inputs (default 65536 bytes)
# Sanitizer "none" builds on the stable toolchain; Rust's own checks (bounds, overflow: the
# build has debug assertions) and the targets' assertions are what can fail. Corpora grow in
# target/fuzz-corpus/<target> (seeded from rt-tests/fuzz/seeds/); a failing input is written to
# target/fuzz-artifacts/<target>/ and the script exits non-zero.
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root"
seconds=${1:-20}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(inputs config model recording)
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --version 0.13.2 --locked
export CARGO_TARGET_DIR="$root/target/fuzz"
cargo fuzz build -s none --fuzz-dir rt-tests/fuzz 2>&1 | grep -v "^\s*Compiling" | tail -n 3
bin="$CARGO_TARGET_DIR/x86_64-unknown-linux-gnu/release"
for t in "${targets[@]}"; do
  corpus="$root/target/fuzz-corpus/$t"
  artifacts="$root/target/fuzz-artifacts/$t/"
  mkdir -p "$corpus" "$artifacts"
  [ -d "rt-tests/fuzz/seeds/$t" ] && cp -n "rt-tests/fuzz/seeds/$t"/* "$corpus"/ 2>/dev/null || true
  limit=(-max_total_time="$seconds")
  [ -n "${RUNS:-}" ] && limit=(-runs="$RUNS")
  echo "== fuzz $t (${RUNS:-$seconds s})"
  "$bin/$t" "$corpus" "${limit[@]}" -max_len="${MAX_LEN:-65536}" -print_final_stats=1 -artifact_prefix="$artifacts" \
    2> "$root/target/fuzz-$t.log" || { tail -n 40 "$root/target/fuzz-$t.log"; echo "fuzz $t: FAILED (input in $artifacts)"; exit 1; }
  grep -E "stat::number_of_executed_units|stat::average_exec_per_sec|stat::new_units_added" "$root/target/fuzz-$t.log" | tr '\n' ' '
  echo
done
