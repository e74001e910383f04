#!/usr/bin/env bash
# Builds the one uuv-gym wheel (CPython stable ABI from 3.10, manylinux2014 via zig),
# installs it into a fresh virtualenv of every available CPython from 3.10 to 3.13 and
# runs scripts/wheel_smoke.py in each; then checks that every Python computed the same
# numbers bitwise (simulate, env, vector env and bench fingerprints).
#
# Usage: bash scripts/build_wheels.sh [--wheel FILE] [--out DIR] [--pythons "3.10 3.11 ..."]
#   --wheel FILE   test this wheel instead of building one
#   --out DIR      where the wheel, the virtualenvs and the logs go (default out/wheels)
#   --pythons LIST the minor versions to test (default "3.10 3.11 3.12 3.13")
#
# Needs cargo and network access to PyPI (or a pip cache): maturin and ziglang go into a
# tools virtualenv ($UUV_WHEEL_TOOLS, default $TMPDIR/uuv-gym-wheel-tools), numpy,
# gymnasium and tqdm into the test virtualenvs. An interpreter for version X.Y is the
# newest $PYENV_ROOT/versions/X.Y.*/bin/pythonX.Y, else pythonX.Y on PATH, else
# `uv python find X.Y`; a version with none is reported as not available.
# Exit status: 0 if every available Python passed and agreed, 1 otherwise, 2 on bad usage.
set -euo pipefail
cd "$(dirname "$0")/.."
root="$PWD"

wheel=""
out="out/wheels"
pythons="3.10 3.11 3.12 3.13"
while [ $# -gt 0 ]; do
  case "$1" in
    --wheel) wheel="${2:?--wheel needs a file}"; shift 2 ;;
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    --pythons) pythons="${2:?--pythons needs a list such as \"3.10 3.13\"}"; shift 2 ;;
    -h|--help) sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "build_wheels.sh: unknown argument '$1'; allowed: --wheel FILE, --out DIR, --pythons LIST" >&2; exit 2 ;;
  esac
done
mkdir -p "$out"
out="$(cd "$out" && pwd)"

find_python() {  # find_python X.Y -> prints an interpreter path or nothing
  local v="$1" c
  local pyenv_root="${PYENV_ROOT:-$HOME/.pyenv}"
  for c in $(ls -d "$pyenv_root"/versions/"$v".*/bin/python"$v" 2>/dev/null | sort -V -r) \
           "$(command -v "python$v" 2>/dev/null || true)" \
           "$(command -v uv >/dev/null 2>&1 && uv python find "$v" 2>/dev/null || true)"; do
    [ -n "$c" ] && [ -x "$c" ] || continue
    if "$c" -c "import sys; sys.exit(sys.version_info[:2] != tuple(map(int, '$v'.split('.'))) or sys.implementation.name != 'cpython')" 2>/dev/null; then
      echo "$c"
      return 0
    fi
  done
}

if [ -z "$wheel" ]; then
  tools="${UUV_WHEEL_TOOLS:-${TMPDIR:-/tmp}/uuv-gym-wheel-tools}"
  if [ ! -x "$tools/bin/maturin" ] || [ ! -d "$(ls -d "$tools"/lib/python3*/site-packages/ziglang 2>/dev/null | head -1)" ]; then
    echo "== tools virtualenv $tools (maturin, ziglang)"
    tool_py="$(find_python 3.11 || true)"
    "${tool_py:-python3}" -m venv "$tools"
    "$tools/bin/python" -m pip install --quiet "maturin>=1.7,<2" ziglang
  fi
  echo "== building the wheel (maturin build --release --zig --compatibility manylinux2014)"
  build_dir="$out/build"
  rm -rf "$build_dir"
  start=$(date +%s.%N)
  # The tools virtualenv first on PATH: maturin finds zig there (python -m ziglang).
  PATH="$tools/bin:$PATH" maturin build --release --zig --compatibility manylinux2014 \
    --out "$build_dir" 2>&1 | tail -n 3
  build_seconds=$(python3 -c "print(f'{$(date +%s.%N) - $start:.1f}')")
  wheel="$(ls "$build_dir"/*.whl)"
  echo "built in $build_seconds s"
fi
[ -f "$wheel" ] || { echo "build_wheels.sh: no wheel at '$wheel'" >&2; exit 2; }
wheel="$(cd "$(dirname "$wheel")" && pwd)/$(basename "$wheel")"
name="$(basename "$wheel")"
case "$name" in
  *-cp310-abi3-manylinux*_x86_64*.whl|*-cp310-abi3-manylinux*_aarch64*.whl) ;;
  *) echo "build_wheels.sh: $name is not a cp310-abi3 manylinux wheel" >&2; exit 1 ;;
esac
size_kb=$(( $(stat -c %s "$wheel") / 1024 ))
echo "wheel: $name ($size_kb KiB)"

status=0
summary=()
fingerprints=()
for v in $pythons; do
  py="$(find_python "$v" || true)"
  if [ -z "$py" ]; then
    summary+=("$v  not available")
    continue
  fi
  env_dir="$out/venv-$v"
  log="$out/smoke-$v.log"
  rm -rf "$env_dir"
  echo "== CPython $v ($py)"
  "$py" -m venv "$env_dir"
  if ! "$env_dir/bin/python" -m pip install --quiet --disable-pip-version-check "$wheel" >"$log" 2>&1; then
    cat "$log"
    summary+=("$v  FAIL (pip install)")
    status=1
    continue
  fi
  # Outside the source tree, so that the installed package is the one imported.
  if (cd "$env_dir" && "$env_dir/bin/python" "$root/scripts/wheel_smoke.py" --expect-abi3 \
        --fingerprint "$out/fingerprint-$v.json") 2>&1 | tee -a "$log"; then
    full="$("$env_dir/bin/python" -c 'import sys; print(sys.version.split()[0])')"
    summary+=("$v  passed (CPython $full; $(grep -o 'numpy [0-9.]*, gymnasium [0-9.]*' "$log" | head -1))")
    fingerprints+=("$out/fingerprint-$v.json")
  else
    summary+=("$v  FAIL (see $log)")
    status=1
  fi
done

if [ ${#fingerprints[@]} -gt 1 ]; then
  # Every Python must have computed the same numbers, bit for bit.
  if python3 - "${fingerprints[@]}" <<'EOF'
import json, sys
keys = ("simulate_metrics", "simulate_state_sha256", "env_rewards", "vector_sha256", "bench_sha256")
runs = [(p, json.load(open(p))) for p in sys.argv[1:]]
first_path, first = runs[0]
bad = [(p, k) for p, fp in runs[1:] for k in keys if fp.get(k) != first.get(k)]
for p, k in bad:
    print(f"{k}: {p} differs from {first_path}")
sys.exit(1 if bad else 0)
EOF
  then
    summary+=("bitwise: the ${#fingerprints[@]} Pythons computed identical numbers")
  else
    summary+=("bitwise: FAIL, the Pythons disagree (above)")
    status=1
  fi
fi

echo "== summary: $name ($size_kb KiB${build_seconds:+, built in $build_seconds s})"
printf '%s\n' "${summary[@]}"
exit $status
