#!/usr/bin/env bash
# One command: set up ./.venv with the test extras and run every check and test:
# rustfmt, clippy (-D warnings), cargo test (no Python needed), the import contracts of
# pyproject.toml's [tool.importlinter] (the library never imports uuv_gym.commands), pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh test
cargo fmt --all -- --check
cargo clippy --all-targets -- -D warnings
cargo clippy --all-targets --features python -- -D warnings
cargo test --all-targets
.venv/bin/lint-imports
export MPLBACKEND=Agg
.venv/bin/python -m pytest -q
