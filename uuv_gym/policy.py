"""Trained policies on disk: saving them from the training scripts, loading them for
``uuv-gym bench --policy``.

A policy saved by :func:`save_policy` under the name ``<name>`` is three files side by
side:

``<name>.zip``
    The Stable-Baselines3 or SBX model (``PPO``, ``SAC`` or ``TD3``, ``model.save``).
``<name>.json``
    Metadata, a JSON object with the keys

    ========================  ============================================================
    ``backend``               ``"sb3"`` (Stable-Baselines3, torch) or ``"sbx"`` (SBX,
                              JAX); files without it are ``"sb3"``
    ``algo``                  ``"ppo"``, ``"sac"`` or ``"td3"``
    ``trainer``               ``"<backend>:<algo>"`` (optional, written by
                              :func:`save_policy`)
    ``env_id``                ``"uuv_gym/TrackResidual-v0"`` or ``"uuv_gym/TrackGains-v0"``
                              (``"uuv_gym/TrackDirect-v0"`` loads too)
    ``mode``                  ``"residual"`` or ``"gains"`` (``"direct"``), the id's mode
    ``env_kwargs``            the training env's constructor arguments (action scaling,
                              decision period, baseline, reward weights, scenario
                              distribution ...)
    ``vecnormalize``          file name of the ``VecNormalize`` statistics (relative to
                              the JSON file), or ``null`` when the model was trained on
                              raw observations
    ``timesteps``, ``seed``   training steps and seed (informational)
    ========================  ============================================================
``<name>.vecnormalize.pkl``
    ``VecNormalize.save`` of the training wrapper (optional).

:func:`load_policy` accepts ``<name>``, ``<name>.zip`` or ``<name>.json`` and returns a
:class:`Policy` whose :meth:`Policy.act` maps a batch of raw observations (as the core
returns them) to deterministic actions, normalising the observations with the saved
``VecNormalize`` itself (unpickled without a VecEnv, ``training=False``, its
``normalize_obs``). Loading unpickles files (the model zip and the statistics), so only
load policies from trusted sources.

This module needs the ``rl`` extra (``stable-baselines3``), and ``sbx-rl`` for SBX
models; they are imported only when a policy is saved or loaded.
"""

from __future__ import annotations

import json
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Union

import numpy as np
from numpy.typing import NDArray

from uuv_gym.envs import MODES

__all__ = [
    "ALGOS",
    "BACKENDS",
    "ObsNormalizer",
    "Policy",
    "PolicyMetadata",
    "load_policy",
    "model_class",
    "policy_paths",
    "renamed_policy_files",
    "save_policy",
]

#: Supported algorithms (metadata ``algo``).
ALGOS: tuple[str, ...] = ("ppo", "sac", "td3")

#: Supported backends (metadata ``backend``): Stable-Baselines3 (torch) and SBX (JAX).
BACKENDS: tuple[str, ...] = ("sb3", "sbx")

PathLike = Union[str, Path]


def model_class(backend: str, algo: str) -> Any:
    """The model class of a backend and algorithm (imports SB3 or SBX).

    Raises
    ------
    ValueError
        For an unknown backend or algorithm.
    ImportError
        When the backend's package is not installed (the message says how to get it).
    """
    if backend not in BACKENDS:
        raise ValueError(
            f"invalid backend: got {backend!r}; allowed: " + ", ".join(repr(b) for b in BACKENDS)
        )
    if algo not in ALGOS:
        raise ValueError(
            f"invalid algo: got {algo!r}; allowed: " + ", ".join(repr(a) for a in ALGOS)
        )
    if backend == "sb3":
        import stable_baselines3 as sb3

        return {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[algo]
    try:
        import sbx
    except ImportError as exc:
        raise ImportError(
            f"SBX models need the sbx extra (pip install 'uuv-gym[sbx]'): {exc}"
        ) from exc
    return {"ppo": sbx.PPO, "sac": sbx.SAC, "td3": sbx.TD3}[algo]


def policy_paths(path: PathLike) -> tuple[Path, Path, Path]:
    """The model, metadata and default statistics files of a policy name.

    Parameters
    ----------
    path : str or Path
        ``<name>``, ``<name>.zip`` or ``<name>.json``.

    Returns
    -------
    zip_path, json_path, vecnormalize_path : Path
        ``<name>.zip``, ``<name>.json``, ``<name>.vecnormalize.pkl``.
    """
    p = Path(path)
    if p.suffix in (".zip", ".json"):
        p = p.with_suffix("")
    return (
        p.with_name(p.name + ".zip"),
        p.with_name(p.name + ".json"),
        p.with_name(p.name + ".vecnormalize.pkl"),
    )


def _jsonable(value: Any, where: str) -> Any:
    """Converts tuples and NumPy scalars/arrays to JSON types; rejects anything else."""
    if isinstance(value, (bool, str)) or value is None:
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, np.ndarray):
        return [_jsonable(v, where) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_jsonable(v, where) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v, f"{where}[{k!r}]") for k, v in value.items()}
    raise ValueError(
        f"invalid {where}: got {type(value).__name__} {value!r}; allowed: JSON values "
        "(numbers, strings, booleans, None, lists, dicts)"
    )


@dataclass(frozen=True)
class PolicyMetadata:
    """Contents of a policy's ``<name>.json`` (see the module docstring)."""

    algo: str
    env_id: str
    mode: str
    env_kwargs: dict[str, Any]
    vecnormalize: Optional[str]
    timesteps: Optional[int]
    seed: Optional[int]
    backend: str = "sb3"

    @property
    def trainer(self) -> str:
        """``"<backend>:<algo>"``."""
        return f"{self.backend}:{self.algo}"

    @staticmethod
    def from_dict(d: Mapping[str, Any], source: str) -> "PolicyMetadata":
        """Validates a metadata dict.

        Raises
        ------
        ValueError
            Naming ``source`` and the offending field.
        """
        if not isinstance(d, Mapping):
            raise ValueError(f"{source}: expected a JSON object, got {type(d).__name__}")
        required = ("algo", "env_id", "env_kwargs")
        known = required + ("mode", "vecnormalize", "timesteps", "seed", "backend", "trainer")
        for k in d:
            if k not in known:
                raise ValueError(
                    f"{source}: unknown field {k!r}; allowed: {', '.join(known)}"
                )
        for k in required:
            if k not in d:
                raise ValueError(f"{source}: missing field {k!r}")
        algo = d["algo"]
        if algo not in ALGOS:
            raise ValueError(
                f"{source}: invalid algo: got {algo!r}; allowed: "
                + ", ".join(repr(a) for a in ALGOS)
            )
        backend = d.get("backend", "sb3")
        if backend not in BACKENDS:
            raise ValueError(
                f"{source}: invalid backend: got {backend!r}; allowed: "
                + ", ".join(repr(b) for b in BACKENDS)
            )
        trainer = d.get("trainer", f"{backend}:{algo}")
        if trainer != f"{backend}:{algo}":
            raise ValueError(
                f"{source}: invalid trainer: got {trainer!r}; backend {backend!r} and algo "
                f"{algo!r} make {backend + ':' + algo!r}"
            )
        env_id = d["env_id"]
        if env_id not in MODES:
            raise ValueError(
                f"{source}: invalid env_id: got {env_id!r}; allowed: "
                + ", ".join(repr(m) for m in MODES)
            )
        mode = d.get("mode", MODES[env_id])
        if mode != MODES[env_id]:
            raise ValueError(
                f"{source}: invalid mode: got {mode!r}; env_id {env_id!r} has mode "
                f"{MODES[env_id]!r}"
            )
        env_kwargs = d["env_kwargs"]
        if not isinstance(env_kwargs, Mapping):
            raise ValueError(
                f"{source}: invalid env_kwargs: got {type(env_kwargs).__name__}; "
                "allowed: an object of env constructor arguments"
            )
        vn = d.get("vecnormalize")
        if vn is not None and not isinstance(vn, str):
            raise ValueError(
                f"{source}: invalid vecnormalize: got {vn!r}; allowed: a file name or null"
            )
        ints: dict[str, Optional[int]] = {}
        for k in ("timesteps", "seed"):
            v = d.get(k)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int)):
                raise ValueError(f"{source}: invalid {k}: got {v!r}; allowed: an integer")
            ints[k] = v
        return PolicyMetadata(
            algo=str(algo),
            env_id=str(env_id),
            mode=str(mode),
            env_kwargs=dict(env_kwargs),
            vecnormalize=vn,
            timesteps=ints["timesteps"],
            seed=ints["seed"],
            backend=str(backend),
        )

    def to_dict(self) -> dict[str, Any]:
        """The JSON object written to ``<name>.json``."""
        return {
            "backend": self.backend,
            "trainer": self.trainer,
            "algo": self.algo,
            "env_id": self.env_id,
            "mode": self.mode,
            "env_kwargs": _jsonable(self.env_kwargs, "env_kwargs"),
            "vecnormalize": self.vecnormalize,
            "timesteps": self.timesteps,
            "seed": self.seed,
        }


class ObsNormalizer:
    """Observation normalisation by a saved ``VecNormalize`` (without its VecEnv).

    Calling it is ``VecNormalize.normalize_obs`` of the wrapped object, which reads the
    statistics and never updates them.

    Parameters
    ----------
    vecnormalize : stable_baselines3.common.vec_env.VecNormalize
        Unpickled (``venv`` None; :meth:`load` sets ``training=False``) or live
        statistics (wrapped as they are, not copied).
    source : str
        For error messages.

    Raises
    ------
    ValueError
        For an object that is not a ``VecNormalize`` or dict observation statistics
        (not used by uuv-gym).
    """

    def __init__(self, vecnormalize: Any, source: str = "VecNormalize") -> None:
        from stable_baselines3.common.vec_env import VecNormalize

        if not isinstance(vecnormalize, VecNormalize):
            raise ValueError(
                f"{source}: not VecNormalize statistics (got {type(vecnormalize).__name__})"
            )
        if isinstance(vecnormalize.obs_rms, dict):
            raise ValueError(f"{source}: dict observation spaces are not supported")
        self.vecnormalize: Any = vecnormalize

    @staticmethod
    def from_vecnormalize(vn: Any, source: str = "VecNormalize") -> "ObsNormalizer":
        """Wraps a ``VecNormalize`` (loaded or live); see the class."""
        return ObsNormalizer(vn, source)

    @staticmethod
    def load(path: PathLike) -> "ObsNormalizer":
        """Unpickles a ``VecNormalize.save`` file: ``VecNormalize.load`` without its
        ``set_venv``, which needs a VecEnv (``normalize_obs`` does not)."""
        with open(path, "rb") as f:
            vn = pickle.load(f)
        norm = ObsNormalizer(vn, str(path))
        vn.training = False
        return norm

    @property
    def norm_obs(self) -> bool:
        """Whether observations are normalised at all."""
        return bool(self.vecnormalize.norm_obs)

    @property
    def mean(self) -> NDArray[np.float64]:
        """Running mean of the observations (``obs_rms.mean``)."""
        return np.asarray(self.vecnormalize.obs_rms.mean, dtype=np.float64)

    @property
    def var(self) -> NDArray[np.float64]:
        """Running variance of the observations (``obs_rms.var``)."""
        return np.asarray(self.vecnormalize.obs_rms.var, dtype=np.float64)

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        """``VecNormalize.normalize_obs(obs)`` (a new array)."""
        out: NDArray[np.float32] = self.vecnormalize.normalize_obs(obs)
        return out


class Policy:
    """A loaded policy: deterministic actions from raw observations.

    Parameters
    ----------
    model : stable_baselines3 or sbx BaseAlgorithm
        The model.
    metadata : PolicyMetadata
        Its metadata.
    normalizer : ObsNormalizer, optional
        Observation statistics (None: raw observations).
    name : str
        Label (the file stem).
    path : Path, optional
        The model file.
    """

    def __init__(
        self,
        model: Any,
        metadata: PolicyMetadata,
        normalizer: Optional[ObsNormalizer],
        name: str,
        path: Optional[Path] = None,
    ) -> None:
        self.model = model
        self.metadata = metadata
        self.normalizer = normalizer
        self.name = name
        self.path = path
        obs_shape = getattr(model.observation_space, "shape", None)
        act_shape = getattr(model.action_space, "shape", None)
        if not obs_shape or not act_shape or len(obs_shape) != 1 or len(act_shape) != 1:
            raise ValueError(
                f"policy {name!r}: expected flat Box observation and action spaces, got "
                f"{model.observation_space} and {model.action_space}"
            )
        self.obs_dim: int = int(obs_shape[0])
        self.act_dim: int = int(act_shape[0])
        if normalizer is not None and normalizer.norm_obs and normalizer.mean.shape != (
            self.obs_dim,
        ):
            raise ValueError(
                f"policy {name!r}: VecNormalize statistics have shape "
                f"{normalizer.mean.shape}, the model's observations ({self.obs_dim},)"
            )

    @property
    def mode(self) -> str:
        """Action mode: ``"residual"``, ``"gains"`` (or ``"direct"``)."""
        return self.metadata.mode

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """The training env's constructor arguments (a copy)."""
        return dict(self.metadata.env_kwargs)

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        """Deterministic actions for a batch of raw observations.

        Parameters
        ----------
        obs : ndarray of float32, shape (N, obs_dim)
            Observations as the core returns them.

        Returns
        -------
        ndarray of float32, shape (N, act_dim)
            Actions (within [-1, 1], as SB3's ``predict`` returns them).

        Raises
        ------
        ValueError
            For a wrong observation shape.
        """
        o = np.asarray(obs, dtype=np.float32)
        if o.ndim != 2 or o.shape[1] != self.obs_dim:
            raise ValueError(
                f"policy {self.name!r}: observations have shape {o.shape}; expected "
                f"(N, {self.obs_dim})"
            )
        if self.normalizer is not None:
            o = self.normalizer(o)
        actions, _ = self.model.predict(o, deterministic=True)
        a = np.asarray(actions, dtype=np.float32).reshape(o.shape[0], self.act_dim)
        return np.ascontiguousarray(a)

    def __repr__(self) -> str:
        return (
            f"Policy({self.name!r}, {self.metadata.trainer}, {self.metadata.env_id}, "
            f"normalized={self.normalizer is not None})"
        )


def renamed_policy_files(path: PathLike, name: str) -> dict[str, bytes]:
    """The files of a saved policy under another name, for copying it: ``<name>.zip``,
    ``<name>.json`` (with its ``vecnormalize`` entry renamed to follow) and
    ``<name>.vecnormalize.pkl`` when the policy has statistics.

    Parameters
    ----------
    path : str or Path
        The policy (``<old>``, ``<old>.zip`` or ``<old>.json``).
    name : str
        The new name (a file name without folder or suffix).

    Returns
    -------
    dict
        File name -> content, in the order zip, statistics, metadata.

    Raises
    ------
    FileNotFoundError
        When a file of the policy is missing.
    """
    zip_path, json_path, _ = policy_paths(path)
    meta = json.loads(json_path.read_text(encoding="utf-8"))
    files = {f"{name}.zip": zip_path.read_bytes()}
    if meta.get("vecnormalize"):
        files[f"{name}.vecnormalize.pkl"] = (json_path.parent / meta["vecnormalize"]).read_bytes()
        meta["vecnormalize"] = f"{name}.vecnormalize.pkl"
    files[f"{name}.json"] = (json.dumps(meta, indent=2, sort_keys=True) + "\n").encode("utf-8")
    return files


def save_policy(
    model: Any,
    vecnormalize: Any,
    path: PathLike,
    env_id: str,
    env_kwargs: Mapping[str, Any],
    algo: Optional[str] = None,
    timesteps: Optional[int] = None,
    seed: Optional[int] = None,
    backend: Optional[str] = None,
) -> Path:
    """Saves a trained model with its observation statistics and metadata.

    Parameters
    ----------
    model : SB3 or SBX PPO, SAC or TD3
        The trained model.
    vecnormalize : VecNormalize, VecEnv or None
        The training ``VecNormalize`` (or a VecEnv wrapping one; searched with
        ``unwrap_vec_normalize``); None or a VecEnv without one saves no statistics.
    path : str or Path
        ``<name>`` or ``<name>.zip``; writes ``<name>.zip``, ``<name>.json`` and (with
        statistics) ``<name>.vecnormalize.pkl``.
    env_id : str
        Id of the training env.
    env_kwargs : mapping
        Its constructor arguments (JSON values; tuples become lists).
    algo : str, optional
        ``"ppo"``, ``"sac"`` or ``"td3"``; default from the model's class name.
    timesteps : int, optional
        Training steps; default ``model.num_timesteps``.
    seed : int, optional
        Training seed; default ``model.seed``.
    backend : str, optional
        ``"sb3"`` or ``"sbx"``; default from the model's module (``sbx.*`` is SBX).

    Returns
    -------
    Path
        The model file ``<name>.zip``.

    Raises
    ------
    ValueError
        For an unknown backend, algo or env id, or env_kwargs that are not JSON values.
    """
    zip_path, json_path, vn_path = policy_paths(path)
    if algo is None:
        algo = type(model).__name__.lower()
    if backend is None:
        backend = "sbx" if type(model).__module__.split(".")[0] == "sbx" else "sb3"
    if timesteps is None:
        nt = getattr(model, "num_timesteps", None)
        timesteps = int(nt) if nt is not None else None
    if seed is None:
        s = getattr(model, "seed", None)
        seed = int(s) if isinstance(s, (int, np.integer)) else None
    vn_name: Optional[str] = None
    vn_obj: Any = None
    if vecnormalize is not None:
        from stable_baselines3.common.vec_env import VecNormalize, unwrap_vec_normalize

        vn_obj = (
            vecnormalize
            if isinstance(vecnormalize, VecNormalize)
            else unwrap_vec_normalize(vecnormalize)
        )
        if vn_obj is not None:
            vn_name = vn_path.name
    meta = PolicyMetadata.from_dict(
        {
            "backend": backend,
            "algo": algo,
            "env_id": env_id,
            "env_kwargs": _jsonable(dict(env_kwargs), "env_kwargs"),
            "vecnormalize": vn_name,
            "timesteps": timesteps,
            "seed": seed,
        },
        "save_policy",
    )
    zip_path.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(zip_path))
    if vn_obj is not None:
        vn_obj.save(str(vn_path))
    json_path.write_text(json.dumps(meta.to_dict(), indent=2, sort_keys=True) + "\n")
    return zip_path


def load_policy(path: PathLike, device: str = "cpu") -> Policy:
    """Loads a policy saved by :func:`save_policy`.

    Parameters
    ----------
    path : str or Path
        ``<name>``, ``<name>.zip`` or ``<name>.json``.
    device : str
        Torch device of an SB3 model (SBX models run on JAX's default device).

    Returns
    -------
    Policy
        The policy, labelled with the file stem ``<name>``.

    Raises
    ------
    FileNotFoundError
        When the model or metadata file is missing.
    ValueError
        For invalid metadata, or statistics that do not fit the model.
    """
    zip_path, json_path, _ = policy_paths(path)
    for p in (zip_path, json_path):
        if not p.is_file():
            raise FileNotFoundError(
                f"policy {str(path)!r}: missing {p} (a policy is <name>.zip with its "
                "metadata <name>.json, as written by uuv_gym.policy.save_policy)"
            )
    try:
        raw = json.loads(json_path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{json_path}: invalid JSON ({exc})") from None
    meta = PolicyMetadata.from_dict(raw, str(json_path))
    cls = model_class(meta.backend, meta.algo)
    if meta.backend == "sb3":
        model = cls.load(str(zip_path), device=device)
    else:
        model = cls.load(str(zip_path))
    normalizer: Optional[ObsNormalizer] = None
    if meta.vecnormalize is not None:
        vn_path = json_path.parent / meta.vecnormalize
        if not vn_path.is_file():
            raise FileNotFoundError(f"{json_path}: vecnormalize file {vn_path} is missing")
        normalizer = ObsNormalizer.load(vn_path)
    return Policy(model, meta, normalizer, name=zip_path.stem, path=zip_path)
