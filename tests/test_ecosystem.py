"""The README's "Use with ..." recipes: RL Zoo, RLlib, CleanRL-style loops, SBX and
Gymnasium's RecordVideo, each run for real on a tiny budget.

Recipes whose tool is missing are skipped. The slow ones (the rl_zoo3 train/enjoy/
record-video round trip, a few minutes of CPU on a shared 2-core machine) carry the
``heavy`` marker and run with ``pytest -m heavy``.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from types import ModuleType
from typing import Any, Iterator

import gymnasium as gym
import numpy as np
import pytest

import uuv_gym  # noqa: F401  (registers the ids in this process)

ROOT = Path(__file__).resolve().parents[1]
BASELINES = ROOT / "baselines"
ZOO = BASELINES / "zoo"


def _load_script(name: str) -> ModuleType:
    """Imports ``baselines/<name>.py`` as a module."""
    spec = importlib.util.spec_from_file_location(f"_eco_{name}", BASELINES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def _fresh_python(code: str, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    """Runs ``code`` in a fresh interpreter (no ``uuv_gym`` imported) from ``ROOT``."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)}
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code), *args], cwd=ROOT, env=env,
        capture_output=True, text=True, timeout=timeout, check=False,
    )


# -- the module-prefixed id ----------------------------------------------------------


def test_module_prefixed_id_in_a_fresh_interpreter() -> None:
    """A process that never imported uuv_gym needs the ``uuv_gym:`` prefix (what Ray
    workers and rl_zoo3 subprocesses are); the plain id fails there."""
    res = _fresh_python(
        """
        import gymnasium as gym
        try:
            gym.make("uuv_gym/TrackResidual-v0")
        except gym.error.NamespaceNotFound as exc:
            print("plain:", type(exc).__name__)
        v = gym.make_vec("uuv_gym:uuv_gym/TrackResidual-v0", num_envs=3,
                         vectorization_mode="vector_entry_point")
        e = gym.make("uuv_gym:uuv_gym/TrackGains-v0")
        print("prefixed:", type(v).__name__, v.num_envs, type(e.unwrapped).__name__)
        """
    )
    assert res.returncode == 0, res.stderr
    assert "plain: NamespaceNotFound" in res.stdout
    assert "prefixed: TrackResidualVectorEnv 3 TrackGainsEnv" in res.stdout


# -- RLlib -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ray_local() -> Iterator[Any]:
    pytest.importorskip("ray.rllib")
    from uuv_gym.commands.ray_engine import ray_session

    with ray_session(workers=2) as session:
        yield session


def test_rllib_one_iteration(ray_local: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """baselines/train_rllib.py: one PPO iteration on a local Ray instance, sampled by a
    remote EnvRunner on the native vector env; the checkpoint's policy acts."""
    from ray import cloudpickle

    train_rllib = _load_script("train_rllib")
    # Ray ships the script's functions to the workers by value, as for a script run as
    # __main__ (the workers cannot import a module loaded from a file path).
    cloudpickle.register_pickle_by_value(train_rllib)
    args = train_rllib.parser().parse_args([
        "--iterations", "1", "--num-env-runners", "1", "--envs-per-runner", "4",
        "--train-batch", "256", "--minibatch", "128", "--epochs", "1",
        "--out", str(tmp_path / "rllib"),
    ])
    rows = train_rllib.train(args)
    out = capsys.readouterr().out
    assert "env runners: 1 x uuv_gym.vector.TrackResidualVectorEnv(num_envs=4)" in out
    assert len(rows) == 1 and rows[0].iteration == 1
    assert rows[0].env_steps == 256 and rows[0].env_steps_total == 256
    assert rows[0].steps_per_second > 0
    assert "iteration    1:" in out and "steps/s" in out
    progress = (tmp_path / "rllib" / "progress.csv").read_text().splitlines()
    assert progress[0].startswith("iteration,env_steps") and len(progress) == 2

    import torch
    from ray.rllib.core.columns import Columns
    from ray.rllib.core.rl_module.rl_module import RLModule

    module_dir = (tmp_path / "rllib" / "checkpoint" / "learner_group" / "learner"
                  / "rl_module" / "default_policy")
    module = RLModule.from_checkpoint(str(module_dir))
    env = gym.make("uuv_gym/TrackResidual-v0", **train_rllib.ENV_KWARGS["residual"])
    obs, _ = env.reset(seed=0)
    with torch.no_grad():
        dist_inputs = module.forward_inference({Columns.OBS: torch.from_numpy(obs[None])})[
            Columns.ACTION_DIST_INPUTS]
    # A diagonal Gaussian over the 3 residuals: means and log-stds.
    assert tuple(dist_inputs.shape) == (1, 6)
    assert torch.isfinite(dist_inputs).all()


def test_rllib_rejects_bad_numbers() -> None:
    train_rllib = _load_script("train_rllib")
    with pytest.raises(ValueError, match=r"invalid --envs-per-runner: got 0; allowed"):
        train_rllib.check_args(train_rllib.parser().parse_args(["--envs-per-runner", "0"]))
    with pytest.raises(ValueError, match=r"invalid --minibatch: got 512; allowed: at most"):
        train_rllib.check_args(train_rllib.parser().parse_args(["--train-batch", "256"]))
    assert train_rllib.main(["--iterations", "0"]) == 2
