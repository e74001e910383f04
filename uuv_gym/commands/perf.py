"""``uuv-gym perf``: the project's benchmark command.

Every figure is measured in this process, next to a baseline measured in the same run,
so that a ratio holds even when the machine's speed drifts. The SIMD dispatch level in
use (:func:`uuv_gym._core.simd_info`: ``UUV_GYM_SIMD`` or the detected one) is printed
first; every speed is then measured at each level this CPU supports, forced with
:func:`uuv_gym._core.set_simd` (the level in use is restored after), and the top-level
figures of ``--json`` are the dispatch level's (``levels`` holds them all). The
baseline is the straightforward NumPy implementation :mod:`uuv_gym._numpy_reference` of
the paper's loop, timed over 30 s of simulated time (1 s with ``--quick``) once at the
start and again on both sides of every figure: each ratio is taken against the mean of
the two NumPy timings next to its own figure (:func:`paired`), so a machine whose speed
changes between phases (a shared VM can swing by 2x within seconds) gives the same
ratios in a fast and in a slow phase. Targets (:data:`TARGETS`) are shown, never
asserted. Sections:

``sim``
    A 3000-s paper-line ``opsmc_do`` run of the Rust core (metrics only, and with every
    array recorded through :func:`uuv_gym.simulate`): wall time per run (median of
    ``--repeats`` rounds), simulated seconds per wall second, time per control step, and
    the NumPy loop's time per control step over the core's (the median of the rounds'
    ratios, each round timed between two NumPy runs, with the range over the rounds).
``env``
    The native vector env (TrackResidual, 1-s decisions) at N = 1, 16, 256, 4096 with 1
    and 2 threads (env steps per second; the headline is N = 256 with 2 threads);
    their ratio to the NumPy loop's cost of the same simulated time (10 control steps
    per decision: an estimate that counts the closed loop only, since the reference has
    no env). ``gym.make`` single env with 0.1-s decisions (steps per second, and per
    NumPy control step). Baselines measured once: ``gymnasium.vector.SyncVectorEnv`` of
    the same single env at N = 256, and memory per env of a batch of 100 000 (resident
    set growth).

``--soak STEPS`` (instead of the sections)
    STEPS random-action env steps, split evenly over the three ids and both autoreset
    modes of the native vector env (``gymnasium.make_vec(id, num_envs=--soak-envs,
    autoreset_mode=...)``). Counts non-finite values (observations, rewards, every float
    of ``infos``, nested ones such as the metrics included; only entries whose ``_key``
    mask is set) and observations outside ``single_observation_space``; reports the
    resident set (``VmRSS`` of /proc/self/status) at the start and the end. Ctrl-C stops
    it (exit 130). Not part of CI (a tiny smoke run is).

Nothing here is asserted by tests; the numbers are for the README and the performance
notes (``baselines/results/``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import time
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from uuv_gym.commands.report import UserError, atomic_write, progress_bar

__all__ = [
    "SOAK_IDS",
    "TARGETS",
    "add_arguments",
    "at_levels",
    "bench_baselines",
    "bench_env",
    "bench_sim",
    "cpu_name",
    "format_soak",
    "numpy_reference",
    "paired",
    "run",
    "soak",
    "time_numpy_step",
]

#: The env ids of the soak.
SOAK_IDS: tuple[str, ...] = (
    "uuv_gym/TrackResidual-v0",
    "uuv_gym/TrackGains-v0",
    "uuv_gym/TrackDirect-v0",
)
#: Largest ``--soak`` (10^12 env steps: days of CPU time).
MAX_SOAK_STEPS = 10**12


def cpu_name() -> str:
    """The processor's model name (from /proc/cpuinfo where available)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _rss_bytes() -> int:
    try:
        with open("/proc/self/status", encoding="utf-8") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


#: Targets shown next to the figures (never asserted): native vector env steps/s at
#: N = 256 with 2 threads and 1-s decisions, the 3000-s metrics-only run and the recorded
#: ``simulate()`` over the NumPy loop, and resident bytes per env of a large batch.
TARGETS: dict[str, float] = {
    "vector_256_2threads": 700e3,
    "sim_speedup": 200.0,
    "recorded_speedup": 150.0,
    "bytes_per_env": 2000.0,
}


def numpy_reference(ref_seconds: float = 30.0, repeats: int = 3) -> dict[str, float]:
    """Time the NumPy reference loop (:mod:`uuv_gym._numpy_reference`) of the paper-line
    ``opsmc_do`` run, the baseline of every ratio.

    Parameters
    ----------
    ref_seconds : float
        Simulated seconds per timed run (the cost is extrapolated per control step).
    repeats : int
        Timed runs (the median is used).

    Returns
    -------
    dict
        ``numpy_us_per_step`` (one control step of 0.1 s, two RK4 sub-steps) and
        ``numpy_s_per_run`` (the 3000-s run, extrapolated).
    """
    from uuv_gym import _core

    steps = int(round(_core.PAPER_DURATION / 0.1))
    us = statistics.median(time_numpy_step(ref_seconds) for _ in range(repeats))
    return {"numpy_us_per_step": us, "numpy_s_per_run": us * 1e-6 * steps}


def time_numpy_step(ref_seconds: float = 30.0) -> float:
    """One timed run of the NumPy reference loop of the paper-line ``opsmc_do`` run over
    ``ref_seconds`` of simulated time: its cost per control step [us]."""
    from uuv_gym._numpy_reference import simulate_reference

    n_ref = int(round(ref_seconds / 0.1))
    t0 = time.perf_counter()
    simulate_reference("paper-line", "opsmc_do", t_final=ref_seconds)
    return (time.perf_counter() - t0) / n_ref * 1e6


def paired(figures: list[Callable[[], Any]],
           clock: Callable[[], float]) -> list[tuple[Any, float]]:
    """Measure each figure between two timings of the baseline.

    ``clock()`` runs before the first figure and after every figure (so a timing between
    two figures serves both), and each figure is returned with the mean of the two
    timings on either side of it: the baseline's speed at the moment the figure was
    measured, whatever the machine did between figures.

    Parameters
    ----------
    figures : list of callable
        The measurements, in order.
    clock : callable
        Times the baseline once (e.g. :func:`time_numpy_step`).

    Returns
    -------
    list of (value, float)
        Each figure's value and the mean baseline timing around it.
    """
    marks = [clock()]
    out: list[tuple[Any, float]] = []
    for fig in figures:
        value = fig()
        marks.append(clock())
        out.append((value, 0.5 * (marks[-2] + marks[-1])))
    return out


def _with_baseline(figures: list[Callable[[], Any]], numpy_us_per_step: float | None,
                   ref_seconds: float | None) -> list[tuple[Any, float]]:
    """Each figure with the NumPy cost per control step [us] its ratio uses: the fixed
    ``numpy_us_per_step`` when given, else the NumPy timings around it over
    ``ref_seconds`` (:func:`paired`), else NaN (no ratio)."""
    if numpy_us_per_step is not None:
        return [(fig(), numpy_us_per_step) for fig in figures]
    if ref_seconds is not None:
        ref_s = ref_seconds
        return paired(figures, lambda: time_numpy_step(ref_s))
    return [(fig(), math.nan) for fig in figures]


def bench_sim(repeats: int = 11, ref_seconds: float = 30.0,
              numpy_us_per_step: float | None = None) -> dict[str, Any]:
    """Benchmark the closed loop of ``simulate`` (single thread, at the active SIMD
    level).

    Parameters
    ----------
    repeats : int
        Runs per figure (the median is reported).
    ref_seconds : float
        Simulated seconds for the NumPy baseline (extrapolated per control step).
    numpy_us_per_step : float, optional
        A fixed NumPy cost per control step [us] for every ratio (measured earlier, e.g.
        by :func:`numpy_reference`). When None (the default), each round -- one
        metrics-only run and one recorded run -- is timed between two NumPy runs of
        ``ref_seconds`` (:func:`paired`) and the ratios are per round.

    Returns
    -------
    dict
        ``ms_per_run`` (metrics only), ``ms_per_run_recorded``, ``ns_per_step``,
        ``sim_s_per_wall_s`` (medians over the rounds), ``numpy_us_per_step`` (median
        of the NumPy timings used) and ``numpy_us_per_step_range`` ([min, max]),
        ``numpy_s_per_run`` (extrapolated), ``speedup``
        (NumPy time per step / core time per step, metrics only: the median of the
        rounds' ratios), ``speedup_recorded`` (the same for ``simulate()`` recording
        every array), ``speedup_range`` and ``speedup_recorded_range`` ([min, max] over
        the rounds) and ``paired`` (whether the ratios are per round).
    """
    from uuv_gym import _core, simulate

    # A paper run: PAPER_DURATION at the default dt of 0.1 s.
    steps = int(round(_core.PAPER_DURATION / 0.1))
    _core.simulate("paper-line", "opsmc_do", record=False)  # warm-up

    def round_() -> tuple[float, float]:
        t0 = time.perf_counter()
        _core.simulate("paper-line", "opsmc_do", record=False)
        t1 = time.perf_counter()
        simulate("paper-line", "opsmc_do")
        return t1 - t0, time.perf_counter() - t1

    rounds = _with_baseline([round_] * repeats, numpy_us_per_step, ref_seconds)
    t_run = statistics.median(r[0] for r, _ in rounds)
    t_rec = statistics.median(r[1] for r, _ in rounds)
    all_us = [us for _, us in rounds]
    ref_us = statistics.median(all_us)
    ratios = [us * 1e-6 / (r[0] / steps) for r, us in rounds]
    ratios_rec = [us * 1e-6 / (r[1] / steps) for r, us in rounds]
    return {
        "ms_per_run": t_run * 1e3,
        "ms_per_run_recorded": t_rec * 1e3,
        "ns_per_step": t_run / steps * 1e9,
        "sim_s_per_wall_s": _core.PAPER_DURATION / t_run,
        "numpy_us_per_step": ref_us,
        "numpy_us_per_step_range": [min(all_us), max(all_us)],
        "numpy_s_per_run": ref_us * 1e-6 * steps,
        "speedup": statistics.median(ratios),
        "speedup_recorded": statistics.median(ratios_rec),
        "speedup_range": [min(ratios), max(ratios)],
        "speedup_recorded_range": [min(ratios_rec), max(ratios_rec)],
        "paired": numpy_us_per_step is None,
    }


def at_levels(levels: list[str], fn: Callable[[], Any]) -> dict[str, Any]:
    """``fn()`` at each forced SIMD level (:func:`uuv_gym._core.set_simd`), restoring
    the level that was active before, even on an error.

    Parameters
    ----------
    levels : list of str
        Levels this CPU supports (``simd_info()["available"]``).
    fn : callable
        The measurement.

    Returns
    -------
    dict
        ``{level: fn()}``.
    """
    from uuv_gym import _core

    before = _core.simd_info()["active"]
    out: dict[str, Any] = {}
    try:
        for level in levels:
            _core.set_simd(level)
            out[level] = fn()
    finally:
        _core.set_simd(before)
    return out


def _steps_per_s(step: Callable[[NDArray[np.float32]], Any], n: int, seconds: float) -> float:
    """Env steps per second of ``step`` (one call steps ``n`` envs) over at least
    ``seconds``, with small random residual actions, after one warm-up call."""
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.1, 0.1, size=(8, n, 3)).astype(np.float32)
    step(actions[0])
    steps, t0 = 0, time.perf_counter()
    while True:
        step(actions[steps % 8])
        steps += 1
        el = time.perf_counter() - t0
        if el >= seconds and steps >= 3:
            return steps * n / el


def _vector_steps_per_s(n: int, threads: int, seconds: float) -> float:
    from uuv_gym._core import BatchCore

    core = BatchCore("residual", n, {}, 0, num_threads=threads)
    core.reset(seeds=list(range(n)))
    return _steps_per_s(core.step, n, seconds)


def _python_vector_steps_per_s(make: Callable[[], Any], n: int, seconds: float) -> float:
    env = make()
    env.reset(seed=0)
    rate = _steps_per_s(env.step, n, seconds)
    env.close()
    return rate


def bench_env(seconds: float = 1.0, sizes: tuple[int, ...] = (1, 16, 256, 4096),
              numpy_us_per_step: float | None = None,
              ref_seconds: float | None = None) -> dict[str, Any]:
    """Benchmark the environments (at the active SIMD level).

    Parameters
    ----------
    seconds : float
        Minimum timing window per figure.
    sizes : tuple of int
        Batch sizes of the native vector env.
    numpy_us_per_step : float, optional
        A fixed NumPy cost per control step [us] (:func:`numpy_reference`) for every
        ratio to the NumPy closed loop of the same simulated time (an estimate: the
        reference has no env, so its cost counts the closed loop only, not the scenario
        draw, reward or observation).
    ref_seconds : float, optional
        When given (and ``numpy_us_per_step`` is not), the NumPy loop is timed over this
        many simulated seconds before the first figure and after each one
        (:func:`paired`), and each ratio uses the NumPy timings next to its figure.
        With neither, no ratios.

    Returns
    -------
    dict
        ``native`` {threads: {N: steps/s}}, ``single_0p1`` (gym.make steps/s with 0.1-s
        decisions); with a NumPy baseline: ``numpy_us_per_step`` (median) and
        ``numpy_us_per_step_range``, ``numpy_us_per_step_at`` {threads: {N: us}},
        ``numpy_env_steps_per_s`` (1-s decisions, ``numpy_control_steps_per_decision``
        control steps each), ``numpy_single_steps_per_s`` (0.1-s decisions),
        ``ratio_numpy`` {threads: {N: ratio}}, ``single_ratio_numpy`` and ``paired``.
    """
    import gymnasium as gym

    import uuv_gym  # noqa: F401  (registers the ids)
    from uuv_gym._core import BatchCore

    def single() -> float:
        env = gym.make("uuv_gym/TrackResidual-v0", decision_period=0.1)
        env.reset(seed=0)
        a = np.zeros(3, dtype=np.float32)
        steps, t0 = 0, time.perf_counter()
        while True:
            _, _, term, trunc, _ = env.step(a)
            steps += 1
            if term or trunc:
                env.reset()
            el = time.perf_counter() - t0
            if el >= seconds and steps >= 100:
                break
        env.close()
        return steps / el

    keys = [(threads, n) for threads in (1, 2) for n in sizes]

    def vector(threads: int, n: int) -> Callable[[], float]:
        return lambda: _vector_steps_per_s(n, threads, seconds)

    figures = [vector(th, n) for th, n in keys]
    figures.append(single)
    measured = _with_baseline(figures, numpy_us_per_step, ref_seconds)
    native: dict[int, dict[int, float]] = {1: {}, 2: {}}
    numpy_at: dict[int, dict[int, float]] = {1: {}, 2: {}}
    for (th, n), (rate, us) in zip(keys, measured):
        native[th][n] = rate
        numpy_at[th][n] = us
    single_rate, single_us = measured[-1]
    out: dict[str, Any] = {"native": native, "single_0p1": single_rate}
    if numpy_us_per_step is not None or ref_seconds is not None:
        # One decision of the benchmarked envs is decision_period / dt control steps of
        # the same loop (dt 0.1 s, two RK4 sub-steps, as the reference).
        probe = BatchCore("residual", 1, {}, 0)
        per_decision = round(probe.decision_period / probe.dt)
        all_us = [us for _, us in measured]
        ref_us = statistics.median(all_us)
        out["numpy_control_steps_per_decision"] = per_decision
        out["numpy_us_per_step"] = ref_us
        out["numpy_us_per_step_range"] = [min(all_us), max(all_us)]
        out["numpy_env_steps_per_s"] = 1.0 / (per_decision * ref_us * 1e-6)
        out["numpy_single_steps_per_s"] = 1.0 / (ref_us * 1e-6)
        out["numpy_us_per_step_at"] = numpy_at
        out["ratio_numpy"] = {
            th: {n: r * per_decision * numpy_at[th][n] * 1e-6 for n, r in row.items()}
            for th, row in native.items()
        }
        out["single_ratio_numpy"] = single_rate * single_us * 1e-6
        out["paired"] = numpy_us_per_step is None
    return out


def bench_baselines(seconds: float = 1.0, memory_envs: int = 100_000) -> dict[str, Any]:
    """The level-independent figures: ``gymnasium.vector.SyncVectorEnv`` of the single
    env at N = 256, and the memory per env of a large batch.

    Parameters
    ----------
    seconds : float
        Minimum timing window (at least 2 s are used).
    memory_envs : int
        Batch size for the memory figure (0 skips it).

    Returns
    -------
    dict
        ``sync_256`` (steps/s), ``bytes_per_env`` (resident-set growth per env; NaN
        when skipped) and ``memory_envs``.
    """
    import gymnasium as gym

    import uuv_gym  # noqa: F401  (registers the ids)
    from uuv_gym._core import BatchCore

    sync_n = 256
    sync = _python_vector_steps_per_s(
        lambda: gym.vector.SyncVectorEnv(
            [lambda: gym.make("uuv_gym/TrackResidual-v0") for _ in range(sync_n)]
        ),
        sync_n,
        max(seconds, 2.0),
    )
    bytes_per_env = float("nan")
    if memory_envs > 0:
        before = _rss_bytes()
        core = BatchCore("residual", memory_envs, {}, 0)
        after = _rss_bytes()
        bytes_per_env = (after - before) / memory_envs
        del core
    return {"sync_256": sync, "bytes_per_env": bytes_per_env, "memory_envs": memory_envs}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``uuv-gym perf``."""
    parser.add_argument(
        "--section",
        default="sim,env",
        help="comma-separated sections to run: sim, env (default: both)",
    )
    parser.add_argument("--repeats", type=int, default=11, help="runs per sim figure")
    parser.add_argument(
        "--seconds", type=float, default=1.0, help="timing window per env figure [s]"
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="tiny windows and sizes (a smoke run; the numbers are not meaningful)",
    )
    parser.add_argument("--json", "--out", dest="json", default=None, metavar="FILE",
                        help="also write the results to this JSON file")
    parser.add_argument("--soak", type=int, default=None, metavar="STEPS",
                        help="instead of the sections: STEPS random-action env steps over "
                        "the three ids and both autoreset modes, counting non-finite and "
                        "out-of-bounds values and reporting resident memory")
    parser.add_argument("--soak-envs", type=int, default=64, metavar="N",
                        help="envs per vector env of the soak (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the soak's envs and actions (default: %(default)s)")


def _count_info(info: Any, mask: Any = None) -> int:
    """Non-finite floats in a vector env's ``infos`` (entries whose ``_key`` mask is
    set; nested dicts are searched too)."""
    bad = 0
    if isinstance(info, dict):
        for k, v in info.items():
            if isinstance(k, str) and k.startswith("_"):
                continue
            bad += _count_info(v, info.get(f"_{k}"))
        return bad
    arr = np.asarray(info) if not isinstance(info, np.ndarray) else info
    if arr.dtype.kind not in "fc":
        if arr.dtype == object:
            return sum(_count_info(x) for x in arr.ravel() if x is not None)
        return 0
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.shape == arr.shape[: m.ndim]:
            arr = arr[m]
    return int((~np.isfinite(arr)).sum())


def soak(
    steps: int,
    num_envs: int = 64,
    seed: int = 0,
    ids: tuple[str, ...] = SOAK_IDS,
    progress: Any = None,
    episode_steps: int = 300,
) -> dict[str, Any]:
    """Random-action soak of the native vector envs.

    Parameters
    ----------
    steps : int
        Env steps in all, split evenly over ``ids`` x both autoreset modes (each part
        rounded up to whole vector steps).
    num_envs : int
        Envs per vector env.
    seed : int
        Seed of the envs' first reset and of the action spaces.
    ids : tuple of str
        Env ids.
    progress : text stream, optional
        Where to draw a tqdm bar (when tqdm is installed).
    episode_steps : int
        ``max_episode_steps`` of the envs (short episodes exercise the autoreset).

    Returns
    -------
    dict
        ``runs`` (per id and mode: ``steps``, ``episodes``, ``non_finite_obs``,
        ``out_of_bounds_obs``, ``non_finite_reward``, ``non_finite_info``, ``seconds``),
        the totals, and ``rss_start_bytes`` / ``rss_end_bytes``.
    """
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode

    import uuv_gym  # noqa: F401  (registers the ids)

    modes = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
    parts = len(ids) * len(modes)
    calls = max(1, -(-int(steps) // (parts * num_envs)))
    bar: Any = progress_bar(calls * parts * num_envs, progress, " steps")
    rss_start = _rss_bytes()
    runs: list[dict[str, Any]] = []
    try:
        for env_id in ids:
            for mode in modes:
                if bar is not None:
                    bar.set_description_str(f"{env_id.split('/')[-1]} {mode.name}",
                                            refresh=False)
                env = gym.make_vec(env_id, num_envs=num_envs,
                                   vectorization_mode="vector_entry_point",
                                   autoreset_mode=mode, max_episode_steps=episode_steps)
                try:
                    space = env.single_observation_space
                    low = np.asarray(getattr(space, "low"))
                    high = np.asarray(getattr(space, "high"))
                    env.action_space.seed(seed)
                    obs, info = env.reset(seed=seed)
                    r: dict[str, Any] = {"id": env_id, "autoreset_mode": mode.name,
                                         "steps": 0, "episodes": 0, "non_finite_obs": 0,
                                         "out_of_bounds_obs": 0, "non_finite_reward": 0,
                                         "non_finite_info": 0}
                    t0 = time.perf_counter()
                    for _ in range(calls):
                        r["non_finite_obs"] += int((~np.isfinite(obs)).sum())
                        r["out_of_bounds_obs"] += int(((obs < low) | (obs > high)).sum())
                        r["non_finite_info"] += _count_info(info)
                        obs, reward, term, trunc, info = env.step(env.action_space.sample())
                        r["non_finite_reward"] += int((~np.isfinite(reward)).sum())
                        r["episodes"] += int((term | trunc).sum())
                        r["steps"] += num_envs
                        if bar is not None:
                            bar.update(num_envs)
                    r["non_finite_obs"] += int((~np.isfinite(obs)).sum())
                    r["out_of_bounds_obs"] += int(((obs < low) | (obs > high)).sum())
                    r["non_finite_info"] += _count_info(info)
                    r["seconds"] = time.perf_counter() - t0
                finally:
                    env.close()
                runs.append(r)
    finally:
        if bar is not None:
            bar.close()
    keys = ("steps", "episodes", "non_finite_obs", "out_of_bounds_obs",
            "non_finite_reward", "non_finite_info")
    return {
        "steps_requested": int(steps),
        "num_envs": num_envs,
        "episode_steps": episode_steps,
        "seed": seed,
        "runs": runs,
        "total": {k: sum(int(r[k]) for r in runs) for k in keys},
        "rss_start_bytes": rss_start,
        "rss_end_bytes": _rss_bytes(),
    }


def format_soak(result: dict[str, Any]) -> str:
    """The soak's table (Markdown) and memory line."""
    from uuv_gym.commands.report import markdown_table

    head = ["id", "autoreset", "steps", "episodes", "non-finite obs", "obs out of bounds",
            "non-finite reward", "non-finite info", "steps/s"]
    rows = [[r["id"], r["autoreset_mode"], str(r["steps"]), str(r["episodes"]),
             str(r["non_finite_obs"]), str(r["out_of_bounds_obs"]),
             str(r["non_finite_reward"]), str(r["non_finite_info"]),
             f"{r['steps'] / max(r['seconds'], 1e-9):.0f}"] for r in result["runs"]]
    t = result["total"]
    rows.append(["all", "", str(t["steps"]), str(t["episodes"]), str(t["non_finite_obs"]),
                 str(t["out_of_bounds_obs"]), str(t["non_finite_reward"]),
                 str(t["non_finite_info"]), ""])
    mib = 1 << 20
    start, end = result["rss_start_bytes"], result["rss_end_bytes"]
    lines = markdown_table(head, rows) + [
        "",
        f"resident memory: {start / mib:.1f} MiB at the start, {end / mib:.1f} MiB at "
        f"the end ({(end - start) / mib:+.1f} MiB)",
    ]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run the benchmarks and print a report."""
    sections = {s.strip() for s in str(args.section).split(",") if s.strip()}
    unknown = sections - {"sim", "env"}
    if unknown:
        raise UserError(f"invalid --section: unknown {', '.join(sorted(unknown))}; "
                        "allowed: sim, env")
    if not 1 <= args.repeats <= 10_000:
        raise UserError(f"invalid --repeats: got {args.repeats}; allowed: 1 to 10000")
    if not (math.isfinite(args.seconds) and 0.0 < args.seconds <= 3600.0):
        raise UserError(f"invalid --seconds: got {args.seconds!r}; allowed: a number of "
                        "seconds in (0, 3600]")
    from uuv_gym import __version__

    if args.soak is not None:
        if not 1 <= args.soak <= MAX_SOAK_STEPS:
            raise UserError(f"invalid --soak: got {args.soak}; allowed: an integer from 1 "
                            f"to {MAX_SOAK_STEPS}")
        if not 1 <= args.soak_envs <= 4096:
            raise UserError(f"invalid --soak-envs: got {args.soak_envs}; allowed: an "
                            "integer from 1 to 4096")
        if not 0 <= args.seed < 2**63:
            raise UserError(f"invalid --seed: got {args.seed}; allowed: 0 <= seed < 2**63")
        import sys

        print(f"uuv-gym {__version__} perf --soak {args.soak}: {len(SOAK_IDS)} ids x 2 "
              f"autoreset modes, {args.soak_envs} envs each", file=sys.stderr)
        soaked = soak(args.soak, args.soak_envs, args.seed, progress=sys.stderr)
        result = {"version": __version__, "cpu": cpu_name(), "soak": soaked}
        print(format_soak(soaked))
        if args.json:
            atomic_write(args.json, json.dumps(result, indent=2) + "\n", option="--out")
        return 0

    from uuv_gym import _core

    simd = dict(_core.simd_info())
    simd["env_var"] = os.environ.get("UUV_GYM_SIMD") or None
    levels: list[str] = list(simd["available"])
    active = str(simd["active"])
    results: dict[str, Any] = {
        "version": __version__,
        "cpu": cpu_name(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "simd": simd,
        "targets": TARGETS,
    }
    print(f"uuv-gym {__version__} perf on {results['cpu']} ({results['cores']} cores)")
    env_var = simd["env_var"] or "unset"
    print(f"SIMD dispatch: {active} ({simd['lanes']} lanes; detected {simd['detected']}; "
          f"available {', '.join(levels)}; UUV_GYM_SIMD {env_var}); every level below is "
          "forced with set_simd, the top-level figures are the dispatch level's")
    ref_s = 1.0 if args.quick else 30.0
    ref = numpy_reference(ref_seconds=ref_s)
    results["numpy"] = ref
    us = ref["numpy_us_per_step"]
    print(f"NumPy reference loop (uuv_gym._numpy_reference): {us:.1f} us/control step at "
          f"the start, {ref['numpy_s_per_run']:.2f} s per 3000-s run (extrapolated); it is "
          f"timed again ({ref_s:g} simulated s) on both sides of every figure below, and "
          "each ratio uses the mean of the two timings next to its figure")
    numpy_seen: list[float] = [us]
    per_level: dict[str, dict[str, Any]] = {level: {} for level in levels}
    if "sim" in sections:
        repeats = 2 if args.quick else args.repeats
        sims = at_levels(levels, lambda: bench_sim(repeats, ref_seconds=ref_s))
        for level, r in sims.items():
            per_level[level]["sim"] = r
            numpy_seen.extend(r["numpy_us_per_step_range"])
        results["sim"] = sims[active]
        t_sim, t_rec = TARGETS["sim_speedup"], TARGETS["recorded_speedup"]
        print(f"\n3000-s paper-line opsmc_do run, single thread, {repeats} rounds (medians); "
              "x NumPy = the NumPy loop's time / the core's, median [range] of the rounds' "
              "ratios:")
        print(f"  {'level':<7} {'metrics only':>14} {'ns/step':>8} {'sim s/wall s':>13} "
              f"{'x NumPy':>16}   {'simulate() rec.':>16} {'x NumPy':>16}")
        for level, r in sims.items():
            lo, hi = r["speedup_range"]
            lo_r, hi_r = r["speedup_recorded_range"]
            print(f"  {level:<7} {r['ms_per_run']:11.2f} ms {r['ns_per_step']:8.0f} "
                  f"{r['sim_s_per_wall_s']:13.0f} {r['speedup']:5.0f}x [{lo:3.0f}-{hi:3.0f}]   "
                  f"{r['ms_per_run_recorded']:13.2f} ms "
                  f"{r['speedup_recorded']:5.0f}x [{lo_r:3.0f}-{hi_r:3.0f}]")
        print(f"  targets: metrics only >= {t_sim:.0f}x NumPy, simulate() recorded >= "
              f"{t_rec:.0f}x NumPy")
    if "env" in sections:
        seconds = 0.05 if args.quick else args.seconds
        sizes = (1, 16, 256) if args.quick else (1, 16, 256, 4096)
        envs = at_levels(levels, lambda: bench_env(
            seconds=seconds, sizes=sizes, ref_seconds=ref_s))
        base = bench_baselines(seconds=seconds, memory_envs=1000 if args.quick else 100_000)
        for level, e in envs.items():
            per_level[level]["env"] = e
            numpy_seen.extend(e["numpy_us_per_step_range"])
        e = {**envs[active]}
        for k in ("sync_256", "bytes_per_env", "memory_envs"):
            e[k] = base[k]
        e["ratio_256_2threads"] = e["native"][2].get(256, float("nan")) / base["sync_256"]
        results["env"] = e
        head = e["native"][2].get(256, float("nan"))
        t_vec = TARGETS["vector_256_2threads"]
        print(f"\nHeadline ({active}): native vector env, TrackResidual, N=256, 2 threads, "
              f"1-s decisions: {head:.0f} env steps/s (target >= {t_vec:.0f}), "
              f"{e['ratio_numpy'][2].get(256, float('nan')):.0f}x NumPy")
        print("\nNative vector env, TrackResidual, 1-s decisions: env steps/s, and x NumPy "
              f"(its loop's {e['numpy_control_steps_per_decision']} control steps per "
              "decision, closed loop only: no scenario draw, reward or observation; "
              f"{e['numpy_env_steps_per_s']:.0f} steps/s at the median NumPy timing; each "
              "ratio uses the timings next to its own figure):")
        print("  level   threads " + "".join(f"{'N=' + str(n):>12}" for n in sizes)
              + "   " + "".join(f"{'x N=' + str(n):>9}" for n in sizes))
        for level, el in envs.items():
            for th, row in el["native"].items():
                ratios = el["ratio_numpy"][th]
                print(f"  {level:<7} {th:7d} " + "".join(f"{row[n]:12.0f}" for n in sizes)
                      + "   " + "".join(f"{ratios[n]:9.1f}" for n in sizes))
        ratio = e["ratio_256_2threads"]
        tail = (f"; native N=256, 2 threads ({active}) is {ratio:.0f}x faster"
                if ratio == ratio else "")
        print(f"SyncVectorEnv of the single env, N=256: {e['sync_256']:.0f} steps/s{tail}")
        print("gym.make single env, 0.1-s decisions (x NumPy: one control step per "
              "decision):")
        for level, el in envs.items():
            print(f"  {level:<7} {el['single_0p1']:9.0f} steps/s "
                  f"{el['single_ratio_numpy']:6.1f}x NumPy")
        print(f"memory per env (batch of {e['memory_envs']}): {e['bytes_per_env']:.0f} bytes "
              f"(target <= {TARGETS['bytes_per_env']:.0f})")
    results["levels"] = per_level
    results["numpy_us_per_step_range"] = [min(numpy_seen), max(numpy_seen)]
    print(f"NumPy loop over this run: {min(numpy_seen):.1f}-{max(numpy_seen):.1f} us/control "
          "step (the machine's speed changed by this much; the paired ratios cancel it)")
    if args.json:
        atomic_write(args.json, json.dumps(results, indent=2, default=str) + "\n",
                     option="--json")
    return 0
