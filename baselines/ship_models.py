"""Ship an experiment's results: the leaderboard into ``baselines/results/<name>/`` and
the best residual PPO, gain-scheduling PPO and residual SAC into ``baselines/models/``.

Usage::

    python baselines/ship_models.py [--experiment out/experiment/paper-rl]
        [--results baselines/results] [--models baselines/models]

The experiment's leaderboard already names the best seed of every (trainer, mode) (its
``[select]`` rule: Pareto runs on the held-out selection suite first, then the lowest
IAE y_e change). ``residual_ppo`` is the better of ``sb3:ppo`` and ``sbx:ppo`` in
residual mode by the same rule, ``gains_ppo`` likewise in gains mode, and
``residual_sac`` the better of the SAC trainers in residual mode. Each shipped model is
the run's ``model.zip`` with its metadata and ``VecNormalize`` statistics, renamed (the
metadata's statistics file name follows), and ``<name>.train.json`` (the run's training
record). Models over 2 MB are refused.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Any, Mapping

from uuv_gym.commands.experiment.leaderboard import selection_rank
from uuv_gym.policy import renamed_policy_files

HERE = Path(__file__).resolve().parent

#: Shipped name -> (algorithm, mode) it is chosen among.
SHIPPED: dict[str, tuple[str, str]] = {
    "residual_ppo": ("ppo", "residual"),
    "gains_ppo": ("ppo", "gains"),
    "residual_sac": ("sac", "residual"),
}
#: Largest shipped model file.
MAX_MODEL_BYTES = 2_000_000
#: Files of the experiment folder that are copied with the leaderboard.
RESULT_GLOBS = ("leaderboard.md", "leaderboard.csv", "leaderboard.json", "runs.csv", "*.png")


def _rank(b: Mapping[str, Any]) -> tuple[int, float, str]:
    """The leaderboard's selection rule, then the trainer id (a fixed tie-break)."""
    return (*selection_rank(b["pareto"], b.get("iae_ye_change_pct")), str(b["trainer"]))


def choose(best_models: Mapping[str, Mapping[str, Any]]) -> dict[str, Mapping[str, Any]]:
    """The shipped name -> the chosen best-model record of the leaderboard."""
    out: dict[str, Mapping[str, Any]] = {}
    for name, (algo, mode) in SHIPPED.items():
        cands = [b for b in best_models.values()
                 if str(b["trainer"]).split(":")[1] == algo and b["mode"] == mode]
        if cands:
            out[name] = min(cands, key=_rank)
    return out


def ship(experiment: Path, results: Path, models: Path) -> None:
    """Copies the leaderboard and the chosen models (see the module docstring)."""
    board = json.loads((experiment / "leaderboard.json").read_text(encoding="utf-8"))
    name = board["experiment"]["name"]
    dest = results / name
    if dest.exists():
        shutil.rmtree(dest)
    (dest / "best-models").mkdir(parents=True)
    for pattern in RESULT_GLOBS:
        for f in sorted(experiment.glob(pattern)):
            shutil.copy2(f, dest / f.name)
    for f in sorted((experiment / "best-models").iterdir()):
        shutil.copy2(f, dest / "best-models" / f.name)
    for shipped, b in choose(board["best_models"] or {}).items():
        src = experiment / "runs" / b["dirname"]
        size = (src / "model.zip").stat().st_size
        if size > MAX_MODEL_BYTES:
            sys.exit(f"{src / 'model.zip'}: {size} bytes, over the {MAX_MODEL_BYTES} limit")
        for fname, data in renamed_policy_files(src / "model.zip", shipped).items():
            (models / fname).write_bytes(data)
        if (src / "model.train.json").exists():
            shutil.copy2(src / "model.train.json", models / f"{shipped}.train.json")
        print(f"{shipped}: {b['trainer']} {b['mode']} seed {b['seed']} (pareto on the "
              f"selection suite: {b['pareto']}, IAE y_e {b['iae_ye_change_pct']:+.1f} %), "
              f"{size} bytes")
    print(f"leaderboard and best models of {name!r} in {dest}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--experiment", default="out/experiment/paper-rl", type=Path)
    p.add_argument("--results", default=HERE / "results", type=Path)
    p.add_argument("--models", default=HERE / "models", type=Path)
    args = p.parse_args()
    ship(args.experiment, args.results, args.models)


if __name__ == "__main__":
    main()
