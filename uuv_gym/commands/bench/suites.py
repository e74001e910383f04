"""Bench suites: the built-in suites, the TOML layout, validation and overrides.

See :mod:`uuv_gym.commands.bench` for the suites' definitions and the TOML format.
"""

from __future__ import annotations

import io
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Optional

from uuv_gym import _core
from uuv_gym.commands.limits import PAPER_DURATION

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the same parser, from PyPI (a dependency there only)
    import tomli as tomllib

__all__ = [
    "BUILTIN_SUITES",
    "CLASSICAL_DECISION_PERIOD",
    "DEFAULT_DURATION",
    "Group",
    "PAPER_DURATION",
    "PAPER_KEYS",
    "SCENARIO_DEFAULTS",
    "SCENARIO_KEYS",
    "SUCCESS_MAX_CROSS_TRACK",
    "SUCCESS_MAX_DEPTH_ERROR",
    "Suite",
    "ZERO_DECISION_PERIOD",
    "core_config",
    "decisions_per_episode",
    "describe_suites",
    "format_value",
    "load_suite",
    "plain",
    "scenario_defaults",
    "suite_from_dict",
]

#: Success bound on the final |y_e| [m].
SUCCESS_MAX_CROSS_TRACK = 10.0
#: Success bound on the final |z_e| [m].
SUCCESS_MAX_DEPTH_ERROR = 2.0
#: Decision period of the classical controllers' batches [s].
CLASSICAL_DECISION_PERIOD = 10.0
#: Decision period of ``--policy zero`` [s] (the env default).
ZERO_DECISION_PERIOD = 1.0
#: Default group duration [s]: the paper's (the core always runs the paper scenarios
#: for exactly :data:`~uuv_gym.commands.limits.PAPER_DURATION`, and its suite parser
#: requires their groups to say so).
DEFAULT_DURATION = PAPER_DURATION


def plain(v: Any) -> Any:
    """Tuples to lists (JSON/TOML-like values)."""
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if isinstance(v, dict):
        return {str(k): plain(x) for k, x in v.items()}
    return v


def _resolved_group() -> dict[str, Any]:
    """The group the core's suite parser resolves from one without ``seed`` and
    ``env``: its defaults."""
    suite = {"name": "keys", "group": [{"name": "g", "episodes": 1, "duration": 10.0}]}
    group: dict[str, Any] = _core.parse_suite(suite)["group"][0]
    return group


_RESOLVED_GROUP = _resolved_group()
#: Env arguments a group's ``env`` may set (the core's ``SuiteEnv``): the scenario
#: distribution, the actuator limits and the termination bounds (the conditions of the
#: test, not of a controller).
SCENARIO_KEYS: tuple[str, ...] = tuple(_RESOLVED_GROUP["env"])
#: The seed of a group that gives none (the core's default).
_DEFAULT_SEED: int = int(_RESOLVED_GROUP["seed"])
#: Keys that matter for the paper scenarios (the rest is fixed by the paper's case).
PAPER_KEYS: tuple[str, ...] = ("scenario", "tau_limits", "max_cross_track", "max_depth_error")
#: The env defaults of :data:`SCENARIO_KEYS` (``_core.defaults()["env"]``), used to
#: record a group's resolved distribution.
_ENV_DEFAULTS: dict[str, Any] = _core.defaults()["env"]
SCENARIO_DEFAULTS: dict[str, Any] = {k: plain(_ENV_DEFAULTS[k]) for k in SCENARIO_KEYS}


def scenario_defaults() -> dict[str, Any]:
    """The env defaults of :data:`SCENARIO_KEYS` (the core's, ``_core.defaults()``)."""
    return SCENARIO_DEFAULTS


_RANDOM_PATHS = ["polyline", "sinusoid", "helix"]
#: The env's default initial offsets and termination bounds (the core's), which the
#: built-in random suites spell out.
_DEFAULT_OFFSETS: dict[str, Any] = {
    k: SCENARIO_DEFAULTS[k]
    for k in (
        "max_along_offset",
        "max_cross_offset",
        "max_depth_offset",
        "max_heading_error",
        "speed_range",
        "max_cross_track",
        "max_depth_error",
    )
}


#: Termination bounds of the paper groups: effectively none, so that every controller
#: runs the paper's full 3000 s as in the paper and ``uuv-gym reproduce`` (SMC without
#: observer overshoots to |y_e| = 772 m at t = 63 s in Case 1, beyond the env's default
#: bound, and leaves the validity envelope at t = 190 s).
_NO_BOUNDS: dict[str, Any] = {"max_cross_track": 1e6, "max_depth_error": 1e6}


def _random_env(**kw: Any) -> dict[str, Any]:
    env: dict[str, Any] = {"scenario": "random"}
    env.update(kw)
    env.update(plain(_DEFAULT_OFFSETS))
    return env


#: The built-in suites, in the TOML layout (see the module docstring for the table).
BUILTIN_SUITES: dict[str, dict[str, Any]] = {
    "paper": {
        "name": "paper",
        "description": (
            "The paper's two cases (Section 5): Case 1 straight line and Case 2 curve, "
            "Eq. 27 disturbance, nominal plant, the paper's initial state, "
            f"{PAPER_DURATION:g} s; deterministic (one episode each)."
        ),
        "group": [
            {"name": "paper-line", "episodes": 1, "seed": 0, "duration": PAPER_DURATION,
             "env": {"scenario": "paper-line", **_NO_BOUNDS}},
            {"name": "paper-curve", "episodes": 1, "seed": 0, "duration": PAPER_DURATION,
             "env": {"scenario": "paper-curve", **_NO_BOUNDS}},
        ],
    },
    "disturbance": {
        "name": "disturbance",
        "description": (
            "Disturbance rejection: random polyline, sinusoid and helix paths with "
            "Fourier, Gauss-Markov and step disturbances at 0.5-1.5x the paper's "
            f"amplitudes, nominal plant, random initial offsets, {PAPER_DURATION:g} s."
        ),
        "group": [
            {"name": "disturbance", "episodes": 100, "seed": 1000, "duration": PAPER_DURATION,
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
            f"(paired: same seeds), random initial offsets, {PAPER_DURATION:g} s."
        ),
        "group": [
            {"name": "p20", "episodes": 100, "seed": 2000, "duration": PAPER_DURATION,
             "env": _random_env(path=list(_RANDOM_PATHS), disturbance="paper",
                                disturbance_scale=[1.0, 1.0], perturbation=0.2)},
            {"name": "p40", "episodes": 100, "seed": 2000, "duration": PAPER_DURATION,
             "env": _random_env(path=list(_RANDOM_PATHS), disturbance="paper",
                                disturbance_scale=[1.0, 1.0], perturbation=0.4)},
        ],
    },
    "stress": {
        "name": "stress",
        "description": (
            "Stress: every path and disturbance family at 2x the paper's amplitudes, "
            "+-30 % plant perturbation and actuator limits of 1.5e4 N, 1.5e4 N m, 2e4 N, "
            f"random initial offsets, {PAPER_DURATION:g} s."
        ),
        "group": [
            {"name": "stress", "episodes": 100, "seed": 3000, "duration": PAPER_DURATION,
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
        return {k: plain(self.env.get(k, defaults[k])) for k in keys}

    def to_dict(self) -> dict[str, Any]:
        """The group in the TOML layout."""
        return {
            "name": self.name,
            "episodes": self.episodes,
            "seed": self.seed,
            "duration": self.duration,
            "env": {k: plain(v) for k, v in self.env.items()},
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

    def with_overrides(
        self, episodes: Optional[int] = None, seed_offset: int = 0, rows: int = 1
    ) -> "Suite":
        """The suite with every group's episode count replaced and its seed offset,
        validated again by the core (with results kept for ``rows`` rows).

        Raises
        ------
        ValueError
            For episodes or seeds the core's suite parser rejects (beyond the caps, or
            seeds that leave [0, 2**64)), naming the overrides and the field.
        """
        d = self.to_dict()
        del d["source"]
        out = _parse(d, "built-in", episodes, seed_offset, rows)
        return replace(out, source=self.source)

    def to_dict(self) -> dict[str, Any]:
        """The suite in the TOML layout (plus ``source``)."""
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "group": [g.to_dict() for g in self.groups],
        }


def core_config(group: Group, controller_config: Mapping[str, Any]) -> dict[str, Any]:
    """The env arguments of a group run by a controller: the controller's (baseline,
    decision period, ...), the group's scenario keys and ``max_episode_steps`` for the
    group's duration. Raises ``ValueError`` when the duration is not a whole number of
    the controller's decisions."""
    cfg = dict(controller_config)
    cfg.update(group.env)
    dp = float(cfg.get("decision_period", _ENV_DEFAULTS["decision_period"]))
    cfg["max_episode_steps"] = decisions_per_episode(group.duration, dp)
    return cfg


def decisions_per_episode(duration: float, decision_period: float) -> int:
    """Decisions per episode, ``duration / decision_period`` (a whole number)."""
    ratio = duration / decision_period
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise ValueError(
            f"duration {duration} s is not a whole multiple of the decision period "
            f"{decision_period} s"
        )
    return n


def suite_from_dict(d: Mapping[str, Any], source: str = "built-in", rows: int = 1) -> Suite:
    """Validates a suite given in the TOML layout with the core's suite parser
    (``_core.parse_suite``: field paths, types, ranges, the bench's rules and caps).

    Parameters
    ----------
    d : mapping
        ``name``, ``description`` (optional) and ``group``: a list of tables with
        ``name``, ``episodes``, ``seed`` (default 0), ``duration`` (default 3000 s) and
        ``env`` (default: the env defaults).
    source : str
        Where it came from (prefixed to error messages of files).
    rows : int
        Result rows (controllers) kept per episode, for the core's memory cap.

    Returns
    -------
    Suite
        The suite; every group's env as given (the defaults are recorded by
        :meth:`Group.resolved_env`).

    Raises
    ------
    ValueError
        Naming the field, e.g. ``invalid group[1].episodes: got ...; allowed: ...``
        (groups counted from 0).
    """
    return _parse(d, source, None, 0, rows)


def _overridden(d: Any, episodes: Optional[int], seed_offset: int) -> Any:
    """The suite ``d`` (TOML layout, not yet validated) with every group's episode count
    replaced by ``episodes`` (when given) and ``seed_offset`` added to its seed (the
    core's default seed when it gives none). Whatever is not a list of tables, and seeds
    that are no int, stay as they are for the core to reject."""
    if (episodes is None and not seed_offset) or not isinstance(d, Mapping):
        return d
    groups = d.get("group")
    if not isinstance(groups, list):
        return d
    out = []
    for g in groups:
        if isinstance(g, Mapping):
            g = dict(g)
            if episodes is not None:
                g["episodes"] = episodes
            seed = g.get("seed", _DEFAULT_SEED)
            if seed_offset and type(seed) is int:
                g["seed"] = seed + seed_offset
        out.append(g)
    return {**d, "group": out}


def _parse(
    d: Any, source: str, episodes: Optional[int], seed_offset: int, rows: int
) -> Suite:
    """The suite ``d`` with the overrides applied, validated in one call of the core's
    suite parser; errors are prefixed with the file (unless built-in) and the
    overrides."""
    given = ([f"--episodes {episodes}"] if episodes is not None else []) + (
        [f"--seed {seed_offset}"] if seed_offset else [])
    pre = ("" if source == "built-in" else f"{source}: ") + (
        f"{', '.join(given)}: " if given else "")
    d = _overridden(d, episodes, seed_offset)
    try:
        resolved = _core.parse_suite(plain(dict(d)) if isinstance(d, Mapping) else d,
                                     rows=rows)
    except ValueError as exc:
        raise ValueError(f"{pre}{exc}") from None
    groups = tuple(
        # The env as given (defaults are recorded by Group.resolved_env).
        Group(str(r["name"]), int(r["episodes"]), int(r["seed"]), float(r["duration"]),
              plain(dict(raw.get("env", {}))))
        for raw, r in zip(d["group"], resolved["group"])
    )
    return Suite(str(resolved["name"]), str(resolved["description"]), groups, source)


def load_suite(
    spec: str, episodes: Optional[int] = None, seed_offset: int = 0, rows: int = 1
) -> Suite:
    """A built-in suite by name, or a suite from a TOML file, with the command's
    overrides, validated by one call of the core's suite parser.

    Parameters
    ----------
    spec : str
        A name of :data:`BUILTIN_SUITES` or a path (ending in ``.toml``, or an existing
        file).
    episodes : int, optional
        Replaces every group's episode count (``--episodes``).
    seed_offset : int
        Added to every group's seed (``--seed``).
    rows : int
        Result rows (controllers) kept per episode, for the core's memory cap.

    Raises
    ------
    ValueError
        For an unknown name, a TOML syntax error (naming the file) or an invalid suite
        (naming the file, the overrides given and the field).
    FileNotFoundError
        For a missing ``.toml`` file.
    """
    if spec in BUILTIN_SUITES:
        return _parse(BUILTIN_SUITES[spec], "built-in", episodes, seed_offset, rows)
    p = Path(spec)
    if spec.endswith(".toml") or p.is_file():
        if not p.is_file():
            raise FileNotFoundError(f"suite file {spec!r} does not exist (or is not a file)")
        try:
            with open(p, "rb") as f:
                data = tomllib.load(f)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{spec}: invalid TOML: {exc}") from None
        except UnicodeDecodeError as exc:
            raise ValueError(
                f"{spec}: invalid TOML: not UTF-8 text (byte {exc.start})"
            ) from None
        except OSError as exc:
            raise ValueError(
                f"{spec}: cannot read the suite file: {exc.strerror or exc}"
            ) from None
        return _parse(data, spec, episodes, seed_offset, rows)
    raise ValueError(
        f"unknown suite {spec!r}; allowed: {', '.join(BUILTIN_SUITES)} or a .toml file"
    )


def describe_suites() -> str:
    """Text description of the built-in suites (``uuv-gym bench --list``)."""
    out = io.StringIO()
    for name, d in BUILTIN_SUITES.items():
        out.write(f"{name}: {d['description']}\n")
        for g in d["group"]:
            env = ", ".join(f"{k}={format_value(v)}" for k, v in g["env"].items())
            out.write(
                f"  [{g['name']}] episodes={g['episodes']} seed={g['seed']} "
                f"duration={g['duration']:g} s\n      {env}\n"
            )
    out.write(
        f"success: not diverged, within the termination bounds, final |y_e| <= "
        f"{SUCCESS_MAX_CROSS_TRACK:g} m and |z_e| <= {SUCCESS_MAX_DEPTH_ERROR:g} m\n"
    )
    return out.getvalue()


def format_value(v: Any) -> str:


    """A suite value for text: floats with 6 significant digits, lists in brackets."""
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(format_value(x) for x in v) + "]"
    return str(v)
