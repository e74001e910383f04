"""Bench suites: the built-in suites, the TOML layout, validation and overrides.

See :mod:`uuv_gym.commands.bench` for the suites' definitions and the TOML format.
"""

from __future__ import annotations

import io
import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence

from uuv_gym import _core
from uuv_gym.commands.limits import (
    BENCH_BYTES_PER_EPISODE,
    MAX_EPISODE_SECONDS,
    MAX_RESULT_BYTES,
    PAPER_DURATION,
    core_limits,
    format_bytes,
)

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
    "check_episodes",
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
#: for exactly :data:`~uuv_gym.commands.limits.PAPER_DURATION`).
DEFAULT_DURATION = PAPER_DURATION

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
    return {k: plain(env[k]) for k in SCENARIO_KEYS}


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
            "amplitudes, nominal plant, random initial offsets, 3000 s."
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
            "(paired: same seeds), random initial offsets, 3000 s."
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
            "random initial offsets, 3000 s."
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


def plain(v: Any) -> Any:
    """Tuples to lists (JSON/TOML-like values)."""
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if isinstance(v, dict):
        return {str(k): plain(x) for k, x in v.items()}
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


def core_config(group: Group, decision_period: float) -> dict[str, Any]:


    """The env arguments of a group with ``decision_period`` and ``max_episode_steps``."""
    steps = decisions_per_episode(group.duration, decision_period)
    cfg = dict(group.env)
    cfg["decision_period"] = decision_period
    cfg["max_episode_steps"] = steps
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
        group = Group(gname, int(episodes), int(seed), duration, plain(dict(env)))
        _bench_rules(group, where, i, pre)
        try:
            _core.BatchCore(
                "residual", 1, core_config(group, CLASSICAL_DECISION_PERIOD), group.seed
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
        decisions_per_episode(group.duration, CLASSICAL_DECISION_PERIOD)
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
        resolved = parse(plain(dict(d)) if isinstance(d, Mapping) else d)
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
        env = plain(dict(raw.get("env", {})))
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
