"""``uuv-gym bench``: controllers and trained policies on named, seeded test suites.

Usage::

    uuv-gym bench --suite NAME|FILE.toml [--controllers smc,smc_do,opsmc_do]
                  [--policy PATH|zero ...] [--episodes N] [--seed S] [--out DIR]
                  [--ray [auto|HOST:PORT] [--workers N]]
    uuv-gym bench --list

Suites
------
A suite is a name, a description and a list of *groups*; a group is ``name``,
``episodes``, ``seed``, ``duration`` [s] and ``env``, the scenario distribution as env
constructor arguments (the keys of
:data:`~uuv_gym.commands.bench.suites.SCENARIO_KEYS`; anything else, such as
``baseline`` or ``decision_period``, belongs to the controller under test and is
rejected). Episode i of a group is env i of one Rust batch, seeded ``seed + i``; what an
episode draws (path, disturbance, plant perturbation, initial state) depends only on that
seed and the distribution, never on the controller or its decision period, so every
controller sees the same episodes. The built-in suites spell out every distribution key
(the random groups' initial offsets and termination bounds are the env defaults, read
from the core's ``_core.defaults()``):

============  ===========  ====  ====  ===============================================
suite         group        eps.  seed  distribution
============  ===========  ====  ====  ===============================================
paper         paper-line   1     0     the paper's Case 1 (straight line): Eq. 27
                                       disturbance, nominal plant, paper initial state
paper         paper-curve  1     0     the paper's Case 2 (curve), likewise
disturbance   disturbance  100   1000  polyline/sinusoid/helix paths; fourier,
                                       gauss-markov or steps disturbance at 0.5-1.5x;
                                       nominal plant (p = 0)
perturbation  p20          100   2000  polyline/sinusoid/helix paths; paper disturbance
                                       (Eq. 27, random phases) at 1x; p = 0.2 (+-20 %)
perturbation  p40          100   2000  the same episodes with p = 0.4 (+-40 %)
stress        stress       100   3000  all 5 path families; all 6 disturbance families
                                       at 2x; p = 0.3; tau_limits = (1.5e4 N,
                                       1.5e4 N m, 2e4 N)
============  ===========  ====  ====  ===============================================

Every group runs 3000 s (the paper's duration; paper scenarios always run exactly their
3000 s, so their groups must say so). The random groups start from the env's default
offsets, drawn uniformly: up to 20 m along and 50 m across the path, 10 m in depth, 45
deg in heading, at 3-7 m/s; the termination bounds are the env's |y_e| > 500 m and
|z_e| > 100 m. A disturbance's scale (0.5-1.5x, 1x, 2x) is its amplitude relative to
the paper's Eq. (27) amplitudes (4e3 N, 1e3 N, 2e3 N, 3e3 N m), drawn per episode from
the range; p is the maximum relative plant perturbation: every NPS AUV II coefficient, W
and I_z of the plant (not of the controller and observer) is scaled by 1 + delta, delta
uniform in [-p, p].
The two ``perturbation`` groups share their seed on purpose: they draw the same paths,
disturbances and initial states, and the same perturbation pattern at twice the size.
The ``disturbance`` suite keeps the plant nominal, so it measures disturbance rejection
alone. In the ``stress`` suite the actuator limits bind, also for smc_do and opsmc_do;
every result with limits reports the fraction of control samples at which the input is
at a limit, counted by the core at every control sample, as ``saturation_rate``. The
paper groups switch the termination bounds off (1e6 m) so that every controller runs the paper's full 3000 s as in ``uuv-gym reproduce`` (SMC without the
observer overshoots to |y_e| = 772 m at t = 63 s in Case 1 and leaves the validity
envelope at t = 190 s, as in the paper reproduction).

A suite can also be a TOML file mirroring the dicts of
:data:`~uuv_gym.commands.bench.suites.BUILTIN_SUITES` (see
``baselines/suites/example.toml``)::

    name = "my-suite"
    description = "..."
    [[group]]
    name = "helix-gm"
    episodes = 20
    seed = 7
    duration = 600          # s, a whole multiple of 10 s; default 3000
    [group.env]
    path = "helix"
    disturbance = ["gauss-markov"]
    disturbance_scale = [0.5, 1.5]
    perturbation = 0.1

Fields left out of ``[group.env]`` take the env defaults (recorded, resolved, in
results.json). The suite is read by the core's suite parser (``_core.parse_suite``, the
one validator; the bench keeps no checks of its own): unknown fields, wrong types and
values the core rejects raise ``ValueError`` naming the field path, the value and what
is allowed, e.g. ``invalid group[1].episodes: got "two"; allowed: an integer from 1 to
1000000`` (groups are counted from 0, in file order). Group names are letters, digits
and ``_.-``, unique in the suite; durations are whole multiples of 10 s. ``--episodes N`` replaces every group's episode count and ``--seed S``
adds S to every group's seed (episode i of a group is then seeded ``seed + S + i``).

Controllers
-----------
``smc``, ``smc_do``, ``opsmc_do``: the classical controllers, each run as a residual-mode
batch with ``baseline=<controller>`` and zero actions (which reproduces the controller
exactly; e.g. the ``paper`` suite's ``opsmc_do`` row is bitwise
``uuv_gym.simulate("paper-line", "opsmc_do")``), with 10-s decisions so that a 3000-s
episode is 300 calls into the core. A zero action makes the decision period irrelevant:
the dynamics are the controller's, and the envelope and the termination bounds end an
episode at the first control sample beyond them, whatever the decision period.

``--policy PATH``: a model saved by :func:`uuv_gym.policy.save_policy` (the training
scripts in ``baselines/``), residual or gains mode, with its ``VecNormalize`` statistics.
Its env configuration is the training ``env_kwargs`` (action scaling, decision period,
baseline, reward weights) with the scenario-distribution keys replaced by the group's
and ``max_episode_steps = duration / decision_period``; it acts deterministically at
every decision. Its label is the file stem. ``--policy zero`` is a residual-mode batch on
``opsmc_do`` with zero actions and 1-s decisions: its numbers equal the ``opsmc_do`` row
exactly. ``--policy`` may be repeated.

Statistics
----------
Per group and controller, over the episodes: mean, median and a 95 % bootstrap interval
of the mean (percentile method,
:data:`~uuv_gym.commands.bench.statistics.BOOTSTRAP_RESAMPLES` resamples of the
episodes from ``numpy.random.default_rng(BOOTSTRAP_SEED)``; the same resamples for every
controller of a group) of the six metrics of Eq. (28): IAE of x_e, y_e, z_e [m s] and
ISV of tau_u [N^2 s], tau_r [N^2 m^2 s], tau_w [N^2 s]; and the change of each mean
against ``opsmc_do`` in per cent. An episode that leaves the model's validity envelope
(diverges) or the termination bounds ends there; its metrics cover the samples before
and are included in the statistics, next to the divergence rate (so that a controller
that diverges early does not look good by accident, read both). Success: the episode
neither diverged nor left the termination bounds and ends with |y_e| <=
:data:`~uuv_gym.commands.bench.suites.SUCCESS_MAX_CROSS_TRACK` (10 m) and |z_e| <=
:data:`~uuv_gym.commands.bench.suites.SUCCESS_MAX_DEPTH_ERROR` (2 m). With actuator
limits, ``saturation_rate`` is the fraction of control samples at which the applied
input is at a limit in some channel (counted by the core, so it does not depend on the
decision period).

The model's validity envelope (SPEC Section 2, revision 2: 0 <= u <= 25 m/s, |v|, |w|
<= 10 m/s, |r| <= 5 rad/s, every state finite; a non-finite computed input also ends the
run) ends a diverging episode at its first control sample outside it, so every metric
the core hands back is finite, also a diverged episode's (each statistic's
``non_finite`` count, kept in the format, is 0). A diverged episode's metrics still
cover only its samples up to then: read them with the divergence rate; every summary
also holds the statistics over the episodes that did not diverge (``not_diverged``; a
third table of results.md when any episode of the group diverged).

Outputs (in ``--out``, default ``out/bench/<suite>``)
-----------------------------------------------------
``results.json``
    Versions, the command and its arguments, the suite definition (after overrides, with
    every group's env resolved), each run's full env configuration, per-episode seeds,
    metrics, end state and outcome, and the summaries. No timings or timestamps: the
    same command with the same seeds writes the same bytes (timings go to stderr).
``results.csv``
    One row per group x controller x metric with the statistics and rates.
``results.md``
    Per group: a table of means with intervals and rates, one of medians and changes
    against ``opsmc_do``, and (with diverged episodes) one of means over the episodes
    that did not diverge.
``box_<group>.png``
    Box plots, one panel per metric, one box per controller, over all episodes
    (log scale, clipped at 1e3 times the largest upper quartile; a panel says how many
    values lie above).

Resource limits: the episodes of a (group, controller) run in Rust batches of at most
:data:`~uuv_gym.commands.limits.MAX_BENCH_CHUNK` envs (episode i is env ``i - start`` of
the batch seeded ``seed + start``, so the numbers do not depend on the batching), and a
suite is rejected before anything runs by the core's suite parser
(``_core.parse_suite``, caps in ``_core.limits()``) when a group's episodes exceed
``max_episodes`` or their results, kept for every controller, would need more than
``max_result_bytes`` (the message names the field and the estimate), or the suite's
episodes x duration exceed ``max_suite_seconds``. Errors in the suite, the
arguments, a policy file or ``--out`` are one line on stderr with exit status 2; Ctrl-C
stops the run with exit status 130; the output files appear together or not at all.

Ray (``--ray [ADDRESS]``)
------------------------
The groups x controllers x chunks of episodes run as Ray tasks
(:mod:`uuv_gym.commands.ray_engine`): ``--ray`` alone starts a local Ray instance with
``--workers N`` CPUs (default: all cores) and stops it at the end; ``--ray auto`` or
``--ray HOST:PORT`` joins a running cluster (``ray start --head`` on the first machine,
``ray start --address=HEAD:6379`` on the others; every node needs the same ``uuv-gym``
and the policy files at the same path). Ray is the optional extra ``ray``. The output
files are byte for byte the local run's: the options are not recorded, a task runs the
local bench's chunk runner (:func:`~uuv_gym.commands.bench.running.run_chunk`) on its
episodes, and the per-episode arrays are put together in episode order. Each task steps
its batch on 1 thread and reserves 1 CPU (so ``--threads`` does not apply; ``--workers``
is the parallelism). Every (group, controller) is cut into chunks so that each worker
gets at least :data:`~uuv_gym.commands.bench.running.RAY_TASKS_PER_WORKER` tasks
(:func:`~uuv_gym.commands.bench.running.ray_chunks`), except a policy row, which keeps
the local batches of up to :data:`~uuv_gym.commands.limits.MAX_BENCH_CHUNK` episodes: a
network's actions depend, at the level of float rounding, on how many rows it is
evaluated on at once (torch's MKL matrix product takes another path for up to 10 rows;
the actions then differ by about 1e-7, which the closed loop can amplify), while the
other rows' numbers do not depend on the batching. A policy is loaded in each worker
from its file (once per worker process), which must have the SHA-256 the driver read.
Everything that can be checked is checked in the driver before Ray starts
(:func:`~uuv_gym.commands.bench.running.check_runs`: decisions per episode, the env
configuration, the policy's spaces); a task that fails still ends the command with one
line naming the task (``group/controller[start:stop]``) and the cause. Ray's start-up
(``ray.init`` and the start of the worker processes, several seconds) is reported on its
own ``bench: Ray:`` lines on stderr, apart from the stepping time.
``scripts/bench_ray_overhead.py`` measures the Ray bench's stepping against the plain
bench's in one process.

Performance: each batch is stepped across all cores (``--threads``, default
``os.cpu_count()``), and nearly all of the time is spent inside the core (the
``disturbance`` suite's 100 episodes x 3000 s x 3 controllers are 900 core calls); the
stepping time of every (group, controller) goes to stderr. ``--no-plots`` skips
matplotlib and the box plots. The batches run in the core's ``park`` autoreset mode:
an env whose episode ended is not stepped again, so a controller whose episodes end
early (``smc``) costs less than one whose episodes run their full duration.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Optional, Sequence

from uuv_gym.commands.bench.report import (
    build_report,
    format_markdown,
    safe_name,
    stage_outputs,
)
from uuv_gym.commands.bench.running import (
    ControllerSpec,
    check_runs,
    classical_spec,
    policy_spec,
    run_suite,
    zero_spec,
)
from uuv_gym.commands.bench.suites import BUILTIN_SUITES, describe_suites, load_suite
from uuv_gym.commands.limits import LIMITS
from uuv_gym.commands.ray_engine import import_ray, ray_session
from uuv_gym.commands.report import OutputDir, UserError, one_line
from uuv_gym.simulate import CONTROLLERS

if TYPE_CHECKING:  # pragma: no cover
    from uuv_gym.policy import Policy

#: Largest ``--workers`` (the local Ray instance's CPUs; as :mod:`~uuv_gym.commands.
#: ray_engine` allows).
MAX_WORKERS = 4096

#: The command (``add_arguments``, ``run``, as :mod:`uuv_gym.commands.cli` calls them)
#: and the helpers it shares with ``scripts/bench_ray_overhead.py``; the suites, the
#: runner, the statistics and the report are in the submodules.
__all__ = [
    "MAX_WORKERS",
    "add_arguments",
    "build_specs",
    "ray_address",
    "run",
]


# -- command line ------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``uuv-gym bench``."""
    parser.description = (
        "Benchmark controllers and trained policies on a named, seeded suite "
        f"({', '.join(BUILTIN_SUITES)}) or a TOML suite; writes results.json, "
        "results.csv, results.md and box plots."
    )
    parser.add_argument("--suite", help="built-in suite name or a suite .toml file")
    parser.add_argument(
        "--list", action="store_true", help="describe the built-in suites and exit"
    )
    parser.add_argument(
        "--controllers",
        default=",".join(CONTROLLERS),
        help="comma-separated classical controllers (default: %(default)s; '' for none)",
    )
    parser.add_argument(
        "--policy",
        action="append",
        default=None,
        metavar="PATH|zero",
        help="a policy saved by uuv_gym.policy.save_policy (<name>.zip), or 'zero' "
        "(zero residual on opsmc_do, 1-s decisions); may be repeated",
    )
    parser.add_argument(
        "--episodes", type=int, default=None, help="episodes per group (overrides the suite)"
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="offset added to every group's seed (default 0)"
    )
    parser.add_argument(
        "--out", default=None, help="output folder (default: out/bench/<suite name>)"
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="threads per Rust batch (default: all cores; results do not depend on it)",
    )
    parser.add_argument(
        "--ray",
        nargs="?",
        const="",
        default=None,
        metavar="ADDRESS",
        help="run the groups x controllers x episode chunks as Ray tasks: alone, on a "
        "local Ray instance; 'auto' or HOST:PORT joins a running cluster (results do "
        "not depend on it)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="with --ray and no ADDRESS: CPUs of the local Ray instance, one task each "
        "(default: all cores)",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the box plots")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--quiet", action="store_true", help="do not print results.md to stdout"
    )


def _parse_controllers(text: str) -> list[str]:
    names: list[str] = []
    for c in text.split(","):
        c = c.strip()
        if not c or c in names:
            continue
        if c not in CONTROLLERS:
            raise ValueError(
                f"invalid --controllers entry {c!r}; allowed: {', '.join(CONTROLLERS)}"
            )
        names.append(c)
    return names


def _load_policy(path: str) -> "Policy":
    """:func:`uuv_gym.policy.load_policy`, every failure to read the files as one
    :class:`UserError` naming the path."""
    try:
        from uuv_gym.policy import load_policy
    except ImportError as exc:
        raise UserError(
            f"--policy {path}: cannot load policies ({exc}); install the 'rl' extra"
        ) from None
    try:
        return load_policy(path)
    except (FileNotFoundError, ValueError) as exc:
        raise UserError(f"--policy {path}: {one_line(exc)}") from None
    except ImportError as exc:
        raise UserError(
            f"--policy {path}: cannot load policies ({exc}); install the 'rl' extra"
        ) from None
    except Exception as exc:  # noqa: BLE001 - a corrupt or truncated model file
        # SB3 and torch raise many types for a damaged zip (BadZipFile, EOFError,
        # KeyError, pickle and runtime errors); all mean the file cannot be used.
        raise UserError(
            f"--policy {path}: not a loadable policy ({type(exc).__name__}: "
            f"{one_line(exc, 200)})"
        ) from None


def build_specs(controllers: Sequence[str], policies: Sequence[str]) -> list[ControllerSpec]:
    """Rows for the command's ``--controllers`` and ``--policy`` values.

    Raises
    ------
    ValueError
        For unknown controllers or when nothing is to be run.
    UserError
        For policies that cannot be loaded.
    """
    specs = [classical_spec(c) for c in controllers]
    labels = {s.label for s in specs}
    for p in policies:
        if p == "zero":
            spec = zero_spec()
        else:
            spec = policy_spec(_load_policy(p), given=p)
        label, k = spec.label, 2
        while label in labels:
            label, k = f"{spec.label}-{k}", k + 1
        labels.add(label)
        specs.append(replace(spec, label=label))
    if not specs:
        raise ValueError("nothing to run: give --controllers and/or --policy")
    return specs


#: ``HOST:PORT`` of ``--ray``: a host name or IPv4 address, or an IPv6 address in brackets.
_HOST_PORT = re.compile(
    r"^(?:[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?|\[[0-9A-Fa-f:.]+\]):(\d{1,5})$"
)


def ray_address(text: Optional[str]) -> Optional[str]:
    """The cluster address of ``--ray [ADDRESS]``: ``None`` for a local instance (the
    option alone), ``"auto"`` or ``"HOST:PORT"``.

    Raises
    ------
    UserError
        For anything else.
    """
    if text is None or text == "":
        return None
    m = _HOST_PORT.match(text)
    if text == "auto" or (m is not None and 1 <= int(m.group(1)) <= 65535):
        return text
    raise UserError(
        f"invalid --ray: got {text!r}; allowed: no value (start a local Ray instance), "
        "'auto' or HOST:PORT of a running Ray cluster (port 1-65535)"
    )


def _check_ray_options(args: argparse.Namespace) -> Optional[str]:
    """Checks ``--ray``, ``--workers`` and ``--threads`` together; returns the address."""
    ray_opt = getattr(args, "ray", None)
    workers = getattr(args, "workers", None)
    if ray_opt is None:
        if workers is not None:
            raise UserError(
                f"invalid --workers: got {workers}; it sizes the local Ray instance and "
                "needs --ray (without an ADDRESS)"
            )
        return None
    address = ray_address(ray_opt)
    if workers is not None:
        if address is not None:
            raise UserError(
                f"invalid --workers: got {workers}; allowed only with a local Ray "
                f"instance (--ray without an ADDRESS); the cluster at {address!r} has "
                "its own size"
            )
        if isinstance(workers, bool) or not 1 <= workers <= MAX_WORKERS:
            raise UserError(
                f"invalid --workers: got {workers}; allowed: an integer from 1 to "
                f"{MAX_WORKERS}"
            )
    if args.threads is not None:
        raise UserError(
            f"invalid --threads: got {args.threads}; with --ray every task steps its "
            "batch on 1 thread (--workers sets how many run at once)"
        )
    return address


def run(args: argparse.Namespace) -> int:
    """Run ``uuv-gym bench``.

    Returns
    -------
    int
        The exit status, 0 (errors are raised).

    Raises
    ------
    UserError
        For an invalid suite, argument, policy or output folder (checked before anything
        runs, except for files that cannot be written at the end; then none is).
    KeyboardInterrupt
        On Ctrl-C (no output file is written).
    """
    if args.list:
        print(describe_suites(), end="")
        return 0
    if not args.suite:
        raise UserError("--suite is required (or --list)")
    t0 = time.perf_counter()
    policies = list(args.policy or [])
    max_threads = LIMITS["max_threads"]
    if args.threads is not None and not 1 <= args.threads <= max_threads:
        raise UserError(
            f"invalid --threads: got {args.threads}; allowed: an integer from 1 to "
            f"{max_threads}"
        )
    use_ray = getattr(args, "ray", None) is not None
    address = _check_ray_options(args)
    if use_ray:
        import_ray()  # says how to install Ray before anything is loaded
    try:
        controllers = _parse_controllers(args.controllers)
        # One result row per controller and policy (build_specs makes one each, and
        # raises when there are none) for the core's result-memory cap; the suite is
        # checked before any policy is loaded.
        suite = load_suite(args.suite, args.episodes, args.seed,
                           rows=max(1, len(controllers) + len(policies)))
        specs = build_specs(controllers, policies)
    except (ValueError, OSError) as exc:
        raise UserError(one_line(exc)) from None
    out_dir = Path(args.out) if args.out else Path("out") / "bench" / safe_name(suite.name)
    plots = not args.no_plots
    if plots:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            print("uuv-gym bench: matplotlib is missing; skipping the box plots "
                  "(install the 'plot' extra)", file=sys.stderr)
            plots = False
    with OutputDir(out_dir) as out:  # fails before the run if --out cannot be written
        progress = None if args.no_progress else sys.stderr
        try:
            if use_ray:
                # Checked here, before Ray starts (a bad run costs no start-up).
                check_runs(suite, specs)
                with ray_session(address, args.workers, threads=1) as session:
                    where = (
                        "a local instance" if address is None
                        else f"the cluster at {address}"
                    )
                    print(
                        f"bench: Ray: {where} with {session.cpus} CPUs, started in "
                        f"{session.startup_seconds:.2f} s (not counted in the stepping "
                        "time)",
                        file=sys.stderr,
                        flush=True,
                    )
                    try:
                        results = run_suite(suite, specs, progress=progress,
                                            timings=sys.stderr, session=session)
                    except RuntimeError as exc:  # a task failed (named in the message)
                        # Reported once: Ray would also log the traceback of every other
                        # failed task when its result is dropped.
                        os.environ["RAY_IGNORE_UNHANDLED_ERRORS"] = "1"
                        raise UserError(one_line(exc)) from None
            else:
                results = run_suite(
                    suite, specs, num_threads=args.threads, progress=progress,
                    timings=sys.stderr,
                )
        except ValueError as exc:
            raise UserError(one_line(exc)) from None
        record = {
            "suite": args.suite,
            "controllers": controllers,
            "policy": policies,
            "episodes": args.episodes,
            "seed": args.seed,
        }
        report = build_report(suite, specs, results, record)
        stage_outputs(report, out, plots)
        paths = out.commit()
    if not args.quiet:
        print(format_markdown(report))
    print(
        f"bench: wrote {', '.join(p.name for p in paths)} to {out_dir} "
        f"({time.perf_counter() - t0:.2f} s in all)",
        file=sys.stderr,
    )
    return 0
