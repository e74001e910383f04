"""The native vector environments (uuv_gym.vector): gymnasium.make_vec picks them, they
match SyncVectorEnv over the single env step for step in both autoreset modes, rows are
bitwise the single env reset with seed s + i for any thread count, and bad input,
pickling and closing behave as documented."""

from __future__ import annotations

import copy
import functools
import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import uuv_gym  # noqa: F401  (registers the ids)
from uuv_gym import envs, vector

IDS = list(envs.MODES)
SINGLE = {
    "uuv_gym/TrackResidual-v0": envs.TrackResidualEnv,
    "uuv_gym/TrackGains-v0": envs.TrackGainsEnv,
    "uuv_gym/TrackDirect-v0": envs.TrackDirectEnv,
}
VECTOR = {
    "uuv_gym/TrackResidual-v0": vector.TrackResidualVectorEnv,
    "uuv_gym/TrackGains-v0": vector.TrackGainsVectorEnv,
    "uuv_gym/TrackDirect-v0": vector.TrackDirectVectorEnv,
}
MODES = [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP]
# Short episodes that end by truncation (5 decisions) or termination (cross-track error
# beyond 35 m; random initial offsets reach 50 m), so that episode ends are frequent and
# staggered.
SHORT: dict[str, Any] = {"max_episode_steps": 5, "max_cross_track": 35.0}


def assert_infos_equal(
    a: dict[str, Any], b: dict[str, Any], path: str = "infos"
) -> None:
    """Vector infos are equal: same keys, dtypes and values (recursively)."""
    assert set(a) == set(b), f"{path}: keys differ: {sorted(set(a) ^ set(b))}"
    for k in a:
        va, vb = a[k], b[k]
        if isinstance(va, dict):
            assert isinstance(vb, dict), f"{path}[{k!r}]"
            assert_infos_equal(va, vb, f"{path}[{k!r}]")
            continue
        assert isinstance(va, np.ndarray), f"{path}[{k!r}]"
        assert isinstance(vb, np.ndarray), f"{path}[{k!r}]"
        assert va.dtype == vb.dtype, f"{path}[{k!r}]: {va.dtype} != {vb.dtype}"
        assert va.shape == vb.shape, f"{path}[{k!r}]"
        if va.dtype == object:
            for x, y in zip(va, vb):
                assert (x is None) == (y is None), f"{path}[{k!r}]"
                if x is not None:
                    assert x.dtype == y.dtype and np.array_equal(x, y), f"{path}[{k!r}]"
        else:
            assert np.array_equal(va, vb), f"{path}[{k!r}]: {va} != {vb}"


def assert_step_equal(r1: tuple[Any, ...], r2: tuple[Any, ...]) -> None:
    names = ("obs", "rewards", "terminations", "truncations")
    for name, x, y in zip(names, r1[:4], r2[:4]):
        assert x.dtype == y.dtype, name
        assert np.array_equal(x, y), f"{name}: {x} != {y}"
    assert_infos_equal(r1[4], r2[4])


def actions(rng: np.random.Generator, shape: Any) -> np.ndarray:
    # Beyond the box on purpose: both sides clip.
    return rng.uniform(-1.5, 1.5, shape).astype(np.float32)


def zeros(env: Any) -> np.ndarray:
    return np.zeros(env.action_space.shape, np.float32)


# -- make_vec and spaces -------------------------------------------------------------


@pytest.mark.parametrize("env_id", IDS)
def test_make_vec_picks_native_vector_env(env_id: str) -> None:
    env = gym.make_vec(env_id, num_envs=3)
    try:
        assert type(env) is VECTOR[env_id]
        assert env.num_envs == 3
        assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
        assert env.spec is not None and env.spec.id == env_id
        single: Any = SINGLE[env_id]()
        assert env.single_observation_space == single.observation_space
        assert env.single_action_space == single.action_space
        assert env.single_action_space == gym.spaces.Box(
            -1.0, 1.0, single.action_space.shape, np.float32
        )
        assert env.observation_space.shape == (3, *single.observation_space.shape)
        assert env.action_space.shape == (3, *single.action_space.shape)
        assert env.observation_space.dtype == np.float32
    finally:
        env.close()
    same = gym.make_vec(env_id, num_envs=2, autoreset_mode=AutoresetMode.SAME_STEP)
    assert same.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert vector.TrackResidualVectorEnv(2, autoreset_mode="SameStep").metadata[
        "autoreset_mode"
    ] is AutoresetMode.SAME_STEP


@pytest.mark.parametrize("mode", MODES)
def test_spaces_contain_observations(mode: AutoresetMode) -> None:
    env = vector.TrackDirectVectorEnv(4, autoreset_mode=mode, **SHORT)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    rng = np.random.default_rng(0)
    for _ in range(12):
        obs, rew, term, trunc, info = env.step(actions(rng, env.action_space.shape))
        assert env.observation_space.contains(obs)
        assert rew.dtype == np.float64 and rew.shape == (4,)
        assert term.dtype == np.bool_ and trunc.dtype == np.bool_
        if "final_obs" in info:
            for i in np.flatnonzero(info["_final_obs"]):
                assert env.single_observation_space.contains(info["final_obs"][i])


# -- equivalence with SyncVectorEnv --------------------------------------------------


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
@pytest.mark.parametrize("env_id", IDS)
def test_matches_sync_vector_env(env_id: str, mode: AutoresetMode) -> None:
    n = 3
    # The single env gets max_episode_steps itself (gym.make would add a TimeLimit
    # instead, whose truncations carry no "metrics").
    ref = SyncVectorEnv(
        [functools.partial(SINGLE[env_id], **SHORT)] * n, autoreset_mode=mode
    )
    vec = gym.make_vec(env_id, num_envs=n, autoreset_mode=mode, num_threads=2, **SHORT)
    assert type(vec) is VECTOR[env_id] and vec.num_threads == 2
    r1, r2 = ref.reset(seed=3), vec.reset(seed=3)
    assert np.array_equal(r1[0], r2[0])
    assert_infos_equal(r1[1], r2[1])
    rng = np.random.default_rng(0)
    terminated = truncated = 0
    for step in range(40):
        a = actions(rng, vec.action_space.shape)
        s1, s2 = ref.step(a), vec.step(a)
        assert_step_equal(s1, s2)
        terminated += int(s1[2].sum())
        truncated += int(s1[3].sum())
        if step == 17:
            # Partial reset, with a seed for env 0 only.
            m = np.array([True, True, False])
            r1 = ref.reset(seed=[11, None, 13], options={"reset_mask": m.copy()})
            r2 = vec.reset(seed=[11, None, 13], options={"reset_mask": m.copy()})
            assert np.array_equal(r1[0], r2[0])
            assert_infos_equal(r1[1], r2[1])
    assert terminated > 0 and truncated > 0


# -- determinism ---------------------------------------------------------------------


@pytest.mark.parametrize("num_threads", [1, 2])
def test_rows_equal_single_env_seeded_s_plus_i(num_threads: int) -> None:
    n, s = 5, 1234
    vec = vector.TrackResidualVectorEnv(n, num_threads=num_threads, **SHORT)
    singles = [envs.TrackResidualEnv(**SHORT) for _ in range(n)]
    obs, _ = vec.reset(seed=s)
    for i, e in enumerate(singles):
        o, _ = e.reset(seed=s + i)
        assert o.tobytes() == obs[i].tobytes()
    rng = np.random.default_rng(7)
    done = np.zeros(n, dtype=bool)
    for _ in range(14):
        a = actions(rng, vec.action_space.shape)
        obs, rew, term, trunc, _ = vec.step(a)
        for i, e in enumerate(singles):
            r: Any
            if done[i]:  # next-step autoreset: the single env is reset by hand
                o, _ = e.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, _ = e.step(a[i])
            assert o.tobytes() == obs[i].tobytes()
            assert np.float64(r).tobytes() == rew[i].tobytes()
            assert (te, tr) == (term[i], trunc[i])
        done = term | trunc


def test_thread_counts_agree() -> None:
    outs = []
    for threads in (1, 3):
        env = vector.TrackGainsVectorEnv(
            6, num_threads=threads, autoreset_mode="SameStep", **SHORT
        )
        env.reset(seed=99)
        rng = np.random.default_rng(3)
        outs.append([env.step(actions(rng, env.action_space.shape)) for _ in range(8)])
    for a, b in zip(*outs):
        assert_step_equal(a, b)


# -- reset ---------------------------------------------------------------------------


def test_reset_mask_resets_only_selected_envs() -> None:
    env = vector.TrackResidualVectorEnv(4, max_episode_steps=50)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(3):
        before, *_ = env.step(actions(rng, env.action_space.shape))
    mask = np.array([False, True, False, True])
    obs, info = env.reset(seed=10, options={"reset_mask": mask})
    assert np.array_equal(obs[~mask], before[~mask])
    for i in (1, 3):
        o, single_info = envs.TrackResidualEnv(max_episode_steps=50).reset(seed=10 + i)
        assert np.array_equal(obs[i], o)
        assert info["t"][i] == single_info["t"] == 0.0
    assert np.array_equal(info["_t"], mask)
    assert set(info) == {k for key in vector.RESET_INFO_KEYS for k in (key, f"_{key}")}
    # The others continue their episodes: t is 4 s there after one more decision.
    _, _, _, _, info = env.step(zeros(env))
    assert np.array_equal(info["t"], [4.0, 1.0, 4.0, 1.0])


@pytest.mark.parametrize(
    "mask",
    [
        np.array([True, False]),
        np.array([1, 0, 1]),
        np.array([False, False, False]),
        "all",
    ],
)
def test_bad_reset_mask(mask: Any) -> None:
    env = vector.TrackResidualVectorEnv(3)
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": mask})


def test_unknown_reset_option_lists_allowed() -> None:
    env = vector.TrackResidualVectorEnv(2)
    env.reset(seed=0)
    with pytest.raises(ValueError) as e:
        env.reset(options={"no_such_option": 1})
    msg = str(e.value)
    assert "no_such_option" in msg
    for name in ("reset_mask", "scenario", "path", "disturbance", "initial_state"):
        assert name in msg


def test_reset_options_apply() -> None:
    env = vector.TrackResidualVectorEnv(2)
    obs, _ = env.reset(seed=5, options={"scenario": "paper-line"})
    o, _ = envs.TrackResidualEnv(scenario="paper-line").reset(seed=0)
    # The paper case does not depend on the seed.
    assert np.array_equal(obs[0], o) and np.array_equal(obs[1], o)
    # With a mask, the options apply to the selected envs only.
    env.reset(seed=5)
    mask = np.array([False, True])
    obs, _ = env.reset(options={"reset_mask": mask, "scenario": "paper-line"})
    assert not np.array_equal(obs[0], o) and np.array_equal(obs[1], o)


@pytest.mark.parametrize(
    "seed,pattern",
    [
        # One seed: converted here into seed + i, so seed + 1 must stay below 2**64.
        (-1, r"^invalid seed: got -1; allowed: .*an integer s with 0 <= s and s \+ "
             r"num_envs - 1 < 2\*\*64"),
        (2**64, r"^invalid seed: got 18446744073709551616; allowed: "),
        (2**64 - 1, r"^invalid seed: got 18446744073709551615; allowed: .*num_envs = 2"),
        (1.5, r"^invalid seed: got 1\.5; allowed: None, a sequence of 2 seeds"),
        ("x", r"^invalid seed: got 'x'; allowed: "),
        (True, r"^invalid seed: got True; allowed: "),
        # Sequences go to the core as they are; it names the entry.
        ([1, 2, 3], r"^invalid seed: got \[1, 2, 3\]; allowed: a sequence of 2 seeds"),
        ([None] * 3, r"^invalid seed: got \[None, None, None\]; allowed: a sequence of 2"),
        ([1, -1], r"^invalid seed\[1\]: got -1; allowed: an integer from 0 to "
                  r"18446744073709551615$"),
        ((0, 2**64), r"^invalid seed\[1\]: got 18446744073709551616; allowed: "),
        ([False, 1], r"^invalid seed\[0\]: got False; allowed: an integer"),
        (np.array([1.0, 2.0]), r"^invalid seed\[0\]: got .*1\.0.*; allowed: an integer"),
    ],
)
def test_bad_seed(seed: Any, pattern: str) -> None:
    env = vector.TrackResidualVectorEnv(2)
    obs, _ = env.reset(seed=3)
    with pytest.raises(ValueError, match=pattern):
        env.reset(seed=seed)
    # Nothing changed: the next step is the one of an env that was not reset again.
    twin = vector.TrackResidualVectorEnv(2)
    twin.reset(seed=3)
    zeros = np.zeros((2, 3), np.float32)
    assert_step_equal(env.step(zeros), twin.step(zeros))


def test_seed_forms() -> None:
    """An int s seeds env i with s + i, a sequence gives each env its seed (None: the
    env's next episode), NumPy integers count as ints."""
    env = vector.TrackResidualVectorEnv(3)
    a, _ = env.reset(seed=2**64 - 3)  # the largest seed of 3 envs
    b, _ = env.reset(seed=[2**64 - 3, np.uint64(2**64 - 2), 2**64 - 1])
    assert np.array_equal(a, b)
    c, _ = env.reset(seed=np.int64(7))
    d, _ = env.reset(seed=(7, None, 9))
    assert np.array_equal(c[0], d[0]) and np.array_equal(c[2], d[2])
    assert not np.array_equal(c[1], d[1])  # env 1 drew its next episode


# -- bad input -----------------------------------------------------------------------


def test_wrong_action_shape_or_dtype() -> None:
    env = vector.TrackGainsVectorEnv(3)
    env.reset(seed=0)
    with pytest.raises(ValueError) as e:
        env.step(np.zeros((3, 3), np.float32))
    assert "(3, 9)" in str(e.value) and "(3, 3)" in str(e.value)
    with pytest.raises(ValueError, match=r"\(9,\)"):
        env.step(np.zeros(9, np.float32))
    for bad in (np.zeros((3, 9), bool), np.zeros((3, 9), complex), np.full((3, 9), "")):
        with pytest.raises(ValueError, match=r"\(3, 9\)"):
            env.step(bad)


def test_float64_and_out_of_range_actions() -> None:
    a = np.random.default_rng(0).uniform(-3, 3, (3, 3))
    a[0, 0] = 1e300  # finite but beyond float32: clipped, not an error
    envs_ = [vector.TrackResidualVectorEnv(3) for _ in range(3)]
    for e in envs_:
        e.reset(seed=1)
    r64 = envs_[0].step(a)
    r32 = envs_[1].step(np.clip(a, -1, 1).astype(np.float32))
    rlist = envs_[2].step(a.tolist())
    assert_step_equal(r64, r32)
    assert_step_equal(rlist, r32)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_leaves_state_unchanged(
    mode: AutoresetMode, bad: float
) -> None:
    env = vector.TrackResidualVectorEnv(3, autoreset_mode=mode, **SHORT)
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(4):
        env.step(actions(rng, env.action_space.shape))
    twin = copy.deepcopy(env)
    a = actions(rng, env.action_space.shape)
    bad_a = a.copy()
    bad_a[2, 1] = bad
    with pytest.raises(ValueError, match="finite"):
        env.step(bad_a)
    with pytest.raises(ValueError, match="finite"):
        env.step(bad_a.astype(np.float64))
    for _ in range(4):
        assert_step_equal(env.step(a), twin.step(a))


def test_unknown_constructor_argument_lists_allowed() -> None:
    with pytest.raises(ValueError) as e:
        gym.make_vec("uuv_gym/TrackResidual-v0", num_envs=2, no_such_arg=1)
    msg = str(e.value)
    assert "no_such_arg" in msg
    names = ("num_threads", "autoreset_mode", "render_mode", "max_episode_steps")
    for name in (*names, "scenario"):
        assert name in msg


@pytest.mark.parametrize(
    "kwargs",
    [
        {"num_envs": 0},
        {"num_envs": 2.5},
        {"num_threads": 0},
        {"autoreset_mode": AutoresetMode.DISABLED},
        {"autoreset_mode": "sometimes"},
        {"render_mode": "ascii"},
        {"max_episode_steps": 0},
    ],
)
def test_bad_constructor_values(kwargs: dict[str, Any]) -> None:
    with pytest.raises(ValueError):
        vector.TrackResidualVectorEnv(**kwargs)


# -- infos ---------------------------------------------------------------------------


@pytest.mark.parametrize("mode", MODES)
def test_infos_are_fresh_arrays(mode: AutoresetMode) -> None:
    env = vector.TrackResidualVectorEnv(2, autoreset_mode=mode, max_episode_steps=2)
    env.reset(seed=0)
    zero = zeros(env)

    def arrays(d: dict[str, Any]) -> list[Any]:
        out: list[Any] = []
        for v in d.values():
            out.extend(arrays(v) if isinstance(v, dict) else [v])
        return out

    seen: list[Any] = []
    for _ in range(5):
        obs, rew, term, trunc, info = env.step(zero)
        current = [obs, rew, term, trunc, *arrays(info)]
        for x in current:
            assert not any(np.shares_memory(x, y) for y in seen)
        seen.extend(current)


def test_next_step_info_layout() -> None:
    env = vector.TrackResidualVectorEnv(2, max_episode_steps=2)
    env.reset(seed=0)
    zero = zeros(env)
    _, _, _, _, info = env.step(zero)
    assert info["_metrics"].all() and info["_reward_tracking"].all()
    _, _, _, trunc, info = env.step(zero)
    assert trunc.all()
    assert info["_metrics"].all()
    keys = {k for m in uuv_gym.METRIC_KEYS for k in (m, f"_{m}")}
    assert set(info["metrics"]) == keys
    assert (info["metrics"]["iae_ye"] > 0).all()
    # The reset step: reward terms are masked out, reset info is there.
    _, rew, term, trunc, info = env.step(zero)
    assert not rew.any() and not term.any() and not trunc.any()
    assert "reward_tracking" not in info and "metrics" not in info
    assert np.array_equal(info["t"], [0.0, 0.0]) and info["_t"].all()


def test_same_step_info_layout() -> None:
    env = vector.TrackResidualVectorEnv(
        2, autoreset_mode="SameStep", max_episode_steps=2
    )
    env.reset(seed=0)
    zero = zeros(env)
    _, _, _, _, info = env.step(zero)
    assert "final_obs" not in info and "final_info" not in info
    obs, _, _, trunc, info = env.step(zero)
    assert trunc.all()
    assert info["_final_obs"].all() and info["_final_info"].all()
    final = info["final_info"]
    assert np.array_equal(final["t"], [2.0, 2.0]) and final["_metrics"].all()
    assert info["final_obs"][0].shape == env.single_observation_space.shape
    assert not np.array_equal(info["final_obs"][0], obs[0])
    # Top level: the new episode's reset info (no reward terms: every env was reset).
    assert np.array_equal(info["t"], [0.0, 0.0]) and info["_t"].all()
    assert "reward_tracking" not in info and "metrics" not in info


# -- pickle, deepcopy, close, render -------------------------------------------------


@pytest.mark.parametrize("mode", MODES)
def test_pickle_and_deepcopy_mid_episode(mode: AutoresetMode) -> None:
    env = vector.TrackDirectVectorEnv(3, autoreset_mode=mode, num_threads=2, **SHORT)
    env.reset(seed=4)
    rng = np.random.default_rng(1)
    for _ in range(5):  # episodes have just ended in next-step mode
        env.step(actions(rng, env.action_space.shape))
    clones = [pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    for c in clones:
        assert type(c) is type(env) and c.metadata["autoreset_mode"] is mode
        assert c.num_threads == 2
        assert c.single_observation_space == env.single_observation_space
    for _ in range(8):
        a = actions(rng, env.action_space.shape)
        r = env.step(a)
        for c in clones:
            assert_step_equal(r, c.step(a))


def test_make_vec_env_pickles_with_spec() -> None:
    env = gym.make_vec("uuv_gym/TrackGains-v0", num_envs=2, max_episode_steps=7)
    c = pickle.loads(pickle.dumps(env))
    assert c.spec is not None and c.spec.id == "uuv_gym/TrackGains-v0"
    assert c.spec.kwargs["max_episode_steps"] == 7


def test_close_twice() -> None:
    env = gym.make_vec("uuv_gym/TrackResidual-v0", num_envs=2)
    env.reset(seed=0)
    env.close()
    env.close()
    assert env.closed
    with pytest.raises(RuntimeError, match="closed"):
        env.step(zeros(env))
    # A closed env still pickles (and stays closed).
    assert pickle.loads(pickle.dumps(env)).closed


def test_render_returns_none() -> None:
    env = vector.TrackResidualVectorEnv(2, render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render_mode == "rgb_array"
    assert env.render() is None  # type: ignore[func-returns-value]


def test_large_batch_threads_match_one_thread() -> None:
    """Above the core's parallel threshold (64 envs) the threads really split the batch;
    the result is bitwise that of one thread."""
    runs = []
    for threads in (1, 2):
        env = gym.make_vec("uuv_gym/TrackResidual-v0", num_envs=70, num_threads=threads,
                           max_episode_steps=4)
        obs, _ = env.reset(seed=9)
        rec = [obs]
        rng = np.random.default_rng(0)
        for _ in range(6):
            obs, rew, term, trunc, _ = env.step(
                rng.uniform(-1, 1, size=(70, 3)).astype(np.float32)
            )
            rec += [obs, rew, term, trunc]
        env.close()
        runs.append(rec)
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)
