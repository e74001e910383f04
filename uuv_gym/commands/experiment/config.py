"""Experiment files: the TOML layout, the built-in experiments and strict validation.

An experiment file (see :mod:`uuv_gym.commands.experiment` for the full layout) is read
with :mod:`tomllib` and checked as a whole before anything runs: unknown keys, wrong
types, duplicate seeds or trainers and unknown trainers, modes or suites raise a
:class:`~uuv_gym.commands.report.UserError` that names the key path, the value and what
is allowed, e.g. ``tiny.toml: invalid trainer[0].mode: got 'direct'; allowed:
residual, gains``.

The built-in experiments (``tiny``, ``paper-rl``) are TOML files inside this package
(``uuv_gym/commands/experiment/<name>.toml``), read exactly as a user's file;
``baselines/experiments/`` holds copies that a test keeps equal.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

from uuv_gym import _core
from uuv_gym.commands.bench.suites import BUILTIN_SUITES, Suite, load_suite
from uuv_gym.commands.report import UserError, one_line

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the same parser, from PyPI (a dependency there only)
    import tomli as tomllib

__all__ = [
    "BUILTIN_EXPERIMENTS",
    "DEFAULT_SELECT_SEED_OFFSET",
    "Evaluate",
    "Experiment",
    "MAX_SEED",
    "MAX_THREADS",
    "MAX_TIMESTEPS",
    "Select",
    "TrainerBlock",
    "builtin_text",
    "experiment_from_dict",
    "load_experiment",
]

#: Names of the built-in experiments (``<name>.toml`` in this package).
BUILTIN_EXPERIMENTS: tuple[str, ...] = ("tiny", "paper-rl")
#: Default ``select.seed_offset``: added to every group seed of the selection suite, so
#: that its episodes (seeds 101000, ... for ``disturbance``) are none of the evaluation
#: suites' (the built-in suites' seeds start at 0, 1000, 2000 and 3000).
DEFAULT_SELECT_SEED_OFFSET = 100_000
#: Largest training seed (SB3 seeds NumPy's legacy generator, which takes < 2**32).
MAX_SEED = 2**31 - 1
#: Largest training budget of one run [env steps].
MAX_TIMESTEPS = 10**10
#: Largest number of threads per task.
MAX_THREADS = 256
#: Largest ``n_envs``.
MAX_N_ENVS = 4096



@dataclass(frozen=True)
class TrainerBlock:
    """One ``[[trainer]]`` table: a trainer in one mode, trained with several seeds.

    Attributes
    ----------
    id : str
        One of :data:`uuv_gym.commands.training.TRAINERS` (``"sb3:ppo"``, ...).
    mode : str
        ``"residual"`` or ``"gains"``.
    seeds : tuple of int
        Distinct training seeds, one run each.
    timesteps : int
        Training steps of each run (the block's, else ``[train] timesteps``).
    hyperparameters : dict
        Overrides, deep-merged by :func:`~uuv_gym.commands.training.train_one` over
        :func:`~uuv_gym.commands.training.default_hyperparameters`.
    """

    id: str
    mode: str
    seeds: tuple[int, ...]
    timesteps: int
    hyperparameters: dict[str, Any]

    @property
    def label(self) -> str:
        """``<id>-<mode>``, e.g. ``sb3:ppo-residual``."""
        return f"{self.id}-{self.mode}"


@dataclass(frozen=True)
class Evaluate:
    """The ``[evaluate]`` table: suites (after the episode override) and the override."""

    specs: tuple[str, ...]
    suites: tuple[Suite, ...]
    episodes: Optional[int]


@dataclass(frozen=True)
class Select:
    """The ``[select]`` table: the held-out suite on which each (trainer, mode)'s best
    seed is chosen (episodes and seed offset applied)."""

    spec: str
    suite: Suite
    episodes: Optional[int]
    seed_offset: int


@dataclass(frozen=True)
class Experiment:
    """A validated experiment.

    Attributes
    ----------
    name : str
        Letters, digits and ``_.-``.
    description : str
        Free text.
    timesteps : int
        ``[train] timesteps`` (default of every block).
    n_envs : int or None
        ``[train] n_envs`` (None: each trainer's default).
    threads : int
        Threads of each task (torch/JAX, the Rust batch; Ray's ``num_cpus``).
    trainers : tuple of TrainerBlock
        The ``[[trainer]]`` tables, in file order.
    evaluate : Evaluate
        The evaluation suites.
    select : Select or None
        The selection rule's suite, when given.
    source : str
        ``"built-in"`` or the file it came from.
    """

    name: str
    description: str
    timesteps: int
    n_envs: Optional[int]
    threads: int
    trainers: tuple[TrainerBlock, ...]
    evaluate: Evaluate
    select: Optional[Select]
    source: str

    def to_dict(self) -> dict[str, Any]:
        """The resolved experiment (every default filled in, suites as the bench's TOML
        layout after the overrides), as recorded in leaderboard.json."""
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "train": {"timesteps": self.timesteps, "n_envs": self.n_envs,
                      "threads": self.threads},
            "trainer": [
                {"id": t.id, "mode": t.mode, "seeds": list(t.seeds),
                 "timesteps": t.timesteps, "hyperparameters": t.hyperparameters}
                for t in self.trainers
            ],
            "evaluate": {
                "suites": list(self.evaluate.specs),
                "episodes": self.evaluate.episodes,
                "resolved": [_suite_dict(s) for s in self.evaluate.suites],
            },
            "select": None if self.select is None else {
                "suite": self.select.spec,
                "episodes": self.select.episodes,
                "seed_offset": self.select.seed_offset,
                "resolved": _suite_dict(self.select.suite),
            },
        }


def _suite_dict(s: Suite) -> dict[str, Any]:
    """A suite in the TOML layout without its source (the content, not where it lies)."""
    d = s.to_dict()
    del d["source"]
    return d


# -- validation helpers ------------------------------------------------------------------


def _fail(path: str, value: Any, allowed: str) -> UserError:
    return UserError(f"invalid {path}: got {value!r}; allowed: {allowed}")


def _check_keys(table: Any, path: str, allowed: Sequence[str],
                required: Sequence[str] = ()) -> Mapping[str, Any]:
    where = path or "the top level"
    if not isinstance(table, Mapping):
        raise _fail(path, table, "a table")
    for k in table:
        if k not in allowed:
            key = f"{path}.{k}" if path else str(k)
            raise UserError(
                f"unknown key {key!r} in {where}; allowed: {', '.join(allowed)}"
            )
    for k in required:
        if k not in table:
            key = f"{path}.{k}" if path else k
            raise UserError(f"missing key {key!r} in {where}")
    return table


def _int(v: Any, path: str, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise _fail(path, v, f"an integer from {lo} to {hi}")
    return v


def _str(v: Any, path: str, allowed: str = "a string") -> str:
    if not isinstance(v, str):
        raise _fail(path, v, allowed)
    return v


def _choice(v: Any, path: str, choices: Sequence[str]) -> str:
    if not isinstance(v, str) or v not in choices:
        raise _fail(path, v, ", ".join(choices))
    return v


def _load_suite(spec: Any, path: str, base: Optional[Path], episodes: Optional[int],
                seed_offset: int = 0) -> Suite:
    """A built-in suite or a suite file (relative paths from the experiment file's
    folder), with the overrides, every failure a UserError naming ``path``."""
    allowed = f"{', '.join(BUILTIN_SUITES)} or a suite .toml file"
    s = _str(spec, path, allowed)
    resolved = s
    if s not in BUILTIN_SUITES and base is not None and not Path(s).is_absolute():
        resolved = str(base / s)
    try:
        suite = load_suite(resolved)
        return suite.with_overrides(episodes, seed_offset)
    except FileNotFoundError:
        raise _fail(path, s, allowed + " (no such file)") from None
    except ValueError as exc:
        if str(exc).startswith("unknown suite"):
            raise _fail(path, s, allowed) from None
        raise UserError(f"invalid {path} ({s}): {one_line(exc)}") from None


def _training() -> Any:
    """The training module (needs the ``rl`` extra)."""
    try:
        from uuv_gym.commands import training
    except ImportError as exc:
        raise UserError(
            f"cannot load the trainers ({exc}); install the extra: "
            "pip install 'uuv-gym[experiment]'"
        ) from None
    return training


# -- the experiment ----------------------------------------------------------------------


def experiment_from_dict(d: Any, source: str = "built-in",
                         base: Optional[Path] = None) -> Experiment:
    """Validates an experiment given as the parsed TOML.

    Parameters
    ----------
    d : mapping
        The TOML document.
    source : str
        Where it came from (recorded).
    base : Path, optional
        Folder relative suite paths are resolved from (the file's folder).

    Raises
    ------
    UserError
        For the first problem found, naming the key path, the value and what is allowed.
    """
    training = _training()
    top = _check_keys(d, "", ("name", "description", "train", "trainer", "evaluate",
                              "select"), ("name", "train", "trainer", "evaluate"))
    name = _str(top["name"], "name")
    try:
        _core.check_name("name", name)
    except ValueError as e:
        raise UserError(str(e)) from None
    description = _str(top.get("description", ""), "description")

    train = _check_keys(top["train"], "train", ("timesteps", "n_envs", "threads"),
                        ("timesteps",))
    timesteps = _int(train["timesteps"], "train.timesteps", 1, MAX_TIMESTEPS)
    n_envs = (None if "n_envs" not in train
              else _int(train["n_envs"], "train.n_envs", 1, MAX_N_ENVS))
    threads = _int(train.get("threads", 1), "train.threads", 1, MAX_THREADS)

    blocks_raw = top["trainer"]
    if not isinstance(blocks_raw, list) or not blocks_raw:
        raise _fail("trainer", blocks_raw, "one or more [[trainer]] tables")
    blocks: list[TrainerBlock] = []
    seen: dict[tuple[str, str], int] = {}
    for i, raw in enumerate(blocks_raw):
        p = f"trainer[{i}]"
        t = _check_keys(raw, p, ("id", "mode", "seeds", "timesteps", "hyperparameters"),
                        ("id", "mode", "seeds"))
        tid = _choice(t["id"], f"{p}.id", training.TRAINERS)
        mode = _choice(t["mode"], f"{p}.mode", training.TRAIN_MODES)
        if (tid, mode) in seen:
            raise UserError(
                f"invalid {p}: id {tid!r} with mode {mode!r} is already trainer"
                f"[{seen[(tid, mode)]}]; allowed: each (id, mode) once (list its seeds "
                "together)"
            )
        seen[(tid, mode)] = i
        seeds_raw = t["seeds"]
        if not isinstance(seeds_raw, list) or not seeds_raw:
            raise _fail(f"{p}.seeds", seeds_raw, "a non-empty list of distinct integers")
        seeds: list[int] = []
        for j, s in enumerate(seeds_raw):
            v = _int(s, f"{p}.seeds[{j}]", 0, MAX_SEED)
            if v in seeds:
                raise UserError(
                    f"invalid {p}.seeds[{j}]: got {v!r}, a duplicate of {p}.seeds"
                    f"[{seeds.index(v)}]; allowed: distinct integers"
                )
            seeds.append(v)
        ts = (timesteps if "timesteps" not in t
              else _int(t["timesteps"], f"{p}.timesteps", 1, MAX_TIMESTEPS))
        hp = t.get("hyperparameters", {})
        if not isinstance(hp, Mapping):
            raise _fail(f"{p}.hyperparameters", hp, "a table")
        defaults = training.default_hyperparameters(tid, mode)
        _check_keys(hp, f"{p}.hyperparameters", tuple(defaults))
        hp = _plain(hp)
        _check_trainer(training, tid, mode, hp, n_envs, p)
        blocks.append(TrainerBlock(tid, mode, tuple(seeds), ts, hp))

    ev = _check_keys(top["evaluate"], "evaluate", ("suites", "episodes"), ("suites",))
    episodes = (None if "episodes" not in ev
                else _int(ev["episodes"], "evaluate.episodes", 1, 1_000_000))
    specs_raw = ev["suites"]
    if not isinstance(specs_raw, list) or not specs_raw:
        raise _fail("evaluate.suites", specs_raw,
                    "a non-empty list of suite names or .toml files")
    suites: list[Suite] = []
    for j, spec in enumerate(specs_raw):
        suite = _load_suite(spec, f"evaluate.suites[{j}]", base, episodes)
        if any(s.name == suite.name for s in suites):
            raise UserError(
                f"invalid evaluate.suites[{j}]: suite name {suite.name!r} is given twice; "
                "allowed: suites with distinct names"
            )
        suites.append(suite)
    evaluate = Evaluate(tuple(specs_raw), tuple(suites), episodes)

    select: Optional[Select] = None
    if "select" in top:
        sel = _check_keys(top["select"], "select", ("suite", "episodes", "seed_offset"),
                          ("suite",))
        sel_eps = (None if "episodes" not in sel
                   else _int(sel["episodes"], "select.episodes", 1, 1_000_000))
        offset = _int(sel.get("seed_offset", DEFAULT_SELECT_SEED_OFFSET),
                      "select.seed_offset", 0, 2**62)
        sel_suite = _load_suite(sel["suite"], "select.suite", base, sel_eps, offset)
        _check_held_out(sel_suite, suites, offset)
        select = Select(sel["suite"], sel_suite, sel_eps, offset)

    return Experiment(name, description, timesteps, n_envs, threads, tuple(blocks),
                      evaluate, select, source)


#: The package each backend needs, and the extra that installs it.
_BACKEND_PACKAGES: dict[str, tuple[str, str]] = {
    "sb3": ("stable_baselines3", "rl"),
    "sbx": ("sbx", "sbx"),
}


def _check_trainer(training: Any, tid: str, mode: str, hp: Mapping[str, Any],
                   n_envs: Optional[int], path: str) -> None:
    """Checks, before anything runs, that a trainer's backend is installed and that its
    hyperparameter overrides are ones the trainer takes: the keys of ``env`` are env
    arguments, and those of ``model`` (and ``model.policy_kwargs``) arguments of the
    algorithm (and its policy), as :func:`~uuv_gym.commands.training.train_one` will
    check them (the backend is imported for that only when ``model`` is overridden)."""
    import importlib.util

    backend = tid.split(":")[0]
    module, extra = _BACKEND_PACKAGES.get(backend, (backend, "experiment"))
    if importlib.util.find_spec(module) is None:
        raise UserError(
            f"{path}.id {tid!r} needs {module}, which is not installed; install the extra "
            f"with: pip install 'uuv-gym[{extra}]'"
        )
    env = hp.get("env", {})
    if not isinstance(env, Mapping):
        raise _fail(f"{path}.hyperparameters.env", env, "a table of env arguments")
    for k in env:
        if k not in _core.ENV_ARGS:
            raise UserError(
                f"unknown key '{path}.hyperparameters.env.{k}'; allowed: "
                + ", ".join(_core.ENV_ARGS)
            )
    try:
        resolved = training.resolve_hyperparameters(tid, mode, hp, n_envs)
        if "model" in hp:
            b, algo = training.parse_trainer(tid)
            training.model_kwargs(b, algo, resolved["model"], 3)
    except ValueError as exc:
        raise UserError(f"invalid {path}.hyperparameters: {one_line(exc)}") from None


def _check_held_out(sel: Suite, suites: Sequence[Suite], offset: int) -> None:
    """The selection episodes must not be evaluation episodes: a group of the same
    suite and name may not share a seed."""
    for s in suites:
        if s.name != sel.name:
            continue
        for g in sel.groups:
            for h in s.groups:
                if h.name == g.name and set(g.seeds) & set(h.seeds):
                    raise UserError(
                        f"invalid select.seed_offset: got {offset!r}, which makes the "
                        f"selection episodes of group {g.name!r} evaluation episodes of "
                        f"suite {s.name!r}; allowed: an offset that keeps their seeds "
                        f"apart (e.g. {DEFAULT_SELECT_SEED_OFFSET})"
                    )


def _plain(v: Any) -> Any:
    """TOML values as plain JSON values (tables to dicts)."""
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_plain(x) for x in v]
    if not isinstance(v, (str, int, float, bool)):
        # Dates and times are valid TOML but no hyperparameter.
        raise UserError(f"invalid hyperparameter value {v!r}; allowed: strings, numbers, "
                        "booleans, arrays and tables")
    return v


def builtin_text(name: str) -> str:
    """The TOML text of a built-in experiment."""
    if name not in BUILTIN_EXPERIMENTS:
        raise UserError(
            f"unknown experiment {name!r}; allowed: {', '.join(BUILTIN_EXPERIMENTS)} or a "
            ".toml file"
        )
    return (resources.files(__package__) / f"{name}.toml").read_text(encoding="utf-8")


def load_experiment(spec: str) -> Experiment:
    """A built-in experiment by name, or an experiment file.

    Parameters
    ----------
    spec : str
        ``tiny``, ``paper-rl`` or a path to a ``.toml`` file.

    Raises
    ------
    UserError
        For an unknown name, a file that cannot be read, invalid TOML (naming the file)
        or an invalid experiment (naming the key path, the value and what is allowed).
    """
    if spec in BUILTIN_EXPERIMENTS:
        text, source, base = builtin_text(spec), "built-in", None
    else:
        p = Path(spec)
        if not (spec.endswith(".toml") or p.is_file()):
            raise UserError(
                f"unknown experiment {spec!r}; allowed: {', '.join(BUILTIN_EXPERIMENTS)} "
                "or a .toml file"
            )
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise UserError(f"experiment file {spec!r} does not exist") from None
        except UnicodeDecodeError as exc:
            raise UserError(f"{spec}: not UTF-8 text (byte {exc.start})") from None
        except OSError as exc:
            raise UserError(f"{spec}: cannot read: {exc.strerror or exc}") from None
        source, base = spec, p.parent
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{spec}: invalid TOML: {exc}") from None
    try:
        return experiment_from_dict(data, source, base)
    except UserError as exc:
        raise UserError(f"{spec}: {exc}") from None
