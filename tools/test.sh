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
cargo test --release --workspace
bash tools/package/test-deb.sh
bash rt-tests/fuzz/run.sh 20
(cd tools/python && "$root/.venv/bin/ruff" check .)
(cd tools/python && "$root/.venv/bin/python" -m unittest discover -s tests -p 'test_*.py' -v)
echo "all tests passed"
