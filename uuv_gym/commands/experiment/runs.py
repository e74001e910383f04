"""The runs of an experiment: their keys and hashes, the Ray task that trains and
evaluates one, the stored results, the ``opsmc_do`` baseline and fault injection.

A run is one (trainer, mode, seed). Its *configuration* (:func:`run_config`) is
everything its numbers depend on: the package version, trainer, mode, seed, training
steps, ``n_envs``, the trainer's default hyperparameters and the overrides, the training
env id and arguments, and the evaluation and selection suites (their content after the
overrides, not their file names). Its hash is the SHA-256 of that configuration as
canonical JSON, and its folder is ``OUT/runs/<trainer>-<mode>-s<seed>-<hash[:12]>``
(``:`` of the trainer id written ``-``). A run is *done* when its folder holds a
``result.json`` with the same full hash; a rerun skips it. The driver writes a run's
files when its task has finished (the model, its metadata and ``VecNormalize``
statistics, ``curve.csv``, each atomically, then ``result.json``), so an interrupted or
failed run leaves no ``result.json`` and is trained again by the next rerun. The task
returns the files' bytes rather than writing them, so workers on other machines need no
shared file system.

Fault injection (for the tests): when the driver's environment variable
:data:`FAULT_ENV` names a run's key (``sb3:ppo-residual-s1``; the driver passes it on in
the task's arguments), the first attempt of that run trains, writes the
marker file ``.fault-injected`` in the run's folder and ends its worker process with
``os._exit(1)`` before evaluating; Ray retries the task (``max_retries``), and the retry
sees the marker and runs to the end. (The marker needs the output folder on a file
system the workers share, as with a local Ray instance.)
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import time
import traceback
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Mapping, Optional

from uuv_gym.commands.bench.report import episodes_json
from uuv_gym.commands.bench.running import classical_spec, policy_spec, run_suite
from uuv_gym.commands.bench.suites import Suite, suite_from_dict
from uuv_gym.commands.experiment.config import Experiment
from uuv_gym.commands.report import atomic_write, json_text

__all__ = [
    "BASELINE",
    "FAULT_ENV",
    "FAULT_MARKER",
    "RESULT_FORMAT",
    "RunSpec",
    "curve_rows",
    "evaluate_baseline",
    "library_versions",
    "load_result",
    "plan_runs",
    "run_config",
    "run_folder",
    "run_hash",
    "run_task",
    "store_run",
    "task_args",
]

#: Format tag of a run's result.json.
RESULT_FORMAT = "uuv-gym-experiment-run/1"
#: The controller every change is measured against.
BASELINE = "opsmc_do"
#: Environment variable naming the run whose first attempt is made to crash.
FAULT_ENV = "UUV_GYM_FAULT_RUN"
#: Marker file of an injected fault (in the run's folder).
FAULT_MARKER = ".fault-injected"
#: The model files a run keeps (``name="model"`` of ``train_one``), and its curve.
MODEL_FILES: tuple[str, ...] = (
    "model.zip", "model.json", "model.vecnormalize.pkl", "model.train.json",
)
CURVE_FILE = "curve.csv"
RESULT_FILE = "result.json"

#: Distributions whose versions are recorded.
_VERSIONED: tuple[tuple[str, str], ...] = (
    ("uuv_gym", "uuv-gym"),
    ("numpy", "numpy"),
    ("gymnasium", "gymnasium"),
    ("stable_baselines3", "stable-baselines3"),
    ("sbx", "sbx-rl"),
    ("torch", "torch"),
    ("jax", "jax"),
    ("ray", "ray"),
    ("rliable", "rliable"),
)


def library_versions() -> dict[str, Optional[str]]:
    """Versions of uuv-gym and the libraries the numbers depend on (installed
    distributions; ``None`` when one is missing), read without importing them."""
    import platform

    import uuv_gym
    from uuv_gym import _core

    out: dict[str, Optional[str]] = {}
    for key, dist in _VERSIONED:
        if key == "uuv_gym":
            out[key] = uuv_gym.__version__
            out["core"] = _core.__version__
            continue
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = None
    out["python"] = platform.python_version()
    return out


@dataclass(frozen=True)
class RunSpec:
    """One run of an experiment.

    Attributes
    ----------
    trainer, mode : str
        Trainer id and action mode.
    seed : int
        Training seed.
    config : dict
        The resolved configuration (:func:`run_config`).
    hash : str
        Its SHA-256 (hex).
    """

    trainer: str
    mode: str
    seed: int
    config: dict[str, Any]
    hash: str

    @property
    def key(self) -> str:
        """``<trainer>-<mode>-s<seed>``, e.g. ``sb3:ppo-residual-s0`` (labels,
        :data:`FAULT_ENV`)."""
        return f"{self.trainer}-{self.mode}-s{self.seed}"

    @property
    def label(self) -> str:
        """``<trainer>-<mode>`` of its (trainer, mode) group."""
        return f"{self.trainer}-{self.mode}"

    @property
    def dirname(self) -> str:
        """The run's folder under ``OUT/runs``."""
        return f"{self.key.replace(':', '-')}-{self.hash[:12]}"


def _suite_content(s: Suite) -> dict[str, Any]:
    d = s.to_dict()
    del d["source"]
    return d


def run_config(exp: Experiment, trainer: str, mode: str, seed: int, timesteps: int,
               overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The resolved configuration of one run (what its hash covers)."""
    import uuv_gym
    from uuv_gym.commands import training

    return {
        "format": RESULT_FORMAT,
        "uuv_gym": uuv_gym.__version__,
        "trainer": trainer,
        "mode": mode,
        "seed": seed,
        "timesteps": timesteps,
        "n_envs": exp.n_envs,
        "default_hyperparameters": training.default_hyperparameters(trainer, mode),
        "hyperparameters": dict(overrides),
        "env_id": training.env_id(mode),
        "env_kwargs": training.train_env_kwargs(mode),
        "evaluate": [_suite_content(s) for s in exp.evaluate.suites],
        "select": None if exp.select is None else _suite_content(exp.select.suite),
    }


def run_hash(config: Mapping[str, Any]) -> str:
    """SHA-256 of ``config`` as canonical JSON (sorted keys, no spaces)."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def plan_runs(exp: Experiment) -> list[RunSpec]:
    """Every run of the experiment, in file order (blocks, then their seeds)."""
    runs = []
    for b in exp.trainers:
        for seed in b.seeds:
            cfg = run_config(exp, b.id, b.mode, seed, b.timesteps, b.hyperparameters)
            runs.append(RunSpec(b.id, b.mode, seed, cfg, run_hash(cfg)))
    return runs


def load_result(out: Path, run: RunSpec) -> Optional[dict[str, Any]]:
    """The stored result of a run, or ``None`` when it is not done (no result.json, a
    different hash, or a file that cannot be read)."""
    p = out / "runs" / run.dirname / RESULT_FILE
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("format") != RESULT_FORMAT:
        return None
    if data.get("hash") != run.hash:
        return None
    return data


# -- the baseline ------------------------------------------------------------------------


def evaluate_baseline(suite: Suite, num_threads: Optional[int] = None) -> dict[str, Any]:
    """Per-episode results of :data:`BASELINE` on every group of a suite (deterministic:
    the classical controller with zero residuals).

    Returns
    -------
    dict
        Group name -> the bench's per-episode record (``seed``, the six metrics,
        ``diverged``, ...).
    """
    results = run_suite(suite, [classical_spec(BASELINE)], num_threads=num_threads)
    return {g.name: episodes_json(g, row[0]) for g, row in zip(suite.groups, results)}


# -- the task ----------------------------------------------------------------------------


def task_args(exp: Experiment, run: RunSpec, out: Path) -> dict[str, Any]:
    """The argument of :func:`run_task` for one run (plain data; ``fault`` is set when
    the driver's :data:`FAULT_ENV` names the run)."""
    return {
        "key": run.key,
        "dirname": run.dirname,
        "hash": run.hash,
        "config": run.config,
        "threads": exp.threads,
        "out": str(out.resolve()),
        "fault": os.environ.get(FAULT_ENV) == run.key,
    }


def _evaluate(policy: Any, label: str, suite: Suite, threads: int) -> dict[str, Any]:
    spec = policy_spec(policy, label=label)
    results = run_suite(suite, [spec], num_threads=threads)
    return {g.name: episodes_json(g, row[0]) for g, row in zip(suite.groups, results)}


def _inject_fault(args: Mapping[str, Any]) -> None:
    """``os._exit(1)`` on the first attempt of the run named by :data:`FAULT_ENV`."""
    if not args.get("fault"):
        return
    marker = Path(args["out"]) / "runs" / args["dirname"] / FAULT_MARKER
    if marker.exists():
        return
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text(f"{args['key']}: first attempt ended by {FAULT_ENV}\n")
    os._exit(1)


def run_task(args: Mapping[str, Any]) -> dict[str, Any]:
    """Trains one run, evaluates it on the suites and returns its result and files
    (the Ray task; also callable directly).

    An exception of the run (a trainer's ``ValueError``, a diverging loss, ...) is
    returned rather than raised, so that one failed run does not cancel the others; a
    worker that dies is Ray's to retry.

    Parameters
    ----------
    args : mapping
        From :func:`task_args`.

    Returns
    -------
    dict
        ``result``: the content of result.json; ``files``: file name -> bytes (the
        model, its metadata and statistics, curve.csv); or ``error``: the exception's
        type and message, and ``traceback``.
    """
    try:
        return _run(args)
    except Exception as exc:  # noqa: BLE001 - reported by the driver, with the run's key
        return {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}


def _run(args: Mapping[str, Any]) -> dict[str, Any]:
    from uuv_gym.commands.training import train_one
    from uuv_gym.policy import load_policy

    cfg = args["config"]
    threads = int(args["threads"])
    tmp = Path(tempfile.mkdtemp(prefix="uuv-gym-run-"))
    try:
        tr = train_one(
            cfg["trainer"], cfg["mode"], int(cfg["seed"]), int(cfg["timesteps"]), tmp,
            name="model", n_envs=cfg["n_envs"], hyperparameters=cfg["hyperparameters"],
            threads=threads, progress=False, curve_png=False,
        )
        _inject_fault(args)
        t0 = time.perf_counter()
        policy = load_policy(tr.model_path)
        evaluation = {}
        for d in cfg["evaluate"]:
            suite = suite_from_dict(d)
            evaluation[suite.name] = _evaluate(policy, args["key"], suite, threads)
        select = None
        if cfg["select"] is not None:
            select = _evaluate(policy, args["key"], suite_from_dict(cfg["select"]), threads)
        eval_seconds = time.perf_counter() - t0
        files: dict[str, bytes] = {}
        model_dir = tr.model_path.parent
        for name in (*MODEL_FILES, CURVE_FILE):
            src = (tmp if name == CURVE_FILE else model_dir) / name
            if src.is_file():
                files[name] = src.read_bytes()
        if "model.zip" not in files or "model.json" not in files:
            raise RuntimeError(
                f"{args['key']}: train_one did not save model.zip and model.json in {tmp}"
            )
        result = {
            "format": RESULT_FORMAT,
            "key": args["key"],
            "hash": args["hash"],
            "trainer": cfg["trainer"],
            "mode": cfg["mode"],
            "seed": cfg["seed"],
            "timesteps": int(tr.timesteps),
            "hyperparameters": tr.hyperparameters,
            "config": cfg,
            "versions": library_versions(),
            "wall_seconds": {"train": float(tr.wall_seconds), "evaluate": eval_seconds},
            "files": sorted(files),
            "evaluation": evaluation,
            "select": select,
        }
        return {"result": result, "files": files}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def store_run(out: Path, run: RunSpec, returned: Mapping[str, Any]) -> dict[str, Any]:
    """Writes a finished run's files into its folder, each atomically, result.json
    last; returns the result."""
    folder = out / "runs" / run.dirname
    for name, data in sorted(returned["files"].items()):
        atomic_write(folder / name, data)
    result: dict[str, Any] = returned["result"]
    atomic_write(folder / RESULT_FILE, json_text(result))
    return result


def run_folder(out: Path, run: RunSpec) -> Path:
    """The folder of a run."""
    return out / "runs" / run.dirname


def curve_rows(out: Path, run: RunSpec) -> list[tuple[float, float, float]]:
    """The run's learning curve from its curve.csv: (timesteps, episode return, IAE y_e
    per step) per finished training episode; empty when the file is missing."""
    import csv

    p = run_folder(out, run) / CURVE_FILE
    try:
        text = p.read_text(encoding="utf-8")
    except OSError:
        return []
    rows: list[tuple[float, float, float]] = []
    reader = csv.reader(text.splitlines())
    next(reader, None)
    for r in reader:
        if len(r) >= 3:
            try:
                rows.append((float(r[0]), float(r[1]), float(r[2])))
            except ValueError:
                continue
    return rows
