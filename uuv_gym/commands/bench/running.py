"""Running a suite: controller rows, and episodes stepped in bounded batches of the core.
"""

from __future__ import annotations

import hashlib
import os
import time
from dataclasses import dataclass, field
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
    from uuv_gym.policy import Policy

__all__ = [
    "ControllerSpec",
    "EpisodeResults",
    "chunk_size",
    "chunks_of",
    "classical_spec",
    "policy_spec",
    "run_group",
    "run_suite",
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


def run_group(
    group: Group,
    spec: ControllerSpec,
    num_threads: Optional[int] = None,
    progress: Optional[ProgressFn] = None,
    chunk: Optional[int] = None,
) -> EpisodeResults:
    """Runs every episode of a group with one controller, in Rust batches of at most
    ``chunk`` envs (episode i is env ``i - start`` of the batch seeded ``seed + start``,
    so the results do not depend on the chunking).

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
    n = group.episodes
    threads = max(1, int(num_threads or os.cpu_count() or 1))
    try:
        cfg = core_config(group, spec.config)
    except ValueError as exc:
        raise ValueError(f"group {group.name!r}, controller {spec.label!r}: {exc}") from None
    steps = int(cfg["max_episode_steps"])
    size = chunk_size(chunk)
    metrics = np.zeros((n, len(METRIC_KEYS)))
    diverged = np.zeros(n, dtype=np.bool_)
    oob = np.zeros(n, dtype=np.bool_)
    t_end = np.zeros(n)
    final = np.zeros((n, 3))
    saturated = np.zeros(n, dtype=np.int64)
    samples = np.zeros(n, dtype=np.int64)
    calls = 0
    for start in range(0, n, size):
        stop = min(n, start + size)
        core = _core.BatchCore(spec.mode, stop - start, cfg, group.seed + start,
                               num_threads=threads)
        chunk_calls = _run_chunk(
            core, group, spec, steps, progress,
            metrics[start:stop], diverged[start:stop], oob[start:stop],
            t_end[start:stop], final[start:stop], saturated[start:stop],
            samples[start:stop],
        )
        del core
        calls = max(calls, chunk_calls)
    return EpisodeResults(
        metrics, diverged, oob, t_end, final, saturated, samples, calls
    )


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


def run_suite(
    suite: Suite,
    specs: Sequence[ControllerSpec],
    num_threads: Optional[int] = None,
    progress: Optional[TextIO] = None,
    timings: Optional[TextIO] = None,
) -> list[list[EpisodeResults]]:
    """Runs every (group, controller) of a suite.

    Parameters
    ----------
    suite : Suite
        The suite (after overrides).
    specs : sequence of ControllerSpec
        The rows.
    num_threads : int, optional
        Threads per batch.
    progress : text stream, optional
        Where to draw the progress bar.
    timings : text stream, optional
        Where to print the wall time of every batch.

    Returns
    -------
    list of list of EpisodeResults
        ``results[g][c]`` for group g and spec c.
    """
    total = 0
    for g in suite.groups:
        for s in specs:
            # Checked before anything runs: a whole number of decisions per episode.
            try:
                total += decisions_per_episode(
                    g.duration, float(s.config.get("decision_period", 1.0))
                ) * chunks_of(g.episodes)
            except ValueError as exc:
                raise ValueError(f"group {g.name!r}, controller {s.label!r}: {exc}") from None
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
