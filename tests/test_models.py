"""The committed models in baselines/models load and act on the current environments.

A change of the observation layout, the action scaling or the policy format that breaks
the models (and so the README's tables) fails here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from uuv_gym import _core  # noqa: E402
from uuv_gym.policy import load_policy  # noqa: E402

MODELS = sorted((Path(__file__).resolve().parents[1] / "baselines" / "models").glob("*.zip"))


def test_models_are_committed() -> None:
    names = {m.stem for m in MODELS}
    assert {"residual_ppo", "gains_ppo"} <= names
    for m in MODELS:
        assert m.stat().st_size <= 2 * 1024 * 1024, f"{m.name} is over 2 MB"


@pytest.mark.parametrize("model", MODELS, ids=[m.stem for m in MODELS])
def test_model_acts_on_the_env(model: Path) -> None:
    policy = load_policy(model)
    meta = policy.metadata
    kwargs = dict(meta.env_kwargs)
    kwargs["max_episode_steps"] = 50
    core = _core.BatchCore(policy.mode, 4, kwargs, 123)
    assert core.obs_dim == policy.obs_dim
    obs = core.reset(seeds=[123, 124, 125, 126])
    for _ in range(50):
        act = policy.act(obs)
        assert act.shape == (4, core.act_dim) and act.dtype == np.float32
        assert np.all(np.abs(act) <= 1.0)
        obs, reward, term, trunc, info = core.step(act)
        assert np.isfinite(obs).all() and np.isfinite(reward).all()
    assert trunc.all() and not term.any()
    # Deterministic: the same observations give the same actions.
    np.testing.assert_array_equal(policy.act(obs), policy.act(obs.copy()))
