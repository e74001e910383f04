"""Shared pieces of the SB3 training scripts (``train_residual.py``, ``train_gains.py``).

Every script trains on :func:`uuv_gym.sb3.make_vec_env` (one Rust batch) wrapped in
``VecMonitor`` and ``VecNormalize``, saves the model with its normalisation statistics
and metadata through :func:`uuv_gym.policy.save_policy`, draws the learning curve, and
evaluates the result on a held-out ``uuv-gym bench`` suite (fixed seeds that training,
which draws its episodes from ``--seed``, never uses).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from uuv_gym.commands.report import atomic_write, csv_text, json_text

#: Scenario distribution used for training: the default random mix of the environments
#: (all path and disturbance families, 0.5-1.5x the paper's amplitudes, +-20 %
#: perturbation, random initial offsets), 600-s episodes of 1-s decisions.
TRAIN_ENV: dict[str, Any] = {
    "scenario": "random",
    "decision_period": 1.0,
    "max_episode_steps": 600,
}


def base_parser(description: str, timesteps: int, n_envs: int) -> argparse.ArgumentParser:
    """Arguments every training script takes."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--timesteps", type=int, default=timesteps, help="training env steps")
    p.add_argument("--seed", type=int, default=0, help="seed of training and the agent")
    p.add_argument("--n-envs", type=int, default=n_envs, help="envs in the Rust batch")
    p.add_argument("--threads", type=int, default=1, help="Rust threads for the batch")
    p.add_argument("--out", default="runs", help="output folder (model, logs, curve)")
    p.add_argument("--name", default=None, help="model name (default: from the script)")
    p.add_argument(
        "--eval-suite", default="disturbance", help="held-out bench suite ('' to skip)"
    )
    p.add_argument("--eval-episodes", type=int, default=None, help="override episodes")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def make_env(env_id: str, n_envs: int, seed: int, threads: int, env_kwargs: dict[str, Any]) -> Any:
    """The training VecEnv: Rust batch -> VecMonitor -> VecNormalize."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from uuv_gym.sb3 import make_vec_env

    venv: Any = make_vec_env(env_id, n_envs=n_envs, seed=seed, num_threads=threads,
                             **env_kwargs)
    venv = VecMonitor(venv)
    return VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=0.99)


def progress_available() -> bool:
    """Whether SB3's progress bar can be shown (needs tqdm and rich)."""
    try:
        import rich  # noqa: F401
        import tqdm  # noqa: F401
    except ImportError:
        return False
    return True


def tensorboard_dir(out: Path) -> str | None:
    """TensorBoard log folder when tensorboard is installed, else None."""
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return None
    return str(out / "tb")


class CurveRecorder:
    """SB3 callback collecting (timesteps, episode return, IAE y_e per second) per
    finished episode, from the Monitor info and the env's metrics."""

    def __init__(self) -> None:
        from stable_baselines3.common.callbacks import BaseCallback

        rec = self

        class _CB(BaseCallback):  # type: ignore[misc]
            def _on_step(self) -> bool:
                for info in self.locals.get("infos", []):
                    ep = info.get("episode")
                    if ep is not None:
                        m = info.get("metrics", {})
                        dur = max(float(ep["l"]), 1.0)
                        rec.rows.append(
                            (
                                int(self.num_timesteps),
                                float(ep["r"]),
                                float(m.get("iae_ye", float("nan"))) / dur,
                            )
                        )
                return True

        self.rows: list[tuple[int, float, float]] = []
        self.callback = _CB()


def save_curve(rows: list[tuple[int, float, float]], out: Path, title: str) -> None:
    """Writes curve.csv and curve.png (episode return and IAE y_e per decision, with a
    moving average)."""
    atomic_write(out / "curve.csv",
                 csv_text(["timesteps", "episode_return", "iae_ye_per_step"], rows))
    if not rows:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = np.asarray(rows, dtype=float)
    k = max(1, len(a) // 30)
    kernel = np.ones(k) / k
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, col, label in (
        (axes[0], 1, "episode return"),
        (axes[1], 2, "IAE y_e / episode length [m]"),
    ):
        ax.plot(a[:, 0], a[:, col], ".", ms=2, alpha=0.3, color="tab:blue")
        if len(a) >= k:
            ax.plot(a[k - 1 :, 0], np.convolve(a[:, col], kernel, mode="valid"), color="tab:red",
                    label=f"moving mean ({k} episodes)")
            ax.legend(fontsize=8)
        ax.set_xlabel("timesteps")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write(out / "curve.png", buf.getvalue())


def evaluate(model_path: Path, suite: str, episodes: int | None, out: Path) -> dict[str, Any] | None:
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


def train(
    algo: str,
    env_id: str,
    env_kwargs: dict[str, Any],
    args: argparse.Namespace,
    model_kwargs: dict[str, Any],
    name: str,
) -> Path:
    """Trains, saves, draws the curve and evaluates; returns the model path."""
    import torch
    from stable_baselines3 import PPO, SAC

    from uuv_gym.policy import save_policy

    torch.set_num_threads(max(1, (os.cpu_count() or 1)))
    out = Path(args.out) / name
    out.mkdir(parents=True, exist_ok=True)
    venv = make_env(env_id, args.n_envs, args.seed, args.threads, env_kwargs)
    cls = {"ppo": PPO, "sac": SAC}[algo]
    model = cls("MlpPolicy", venv, seed=args.seed, verbose=0,
                tensorboard_log=tensorboard_dir(out), **model_kwargs)
    rec = CurveRecorder()
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=rec.callback,
                progress_bar=not args.no_progress and progress_available())
    wall = time.perf_counter() - t0
    print(f"trained {algo} on {env_id} for {args.timesteps} steps in {wall:.0f} s", flush=True)
    model_path = out / f"{name}.zip"
    save_policy(model, venv, model_path, env_id=env_id, env_kwargs=env_kwargs, algo=algo,
                timesteps=args.timesteps, seed=args.seed)
    save_curve(rec.rows, out, f"{name}: {algo.upper()} on {env_id}")
    atomic_write(out / "train.json", json_text(
        {"algo": algo, "env_id": env_id, "env_kwargs": env_kwargs,
         "model_kwargs": {k: str(v) for k, v in model_kwargs.items()},
         "timesteps": args.timesteps, "seed": args.seed, "n_envs": args.n_envs,
         "wall_seconds": round(wall, 1)}))
    evaluate(model_path, args.eval_suite, args.eval_episodes, out / "bench")
    return model_path
