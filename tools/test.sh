#!/usr/bin/env bash
# The project's test command (README, .ci/run): formatting, lints, every Rust test in release
# mode (the allocation proofs need it), and the Python mirror + client tests against real
# binaries.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
bash tools/setup-python.sh
bash tools/setup-lerobot.sh
cargo fmt --all -- --check
cargo clippy --release --workspace --all-targets -- -D warnings
cargo build --release --workspace
# Layers the compiler enforces: the planning core without iceoryx2, the IPC clients without
# candle and Foxglove (a workspace build unifies features, so these build on their own).
RUSTFLAGS="-D warnings" cargo check --release -p dgv-core -p dgv-robot -p dgv-recording
RUSTFLAGS="-D warnings" cargo check --release -p dgv-tools --no-default-features --bin dgv
cargo test --release --workspace
bash tools/package/test-deb.sh
bash rt-tests/fuzz/run.sh 20
(cd tools/python && "$root/.venv/bin/ruff" check .)
(cd tools/python && "$root/.venv/bin/python" -m unittest discover -s tests -p 'test_*.py' -v)
echo "all tests passed"
