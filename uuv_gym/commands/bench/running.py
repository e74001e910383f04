"""Running a suite: controller rows, and episodes stepped in bounded batches of the core.
"""

from __future__ import annotations

import hashlib
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Optional, Sequence, TextIO

import numpy as np
from numpy.typing import NDArray

from uuv_gym import _core
from uuv_gym.commands.bench.suites import (
    CLASSICAL_DECISION_PERIOD,
    SCENARIO_KEYS,
    SUCCESS_MAX_CROSS_TRACK,
    SUCCESS_MAX_DEPTH_ERROR,
    ZERO_DECISION_PERIOD,
    Group,
    Suite,
    core_config,
    decisions_per_episode,
)
from uuv_gym.commands.limits import LIMITS, MAX_BENCH_CHUNK
from uuv_gym.commands.report import progress_bar
from uuv_gym.simulate import CONTROLLERS, METRIC_KEYS

if TYPE_CHECKING:  # pragma: no cover
    from uuv_gym.commands.ray_engine import RaySession
    from uuv_gym.policy import Policy

__all__ = [
    "ControllerSpec",
    "EpisodeResults",
    "chunk_size",
    "chunks_of",
    "classical_spec",
    "policy_spec",
    "check_runs",
    "concat_results",
    "episode_chunks",
    "ray_chunks",
    "ray_task",
    "ray_warm_up",
    "run_chunk",
    "run_group",
    "run_suite",
    "split_episodes",
    "zero_spec",
]

# -- controllers -------------------------------------------------------------------------


@dataclass(frozen=True)
class ControllerSpec:
    """How one row of the results is run.

    Attributes
    ----------
    label : str
        Row label.
    kind : str
        ``"classical"``, ``"zero"`` or ``"policy"``.
    mode : str
        Action mode of the batch.
    config : dict
        Env arguments besides the group's scenario distribution and
        ``max_episode_steps`` (baseline, decision period, policy settings).
    policy : Policy, optional
        The policy (kind ``"policy"``).
    info : dict
        Description recorded in results.json.
    """

    label: str
    kind: str
    mode: str
    config: dict[str, Any]
    policy: Optional["Policy"] = None
    info: dict[str, Any] = field(default_factory=dict)


def classical_spec(controller: str) -> ControllerSpec:
    """A classical controller: residual mode, zero actions, 10-s decisions."""
    if controller not in CONTROLLERS:
        raise ValueError(
            f"invalid controller: got {controller!r}; allowed: {', '.join(CONTROLLERS)}"
        )
    return ControllerSpec(
        controller,
        "classical",
        "residual",
        {"baseline": controller, "decision_period": CLASSICAL_DECISION_PERIOD},
        info={"kind": "classical", "controller": controller},
    )


def zero_spec() -> ControllerSpec:
    """``--policy zero``: residual mode on opsmc_do, zero actions, 1-s decisions."""
    return ControllerSpec(
        "zero",
        "zero",
        "residual",
        {"baseline": "opsmc_do", "decision_period": ZERO_DECISION_PERIOD},
        info={"kind": "zero", "baseline": "opsmc_do"},
    )


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def policy_spec(policy: "Policy", label: Optional[str] = None, given: str = "") -> ControllerSpec:
    """A trained policy: its training env arguments without the scenario distribution.

    Parameters
    ----------
    policy : Policy
        From :func:`uuv_gym.policy.load_policy`.
    label : str, optional
        Row label (default: the file stem).
    given : str
        The path as given on the command line (recorded).
    """
    cfg = {
        k: v
        for k, v in policy.env_kwargs.items()
        if k in _core.ENV_ARGS and k not in SCENARIO_KEYS and k != "max_episode_steps"
    }
    cfg.setdefault("decision_period", 1.0)
    meta = policy.metadata
    info: dict[str, Any] = {
        "kind": "policy",
        "path": given or (str(policy.path) if policy.path else policy.name),
        "name": policy.name,
        "backend": meta.backend,
        "algo": meta.algo,
        "env_id": meta.env_id,
        "timesteps": meta.timesteps,
        "seed": meta.seed,
        "normalized": policy.normalizer is not None,
    }
    if policy.path is not None and policy.path.is_file():
        info["sha256"] = _sha256(policy.path)
    return ControllerSpec(label or policy.name, "policy", meta.mode, cfg, policy, info)


# -- running -----------------------------------------------------------------------------


@dataclass
class EpisodeResults:
    """Outcome of every episode of one (group, controller) batch.

    Attributes
    ----------
    metrics : ndarray, shape (N, 6)
        Eq. (28) metrics in the order of :data:`uuv_gym.METRIC_KEYS`, over the samples
        up to the episode's end.
    diverged : ndarray of bool, shape (N,)
        Left the validity envelope.
    out_of_bounds : ndarray of bool, shape (N,)
        Terminated by the termination bounds (and not diverged).
    t_end : ndarray, shape (N,)
        Time of the episode's end [s].
    final_errors : ndarray, shape (N, 3)
        x_e, y_e, z_e at the last sample [m].
    saturated, samples : ndarray of int, shape (N,)
        Control samples with the applied input at an actuator limit in some channel
        (counted by the core; zero without limits), and control samples of the episode.
    decisions : int
        Core calls of the longest batch (one per decision; the episodes run in batches
        of at most :data:`~uuv_gym.commands.limits.MAX_BENCH_CHUNK` envs).
    """

    metrics: NDArray[np.float64]
    diverged: NDArray[np.bool_]
    out_of_bounds: NDArray[np.bool_]
    t_end: NDArray[np.float64]
    final_errors: NDArray[np.float64]
    saturated: NDArray[np.int64]
    samples: NDArray[np.int64]
    decisions: int

    @property
    def success(self) -> NDArray[np.bool_]:
        """Not diverged, within the bounds, final |y_e| and |z_e| within the success
        bounds."""
        ok: NDArray[np.bool_] = (
            ~self.diverged
            & ~self.out_of_bounds
            & (np.abs(self.final_errors[:, 1]) <= SUCCESS_MAX_CROSS_TRACK)
            & (np.abs(self.final_errors[:, 2]) <= SUCCESS_MAX_DEPTH_ERROR)
        )
        return ok


ProgressFn = Callable[[int], None]


def run_chunk(
    group: Group,
    spec: ControllerSpec,
    start: int,
    stop: int,
    num_threads: Optional[int] = None,
    progress: Optional[ProgressFn] = None,
) -> EpisodeResults:
    """Runs episodes ``start`` to ``stop - 1`` of a group with one controller as one Rust
    batch (episode i is env ``i - start`` of the batch seeded ``seed + start``, so the
    numbers do not depend on how a group is split, except a policy's, whose network acts
    on the whole batch at once: see :func:`ray_chunks`). The one stepping loop of the
    bench:
    :func:`run_group` and the Ray tasks of :func:`run_suite` both call it.

    Parameters
    ----------
    group : Group
        The episodes.
    spec : ControllerSpec
        The controller (a policy row holds its loaded policy).
    start, stop : int
        The episodes, ``0 <= start < stop <= group.episodes``.
    num_threads : int, optional
        Threads of the batch (default ``os.cpu_count()``; results do not depend on it).
    progress : callable, optional
        Called with the number of decisions stepped since the last call (the episode's
        decisions in all).

    Returns
    -------
    EpisodeResults
        The first episode of every env (the batch runs in the core's ``"park"``
        autoreset mode: an env whose episode ended is not stepped again);
        ``decisions`` is the number of core calls of the batch.

    Raises
    ------
    ValueError
        When the episode range or the configuration is invalid, the duration is not a
        whole number of the controller's decisions, or the policy does not fit the env's
        spaces.
    """
    if not 0 <= start < stop <= group.episodes:
        raise ValueError(
            f"group {group.name!r}: invalid episode range [{start}, {stop}); allowed: "
            f"0 <= start < stop <= {group.episodes}"
        )
    threads = max(1, int(num_threads or os.cpu_count() or 1))
    try:
        cfg = core_config(group, spec.config)
    except ValueError as exc:
        raise ValueError(f"group {group.name!r}, controller {spec.label!r}: {exc}") from None
    n = stop - start
    r = EpisodeResults(
        np.zeros((n, len(METRIC_KEYS))),
        np.zeros(n, dtype=np.bool_),
        np.zeros(n, dtype=np.bool_),
        np.zeros(n),
        np.zeros((n, 3)),
        np.zeros(n, dtype=np.int64),
        np.zeros(n, dtype=np.int64),
        0,
    )
    # Park mode: an env whose first episode ended is not stepped again (only the first
    # episode of every env is kept), so a batch's last decisions cost only its stragglers.
    core = _core.BatchCore(
        spec.mode, n, {**cfg, "autoreset_mode": "park"}, group.seed + start,
        num_threads=threads,
    )
    r.decisions = _run_chunk(
        core, group, spec, int(cfg["max_episode_steps"]), progress,
        r.metrics, r.diverged, r.out_of_bounds, r.t_end, r.final_errors, r.saturated,
        r.samples,
    )
    return r


def concat_results(parts: Sequence[EpisodeResults]) -> EpisodeResults:
    """The results of consecutive episode chunks of one (group, controller), in order;
    ``decisions`` is the largest batch's (the longest first episode decides a batch's
    calls, so it does not depend on the chunking either)."""
    if not parts:
        raise ValueError("no episode chunks to assemble")
    if len(parts) == 1:
        return parts[0]
    return EpisodeResults(
        np.concatenate([p.metrics for p in parts]),
        np.concatenate([p.diverged for p in parts]),
        np.concatenate([p.out_of_bounds for p in parts]),
        np.concatenate([p.t_end for p in parts]),
        np.concatenate([p.final_errors for p in parts]),
        np.concatenate([p.saturated for p in parts]),
        np.concatenate([p.samples for p in parts]),
        max(p.decisions for p in parts),
    )


def run_group(
    group: Group,
    spec: ControllerSpec,
    num_threads: Optional[int] = None,
    progress: Optional[ProgressFn] = None,
    chunk: Optional[int] = None,
) -> EpisodeResults:
    """Runs every episode of a group with one controller, in Rust batches of at most
    ``chunk`` envs (:func:`run_chunk`; the results do not depend on the chunking, up to
    a policy network's rounding).

    Parameters
    ----------
    group : Group
        The episodes.
    spec : ControllerSpec
        The controller.
    num_threads : int, optional
        Threads of the batch (default ``os.cpu_count()``; results do not depend on it).
    progress : callable, optional
        Called with the number of decisions stepped since the last call (``steps`` per
        batch in all).
    chunk : int, optional
        Envs per batch (default :data:`~uuv_gym.commands.limits.MAX_BENCH_CHUNK`).

    Returns
    -------
    EpisodeResults
        The first episode of every env (autoreset episodes after it are ignored).

    Raises
    ------
    ValueError
        When the configuration is invalid, the duration is not a whole number of the
        controller's decisions, or the policy does not fit the env's spaces.
    """
    return concat_results(
        [
            run_chunk(group, spec, start, stop, num_threads, progress)
            for start, stop in episode_chunks(group.episodes, chunk_size(chunk))
        ]
    )


def episode_chunks(episodes: int, size: int) -> list[tuple[int, int]]:
    """``(start, stop)`` of consecutive chunks of at most ``size`` episodes."""
    return [(a, min(episodes, a + size)) for a in range(0, episodes, max(1, int(size)))]


def split_episodes(episodes: int, parts: int) -> list[tuple[int, int]]:
    """``(start, stop)`` of ``min(parts, episodes)`` consecutive chunks whose sizes differ
    by at most one (the larger ones first)."""
    parts = max(1, min(int(parts), episodes))
    q, r = divmod(episodes, parts)
    bounds = [i * q + min(i, r) for i in range(parts + 1)]
    return list(zip(bounds[:-1], bounds[1:]))


def chunk_size(chunk: Optional[int] = None) -> int:
    """Envs per core batch: ``chunk`` (default :data:`~uuv_gym.commands.limits.
    MAX_BENCH_CHUNK`), at most the core's ``max_envs``."""
    size = MAX_BENCH_CHUNK if chunk is None else int(chunk)
    return max(1, min(size, int(LIMITS["max_envs"])))


def chunks_of(episodes: int, chunk: Optional[int] = None) -> int:
    """Number of core batches :func:`run_group` steps for ``episodes`` episodes."""
    size = chunk_size(chunk)
    return (episodes + size - 1) // size


def _run_chunk(
    core: Any,
    group: Group,
    spec: ControllerSpec,
    steps: int,
    progress: Optional[ProgressFn],
    metrics: NDArray[np.float64],
    diverged: NDArray[np.bool_],
    oob: NDArray[np.bool_],
    t_end: NDArray[np.float64],
    final: NDArray[np.float64],
    saturated: NDArray[np.int64],
    samples: NDArray[np.int64],
) -> int:
    """Steps one batch until every env's first episode ended, filling the given views
    (rows of the group's arrays); returns the number of core calls."""
    n = core.num_envs
    policy = spec.policy
    if policy is not None and (policy.obs_dim, policy.act_dim) != (core.obs_dim, core.act_dim):
        raise ValueError(
            f"policy {spec.label!r} has observation/action sizes "
            f"({policy.obs_dim}, {policy.act_dim}); the {spec.mode} env has "
            f"({core.obs_dim}, {core.act_dim})"
        )
    zeros = np.zeros((n, core.act_dim), dtype=np.float32)
    obs = core.reset(mask=np.zeros(n, dtype=np.bool_))  # the first observations
    done = np.zeros(n, dtype=np.bool_)
    calls = 0
    reported = 0
    while not done.all():
        if calls > steps + 1:
            raise RuntimeError(
                f"group {group.name!r}, controller {spec.label!r}: episodes did not end "
                f"after {calls} decisions (expected {steps})"
            )
        actions = zeros if policy is None else policy.act(obs)
        obs, _, terminated, _, info = core.step(actions)
        calls += 1
        new = info["ended"] & ~done
        if new.any():
            metrics[new] = info["metrics"][new]
            diverged[new] = info["diverged"][new]
            oob[new] = terminated[new] & ~info["diverged"][new]
            t_end[new] = info["t"][new]
            final[new, 0] = info["xe"][new]
            final[new, 1] = info["ye"][new]
            final[new, 2] = info["ze"][new]
            # The core counts the control samples at an actuator limit.
            saturated[new] = info["saturated"][new]
            samples[new] = np.rint(info["t"][new] / core.dt).astype(np.int64)
            done |= new
        if progress is not None:
            progress(1)
            reported += 1
    if progress is not None and reported < steps:
        progress(steps - reported)
    return calls


def check_runs(suite: Suite, specs: Sequence[ControllerSpec]) -> int:
    """Checks every (group, controller) of a suite before anything runs: a whole number
    of decisions per episode, an env configuration the core accepts (one env is built)
    and a policy that fits the env's spaces.

    Returns
    -------
    int
        Decisions of the whole suite in :func:`run_group`'s batches (for the progress
        bar).

    Raises
    ------
    ValueError
        Naming the group and the controller.
    """
    total = 0
    for g in suite.groups:
        for s in specs:
            where = f"group {g.name!r}, controller {s.label!r}"
            try:
                cfg = core_config(g, s.config)
                core = _core.BatchCore(s.mode, 1, cfg, g.seed, num_threads=1)
            except ValueError as exc:
                raise ValueError(f"{where}: {exc}") from None
            p = s.policy
            if p is not None and (p.obs_dim, p.act_dim) != (core.obs_dim, core.act_dim):
                raise ValueError(
                    f"{where}: the policy has observation/action sizes ({p.obs_dim}, "
                    f"{p.act_dim}); the {s.mode} env has ({core.obs_dim}, {core.act_dim})"
                )
            total += int(cfg["max_episode_steps"]) * chunks_of(g.episodes)
    return total


def run_suite(
    suite: Suite,
    specs: Sequence[ControllerSpec],
    num_threads: Optional[int] = None,
    progress: Optional[TextIO] = None,
    timings: Optional[TextIO] = None,
    session: Optional["RaySession"] = None,
) -> list[list[EpisodeResults]]:
    """Runs every (group, controller) of a suite, here or as Ray tasks.

    Parameters
    ----------
    suite : Suite
        The suite (after overrides).
    specs : sequence of ControllerSpec
        The rows.
    num_threads : int, optional
        Threads per batch (without ``session``; each Ray task steps its batch on
        ``session.threads`` threads).
    progress : text stream, optional
        Where to draw the progress bar.
    timings : text stream, optional
        Where to print the wall time of every (group, controller) and of the suite.
    session : RaySession, optional
        From :func:`uuv_gym.commands.ray_engine.ray_session`: the episodes run as Ray
        tasks (:func:`ray_chunks`), with the same numbers (see :func:`run_chunk`).

    Returns
    -------
    list of list of EpisodeResults
        ``results[g][c]`` for group g and spec c.

    Raises
    ------
    ValueError
        For a run that cannot be set up (checked before anything runs,
        :func:`check_runs`).
    RuntimeError
        When a Ray task failed (naming the task and the cause).
    """
    total = check_runs(suite, specs)
    if session is not None:
        return _run_suite_ray(suite, specs, session, progress, timings)
    bar = progress_bar(total, progress, " decisions")
    out: list[list[EpisodeResults]] = []
    t_all = time.perf_counter()
    try:
        for g in suite.groups:
            row: list[EpisodeResults] = []
            for s in specs:
                if bar is not None:
                    bar.set_description_str(f"{g.name}/{s.label}", refresh=False)
                t0 = time.perf_counter()
                r = run_group(g, s, num_threads, bar.update if bar is not None else None)
                el = time.perf_counter() - t0
                if timings is not None:
                    line = (
                        f"bench: {g.name}/{s.label}: {g.episodes} episodes, {r.decisions} "
                        f"decisions of {s.config.get('decision_period', 1.0):g} s in "
                        f"{el:.2f} s"
                    )
                    if bar is not None and timings is progress:
                        bar.write(line, file=timings)
                    else:
                        print(line, file=timings, flush=True)
                row.append(r)
            out.append(row)
    finally:
        if bar is not None:
            bar.close()
    if timings is not None:
        print(
            f"bench: suite {suite.name!r}: {time.perf_counter() - t_all:.2f} s of stepping",
            file=timings,
            flush=True,
        )
    return out


# -- Ray ---------------------------------------------------------------------------------

#: Ray tasks per worker a suite is split into at least (when it has enough episodes):
#: enough for the workers to finish together, few enough that the tasks' overhead (a
#: core batch and a core call per decision each) stays small.
RAY_TASKS_PER_WORKER = 4


def ray_chunks(
    suite: Suite, specs: Sequence[ControllerSpec], workers: int
) -> list[tuple[int, int, int, int]]:
    """How the Ray bench splits a suite: ``(group, spec, start, stop)`` per task.

    A policy row keeps the local bench's batches (:func:`run_group`'s chunks of
    :data:`~uuv_gym.commands.limits.MAX_BENCH_CHUNK` episodes): a network's actions
    depend on the batch they are computed in at the level of float rounding (torch's MKL
    matrix product takes another path for up to 10 rows; actions then differ by about
    1e-7), and the Ray bench writes the local bench's bytes. Every other (group,
    controller) -- their numbers do not depend on the batching -- is cut into the same
    number k of chunks (:func:`split_episodes`; at most one per episode, at least enough
    for batches of :data:`~uuv_gym.commands.limits.MAX_BENCH_CHUNK`), k the smallest
    count that gives at least :data:`RAY_TASKS_PER_WORKER` tasks per worker in all,
    raised (by less than ``workers``) to a whole number of tasks per worker when that is
    possible. The policy tasks come first (they are the longest), then the others by
    episodes x duration.

    Parameters
    ----------
    suite : Suite
        The suite.
    specs : sequence of ControllerSpec
        The rows.
    workers : int
        Tasks that run at once.
    """
    workers = max(1, int(workers))
    whole = [s.policy is not None for s in specs]
    fixed = sum(
        len(episode_chunks(g.episodes, chunk_size())) for g in suite.groups for w in whole if w
    )
    split = len(suite.groups) * whole.count(False)
    k = 1
    if split:
        k = max(1, -(-(RAY_TASKS_PER_WORKER * workers - fixed) // split))
        k = next((j for j in range(k, k + workers) if (fixed + split * j) % workers == 0), k)
    tasks: list[tuple[tuple[bool, float], int, tuple[int, int, int, int]]] = []
    for gi, g in enumerate(suite.groups):
        for si in range(len(specs)):
            if whole[si]:
                spans = episode_chunks(g.episodes, chunk_size())
            else:
                parts = max(k, -(-g.episodes // chunk_size()))
                spans = split_episodes(g.episodes, parts)
            for start, stop in spans:
                key = (not whole[si], -(stop - start) * g.duration)
                tasks.append((key, len(tasks), (gi, si, start, stop)))
    return [t for _, _, t in sorted(tasks)]


#: Policies loaded in this (worker) process, by file and SHA-256.
_WORKER_POLICIES: dict[tuple[str, str], "Policy"] = {}


def _worker_policy(path: str, sha256: Optional[str]) -> "Policy":
    """The policy at ``path``, loaded once per worker process; checks that the file is
    the one the driver loaded."""
    digest = _sha256(Path(path)) if Path(path).is_file() else ""
    if sha256 is not None and digest != sha256:
        from uuv_gym.commands.report import UserError

        found = "missing" if not digest else f"a different file (SHA-256 {digest[:12]}...)"
        raise UserError(
            f"--policy {path}: {found} on this Ray node; the driver loaded SHA-256 "
            f"{sha256[:12]}... (every node needs the same policy files at the same path)"
        )
    key = (path, digest)
    if key not in _WORKER_POLICIES:
        from uuv_gym.commands.bench import _load_policy

        _WORKER_POLICIES[key] = _load_policy(path)
    return _WORKER_POLICIES[key]


def ray_task(
    group: Group,
    spec: ControllerSpec,
    start: int,
    stop: int,
    threads: int,
    policy_file: Optional[str],
) -> tuple[EpisodeResults, float]:
    """One Ray task of the bench: :func:`run_chunk` in a worker, the policy (if any)
    loaded there from ``policy_file``; returns the results and the task's wall time."""
    t0 = time.perf_counter()
    if policy_file is not None:
        spec = replace(spec, policy=_worker_policy(policy_file, spec.info.get("sha256")))
    r = run_chunk(group, spec, start, stop, threads)
    return r, time.perf_counter() - t0


def _portable(spec: ControllerSpec) -> tuple[ControllerSpec, Optional[str]]:
    """A spec to send to a Ray worker (without the loaded policy) and its policy file."""
    if spec.policy is None:
        return spec, None
    path = spec.policy.path
    if path is None or not Path(path).is_file():
        raise ValueError(
            f"controller {spec.label!r}: the Ray bench loads policies from their files in "
            "the workers, and this policy has none (load it with "
            "uuv_gym.policy.load_policy)"
        )
    return replace(spec, policy=None), str(Path(path).resolve())


def _worker_ready(policies: Sequence[tuple[str, Optional[str]]]) -> int:
    """A worker's start-up task: importing this module, loading the policies (file,
    SHA-256); returns the worker's pid."""
    for path, sha256 in policies:
        _worker_policy(path, sha256)
    return os.getpid()


def ray_warm_up(
    session: "RaySession", policies: Sequence[tuple[str, Optional[str]]] = ()
) -> tuple[float, int]:
    """Starts the session's workers before the bench's tasks: one start-up task per CPU
    slot, submitted together (so Ray starts a worker process for each), in which the
    worker imports the package and loads the policies, as the local bench does before
    its stepping. Part of Ray's start-up; takes milliseconds once the workers run.

    Parameters
    ----------
    session : RaySession
        The Ray instance.
    policies : sequence of (str, str or None)
        Policy files and their SHA-256.

    Returns
    -------
    tuple of (float, int)
        Wall time [s] and the number of distinct worker processes that answered.

    Raises
    ------
    RuntimeError
        When a worker cannot load a policy (naming the cause).
    """
    from uuv_gym.commands.ray_engine import run_tasks

    slots = max(1, session.cpus // max(1, session.threads))
    t0 = time.perf_counter()
    pids = run_tasks(session, _worker_ready, [(list(policies),)] * slots, max_retries=3,
                     labels=[f"Ray worker start-up {i + 1}/{slots}" for i in range(slots)])
    return time.perf_counter() - t0, len(set(pids))


def _run_suite_ray(
    suite: Suite,
    specs: Sequence[ControllerSpec],
    session: "RaySession",
    progress: Optional[TextIO],
    timings: Optional[TextIO],
) -> list[list[EpisodeResults]]:
    """:func:`run_suite` as Ray tasks (after :func:`check_runs`)."""
    from uuv_gym.commands.ray_engine import run_tasks

    portable = [_portable(s) for s in specs]
    workers = max(1, session.cpus // max(1, session.threads))
    plan = ray_chunks(suite, specs, workers)
    calls = [
        (suite.groups[gi], portable[si][0], start, stop, session.threads, portable[si][1])
        for gi, si, start, stop in plan
    ]
    labels = [
        f"{suite.groups[gi].name}/{specs[si].label}[{start}:{stop}]"
        for gi, si, start, stop in plan
    ]
    files = list(dict.fromkeys((f, s.info.get("sha256")) for s, f in portable if f))
    warm, started = ray_warm_up(session, files)
    if timings is not None:
        loaded = f", {len(files)} polic{'ies' if len(files) != 1 else 'y'} loaded," if files else ""
        print(
            f"bench: Ray: {started} worker process{'es' if started != 1 else ''}{loaded} "
            f"ready in {warm:.2f} s (start-up, not counted in the stepping time)",
            file=timings,
            flush=True,
        )
    t_all = time.perf_counter()
    done = run_tasks(session, ray_task, calls, max_retries=3, progress=progress,
                     unit=" chunks", labels=labels)
    wall = time.perf_counter() - t_all
    parts: dict[tuple[int, int], list[tuple[int, EpisodeResults, float]]] = {}
    for (gi, si, start, _), (r, seconds) in zip(plan, done):
        parts.setdefault((gi, si), []).append((start, r, seconds))
    out: list[list[EpisodeResults]] = []
    for gi, g in enumerate(suite.groups):
        row: list[EpisodeResults] = []
        for si, s in enumerate(specs):
            chunks = sorted(parts[(gi, si)], key=lambda c: c[0])
            r = concat_results([c[1] for c in chunks])
            if timings is not None:
                print(
                    f"bench: {g.name}/{s.label}: {g.episodes} episodes, {r.decisions} "
                    f"decisions of {s.config.get('decision_period', 1.0):g} s in "
                    f"{len(chunks)} Ray task{'s' if len(chunks) != 1 else ''}, "
                    f"{sum(c[2] for c in chunks):.2f} s of task time",
                    file=timings,
                    flush=True,
                )
            row.append(r)
        out.append(row)
    if timings is not None:
        print(
            f"bench: suite {suite.name!r}: {wall:.2f} s of stepping ({len(plan)} Ray tasks "
            f"on {workers} workers of {session.threads} thread"
            f"{'s' if session.threads != 1 else ''})",
            file=timings,
            flush=True,
        )
    return out
