"""Training (uuv_gym.commands.training) and saved policies of both backends: every trainer
trains, saves and loads; a loaded policy acts as ``model.predict`` on
``VecNormalize.normalize_obs``; the bench evaluates an SBX model, identically twice;
training is reproducible where the libraries allow; bad arguments are ValueErrors. No
timing is asserted."""

from __future__ import annotations

import csv
import json
import math
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from uuv_gym import _core  # noqa: E402
from uuv_gym.commands import training  # noqa: E402
from uuv_gym.commands.cli import main  # noqa: E402
from uuv_gym.commands.training import (  # noqa: E402
    TRAIN_MODES,
    TRAINERS,
    default_hyperparameters,
    env_id,
    train_env_kwargs,
    train_one,
)
from uuv_gym.policy import load_policy, model_class  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

TINY_SUITE = """\
name = "tiny"
description = "two 60-s episodes"

[[group]]
name = "g0"
episodes = 2
seed = 7
duration = 60

[group.env]
path = ["helix", "sinusoid"]
disturbance = ["gauss-markov", "steps"]
"""

#: Small and fast: short episodes (the curve gets rows), small nets, short rollouts.
TINY_HP: dict[str, dict[str, Any]] = {
    "ppo": {"model": {"n_steps": 64, "batch_size": 64, "n_epochs": 2,
                      "policy_kwargs": {"net_arch": [16, 16]}},
            "env": {"max_episode_steps": 40}},
    "sac": {"model": {"learning_starts": 64, "batch_size": 32, "buffer_size": 2000,
                      "policy_kwargs": {"net_arch": [16, 16]}},
            "env": {"max_episode_steps": 40}},
    "td3": {"model": {"learning_starts": 64, "batch_size": 32, "buffer_size": 2000,
                      "policy_kwargs": {"net_arch": [16, 16]}},
            "env": {"max_episode_steps": 40}},
}
STEPS = 256


def _needs(trainer: str) -> None:
    if trainer.startswith("sbx:"):
        pytest.importorskip("sbx")


def _train(trainer: str, out: Path, seed: int = 0, name: str = "model") -> training.TrainResult:
    _needs(trainer)
    algo = trainer.split(":")[1]
    return train_one(trainer, "residual", seed, STEPS, out, name=name, n_envs=2,
                     hyperparameters=TINY_HP[algo], threads=1)


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> dict[str, training.TrainResult]:
    """Every trainer, trained once for the module (lazily, per trainer)."""
    return {}


def _get(trained: dict[str, training.TrainResult], trainer: str,
         tmp_path_factory: pytest.TempPathFactory) -> training.TrainResult:
    if trainer not in trained:
        trained[trainer] = _train(trainer, tmp_path_factory.mktemp(trainer.replace(":", "_")))
    return trained[trainer]


def _obs(n: int = 5) -> np.ndarray:
    core = _core.BatchCore("residual", n, {}, 3)
    obs: np.ndarray = core.reset(mask=np.zeros(n, dtype=np.bool_))
    return obs


# -- hyperparameters ----------------------------------------------------------------------


def test_defaults_are_json_and_fresh() -> None:
    for t in TRAINERS:
        for m in TRAIN_MODES:
            hp = default_hyperparameters(t, m)
            assert set(hp) == {"n_envs", "model", "env"}
            assert json.loads(json.dumps(hp)) == hp
            hp["model"]["gamma"] = 0.5
            assert default_hyperparameters(t, m)["model"]["gamma"] != 0.5
    # SBX PPO starts sane; PPO hyperparameters are equal across backends.
    assert default_hyperparameters("sbx:ppo", "residual")["model"]["policy_kwargs"][
        "ortho_init"] is True
    assert default_hyperparameters("sbx:ppo", "gains") == default_hyperparameters(
        "sb3:ppo", "gains")
    assert default_hyperparameters("sbx:sac", "residual") == default_hyperparameters(
        "sb3:sac", "residual")
    assert env_id("residual") == "uuv_gym/TrackResidual-v0"
    assert env_id("gains") == "uuv_gym/TrackGains-v0"
    assert train_env_kwargs("residual")["residual_scale"] == 2000.0
    assert train_env_kwargs("gains")["gain_range"] == 4.0
    _core.BatchCore("gains", 1, train_env_kwargs("gains"), 0)  # valid env arguments


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"trainer": "sbx:td3"}, r"invalid trainer: got 'sbx:td3'; allowed: 'sb3:ppo'"),
        ({"mode": "direct"}, r"invalid mode: got 'direct'; allowed: 'residual', 'gains'"),
        ({"seed": -1}, r"invalid seed: got -1; allowed: an integer in \[0, 2147483647\]"),
        ({"seed": 1.5}, r"invalid seed: got 1.5"),
        ({"timesteps": 0}, r"invalid timesteps: got 0; allowed: an integer >= 1"),
        ({"n_envs": 0}, r"invalid n_envs: got 0; allowed: an integer >= 1"),
        ({"threads": 0}, r"invalid threads: got 0; allowed: an integer >= 1"),
        ({"name": "a/b"}, r"invalid name: got 'a/b'"),
        ({"hyperparameters": {"lr": 1}},
         r"invalid hyperparameters key: got 'lr'; allowed: n_envs, model, env, vecnormalize"),
        ({"hyperparameters": {"vecnormalize": {"norm": False}}},
         r"invalid hyperparameters\['vecnormalize'\] key: got 'norm'; allowed: norm_obs"),
        ({"n_envs": None, "hyperparameters": {"n_envs": True}}, r"invalid n_envs: got True"),
        ({"hyperparameters": {"model": 3}}, r"invalid hyperparameters\['model'\]: got 3"),
        ({"hyperparameters": {"model": {"gama": 0.9}}},
         r"invalid hyperparameters\['model'\] key for sb3:ppo: got 'gama'; allowed: .*gamma"),
        ({"hyperparameters": {"model": {"seed": 3}}},
         r"invalid hyperparameters\['model'\] key for sb3:ppo: got 'seed'"),
        ({"hyperparameters": {"model": {"policy_kwargs": {"netarch": [4]}}}},
         r"invalid policy_kwargs key for sb3:ppo: got 'netarch'; allowed: .*net_arch"),
        ({"hyperparameters": {"model": {"policy_kwargs": {"activation_fn": "elu"}}}},
         r"invalid policy_kwargs.activation_fn: got 'elu'; allowed: 'tanh', 'relu'"),
        ({"hyperparameters": {"model": {"gamma": float("nan")}}},
         r"invalid hyperparameters: not JSON values"),
        ({"hyperparameters": {"env": {"residual_scale": -1.0}}}, r"residual_scale"),
        ({"trainer": "sb3:td3", "hyperparameters": {"model": {"action_noise": -0.1}}},
         r"invalid hyperparameters\['model'\]\['action_noise'\]: got -0.1; allowed: a "
         "positive number"),
    ],
)
def test_argument_errors(tmp_path: Path, kwargs: dict[str, Any], match: str) -> None:
    args: dict[str, Any] = {"trainer": "sb3:ppo", "mode": "residual", "seed": 0,
                            "timesteps": 64, "out": tmp_path, "n_envs": 1}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        train_one(**args)
    assert not (tmp_path / "model.zip").exists()
    with pytest.raises(ValueError, match="invalid trainer"):
        default_hyperparameters("ppo", "residual")


# -- train, save, load --------------------------------------------------------------------


@pytest.mark.parametrize("trainer", TRAINERS)
def test_train_save_load_act(trainer: str, trained: dict[str, training.TrainResult],
                             tmp_path_factory: pytest.TempPathFactory) -> None:
    res = _get(trained, trainer, tmp_path_factory)
    backend, algo = trainer.split(":")
    out = res.model_path.parent
    assert res.model_path == out / "model.zip" and res.model_path.is_file()
    assert res.timesteps >= STEPS and res.wall_seconds > 0
    assert res.hyperparameters["n_envs"] == 2
    assert res.hyperparameters["model"]["policy_kwargs"]["net_arch"] == [16, 16]
    # The curve: one row per finished 40-step episode of the 2 envs, as in curve.csv.
    assert len(res.curve) == 2 * ((res.timesteps // 2) // 40)
    assert all(math.isfinite(r) and math.isfinite(i) and i >= 0 for _, r, i in res.curve)
    with open(out / "curve.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["timesteps", "episode_return", "iae_ye_per_step"]
    assert len(rows) == len(res.curve) + 1
    assert not (out / "curve.png").exists()
    meta = json.loads((out / "model.json").read_text())
    assert meta["backend"] == backend and meta["algo"] == algo and meta["trainer"] == trainer
    assert meta["env_kwargs"] == {**train_env_kwargs("residual"), "max_episode_steps": 40}
    assert meta["vecnormalize"] == "model.vecnormalize.pkl" and meta["seed"] == 0
    info = json.loads((out / "model.train.json").read_text())
    assert info["trainer"] == trainer and info["hyperparameters"] == res.hyperparameters

    pol = load_policy(res.model_path)
    assert pol.metadata.backend == backend and pol.metadata.trainer == trainer
    assert type(pol.model) is model_class(backend, algo)
    # act == model.predict(VecNormalize.normalize_obs(obs)), with independently loaded
    # model and statistics (VecNormalize.load on a fresh VecEnv).
    from stable_baselines3.common.vec_env import VecNormalize

    from uuv_gym.sb3 import make_vec_env

    vn = VecNormalize.load(str(out / "model.vecnormalize.pkl"),
                           make_vec_env(env_id("residual"), n_envs=1))
    vn.training = False
    model = model_class(backend, algo).load(str(res.model_path))
    obs = _obs()
    expected, _ = model.predict(vn.normalize_obs(obs), deterministic=True)
    got = pol.act(obs)
    assert got.dtype == np.float32 and got.shape == (5, 3)
    assert np.array_equal(got, np.asarray(expected, dtype=np.float32))
    assert np.all(np.abs(got) <= 1.0)
    np.testing.assert_array_equal(pol.act(obs.copy()), got)  # deterministic
    assert pol.normalizer is not None and pol.normalizer.vecnormalize.training is False
    assert np.array_equal(pol.normalizer(obs), vn.normalize_obs(obs))


def test_old_metadata_without_backend_loads_as_sb3(tmp_path: Path) -> None:
    # Metadata written before the backend field existed: the committed SB3 residual PPO
    # with "backend" and "trainer" removed.
    src = ROOT / "baselines" / "models"
    meta = json.loads((src / "residual_ppo.json").read_text())
    assert meta["backend"] == "sb3"
    del meta["backend"], meta["trainer"]
    for suffix in (".zip", ".vecnormalize.pkl"):
        shutil.copy(src / f"residual_ppo{suffix}", tmp_path / f"old{suffix}")
    meta["vecnormalize"] = "old.vecnormalize.pkl"
    (tmp_path / "old.json").write_text(json.dumps(meta))
    pol = load_policy(tmp_path / "old.zip")
    assert pol.metadata.backend == "sb3" and pol.metadata.trainer == "sb3:ppo"
    assert pol.act(_obs()).shape == (5, 3)


def test_metadata_errors(tmp_path: Path) -> None:
    from uuv_gym.policy import PolicyMetadata

    base = {"algo": "ppo", "env_id": "uuv_gym/TrackResidual-v0", "env_kwargs": {}}
    with pytest.raises(ValueError, match=r"invalid backend: got 'rllib'; allowed: 'sb3', 'sbx'"):
        PolicyMetadata.from_dict({**base, "backend": "rllib"}, "x")
    with pytest.raises(ValueError, match=r"invalid trainer: got 'sbx:ppo'"):
        PolicyMetadata.from_dict({**base, "backend": "sb3", "trainer": "sbx:ppo"}, "x")
    m = PolicyMetadata.from_dict({**base, "algo": "td3", "backend": "sbx"}, "x")
    assert m.to_dict()["trainer"] == "sbx:td3"


# -- bench, determinism -------------------------------------------------------------------


def test_bench_evaluates_an_sbx_model_identically_twice(
    trained: dict[str, training.TrainResult], tmp_path_factory: pytest.TempPathFactory,
    tmp_path: Path,
) -> None:
    res = _get(trained, "sbx:ppo", tmp_path_factory)
    suite = tmp_path / "tiny.toml"
    suite.write_text(TINY_SUITE)
    reports = []
    for k in range(2):
        out = tmp_path / f"bench{k}"
        assert main(["bench", "--suite", str(suite), "--controllers", "opsmc_do",
                     "--policy", str(res.model_path), "--out", str(out), "--no-plots",
                     "--no-progress", "--quiet"]) == 0
        reports.append(json.loads((out / "results.json").read_text()))
    runs = [r["groups"][0]["runs"] for r in reports]
    assert [r["controller"] for r in runs[0]] == ["opsmc_do", "model"]
    spec = runs[0][1]["spec"]
    assert spec["backend"] == "sbx" and spec["algo"] == "ppo" and spec["normalized"]
    assert runs[0][1]["episodes"] == runs[1][1]["episodes"]
    assert runs[0][1]["episodes"] != runs[0][0]["episodes"]  # the policy acts
    for v in runs[0][1]["episodes"]["iae_ye"]:
        assert math.isfinite(v)


def _params(path: Path) -> list[np.ndarray]:
    pol = load_policy(path)
    if pol.metadata.backend == "sb3":
        return [t.detach().numpy().copy() for t in pol.model.policy.state_dict().values()]
    import jax

    states = (pol.model.policy.actor_state, pol.model.policy.vf_state)
    return [np.asarray(x) for s in states for x in jax.tree_util.tree_leaves(s.params)]


@pytest.mark.parametrize("trainer", ["sb3:ppo", "sbx:ppo"])
def test_training_is_reproducible_on_one_thread(
    trainer: str, trained: dict[str, training.TrainResult],
    tmp_path_factory: pytest.TempPathFactory, tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    first = _get(trained, trainer, tmp_path_factory)
    # Training leaves nothing in the temporary directory (SB3's default logger would
    # create a folder SB3-<date> there).
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    again = _train(trainer, tmp_path / "again")
    assert not list(tmp.glob("SB3-*"))
    a, b = _params(first.model_path), _params(again.model_path)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    assert first.curve == again.curve
    if trainer.startswith("sb3:"):  # (one SBX run fewer: its JIT compile is slow)
        other = _params(_train(trainer, tmp_path / "other", seed=1).model_path)
        assert not all(np.array_equal(x, y) for x, y in zip(a, other))


# -- scripts ------------------------------------------------------------------------------


def test_train_residual_script(tmp_path: Path) -> None:
    suite = tmp_path / "tiny.toml"
    suite.write_text(TINY_SUITE)
    proc = subprocess.run(
        [sys.executable, str(ROOT / "baselines" / "train_residual.py"), "--algo", "sac",
         "--timesteps", "300", "--n-envs", "2", "--out", str(tmp_path / "runs"),
         "--eval-suite", str(suite), "--no-progress"],
        capture_output=True, text=True, check=False, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "runs" / "residual_sac"
    for f in ("residual_sac.zip", "residual_sac.json", "residual_sac.vecnormalize.pkl",
              "residual_sac.train.json", "curve.csv", "bench/results.json"):
        assert (out / f).is_file(), f
    assert json.loads((out / "residual_sac.json").read_text())["trainer"] == "sb3:sac"
    bad = subprocess.run(
        [sys.executable, str(ROOT / "baselines" / "train_residual.py"), "--algo", "td3",
         "--backend", "sbx", "--out", str(tmp_path / "bad")],
        capture_output=True, text=True, check=False, timeout=120,
    )
    assert bad.returncode == 2 and "--algo td3 needs --backend sb3" in bad.stderr


def test_renamed_policy_files_load_and_act_as_the_original(tmp_path: Path) -> None:
    from uuv_gym.policy import renamed_policy_files

    src = ROOT / "baselines" / "models" / "residual_ppo.zip"
    files = renamed_policy_files(src, "copy")
    assert list(files) == ["copy.zip", "copy.vecnormalize.pkl", "copy.json"]
    assert json.loads(files["copy.json"])["vecnormalize"] == "copy.vecnormalize.pkl"
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    obs = _obs()
    np.testing.assert_array_equal(load_policy(tmp_path / "copy.zip").act(obs),
                                  load_policy(src).act(obs))
