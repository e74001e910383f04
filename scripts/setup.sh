#!/usr/bin/env bash
# Creates ./.venv (Python 3.10+) if missing and installs uuv-gym into it in editable
# mode with the extras given as "$1" (e.g. "plot" or "test"). The Rust extension is
# built by maturin in the release profile. Idempotent; pip's cache makes reruns cheap.
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-plot}"
py="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$py" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e ".[${extras}]"
