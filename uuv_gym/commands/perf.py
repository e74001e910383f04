"""``uuv-gym perf``: the project's benchmark command.

Every figure is measured in this process, next to a baseline measured in the same run,
so that a ratio holds even when the machine's speed drifts. Sections:

``sim``
    A 3000-s paper-line ``opsmc_do`` run of the Rust core (metrics only, and with every
    array recorded through :func:`uuv_gym.simulate`): wall time per run (median of
    ``--repeats``), simulated seconds per wall second, time per control step; baseline:
    the straightforward NumPy implementation :mod:`uuv_gym._numpy_reference` of the same
    loop, timed over ``--ref-seconds`` of simulated time.
``env``
    The native vector env (TrackResidual, 1-s decisions) at N = 1, 16, 256, 4096 with 1
    and 2 threads (env steps per second); baseline: ``gymnasium.vector.SyncVectorEnv``
    of the same single env at N = 256. ``gym.make`` single env with 0.1-s decisions
    (steps per second). Memory per env of a batch of 100 000 (resident set growth).

Nothing here is asserted by tests; the numbers go into the README and the issue notes.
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

from uuv_gym.commands.report import UserError, atomic_write

__all__ = ["add_arguments", "run", "cpu_name", "bench_sim", "bench_env"]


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


def _median_time(fn: Callable[[], Any], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _rss_bytes() -> int:
    try:
        with open("/proc/self/status", encoding="utf-8") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def bench_sim(repeats: int = 11, ref_seconds: float = 30.0) -> dict[str, float]:
    """Benchmark the closed loop of ``simulate`` (single thread).

    Parameters
    ----------
    repeats : int
        Runs per figure (the median is reported).
    ref_seconds : float
        Simulated seconds for the NumPy baseline (extrapolated per control step).

    Returns
    -------
    dict
        ``ms_per_run`` (metrics only), ``ms_per_run_recorded``, ``ns_per_step``,
        ``sim_s_per_wall_s``, ``numpy_us_per_step``, ``numpy_s_per_run`` (extrapolated)
        and ``speedup`` (NumPy time per step / core time per step).
    """
    from uuv_gym import _core, simulate
    from uuv_gym._numpy_reference import simulate_reference

    steps = 30000
    _core.simulate("paper-line", "opsmc_do", record=False)  # warm-up
    t_run = _median_time(
        lambda: _core.simulate("paper-line", "opsmc_do", record=False), repeats
    )
    t_rec = _median_time(lambda: simulate("paper-line", "opsmc_do"), repeats)
    n_ref = int(round(ref_seconds / 0.1))
    t_ref = _median_time(
        lambda: simulate_reference("paper-line", "opsmc_do", t_final=ref_seconds), 3
    )
    ref_step = t_ref / n_ref
    return {
        "ms_per_run": t_run * 1e3,
        "ms_per_run_recorded": t_rec * 1e3,
        "ns_per_step": t_run / steps * 1e9,
        "sim_s_per_wall_s": 3000.0 / t_run,
        "numpy_us_per_step": ref_step * 1e6,
        "numpy_s_per_run": ref_step * steps,
        "speedup": ref_step / (t_run / steps),
    }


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
              memory_envs: int = 100_000) -> dict[str, Any]:
    """Benchmark the environments.

    Parameters
    ----------
    seconds : float
        Minimum timing window per figure.
    sizes : tuple of int
        Batch sizes of the native vector env.
    memory_envs : int
        Batch size for the memory figure (0 skips it).

    Returns
    -------
    dict
        ``native`` {threads: {N: steps/s}}, ``sync_256`` (SyncVectorEnv steps/s at
        N = 256), ``ratio_256_2threads``, ``single_0p1`` (gym.make steps/s with 0.1-s
        decisions) and ``bytes_per_env``.
    """
    import gymnasium as gym

    import uuv_gym  # noqa: F401  (registers the ids)
    from uuv_gym._core import BatchCore

    native: dict[int, dict[int, float]] = {}
    for threads in (1, 2):
        native[threads] = {n: _vector_steps_per_s(n, threads, seconds) for n in sizes}
    sync_n = 256
    sync = _python_vector_steps_per_s(
        lambda: gym.vector.SyncVectorEnv(
            [lambda: gym.make("uuv_gym/TrackResidual-v0") for _ in range(sync_n)]
        ),
        sync_n,
        max(seconds, 2.0),
    )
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
    single = steps / el
    bytes_per_env = float("nan")
    if memory_envs > 0:
        before = _rss_bytes()
        core = BatchCore("residual", memory_envs, {}, 0)
        after = _rss_bytes()
        bytes_per_env = (after - before) / memory_envs
        del core
    out: dict[str, Any] = {
        "native": native,
        "sync_256": sync,
        "ratio_256_2threads": native[2].get(256, float("nan")) / sync,
        "single_0p1": single,
        "bytes_per_env": bytes_per_env,
        "memory_envs": memory_envs,
    }
    return out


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
    parser.add_argument("--json", default=None, help="also write the results to this file")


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

    results: dict[str, Any] = {
        "version": __version__,
        "cpu": cpu_name(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
    }
    print(f"uuv-gym {__version__} perf on {results['cpu']} ({results['cores']} cores)")
    if "sim" in sections:
        r = bench_sim(
            repeats=2 if args.quick else args.repeats,
            ref_seconds=1.0 if args.quick else 30.0,
        )
        results["sim"] = r
        print("\n3000-s paper-line opsmc_do run, single thread (median):")
        print(f"  core, metrics only     {r['ms_per_run']:9.2f} ms/run   "
              f"{r['ns_per_step']:7.0f} ns/control step   "
              f"{r['sim_s_per_wall_s']:10.0f} simulated s per wall s")
        print(f"  simulate(), recorded   {r['ms_per_run_recorded']:9.2f} ms/run")
        print(f"  NumPy reference loop   {r['numpy_s_per_run']:9.2f} s/run (extrapolated, "
              f"{r['numpy_us_per_step']:.1f} us/step)   core is {r['speedup']:.0f}x faster")
    if "env" in sections:
        e = bench_env(
            seconds=0.05 if args.quick else args.seconds,
            sizes=(1, 16) if args.quick else (1, 16, 256, 4096),
            memory_envs=1000 if args.quick else 100_000,
        )
        results["env"] = e
        print("\nNative vector env, TrackResidual, 1-s decisions (env steps/s):")
        sizes = sorted(e["native"][1])
        print("  threads " + "".join(f"{'N=' + str(n):>12}" for n in sizes))
        for th, row in e["native"].items():
            print(f"  {th:7d} " + "".join(f"{row[n]:12.0f}" for n in sizes))
        ratio = e["ratio_256_2threads"]
        tail = (f"; native N=256, 2 threads is {ratio:.0f}x faster" if ratio == ratio else "")
        print(f"SyncVectorEnv of the single env, N=256: {e['sync_256']:.0f} steps/s{tail}")
        print(f"gym.make single env, 0.1-s decisions: {e['single_0p1']:.0f} steps/s")
        print(f"memory per env (batch of {e['memory_envs']}): {e['bytes_per_env']:.0f} bytes")
    if args.json:
        atomic_write(args.json, json.dumps(results, indent=2, default=str) + "\n",
                     option="--json")
    return 0
