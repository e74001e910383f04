"""The single Gymnasium environments (``uuv_gym.envs``): the env checkers of Gymnasium
and Stable-Baselines3 without warnings, zero-action equivalence with ``uuv_gym.simulate``
(bitwise), spaces and observation table, reward terms, seeding, reset options, bad input
(state unchanged), rendering, pickling/deepcopy, closing and the docstring example.
"""

from __future__ import annotations

import copy
import doctest
import pickle
import warnings
from functools import lru_cache
from typing import Any, Callable, Iterator

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import uuv_gym
import uuv_gym.envs
from uuv_gym import _core
from uuv_gym.envs import (
    ENV_IDS,
    REWARD_TERMS,
    TrackDirectEnv,
    TrackEnv,
    TrackGainsEnv,
    TrackResidualEnv,
)
from uuv_gym.simulate import METRIC_KEYS

IDS = list(ENV_IDS)
CLASSES: dict[str, type[TrackEnv]] = {
    "uuv_gym/TrackResidual-v0": TrackResidualEnv,
    "uuv_gym/TrackGains-v0": TrackGainsEnv,
    "uuv_gym/TrackDirect-v0": TrackDirectEnv,
}
DIMS = {  # (obs_dim, act_dim) as documented
    "uuv_gym/TrackResidual-v0": (28, 3),
    "uuv_gym/TrackGains-v0": (34, 9),
    "uuv_gym/TrackDirect-v0": (25, 3),
}
BASELINE_IDS = ["uuv_gym/TrackResidual-v0", "uuv_gym/TrackGains-v0"]
PAPER_DECISIONS = 3000  # 3000 s at 1 s per decision
HOLD = 10  # control periods per decision
#: Observation scale of the disturbance estimate (index 14-17).
FHAT_SCALE = np.array([4e3, 1e3, 2e3, 3e3])


# -- helpers ---------------------------------------------------------------------------------


@lru_cache(maxsize=None)
def paper_run(scenario: str, controller: str = "opsmc_do") -> uuv_gym.SimResult:
    """simulate() of a paper case (cached; do not modify the arrays)."""
    return uuv_gym.simulate(scenario, controller)


def bits(x: Any) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float64).view(np.uint64)


def assert_bitwise(a: Any, b: Any, what: str = "") -> None:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} vs {b.shape}"
    bad = np.flatnonzero(bits(a).ravel() != bits(b).ravel())
    assert bad.size == 0, (
        f"{what}: {bad.size} entries differ, first at flat index {bad[0]}: "
        f"{a.ravel()[bad[0]]!r} vs {b.ravel()[bad[0]]!r}"
    )


def zeros(env: Any) -> np.ndarray:
    return np.zeros(env.action_space.shape, dtype=np.float32)


def snapshot(env: Any) -> dict[str, Any]:
    """The core's current sample, in a form that compares exactly."""
    st = env.unwrapped.core_state()
    return {k: (v.tobytes() if isinstance(v, np.ndarray) else v) for k, v in st.items()}


def step_record(out: tuple[Any, ...]) -> tuple[Any, ...]:
    obs, reward, terminated, truncated, info = out
    inf = {k: v for k, v in info.items()}
    return (obs.tobytes(), float(reward).hex(), terminated, truncated, repr(inf))


def run_actions(env: Any, actions: list[np.ndarray]) -> list[tuple[Any, ...]]:
    """Steps with the given actions, resetting (without seed) after each episode end."""
    rec = []
    for a in actions:
        out = env.step(a)
        rec.append(step_record(out))
        if out[2] or out[3]:
            obs, info = env.reset()
            rec.append((obs.tobytes(), repr(info)))
    return rec


def random_actions(env: Any, n: int, seed: int, scale: float = 1.0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    shape = env.action_space.shape
    return [(scale * rng.uniform(-1, 1, size=shape)).astype(np.float32) for _ in range(n)]


def assert_same_future(a: Any, b: Any, n: int = 25, seed: int = 0) -> None:
    acts = random_actions(a, n, seed)
    assert run_actions(a, acts) == run_actions(b, acts)


@lru_cache(maxsize=None)
def zero_episode(
    env_id: str, scenario: str, baseline: str = "opsmc_do", via_option: bool = False
) -> tuple[np.ndarray, list[dict[str, Any]], list[tuple[bool, bool]], np.ndarray]:
    """Plant states at reset and after each decision of a zero-action episode, the infos,
    the (terminated, truncated) flags and the observations."""
    if via_option:
        env: Any = gym.make(env_id, baseline=baseline)
        obs, _ = env.reset(seed=123, options={"scenario": scenario})
    else:
        env = gym.make(env_id, scenario=scenario, baseline=baseline)
        obs, _ = env.reset(seed=0)
    a = zeros(env)
    states = [env.unwrapped.core_state()["state"]]
    infos, flags, observations = [], [], [obs]
    for _ in range(PAPER_DECISIONS + 10):
        obs, _, terminated, truncated, info = env.step(a)
        states.append(env.unwrapped.core_state()["state"])
        infos.append(info)
        flags.append((terminated, truncated))
        observations.append(obs)
        if terminated or truncated:
            break
    env.close()
    return np.array(states), infos, flags, np.array(observations)


def check_paper_equivalence(
    env_id: str, scenario: str, baseline: str = "opsmc_do", via_option: bool = False
) -> None:
    r = paper_run(scenario, baseline)
    assert not r.diverged and len(r) == PAPER_DECISIONS * HOLD
    states, infos, flags, _ = zero_episode(env_id, scenario, baseline, via_option)
    what = f"{env_id} {scenario} {baseline}"
    # Truncation after exactly 3000 decisions, never termination.
    assert len(flags) == PAPER_DECISIONS, what
    assert all(f == (False, False) for f in flags[:-1]), what
    assert flags[-1] == (False, True), what
    # The state after decision j is simulate's state at sample 10 (j + 1).
    assert_bitwise(states[0], r.state[0], f"{what}: initial state")
    assert_bitwise(states[1:-1], r.state[HOLD::HOLD], f"{what}: states")
    assert_bitwise(states[-1], r.final_state, f"{what}: final state")
    # Errors and time at the decisions.
    assert_bitwise([i["ye"] for i in infos[:-1]], r.ye[HOLD::HOLD], f"{what}: y_e")
    assert_bitwise([i["t"] for i in infos[:-1]], r.t[HOLD::HOLD], f"{what}: t")
    assert infos[-1]["t"] == r.t_end == 3000.0
    assert not any(i["diverged"] for i in infos)
    # Metrics (the episode so far) at every step; at the end exactly simulate's.
    assert all("metrics" in i for i in infos), what
    assert infos[-1]["metrics"] == r.metrics, what
    assert list(infos[-1]["metrics"]) == list(METRIC_KEYS)
    assert all(i["reward_action"] == 0.0 for i in infos)


# -- env checkers ------------------------------------------------------------------------------


def _without_headless_notice(msgs: list[str]) -> list[str]:
    """The messages but the notice of a render_mode="human" env that cannot open its
    window (Gymnasium's checker makes one for every render mode), which comes exactly
    when matplotlib draws off-screen."""
    notice = 'render_mode="human" cannot show a window'
    if uuv_gym.envs._human_window_problem() is None:
        return msgs
    assert any(notice in m for m in msgs), msgs
    return [m for m in msgs if notice not in m]


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
@pytest.mark.parametrize("env_id", IDS)
def test_env_checkers_pass_without_warnings(env_id: str, render_mode: str | None) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env: Any = gym.make(env_id, render_mode=render_mode)
        gym_check_env(env.unwrapped)
        # (Checked through make: an env without a spec makes the checker warn that it
        # cannot test the other render modes.)
        gym_check_env(gym.make(env_id, render_mode=render_mode, scenario="paper-curve").unwrapped)
        sb3_check_env(gym.make(env_id, render_mode=render_mode).unwrapped, warn=True)
        sb3_check_env(CLASSES[env_id](render_mode=render_mode), warn=True)
        env.close()
    assert _without_headless_notice([str(w.message) for w in caught]) == []


@pytest.mark.parametrize("env_id", IDS)
def test_env_checker_via_make(env_id: str) -> None:
    """check_env on the made env: the only warning is the checker's own notice that it was
    given a wrapped env; a full episode through the passive checker warns nothing."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env: Any = gym.make(env_id, render_mode="rgb_array")
        gym_check_env(env)
    msgs = _without_headless_notice([str(w.message) for w in caught])
    assert all("different from the unwrapped version" in m for m in msgs), msgs
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(env_id, scenario="paper-line", render_mode="rgb_array")
        env.reset(seed=1)
        env.action_space.seed(1)
        for _ in range(200):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
        env.render()
        env.close()
    assert [str(w.message) for w in caught] == []


# -- spaces and registration -------------------------------------------------------------------


@pytest.mark.parametrize("env_id", IDS)
def test_spaces_match_documentation(env_id: str) -> None:
    env: Any = gym.make(env_id)
    d, n = DIMS[env_id]
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (n,), np.float32)
    os_ = env.observation_space
    assert isinstance(os_, gym.spaces.Box)
    assert os_.shape == (d,) and os_.dtype == np.float32
    lo = np.full(d, -10.0, np.float32)
    hi = np.full(d, 10.0, np.float32)
    lo[3:7], hi[3:7] = -1, 1  # sin/cos entries
    lo[21], hi[21] = 0, 1  # elapsed time
    lo[d - n :], hi[d - n :] = -1, 1  # previous action
    np.testing.assert_array_equal(os_.low, lo)
    np.testing.assert_array_equal(os_.high, hi)
    assert env.unwrapped.mode == uuv_gym.envs.MODES[env_id]
    assert type(env.unwrapped) is CLASSES[env_id]
    # The env truncates itself (600 decisions by default) and its spec says so; no
    # TimeLimit is added.
    default = _core.defaults()["env"]["max_episode_steps"]
    assert env.spec is not None and env.spec.max_episode_steps == default == 600
    env.reset(seed=0)
    assert env.unwrapped.core_state()["limit"] == 600
    env = gym.make(env_id, scenario="paper-curve")
    assert env.spec is not None and env.spec.max_episode_steps == PAPER_DECISIONS
    env.reset(seed=0)
    assert env.unwrapped.core_state()["limit"] == PAPER_DECISIONS


# -- zero-action equivalence with simulate ---------------------------------------------------


@pytest.mark.parametrize("scenario", ["paper-line", "paper-curve"])
@pytest.mark.parametrize("env_id", BASELINE_IDS)
def test_zero_action_reproduces_simulate(env_id: str, scenario: str) -> None:
    check_paper_equivalence(env_id, scenario)


@pytest.mark.parametrize(
    "env_id, scenario",
    [("uuv_gym/TrackResidual-v0", "paper-curve"), ("uuv_gym/TrackGains-v0", "paper-line")],
)
def test_zero_action_reproduces_simulate_smc_do(env_id: str, scenario: str) -> None:
    check_paper_equivalence(env_id, scenario, baseline="smc_do")


@pytest.mark.parametrize("env_id", BASELINE_IDS)
def test_paper_option_on_random_env_equals_paper_run(env_id: str) -> None:
    check_paper_equivalence(env_id, "paper-line", via_option=True)
    # Same observations as the env constructed for the paper case.
    obs_opt = zero_episode(env_id, "paper-line", via_option=True)[3]
    obs_ctor = zero_episode(env_id, "paper-line")[3]
    assert obs_opt.tobytes() == obs_ctor.tobytes()
    # The option holds for that episode only.
    env = CLASSES[env_id](max_episode_steps=7)
    env.reset(seed=1, options={"scenario": "paper-line"})
    assert env.core_state()["limit"] == PAPER_DECISIONS
    env.reset()
    assert env.core_state()["limit"] == 7


def test_zero_action_observations_follow_the_table() -> None:
    """Observation entries against the sample they describe (paper-line, residual)."""
    r = paper_run("paper-line")
    _, infos, _, observations = zero_episode("uuv_gym/TrackResidual-v0", "paper-line")
    k = np.arange(0, PAPER_DECISIONS) * HOLD  # sample of each observation (before end)
    o = observations[:-1]
    f32 = np.float32
    np.testing.assert_array_equal(o[:, 0], np.clip(r.xe[k] / 50.0, -10, 10).astype(f32))
    np.testing.assert_array_equal(o[:, 1], np.clip(r.ye[k] / 50.0, -10, 10).astype(f32))
    np.testing.assert_array_equal(o[:, 2], np.clip(r.ze[k] / 10.0, -10, 10).astype(f32))
    np.testing.assert_array_equal(o[:, 8], np.clip(r.state[k, 4] / 5.0, -10, 10).astype(f32))
    np.testing.assert_array_equal(o[:, 11], np.clip(r.state[k, 7] / 0.1, -10, 10).astype(f32))
    np.testing.assert_array_equal(
        o[:, 14:18], np.clip(r.fhat[k] / FHAT_SCALE, -10, 10).astype(f32)
    )
    np.testing.assert_array_equal(
        o[:, 22:25], np.clip(r.tau[k] / 5e3, -10, 10).astype(f32)
    )
    np.testing.assert_array_equal(o[:, 21], np.minimum(r.t[k] / 600.0, 1.0).astype(f32))
    np.testing.assert_array_equal(o[:, 25:], 0.0)
    # sin^2 + cos^2 = 1 for the two angle errors.
    np.testing.assert_allclose(o[:, 3] ** 2 + o[:, 4] ** 2, 1.0, atol=1e-6)
    np.testing.assert_allclose(o[:, 5] ** 2 + o[:, 6] ** 2, 1.0, atol=1e-6)
    assert observations[-1][21] == 1.0
    assert infos[-1]["t"] == 3000.0


# -- rewards and info ------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", IDS)
def test_info_has_every_reward_term_and_reward_is_their_sum(env_id: str) -> None:
    env = CLASSES[env_id](max_episode_steps=30, max_cross_track=60.0)
    obs, info = env.reset(seed=3)
    assert set(info) == {"t", "xe", "ye", "ze", "diverged"}
    assert info["t"] == 0.0 and info["diverged"] is False
    ends = 0
    for a in random_actions(env, 150, seed=4, scale=1.5):
        obs, reward, terminated, truncated, info = env.step(a)
        assert isinstance(reward, float)
        assert isinstance(terminated, bool) and isinstance(truncated, bool)
        for k in REWARD_TERMS:
            assert k in info and isinstance(info[k], float), k
            assert info[k] <= 0.0
        assert reward == sum(info[k] for k in REWARD_TERMS)
        assert {"t", "xe", "ye", "ze", "diverged"} <= set(info)
        if env_id == "uuv_gym/TrackDirect-v0":
            assert info["reward_action"] == 0.0
        else:
            c = np.clip(a, -1, 1).astype(np.float64)
            assert info["reward_action"] == pytest.approx(-0.05 * np.mean(c**2), rel=1e-12)
        assert info["reward_termination"] == (-100.0 if terminated else 0.0)
        # The previous action, clipped, closes the observation.
        np.testing.assert_array_equal(obs[-a.size :], np.clip(a, -1, 1))
        if terminated or truncated:
            ends += 1
            assert set(info["metrics"]) == set(METRIC_KEYS)
            assert all(np.isfinite(v) and v >= 0 for v in info["metrics"].values())
            env.reset()
        else:
            assert set(info["metrics"]) == set(METRIC_KEYS)
    assert ends >= 3


def test_reward_weights_scale_the_terms() -> None:
    base = TrackResidualEnv(scenario="paper-line")
    heavy = TrackResidualEnv(
        scenario="paper-line", w_xe=0.02, w_ye=0.1, w_ze=1.0, w_effort=0.1, w_action=0.1
    )
    a = np.array([0.5, -0.5, 0.25], np.float32)
    base.reset(seed=0)
    heavy.reset(seed=0)
    _, _, _, _, i1 = base.step(a)
    _, _, _, _, i2 = heavy.step(a)
    for k in ("reward_tracking", "reward_effort", "reward_action"):
        assert i2[k] == pytest.approx(2 * i1[k], rel=1e-12), k


# -- random episodes ---------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", IDS)
def test_random_episodes_stay_in_observation_space(env_id: str) -> None:
    env = CLASSES[env_id](max_episode_steps=25)
    space = env.observation_space
    rng = np.random.default_rng(7)
    episodes = 0
    for path in _core.PATH_FAMILIES:
        for dist in _core.DISTURBANCE_FAMILIES:
            obs, info = env.reset(
                seed=int(rng.integers(2**63)), options={"path": path, "disturbance": dist}
            )
            assert space.contains(obs) and np.isfinite(obs).all(), (path, dist)
            for _ in range(30):
                a = rng.uniform(-1.5, 1.5, size=env.action_space.shape).astype(np.float32)
                obs, reward, terminated, truncated, info = env.step(a)
                assert obs.dtype == np.float32
                assert space.contains(obs), (path, dist, obs)
                assert np.isfinite(obs).all()
                assert np.isfinite(float(reward))
                assert obs[21] == np.float32(min(info["t"] / 600.0, 1.0))
                assert obs[0] == np.float32(np.clip(info["xe"] / 50.0, -10, 10))
                assert obs[1] == np.float32(np.clip(info["ye"] / 50.0, -10, 10))
                if terminated or truncated:
                    break
            episodes += 1
    # Default distribution ("mix"), episodes drawn one after another without seeds.
    env = CLASSES[env_id](max_episode_steps=20)
    env.reset(seed=11)
    for _ in range(6):
        for _ in range(20):
            a = rng.uniform(-1, 1, size=env.action_space.shape).astype(np.float32)
            obs, reward, terminated, truncated, _ = env.step(a)
            assert space.contains(obs) and np.isfinite(float(reward))
            if terminated or truncated:
                break
        assert terminated or truncated
        obs, _ = env.reset()
        assert space.contains(obs)
    assert episodes == 30


@pytest.mark.parametrize(
    "env_id, kwargs, options, action",
    [
        ("uuv_gym/TrackDirect-v0", {"scenario": "paper-line"}, None, [-1.0, 0.0, 0.0]),
        (
            "uuv_gym/TrackDirect-v0",
            {},
            {"initial_state": [0.0, 0.0, 20.0, 0.0, 0.05, 0.0, 0.0, 0.0]},
            [-1.0, 0.5, 1.0],
        ),
        (
            "uuv_gym/TrackResidual-v0",
            {"residual_scale": 1e5},
            {"initial_state": [0.0, 0.0, 20.0, 0.0, 0.05, 0.0, 0.0, 0.0]},
            [-1.0, 1.0, -1.0],
        ),
        (
            "uuv_gym/TrackGains-v0",
            {},
            {"initial_state": [0.0, 0.0, 20.0, 0.0, -0.1, 0.0, 0.0, 0.0]},
            [0.0] * 9,
        ),
    ],
)
def test_divergence_terminates_without_nan(
    env_id: str, kwargs: dict[str, Any], options: dict[str, Any] | None, action: list[float]
) -> None:
    env: Any = gym.make(env_id, **kwargs)
    obs, info = env.reset(seed=0, options=options)
    assert env.observation_space.contains(obs) and np.isfinite(obs).all()
    a = np.array(action, np.float32)
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(a)
        assert env.observation_space.contains(obs) and np.isfinite(obs).all()
        assert not np.isnan(float(reward))
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert info["diverged"] is True
    assert info["reward_termination"] == -100.0
    assert all(not np.isnan(v) for v in info["metrics"].values())
    assert all(np.isfinite([info["xe"], info["ye"], info["ze"]]))
    assert env.unwrapped.core_state()["diverged"] is True


# -- seeding -----------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", IDS)
def test_seeds_determine_episodes(env_id: str) -> None:
    def episode(env: Any, seed: int | None) -> list[tuple[Any, ...]]:
        obs, info = env.reset(seed=seed)
        rec: list[tuple[Any, ...]] = [(obs.tobytes(), repr(info))]
        for a in random_actions(env, 40, seed=99):
            out = env.step(a)
            rec.append(step_record(out))
            if out[2] or out[3]:
                break
        return rec

    env = CLASSES[env_id](max_episode_steps=40)
    first = episode(env, 5)
    assert episode(env, 5) == first
    other = CLASSES[env_id](max_episode_steps=40)
    assert episode(other, 5) == first
    made = gym.make(env_id)
    made.reset(seed=5)
    assert made.reset(seed=5)[0].tobytes() == first[0][0]
    # Different seeds differ (already in the first observation).
    firsts = {episode(env, s)[0][0] for s in (0, 1, 6, 2**63, 2**64 - 1)}
    assert len(firsts) == 5 and first[0][0] not in firsts
    # Without a seed a reset continues the generator, reproducibly.
    a, b = CLASSES[env_id](max_episode_steps=40), CLASSES[env_id](max_episode_steps=40)
    a.reset(seed=8)
    b.reset(seed=8)
    ea, eb = episode(a, None), episode(b, None)
    assert ea == eb and ea[0][0] != episode(a, 8)[0][0]


def test_paper_scenario_is_seed_independent() -> None:
    env = TrackResidualEnv(scenario="paper-curve")
    o1, _ = env.reset(seed=1)
    o2, _ = env.reset(seed=2)
    assert o1.tobytes() == o2.tobytes()


def test_bad_seeds_raise() -> None:
    env = TrackResidualEnv()
    env.reset(seed=0)
    before = snapshot(env)
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=2**64)
    with pytest.raises((ValueError, gym.error.Error)):
        env.reset(seed=-1)
    assert snapshot(env) == before


# -- bad input ---------------------------------------------------------------------------------


@pytest.fixture(params=IDS)
def mid_episode(request: pytest.FixtureRequest) -> Any:
    env = CLASSES[request.param](max_episode_steps=200)
    env.reset(seed=21)
    for a in random_actions(env, 5, seed=1):
        env.step(a)
    return env


def bad_actions(n: int) -> Iterator[tuple[Any, type[Exception], str]]:
    yield np.zeros(n - 1, np.float32), ValueError, "shape"
    yield np.zeros(n + 1, np.float32), ValueError, "shape"
    yield np.zeros((1, n), np.float32), ValueError, "shape"
    yield np.zeros((n, 1), np.float32), ValueError, "shape"
    yield np.float32(0.0), ValueError, "shape"
    yield [0.0] * (n - 1), ValueError, "shape"
    yield np.array(["a"] * n), ValueError, "dtype"
    yield ["0.1"] * n, ValueError, "dtype"
    yield np.zeros(n, np.complex64), ValueError, "dtype"
    yield np.array([None] * n), ValueError, "dtype"
    yield np.array([b"x"] * n), ValueError, "dtype"
    for bad in (np.nan, np.inf, -np.inf):
        for where in (0, n - 1):
            a = np.zeros(n, np.float32)
            a[where] = bad
            yield a, ValueError, "finite"
    yield np.array([np.nan] * n, np.float64), ValueError, "finite"
    yield np.array([np.inf] * n, np.float64), ValueError, "finite"


def test_bad_actions_raise_and_change_nothing(mid_episode: Any) -> None:
    env = mid_episode
    n = env.action_space.shape[0]
    reference = copy.deepcopy(env)
    before = snapshot(env)
    for action, exc, match in bad_actions(n):
        with pytest.raises(exc, match=match):
            env.step(action)
        assert snapshot(env) == before, f"state changed by {action!r}"
    assert_same_future(env, reference)


def test_valid_action_types_are_equivalent(mid_episode: Any) -> None:
    env = mid_episode
    n = env.action_space.shape[0]
    a32 = np.linspace(-0.9, 0.9, n).astype(np.float32)
    variants: list[Any] = [
        a32,
        a32.astype(np.float64),
        list(map(float, a32)),
        tuple(map(float, a32)),
        np.asfortranarray(a32),
        np.repeat(a32, 2)[::2],  # non-contiguous
    ]
    expected = step_record(copy.deepcopy(env).step(a32))
    for v in variants:
        assert step_record(copy.deepcopy(env).step(v)) == expected, repr(v)
    # Integer arrays are accepted (as float32).
    ints = np.array([1, 0, -1] * 3)[:n]
    assert step_record(copy.deepcopy(env).step(ints)) == step_record(
        copy.deepcopy(env).step(ints.astype(np.float32))
    )


def test_out_of_range_actions_are_clipped(mid_episode: Any) -> None:
    env = mid_episode
    n = env.action_space.shape[0]
    rng = np.random.default_rng(5)
    for scale in (1.5, 10.0, 1e30):
        a = (scale * rng.uniform(-1, 1, n)).astype(np.float32)
        a[0] = scale  # at least one entry beyond the bound
        clipped = np.clip(a, -1.0, 1.0)
        x, y = copy.deepcopy(env), copy.deepcopy(env)
        assert step_record(x.step(a)) == step_record(y.step(clipped)), scale
        assert_same_future(x, y, n=5)
    # Finite float64 values beyond the float32 range are clipped too, not rejected.
    a64 = np.full(n, 1e300)
    a64[-1] = -1e300
    clipped = np.ones(n, np.float32)
    clipped[-1] = -1.0
    x, y = copy.deepcopy(env), copy.deepcopy(env)
    assert step_record(x.step(a64)) == step_record(y.step(clipped))


def test_unknown_constructor_argument_lists_allowed_names() -> None:
    for cls in CLASSES.values():
        with pytest.raises(ValueError) as e:
            cls(max_steps=10)
        msg = str(e.value)
        assert "max_steps" in msg
        for name in list(_core.ENV_ARGS) + ["render_mode"]:
            assert name in msg, name
    with pytest.raises(ValueError, match="allowed"):
        gym.make("uuv_gym/TrackGains-v0", foo=1)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"gain_range": 1.0}, "gain_range"),
        ({"decision_period": 0.25}, "decision_period"),
        ({"decision_period": 0.0}, "decision_period"),
        ({"path": "spiral"}, "path"),
        ({"disturbance": ["paper", "wind"]}, "disturbance"),
        ({"scenario": "paper"}, "scenario"),
        ({"baseline": "pid"}, "baseline"),
        ({"max_episode_steps": 0}, "max_episode_steps"),
        ({"max_episode_steps": 10.5}, "max_episode_steps"),
        ({"residual_scale": [1.0, 2.0]}, "residual_scale"),
        ({"tau_max": -1.0}, "tau_max"),
        ({"perturbation": 1.0}, "perturbation"),
        ({"speed_range": (7.0, 3.0)}, "speed_range"),
        ({"w_effort": -0.1}, "w_effort"),
        ({"dt": float("nan")}, "dt"),
        ({"gains": {"k_q": 1.0}}, "gains"),
    ],
)
def test_bad_constructor_values(kwargs: dict[str, Any], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        TrackResidualEnv(**kwargs)


@pytest.mark.parametrize("render_mode", ["bogus", "RGB_ARRAY", "ansi", 1])
def test_render_mode_validation(render_mode: Any) -> None:
    for cls in CLASSES.values():
        with pytest.raises(ValueError, match="render_mode"):
            cls(render_mode=render_mode)


BAD_OPTIONS: list[tuple[dict[Any, Any], type[Exception], str]] = [
    ({"foo": 1}, ValueError, "foo"),
    ({"seed": 1}, ValueError, "seed"),
    ({"scenario": "paper"}, ValueError, "scenario"),
    ({"path": {"type": "spiral"}}, ValueError, "type"),
    ({"path": "spiral"}, ValueError, "path"),
    ({"path": {"type": "helix", "omega": 0.01}}, ValueError, "radius"),
    ({"path": {"type": "helix", "radius": 500, "omega": 0.01, "pitch": 1}}, ValueError, "path"),
    ({"path": {"type": "helix", "radius": 500, "omega": 0.0}}, ValueError, "path"),
    ({"path": {"type": "polyline", "waypoints": [[0, 0, 0]], "speeds": 1}}, ValueError, "path"),
    ({"path": {"type": "sinusoid", "speed": "fast", "amp": 1, "omega": 1}}, ValueError, "speed"),
    ({"disturbance": {"type": "wind"}}, ValueError, "type"),
    ({"disturbance": {"type": "paper", "phases": [0.0] * 7}}, ValueError, "phases"),
    ({"disturbance": {"type": "fourier", "terms": [[4, 0.1, 1, 1]]}}, ValueError, "terms"),
    ({"disturbance": {"type": "steps", "amplitude": [1] * 4}}, ValueError, "mean_interval"),
    ({"perturbation": 1.5}, ValueError, "perturbation"),
    ({"perturbation": -0.1}, ValueError, "perturbation"),
    ({"perturbation": {"X_foo": 0.1}}, ValueError, "perturbation"),
    ({"perturbation": {"X_udot": -1.0}}, ValueError, "perturbation"),
    ({"initial_state": [0.0] * 7}, ValueError, "initial_state"),
    ({"initial_state": [0.0] * 9}, ValueError, "initial_state"),
    ({"initial_state": [0.0] * 4 + [float("nan")] + [0.0] * 3}, ValueError, "initial_state"),
    ({"initial_state": "origin"}, ValueError, "initial_state"),
    ({"path": object()}, ValueError, "unsupported"),
    ({1: 2}, ValueError, "str"),
]


@pytest.mark.parametrize("options, exc, match", BAD_OPTIONS)
def test_bad_reset_options_raise_and_change_nothing(
    options: dict[Any, Any], exc: type[Exception], match: str
) -> None:
    env = TrackGainsEnv(max_episode_steps=100)
    env.reset(seed=4)
    for a in random_actions(env, 3, seed=2):
        env.step(a)
    reference = copy.deepcopy(env)
    before = snapshot(env)
    with pytest.raises(exc, match=match):
        env.reset(options=options)
    with pytest.raises(exc, match=match):
        env.reset(seed=77, options=options)
    assert snapshot(env) == before
    # The episode continues as if nothing happened, and the generator did not move.
    assert_same_future(env, reference, n=5)
    assert env.reset()[0].tobytes() == reference.reset()[0].tobytes()


def test_unknown_reset_option_lists_allowed_names() -> None:
    env = TrackResidualEnv()
    with pytest.raises(ValueError) as e:
        env.reset(options={"speed": 3})
    for name in _core.RESET_OPTIONS:
        assert name in str(e.value), name


def test_reset_options() -> None:
    env = TrackResidualEnv(perturbation=0.0)
    # The docstring's examples.
    env.reset(seed=0, options={"path": {"type": "helix", "radius": 500, "omega": 0.01}})
    env.reset(seed=0, options={"disturbance": {"type": "paper", "scale": 1.2}})
    # A fixed initial state (any sequence type, numpy included).
    s0 = np.array([10.0, -20.0, 5.0, 0.3, 4.5, 0.1, -0.05, 0.01])
    for value in (s0, list(s0), tuple(s0)):
        obs, info = env.reset(seed=1, options={"initial_state": value})
        assert env.core_state()["state"].tobytes() == s0.tobytes()
        assert env.observation_space.contains(obs)
        assert info["t"] == 0.0
    # Fixed paths of each type.
    env.reset(
        options={
            "path": {
                "type": "polyline",
                "waypoints": [[0, 0, 20], [1000, 0, 20], [1000, 1000, 30]],
                "speeds": [5.0, 4.0],
            },
            "initial_state": [0.0, 0.0, 20.0, 0.0, 5.0, 0.0, 0.0, 0.0],
        }
    )
    assert env.core_state()["p_d"].tolist() == [0.0, 0.0, 20.0]
    for _ in range(10):
        env.step(zeros(env))
    assert env.core_state()["p_d"].tolist() == [50.0, 0.0, 20.0]
    env.reset(
        options={
            "path": {"type": "sinusoid", "p0": [1, 2, 3], "speed": 4, "amp": 100, "omega": 0.01}
        }
    )
    assert env.core_state()["p_d"].tolist() == [1.0, 2.0, 3.0]
    env.reset(options={"path": {"type": "helix", "radius": 300, "omega": 0.02, "z0": 15}})
    assert env.core_state()["p_d"].tolist() == [300.0, 0.0, 15.0]
    env.reset(options={"path": ["helix"], "disturbance": "none"})
    assert env.core_state()["fhat"].tolist() == [0.0] * 4
    # Disturbance dicts and perturbations.
    for d in (
        {"type": "none"},
        {"type": "paper", "scale": 0.5, "phases": np.linspace(0, 1, 8)},
        {"type": "fourier", "terms": [[0, 0.05, 100.0, 0.0], [3, 0.1, 0.0, 50.0]]},
        {"type": "gauss-markov", "sigma": [1e3, 0, 0, 0], "tau": [50, 1, 1, 1]},
        {"type": "steps", "amplitude": [1e3] * 4, "mean_interval": 30},
    ):
        obs, _ = env.reset(options={"disturbance": d})
        assert env.observation_space.contains(obs)
        for _ in range(5):
            obs, *_ = env.step(zeros(env))
        assert env.observation_space.contains(obs)
    for p in (0.0, 0.5, np.float64(0.1), {"X_udot": 0.1, "W": -0.2}, {}):
        env.reset(options={"perturbation": p})
    # None means "not given".
    env.reset(options={"path": None, "initial_state": None, "scenario": None})
    env.reset(options={})


# -- truncation --------------------------------------------------------------------------------


def test_truncation_of_random_episodes() -> None:
    env: Any = TrackGainsEnv(
        disturbance="none",
        perturbation=0.0,
        max_along_offset=0.0,
        max_cross_offset=0.0,
        max_depth_offset=0.0,
        max_heading_error=0.0,
    )
    env.reset(seed=0)
    a = zeros(env)
    for j in range(600):
        _, _, terminated, truncated, info = env.step(a)
        assert not terminated
        assert truncated == (j == 599)
    assert info["t"] == pytest.approx(600.0)
    assert "metrics" in info
    # decision_period changes the time per decision, not the number of decisions.
    env = TrackResidualEnv(decision_period=0.5, max_episode_steps=4, disturbance="none")
    env.reset(seed=0)
    ts = [env.step(zeros(env))[4]["t"] for _ in range(4)]
    assert ts == [0.5, 1.0, 1.5, 2.0]
    # Gymnasium's TimeLimit on top can only shorten episodes.
    env = gym.make("uuv_gym/TrackResidual-v0", max_episode_steps=5)
    env.reset(seed=0)
    flags = [env.step(zeros(env))[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]


def _wrappers(env: Any) -> list[str]:
    names = []
    while isinstance(env, gym.Wrapper):
        names.append(type(env).__name__)
        env = env.env
    return names


def _episode_length(env: Any, limit: int) -> int:
    """Decisions of zero actions until the first truncation (at most ``limit + 1``)."""
    env.reset(seed=0)
    for j in range(limit + 1):
        _, _, terminated, truncated, _ = env.step(zeros(env))
        assert not terminated
        if truncated:
            return j + 1
    return limit + 1


def test_spec_max_episode_steps_is_the_envs_own_limit() -> None:
    """``spec.max_episode_steps`` is where episodes are truncated: the core's default
    (the registry adds no TimeLimit, so a paper scenario still runs its 3000 s), the
    env's own argument in the vector env, and Gymnasium's TimeLimit when
    ``gym.make(..., max_episode_steps=N)`` adds one (once)."""
    quiet = {"disturbance": "none", "perturbation": 0.0, "max_cross_offset": 0.0}
    assert gym.spec(IDS[0]).max_episode_steps is None
    assert "max_episode_steps" not in gym.spec(IDS[0]).kwargs  # the core's default
    env: Any = gym.make(IDS[0], **quiet)
    assert "TimeLimit" not in _wrappers(env)
    assert env.spec.max_episode_steps == _core.defaults()["env"]["max_episode_steps"]
    assert _episode_length(env, 600) == env.spec.max_episode_steps
    # The paper scenario is not cut at 600 decisions.
    env = gym.make(IDS[0], scenario="paper-line")
    assert env.spec.max_episode_steps == PAPER_DECISIONS
    env.reset(seed=0)
    flags = [env.step(zeros(env))[3] for _ in range(601)]
    assert not any(flags)
    # Gymnasium's max_episode_steps: one TimeLimit, which the spec reports.
    env = gym.make(IDS[0], max_episode_steps=5, **quiet)
    assert _wrappers(env).count("TimeLimit") == 1 and env.spec.max_episode_steps == 5
    assert _episode_length(env, 5) == 5
    # The spec survives pickling, and make(spec) gives the same truncation.
    clone = pickle.loads(pickle.dumps(gym.make(IDS[0], scenario="paper-curve").unwrapped))
    assert clone.spec.max_episode_steps == PAPER_DECISIONS
    remade: Any = gym.make(gym.make(IDS[0], **quiet).spec)
    assert _episode_length(remade, 600) == 600 == remade.spec.max_episode_steps
    # Gymnasium wrappers that need the limit find it.
    tao = gym.wrappers.TimeAwareObservation(gym.make(IDS[0]))
    assert tao.max_timesteps == 600
    # Constructed directly: no spec.
    assert TrackResidualEnv().spec is None


def test_vector_spec_max_episode_steps() -> None:
    """Through the vector entry point max_episode_steps is the env's argument, and the
    spec reports the envs' limit (also of the SB3 VecEnv)."""
    from uuv_gym.vector import TrackResidualVectorEnv

    venv: Any = gym.make_vec(IDS[0], num_envs=2)
    assert isinstance(venv, TrackResidualVectorEnv)
    assert venv.spec.max_episode_steps == _core.defaults()["env"]["max_episode_steps"]
    venv = gym.make_vec(IDS[0], num_envs=2, max_episode_steps=7)
    assert venv.spec.max_episode_steps == 7
    venv.reset(seed=0)
    trunc = [venv.step(np.zeros((2, 3), np.float32))[3] for _ in range(7)]
    assert [t.tolist() for t in trunc] == [[False, False]] * 6 + [[True, True]]
    venv = gym.make_vec(IDS[0], num_envs=2, scenario="paper-line")
    assert venv.spec.max_episode_steps == PAPER_DECISIONS
    pytest.importorskip("stable_baselines3")
    from uuv_gym.sb3 import make_vec_env

    assert make_vec_env(IDS[0], 2).spec.max_episode_steps == 600
    assert make_vec_env(IDS[0], 2, max_episode_steps=9).spec.max_episode_steps == 9


# -- rendering ---------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", IDS)
def test_render_rgb_array(env_id: str) -> None:
    env: Any = gym.make(env_id, render_mode="rgb_array", scenario="paper-curve")
    env.reset(seed=0)
    f0 = env.render()
    assert isinstance(f0, np.ndarray)
    assert f0.shape == (300, 600, 3) and f0.dtype == np.uint8
    frames = [f0]
    for _ in range(4):
        for _ in range(40):
            env.step(zeros(env))
        frames.append(env.render())
    for a, b in zip(frames, frames[1:]):
        assert a.shape == (300, 600, 3) and a.dtype == np.uint8
        assert not np.array_equal(a, b), "the frame did not change"
    # Not blank: the vehicle's track is drawn in blue.
    blue = np.all(frames[-1] == np.array([31, 119, 180], np.uint8), axis=-1)
    assert blue.sum() > 50
    # A new episode starts a new picture.
    env.reset(seed=0)
    assert np.array_equal(env.render(), f0)
    env.close()


def test_render_without_mode_returns_none() -> None:
    env = TrackResidualEnv()
    env.reset(seed=0)
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        assert env.render() is None


def test_render_human_with_agg_backend() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_before = len(plt.get_fignums())
    # Without a window the env says so at construction, and what to do instead.
    with pytest.warns(UserWarning, match=r'render_mode="human" cannot show a window: '
                      r"matplotlib's backend is '(?i:agg)', which draws off-screen.*"
                      r'render_mode="rgb_array".*DISPLAY'):
        env = TrackResidualEnv(render_mode="human", scenario="paper-line")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Agg cannot show windows
        env.reset(seed=0)
        for _ in range(3):
            env.step(zeros(env))
        assert env.render() is None
    env.close()
    env.close()
    assert len(plt.get_fignums()) == n_before


def test_render_human_with_a_window_does_not_warn(monkeypatch: pytest.MonkeyPatch) -> None:
    """With an interactive backend (as matplotlib reports it) nothing is said; the
    headless machine cannot open the window, so the env is only constructed."""
    import matplotlib

    monkeypatch.setattr(matplotlib, "get_backend", lambda: "TkAgg")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = TrackResidualEnv(render_mode="human")
        TrackResidualEnv(render_mode="rgb_array")
    env.close()


# -- pickling, deepcopy, close -----------------------------------------------------------------


def roundtrip_pickle(env: Any) -> Any:
    return pickle.loads(pickle.dumps(env))


@pytest.mark.parametrize("clone", [roundtrip_pickle, copy.deepcopy], ids=["pickle", "deepcopy"])
@pytest.mark.parametrize("env_id", IDS)
def test_clone_mid_episode_continues_identically(
    env_id: str, clone: Callable[[Any], Any]
) -> None:
    env: Any = CLASSES[env_id](max_episode_steps=15, render_mode="rgb_array")
    env.reset(seed=31)
    for a in random_actions(env, 20, seed=3):
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    twin = clone(env)
    assert type(twin) is type(env)
    assert snapshot(twin) == snapshot(env)
    assert twin.observation_space == env.observation_space
    assert twin.action_space == env.action_space
    assert np.array_equal(twin.render(), env.render())
    # Across episode ends (resets without a seed continue the restored generator).
    assert_same_future(env, twin, n=40, seed=4)
    assert np.array_equal(twin.render(), env.render())
    # The copies are independent.
    before = snapshot(env)
    twin.step(zeros(twin))
    assert snapshot(env) == before


def test_pickle_made_env() -> None:
    env: Any = gym.make("uuv_gym/TrackDirect-v0", scenario="paper-line")
    env.reset(seed=0)
    env.step(np.array([0.1, 0.0, 0.0], np.float32))
    twin = roundtrip_pickle(env)
    assert_same_future(env, twin, n=10)


def test_close_twice() -> None:
    for env_id in IDS:
        for render_mode in (None, "rgb_array"):
            env: Any = gym.make(env_id, render_mode=render_mode)
            env.reset(seed=0)
            env.close()
            env.close()
    env = TrackResidualEnv()
    env.close()
    env.close()


# -- documentation -----------------------------------------------------------------------------


def test_docstring_examples_run() -> None:
    res = doctest.testmod(uuv_gym.envs, verbose=False, report=False)
    assert res.failed == 0
    # The class example for each of the three envs (and those of the subclasses).
    assert res.attempted >= 15


def test_docstring_mentions_the_documented_dimensions() -> None:
    for env_id, cls in CLASSES.items():
        doc = cls.__doc__ or ""
        assert f"({DIMS[env_id][0]},)" in doc
        assert env_id in doc or env_id.split("/")[1] in doc


# -- known problems (see the reasons) ----------------------------------------------------------

VERTICAL_POLYLINE = {
    "type": "polyline",
    "waypoints": [[0, 0, 20], [50, 0, 20], [50, 0, 60], [500, 0, 60]],
    "speeds": 5.0,
}


def test_degenerate_path_is_rejected_or_never_nan() -> None:
    env = TrackResidualEnv()
    try:
        env.reset(seed=0, options={"path": VERTICAL_POLYLINE})
    except ValueError:
        return  # rejected up front: fine
    for _ in range(100):
        obs, reward, terminated, truncated, info = env.step(zeros(env))
        assert np.isfinite(obs).all()
        assert not np.isnan(float(reward))
        assert not any(np.isnan(info[k]) for k in REWARD_TERMS)
        if terminated or truncated:
            assert not any(np.isnan(v) for v in info["metrics"].values())
            break


def test_reset_into_invalid_state_reports_the_new_episode() -> None:
    options = {"initial_state": [0.0, 0.0, 20.0, 0.0, -0.1, 0.0, 0.0, 0.0]}
    fresh = TrackResidualEnv(scenario="paper-line")
    used = TrackResidualEnv(scenario="paper-line")
    used.reset(seed=0)
    for _ in range(100):
        used.step(zeros(used))
    o1, i1 = fresh.reset(seed=3, options=options)
    o2, i2 = used.reset(seed=3, options=options)
    assert i2["diverged"] is True
    # The vehicle sits on p_d(0) = (0, 0, 20) of the paper line: no errors.
    assert (i2["xe"], i2["ye"], i2["ze"]) == (0.0, 0.0, 0.0)
    assert o1.tobytes() == o2.tobytes()


def test_docstring_tables_come_from_the_core() -> None:
    """The observation and argument tables are the core's layout and defaults."""
    from uuv_gym.envs import ARG_DOCS

    assert set(ARG_DOCS) == set(_core.keys()["env_args"])
    for cls in (TrackResidualEnv, TrackGainsEnv, TrackDirectEnv):
        doc = cls.__doc__ or ""
        assert "@" not in doc
        layout = _core.observation_layout(cls.mode)
        assert f"({len(layout)},)" in doc
        for e in layout:
            assert f"| {e['index']} | {e['name']} | {e['quantity']} |" in doc
    defaults = _core.defaults()["env"]
    assert f"| max_episode_steps | int | {defaults['max_episode_steps']} |" in (
        TrackResidualEnv.__doc__ or ""
    )
