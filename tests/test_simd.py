"""SIMD dispatch levels (``UUV_GYM_SIMD``, ``_core.simd_info`` / ``set_simd``) and the
core's ``"park"`` autoreset mode.

Results must be bitwise identical at every level and thread count: the bench's
results.json (subprocesses with ``UUV_GYM_SIMD`` set), zero-action runs against
``uuv_gym.simulate`` (single env and a batch of 13, so that packs of 4 and 8 are
partial) and the direct mode's trajectories against the scalar level's.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Iterator

import gymnasium as gym
import numpy as np
import pytest

import uuv_gym
from uuv_gym import _core
from uuv_gym.commands.bench import suites
from uuv_gym.commands.bench.running import _run_chunk, zero_spec
from uuv_gym.commands.bench.suites import core_config

from test_envs import assert_bitwise  # the suite's one bitwise comparison

ROOT = Path(__file__).resolve().parents[1]
LEVELS = ("scalar", "avx2", "avx512")
AVAILABLE = list(_core.simd_info()["available"])
PAPER_DECISIONS = 3000
HOLD = 10
N_BATCH = 13  # not a multiple of 4 or 8: the last pack is partial

SUITE = """\
name = "simd"
description = "67 short episodes: two threads split them (>= 64), packs stay partial"

[[group]]
name = "mixed"
episodes = 67
seed = 3
duration = 60

[group.env]
path = ["helix", "sinusoid", "polyline"]
disturbance = ["gauss-markov", "steps"]
disturbance_scale = [0.5, 1.5]
perturbation = 0.1
tau_limits = [6e3, 6e3, 6e3]
"""


def level_param(level: str) -> Any:
    """A level as a parameter, skipped (with the reason) when this CPU lacks it."""
    return pytest.param(
        level,
        marks=pytest.mark.skipif(
            level not in AVAILABLE,
            reason=f"this CPU lacks the {level!r} level (available: {AVAILABLE})",
        ),
    )


@pytest.fixture()
def restore_level() -> Iterator[None]:
    """Puts back the level active before the test."""
    before = _core.simd_info()["active"]
    yield
    _core.set_simd(before)


def _env(level: str | None) -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("UUV_GYM_SIMD", None)
    if level is not None:
        env["UUV_GYM_SIMD"] = level
    return env


# -- the bench, byte for byte ------------------------------------------------------------

BENCH = """\
import sys
from uuv_gym import _core
from uuv_gym.commands.cli import main
print("active", _core.simd_info()["active"])
sys.exit(main(["bench", *sys.argv[1:]]))
"""


@pytest.fixture(scope="module")
def scalar_bench(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, bytes]:
    """The suite's results.json at the scalar level, one thread."""
    d = tmp_path_factory.mktemp("simd_bench")
    suite = d / "simd.toml"
    suite.write_text(SUITE)
    return suite, _bench_json(suite, d / "scalar-1", "scalar", 1)


def _bench_json(suite: Path, out: Path, level: str, threads: int) -> bytes:
    args = ["--suite", str(suite), "--policy", "zero", "--out", str(out), "--threads",
            str(threads), "--no-plots", "--no-progress", "--quiet"]
    p = subprocess.run([sys.executable, "-c", BENCH, *args], env=_env(level), cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    # The variable took effect in the child.
    assert f"active {level}" in p.stdout.splitlines(), p.stdout
    return (out / "results.json").read_bytes()


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("level", [level_param(v) for v in LEVELS])
def test_bench_results_identical_at_every_level(
    level: str, threads: int, scalar_bench: tuple[Path, bytes], tmp_path: Path
) -> None:
    """results.json of a suite (4 controller rows, 67 episodes) is byte-identical under
    UUV_GYM_SIMD=scalar|avx2|avx512 with 1 and 2 threads."""
    suite, reference = scalar_bench
    if (level, threads) == ("scalar", 1):
        data = reference
        # The reference itself is a real run of every row and episode.
        parsed = json.loads(reference)
        assert [r["controller"] for r in parsed["groups"][0]["runs"]] == [
            "smc", "smc_do", "opsmc_do", "zero"]
        assert len(parsed["groups"][0]["runs"][0]["episodes"]["seed"]) == 67
    else:
        data = _bench_json(suite, tmp_path / f"{level}-{threads}", level, threads)
    assert data == reference, f"results.json differs at {level}, {threads} thread(s)"


def test_park_keeps_the_bench_results(tmp_path: Path) -> None:
    """The bench's stepping loop gives the same episode results on a parked batch as on
    a next-step one (whose later episodes it ignores)."""
    path = tmp_path / "simd.toml"
    path.write_text(SUITE)
    group = suites.load_suite(str(path)).groups[0]
    spec = zero_spec()
    cfg = core_config(group, spec.config)
    n = 21
    runs = []
    for mode in ("next-step", "park"):
        core = _core.BatchCore(spec.mode, n, {**cfg, "autoreset_mode": mode}, group.seed)
        arrays = [np.zeros((n, 6)), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool),
                  np.zeros(n), np.zeros((n, 3)), np.zeros(n, dtype=np.int64),
                  np.zeros(n, dtype=np.int64)]
        calls = _run_chunk(core, group, spec, int(cfg["max_episode_steps"]), None, *arrays)
        runs.append((calls, arrays))
    (c0, a0), (c1, a1) = runs
    assert c0 == c1 == int(cfg["max_episode_steps"])
    for x, y in zip(a0, a1):
        assert x.tobytes() == y.tobytes()
    assert a0[3].min() > 0  # every episode ran


# -- set_simd, simd_info, the environment variable ---------------------------------------


def test_simd_info_fields() -> None:
    info = _core.simd_info()
    assert set(info) == {"active", "detected", "available", "lanes"}
    assert info["available"][0] == "scalar"
    assert info["available"] == [v for v in LEVELS if v in info["available"]]  # lowest first
    assert info["detected"] == info["available"][-1]
    assert info["active"] in info["available"]
    assert info["lanes"] == {"scalar": 1, "avx2": 4, "avx512": 8}[info["active"]]


@pytest.mark.usefixtures("restore_level")
def test_set_simd_round_trip() -> None:
    default = _core.simd_info()["active"]
    for level in AVAILABLE:
        _core.set_simd(level)
        info = _core.simd_info()
        assert info["active"] == level
        assert info["lanes"] == {"scalar": 1, "avx2": 4, "avx512": 8}[level]
    _core.set_simd(None)
    expected = os.environ.get("UUV_GYM_SIMD") or _core.simd_info()["detected"]
    assert _core.simd_info()["active"] == expected == default


@pytest.mark.usefixtures("restore_level")
@pytest.mark.parametrize("bad", ["avx9", "AVX2", "", " scalar", 2, b"scalar", ["scalar"]])
def test_set_simd_rejects_bad_levels(bad: Any) -> None:
    _core.set_simd("scalar")
    with pytest.raises(ValueError) as e:
        _core.set_simd(bad)
    msg = str(e.value)
    assert msg.startswith("invalid level: got "), msg
    assert repr(bad)[:20] in msg
    for v in LEVELS:
        assert f'"{v}"' in msg
    assert "None" in msg
    assert _core.simd_info()["active"] == "scalar"  # nothing changed


@pytest.mark.usefixtures("restore_level")
def test_set_simd_rejects_levels_this_cpu_lacks() -> None:
    missing = [v for v in LEVELS if v not in AVAILABLE]
    if not missing:
        pytest.skip("this CPU supports every level")
    _core.set_simd("scalar")
    for v in missing:
        with pytest.raises(ValueError, match=rf"invalid level: got '{v}'; allowed: .*this CPU "
                           "supports"):
            _core.set_simd(v)
    assert _core.simd_info()["active"] == "scalar"


@pytest.mark.parametrize("value, why", [("avx9", "scalar"), ("Scalar", "scalar")]
                         + [(v, "this CPU supports") for v in LEVELS if v not in AVAILABLE])
def test_import_refuses_a_bad_env_var(value: str, why: str) -> None:
    p = subprocess.run([sys.executable, "-c", "import uuv_gym"], env=_env(value), cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode != 0
    last = p.stderr.strip().splitlines()[-1]
    assert last.startswith("ValueError: invalid UUV_GYM_SIMD: got "), last
    assert f'"{value}"' in last and why in last, last


@pytest.mark.parametrize("level", AVAILABLE)
def test_import_follows_the_env_var(level: str) -> None:
    code = "from uuv_gym import _core; print(_core.simd_info()['active'])"
    p = subprocess.run([sys.executable, "-c", code], env=_env(level), cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == level


# -- zero actions equal simulate at every level ------------------------------------------


def _zero_single(env_id: str,
                 scenario: str) -> tuple[np.ndarray, list[dict[str, Any]], np.ndarray]:
    env: Any = gym.make(env_id, scenario=scenario)
    obs, _ = env.reset(seed=0)
    a = np.zeros(env.action_space.shape, dtype=np.float32)
    observations, infos = [obs], []
    for _ in range(PAPER_DECISIONS):
        obs, _, term, trunc, info = env.step(a)
        observations.append(obs)
        infos.append(info)
        if term or trunc:
            break
    state = env.unwrapped.core_state()["state"]
    env.close()
    return np.array(observations), infos, state


def _zero_batch(env_id: str, scenario: str) -> tuple[np.ndarray, list[dict[str, Any]], Any]:
    env: Any = gym.make_vec(env_id, num_envs=N_BATCH, vectorization_mode="vector_entry_point",
                            scenario=scenario, num_threads=2)
    obs, _ = env.reset(seed=0)
    a = np.zeros((N_BATCH, *env.single_action_space.shape), dtype=np.float32)
    observations, infos = [obs], []
    for _ in range(PAPER_DECISIONS):
        obs, _, term, trunc, info = env.step(a)
        observations.append(obs)
        infos.append(info)
        if term.any() or trunc.any():
            break
    states = np.array([env.env_state(i)["state"] for i in range(N_BATCH)])
    env.close()
    return np.array(observations), infos, states


@pytest.mark.usefixtures("restore_level")
@pytest.mark.parametrize("level", AVAILABLE)
@pytest.mark.parametrize("env_id, scenario", [("uuv_gym/TrackResidual-v0", "paper-line"),
                                              ("uuv_gym/TrackGains-v0", "paper-curve")])
def test_zero_action_equals_simulate_at_every_level(env_id: str, scenario: str,
                                                    level: str) -> None:
    """Residual and gains modes: a zero action is the baseline itself, bitwise
    simulate's run, in the single env and in every row of a batch of 13 (two threads)."""
    _core.set_simd(level)
    r = uuv_gym.simulate(scenario, "opsmc_do")
    what = f"{env_id} {scenario} at {level}"
    single_obs, single, final_state = _zero_single(env_id, scenario)
    assert len(single) == PAPER_DECISIONS and single[-1]["t"] == r.t_end
    assert_bitwise([i["ye"] for i in single[:-1]], r.ye[HOLD::HOLD], f"{what}: single y_e")
    assert_bitwise([i["t"] for i in single[:-1]], r.t[HOLD::HOLD], f"{what}: single t")
    assert single[-1]["metrics"] == r.metrics, what
    assert_bitwise(final_state, r.final_state, f"{what}: single final state")
    batch_obs, batch, states = _zero_batch(env_id, scenario)
    assert len(batch) == PAPER_DECISIONS
    ye = np.array([i["ye"] for i in batch[:-1]])  # (decisions, N)
    for k in range(N_BATCH):
        assert_bitwise(ye[:, k], r.ye[HOLD::HOLD], f"{what}: batch row {k} y_e")
        assert_bitwise(states[k], r.final_state, f"{what}: batch row {k} final state")
        assert_bitwise(batch_obs[:, k], single_obs, f"{what}: batch row {k} observations")
        last = batch[-1]["metrics"]
        assert {m: last[m][k] for m in r.metrics} == r.metrics, f"{what}: row {k}"


@pytest.mark.usefixtures("restore_level")
@pytest.mark.parametrize("scenario, controller", [("paper-line", "opsmc_do"),
                                                  ("paper-curve", "smc")])
def test_simulate_identical_at_every_level(scenario: str, controller: str) -> None:
    """simulate's loop, compiled for AVX2 at the avx2 and avx512 levels and portably at
    the scalar one, gives the same bits in every recorded array and metric."""
    _core.set_simd("scalar")
    reference = uuv_gym.simulate(scenario, controller)
    for level in AVAILABLE:
        _core.set_simd(level)
        r = uuv_gym.simulate(scenario, controller)
        for f in dataclasses.fields(r):
            got, want = getattr(r, f.name), getattr(reference, f.name)
            if isinstance(want, np.ndarray):
                assert_bitwise(got, want, f"{scenario} {controller} {f.name} at {level}")
            else:
                assert got == want, f"{scenario} {controller} {f.name} at {level}"


def _direct_run(seed: int) -> tuple[bytes, ...]:
    """A batch of 13 TrackDirect envs under random actions (some episodes end and
    autoreset), as bytes."""
    core = _core.BatchCore("direct", N_BATCH, {"max_episode_steps": 40}, seed, num_threads=2)
    rng = np.random.default_rng(seed)
    out = [core.reset(seeds=list(range(seed, seed + N_BATCH))).tobytes()]
    for _ in range(90):
        a = rng.uniform(-1, 1, size=(N_BATCH, core.act_dim)).astype(np.float32)
        obs, rew, term, trunc, info = core.step(a)
        out += [obs.tobytes(), rew.tobytes(), term.tobytes(), trunc.tobytes(),
                info["metrics"].tobytes(), info["was_reset"].tobytes()]
    out.append(core.to_bytes())
    return tuple(out)


@pytest.mark.usefixtures("restore_level")
def test_direct_mode_identical_at_every_level() -> None:
    """Direct mode has no simulate counterpart (a zero action is a zero input): random
    actions give the same bits at every level as at the scalar one."""
    _core.set_simd("scalar")
    reference = _direct_run(4)
    assert any(b"\x01" in x for x in reference[5::6])  # some episode autoreset
    for level in AVAILABLE:
        _core.set_simd(level)
        assert _direct_run(4) == reference, level


# -- park ----------------------------------------------------------------------------------


def _cores(n: int, steps: int) -> tuple[Any, Any]:
    cfg = {"max_episode_steps": steps}
    park = _core.BatchCore("residual", n, {**cfg, "autoreset_mode": "park"}, 9, num_threads=2)
    ref = _core.BatchCore("residual", n, cfg, 9, num_threads=2)
    return park, ref


def test_park_semantics() -> None:
    """An ended env is parked: not stepped, its final observation and sample repeated
    with zero reward and flags false, until a reset with a mask."""
    n, steps = N_BATCH, 4
    park, ref = _cores(n, steps)
    assert park.reset(seeds=list(range(n))).tobytes() == ref.reset(
        seeds=list(range(n))).tobytes()
    rng = np.random.default_rng(1)
    act = lambda: rng.uniform(-1, 1, size=(n, 3)).astype(np.float32)  # noqa: E731
    for _ in range(2):
        a = act()
        park.step(a)
        ref.step(a)
    # Stagger the episodes: the first six restart, so they end two steps later.
    early = np.arange(n) < 6
    assert park.reset(mask=early).tobytes() == ref.reset(mask=early).tobytes()
    ended_at = np.full(n, -1)
    final: dict[int, tuple[Any, ...]] = {}
    keys = ("t", "xe", "ye", "ze", "diverged", "saturated", "metrics")
    for j in range(6):
        a = act()
        steps_before = [park.env_state(i)["steps"] for i in range(n)]
        po, pr, pt, ptr, pi = park.step(a)
        ro, rr, rt, rtr, ri = ref.step(a)
        for i in range(n):
            if ended_at[i] < 0:
                # Not yet ended: exactly the next-step batch's row.
                assert not pi["parked"][i]
                assert po[i].tobytes() == ro[i].tobytes() and pr[i] == rr[i]
                assert (pt[i], ptr[i]) == (rt[i], rtr[i])
                assert all(np.array_equal(pi[k][i], ri[k][i]) for k in keys)
                if pi["ended"][i]:
                    assert ptr[i] and not pt[i]  # the time limit
                    ended_at[i] = j
                    final[i] = (po[i].copy(), *(np.copy(pi[k][i]) for k in keys))
            else:
                # Parked: nothing stepped, the final sample again.
                assert pi["parked"][i], (i, j)
                assert park.env_state(i)["steps"] == steps_before[i] == steps
                assert po[i].tobytes() == final[i][0].tobytes()
                assert pr[i] == 0.0 and not pt[i] and not ptr[i]
                assert not pi["ended"][i] and not pi["was_reset"][i]
                for k in ("reward_tracking", "reward_effort", "reward_action",
                          "reward_termination"):
                    assert pi[k][i] == 0.0
                for k, v in zip(keys, final[i][1:]):
                    assert np.array_equal(pi[k][i], v), (k, i)
                if ended_at[i] == j - 1:  # the next-step batch reset it instead
                    assert ri["was_reset"][i]
    assert list(ended_at) == [3] * 6 + [1] * (n - 6)
    # Parked envs ignore their actions: other actions, the same rows.
    o1 = park.step(act())[0]
    o2 = park.step(-act())[0]
    assert o1.tobytes() == o2.tobytes() == np.array([final[i][0] for i in range(n)]).tobytes()
    # A reset with a mask un-parks the selected envs only.
    late = ~early
    o = park.reset(mask=late)
    assert o[:6].tobytes() == np.array([final[i][0] for i in range(6)]).tobytes()
    _, _, _, _, info = park.step(np.zeros((n, 3), dtype=np.float32))
    assert not info["parked"][6:].any() and info["parked"][:6].all()
    assert (info["t"][6:] > 0).all()
    # The mode survives pickling.
    back = _core.BatchCore.from_bytes(park.to_bytes())
    assert back.step(np.zeros((n, 3), dtype=np.float32))[4]["parked"][:6].all()


def test_park_reset_draws_the_next_episode_like_autoreset() -> None:
    """A masked reset of a parked env draws the same next episode as the next-step
    autoreset of the same env."""
    n, steps = 5, 3
    park, ref = _cores(n, steps)
    park.reset(seeds=list(range(n)))
    ref.reset(seeds=list(range(n)))
    z = np.zeros((n, 3), dtype=np.float32)
    for _ in range(steps):
        park.step(z)
        ref.step(z)
    obs_ref, _, _, _, info = ref.step(z)  # the autoreset step
    assert info["was_reset"].all()
    assert park.reset(mask=np.ones(n, dtype=bool)).tobytes() == obs_ref.tobytes()
    assert park.step(z)[0].tobytes() == ref.step(z)[0].tobytes()


def test_park_is_a_named_autoreset_mode() -> None:
    with pytest.raises(ValueError, match=r"autoreset_mode.*park"):
        _core.BatchCore("residual", 2, {"autoreset_mode": "parked"}, 0)
    # The next-step and same-step rows never report parked envs.
    for mode in ("next-step", "same-step"):
        core = _core.BatchCore("residual", 3, {"autoreset_mode": mode,
                                              "max_episode_steps": 1}, 0)
        core.reset(seeds=[0, 1, 2])
        for _ in range(3):
            assert not core.step(np.zeros((3, 3), dtype=np.float32))[4]["parked"].any()


def test_park_splits_running_envs_across_threads_with_the_same_bits() -> None:
    """With some envs parked, a 2-thread park batch shares the running envs (not all
    envs) evenly between its threads; every row is still bitwise the 1-thread batch's."""
    n, steps = 150, 6  # above the core's threshold for using a second thread
    cfg = {"max_episode_steps": steps, "autoreset_mode": "park"}
    one = _core.BatchCore("residual", n, cfg, 3, num_threads=1)
    two = _core.BatchCore("residual", n, cfg, 3, num_threads=2)
    seeds = list(range(n))
    assert one.reset(seeds=seeds).tobytes() == two.reset(seeds=seeds).tobytes()
    rng = np.random.default_rng(7)
    mixed = 0
    # Stagger: after two steps, restart a clustered set (most in the first half), so
    # that later the running envs are not spread evenly over the index range.
    for j in range(3 * steps):
        if j == 2:
            late = np.zeros(n, dtype=bool)
            late[:60] = True
            late[140:] = True
            assert one.reset(mask=late).tobytes() == two.reset(mask=late).tobytes()
        a = rng.uniform(-1, 1, size=(n, 3)).astype(np.float32)
        r1, r2 = one.step(a), two.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            assert x.tobytes() == y.tobytes(), j
        assert set(r1[4]) == set(r2[4])
        for k in r1[4]:
            assert np.asarray(r1[4][k]).tobytes() == np.asarray(r2[4][k]).tobytes(), (k, j)
        parked = r1[4]["parked"]
        mixed += bool(parked.any() and not parked.all())
    assert mixed >= 2  # steps with both parked and running envs to share out
    for i in range(n):
        s1, s2 = one.env_state(i), two.env_state(i)
        assert repr(s1) == repr(s2), i
