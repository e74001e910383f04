"""Property-based tests of the Python front ends (hypothesis, derandomised, bounded
example counts, about 30 s in all): over simulate kwargs, env kwargs, reset options,
actions and vector reset masks, any input either raises ``ValueError`` naming the
parameter or returns only finite values. No other exception type is allowed.

Durations are kept short (a run of a fuzzed configuration must not take minutes): the
strategies draw ``t_final``, ``decision_period``, ``n_sub`` and ``max_episode_steps``
from small ranges and fuzz every other argument freely.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import uuv_gym  # noqa: E402
from uuv_gym import _core, envs, vector  # noqa: E402

SETTINGS: dict[str, Any] = dict(
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

# -- value strategies ----------------------------------------------------------------

#: Floats a user (or an attacker) might pass: extremes, non-finite, tiny, negative.
nasty_floats = st.one_of(
    st.sampled_from(
        [0.0, -0.0, 1.0, -1.0, 0.5, 2.0, 1e-300, 1e308, -1e308, 1e200, 1e30, -1e30,
         math.inf, -math.inf, math.nan, 3000.0, 0.1, 5.0, 20.0]
    ),
    st.floats(allow_nan=True, allow_infinity=True, width=64),
)
nasty_ints = st.one_of(
    st.sampled_from([0, 1, 2, 3, -1, 2**31, 2**63, 2**64, -(2**63), 10**20, 10**400]),
    st.integers(min_value=-(10**6), max_value=10**6),
)
scalars = st.one_of(
    nasty_floats,
    nasty_ints,
    st.booleans(),
    st.none(),
    st.sampled_from(["", "paper", "mix", "helix", "line", "x" * 300, "random"]),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=9),
        st.lists(inner, max_size=4).map(tuple),
        st.frozensets(st.one_of(nasty_floats, nasty_ints), max_size=4),
        st.dictionaries(
            st.sampled_from(
                ["type", "speed", "radius", "omega", "scale", "amp", "k_u", "W",
                 "waypoints", "speeds", "phases", "terms", "Y_v", "pitch"]
            ),
            inner,
            max_size=4,
        ),
    ),
    max_leaves=12,
)


#: Values shaped like what an argument expects (a number, 2 or 3 numbers, 8 numbers),
#: with extreme contents, or anything at all.
typed_values = st.one_of(
    nasty_floats,
    st.lists(nasty_floats, min_size=2, max_size=3),
    st.lists(nasty_floats, min_size=8, max_size=8),
    values,
)


def check_value_error(e: ValueError, names: list[str]) -> None:
    """A ValueError names a field path and never echoes megabytes."""
    msg = str(e)
    assert len(msg) < 3000, msg[:200]
    assert any(n in msg for n in names), (msg, names)


def assert_finite(x: Any, what: str) -> None:
    if isinstance(x, dict):
        for k, v in x.items():
            assert_finite(v, f"{what}[{k!r}]")
    elif isinstance(x, (bool, np.bool_)):
        pass
    elif isinstance(x, (int, float, np.number, np.ndarray)):
        arr = np.asarray(x)
        if arr.dtype.kind in "fc":
            assert np.isfinite(arr).all(), what


# -- simulate ------------------------------------------------------------------------

SIM_FREE = [
    "guidance", "derivative", "observer_gains", "gains", "opsmc_weights", "tau_limits",
    "perturbation", "disturbance", "initial_state",
]


def sim_kwargs() -> st.SearchStrategy[dict[str, Any]]:
    gains = st.dictionaries(st.sampled_from(list(_core.GAIN_NAMES) + ["k_q"]), values,
                            max_size=3)
    pert = st.dictionaries(
        st.sampled_from(list(_core.COEFFICIENT_NAMES)[:6] + ["W", "I_z", "nope"]),
        values,
        max_size=3,
    )
    free = st.fixed_dictionaries(
        {},
        optional={
            "guidance": st.one_of(st.sampled_from(["ppg", "ppg-atan2"]), values),
            "derivative": st.one_of(st.sampled_from(["filter", "difference"]), values),
            "observer_gains": st.one_of(st.just("literal-gains"), values),
            "gains": st.one_of(gains, values),
            "opsmc_weights": st.one_of(st.lists(nasty_floats, min_size=3, max_size=3),
                                       values),
            "tau_limits": st.one_of(st.lists(nasty_floats, min_size=3, max_size=3),
                                    values),
            "perturbation": st.one_of(pert, values),
            "disturbance": st.one_of(st.sampled_from(["paper", "none"]), values),
            "initial_state": st.one_of(
                st.lists(nasty_floats, min_size=8, max_size=8), values
            ),
            "dt": st.one_of(st.sampled_from([0.05, 0.1, 0.2, 0.5]), scalars),
            "n_sub": st.one_of(st.integers(1, 8), st.sampled_from([0, -1, True, 2.0,
                                                                   2**70, None])),
        },
    )
    return free


@settings(max_examples=200, **SETTINGS)  # type: ignore[arg-type]
@given(
    scenario=st.sampled_from(["paper-line", "paper-curve"]),
    controller=st.sampled_from(["smc", "smc_do", "opsmc_do"]),
    t_final=st.one_of(st.floats(0.05, 40.0), st.sampled_from([0.0, -1.0, math.nan,
                                                               math.inf, True, "3"])),
    kwargs=sim_kwargs(),
)
def test_simulate_raises_value_error_or_returns_finite(
    scenario: str, controller: str, t_final: Any, kwargs: dict[str, Any]
) -> None:
    dt = kwargs.get("dt", 0.1)
    if isinstance(dt, (int, float)) and not isinstance(dt, bool) and 0 < dt < 0.05:
        kwargs["dt"] = 0.05  # keep runs short: at most 800 samples x 8 RK4 steps
    try:
        r = uuv_gym.simulate(scenario, controller, t_final=t_final, **kwargs)
    except ValueError as e:
        check_value_error(e, ["t_final", *kwargs])
        return
    for f in ("t", "state", "xe", "ye", "ze", "tau", "tau_nom", "f", "fhat", "p_d",
              "final_state"):
        assert_finite(getattr(r, f), f)
    assert_finite(r.metrics, "metrics")
    assert math.isfinite(r.t_end)


# -- env kwargs, reset options, actions ---------------------------------------------

ENV_FREE = [a for a in _core.ENV_ARGS if a not in ("decision_period", "n_sub", "dt",
                                                   "max_episode_steps")]


FLOAT_ARGS = [
    "gain_range", "perturbation", "max_along_offset", "max_cross_offset",
    "max_depth_offset", "max_heading_error", "w_xe", "w_ye", "w_ze", "w_effort",
    "w_action", "w_termination", "max_cross_track", "max_depth_error",
]
TRIPLE_ARGS = ["residual_scale", "tau_max", "tau_limits", "opsmc_weights"]
PAIR_ARGS = ["disturbance_scale", "speed_range"]
NAME_ARGS = {
    "scenario": ["random", "paper-line", "paper-curve"],
    "baseline": ["opsmc_do", "smc_do", "smc"],
    "guidance": ["ppg", "ppg-atan2"],
    "derivative": ["filter", "difference"],
    "observer_gains": ["default", "literal-gains"],
    "path": list(_core.PATH_FAMILIES) + ["mix"],
    "disturbance": list(_core.DISTURBANCE_FAMILIES) + ["mix"],
}
finite_extremes = st.one_of(
    st.sampled_from([1e308, 1e300, 1e200, 1e30, 1e6, 0.0, -0.0, 1e-300, -1.0, -1e308]),
    st.floats(allow_nan=False, allow_infinity=False),
)


def arg_value(name: str) -> st.SearchStrategy[Any]:
    """A value for env argument ``name``: mostly of the right shape with extreme
    contents, sometimes anything."""
    if name in FLOAT_ARGS:
        typed: st.SearchStrategy[Any] = finite_extremes
    elif name in TRIPLE_ARGS:
        typed = st.one_of(finite_extremes,
                          st.lists(finite_extremes, min_size=3, max_size=3))
    elif name in PAIR_ARGS:
        typed = st.lists(finite_extremes, min_size=2, max_size=2).map(sorted)
    elif name in NAME_ARGS:
        typed = st.one_of(st.sampled_from(NAME_ARGS[name]),
                          st.lists(st.sampled_from(NAME_ARGS[name]), max_size=3))
    elif name == "gains":
        typed = st.dictionaries(st.sampled_from(list(_core.GAIN_NAMES)),
                                finite_extremes, max_size=2)
    else:
        typed = values
    return mostly(typed, values)


def mostly(usual: st.SearchStrategy[Any], rare: st.SearchStrategy[Any]) -> Any:
    """``usual`` about 7 times in 8, else ``rare``."""
    return st.one_of(*([usual] * 7), rare)


def env_kwargs() -> st.SearchStrategy[dict[str, Any]]:
    keys = st.lists(st.sampled_from(ENV_FREE), min_size=1, max_size=2, unique=True)
    base = st.fixed_dictionaries(
        {"max_episode_steps": mostly(st.integers(1, 8), st.sampled_from([0, True]))},
        optional={
            "decision_period": mostly(st.sampled_from([0.1, 0.5, 1.0, 2.0]), scalars),
            "n_sub": mostly(st.integers(1, 6), st.sampled_from([0, True, 2**70])),
        },
    )
    return st.tuples(base, keys.flatmap(
        lambda ks: st.fixed_dictionaries({k: arg_value(k) for k in ks})
    )).map(lambda t: {**t[0], **t[1]})


def options() -> st.SearchStrategy[dict[str, Any]]:
    return st.dictionaries(st.sampled_from(list(_core.RESET_OPTIONS)), typed_values,
                           max_size=2)


def actions(dim: int) -> st.SearchStrategy[Any]:
    return st.one_of(
        st.lists(nasty_floats, min_size=dim, max_size=dim).map(
            lambda v: np.array(v, dtype=np.float64)
        ),
        st.lists(st.floats(-3, 3, width=32), min_size=dim, max_size=dim).map(
            lambda v: np.array(v, dtype=np.float32)
        ),
        st.sampled_from(
            [np.zeros(dim + 1, np.float32), np.zeros((1, dim), np.float32),
             np.array(["a"] * dim), [0.0] * dim, np.zeros(dim, np.int64)]
        ),
    )


def _is_shape_error(e: ValueError) -> bool:
    return "action" in str(e)


def check_step(out: tuple[Any, ...]) -> None:
    obs, reward, terminated, truncated, info = out
    assert np.isfinite(obs).all()
    assert math.isfinite(float(reward))
    assert isinstance(terminated, bool) and isinstance(truncated, bool)
    assert_finite(info, "info")


@settings(max_examples=300, **SETTINGS)  # type: ignore[arg-type]
@given(
    env_id=st.sampled_from(list(envs.ENV_IDS)),
    kwargs=env_kwargs(),
    opts=options(),
    data=st.data(),
)
def test_env_raises_value_error_or_returns_finite(
    env_id: str, kwargs: dict[str, Any], opts: dict[str, Any], data: Any
) -> None:
    cls = {"uuv_gym/TrackResidual-v0": envs.TrackResidualEnv,
           "uuv_gym/TrackGains-v0": envs.TrackGainsEnv,
           "uuv_gym/TrackDirect-v0": envs.TrackDirectEnv}[env_id]
    try:
        env = cls(**kwargs)
    except ValueError as e:
        check_value_error(e, [*kwargs, "argument"])
        return
    obs, info = env.reset(seed=0)
    assert np.isfinite(obs).all()
    assert_finite(info, "reset info")
    try:
        obs, info = env.reset(seed=1, options=opts)
    except ValueError as e:
        check_value_error(e, [*opts, "option"])
    assert np.isfinite(obs).all() and env.observation_space.contains(obs)
    dim = env.action_space.shape[0]  # type: ignore[index]
    for _ in range(4):
        a = data.draw(actions(dim))
        try:
            out = env.step(a)
        except ValueError as e:
            assert _is_shape_error(e), str(e)
            continue
        check_step(out)
        if out[2] or out[3]:
            env.reset()


# -- vector reset masks and actions -------------------------------------------------


@settings(max_examples=80, **SETTINGS)  # type: ignore[arg-type]
@given(
    mask=st.one_of(
        st.lists(st.booleans(), min_size=4, max_size=4).map(np.array),
        st.lists(st.booleans(), min_size=0, max_size=6).map(np.array),
        st.lists(st.integers(0, 1), min_size=4, max_size=4).map(np.array),
        st.sampled_from([None, [True] * 4, "all", np.ones((2, 2), bool)]),
    ),
    seed=st.one_of(st.none(), st.integers(0, 2**64 - 5), nasty_ints,
                   st.lists(st.one_of(st.none(), nasty_ints), min_size=4, max_size=4)),
    acts=st.lists(st.lists(nasty_floats, min_size=3, max_size=3), min_size=4,
                  max_size=4),
    autoreset=st.sampled_from(["NextStep", "SameStep"]),
)
def test_vector_masks_and_actions(mask: Any, seed: Any, acts: Any, autoreset: str) -> None:
    env = vector.TrackDirectVectorEnv(4, autoreset_mode=autoreset, max_episode_steps=3)
    env.reset(seed=0)
    try:
        obs, info = env.reset(seed=seed, options={"reset_mask": mask})
    except ValueError as e:
        check_value_error(e, ["reset_mask", "seed"])
        obs, info = env.reset(seed=0)
    assert np.isfinite(obs).all()
    for _ in range(4):
        try:
            out = env.step(np.array(acts, dtype=np.float64))
        except ValueError as e:
            assert "action" in str(e)
            out = env.step(np.zeros((4, 3), np.float32))
        o, r, te, tr, inf = out
        assert np.isfinite(o).all() and np.isfinite(r).all()
        for k, v in inf.items():
            if isinstance(v, np.ndarray) and v.dtype.kind == "f":
                assert np.isfinite(v).all(), k


# -- bench suites (the core's parse_suite) -------------------------------------------

SUITE_ENV_KEYS = list(
    _core.parse_suite(
        {"name": "x", "group": [{"name": "g", "episodes": 1, "seed": 0, "duration": 10.0}]}
    )["group"][0]["env"]
)


@settings(max_examples=150, **SETTINGS)  # type: ignore[arg-type]
@given(
    groups=st.lists(
        st.fixed_dictionaries(
            {"name": mostly(st.sampled_from(["a", "b", "c"]), values)},
            optional={
                "episodes": mostly(st.integers(1, 100), nasty_ints),
                "seed": mostly(st.integers(0, 10**6), nasty_ints),
                "duration": mostly(st.floats(1.0, 3000.0), nasty_floats),
                "env": st.dictionaries(
                    st.sampled_from(SUITE_ENV_KEYS + ["baseline", "wind"]),
                    typed_values,
                    max_size=2,
                ),
            },
        ),
        max_size=3,
    ),
    name=mostly(st.just("suite"), values),
)
def test_parse_suite_raises_value_error_or_resolves(groups: Any, name: Any) -> None:
    suite = {"name": name, "description": "fuzz", "group": groups}
    try:
        out = _core.parse_suite(suite)
    except ValueError as e:
        check_value_error(e, ["name", "group", "suite", "description"])
        return
    assert [g["name"] for g in out["group"]] == [g["name"] for g in groups]
    for g in out["group"]:
        assert set(g["env"]) == set(SUITE_ENV_KEYS)
        assert_finite(g["env"], "env")
        assert math.isfinite(g["duration"]) and g["episodes"] >= 1


@settings(max_examples=40, **SETTINGS)  # type: ignore[arg-type]
@given(
    runs=st.lists(
        st.tuples(
            st.sampled_from(["paper-line", "paper-curve"]),
            st.sampled_from(["smc", "smc_do", "opsmc_do"]),
            st.integers(min_value=1, max_value=2500),  # samples (0.1 s each)
            st.booleans(),  # keep the result
            st.booleans(),  # record
        ),
        min_size=1,
        max_size=8,
    )
)
def test_pooled_recordings_never_share_live_memory(runs: Any) -> None:
    """Any sequence of recorded and unrecorded runs of any lengths, some results kept and
    the others freed at once (their buffers back to the core's pool): every kept result
    still holds exactly its own values at the end, and equals a fresh run of the same
    configuration."""
    kept: list[tuple[tuple[str, str, float], dict[str, bytes]]] = []
    alive: list[Any] = []
    for scenario, controller, k, keep, record in runs:
        t_final = k * 0.1
        if not record:
            _core.simulate(scenario, controller, t_final=t_final, record=False)
            continue
        r = uuv_gym.simulate(scenario, controller, t_final=t_final)
        if keep:
            snap = {n: getattr(r, n).tobytes() for n in ("t", "state", "tau", "fhat")}
            kept.append(((scenario, controller, t_final), snap))
            alive.append(r)
        del r  # an unkept result's buffers go back to the pool here
    for ((scenario, controller, t_final), snap), r in zip(kept, alive):
        for name, data in snap.items():
            assert getattr(r, name).tobytes() == data, name
        fresh = uuv_gym.simulate(scenario, controller, t_final=t_final)
        assert fresh.state.tobytes() == snap["state"]
