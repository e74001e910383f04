"""Trained policies on disk: saving them from the training scripts, loading them for
``uuv-gym bench --policy``.

A policy saved by :func:`save_policy` under the name ``<name>`` is three files side by
side:

``<name>.zip``
    The Stable-Baselines3 model (``PPO`` or ``SAC``, ``model.save``).
``<name>.json``
    Metadata, a JSON object with the keys

    ========================  ============================================================
    ``algo``                  ``"ppo"`` or ``"sac"``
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
returns them) to deterministic actions, normalising the observations exactly as
``VecNormalize.normalize_obs`` does (``clip((obs - mean) / sqrt(var + epsilon),
-clip_obs, clip_obs)`` as float32, only when ``norm_obs`` was set). No environment is
needed: the statistics are read from the pickle. Loading unpickles files (the SB3 zip and
the statistics), so only load policies from trusted sources.

This module needs the ``rl`` extra (``stable-baselines3``); it is imported only when a
policy is saved or loaded.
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
    "ObsNormalizer",
    "Policy",
    "PolicyMetadata",
    "load_policy",
    "policy_paths",
    "save_policy",
]

#: Supported SB3 algorithms (metadata ``algo``).
ALGOS: tuple[str, ...] = ("ppo", "sac")

PathLike = Union[str, Path]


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
        known = required + ("mode", "vecnormalize", "timesteps", "seed")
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
        )

    def to_dict(self) -> dict[str, Any]:
        """The JSON object written to ``<name>.json``."""
        return {
            "algo": self.algo,
            "env_id": self.env_id,
            "mode": self.mode,
            "env_kwargs": _jsonable(self.env_kwargs, "env_kwargs"),
            "vecnormalize": self.vecnormalize,
            "timesteps": self.timesteps,
            "seed": self.seed,
        }


@dataclass(frozen=True)
class ObsNormalizer:
    """Observation normalisation of a saved ``VecNormalize`` (without its VecEnv).

    Attributes
    ----------
    mean, var : ndarray of float64, shape (obs_dim,)
        Running mean and variance of the observations (``obs_rms``).
    clip_obs : float
        Clip of the normalised observation.
    epsilon : float
        Added to the variance.
    norm_obs : bool
        Whether observations are normalised at all.
    """

    mean: NDArray[np.float64]
    var: NDArray[np.float64]
    clip_obs: float
    epsilon: float
    norm_obs: bool

    @staticmethod
    def from_vecnormalize(vn: Any, source: str = "VecNormalize") -> "ObsNormalizer":
        """Reads the statistics of a ``VecNormalize`` object (loaded or live).

        Raises
        ------
        ValueError
            For dict observation spaces (not used by uuv-gym) or missing attributes.
        """
        try:
            rms = vn.obs_rms
            norm_obs = bool(vn.norm_obs)
            clip_obs = float(vn.clip_obs)
            epsilon = float(vn.epsilon)
        except AttributeError as exc:
            raise ValueError(f"{source}: not VecNormalize statistics ({exc})") from None
        if isinstance(rms, dict):
            raise ValueError(f"{source}: dict observation spaces are not supported")
        return ObsNormalizer(
            mean=np.array(rms.mean, dtype=np.float64),
            var=np.array(rms.var, dtype=np.float64),
            clip_obs=clip_obs,
            epsilon=epsilon,
            norm_obs=norm_obs,
        )

    @staticmethod
    def load(path: PathLike) -> "ObsNormalizer":
        """Reads a ``VecNormalize.save`` pickle (no VecEnv needed)."""
        with open(path, "rb") as f:
            vn = pickle.load(f)
        return ObsNormalizer.from_vecnormalize(vn, str(path))

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        """Normalises a batch as ``VecNormalize.normalize_obs`` does."""
        if not self.norm_obs:
            return obs
        z = np.clip(
            (obs - self.mean) / np.sqrt(self.var + self.epsilon),
            -self.clip_obs,
            self.clip_obs,
        )
        return z.astype(np.float32)


class Policy:
    """A loaded policy: deterministic actions from raw observations.

    Parameters
    ----------
    model : stable_baselines3 BaseAlgorithm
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
            f"Policy({self.name!r}, {self.metadata.algo}, {self.metadata.env_id}, "
            f"normalized={self.normalizer is not None})"
        )


def save_policy(
    model: Any,
    vecnormalize: Any,
    path: PathLike,
    env_id: str,
    env_kwargs: Mapping[str, Any],
    algo: Optional[str] = None,
    timesteps: Optional[int] = None,
    seed: Optional[int] = None,
) -> Path:
    """Saves a trained model with its observation statistics and metadata.

    Parameters
    ----------
    model : stable_baselines3.PPO or stable_baselines3.SAC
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
        ``"ppo"`` or ``"sac"``; default from the model's class name.
    timesteps : int, optional
        Training steps; default ``model.num_timesteps``.
    seed : int, optional
        Training seed; default ``model.seed``.

    Returns
    -------
    Path
        The model file ``<name>.zip``.

    Raises
    ------
    ValueError
        For an unknown algo or env id, or env_kwargs that are not JSON values.
    """
    zip_path, json_path, vn_path = policy_paths(path)
    if algo is None:
        algo = type(model).__name__.lower()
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
        Torch device of the model.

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
    from stable_baselines3 import PPO, SAC

    cls: Any = {"ppo": PPO, "sac": SAC}[meta.algo]
    model = cls.load(str(zip_path), device=device)
    normalizer: Optional[ObsNormalizer] = None
    if meta.vecnormalize is not None:
        vn_path = json_path.parent / meta.vecnormalize
        if not vn_path.is_file():
            raise FileNotFoundError(f"{json_path}: vecnormalize file {vn_path} is missing")
        normalizer = ObsNormalizer.load(vn_path)
    return Policy(model, meta, normalizer, name=zip_path.stem, path=zip_path)
