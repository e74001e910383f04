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
# The editable install writes uuv_gym/_core.abi3.so; a version-specific module left by
# another build (_core.cpython-311-x86_64-linux-gnu.so copied from cargo) would shadow it,
# since Python prefers that suffix.
rm -f uuv_gym/_core.*.so
.venv/bin/python -m pip install --quiet -e ".[${extras}]"
