"""Regression tests of the binding's failure modes: crashes, wrong exception types,
uninterruptible calls and front-end gaps. Crash cases run in a subprocess, so a segfault
or an abort fails the test instead of killing pytest."""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np
import pytest

import uuv_gym
from uuv_gym import _core, envs, vector

ROOT = Path(__file__).resolve().parent.parent
IDS = list(envs.ENV_IDS)


def run_isolated(code: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    """Runs ``code`` in a fresh interpreter importing this checkout's uuv_gym."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


# -- crashes -------------------------------------------------------------------------


def test_self_referencing_gains_is_value_error_not_a_crash() -> None:
    p = run_isolated(
        """
        import uuv_gym
        d = {}
        d["k_u"] = d
        try:
            uuv_gym.simulate("paper-line", "smc", t_final=1.0, gains=d)
        except ValueError as e:
            assert "gains" in str(e), e
            print("OK")
        """
    )
    assert p.returncode == 0 and "OK" in p.stdout, p.stderr


def test_self_referencing_reset_option_is_value_error_not_a_crash() -> None:
    p = run_isolated(
        """
        import gymnasium as gym, uuv_gym
        d = {}
        d["k_u"] = d
        v = gym.make_vec("uuv_gym/TrackResidual-v0", num_envs=2)
        for opts in ({"path": d}, {"path": [d]}):
            try:
                v.reset(options=opts)
            except ValueError as e:
                assert "path" in str(e), e
            else:
                raise AssertionError("accepted a self-referencing option")
        try:
            gym.make("uuv_gym/TrackGains-v0", gains=d)
        except ValueError as e:
            assert "gains" in str(e), e
        print("OK")
        """
    )
    assert p.returncode == 0 and "OK" in p.stdout, p.stderr


def test_deeply_nested_env_kwargs_is_value_error() -> None:
    deep: Any = "line"
    for _ in range(10_000):
        deep = [deep]
    with pytest.raises(ValueError, match="nested"):
        envs.TrackResidualEnv(path=deep)
    with pytest.raises(ValueError, match="nested"):
        uuv_gym.simulate("paper-line", "smc", t_final=1.0, tau_limits=deep)


def test_huge_allocations_are_value_errors_not_aborts() -> None:
    p = run_isolated(
        """
        import gymnasium as gym, uuv_gym
        for call, name in [
            (lambda: uuv_gym.simulate("paper-line", "smc", dt=3000 / 9.9e9), "dt"),
            (lambda: uuv_gym.simulate("paper-line", "smc", t_final=1e9, dt=0.01), "t_final"),
            (lambda: gym.make_vec("uuv_gym/TrackResidual-v0", num_envs=10**7), "num_envs"),
            (lambda: gym.make_vec("uuv_gym/TrackResidual-v0", num_envs=10**12), "num_envs"),
        ]:
            try:
                call()
            except ValueError as e:
                assert name in str(e), e
            else:
                raise AssertionError(name)
        print("OK")
        """
    )
    assert p.returncode == 0 and "OK" in p.stdout, p.stderr


def test_huge_num_envs_is_value_error() -> None:
    for n in (2**64, 2**100):
        with pytest.raises(ValueError, match="num_envs"):
            gym.make_vec("uuv_gym/TrackResidual-v0", num_envs=n)
    with pytest.raises(ValueError, match="num_envs"):
        vector.TrackResidualVectorEnv(True)
    from uuv_gym.sb3 import make_vec_env

    with pytest.raises(ValueError, match="n_envs"):
        make_vec_env("uuv_gym/TrackResidual-v0", 2**64)


# -- exception types -----------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"gains": [1.0]}, "gains"),
        ({"tau_limits": 5.0}, "tau_limits"),
        ({"opsmc_weights": "abc"}, "opsmc_weights"),
        ({"initial_state": {1, 2, 3, 4, 5, 6, 7, 8}}, "initial_state"),
        ({"n_sub": 2**70}, "n_sub"),
        ({"n_sub": True}, "n_sub"),
        ({"dt": 10**400}, "dt"),
        ({"dt": True}, "dt"),
        ({"t_final": "long"}, "t_final"),
        ({"gains": {"k_u": True}}, "gains.k_u"),
        ({"perturbation": {"W": 10**400}}, "perturbation.W"),
    ],
)
def test_simulate_errors_name_the_argument(kwargs: dict[str, Any], name: str) -> None:
    with pytest.raises(ValueError) as e:
        uuv_gym.simulate("paper-line", "smc", **{"t_final": 1.0, **kwargs})
    assert name in str(e.value)
    assert len(str(e.value)) < 400


def test_messages_never_echo_megabytes() -> None:
    big = list(range(1_000_00))
    with pytest.raises(ValueError) as e:
        uuv_gym.simulate("paper-line", "smc", t_final=1.0, tau_limits=big)
    assert "tau_limits" in str(e.value) and len(str(e.value)) < 400


def test_internal_error_is_a_runtime_error() -> None:
    assert issubclass(_core.InternalError, RuntimeError)
    assert not issubclass(_core.InternalError, BaseException) or issubclass(
        _core.InternalError, Exception
    )


def test_corrupted_state_never_panics_into_python() -> None:
    env = envs.TrackResidualEnv(scenario="paper-line")
    env.reset(seed=0)
    data = bytearray(env._core.to_bytes())
    rng = np.random.default_rng(0)
    for trial in range(40):
        bad = bytearray(data)
        if trial % 4 == 0:
            bad = bad[: rng.integers(0, len(bad))]
        else:
            for j in rng.integers(0, len(bad), size=1 + trial % 7):
                bad[j] = (bad[j] + 1 + int(rng.integers(0, 255))) % 256
        # The state carries a version and a checksum: every corruption is rejected.
        with pytest.raises(ValueError, match="state"):
            _core.BatchCore.from_bytes(bytes(bad))
    assert _core.BatchCore.from_bytes(bytes(data)).num_envs == 1


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"path": {"polyline", "helix"}}, "path"),
        ({"speed_range": {3.0, 7.0}}, "speed_range"),
        ({"w_xe": True}, "w_xe"),
        ({"max_episode_steps": True}, "max_episode_steps"),
        ({"n_sub": 10**6}, "n_sub"),
        ({"max_episode_steps": 2**64}, "max_episode_steps"),
        ({"residual_scale": np.array([1.0, 2.0, 3.0])}, None),
        ({"speed_range": np.array([3.0, 5.0])}, None),
    ],
)
def test_env_kwargs_sets_bools_and_numpy(kwargs: dict[str, Any], name: Any) -> None:
    if name is None:  # NumPy arrays are accepted as sequences
        envs.TrackResidualEnv(**kwargs).reset(seed=0)
        return
    with pytest.raises(ValueError) as e:
        envs.TrackResidualEnv(**kwargs)
    assert name in str(e.value) and len(str(e.value)) < 3000


def test_reset_options_reject_sets_bools_and_strings_for_masks() -> None:
    env = vector.TrackResidualVectorEnv(3)
    env.reset(seed=0)
    for opts, name in [
        ({"initial_state": {1.0, 2.0}}, "initial_state"),
        ({"perturbation": True}, "perturbation"),
        ({"reset_mask": "all"}, "reset_mask"),
        ({"reset_mask": [1, 0, 1]}, "reset_mask"),
        ({"reset_mask": np.array([True, False])}, "reset_mask"),
        ({"path": {"type": "helix", "radius": 500, "omega": True}}, "path.omega"),
    ]:
        with pytest.raises(ValueError) as e:
            env.reset(options=opts)
        assert name in str(e.value), (opts, str(e.value))


# -- interruptibility ----------------------------------------------------------------


def assert_interruptible(call: Callable[[], Any], delay: float = 0.3) -> None:
    """Sends SIGINT to the main thread ``delay`` s into ``call`` and checks that
    ``KeyboardInterrupt`` arrives within 0.5 s of it."""
    assert threading.current_thread() is threading.main_thread()
    main = threading.main_thread().ident
    assert main is not None
    sent: list[float] = []

    def fire() -> None:
        sent.append(time.perf_counter())
        signal.pthread_kill(main, signal.SIGINT)

    timer = threading.Timer(delay, fire)
    returned = False
    start = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            call()
            returned = True
            time.sleep(5)  # let the signal arrive, then fail below
    finally:
        timer.cancel()
    end = time.perf_counter()
    assert sent and not returned, "the call ended before the signal"
    assert end - sent[0] < 0.5, f"KeyboardInterrupt {end - sent[0]:.3f} s after SIGINT"
    assert end - start > delay * 0.9


def test_ctrl_c_stops_long_simulate() -> None:
    assert_interruptible(
        lambda: uuv_gym.simulate("paper-line", "opsmc_do", t_final=3000.0, n_sub=1000)
    )


def test_ctrl_c_stops_simulate_with_many_samples() -> None:
    assert_interruptible(
        lambda: _core.simulate("paper-line", "opsmc_do", t_final=1e6, record=False)
    )


def test_ctrl_c_during_the_first_call_is_a_keyboard_interrupt() -> None:
    # The first call of a fresh interpreter returns NumPy arrays. A Ctrl-C that comes
    # while it runs (the short, inline path) is pending when it returns; had NumPy's C
    # API been loaded only then, its Python code would raise KeyboardInterrupt inside
    # rust-numpy, which panics (PanicException, exit code 1, where a CLI needs 130).
    res = run_isolated("""
        import signal, threading, time
        from uuv_gym import _core
        main = threading.main_thread().ident
        threading.Timer(0.005, lambda: signal.pthread_kill(main, signal.SIGINT)).start()
        try:
            _core.simulate("paper-line", "opsmc_do", t_final=3000.0, record=True)
            time.sleep(5)
            print("returned")
        except KeyboardInterrupt:
            print("KeyboardInterrupt")
        except BaseException as e:
            print(type(e).__name__)
    """)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["KeyboardInterrupt"], res.stdout + res.stderr


def test_ctrl_c_stops_single_env_step_and_requires_reset() -> None:
    env = envs.TrackResidualEnv(decision_period=1000.0, n_sub=1000, scenario="paper-line")
    env.reset(seed=0)
    zero = np.zeros(3, np.float32)
    assert_interruptible(lambda: env.step(zero))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(zero)
    with pytest.raises(RuntimeError, match="reset"):
        pickle.dumps(env)
    env.reset(seed=0)
    assert not env._core.interrupted
    pickle.loads(pickle.dumps(env))


def test_ctrl_c_stops_vector_step() -> None:
    env = vector.TrackResidualVectorEnv(
        4, num_threads=2, decision_period=1000.0, n_sub=200, scenario="paper-line"
    )
    env.reset(seed=0)
    assert_interruptible(lambda: env.step(np.zeros((4, 3), np.float32)))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((4, 3), np.float32))
    with pytest.raises(RuntimeError, match="reset"):
        env.reset(options={"reset_mask": np.array([True, False, False, False])})
    env.reset(seed=1)


def test_single_env_step_releases_the_gil() -> None:
    # 1.9e5 RK4 steps: just below the worker-thread threshold (2e5), so the inline path
    # is tested, and as long a step as that path allows.
    env = envs.TrackResidualEnv(decision_period=1000.0, n_sub=19, scenario="paper-line")
    env.reset(seed=0)
    ticks = []
    stop = threading.Event()

    def count() -> None:
        while not stop.is_set():
            ticks.append(1)
            time.sleep(0.001)

    t = threading.Thread(target=count)
    t.start()
    time.sleep(0.01)
    before = len(ticks)
    start = time.perf_counter()
    env.step(np.zeros(3, np.float32))
    took = time.perf_counter() - start
    after = len(ticks)
    stop.set()
    t.join()
    # The step must last several of the counter's 1-ms ticks for the count to say
    # anything; the first assert checks that this step did.
    assert took > 0.008, took
    assert after - before >= 3, (after - before, took)


# -- front ends ----------------------------------------------------------------------


def test_stepping_after_close_raises_in_every_front_end() -> None:
    from uuv_gym.sb3 import make_vec_env

    single = gym.make(IDS[0])
    single.reset(seed=0)
    single.close()
    with pytest.raises(RuntimeError, match="closed"):
        single.step(np.zeros(3, np.float32))
    with pytest.raises(RuntimeError, match="closed"):
        single.reset()
    vec = gym.make_vec(IDS[1], num_envs=2)
    vec.reset(seed=0)
    vec.close()
    with pytest.raises(RuntimeError, match="closed"):
        vec.step(np.zeros((2, 9), np.float32))
    sb = make_vec_env(IDS[2], 2)
    sb.reset()
    sb.close()
    with pytest.raises(RuntimeError, match="closed"):
        sb.step(np.zeros((2, 3), np.float32))
    with pytest.raises(RuntimeError, match="closed"):
        sb.reset()


def test_sb3_failed_options_are_not_kept() -> None:
    from uuv_gym.sb3 import make_vec_env

    env = make_vec_env(IDS[0], 2, seed=0)
    env.set_options({"path": "no-such-family"})
    with pytest.raises(ValueError, match="path"):
        env.reset()
    obs = env.reset()  # the bad options were dropped
    assert obs.shape == (2, env.observation_space.shape[0])  # type: ignore[index]


@pytest.mark.parametrize("env_id", IDS)
def test_metrics_at_time_limit_truncation(env_id: str) -> None:
    env = gym.make(env_id, max_episode_steps=3)
    env.reset(seed=0)
    act = np.zeros(env.action_space.shape, np.float32)  # type: ignore[arg-type]
    for _ in range(3):
        _, _, terminated, truncated, info = env.step(act)
    assert truncated or terminated
    assert set(info["metrics"]) == set(uuv_gym.METRIC_KEYS)
    assert all(np.isfinite(v) for v in info["metrics"].values())


def test_render_data_recorded_only_when_drawn() -> None:
    env = envs.TrackResidualEnv(render_mode="rgb_array", scenario="paper-line")
    env.reset(seed=0)
    zero = np.zeros(3, np.float32)
    for _ in range(5):
        env.step(zero)
    assert env._canvas is not None and len(env._canvas._t) == 1
    frame = env.render()
    assert frame is not None and frame.ndim == 3
    assert len(env._canvas._t) == 6
    for _ in range(2):
        env.step(zero)
    clone = pickle.loads(pickle.dumps(env))
    assert clone._canvas is not None and len(clone._canvas._t) == 8
    clone.step(zero)
    assert clone.render() is not None and len(clone._canvas._t) == 9


def test_rgb_array_step_costs_the_same_as_none() -> None:
    """No per-step render work: the core keeps the track, the canvas takes it on draw.
    (Interleaved repetitions, best of each, so that machine load cancels out.)"""
    zero = np.zeros(3, np.float32)
    made = {m: envs.TrackResidualEnv(render_mode=m, max_episode_steps=10**6)
            for m in (None, "rgb_array")}
    for env in made.values():
        env.reset(seed=0)
    best = {m: float("inf") for m in made}
    for _ in range(7):
        for m, env in made.items():
            start = time.perf_counter()
            for _ in range(1500):
                env.step(zero)
            best[m] = min(best[m], time.perf_counter() - start)
    assert best["rgb_array"] < 1.25 * best[None], best


# -- exports of the core -------------------------------------------------------------


def test_exports_describe_the_core() -> None:
    d = _core.defaults()
    assert d["paper_duration"] == _core.PAPER_DURATION
    assert sys.modules["uuv_gym.simulate"].PAPER_DURATION == _core.PAPER_DURATION
    assert set(d["simulate"]) == set(_core.keys()["simulate_args"])
    assert set(d["env"]) == set(_core.keys()["env_args"])
    for mode, cls in (("residual", envs.TrackResidualEnv), ("gains", envs.TrackGainsEnv),
                      ("direct", envs.TrackDirectEnv)):
        layout = _core.observation_layout(mode)
        env = cls()
        low, high = env.observation_space.low, env.observation_space.high  # type: ignore[attr-defined]
        assert [e["index"] for e in layout] == list(range(len(layout)))
        assert np.array_equal(low, [e["low"] for e in layout])
        assert np.array_equal(high, [e["high"] for e in layout])
    assert tuple(_core.keys()["metrics"]) == uuv_gym.METRIC_KEYS
    assert _core.limits()["max_envs"] >= 1024
    assert all({"field", "min", "max", "unit", "note"} <= set(r) for r in _core.ranges())
    with pytest.raises(ValueError, match="mode"):
        _core.observation_layout("nope")


def test_parse_suite_resolves_and_names_field_paths() -> None:
    suite: dict[str, Any] = {
        "name": "x",
        "description": "d",
        "group": [{"name": "g", "episodes": 2, "seed": 0, "duration": 100.0, "env": {}}],
    }
    out = _core.parse_suite(suite)
    assert out["group"][0]["env"]["perturbation"] == _core.defaults()["env"]["perturbation"]
    for env, path in [({"perturbation": True}, "group[0].env.perturbation"),
                      ({"perturbation": 5.0}, "group[0].env.perturbation"),
                      ({"baseline": "smc"}, "group[0].env")]:
        bad = {**suite, "group": [{**suite["group"][0], "env": env}]}
        with pytest.raises(ValueError, match=path.replace("[", r"\[").replace("]", r"\]")):
            _core.parse_suite(bad)
    d: dict[str, Any] = {}
    d["x"] = d
    with pytest.raises(ValueError, match="itself"):
        _core.parse_suite({"name": "x", "group": [d]})


@pytest.mark.parametrize(
    "config,message",
    [
        ({"n_sub": "four"}, 'invalid n_sub: got "four"; allowed: an integer from 1 to 1000'),
        ({"n_sub": -3}, "invalid n_sub: got -3; allowed: an integer from 1 to 1000"),
        ({"max_episode_steps": 2**70},
         "invalid max_episode_steps: got 1180591620717411303424; allowed: an integer from 1 "
         "to 10000000"),
    ],
)
def test_type_mismatches_show_the_value_and_the_fields_range(
    config: dict[str, Any], message: str
) -> None:
    """Not "got a value of another type; allowed: TypeError: ...": the value (cut) and
    what the field's own range allows."""
    with pytest.raises(ValueError) as exc:
        _core.BatchCore("residual", 1, config, 0)
    assert str(exc.value) == message
    suite = {"name": "s", "group": [{"name": "g", "episodes": "x" * 200}]}
    with pytest.raises(ValueError) as exc:
        _core.parse_suite(suite)
    msg = str(exc.value)
    assert msg.startswith('invalid group[0].episodes: got "xxx') and len(msg) < 200, msg
    assert msg.endswith('..."; allowed: an integer from 1 to 1000000'), msg


# -- found by the post-merge audit ---------------------------------------------------


def test_blow_up_inside_a_period_reports_a_finite_final_state() -> None:
    """A run that blows up inside its RK4 steps reports the last in-envelope state."""
    import uuv_gym
    from uuv_gym import envs

    kw: dict[str, Any] = {"gains": {"k_s2": 40.0, "k_z": 90.0}, "dt": 0.5, "n_sub": 20}
    r = uuv_gym.simulate("paper-line", "opsmc_do", t_final=10.0, **kw)
    assert r.diverged and np.isfinite(r.final_state).all()
    e = envs.TrackResidualEnv(scenario="paper-line", **kw)
    e.reset(seed=0)
    _, reward, terminated, _, _ = e.step(np.zeros(3, np.float32))
    assert terminated and np.isfinite(reward)
    assert np.isfinite(e.core_state()["state"]).all()


def test_vector_env_takes_the_cores_autoreset_spelling() -> None:
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode

    for name, mode in (("next-step", AutoresetMode.NEXT_STEP), ("same-step", AutoresetMode.SAME_STEP)):
        v = gym.make_vec("uuv_gym/TrackResidual-v0", num_envs=2, autoreset_mode=name)
        assert v.unwrapped.autoreset_mode == mode  # type: ignore[attr-defined]
        v.close()


@pytest.mark.parametrize("blob", [b"abc", bytearray(b"abc"), memoryview(b"abc")])
def test_bytes_are_not_sequences_of_numbers(blob: Any) -> None:
    import uuv_gym

    with pytest.raises(ValueError, match=r"opsmc_weights.*not bytes"):
        uuv_gym.simulate("paper-line", "opsmc_do", t_final=1.0, opsmc_weights=blob)


def test_ctrl_c_stops_saving_and_loading_a_large_batch() -> None:
    """Saving (pickle) and loading a large batch stop within 0.5 s of Ctrl-C.

    Uninterrupted, each call takes 0.6-0.8 s here, so a call that only raised once it
    had returned would fail the 0.3-s bound.
    """
    b = _core.BatchCore("residual", 100_000, {}, 0)
    b.reset()
    data = b.to_bytes()
    for call in (b.to_bytes, lambda: _core.BatchCore.from_bytes(data)):
        main = threading.main_thread().ident
        assert main is not None
        timer = threading.Timer(0.05, signal.pthread_kill, (main, signal.SIGINT))
        timer.start()
        t0 = time.perf_counter()
        with pytest.raises(KeyboardInterrupt):
            call()
        assert time.perf_counter() - t0 < 0.05 + 0.3
        timer.join()
    # Saving does not change the batch: it still saves the same bytes.
    assert b.to_bytes() == data


@pytest.mark.parametrize("bad", [None, [], 1, 1 + 0j, range(3), "yes"])
def test_record_is_a_bool_not_a_truthy_value(bad: Any) -> None:
    with pytest.raises(ValueError, match=r"record.*a bool"):
        _core.simulate("paper-line", "smc", t_final=1.0, record=bad)


def test_record_takes_python_and_numpy_bools() -> None:
    for flag, n in ((True, 10), (False, 0), (np.True_, 10), (np.False_, 0)):
        r = _core.simulate("paper-line", "smc", t_final=1.0, record=flag)
        assert len(r["t"]) == n
