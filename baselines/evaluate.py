"""Evaluate the classical controllers and the committed SB3 models on every bench suite.

Usage::

    python baselines/evaluate.py [--suites paper,disturbance,perturbation,stress]
        [--models baselines/models/*.zip] [--out out/bench]

For each suite this runs ``uuv-gym bench --suite SUITE --controllers smc,smc_do,opsmc_do
--policy MODEL ...`` (the committed models by default) and leaves results.md, .csv,
.json and the box plots in ``OUT/SUITE``; ``baselines/readme_tables.py`` writes the
tables of ``docs/bench.md`` from these files.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _rel(p: Path) -> str:
    """``p`` relative to the working directory when it is below it (shorter commands in
    the results), else absolute."""
    try:
        return str(p.relative_to(Path.cwd()))
    except ValueError:
        return str(p)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--suites", default="paper,disturbance,perturbation,stress")
    p.add_argument(
        "--models",
        nargs="*",
        default=sorted(_rel(m) for m in (HERE / "models").glob("*.zip")),
        help="SB3 models saved by the training scripts (default: baselines/models/*.zip)",
    )
    p.add_argument("--controllers", default="smc,smc_do,opsmc_do")
    p.add_argument("--out", default="out/bench")
    args = p.parse_args()
    for suite in [s for s in args.suites.split(",") if s]:
        cmd = [sys.executable, "-m", "uuv_gym", "bench", "--suite", suite,
               "--controllers", args.controllers, "--out", str(Path(args.out) / suite)]
        for m in args.models:
            cmd += ["--policy", m]
        print("+", " ".join(cmd), flush=True)
        status = subprocess.run(cmd, check=False).returncode
        if status != 0:  # the bench printed its one-line error
            sys.exit(status)


if __name__ == "__main__":
    main()
