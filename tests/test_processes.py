"""The envs across processes: Gymnasium's AsyncVectorEnv, SB3's SubprocVecEnv, and a
vector env whose thread pool was built before ``fork``.

The cases that fork on purpose run in a fresh interpreter (:func:`_in_fresh_interpreter`):
forking the pytest process is unsafe once an earlier test has imported JAX (the SBX
trainers), whose runtime threads may hold locks the child would then wait for forever.
The fresh interpreter imports uuv-gym, Gymnasium and NumPy only, and checks that JAX is
not loaded before it forks. SB3's SubprocVecEnv uses its default start method on Linux,
``forkserver``, whose server is a new process too.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import uuv_gym  # noqa: F401  (registers the ids)
from uuv_gym.envs import TrackResidualEnv
from uuv_gym.vector import TrackResidualVectorEnv

ID = "uuv_gym/TrackResidual-v0"
HERE = Path(__file__).resolve().parent


def _in_fresh_interpreter(case: str, *args: str) -> None:
    """Runs ``case(*args)`` of this module in a new Python process and fails with its
    stderr unless it exits with status 0."""
    code = (
        "import sys\n"
        f"sys.path.insert(0, {str(HERE)!r})\n"
        "import test_processes\n"
        f"test_processes.{case}(*{args!r})\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONSTARTUP"}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, env=env, check=False)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-4000:]


def _fork_context() -> Any:
    """The ``fork`` context, after checking that no JAX runtime can be inherited."""
    assert "jax" not in sys.modules, "JAX is loaded: forking could deadlock the child"
    return mp.get_context("fork")


def _make() -> gym.Env[Any, Any]:
    return TrackResidualEnv(max_episode_steps=5)


def _actions(n: int, k: int) -> np.ndarray:
    return np.random.default_rng(k).uniform(-1, 1, size=(n, 3)).astype(np.float32)


@pytest.mark.parametrize("context", ["fork", "spawn"])
def test_async_vector_env_matches_sync(context: str) -> None:
    if context == "fork":
        _in_fresh_interpreter("_async_matches_sync", context)
    else:
        _async_matches_sync(context)


def _async_matches_sync(context: str) -> None:
    if context == "fork":
        _fork_context()
    sync = gym.vector.SyncVectorEnv([_make, _make])
    asyn = gym.vector.AsyncVectorEnv([_make, _make], context=context)
    try:
        o1, _ = sync.reset(seed=3)
        o2, _ = asyn.reset(seed=3)
        np.testing.assert_array_equal(o1, o2)
        for k in range(8):  # across an episode end (5 decisions)
            r1 = sync.step(_actions(2, k))
            r2 = asyn.step(_actions(2, k))
            for a, b in zip(r1[:4], r2[:4]):
                np.testing.assert_array_equal(a, b)
    finally:
        sync.close()
        asyn.close()


def test_sb3_subproc_vec_env_matches_dummy() -> None:
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    dummy = DummyVecEnv([_make, _make])
    sub = SubprocVecEnv([_make, _make], start_method="forkserver")
    try:
        dummy.seed(11)
        sub.seed(11)
        np.testing.assert_array_equal(dummy.reset(), sub.reset())
        for k in range(8):
            r1 = dummy.step(_actions(2, k))
            r2 = sub.step(_actions(2, k))
            np.testing.assert_array_equal(r1[0], r2[0])
            # DummyVecEnv keeps rewards in float32, SubprocVecEnv in float64.
            np.testing.assert_array_equal(r1[1], np.float32(r2[1]))
            np.testing.assert_array_equal(r1[2], r2[2])
    finally:
        dummy.close()
        sub.close()


def _child_steps(env: TrackResidualVectorEnv, queue: Any) -> None:
    obs, *_ = env.step(np.zeros((env.num_envs, 3), np.float32))
    queue.put(obs)


def test_thread_pool_survives_fork() -> None:
    """The core's rayon pool does not exist in a forked child; the child builds its own
    (it must not hang or differ)."""
    _in_fresh_interpreter("_thread_pool_survives_fork")


def _thread_pool_survives_fork() -> None:
    env = TrackResidualVectorEnv(8, num_threads=2)
    env.reset(seed=0)
    env.step(np.zeros((8, 3), np.float32))  # the pool now exists in the parent
    ctx = _fork_context()
    queue = ctx.Queue()
    p = ctx.Process(target=_child_steps, args=(env, queue))
    p.start()
    child_obs = queue.get(timeout=60)
    p.join(timeout=60)
    assert p.exitcode == 0
    parent_obs, *_ = env.step(np.zeros((8, 3), np.float32))
    np.testing.assert_array_equal(child_obs, parent_obs)
    env.close()
