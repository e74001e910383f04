#!/usr/bin/env python
"""Ray overhead of ``uuv-gym bench --ray``: the bench's stepping on a local Ray instance
against the plain bench, in one process, on the same suite (issue 8's target: a
wall-time ratio of at most 1.5 on the ``disturbance`` suite, not counting Ray's
start-up, which is reported on its own).

Run on an idle machine (the figures mean nothing when other jobs share the cores)::

    PYTHONPATH=$PWD python scripts/bench_ray_overhead.py            # disturbance, 2 workers
    PYTHONPATH=$PWD python scripts/bench_ray_overhead.py --repeat 5 --workers 2

What it does: starts one local Ray instance and its worker processes, as
``uuv-gym bench --ray`` does (``ray.init`` and
:func:`~uuv_gym.commands.bench.running.ray_warm_up`, timed: Ray's start-up), then
``--repeat`` times runs the suite's stepping the plain way (one process, every batch on
all cores, :func:`uuv_gym.commands.bench.run_suite`) and as Ray tasks
(``run_suite(..., session=...)``, 1 thread per task), alternating, so that a load that
drifts hits both alike. Each Ray run's results.json text is checked to equal the plain
run's. The first Ray run is what a single ``bench --ray`` pays after the start-up.

Printed: Ray's start-up, every run's wall time, the medians, and the ratios
``ray_first / plain_median`` and ``ray_median / plain_median``. Exit status 1 when the
results differ.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from uuv_gym.commands.bench import build_specs
from uuv_gym.commands.bench.report import build_report
from uuv_gym.commands.bench.running import ray_warm_up, run_suite
from uuv_gym.commands.bench.suites import load_suite
from uuv_gym.commands.ray_engine import ray_session
from uuv_gym.commands.report import json_text
from uuv_gym.simulate import CONTROLLERS


def main(argv: list[str] | None = None) -> int:
    """Runs the measurement; returns the exit status."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--suite", default="disturbance", help="suite (default: %(default)s)")
    ap.add_argument("--episodes", type=int, default=None, help="episodes per group")
    ap.add_argument(
        "--controllers",
        default=",".join(CONTROLLERS),
        help="comma-separated controllers (default: %(default)s)",
    )
    ap.add_argument("--policy", action="append", default=[], help="policies, as bench")
    ap.add_argument("--workers", type=int, default=2, help="Ray CPUs (default 2)")
    ap.add_argument("--threads", type=int, default=None,
                    help="threads of the plain bench's batches (default: all cores)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each (default 3)")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"invalid --repeat: got {args.repeat}; allowed: an integer >= 1")

    suite = load_suite(args.suite).with_overrides(args.episodes, 0)
    controllers = [c for c in args.controllers.split(",") if c]
    specs = build_specs(controllers, args.policy)
    suite = suite.with_overrides(rows=len(specs))
    record = {"suite": args.suite, "controllers": controllers, "policy": args.policy,
              "episodes": args.episodes, "seed": 0}

    plain: list[float] = []
    ray: list[float] = []
    ok = True
    with ray_session(None, args.workers, threads=1) as session:
        warm, started = ray_warm_up(session)
        print(f"ray start-up: ray.init {session.startup_seconds:.2f} s ({session.cpus} "
              f"CPUs), {started} workers ready in {warm:.2f} s more", flush=True)
        for i in range(args.repeat):
            t0 = time.perf_counter()
            res_plain = run_suite(suite, specs, num_threads=args.threads)
            t_plain = time.perf_counter() - t0
            t0 = time.perf_counter()
            res_ray = run_suite(suite, specs, session=session)
            t_ray = time.perf_counter() - t0
            plain.append(t_plain)
            ray.append(t_ray)
            same = json_text(build_report(suite, specs, res_plain, record)) == json_text(
                build_report(suite, specs, res_ray, record)
            )
            ok &= same
            print(f"run {i + 1}: plain {t_plain:.2f} s, ray {t_ray:.2f} s"
                  f"{' (first)' if i == 0 else ''}, results "
                  f"{'identical' if same else 'DIFFER'}", flush=True)
    p_med = statistics.median(plain)
    print(f"plain median: {p_med:.2f} s (min {min(plain):.2f} s)")
    print(f"ray first run: {ray[0]:.2f} s  ratio {ray[0] / p_med:.2f}")
    r_med = statistics.median(ray)
    print(f"ray median: {r_med:.2f} s (min {min(ray):.2f} s)  ratio {r_med / p_med:.2f}")
    print(f"target: ratio <= 1.5 (Ray's start-up, {session.startup_seconds:.2f} s + "
          f"{warm:.2f} s, not counted)")
    if not ok:
        print("error: the Ray results differ from the plain ones", file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
