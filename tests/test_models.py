"""The committed models in baselines/models load and act on the current environments.

A change of the observation layout, the action scaling or the policy format that breaks
the models (and so the README's tables) fails here.
"""

from __future__ import annotations

import json
import lzma
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from uuv_gym import _core  # noqa: E402
from uuv_gym.policy import load_policy  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODELS = sorted((ROOT / "baselines" / "models").glob("*.zip"))
#: The shipped leaderboard of the paper-rl experiment.
PAPER_RL = ROOT / "baselines" / "results" / "paper-rl"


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


def test_shipped_results_are_small_and_name_every_best_model() -> None:
    """The paper-rl results keep their per-episode data compressed (about 1 MB), and
    every best model of the leaderboard is a file there or a shipped model, never both."""
    data = PAPER_RL / "leaderboard.json.xz"
    assert data.stat().st_size <= 1_250_000
    assert not (PAPER_RL / "leaderboard.json").exists()
    board = json.loads(lzma.decompress(data.read_bytes()))
    md = (PAPER_RL / "leaderboard.md").read_text(encoding="utf-8")
    section = md[md.index("## Best models"):].splitlines()
    shipped = {m.read_bytes() for m in MODELS}
    for b in board["best_models"].values():
        start = f"| {b['trainer']} | {b['mode']} | `{b['run']}` |"
        (row,) = [ln for ln in section if ln.startswith(start)]
        model = PAPER_RL / row.rstrip(" |").rsplit("| ", 1)[1]
        label = f"{b['trainer']}-{b['mode']}"
        assert model.is_file(), f"{label}: {model} is missing"
        if model.parent.name == "best-models":
            assert model.read_bytes() not in shipped, f"{model.name} repeats a shipped model"
