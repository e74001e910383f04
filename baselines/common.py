"""Shared command line of the training scripts (``train_residual.py``, ``train_gains.py``).

The training itself is :func:`uuv_gym.commands.training.train_one` (the same code as
``uuv-gym experiment``): one Rust batch wrapped in ``VecMonitor`` and ``VecNormalize``,
the model saved with its normalisation statistics and metadata, the learning curve. This
module adds the argument parser, TensorBoard logs when tensorboard is installed, and the
evaluation on a held-out ``uuv-gym bench`` suite (fixed seeds that training, which draws
its episodes from ``--seed``, never uses).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Optional

from uuv_gym.commands.ray_engine import thread_env
from uuv_gym.commands.training import BACKENDS, TrainResult, train_one


def base_parser(description: str, default_timesteps: str) -> argparse.ArgumentParser:
    """Arguments every training script takes (``--n-envs`` and ``--timesteps`` default to
    the trainer's own values)."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--backend", choices=BACKENDS, default="sb3",
                   help="sb3 (Stable-Baselines3, torch) or sbx (SBX, JAX)")
    p.add_argument("--timesteps", type=int, default=None,
                   help=f"training env steps (default: {default_timesteps})")
    p.add_argument("--seed", type=int, default=0, help="seed of training and the agent")
    p.add_argument("--n-envs", type=int, default=None,
                   help="envs in the Rust batch (default: the trainer's, 16 PPO, 4 SAC/TD3)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch, JAX (when not set in the environment) and Rust threads")
    p.add_argument("--out", default="runs", help="output folder (model, logs, curve)")
    p.add_argument("--name", default=None, help="model name (default: from the script)")
    p.add_argument(
        "--eval-suite", default="disturbance", help="held-out bench suite ('' to skip)"
    )
    p.add_argument("--eval-episodes", type=int, default=None, help="override episodes")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def tensorboard_dir(out: Path) -> Optional[str]:
    """TensorBoard log folder when tensorboard is installed, else None."""
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return None
    return str(out / "tb")


def evaluate(
    model_path: Path, suite: str, episodes: Optional[int], out: Path
) -> Optional[dict[str, Any]]:
    """Runs ``uuv-gym bench --suite SUITE --controllers opsmc_do --policy MODEL`` and
    returns its results.json (exits with the bench's status if it fails: the bench has
    printed its one-line error)."""
    if not suite:
        return None
    cmd = [sys.executable, "-m", "uuv_gym", "bench", "--suite", suite,
           "--controllers", "opsmc_do", "--policy", str(model_path), "--out", str(out)]
    if episodes is not None:
        cmd += ["--episodes", str(episodes)]
    print("evaluating:", " ".join(cmd), flush=True)
    status = subprocess.run(cmd, check=False).returncode
    if status != 0:
        sys.exit(status)
    with open(out / "results.json", encoding="utf-8") as f:
        result: dict[str, Any] = json.load(f)
    return result


def train(trainer: str, mode: str, args: argparse.Namespace, name: str,
          timesteps: int) -> TrainResult:
    """Trains with :func:`~uuv_gym.commands.training.train_one` into ``OUT/NAME/``
    (model, statistics, metadata, ``NAME.train.json``, curve.csv, curve.png), then
    evaluates on the held-out suite into ``OUT/NAME/bench``.

    Exits with status 2 and a one-line message for invalid arguments.
    """
    for k, v in thread_env(args.threads).items():
        os.environ.setdefault(k, v)  # before JAX is imported
    out = Path(args.out) / name
    tb = tensorboard_dir(out)
    try:
        result = train_one(
            trainer, mode, seed=args.seed, timesteps=timesteps, out=out, name=name,
            n_envs=args.n_envs, threads=args.threads, progress=not args.no_progress,
            curve_png=True,
            hyperparameters={"model": {"tensorboard_log": tb}} if tb else None,
        )
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    print(f"trained {trainer} on {mode} for {result.timesteps} steps in "
          f"{result.wall_seconds:.0f} s ({result.timesteps / result.wall_seconds:.0f} "
          f"steps/s): {result.model_path}", flush=True)
    evaluate(result.model_path, args.eval_suite, args.eval_episodes, out / "bench")
    return result
