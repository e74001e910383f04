"""The Stable-Baselines3 VecEnv (uuv_gym.sb3): it matches DummyVecEnv over the single
env step for step, honours seeds and options, reports terminal observations, and works
with VecNormalize, VecMonitor, evaluate_policy and PPO."""

from __future__ import annotations

import copy
import functools
import pickle
from pathlib import Path
from typing import Any, Optional, Union

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.evaluation import evaluate_policy  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import (  # noqa: E402
    DummyVecEnv,
    VecEnv,
    VecMonitor,
    VecNormalize,
)

from uuv_gym import envs  # noqa: E402
from uuv_gym.sb3 import TrackVecEnv, make_vec_env  # noqa: E402

SHORT: dict[str, Any] = {"max_episode_steps": 5, "max_cross_track": 35.0}
SINGLE = {
    "uuv_gym/TrackResidual-v0": envs.TrackResidualEnv,
    "uuv_gym/TrackGains-v0": envs.TrackGainsEnv,
    "uuv_gym/TrackDirect-v0": envs.TrackDirectEnv,
}


def random_actions(rng: np.random.Generator, env: VecEnv) -> np.ndarray:
    shape: Any = (env.num_envs, *(env.action_space.shape or ()))
    return rng.uniform(-1.5, 1.5, shape).astype(np.float32)


def assert_infos_equal(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> None:
    assert len(a) == len(b)
    for i1, i2 in zip(a, b):
        assert set(i1) == set(i2), sorted(set(i1) ^ set(i2))
        for k in i1:
            if isinstance(i1[k], np.ndarray):
                assert i1[k].dtype == i2[k].dtype and np.array_equal(i1[k], i2[k]), k
            else:
                assert type(i1[k]) is type(i2[k]) and i1[k] == i2[k], (k, i1[k], i2[k])


@pytest.mark.parametrize("env_id", list(SINGLE))
def test_matches_dummy_vec_env(env_id: str) -> None:
    n = 3
    ref: Any = DummyVecEnv([functools.partial(SINGLE[env_id], **SHORT)] * n)
    vec = make_vec_env(env_id, n, **SHORT)
    ref.seed(5)
    vec.seed(5)
    assert np.array_equal(ref.reset(), vec.reset())
    assert ref.reset_infos == vec.reset_infos
    rng = np.random.default_rng(1)
    ends = truncations = 0
    for _ in range(25):
        a = random_actions(rng, vec)
        r1, r2 = ref.step(a), vec.step(a)
        for x, y in zip(r1[:3], r2[:3]):
            assert x.dtype == y.dtype and np.array_equal(x, y)
        # The single env reports the episode-so-far metrics at every step (for an outer
        # TimeLimit); the VecEnv, which truncates itself, at episode ends only.
        for i, done in enumerate(r1[2]):
            if not done:
                r1[3][i].pop("metrics")
        assert_infos_equal(r1[3], r2[3])
        assert ref.reset_infos == vec.reset_infos
        ends += int(r1[2].sum())
        truncations += sum(bool(i["TimeLimit.truncated"]) for i in r1[3])
    assert ends > truncations > 0  # both kinds of episode end happened


def test_vec_env_api_types_and_spaces() -> None:
    env = make_vec_env("uuv_gym/TrackResidual-v0", 4, seed=0, **SHORT)
    assert isinstance(env, VecEnv) and isinstance(env, TrackVecEnv)
    assert env.num_envs == 4
    assert env.observation_space.shape == (28,) and env.action_space.shape == (3,)
    obs = env.reset()
    assert obs.dtype == np.float32 and obs.shape == (4, 28)
    assert all(env.observation_space.contains(o) for o in obs)
    assert len(env.reset_infos) == 4 and env.reset_infos[0]["t"] == 0.0
    rng = np.random.default_rng(0)
    for _ in range(6):
        obs, rew, dones, infos = env.step(random_actions(rng, env))
        assert obs.dtype == np.float32 and obs.shape == (4, 28)
        assert rew.dtype == np.float32 and rew.shape == (4,)
        assert dones.dtype == np.bool_ and dones.shape == (4,)
        assert isinstance(infos, list) and len(infos) == 4
        assert all(env.observation_space.contains(o) for o in obs)
        for i, info in enumerate(infos):
            assert {"reward_tracking", "reward_effort", "reward_action"} <= set(info)
            assert {"reward_termination", "t", "xe", "ye", "ze"} <= set(info)
            assert "diverged" in info
            assert ("terminal_observation" in info) == bool(dones[i])
            assert ("metrics" in info) == bool(dones[i])
            if dones[i]:
                assert env.observation_space.contains(info["terminal_observation"])
                assert env.reset_infos[i]["t"] == 0.0
            total = sum(info[k] for k in envs.REWARD_TERMS)
            assert np.float32(total) == rew[i]


def test_terminal_observation_and_time_limit() -> None:
    env = make_vec_env("uuv_gym/TrackResidual-v0", 2, seed=3, max_episode_steps=3)
    env.reset()
    zero = np.zeros((2, 3), np.float32)
    last = None
    for _ in range(3):
        last, _, dones, infos = env.step(zero)
    assert last is not None and dones.all()
    single = envs.TrackResidualEnv(max_episode_steps=3)
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        assert set(info["metrics"]) == set(envs.METRIC_KEYS)
        single.reset(seed=3 + i)
        for _ in range(3):
            o, *_ = single.step(zero[i])
        assert np.array_equal(info["terminal_observation"], o)
        assert not np.array_equal(last[i], o)  # the new episode's first observation


def test_seed_and_options_are_honoured_once() -> None:
    env = make_vec_env("uuv_gym/TrackGains-v0", 3)
    env.seed(42)
    obs = env.reset()
    for i in range(3):
        o, info = envs.TrackGainsEnv().reset(seed=42 + i)
        assert np.array_equal(obs[i], o)
        assert env.reset_infos[i] == info
    # Seeds are used once: the next reset draws new episodes.
    assert not np.array_equal(env.reset(), obs)
    # make_vec_env(seed=...) is vec_env.seed(seed).
    again = make_vec_env("uuv_gym/TrackGains-v0", 3, seed=42)
    assert np.array_equal(again.reset(), obs)
    # Options (one dict for all envs, or one per env), also used once.
    env.set_options({"scenario": "paper-line"})
    o_paper, _ = envs.TrackGainsEnv(scenario="paper-line").reset(seed=0)
    assert all(np.array_equal(o, o_paper) for o in env.reset())
    assert not np.array_equal(env.reset()[0], o_paper)
    env.seed(7)
    env.set_options([{"scenario": "paper-curve"}, {}, {"scenario": "paper-curve"}])
    obs = env.reset()
    o_curve, _ = envs.TrackGainsEnv(scenario="paper-curve").reset(seed=0)
    o_1, _ = envs.TrackGainsEnv().reset(seed=8)
    assert np.array_equal(obs[0], o_curve) and np.array_equal(obs[2], o_curve)
    assert np.array_equal(obs[1], o_1)


def test_invalid_options_change_nothing() -> None:
    env = make_vec_env("uuv_gym/TrackResidual-v0", 3, seed=1)
    env.reset()
    twin = copy.deepcopy(env)
    env.set_options([{}, {"scenario": "paper-line"}, {"no_such_option": 1}])
    with pytest.raises(ValueError, match="no_such_option"):
        env.reset()
    a = np.zeros((3, 3), np.float32)
    for _ in range(3):
        r1, r2 = env.step(a), twin.step(a)
        assert np.array_equal(r1[0], r2[0]) and np.array_equal(r1[1], r2[1])


def test_bad_actions() -> None:
    env = make_vec_env("uuv_gym/TrackResidual-v0", 2, seed=1)
    env.reset()
    twin = copy.deepcopy(env)
    with pytest.raises(ValueError, match=r"\(2, 3\)"):
        env.step(np.zeros((2, 9), np.float32))
    bad = np.zeros((2, 3))
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        env.step(bad)
    a = np.full((2, 3), 0.25)  # float64 is accepted
    r1, r2 = env.step(a), twin.step(a.astype(np.float32))
    assert np.array_equal(r1[0], r2[0])


def test_unknown_id_or_argument() -> None:
    with pytest.raises(ValueError, match="TrackResidual"):
        make_vec_env("CartPole-v1", 2)
    with pytest.raises(ValueError) as e:
        make_vec_env("uuv_gym/TrackResidual-v0", 2, no_such_arg=1)
    for name in ("no_such_arg", "num_envs", "num_threads", "max_episode_steps"):
        assert name in str(e.value)


def test_attr_and_method_access() -> None:
    env = make_vec_env("uuv_gym/TrackDirect-v0", 3, seed=0)
    env.reset()
    assert env.get_attr("render_mode") == [None, None, None]
    assert env.get_attr("mode", indices=[1]) == ["direct"]
    assert env.has_attr("mode") and not env.has_attr("no_such_attribute")
    assert env.env_is_wrapped(Monitor) == [False, False, False]
    states = env.env_method("env_state", indices=[0, 2])
    assert len(states) == 2 and states[0]["t"] == 0.0
    assert env.env_method("get_wrapper_attr", "mode") == ["direct"] * 3
    with pytest.raises(AttributeError, match="env_state"):
        env.env_method("no_such_method")
    env.set_attr("custom", 5)
    assert env.get_attr("custom") == [5, 5, 5]
    with pytest.raises(ValueError):
        env.set_attr("custom", 6, indices=[0])
    assert env.render() is None


def test_pickle_deepcopy_and_close() -> None:
    env = make_vec_env("uuv_gym/TrackResidual-v0", 2, seed=0, num_threads=2, **SHORT)
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(4):
        env.step(random_actions(rng, env))
    clones = [pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    for _ in range(6):
        a = random_actions(rng, env)
        r = env.step(a)
        for c in clones:
            rc = c.step(a)
            assert np.array_equal(r[0], rc[0]) and np.array_equal(r[1], rc[1])
            assert_infos_equal(r[3], rc[3])
    env.close()
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.reset()


class ZeroPolicy:
    """A policy that always takes the zero action (the baseline, in residual mode)."""

    def __init__(self, act_dim: int) -> None:
        self.act_dim = act_dim

    def predict(
        self,
        observation: Union[np.ndarray, dict[str, np.ndarray]],
        state: Optional[tuple[np.ndarray, ...]] = None,
        episode_start: Optional[np.ndarray] = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Optional[tuple[np.ndarray, ...]]]:
        assert isinstance(observation, np.ndarray)
        return np.zeros((observation.shape[0], self.act_dim), np.float32), state


def test_vec_monitor_vec_normalize_and_evaluate_policy() -> None:
    venv = make_vec_env("uuv_gym/TrackResidual-v0", 4, seed=0, max_episode_steps=6)
    env = VecNormalize(VecMonitor(venv), norm_reward=False)
    obs: Any = env.reset()
    assert obs.shape == (4, 28) and obs.dtype == np.float32
    rewards, lengths = evaluate_policy(
        ZeroPolicy(3), env, n_eval_episodes=8, return_episode_rewards=True, warn=False
    )
    assert isinstance(rewards, list) and isinstance(lengths, list)
    assert len(rewards) == 8 and all(n == 6 for n in lengths)
    assert all(np.isfinite(r) and r < 0 for r in rewards)
    mean, std = evaluate_policy(ZeroPolicy(3), env, n_eval_episodes=4)
    assert np.isfinite(mean) and np.isfinite(std)
    # The monitor's episode return is the sum of the rewards of the episode.
    mon: Any = VecMonitor(
        make_vec_env("uuv_gym/TrackResidual-v0", 2, seed=0, max_episode_steps=3)
    )
    mon.reset()
    total = np.zeros(2, np.float32)
    for _ in range(3):
        _, rew, dones, infos = mon.step(np.zeros((2, 3), np.float32))
        total += rew
    assert dones.all()
    assert [info["episode"]["l"] for info in infos] == [3, 3]
    assert np.allclose([info["episode"]["r"] for info in infos], total)
    # terminal_observation is normalised by VecNormalize like the observations.
    norm: Any = VecNormalize(
        make_vec_env("uuv_gym/TrackResidual-v0", 2, seed=0, max_episode_steps=2)
    )
    norm.reset()
    for _ in range(2):
        _, _, dones, infos = norm.step(np.zeros((2, 3), np.float32))
    assert dones.all()
    assert np.all(np.abs(infos[0]["terminal_observation"]) <= norm.clip_obs)


def test_ppo_smoke(tmp_path: Path) -> None:
    torch = pytest.importorskip("torch")
    from stable_baselines3.common.logger import configure

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        env: Any = VecNormalize(make_vec_env("uuv_gym/TrackResidual-v0", 4, seed=0))
        model = PPO(
            "MlpPolicy",
            env,
            n_steps=64,
            batch_size=64,
            n_epochs=1,
            seed=0,
            device="cpu",
        )
        # Into tmp_path: SB3's default logger creates a folder in the system's temporary
        # directory.
        model.set_logger(configure(str(tmp_path / "sb3-log"), ["csv"]))
        model.learn(total_timesteps=2048)
        assert (tmp_path / "sb3-log" / "progress.csv").is_file()
        assert model.num_timesteps >= 2048
        action, _ = model.predict(env.reset(), deterministic=True)
        assert action.shape == (4, 3)
    finally:
        torch.set_num_threads(threads)
