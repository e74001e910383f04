"""``uuv-gym bench``: controllers and trained policies on named, seeded test suites.

Usage::

    uuv-gym bench --suite NAME|FILE.toml [--controllers smc,smc_do,opsmc_do]
                  [--policy PATH|zero ...] [--episodes N] [--seed S] [--out DIR]
    uuv-gym bench --list

Suites
------
A suite is a name, a description and a list of *groups*; a group is ``name``,
``episodes``, ``seed``, ``duration`` [s] and ``env``, the scenario distribution as env
constructor arguments (the keys of :data:`SCENARIO_KEYS`; anything else, such as
``baseline`` or ``decision_period``, belongs to the controller under test and is
rejected). Episode i of a group is env i of one Rust batch, seeded ``seed + i``; what an
episode draws (path, disturbance, plant perturbation, initial state) depends only on that
seed and the distribution, never on the controller or its decision period, so every
controller sees the same episodes. The built-in suites spell out every distribution key
(they do not follow later changes of the env defaults):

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
alone. In the ``stress`` suite the actuator limits bind: with smc_do and opsmc_do the
input is at a limit at about 3 % of all control samples (2.8 % surge, 0.4 % yaw, 0.03 %
heave), in three quarters of the episodes; every result with limits reports that
fraction, counted by the core at every control sample, as ``saturation_rate`` (3.2 %
and 3.1 % for these two). The paper groups switch the termination bounds off (1e6 m) so that every
controller runs the paper's full 3000 s as in ``uuv-gym reproduce`` (SMC without the
observer overshoots to |y_e| = 772 m at t = 63 s in Case 1 and leaves the validity
envelope at t = 190 s, as in the paper reproduction).

A suite can also be a TOML file mirroring the dicts of :data:`BUILTIN_SUITES` (see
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
results.json). Unknown fields, wrong types and values the core rejects raise
``ValueError`` naming the field, e.g. ``group[1].episodes`` (groups are counted from 0,
in file order). ``--episodes N`` replaces every group's episode count and ``--seed S``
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
of the mean (percentile method, :data:`BOOTSTRAP_RESAMPLES` resamples of the episodes
from ``numpy.random.default_rng(BOOTSTRAP_SEED)``; the same resamples for every
controller of a group) of the six metrics of Eq. (28): IAE of x_e, y_e, z_e [m s] and
ISV of tau_u [N^2 s], tau_r [N^2 m^2 s], tau_w [N^2 s]; and the change of each mean
against ``opsmc_do`` in per cent. An episode that leaves the model's validity envelope
(diverges) or the termination bounds ends there; its metrics cover the samples before
and are included in the statistics, next to the divergence rate (so that a controller
that diverges early does not look good by accident, read both). Success: the episode
neither diverged nor left the termination bounds and ends with |y_e| <=
:data:`SUCCESS_MAX_CROSS_TRACK` (10 m) and |z_e| <= :data:`SUCCESS_MAX_DEPTH_ERROR`
(2 m). With actuator limits, ``saturation_rate`` is the fraction of control samples at
which the applied input is at a limit in some channel (counted by the core, so it does
not depend on the decision period).

Note that the model's validity envelope (SPEC Section 2) ends a run only at u < 0 or a
non-finite state: a diverging run can first grow to astronomically large errors and
inputs (IAE 1e84 m s, ISV overflowing to infinity with ``smc`` at +-40 %), which then
dominate its group's mean. Non-finite values are null in results.json (each statistic
counts them in ``non_finite``; results.md shows ``inf``), the medians stay meaningful
while fewer than half the episodes diverge, and every summary also holds the statistics
over the episodes that did not diverge (``not_diverged``; a third table of results.md
when any episode of the group diverged).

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

Performance: each (group, controller) is one Rust batch stepped across all cores
(``--threads``, default ``os.cpu_count()``); the default ``disturbance`` suite
(100 episodes x 3000 s x 3 controllers, 9e6 control periods in 900 core calls) steps in
2.6-2.8 s on an idle two-core machine (about 4.5 CPU-seconds, 500 ns per env and control
period, nearly all of it inside the core); start-up adds about 0.2 s and matplotlib with
the box plots about 0.8 s (``--no-plots`` skips them). Envs whose episode ended early
keep being stepped (the core autoresets them and offers no way to park them), so a
controller whose episodes end early (``smc``) costs as much as one whose do not.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import math
import os
import platform
import re
import sys
import time
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping, Optional, Sequence, TextIO

import numpy as np
from numpy.typing import NDArray

from uuv_gym import _core
from uuv_gym.commands.limits import (
    BENCH_BYTES_PER_EPISODE,
    MAX_BENCH_CHUNK,
    MAX_EPISODE_SECONDS,
    MAX_RESULT_BYTES,
    core_limits,
    format_bytes,
)
from uuv_gym.commands.report import OutputDir, UserError, csv_text, json_text, one_line
from uuv_gym.simulate import CONTROLLERS, METRIC_KEYS, METRIC_TITLES

if TYPE_CHECKING:  # pragma: no cover
    from uuv_gym.policy import Policy

__all__ = [
    "BOOTSTRAP_RESAMPLES",
    "BOOTSTRAP_SEED",
    "BUILTIN_SUITES",
    "CLASSICAL_DECISION_PERIOD",
    "ControllerSpec",
    "EpisodeResults",
    "Group",
    "SCENARIO_DEFAULTS",
    "SCENARIO_KEYS",
    "SUCCESS_MAX_CROSS_TRACK",
    "SUCCESS_MAX_DEPTH_ERROR",
    "Suite",
    "add_arguments",
    "bootstrap_summary",
    "build_report",
    "classical_spec",
    "describe_suites",
    "format_markdown",
    "load_suite",
    "policy_spec",
    "run",
    "run_group",
    "run_suite",
    "suite_from_dict",
    "write_outputs",
    "zero_spec",
]

#: Success bound on the final |y_e| [m].
SUCCESS_MAX_CROSS_TRACK = 10.0
#: Success bound on the final |z_e| [m].
SUCCESS_MAX_DEPTH_ERROR = 2.0
#: Decision period of the classical controllers' batches [s].
CLASSICAL_DECISION_PERIOD = 10.0
#: Decision period of ``--policy zero`` [s] (the env default).
ZERO_DECISION_PERIOD = 1.0
#: Bootstrap resamples of the 95 % interval of the mean.
BOOTSTRAP_RESAMPLES = 2000
#: Seed of the bootstrap generator.
BOOTSTRAP_SEED = 20240
#: Confidence level of the interval.
CONFIDENCE = 0.95
#: Duration of the paper scenarios [s] (the core always runs them to the end).
PAPER_DURATION = 3000.0
#: Default group duration [s].
DEFAULT_DURATION = 3000.0
#: Largest ``--threads``.
MAX_THREADS = 256
#: Format tag of results.json.
FORMAT = "uuv-gym-bench/1"

#: Env arguments a group's ``env`` may set: the scenario distribution, the actuator
#: limits and the termination bounds (the conditions of the test, not of a controller).
SCENARIO_KEYS: tuple[str, ...] = (
    "scenario",
    "path",
    "disturbance",
    "disturbance_scale",
    "perturbation",
    "max_along_offset",
    "max_cross_offset",
    "max_depth_offset",
    "max_heading_error",
    "speed_range",
    "tau_limits",
    "max_cross_track",
    "max_depth_error",
)
#: Keys that matter for the paper scenarios (the rest is fixed by the paper's case).
PAPER_KEYS: tuple[str, ...] = ("scenario", "tau_limits", "max_cross_track", "max_depth_error")
#: The env defaults of :data:`SCENARIO_KEYS` (``uuv_gym.envs.TrackEnv``), used to record
#: a group's resolved distribution (tests check them against the core).
SCENARIO_DEFAULTS: dict[str, Any] = {
    "scenario": "random",
    "path": "mix",
    "disturbance": "mix",
    "disturbance_scale": [0.5, 1.5],
    "perturbation": 0.2,
    "max_along_offset": 20.0,
    "max_cross_offset": 50.0,
    "max_depth_offset": 10.0,
    "max_heading_error": math.pi / 4,
    "speed_range": [3.0, 7.0],
    "tau_limits": None,
    "max_cross_track": 500.0,
    "max_depth_error": 100.0,
}


def scenario_defaults() -> dict[str, Any]:
    """The env defaults of :data:`SCENARIO_KEYS`: the core's (``_core.defaults()``) when
    it exports them, else :data:`SCENARIO_DEFAULTS`."""
    # TODO(issue 7 merge): _core.defaults() lands from the config/binding branches; then
    # drop the getattr and SCENARIO_DEFAULTS.
    fn = getattr(_core, "defaults", None)
    if not callable(fn):
        return SCENARIO_DEFAULTS
    env = fn()["env"]
    return {k: _plain(env[k]) for k in SCENARIO_KEYS}


_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_SEED_LIMIT = 2**64

_RANDOM_PATHS = ["polyline", "sinusoid", "helix"]
_DEFAULT_OFFSETS: dict[str, Any] = {
    "max_along_offset": 20.0,
    "max_cross_offset": 50.0,
    "max_depth_offset": 10.0,
    "max_heading_error": math.pi / 4,
    "speed_range": [3.0, 7.0],
    "max_cross_track": 500.0,
    "max_depth_error": 100.0,
}


#: Termination bounds of the paper groups: effectively none, so that every controller
#: runs the paper's full 3000 s as in the paper and ``uuv-gym reproduce`` (SMC without
#: observer overshoots to |y_e| = 772 m at t = 63 s in Case 1 and recovers).
_NO_BOUNDS: dict[str, Any] = {"max_cross_track": 1e6, "max_depth_error": 1e6}


def _random_env(**kw: Any) -> dict[str, Any]:
    env: dict[str, Any] = {"scenario": "random"}
    env.update(kw)
    env.update(_DEFAULT_OFFSETS)
    return env


#: The built-in suites, in the TOML layout (see the module docstring for the table).
BUILTIN_SUITES: dict[str, dict[str, Any]] = {
    "paper": {
        "name": "paper",
        "description": (
            "The paper's two cases (Section 5): Case 1 straight line and Case 2 curve, "
            "Eq. 27 disturbance, nominal plant, the paper's initial state, 3000 s; "
            "deterministic (one episode each)."
        ),
        "group": [
            {"name": "paper-line", "episodes": 1, "seed": 0, "duration": 3000.0,
             "env": {"scenario": "paper-line", **_NO_BOUNDS}},
            {"name": "paper-curve", "episodes": 1, "seed": 0, "duration": 3000.0,
             "env": {"scenario": "paper-curve", **_NO_BOUNDS}},
        ],
    },
    "disturbance": {
        "name": "disturbance",
        "description": (
            "Disturbance rejection: random polyline, sinusoid and helix paths with "
            "Fourier, Gauss-Markov and step disturbances at 0.5-1.5x the paper's "
            "amplitudes, nominal plant, random initial offsets, 3000 s."
        ),
        "group": [
            {"name": "disturbance", "episodes": 100, "seed": 1000, "duration": 3000.0,
             "env": _random_env(
                 path=list(_RANDOM_PATHS),
                 disturbance=["fourier", "gauss-markov", "steps"],
                 disturbance_scale=[0.5, 1.5],
                 perturbation=0.0,
             )},
        ],
    },
    "perturbation": {
        "name": "perturbation",
        "description": (
            "Model error: random polyline, sinusoid and helix paths with the paper's "
            "disturbance (Eq. 27 amplitudes and frequencies, random phases), every plant "
            "coefficient, W and I_z perturbed by up to +-20 % and by up to +-40 % "
            "(paired: same seeds), random initial offsets, 3000 s."
        ),
        "group": [
            {"name": "p20", "episodes": 100, "seed": 2000, "duration": 3000.0,
             "env": _random_env(path=list(_RANDOM_PATHS), disturbance="paper",
                                disturbance_scale=[1.0, 1.0], perturbation=0.2)},
            {"name": "p40", "episodes": 100, "seed": 2000, "duration": 3000.0,
             "env": _random_env(path=list(_RANDOM_PATHS), disturbance="paper",
                                disturbance_scale=[1.0, 1.0], perturbation=0.4)},
        ],
    },
    "stress": {
        "name": "stress",
        "description": (
            "Stress: every path and disturbance family at 2x the paper's amplitudes, "
            "+-30 % plant perturbation and actuator limits of 1.5e4 N, 1.5e4 N m, 2e4 N, "
            "random initial offsets, 3000 s."
        ),
        "group": [
            {"name": "stress", "episodes": 100, "seed": 3000, "duration": 3000.0,
             "env": _random_env(path="mix", disturbance="mix", disturbance_scale=[2.0, 2.0],
                                perturbation=0.3, tau_limits=[1.5e4, 1.5e4, 2e4])},
        ],
    },
}


# -- suites ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Group:
    """One group of episodes of a suite.

    Attributes
    ----------
    name : str
        Group name (letters, digits, ``_.-``; unique in the suite).
    episodes : int
        Number of episodes (env i is seeded ``seed + i``).
    seed : int
        Seed of the first episode.
    duration : float
        Episode length [s], a whole multiple of :data:`CLASSICAL_DECISION_PERIOD`.
    env : dict
        Scenario-distribution env arguments (keys of :data:`SCENARIO_KEYS`).
    """

    name: str
    episodes: int
    seed: int
    duration: float = DEFAULT_DURATION
    env: dict[str, Any] = field(default_factory=dict)

    @property
    def paper(self) -> bool:
        """Whether the group runs a paper scenario."""
        return str(self.env.get("scenario", "random")).startswith("paper")

    @property
    def seeds(self) -> list[int]:
        """Seed of every episode."""
        return [self.seed + i for i in range(self.episodes)]

    def resolved_env(self) -> dict[str, Any]:
        """The env with the defaults filled in (only the keys a paper case uses)."""
        keys = PAPER_KEYS if self.paper else SCENARIO_KEYS
        defaults = scenario_defaults()
        return {k: _plain(self.env.get(k, defaults[k])) for k in keys}

    def to_dict(self) -> dict[str, Any]:
        """The group in the TOML layout."""
        return {
            "name": self.name,
            "episodes": self.episodes,
            "seed": self.seed,
            "duration": self.duration,
            "env": {k: _plain(v) for k, v in self.env.items()},
        }


@dataclass(frozen=True)
class Suite:
    """A named list of groups.

    Attributes
    ----------
    name : str
        Suite name.
    description : str
        What it tests.
    groups : tuple of Group
        Its groups.
    source : str
        ``"built-in"`` or the TOML file it came from.
    """

    name: str
    description: str
    groups: tuple[Group, ...]
    source: str = "built-in"

    def with_overrides(self, episodes: Optional[int] = None, seed_offset: int = 0) -> "Suite":
        """The suite with every group's episode count replaced and its seed offset.

        Raises
        ------
        ValueError
            For episodes < 1 or beyond the caps (:func:`check_episodes`), or seeds that
        leave [0, 2**64).
        """
        if episodes is not None:
            if isinstance(episodes, bool) or int(episodes) < 1:
                raise ValueError(
                    f"invalid --episodes: got {episodes!r}; allowed: an integer >= 1"
                )
            check_episodes("--episodes", int(episodes),
                           max(g.duration for g in self.groups))
        groups = []
        for i, g in enumerate(self.groups):
            n = g.episodes if episodes is None else int(episodes)
            seed = g.seed + int(seed_offset)
            if seed < 0 or seed + n > _SEED_LIMIT:
                raise ValueError(
                    f"invalid --seed: group[{i}] ({g.name!r}) would be seeded {seed} .. "
                    f"{seed + n - 1}; allowed: seeds in [0, 2**64)"
                )
            groups.append(replace(g, episodes=n, seed=seed))
        return replace(self, groups=tuple(groups))

    def to_dict(self) -> dict[str, Any]:
        """The suite in the TOML layout (plus ``source``)."""
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "group": [g.to_dict() for g in self.groups],
        }


def check_episodes(where: str, episodes: int, duration: float, controllers: int = 1) -> None:
    """Check a group's size against the resource caps, before anything is allocated.

    Parameters
    ----------
    where : str
        The argument or field path for the message (``--episodes``, ``group[1]``).
    episodes : int
        Episodes of the group.
    duration : float
        Episode duration [s].
    controllers : int
        Rows the results are kept for.

    Raises
    ------
    ValueError
        If ``episodes`` exceeds the core's ``max_episodes``, the results would take more
        than :data:`~uuv_gym.commands.limits.MAX_RESULT_BYTES` (the message gives the
        estimate), episodes x duration exceeds
        :data:`~uuv_gym.commands.limits.MAX_EPISODE_SECONDS`, or an episode would be
        more than the core's ``max_episode_steps`` decisions of the shortest decision
        period (:data:`ZERO_DECISION_PERIOD`).
    """
    lim = core_limits()
    group = not where.startswith("--")
    field = f"{where}.episodes" if group else where
    steps_cap = float(lim["max_episode_steps"]) * ZERO_DECISION_PERIOD
    if duration > steps_cap:
        raise ValueError(
            f"invalid {where + '.duration' if group else 'duration'}: got {duration:g} s; "
            f"allowed: at most {steps_cap:g} s ({lim['max_episode_steps']} decisions of "
            f"{ZERO_DECISION_PERIOD:g} s)"
        )
    mem = float(episodes) * controllers * BENCH_BYTES_PER_EPISODE
    cap = min(
        int(lim["max_episodes"]),
        MAX_RESULT_BYTES // (controllers * BENCH_BYTES_PER_EPISODE),
    )
    if episodes > cap:
        raise ValueError(
            f"invalid {field}: got {episodes}; allowed: an integer from 1 to {cap} (the "
            f"results of {episodes:.3g} episodes would take about {format_bytes(mem)}"
            + (f" for {controllers} controllers" if controllers > 1 else "")
            + f"; the cap is {format_bytes(MAX_RESULT_BYTES)})"
        )
    total = float(episodes) * duration
    if total > MAX_EPISODE_SECONDS:
        raise ValueError(
            f"invalid {field} x duration: {episodes} episodes x {duration:g} s = "
            f"{total:.3g} s simulated; allowed: at most {MAX_EPISODE_SECONDS:.3g} s "
            f"({total / 0.1:.3g} control periods per controller)"
        )


def _plain(v: Any) -> Any:
    """Tuples to lists (JSON/TOML-like values)."""
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    return v


def _type_name(v: Any) -> str:
    return type(v).__name__


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_fields(d: Mapping[str, Any], where: str, allowed: Sequence[str]) -> None:
    for k in d:
        if k not in allowed:
            raise ValueError(
                f"{where}{k}: unknown field; allowed: {', '.join(allowed)}"
            )


def _core_config(group: Group, decision_period: float) -> dict[str, Any]:
    steps = _decisions(group.duration, decision_period)
    cfg = dict(group.env)
    cfg["decision_period"] = decision_period
    cfg["max_episode_steps"] = steps
    return cfg


def _decisions(duration: float, decision_period: float) -> int:
    """Decisions per episode, ``duration / decision_period`` (a whole number)."""
    ratio = duration / decision_period
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise ValueError(
            f"duration {duration} s is not a whole multiple of the decision period "
            f"{decision_period} s"
        )
    return n


def suite_from_dict(d: Mapping[str, Any], source: str = "built-in") -> Suite:
    """Validates a suite given in the TOML layout.

    Parameters
    ----------
    d : mapping
        ``name``, ``description`` (optional) and ``group``: a list of tables with
        ``name``, ``episodes``, ``seed`` (default 0), ``duration`` (default 3000 s) and
        ``env`` (default: the env defaults).
    source : str
        Where it came from (prefixed to error messages of files).

    Returns
    -------
    Suite
        The suite; every group's env has been accepted by the core.

    Raises
    ------
    ValueError
        Naming the field, e.g. ``group[1].episodes`` (groups counted from 0).
    """
    pre = "" if source == "built-in" else f"{source}: "
    # TODO(issue 7 merge): _core.parse_suite lands from the config/binding branches; then
    # drop the getattr and the Python validation below (the fallback until then).
    parse = getattr(_core, "parse_suite", None)
    if callable(parse):
        return _suite_from_core(parse, d, source, pre)
    if not isinstance(d, Mapping):
        raise ValueError(f"{pre}expected a table, got {_type_name(d)}")
    _check_fields(d, pre, ("name", "description", "group"))
    name = d.get("name")
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise ValueError(
            f"{pre}name: expected a string of letters, digits and _.- , got {name!r}"
        )
    description = d.get("description", "")
    if not isinstance(description, str):
        raise ValueError(f"{pre}description: expected a string, got {_type_name(description)}")
    raw_groups = d.get("group")
    if not isinstance(raw_groups, list) or not raw_groups:
        raise ValueError(
            f"{pre}group: expected a non-empty array of tables ([[group]]), got "
            f"{raw_groups!r}"
        )
    groups: list[Group] = []
    names: set[str] = set()
    for i, g in enumerate(raw_groups):
        where = f"{pre}group[{i}]"
        if not isinstance(g, Mapping):
            raise ValueError(f"{where}: expected a table, got {_type_name(g)}")
        _check_fields(g, where + ".", ("name", "episodes", "seed", "duration", "env"))
        gname = g.get("name")
        if not isinstance(gname, str) or not _NAME_RE.match(gname):
            raise ValueError(
                f"{where}.name: expected a string of letters, digits and _.- , got {gname!r}"
            )
        if gname in names:
            raise ValueError(f"{where}.name: duplicate group name {gname!r}")
        names.add(gname)
        if "episodes" not in g:
            raise ValueError(f"{where}.episodes: missing (an integer >= 1)")
        episodes = g["episodes"]
        if not _is_int(episodes) or episodes < 1:
            raise ValueError(
                f"{where}.episodes: expected an integer >= 1, got {episodes!r}"
            )
        seed = g.get("seed", 0)
        if not _is_int(seed) or not 0 <= seed < 2**63:
            raise ValueError(f"{where}.seed: expected an integer in [0, 2**63), got {seed!r}")
        duration = g.get("duration", DEFAULT_DURATION)
        if not _is_number(duration) or not math.isfinite(duration) or duration <= 0:
            raise ValueError(f"{where}.duration: expected a number > 0 [s], got {duration!r}")
        duration = float(duration)
        env = g.get("env", {})
        if not isinstance(env, Mapping):
            raise ValueError(f"{where}.env: expected a table, got {_type_name(env)}")
        for k in env:
            if k not in SCENARIO_KEYS:
                why = (
                    "set by the controller under test or by the bench"
                    if k in _core.ENV_ARGS
                    else "not an env argument"
                )
                raise ValueError(
                    f"{where}.env.{k}: unknown field ({why}); allowed: "
                    + ", ".join(SCENARIO_KEYS)
                )
        group = Group(gname, int(episodes), int(seed), duration, _plain(dict(env)))
        _bench_rules(group, where, i, pre)
        try:
            _core.BatchCore(
                "residual", 1, _core_config(group, CLASSICAL_DECISION_PERIOD), group.seed
            )
        except (ValueError, TypeError, OverflowError) as exc:
            raise ValueError(f"{where}.env: {exc}") from None
        groups.append(group)
    return Suite(name, description, tuple(groups), source)


def _bench_rules(group: Group, where: str, index: int, pre: str) -> None:
    """The bench's own rules for a group (not part of the suite type): a whole number of
    classical decisions, the paper duration, and the caps of :func:`check_episodes`."""
    try:
        check_episodes(f"group[{index}]", group.episodes, group.duration)
    except ValueError as exc:
        raise ValueError(f"{pre}{str(exc).removeprefix('invalid ')}") from None
    try:
        _decisions(group.duration, CLASSICAL_DECISION_PERIOD)
    except ValueError:
        raise ValueError(
            f"{where}.duration: expected a whole multiple of "
            f"{CLASSICAL_DECISION_PERIOD:g} s (the classical controllers' decision "
            f"period), got {group.duration!r}"
        ) from None
    if group.paper and group.duration != PAPER_DURATION:
        raise ValueError(
            f"{where}.duration: the paper scenarios always run {PAPER_DURATION:g} s, "
            f"got {group.duration!r}"
        )


def _suite_from_core(
    parse: Callable[[Any], Any], d: Mapping[str, Any], source: str, pre: str
) -> Suite:
    """:func:`suite_from_dict` with the core's validator ``_core.parse_suite`` (field
    paths, types, ranges, caps), plus the bench's own rules."""
    try:
        resolved = parse(_plain(dict(d)) if isinstance(d, Mapping) else d)
    except (ValueError, TypeError, OverflowError) as exc:
        raise ValueError(f"{pre}{exc}") from None
    groups: list[Group] = []
    names: set[str] = set()
    for i, (raw, r) in enumerate(zip(d["group"], resolved["group"])):
        where = f"{pre}group[{i}]"
        gname = str(r["name"])
        if not _NAME_RE.match(gname):
            raise ValueError(
                f"{where}.name: expected a string of letters, digits and _.- , got {gname!r}"
            )
        if gname in names:
            raise ValueError(f"{where}.name: duplicate group name {gname!r}")
        names.add(gname)
        # The env as given (defaults are recorded by Group.resolved_env).
        env = _plain(dict(raw.get("env", {})))
        group = Group(gname, int(r["episodes"]), int(r["seed"]), float(r["duration"]), env)
        _bench_rules(group, where, i, pre)
        groups.append(group)
    return Suite(str(resolved["name"]), str(resolved.get("description", "")),
                 tuple(groups), source)


def load_suite(spec: str) -> Suite:
    """A built-in suite by name, or a suite from a TOML file.

    Parameters
    ----------
    spec : str
        A name of :data:`BUILTIN_SUITES` or a path (ending in ``.toml``, or an existing
        file).

    Raises
    ------
    ValueError
        For an unknown name, a TOML syntax error (naming the file) or an invalid suite
        (naming the field).
    FileNotFoundError
        For a missing ``.toml`` file.
    """
    if spec in BUILTIN_SUITES:
        return suite_from_dict(BUILTIN_SUITES[spec])
    p = Path(spec)
    if spec.endswith(".toml") or p.is_file():
        if not p.is_file():
            raise FileNotFoundError(f"suite file {spec!r} does not exist")
        try:
            with open(p, "rb") as f:
                data = tomllib.load(f)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{spec}: invalid TOML: {exc}") from None
        return suite_from_dict(data, source=spec)
    raise ValueError(
        f"unknown suite {spec!r}; allowed: {', '.join(BUILTIN_SUITES)} or a .toml file"
    )


def describe_suites() -> str:
    """Text description of the built-in suites (``uuv-gym bench --list``)."""
    out = io.StringIO()
    for name, d in BUILTIN_SUITES.items():
        out.write(f"{name}: {d['description']}\n")
        for g in d["group"]:
            env = ", ".join(f"{k}={_fmt_value(v)}" for k, v in g["env"].items())
            out.write(
                f"  [{g['name']}] episodes={g['episodes']} seed={g['seed']} "
                f"duration={g['duration']:g} s\n      {env}\n"
            )
    out.write(
        f"success: not diverged, within the termination bounds, final |y_e| <= "
        f"{SUCCESS_MAX_CROSS_TRACK:g} m and |z_e| <= {SUCCESS_MAX_DEPTH_ERROR:g} m\n"
    )
    return out.getvalue()


def _fmt_value(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt_value(x) for x in v) + "]"
    return str(v)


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
    dp = float(spec.config.get("decision_period", 1.0))
    try:
        steps = _decisions(group.duration, dp)
    except ValueError as exc:
        raise ValueError(f"group {group.name!r}, controller {spec.label!r}: {exc}") from None
    cfg = dict(spec.config)
    cfg.update(group.env)
    cfg["max_episode_steps"] = steps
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
    return max(1, min(size, int(core_limits()["max_envs"])))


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
    if group.paper:
        steps = _decisions(PAPER_DURATION, core.decision_period)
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
                total += _decisions(
                    g.duration, float(s.config.get("decision_period", 1.0))
                ) * chunks_of(g.episodes)
            except ValueError as exc:
                raise ValueError(f"group {g.name!r}, controller {s.label!r}: {exc}") from None
    bar = ProgressBar(total, progress) if progress is not None else None
    out: list[list[EpisodeResults]] = []
    t_all = time.perf_counter()
    for g in suite.groups:
        row: list[EpisodeResults] = []
        for s in specs:
            if bar is not None:
                bar.label = f"{g.name}/{s.label}"
            t0 = time.perf_counter()
            r = run_group(g, s, num_threads, bar.advance if bar is not None else None)
            el = time.perf_counter() - t0
            if timings is not None:
                if bar is not None:
                    bar.clear()
                print(
                    f"bench: {g.name}/{s.label}: {g.episodes} episodes, {r.decisions} "
                    f"decisions of {s.config.get('decision_period', 1.0):g} s in {el:.2f} s",
                    file=timings,
                    flush=True,
                )
            row.append(r)
        out.append(row)
    if bar is not None:
        bar.finish()
    if timings is not None:
        print(
            f"bench: suite {suite.name!r}: {time.perf_counter() - t_all:.2f} s of stepping",
            file=timings,
            flush=True,
        )
    return out


class ProgressBar:
    """A minimal progress bar on a text stream (redrawn in place on a terminal, one line
    per :meth:`clear` otherwise).

    Parameters
    ----------
    total : int
        Units of work.
    stream : text stream
        Where to draw.
    width : int
        Bar width in characters.
    """

    def __init__(self, total: int, stream: TextIO, width: int = 30) -> None:
        self.total = max(1, int(total))
        self.stream = stream
        self.width = width
        self.done = 0
        self.label = ""
        self._t0 = time.perf_counter()
        self._last = 0.0
        try:
            self._tty = bool(stream.isatty())
        except (AttributeError, ValueError):
            self._tty = False

    def _line(self) -> str:
        frac = min(1.0, self.done / self.total)
        fill = int(round(frac * self.width))
        el = time.perf_counter() - self._t0
        return (
            f"[{'#' * fill}{'.' * (self.width - fill)}] {frac * 100:5.1f} % "
            f"{el:6.1f} s  {self.label}"
        )

    def advance(self, k: int = 1) -> None:
        """Adds ``k`` units and redraws (at most every 0.1 s on a terminal)."""
        self.done += int(k)
        if not self._tty:
            return
        now = time.perf_counter()
        if now - self._last >= 0.1 or self.done >= self.total:
            self._last = now
            self.stream.write("\r" + self._line() + "\033[K")
            self.stream.flush()

    def clear(self) -> None:
        """Ends the bar's line (terminal) or prints the current state (other streams),
        so that other output can follow."""
        if self._tty:
            self.stream.write("\r\033[K")
        else:
            self.stream.write(self._line() + "\n")
        self.stream.flush()

    def finish(self) -> None:
        """Draws the final state and ends the line."""
        self.done = max(self.done, self.total)
        self.stream.write(("\r" if self._tty else "") + self._line() + "\n")
        self.stream.flush()


# -- statistics --------------------------------------------------------------------------


def _finite(x: float) -> Optional[float]:
    x = float(x)
    return x if math.isfinite(x) else None


def bootstrap_summary(
    values: NDArray[np.float64],
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> list[dict[str, Any]]:
    """Mean, median and 95 % bootstrap interval of the mean of every column.

    Parameters
    ----------
    values : ndarray, shape (N, M)
        N >= 1 episodes of M metrics (infinite values are allowed: the statistics they
        make infinite or undefined are reported as None).
    resamples : int
        Bootstrap resamples (drawn once, used for every column).
    seed : int
        Seed of ``numpy.random.default_rng``.

    Returns
    -------
    list of dict
        Per column: ``mean``, ``median``, ``ci95`` ([low, high], percentile method) and
        ``non_finite`` (the number of non-finite values).
    """
    x = np.asarray(values, dtype=np.float64)
    n, m = x.shape
    rng = np.random.default_rng(seed)
    means = np.empty((resamples, m))
    chunk = max(1, 2_000_000 // max(1, n))
    alpha = (1.0 - CONFIDENCE) / 2.0
    with np.errstate(over="ignore", invalid="ignore"):
        for a in range(0, resamples, chunk):
            b = min(resamples, a + chunk)
            idx = rng.integers(0, n, size=(b - a, n))
            for j in range(m):
                means[a:b, j] = x[idx, j].mean(axis=1)
        lo = np.percentile(means, 100 * alpha, axis=0)
        hi = np.percentile(means, 100 * (1 - alpha), axis=0)
        mean = x.mean(axis=0)
        median = np.median(x, axis=0)
    out = []
    for j in range(m):
        out.append(
            {
                "mean": _finite(mean[j]),
                "median": _finite(median[j]),
                "ci95": [_finite(lo[j]), _finite(hi[j])],
                "non_finite": int((~np.isfinite(x[:, j])).sum()),
            }
        )
    return out


def _summary(r: EpisodeResults, has_limits: bool) -> dict[str, Any]:
    n = r.metrics.shape[0]
    stats = bootstrap_summary(r.metrics)
    kept = ~r.diverged
    nd = int(kept.sum())
    out: dict[str, Any] = {
        "episodes": n,
        "metrics": dict(zip(METRIC_KEYS, stats)),
        "success_rate": float(r.success.mean()),
        "divergence_rate": float(r.diverged.mean()),
        "out_of_bounds_rate": float(r.out_of_bounds.mean()),
        "saturation_rate": (
            float(r.saturated.sum() / max(1, int(r.samples.sum())))
            if has_limits
            else None
        ),
        "not_diverged": {
            "episodes": nd,
            "metrics": (
                dict(zip(METRIC_KEYS, bootstrap_summary(r.metrics[kept]))) if nd else None
            ),
        },
    }
    return out


def _change(value: Optional[float], ref: Optional[float]) -> Optional[float]:
    if value is None or ref is None or ref == 0:
        return None
    return _finite((value - ref) / ref * 100.0)


def _episodes_json(group: Group, r: EpisodeResults) -> dict[str, Any]:
    d: dict[str, Any] = {"seed": group.seeds}
    for j, k in enumerate(METRIC_KEYS):
        d[k] = [_finite(v) for v in r.metrics[:, j].tolist()]
    d["diverged"] = r.diverged.tolist()
    d["out_of_bounds"] = r.out_of_bounds.tolist()
    d["success"] = r.success.tolist()
    d["t_end"] = [_finite(v) for v in r.t_end.tolist()]
    for j, k in enumerate(("final_xe", "final_ye", "final_ze")):
        d[k] = [_finite(v) for v in r.final_errors[:, j].tolist()]
    d["saturated_samples"] = r.saturated.tolist()
    d["samples"] = r.samples.tolist()
    return d


def versions(with_policy: bool) -> dict[str, str]:
    """Versions of everything a run's numbers depend on."""
    import gymnasium

    import uuv_gym

    v = {
        "uuv_gym": uuv_gym.__version__,
        "core": _core.__version__,
        "numpy": np.__version__,
        "gymnasium": gymnasium.__version__,
        "python": platform.python_version(),
    }
    if with_policy:
        import stable_baselines3
        import torch

        v["stable_baselines3"] = stable_baselines3.__version__
        v["torch"] = str(torch.__version__)
    return v


def build_report(
    suite: Suite,
    specs: Sequence[ControllerSpec],
    results: Sequence[Sequence[EpisodeResults]],
    args: Optional[Mapping[str, Any]] = None,
) -> dict[str, Any]:
    """The content of results.json (deterministic: no timings).

    Parameters
    ----------
    suite : Suite
        The suite that was run (after overrides).
    specs : sequence of ControllerSpec
        The rows.
    results : list of list of EpisodeResults
        From :func:`run_suite`.
    args : mapping, optional
        The command's arguments to record (``suite``, ``controllers``, ``policy``,
        ``episodes``, ``seed``).
    """
    args = dict(args or {})
    groups = []
    for g, row in zip(suite.groups, results):
        has_limits = g.resolved_env().get("tau_limits") is not None
        runs = []
        summaries = [_summary(r, has_limits) for r in row]
        ref = next(
            (s for sp, s in zip(specs, summaries) if sp.label == "opsmc_do"), None
        )
        for sp, r, s in zip(specs, row, summaries):
            for k in METRIC_KEYS:
                s["metrics"][k]["change_vs_opsmc_do_pct"] = (
                    None
                    if ref is None
                    else _change(s["metrics"][k]["mean"], ref["metrics"][k]["mean"])
                )
            cfg = dict(sp.config)
            cfg.update(g.env)
            dp = float(cfg.get("decision_period", 1.0))
            cfg["max_episode_steps"] = _decisions(g.duration, dp)
            runs.append(
                {
                    "controller": sp.label,
                    "spec": sp.info,
                    "mode": sp.mode,
                    "config": _plain(cfg),
                    "decisions": r.decisions,
                    "summary": s,
                    "episodes": _episodes_json(g, r),
                }
            )
        groups.append(
            {
                "name": g.name,
                "episodes": g.episodes,
                "seed": g.seed,
                "duration": g.duration,
                "env": g.resolved_env(),
                "runs": runs,
            }
        )
    return {
        "format": FORMAT,
        "command": _command_line(args),
        "args": args,
        "versions": versions(any(sp.kind == "policy" for sp in specs)),
        "settings": {
            "success_max_cross_track": SUCCESS_MAX_CROSS_TRACK,
            "success_max_depth_error": SUCCESS_MAX_DEPTH_ERROR,
            "classical_decision_period": CLASSICAL_DECISION_PERIOD,
            "zero_decision_period": ZERO_DECISION_PERIOD,
            "bootstrap_resamples": BOOTSTRAP_RESAMPLES,
            "bootstrap_seed": BOOTSTRAP_SEED,
            "confidence": CONFIDENCE,
            "metrics": list(METRIC_KEYS),
        },
        "suite": suite.to_dict(),
        "groups": groups,
    }


def _command_line(args: Mapping[str, Any]) -> str:
    parts = ["uuv-gym", "bench", "--suite", str(args.get("suite", "?"))]
    ctrl = args.get("controllers")
    if ctrl is not None:
        parts += ["--controllers", ",".join(ctrl) if ctrl else "''"]
    for p in args.get("policy") or []:
        parts += ["--policy", str(p)]
    if args.get("episodes") is not None:
        parts += ["--episodes", str(args["episodes"])]
    parts += ["--seed", str(args.get("seed", 0))]
    return " ".join(parts)


# -- outputs -----------------------------------------------------------------------------


def _sci(v: Optional[float]) -> str:
    """Four significant digits, compact exponent (``1.633e4``)."""
    if v is None:
        return "-"
    text = f"{v:.4g}"
    text = re.sub(r"e\+0*(\d)", r"e\1", text)
    return re.sub(r"e-0*(\d)", r"e-\1", text)


def _pct(v: Optional[float]) -> str:
    if v is None:
        return "-"
    if abs(v) < 1e4:
        return f"{v:+.1f} %"
    return ("+" if v > 0 else "") + _sci(v) + " %"


def _rate(rate: float, n: int) -> str:
    return f"{rate * 100:.0f} % ({int(round(rate * n))}/{n})"


def _mean_cell(m: Mapping[str, Any]) -> str:
    """``mean [low, high]``; ``inf`` for a mean made infinite by non-finite episodes."""
    if m["mean"] is None and m.get("non_finite", 0):
        return f"inf ({m['non_finite']} non-finite)"
    return f"{_sci(m['mean'])} [{_sci(m['ci95'][0])}, {_sci(m['ci95'][1])}]"


def format_markdown(report: Mapping[str, Any]) -> str:
    """results.md: per group, a table of means [95 % CI] and rates, one of medians and
    changes against opsmc_do, and (when episodes diverged) one of means over the
    episodes that did not diverge."""
    s = report["suite"]
    v = report["versions"]
    st = report["settings"]
    lines = [
        f"# uuv-gym bench: suite `{s['name']}`",
        "",
        s["description"],
        "",
        f"Command: `{report['command']}`  ",
        "Versions: " + ", ".join(f"{k} {val}" for k, val in v.items()) + "  ",
        f"Success: not diverged, within the termination bounds, final |y_e| <= "
        f"{st['success_max_cross_track']:g} m and |z_e| <= {st['success_max_depth_error']:g} "
        f"m. Intervals: 95 % bootstrap of the mean ({st['bootstrap_resamples']} resamples). "
        "Diverged and out-of-bounds episodes count with their metrics up to their end.",
        "",
    ]
    titles = [METRIC_TITLES[k] for k in METRIC_KEYS]
    for g in report["groups"]:
        env = ", ".join(f"{k}={_fmt_value(val)}" for k, val in g["env"].items())
        n_ep = g["episodes"]
        seeds = (
            f"seed {g['seed']}" if n_ep == 1 else f"seeds {g['seed']}..{g['seed'] + n_ep - 1}"
        )
        lines += [
            f"## {g['name']}",
            "",
            f"{n_ep} episode{'s' if n_ep != 1 else ''} x {g['duration']:g} s, {seeds}; {env}",
            "",
        ]
        sat = any(r["summary"]["saturation_rate"] is not None for r in g["runs"])
        head = ["controller"] + titles + ["success", "diverged", "out of bounds"]
        if sat:
            head.append("saturated")
        lines += ["Mean [95 % CI] over all episodes:", ""]
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "---|" * len(head))
        for r in g["runs"]:
            sm = r["summary"]
            n = sm["episodes"]
            cells = [f"`{r['controller']}`"]
            cells += [_mean_cell(sm["metrics"][k]) for k in METRIC_KEYS]
            cells += [
                _rate(sm["success_rate"], n),
                _rate(sm["divergence_rate"], n),
                _rate(sm["out_of_bounds_rate"], n),
            ]
            if sat:
                sr = sm["saturation_rate"]
                cells.append("-" if sr is None else f"{sr * 100:.1f} %")
            lines.append("| " + " | ".join(cells) + " |")
        lines += ["", "Median (change of the mean vs `opsmc_do`):", ""]
        head2 = ["controller"] + titles
        lines.append("| " + " | ".join(head2) + " |")
        lines.append("|" + "---|" * len(head2))
        for r in g["runs"]:
            sm = r["summary"]
            cells = [f"`{r['controller']}`"]
            for k in METRIC_KEYS:
                m = sm["metrics"][k]
                ch = m["change_vs_opsmc_do_pct"]
                cells.append(_sci(m["median"]) + ("" if ch is None else f" ({_pct(ch)})"))
            lines.append("| " + " | ".join(cells) + " |")
        if any(r["summary"]["divergence_rate"] > 0 for r in g["runs"]):
            lines += [
                "",
                "Mean [95 % CI] over the episodes that did not diverge (a diverging "
                "episode runs until u < 0 or a non-finite state, and its metrics can grow "
                "without bound before that):",
                "",
            ]
            head3 = ["controller", "episodes"] + titles
            lines.append("| " + " | ".join(head3) + " |")
            lines.append("|" + "---|" * len(head3))
            for r in g["runs"]:
                nd = r["summary"]["not_diverged"]
                cells = [f"`{r['controller']}`", str(nd["episodes"])]
                if nd["metrics"] is None:
                    cells += ["-"] * len(METRIC_KEYS)
                else:
                    cells += [_mean_cell(nd["metrics"][k]) for k in METRIC_KEYS]
                lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


CSV_COLUMNS: tuple[str, ...] = (
    "group",
    "controller",
    "metric",
    "episodes",
    "mean",
    "median",
    "ci95_low",
    "ci95_high",
    "non_finite",
    "change_vs_opsmc_do_pct",
    "success_rate",
    "divergence_rate",
    "out_of_bounds_rate",
    "saturation_rate",
    "episodes_not_diverged",
    "mean_not_diverged",
    "median_not_diverged",
    "ci95_low_not_diverged",
    "ci95_high_not_diverged",
)


def format_csv(report: Mapping[str, Any]) -> str:
    """results.csv: one row per group x controller x metric (:data:`CSV_COLUMNS`)."""
    def cell(v: Any) -> Any:
        return "" if v is None else v

    rows: list[list[Any]] = []
    for g in report["groups"]:
        for r in g["runs"]:
            sm = r["summary"]
            nd = sm["not_diverged"]
            for k in METRIC_KEYS:
                m = sm["metrics"][k]
                q = nd["metrics"][k] if nd["metrics"] is not None else None
                rows.append(
                    [
                        g["name"],
                        r["controller"],
                        k,
                        sm["episodes"],
                        cell(m["mean"]),
                        cell(m["median"]),
                        cell(m["ci95"][0]),
                        cell(m["ci95"][1]),
                        m["non_finite"],
                        cell(m["change_vs_opsmc_do_pct"]),
                        sm["success_rate"],
                        sm["divergence_rate"],
                        sm["out_of_bounds_rate"],
                        cell(sm["saturation_rate"]),
                        nd["episodes"],
                        "" if q is None else cell(q["mean"]),
                        "" if q is None else cell(q["median"]),
                        "" if q is None else cell(q["ci95"][0]),
                        "" if q is None else cell(q["ci95"][1]),
                    ]
                )
    return csv_text(CSV_COLUMNS, rows, lineterminator="\n")


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


#: Box plots clip the value axis at this factor above the largest upper quartile (so that
#: diverged episodes with astronomically large metrics do not flatten the boxes).
_PLOT_CLIP = 1e3


def _box_plots(report: Mapping[str, Any], out: OutputDir, dpi: int = 110) -> list[Path]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullLocator

    paths = []
    for g in report["groups"]:
        labels = [r["controller"] for r in g["runs"]]
        fig = Figure(figsize=(3.0 + 2.4 * len(labels), 6.5))
        FigureCanvasAgg(fig)
        # Fixed margins: constrained layout would triple the drawing time.
        fig.subplots_adjust(left=0.07, right=0.98, bottom=0.1, top=0.88, wspace=0.32,
                            hspace=0.42)
        axes = fig.subplots(2, 3)
        for ax, k in zip(axes.flat, METRIC_KEYS):
            data = [
                np.array([x for x in r["episodes"][k] if x is not None], dtype=float)
                for r in g["runs"]
            ]
            ax.boxplot(data, tick_labels=labels, showmeans=True)
            flat = np.concatenate(data) if data else np.zeros(0)
            if flat.size and np.all(flat > 0):
                ax.set_yscale("log")
                ax.yaxis.set_minor_locator(NullLocator())
                q3 = max(float(np.percentile(d, 75)) for d in data if d.size)
                top = q3 * _PLOT_CLIP
                off = int((flat > top).sum())
                if off:
                    ax.set_ylim(top=top)
                    ax.text(0.98, 0.97, f"{off} above the axis", transform=ax.transAxes,
                            ha="right", va="top", fontsize=7, color="tab:red")
            ax.set_title(METRIC_TITLES[k], fontsize=10)
            ax.tick_params(axis="x", labelrotation=20, labelsize=8)
            ax.grid(alpha=0.3, axis="y")
        fig.suptitle(
            f"{report['suite']['name']} / {g['name']}: {g['episodes']} episodes x "
            f"{g['duration']:g} s (triangle: mean)"
        )
        name = f"box_{_safe(g['name'])}.png"
        fig.savefig(out.path(name), dpi=dpi)
        paths.append(out.dest / name)
    return paths


def write_outputs(report: Mapping[str, Any], out_dir: Path, plots: bool = True) -> list[Path]:
    """Writes results.json, results.csv, results.md and (with ``plots``) the box plots,
    all or none (see :class:`uuv_gym.commands.report.OutputDir`).

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    UserError
        If ``out_dir`` or a file in it cannot be written (then none is).
    """
    with OutputDir(out_dir) as out:
        _stage_outputs(report, out, plots)
        return out.commit()


def _stage_outputs(report: Mapping[str, Any], out: OutputDir, plots: bool) -> None:
    """Stage results.json, results.csv, results.md and the box plots in ``out``."""
    out.write_text("results.json", json_text(report))
    out.write_text("results.csv", format_csv(report))
    out.write_text("results.md", format_markdown(report))
    if plots:
        _box_plots(report, out)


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


def run(args: argparse.Namespace) -> int:
    """Run ``uuv-gym bench``.

    Returns
    -------
    int
        The exit status (0; 2 when ``--suite`` is missing).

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
    if args.threads is not None and not 1 <= args.threads <= MAX_THREADS:
        raise UserError(
            f"invalid --threads: got {args.threads}; allowed: an integer from 1 to "
            f"{MAX_THREADS}"
        )
    try:
        suite = load_suite(args.suite).with_overrides(args.episodes, args.seed)
        controllers = _parse_controllers(args.controllers)
        specs = build_specs(controllers, policies)
        for i, g in enumerate(suite.groups):
            check_episodes("--episodes" if args.episodes is not None else f"group[{i}]",
                           g.episodes, g.duration, controllers=len(specs))
    except (ValueError, OSError) as exc:
        raise UserError(one_line(exc)) from None
    out_dir = Path(args.out) if args.out else Path("out") / "bench" / _safe(suite.name)
    plots = not args.no_plots
    if plots:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            print("uuv-gym bench: matplotlib is missing; skipping the box plots "
                  "(install the 'plot' extra)", file=sys.stderr)
            plots = False
    with OutputDir(out_dir) as out:  # fails before the run if --out cannot be written
        try:
            results = run_suite(
                suite,
                specs,
                num_threads=args.threads,
                progress=None if args.no_progress else sys.stderr,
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
        _stage_outputs(report, out, plots)
        paths = out.commit()
    if not args.quiet:
        print(format_markdown(report))
    print(
        f"bench: wrote {', '.join(p.name for p in paths)} to {out_dir} "
        f"({time.perf_counter() - t0:.2f} s in all)",
        file=sys.stderr,
    )
    return 0
