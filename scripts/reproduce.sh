#!/usr/bin/env bash
# One command: set up ./.venv and reproduce the paper's experiments into ./out/reproduce
# (tables as Markdown/CSV/JSON, figures as PNG). Extra arguments go to `uuv-gym reproduce`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh plot
exec .venv/bin/uuv-gym reproduce "$@"
