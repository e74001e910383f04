#!/usr/bin/env bash
# One command: set up ./.venv with the test extras and run every check and test:
# rustfmt, clippy (-D warnings), cargo test (no Python needed), pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh test
cargo fmt --all -- --check
cargo clippy --all-targets -- -D warnings
cargo clippy --all-targets --features python -- -D warnings
cargo test --all-targets
export MPLBACKEND=Agg
.venv/bin/python -m pytest -q
