"""``uuv-gym experiment``: a grid of trainers x modes x seeds, trained and evaluated as
Ray tasks, compared with ``opsmc_do`` with rliable's statistics.

Usage::

    uuv-gym experiment FILE.toml|tiny|paper-rl [--out DIR] [--workers N]
                       [--address auto|HOST:PORT] [--no-progress]

Experiment files
----------------
::

    name = "tiny"                 # letters, digits, _.-
    description = "..."           # optional
    [train]
    timesteps = 2048              # per run (a [[trainer]] may override it)
    n_envs = 8                    # optional: envs of the training batch (default: the
                                  # trainer's)
    threads = 1                   # optional: threads per run (torch/JAX, Rust batch),
                                  # also the CPUs Ray reserves for it; default 1
    [[trainer]]                   # one table per (trainer, mode)
    id = "sb3:ppo"                # sb3:ppo, sb3:sac, sb3:td3, sbx:ppo, sbx:sac
    mode = "residual"             # residual | gains
    seeds = [0, 1]                # distinct; one run each
    timesteps = 4096              # optional override
    [trainer.hyperparameters]     # optional, deep-merged over the trainer's defaults
    model = { n_steps = 256 }     # (keys n_envs, model, env; see
                                  # uuv_gym.commands.training)
    [evaluate]
    suites = ["disturbance"]      # bench suites: built-in names or suite .toml files
                                  # (relative to the experiment file)
    episodes = 5                  # optional: overrides every group's episode count
    [select]                      # optional: choose each (trainer, mode)'s best seed
    suite = "disturbance"         # on this suite,
    seed_offset = 100000          # with its seeds offset (default 100000) so that its
    episodes = 5                  # episodes are held out; optional episode count

Built-in experiments: ``tiny`` (CI size: 2 seeds of sb3:ppo residual, 2048 steps, 5
episodes of ``disturbance``) and ``paper-rl`` (5 seeds x {sbx:ppo, sbx:sac, sb3:ppo} x
{residual, gains} on ``disturbance``, ``perturbation`` and ``stress``); their files are
in this package and, as copies, in ``baselines/experiments/``. The whole file is
validated before anything runs: unknown keys, wrong types, duplicate seeds or (trainer,
mode) tables, unknown trainers, modes or suites are one-line errors naming the key
path, the value and what is allowed. (The trainers check the keys inside
``hyperparameters.model`` when a run starts.)

Runs
----
Each (trainer, mode, seed) is one Ray task (:func:`~uuv_gym.commands.experiment.runs.
run_task`, ``max_retries=3``): it trains with
:func:`uuv_gym.commands.training.train_one`, saves the model with its ``VecNormalize``
statistics and metadata, and evaluates the policy on every evaluation suite (and the
selection suite) with the bench's machinery (``run_suite`` with ``policy_spec``). The
``opsmc_do`` baseline of every suite is deterministic and computed once, in the driver.
Results are kept in ``OUT/runs/<trainer>-<mode>-s<seed>-<hash>/`` (model.zip,
model.json, model.vecnormalize.pkl, model.train.json, curve.csv and, written last and
atomically, result.json); the hash covers everything the run's numbers depend on (see
:mod:`~uuv_gym.commands.experiment.runs`), so a rerun skips the finished runs and trains
the others: an interrupted experiment (Ctrl-C, a failed run, a lost cluster) resumes
where it stopped. A worker that dies is retried by Ray; each run is stored once and the
leaderboard holds each run exactly once.

Without ``--address`` a local Ray instance with ``--workers`` CPUs (default: all cores)
is started; ``--address auto`` or ``HOST:PORT`` joins a cluster started with ``ray
start --head`` (and ``ray start --address=HEAD:6379`` on the other machines), whose
nodes have the same uuv-gym installed. Each task reserves ``threads`` CPUs and runs with
torch, JAX/XLA and BLAS limited to that many threads. Ray is the extra ``ray``; without
it the command says how to install it (a rerun whose runs are all finished needs no Ray).

Statistics and outputs (in ``--out``, default ``out/experiment/<name>``)
------------------------------------------------------------------------
See :mod:`~uuv_gym.commands.experiment.stats` for the exact score matrices: per suite
group, metric and (trainer, mode), the per-run change of the episode mean against
``opsmc_do``; its IQM and mean over the seeds with 95 % stratified-bootstrap intervals;
the probability of improvement on per-episode metrics; performance profiles of
per-episode reductions. Files:

``leaderboard.md``, ``leaderboard.csv``
    The aggregates (one CSV row per suite group x trainer-mode x metric), the runs and
    the best models.
``leaderboard.json``
    Versions (uuv-gym, SB3, SBX, torch, JAX, Ray, rliable, ...), the resolved experiment,
    every run's per-episode metrics on every suite, its wall times, the baseline's
    per-episode metrics, the aggregates and the selection; compact JSON on one line
    (``python -m json.tool`` indents it).
``runs.csv``
    One row per run x suite group (episode means and changes).
``profile_<suite>_<group>.png``, ``learning_curves.png``
    See :mod:`~uuv_gym.commands.experiment.plots`.
``best-models/<trainer>-<mode>.zip`` (+ ``.json``, ``.vecnormalize.pkl``)
    With ``[select]``: the best run of each (trainer, mode) (rule in
    :mod:`~uuv_gym.commands.experiment.leaderboard`), loadable by ``uuv-gym bench
    --policy``.

The same stored results give byte-identical leaderboard files (no timestamps; the wall
times are the runs' recorded ones). Training itself is only as deterministic as torch
and JAX on the CPU are (see :mod:`uuv_gym.commands.training`); evaluating a stored model
again gives identical numbers.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

from uuv_gym.commands.experiment.config import (
    BUILTIN_EXPERIMENTS,
    Experiment,
    load_experiment,
)
from uuv_gym.commands.experiment.leaderboard import (
    build_leaderboard,
    format_csv,
    format_json,
    format_markdown,
    format_runs_csv,
)
from uuv_gym.commands.experiment.runs import (
    RunSpec,
    curve_rows,
    evaluate_baseline,
    library_versions,
    load_result,
    plan_runs,
    run_task,
    store_run,
    task_args,
)
from uuv_gym.commands.report import OutputDir, UserError, one_line

if TYPE_CHECKING:  # pragma: no cover
    from uuv_gym.commands.ray_engine import RaySession

__all__ = ["MAX_RETRIES", "add_arguments", "run", "run_experiment"]

#: Ray's retries of a run whose worker died.
MAX_RETRIES = 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``uuv-gym experiment``."""
    parser.description = (
        "Train a grid of trainers x modes x seeds as Ray tasks, evaluate every run on "
        "bench suites and compare with opsmc_do (rliable statistics); resumable. "
        f"Built-in experiments: {', '.join(BUILTIN_EXPERIMENTS)}."
    )
    parser.add_argument("experiment", metavar="FILE.toml|" + "|".join(BUILTIN_EXPERIMENTS),
                        help="an experiment file or a built-in experiment")
    parser.add_argument("--out", default=None,
                        help="output folder (default: out/experiment/<name>)")
    parser.add_argument("--workers", type=int, default=None,
                        help="CPUs of the local Ray instance (default: all cores)")
    parser.add_argument("--address", default=None, metavar="auto|HOST:PORT",
                        help="join this Ray cluster instead of starting a local instance")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _say(text: str) -> None:
    """A line on stderr (through tqdm, so that it does not break a progress bar)."""
    line = f"experiment: {text}"
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        print(line, file=sys.stderr, flush=True)
        return
    tqdm.write(line, file=sys.stderr)


def _stage_best_models(out: Path, board: dict[str, Any], staged: OutputDir) -> None:
    """Copies each selected run's model files into the staged best-models folder (the
    metadata's statistics file renamed with the model)."""
    from uuv_gym.policy import renamed_policy_files

    for label, b in (board["best_models"] or {}).items():
        stem = label.replace(":", "-")
        files = renamed_policy_files(out / "runs" / b["dirname"] / "model.zip", stem)
        for fname, data in files.items():
            staged.write_bytes(fname, data)
        b["files"] = [f"best-models/{f}" for f in
                      (f"{stem}.zip", f"{stem}.json", f"{stem}.vecnormalize.pkl") if f in files]


def run_experiment(
    spec: str,
    out: Optional[Path] = None,
    workers: Optional[int] = None,
    address: Optional[str] = None,
    progress: bool = True,
    session: Optional["RaySession"] = None,
) -> dict[str, Any]:
    """Runs (or resumes) an experiment and writes its leaderboard.

    Parameters
    ----------
    spec : str
        A built-in experiment name or a file.
    out : Path, optional
        Output folder (default ``out/experiment/<name>``).
    workers : int, optional
        CPUs of the local Ray instance.
    address : str, optional
        Ray cluster to join.
    progress : bool
        Draw a progress bar of finished runs on stderr.
    session : RaySession, optional
        A started Ray session to use (from
        :func:`~uuv_gym.commands.ray_engine.ray_session`; ``workers`` and ``address``
        are then ignored); default: start one for the runs to train, stopped at the end.

    Returns
    -------
    dict
        The leaderboard (the content of leaderboard.json) plus ``trained``: the keys of
        the runs trained by this call.

    Raises
    ------
    UserError
        For an invalid experiment or arguments (before anything runs), a missing extra,
        an output that cannot be written, or a run that failed for good (the finished
        runs are kept; a rerun resumes).
    """
    t_all = time.perf_counter()
    exp: Experiment = load_experiment(spec)
    out_dir = Path(out) if out is not None else Path("out") / "experiment" / exp.name
    if workers is not None and (isinstance(workers, bool) or not 1 <= workers <= 4096):
        raise UserError(f"invalid --workers: got {workers!r}; allowed: an integer from 1 "
                        "to 4096")
    from uuv_gym.commands.experiment.stats import import_rliable

    import_rliable()  # the statistics' extra, checked before anything runs
    runs = plan_runs(exp)
    done = {r.key: res for r in runs if (res := load_result(out_dir, r)) is not None}
    todo = [r for r in runs if r.key not in done]
    _say(f"{exp.name}: {len(runs)} runs, {len(done)} finished, {len(todo)} to train "
         f"(in {out_dir})")
    if todo and session is None:
        from uuv_gym.commands.ray_engine import import_ray

        import_ray()  # Ray's extra, checked before anything runs
    with OutputDir(out_dir) as staged:  # --out checked before anything runs
        t0 = time.perf_counter()
        try:
            baseline = {s.name: evaluate_baseline(s) for s in exp.evaluate.suites}
            select_baseline = (None if exp.select is None
                               else evaluate_baseline(exp.select.suite))
        except ValueError as exc:
            raise UserError(one_line(exc)) from None
        _say(f"opsmc_do baseline on {len(exp.evaluate.suites)} suite(s) in "
             f"{time.perf_counter() - t0:.1f} s")
        trained: list[str] = []
        if todo:
            trained = _train(exp, todo, out_dir, done, workers, address, progress,
                             session)
        results = [done[r.key] for r in runs]
        board = build_leaderboard(exp, spec, runs, results, baseline, select_baseline,
                                  library_versions())
        _stage_outputs(out_dir, exp, runs, board, staged)
        paths = staged.commit()
    _say(f"wrote {', '.join(p.name for p in paths)} to {out_dir} "
         f"({time.perf_counter() - t_all:.1f} s in all)")
    board["trained"] = trained
    return board


def _train(exp: Experiment, todo: list[RunSpec], out_dir: Path,
           done: dict[str, dict[str, Any]], workers: Optional[int],
           address: Optional[str], progress: bool,
           session: Optional["RaySession"]) -> list[str]:
    """Runs the unfinished runs as Ray tasks, storing each as it finishes."""
    from uuv_gym.commands.ray_engine import ray_session

    if session is not None:
        if session.threads != exp.threads:
            raise UserError(
                f"the given Ray session runs {session.threads} thread(s) per task; the "
                f"experiment's train.threads is {exp.threads}"
            )
        return _train_on(exp, todo, out_dir, done, progress, session)
    with ray_session(address, workers, exp.threads) as s:
        _say(f"Ray {'local instance' if address is None else 'cluster ' + address}: "
             f"{s.cpus} CPUs, {exp.threads} thread(s) per run, started in "
             f"{s.startup_seconds:.1f} s")
        return _train_on(exp, todo, out_dir, done, progress, s)


def _train_on(exp: Experiment, todo: list[RunSpec], out_dir: Path,
              done: dict[str, dict[str, Any]], progress: bool,
              session: "RaySession") -> list[str]:
    from uuv_gym.commands.ray_engine import run_tasks

    trained: list[str] = []
    failed: list[str] = []

    def on_done(i: int, returned: dict[str, Any]) -> None:
        run = todo[i]
        if "error" in returned:
            failed.append(f"{run.key}: {one_line(returned['error'], 300)}")
            _say(f"{run.key} failed:\n{returned['traceback']}")
            return
        done[run.key] = store_run(out_dir, run, returned)
        trained.append(run.key)
        w = returned["result"]["wall_seconds"]
        _say(f"{run.key}: trained {returned['result']['timesteps']} steps in "
             f"{w['train']:.1f} s, evaluated in {w['evaluate']:.1f} s")

    t0 = time.perf_counter()
    try:
        run_tasks(session, run_task, [(task_args(exp, r, out_dir),) for r in todo],
                  max_retries=MAX_RETRIES, progress=sys.stderr if progress else None,
                  unit=" runs", labels=[r.key for r in todo], on_done=on_done)
    except RuntimeError as exc:
        raise UserError(
            f"{one_line(exc)} ({len(trained)} run(s) of this call finished and are "
            "kept; rerun to resume)"
        ) from None
    _say(f"{len(todo)} run(s) in {time.perf_counter() - t0:.1f} s on "
         f"{session.cpus} CPUs (not counting Ray's start-up)")
    if failed:
        raise UserError(
            f"{len(failed)} of {len(todo)} run(s) failed ({'; '.join(failed)}); the "
            f"{len(trained)} finished run(s) are stored in {out_dir / 'runs'}, no "
            "leaderboard was written; rerun to retry the failed runs (or drop their seeds "
            "from the experiment file: the other runs' results are reused)"
        )
    return trained


def _stage_outputs(out_dir: Path, exp: Experiment, runs: list[RunSpec],
                   board: dict[str, Any], staged: OutputDir) -> None:
    """Stages the leaderboard files, the plots and the best models."""
    from uuv_gym.commands.bench.report import safe_name
    from uuv_gym.commands.experiment.plots import learning_curves_png, profile_png

    if board["best_models"] is not None:
        with OutputDir(out_dir / "best-models") as best:
            try:
                _stage_best_models(out_dir, board, best)
            except (OSError, ValueError) as exc:
                raise UserError(
                    f"cannot copy a best model from {out_dir / 'runs'}: {one_line(exc)} "
                    "(delete that run's result.json to train it again)"
                ) from None
            best.commit()
    staged.write_text("leaderboard.json", format_json(board))
    staged.write_text("leaderboard.md", format_markdown(board))
    staged.write_text("leaderboard.csv", format_csv(board))
    staged.write_text("runs.csv", format_runs_csv(board))
    for g in board["groups"]:
        base = board["baseline"]["evaluation"][g["suite"]][g["group"]]
        staged.write_bytes(f"profile_{safe_name(g['suite'])}_{safe_name(g['group'])}.png",
                           profile_png(g, board["runs"], base))
    curves: dict[str, list[tuple[int, Any]]] = {}
    steps: dict[str, int] = {}
    for r in runs:
        curves.setdefault(r.label, []).append((r.seed, curve_rows(out_dir, r)))
        steps[r.label] = max(steps.get(r.label, 0), int(r.config["timesteps"]))
    png = learning_curves_png(curves, steps)
    if png is not None:
        staged.write_bytes("learning_curves.png", png)


def run(args: argparse.Namespace) -> int:
    """Run ``uuv-gym experiment``.

    Returns
    -------
    int
        0 (errors are raised).
    """
    board = run_experiment(args.experiment, Path(args.out) if args.out else None,
                           args.workers, args.address, progress=not args.no_progress)
    print(format_markdown(board))
    return 0
