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

What is shipped stays small:

* ``leaderboard.json``, which holds every run's per-episode metrics, is shipped as
  ``leaderboard.json.xz`` (the compact JSON, xz-compressed; ``xz -dc`` or
  :func:`lzma.open` reads it);
* a best model that is shipped under ``baselines/models/`` is not copied again into
  ``best-models/``: ``best-models/README.md`` names the shipped file, and the links of
  the shipped ``leaderboard.md`` point to it.
"""

from __future__ import annotations

import argparse
import json
import lzma
import os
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
#: Files of the experiment folder that are copied as they are.
RESULT_GLOBS = ("leaderboard.md", "leaderboard.csv", "runs.csv", "*.png")
#: The experiment's file with the per-episode data, and its shipped, compressed name.
LEADERBOARD_JSON = "leaderboard.json"
LEADERBOARD_XZ = "leaderboard.json.xz"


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


def best_model_stem(b: Mapping[str, Any]) -> str:
    """The file stem of a best model in ``best-models/`` (``sb3:ppo`` residual ->
    ``sb3-ppo-residual``), as the experiment names it."""
    return f"{b['trainer']}-{b['mode']}".replace(":", "-")


def compress_leaderboard(text: str) -> bytes:
    """``leaderboard.json`` text as the shipped ``leaderboard.json.xz``: the same data,
    compact (no indentation), xz-compressed."""
    data = json.loads(text)
    compact = json.dumps(data, separators=(",", ":"), allow_nan=False) + "\n"
    return lzma.compress(compact.encode("utf-8"), preset=9 | lzma.PRESET_EXTREME)


def drop_shipped_copies(dest: Path, shipped: Mapping[str, str], models: Path) -> None:
    """Removes from ``dest/best-models`` the models that are shipped under ``models``.

    Parameters
    ----------
    dest : Path
        The shipped results folder (``baselines/results/<name>``).
    shipped : mapping
        Shipped name (``residual_ppo``) -> best-model stem (``sb3-ppo-residual``).
    models : Path
        The folder of the shipped models.

    Raises
    ------
    SystemExit
        If a best model's zip is not byte-identical to the shipped one.
    """
    best = dest / "best-models"
    lines = ["# Best models", "",
             "The best seed of each (trainer, mode) of the experiment (see "
             "`../leaderboard.md`). Those shipped with the package's baselines "
             "(`baselines/models/`) are not repeated here: they are the same files under "
             "the shipped name.", "",
             "| best model | shipped as |", "|---|---|"]
    md = dest / "leaderboard.md"
    text = md.read_text(encoding="utf-8") if md.exists() else None
    from_dest = Path(os.path.relpath(models.resolve(), dest.resolve())).as_posix()
    from_best = Path(os.path.relpath(models.resolve(), best.resolve())).as_posix()
    for name, stem in sorted(shipped.items(), key=lambda kv: kv[1]):
        copy, ship = best / f"{stem}.zip", models / f"{name}.zip"
        if copy.exists() and copy.read_bytes() != ship.read_bytes():
            sys.exit(f"{copy} differs from {ship}: not removed")
        for suffix in (".zip", ".json", ".vecnormalize.pkl"):
            (best / f"{stem}{suffix}").unlink(missing_ok=True)
        lines.append(f"| `{stem}` | [`{name}.zip`]({from_best}/{name}.zip) (with its "
                     "`.json`, `.vecnormalize.pkl` and `.train.json`) |")
        if text is not None:
            text = text.replace(f"best-models/{stem}.zip", f"{from_dest}/{name}.zip")
    (best / "README.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    if text is not None:
        md.write_text(text, encoding="utf-8")


def ship(experiment: Path, results: Path, models: Path) -> None:
    """Copies the leaderboard and the chosen models (see the module docstring)."""
    board_text = (experiment / LEADERBOARD_JSON).read_text(encoding="utf-8")
    board = json.loads(board_text)
    name = board["experiment"]["name"]
    dest = results / name
    if dest.exists():
        shutil.rmtree(dest)
    (dest / "best-models").mkdir(parents=True)
    for pattern in RESULT_GLOBS:
        for f in sorted(experiment.glob(pattern)):
            shutil.copy2(f, dest / f.name)
    (dest / LEADERBOARD_XZ).write_bytes(compress_leaderboard(board_text))
    for f in sorted((experiment / "best-models").iterdir()):
        shutil.copy2(f, dest / "best-models" / f.name)
    stems: dict[str, str] = {}
    for shipped, b in choose(board["best_models"] or {}).items():
        src = experiment / "runs" / b["dirname"]
        size = (src / "model.zip").stat().st_size
        if size > MAX_MODEL_BYTES:
            sys.exit(f"{src / 'model.zip'}: {size} bytes, over the {MAX_MODEL_BYTES} limit")
        for fname, data in renamed_policy_files(src / "model.zip", shipped).items():
            (models / fname).write_bytes(data)
        if (src / "model.train.json").exists():
            shutil.copy2(src / "model.train.json", models / f"{shipped}.train.json")
        stems[shipped] = best_model_stem(b)
        print(f"{shipped}: {b['trainer']} {b['mode']} seed {b['seed']} (pareto on the "
              f"selection suite: {b['pareto']}, IAE y_e {b['iae_ye_change_pct']:+.1f} %), "
              f"{size} bytes")
    drop_shipped_copies(dest, stems, models)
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
