"""Training of the uuv-gym agents: one implementation for the baselines scripts and
``uuv-gym experiment``.

A *trainer* is ``"<backend>:<algo>"`` (:data:`TRAINERS`): Stable-Baselines3 (torch) PPO,
SAC and TD3, and SBX (``sbx-rl``, SB3's JAX sibling with the same API) PPO and SAC. A
*mode* is ``"residual"`` (a residual on OPSMC+DO's torques, ``uuv_gym/TrackResidual-v0``)
or ``"gains"`` (gain scheduling of OPSMC+DO, ``uuv_gym/TrackGains-v0``).
:func:`train_one` trains one agent on :func:`uuv_gym.sb3.make_vec_env` (one Rust batch)
wrapped in ``VecMonitor`` and ``VecNormalize``, saves it with its normalisation
statistics and metadata through :func:`uuv_gym.policy.save_policy`, and writes the
learning curve.

Hyperparameters
---------------
:func:`default_hyperparameters` gives, per trainer and mode, a JSON object::

    {"n_envs": 16, "model": {...}, "env": {...}}

``model`` holds the algorithm's constructor arguments (``policy_kwargs`` included) and
``env`` environment arguments on top of :func:`train_env_kwargs` (normally empty). An
optional fourth key, ``vecnormalize``, overrides the ``VecNormalize`` arguments
(:data:`VECNORMALIZE_DEFAULTS`).
A ``hyperparameters`` mapping given to :func:`train_one` is deep-merged over the
defaults. Three JSON spellings stand for Python objects: ``policy_kwargs.activation_fn``
is ``"tanh"`` or ``"relu"`` (the backend's function), and ``model.action_noise`` (TD3) is
the standard deviation of a ``NormalActionNoise``.

SB3 and SBX get the same hyperparameters. Their defaults differ where it matters:

- SBX PPO's ``ortho_init`` defaults to False (SB3: True). Without it the action layer
  starts with Flax's LeCun-normal kernel, so the initial residuals are large: in
  residual mode the mean return of the first 16 episodes (9600 steps, seeds 0 and 1)
  is -1794 and -3149 with ``ortho_init=False``, -269 and -280 with True, and -269 and
  -289 for SB3 PPO. The SBX PPO defaults here set ``ortho_init=True``,
  which in SBX initialises the action layer orthogonally with scale 0.01 and a zero bias
  (SB3 also initialises the hidden layers orthogonally with gain sqrt(2) and the value
  head with gain 1; SBX keeps Flax's defaults for those).
- Both PPOs use tanh, Adam with eps 1e-5, a gradient clip of 0.5 and separate actor and
  critic networks; both SACs use ReLU, Adam with eps 1e-8, two critics, an entropy
  coefficient learnt from 1.0 towards ``target_entropy = -act_dim``. So only
  ``ortho_init`` needs setting.
- ``log_std_init`` does nothing in SAC or TD3 unless gSDE is on (SAC's actor outputs a
  state-dependent log std); the SAC defaults therefore do not set it.

SAC tuning
----------
Residual SAC trials (``sbx:sac`` unless noted, 100 k steps, seed 0, evaluated with
``uuv-gym bench --suite disturbance --controllers opsmc_do --policy M --episodes 20``;
change of the mean IAE x_e / y_e / z_e vs opsmc_do):

=============================================  ========================  ========
setting                                        IAE x_e / y_e / z_e       steps/s
=============================================  ========================  ========
committed residual_sac (sb3, 300 k steps)      +264 % / -42 % / +266 %   --
sb3 defaults (gradient_steps 2)                +672 % / +17 % / +300 %   528
sbx defaults (gradient_steps 2)                +1501 % / +85 % / +293 %  948
sb3, target_entropy -9                         +769 % / +22 % / +367 %   390
sbx, w_xe 0.05, w_ze 2.0 (reward weights)      +840 % / +151 % / +350 %  548
sbx, gs 8                                      +219 % / -19 % / +238 %   306
sbx, gs 16                                     +211 % / -2 % / +598 %    408
sbx, residual_scale (50, 2000, 50)             +5 % / +169 % / +1 %      810
sbx, residual_scale (50, 2000, 50), gs 8       +70 % / +0 % / +14 %      562
sbx, gs 8, w_xe 0.05, w_ze 2.0                 +89 % / +43 % / +170 %    335
sbx, gs 8, 200 k steps                         +228 % / -18 % / +488 %   339
sbx, gs 8, ent_coef 0.005 (fixed)              +1478 % / +48 % / +165 %  347
sbx, gs 8, norm_reward False                   +54 % / -32 % / +152 %    349
sbx, gs 8, norm_reward False, w 0.05 / 2.0     -7.5 % / -42 % / +86 %    367
sbx, gs 8, norm_reward False, scale 500 N      +167 % / -34 % / +182 %   599
sbx, gs 8, norm_reward False, w 0.05 / 5.0     +54 % / +9 % / +71 %      615
=============================================  ========================  ========

(gs: ``gradient_steps``; w: ``w_xe`` / ``w_ze``; scale 500 N: ``residual_scale``
(500, 2000, 500); norm_reward: of the training ``VecNormalize``. Steps/s on the loaded
shared machine, so only indicative.)

ISV changes stayed within -3.4 % and +6.5 %. None is a Pareto improvement at 100 k
steps (single seeds, so differences of a few ten per cent are noise). The x_e and z_e
losses go with small
biases of the deterministic surge and heave residuals, which the default reward weighs
little: on 8 episodes of 600 s (seeds 1000-1007, no perturbation) the 100 k-step sb3
SAC's mean residuals are +0.029 (surge) and -0.10 (heave) of 2000 N, and its mean
|x_e| is 13.6 m against 4.9 m with zero residuals and 1.65 m for the committed PPO
(whose mean residuals are below 0.01). Cutting the surge and heave authority
(``residual_scale`` 50 N) removes most of the x_e and z_e loss but, at this budget, also
the y_e gain. More updates per transition help, so the default is
``gradient_steps=8`` (set before the ``paper-rl`` run started). Later trials found more:
SAC learns better from raw rewards than from ``VecNormalize``'s normalised ones, and with
raw rewards heavier x_e and z_e weights make x_e no worse (-7.5 %) and cut the z_e loss
from +152 % to +86 %; the best setting, not the default, is the override
``{"vecnormalize": {"norm_reward": false}, "env": {"w_xe": 0.05, "w_ze": 2.0}}``.

Speed
-----
Every run records its training speed (``steps_per_second`` in ``<name>.train.json``).
SBX SAC is not slowed by re-compiles during training (XLA compiles at the start only)
nor by float64 (observations and actions are float32; JAX casts the float64 normalised
rewards of ``VecNormalize`` to float32 with x64 off). Its fixed costs are a compile per
new model (not shared between models: a ``TrainState`` holds the fresh module's
``apply_fn`` as static data, so the jit cache misses), JAX's dispatch at every action
selection (``jax.random.split`` and the jitted sample, independent of ``n_envs``, so
more envs amortise it) and at every ``train`` call (sampling SB3's replay buffer,
conversion, dispatch), which more ``gradient_steps`` per call amortise. Short runs
therefore look slow (the compile dominates), and SBX gains on SB3 as ``gradient_steps``
grows.

Threads
-------
``threads`` sets ``torch.set_num_threads`` and the Rust batch's ``num_threads``. JAX
reads its thread settings when it is first imported, from environment variables the
caller sets (:func:`uuv_gym.commands.ray_engine.thread_env` gives them: ``XLA_FLAGS``
with ``--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=N``).

Determinism (CPU)
-----------------
- A trained model evaluated twice gives identical numbers: the bench's episodes are
  seeded and :meth:`uuv_gym.policy.Policy.act` is deterministic (tested).
- SB3 PPO trained twice with the same seed on one torch thread gives bitwise identical
  parameters and learning curves (tested). With several torch threads this is not
  tested: reductions may be split differently, and PyTorch promises reproducibility
  only for the same platform, release and settings.
- SBX PPO (JAX/XLA on the CPU) trained twice with the same seed in one process gives
  identical parameters and learning curves too (tested): JAX's random numbers are
  counter-based (``jax.random.PRNGKey(seed)``) and the same XLA program runs the same
  way. SBX SAC is not tested. Identity across machines, XLA versions or thread
  settings is not promised by JAX.
- The env is deterministic given its seeds (env i of the batch is seeded ``seed + i``);
  results do not depend on the Rust thread count.

Lazy imports: torch, SB3, JAX and SBX are imported by :func:`train_one` only.
"""

from __future__ import annotations

import copy
import inspect
import io
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Optional

import numpy as np

from uuv_gym.commands.report import atomic_write, csv_text, json_text
from uuv_gym.policy import model_class, save_policy

__all__ = [
    "BACKENDS",
    "HYPERPARAMETER_KEYS",
    "TRAINERS",
    "TRAIN_ENV",
    "TRAIN_MODES",
    "VECNORMALIZE_DEFAULTS",
    "CurveRecorder",
    "TrainResult",
    "default_hyperparameters",
    "env_id",
    "make_env",
    "model_kwargs",
    "parse_trainer",
    "progress_available",
    "resolve_hyperparameters",
    "save_curve",
    "train_env_kwargs",
    "train_one",
]

#: Trainer ids, ``"<backend>:<algo>"``.
TRAINERS: tuple[str, ...] = ("sb3:ppo", "sb3:sac", "sb3:td3", "sbx:ppo", "sbx:sac")

#: Action modes an agent is trained in.
TRAIN_MODES: tuple[str, ...] = ("residual", "gains")

#: Backends (metadata ``backend`` of a saved policy).
BACKENDS: tuple[str, ...] = ("sb3", "sbx")

#: Top-level keys of a hyperparameter object.
HYPERPARAMETER_KEYS: tuple[str, ...] = ("n_envs", "model", "env", "vecnormalize")

#: ``VecNormalize`` arguments of the training env (``hyperparameters["vecnormalize"]``
#: overrides them; the defaults do not list the key).
VECNORMALIZE_DEFAULTS: dict[str, Any] = {
    "norm_obs": True, "norm_reward": True, "clip_obs": 10.0, "gamma": 0.99,
}

#: Scenario distribution used for training: the default random mix of the environments
#: (all path and disturbance families, 0.5-1.5x the paper's amplitudes, +-20 %
#: perturbation, random initial offsets), 600-s episodes of 1-s decisions.
TRAIN_ENV: dict[str, Any] = {
    "scenario": "random",
    "decision_period": 1.0,
    "max_episode_steps": 600,
}

_ENV_IDS: dict[str, str] = {
    "residual": "uuv_gym/TrackResidual-v0",
    "gains": "uuv_gym/TrackGains-v0",
}

# Arguments train_one sets itself (not allowed in hyperparameters["model"]).
_RESERVED_MODEL_KEYS: tuple[str, ...] = (
    "policy", "env", "seed", "verbose", "device", "_init_setup_model",
)

_ACTIVATIONS: tuple[str, ...] = ("tanh", "relu")

_PPO: dict[str, Any] = {
    "n_envs": 16,
    "model": {
        "n_steps": 256,
        "batch_size": 512,
        "n_epochs": 10,
        "learning_rate": 3e-4,
        "gamma": 0.99,
        "gae_lambda": 0.95,
        "clip_range": 0.2,
        "ent_coef": 0.0,
        "policy_kwargs": {"net_arch": [64, 64], "log_std_init": -1.5, "ortho_init": True},
    },
    "env": {},
}

_SAC: dict[str, Any] = {
    "n_envs": 4,
    "model": {
        "learning_rate": 3e-4,
        "buffer_size": 200_000,
        "batch_size": 256,
        "gamma": 0.99,
        "tau": 0.005,
        "train_freq": 4,
        # 8 gradient steps per 4 vector steps of 4 envs: 0.5 updates per transition (the
        # committed residual_sac had 2, 0.125 per transition, and learnt too little; see
        # "SAC tuning" in the module docstring).
        "gradient_steps": 8,
        "learning_starts": 2_000,
        "policy_kwargs": {"net_arch": [64, 64]},
    },
    "env": {},
}

_TD3: dict[str, Any] = {
    "n_envs": 4,
    "model": {
        "learning_rate": 1e-3,
        "buffer_size": 200_000,
        "batch_size": 256,
        "gamma": 0.99,
        "tau": 0.005,
        "train_freq": 4,
        "gradient_steps": 2,
        "learning_starts": 2_000,
        "action_noise": 0.1,
        "policy_kwargs": {"net_arch": [64, 64]},
    },
    "env": {},
}


def _check_choice(name: str, value: Any, allowed: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(
            f"invalid {name}: got {value!r}; allowed: " + ", ".join(repr(a) for a in allowed)
        )
    return value


def _check_int(name: str, value: Any, low: int, high: Optional[int] = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low or (
        high is not None and value > high
    ):
        rng = f"an integer >= {low}" if high is None else f"an integer in [{low}, {high}]"
        raise ValueError(f"invalid {name}: got {value!r}; allowed: {rng}")
    return int(value)


def parse_trainer(trainer: str) -> tuple[str, str]:
    """Splits a trainer id into (backend, algo).

    Raises
    ------
    ValueError
        For an id not in :data:`TRAINERS`.
    """
    _check_choice("trainer", trainer, TRAINERS)
    backend, algo = trainer.split(":")
    return backend, algo


def env_id(mode: str) -> str:
    """The env id of a mode (``"residual"`` -> ``"uuv_gym/TrackResidual-v0"``).

    Raises
    ------
    ValueError
        For a mode not in :data:`TRAIN_MODES`.
    """
    return _ENV_IDS[_check_choice("mode", mode, TRAIN_MODES)]


def train_env_kwargs(mode: str) -> dict[str, Any]:
    """Training env arguments of a mode: the scenario distribution :data:`TRAIN_ENV`,
    the baseline OPSMC+DO and the action scaling (residual: 2000 N / N m per unit;
    gains: the paper's gains times ``4 ** a``). A fresh dict.

    Raises
    ------
    ValueError
        For a mode not in :data:`TRAIN_MODES`.
    """
    _check_choice("mode", mode, TRAIN_MODES)
    if mode == "residual":
        return {**TRAIN_ENV, "baseline": "opsmc_do", "residual_scale": 2000.0}
    return {**TRAIN_ENV, "baseline": "opsmc_do", "gain_range": 4.0}


def default_hyperparameters(trainer: str, mode: str) -> dict[str, Any]:
    """Default hyperparameters of a trainer in a mode (a fresh JSON-able dict).

    Parameters
    ----------
    trainer : str
        One of :data:`TRAINERS`.
    mode : str
        One of :data:`TRAIN_MODES`.

    Returns
    -------
    dict
        ``{"n_envs": int, "model": {...}, "env": {...}}`` (see the module docstring).

    Raises
    ------
    ValueError
        For an unknown trainer or mode.
    """
    backend, algo = parse_trainer(trainer)
    _check_choice("mode", mode, TRAIN_MODES)
    base = {"ppo": _PPO, "sac": _SAC, "td3": _TD3}[algo]
    return copy.deepcopy(base)


def _deep_merge(base: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def resolve_hyperparameters(
    trainer: str,
    mode: str,
    hyperparameters: Optional[Mapping[str, Any]] = None,
    n_envs: Optional[int] = None,
) -> dict[str, Any]:
    """The defaults with ``hyperparameters`` deep-merged over them and ``n_envs`` (when
    given) on top; checks the top-level keys, ``n_envs`` and that the result is JSON.

    Raises
    ------
    ValueError
        For unknown top-level keys, a bad ``n_envs``, non-mapping ``model``/``env`` or
        values that are not JSON.
    """
    hp = default_hyperparameters(trainer, mode)
    if hyperparameters is not None:
        if not isinstance(hyperparameters, Mapping):
            raise ValueError(
                f"invalid hyperparameters: got {type(hyperparameters).__name__}; allowed: "
                "a mapping with the keys " + ", ".join(HYPERPARAMETER_KEYS)
            )
        for k in hyperparameters:
            if k not in HYPERPARAMETER_KEYS:
                raise ValueError(
                    f"invalid hyperparameters key: got {k!r}; allowed: "
                    + ", ".join(HYPERPARAMETER_KEYS)
                )
        for k in ("model", "env", "vecnormalize"):
            if k in hyperparameters and not isinstance(hyperparameters[k], Mapping):
                raise ValueError(
                    f"invalid hyperparameters[{k!r}]: got {hyperparameters[k]!r}; "
                    "allowed: a mapping"
                )
        hp = _deep_merge(hp, hyperparameters)
    if n_envs is not None:
        hp["n_envs"] = n_envs
    hp["n_envs"] = _check_int("n_envs", hp["n_envs"], 1)
    allowed = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon")
    for k in hp.get("vecnormalize", {}):
        if k not in allowed:
            raise ValueError(
                f"invalid hyperparameters['vecnormalize'] key: got {k!r}; allowed: "
                + ", ".join(allowed)
            )
    try:
        json.dumps(hp, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"invalid hyperparameters: not JSON values ({exc}); allowed: numbers, "
            "strings, booleans, None, lists and mappings"
        ) from None
    return hp


# -- environment, curve -------------------------------------------------------------------


def make_env(
    env_id: str, n_envs: int, seed: int, threads: int, env_kwargs: Mapping[str, Any],
    vecnormalize: Optional[Mapping[str, Any]] = None,
) -> Any:
    """The training VecEnv: Rust batch -> ``VecMonitor`` -> ``VecNormalize`` (by default
    observations and rewards normalised, observations clipped at 10, reward discount
    0.99; ``vecnormalize`` overrides :data:`VECNORMALIZE_DEFAULTS`)."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from uuv_gym.sb3 import make_vec_env

    venv: Any = make_vec_env(env_id, n_envs=n_envs, seed=seed, num_threads=threads,
                             **dict(env_kwargs))
    venv = VecMonitor(venv)
    return VecNormalize(venv, **{**VECNORMALIZE_DEFAULTS, **dict(vecnormalize or {})})


def progress_available() -> bool:
    """Whether SB3's progress bar can be shown (needs tqdm and rich)."""
    try:
        import rich  # noqa: F401
        import tqdm  # noqa: F401
    except ImportError:
        return False
    return True


class CurveRecorder:
    """SB3 callback collecting (timesteps, episode return, IAE y_e per decision) per
    finished episode, from the ``VecMonitor`` info and the env's metrics.

    Attributes
    ----------
    rows : list of (int, float, float)
        One row per finished episode, in order.
    callback : stable_baselines3.common.callbacks.BaseCallback
        Pass it to ``model.learn``.
    """

    def __init__(self) -> None:
        from stable_baselines3.common.callbacks import BaseCallback

        rec = self

        class _CB(BaseCallback):  # type: ignore[misc]
            def _on_step(self) -> bool:
                for info in self.locals.get("infos", []):
                    ep = info.get("episode")
                    if ep is not None:
                        m = info.get("metrics", {})
                        dur = max(float(ep["l"]), 1.0)
                        rec.rows.append(
                            (
                                int(self.num_timesteps),
                                float(ep["r"]),
                                float(m.get("iae_ye", float("nan"))) / dur,
                            )
                        )
                return True

        self.rows: list[tuple[int, float, float]] = []
        self.callback = _CB()


def save_curve(
    rows: list[tuple[int, float, float]], out: Path, title: str, png: bool = True
) -> None:
    """Writes ``out/curve.csv`` and, with ``png``, ``out/curve.png`` (episode return and
    IAE y_e per decision, with a moving average)."""
    atomic_write(out / "curve.csv",
                 csv_text(["timesteps", "episode_return", "iae_ye_per_step"], rows))
    if not rows or not png:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = np.asarray(rows, dtype=float)
    k = max(1, len(a) // 30)
    kernel = np.ones(k) / k
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, col, label in (
        (axes[0], 1, "episode return"),
        (axes[1], 2, "IAE y_e / episode length [m]"),
    ):
        ax.plot(a[:, 0], a[:, col], ".", ms=2, alpha=0.3, color="tab:blue")
        if len(a) >= k:
            ax.plot(a[k - 1 :, 0], np.convolve(a[:, col], kernel, mode="valid"),
                    color="tab:red", label=f"moving mean ({k} episodes)")
            ax.legend(fontsize=8)
        ax.set_xlabel("timesteps")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write(out / "curve.png", buf.getvalue())


# -- models -------------------------------------------------------------------------------


def _activation(backend: str, name: Any) -> Callable[..., Any]:
    _check_choice("policy_kwargs.activation_fn", name, _ACTIVATIONS)
    if backend == "sb3":
        import torch

        return {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[name]
    import flax.linen as fnn

    return {"tanh": fnn.tanh, "relu": fnn.relu}[name]


def _allowed(fn: Callable[..., Any], reserved: tuple[str, ...] = ()) -> tuple[str, ...]:
    params = inspect.signature(fn).parameters
    return tuple(
        p for p, v in params.items()
        if p not in reserved and p != "self"
        and v.kind not in (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)
    )


def model_kwargs(
    backend: str, algo: str, model: Mapping[str, Any], n_actions: int
) -> dict[str, Any]:
    """Constructor arguments from ``hyperparameters["model"]``: checks every key against
    the algorithm's and its policy's signatures and converts the JSON spellings of the
    module docstring.

    Raises
    ------
    ValueError
        For an unknown or reserved key (listing the allowed ones) or a bad activation.
    """
    cls = model_class(backend, algo)
    allowed = _allowed(cls.__init__, _RESERVED_MODEL_KEYS)
    for k in model:
        if k not in allowed:
            raise ValueError(
                f"invalid hyperparameters['model'] key for {backend}:{algo}: got {k!r}; "
                "allowed: " + ", ".join(allowed)
            )
    kw = copy.deepcopy(dict(model))
    pk = kw.get("policy_kwargs")
    if pk is not None:
        if not isinstance(pk, Mapping):
            raise ValueError(
                f"invalid hyperparameters['model']['policy_kwargs']: got {pk!r}; "
                "allowed: a mapping"
            )
        policy_cls = cls.policy_aliases["MlpPolicy"]
        p_allowed = _allowed(policy_cls.__init__,
                             ("observation_space", "action_space", "lr_schedule"))
        for k in pk:
            if k not in p_allowed:
                raise ValueError(
                    f"invalid policy_kwargs key for {backend}:{algo}: got {k!r}; "
                    "allowed: " + ", ".join(p_allowed)
                )
        pk = dict(pk)
        if "activation_fn" in pk:
            pk["activation_fn"] = _activation(backend, pk["activation_fn"])
        kw["policy_kwargs"] = pk
    if kw.get("action_noise") is not None:
        sigma = kw["action_noise"]
        if isinstance(sigma, bool) or not isinstance(sigma, (int, float)) or not (
            math.isfinite(sigma) and sigma > 0
        ):
            raise ValueError(
                f"invalid hyperparameters['model']['action_noise']: got {sigma!r}; "
                "allowed: a positive number (the NormalActionNoise standard deviation)"
            )
        from stable_baselines3.common.noise import NormalActionNoise

        kw["action_noise"] = NormalActionNoise(
            np.zeros(n_actions), float(sigma) * np.ones(n_actions)
        )
    return kw


# -- training ------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrainResult:
    """Outcome of :func:`train_one`.

    Attributes
    ----------
    model_path : Path
        ``<out>/<name>.zip`` (``<name>.json`` and ``<name>.vecnormalize.pkl`` beside it).
    wall_seconds : float
        Wall time of ``model.learn``.
    timesteps : int
        Env steps trained (``model.num_timesteps``; PPO rounds up to whole rollouts).
    curve : list of (int, float, float)
        Per finished episode: (timesteps, episode return, IAE y_e per decision).
    hyperparameters : dict
        The resolved hyperparameters.
    """

    model_path: Path
    wall_seconds: float
    timesteps: int
    curve: list[tuple[int, float, float]]
    hyperparameters: dict[str, Any]


def _versions(backend: str) -> dict[str, str]:
    from importlib import metadata

    names = ["stable_baselines3", "torch", "gymnasium", "numpy"]
    if backend == "sbx":
        names += ["sbx-rl", "jax", "flax"]
    out: dict[str, str] = {}
    for n in names:
        try:
            out[n] = metadata.version(n)
        except metadata.PackageNotFoundError:
            pass
    return out


def train_one(
    trainer: str,
    mode: str,
    seed: int,
    timesteps: int,
    out: Path,
    name: str = "model",
    n_envs: Optional[int] = None,
    hyperparameters: Optional[Mapping[str, Any]] = None,
    threads: int = 1,
    progress: bool = False,
    curve_png: bool = False,
) -> TrainResult:
    """Trains one agent and saves it.

    Parameters
    ----------
    trainer : str
        One of :data:`TRAINERS`.
    mode : str
        One of :data:`TRAIN_MODES`.
    seed : int
        Seed of the agent and of the training episodes (env i of the batch starts from
        ``seed + i``), in [0, 2**31 - 1].
    timesteps : int
        Env steps to train (>= 1).
    out : Path
        Output folder (created): ``<name>.zip``, ``<name>.json``,
        ``<name>.vecnormalize.pkl``, ``<name>.train.json``, ``curve.csv`` (and
        ``curve.png`` with ``curve_png``).
    name : str
        Model file stem (no path separators).
    n_envs : int, optional
        Envs in the Rust batch; overrides ``hyperparameters["n_envs"]``.
    hyperparameters : mapping, optional
        Deep-merged over :func:`default_hyperparameters` (keys ``n_envs``, ``model``,
        ``env``, ``vecnormalize``).
    threads : int
        torch threads and Rust batch threads (JAX: see the module docstring).
    progress : bool
        Show SB3's progress bar (when tqdm and rich are installed).
    curve_png : bool
        Also draw ``curve.png``.

    Returns
    -------
    TrainResult

    Raises
    ------
    ValueError
        For an unknown trainer or mode, bad numbers or name, unknown hyperparameter keys,
        or invalid environment arguments.
    """
    backend, algo = parse_trainer(trainer)
    eid = env_id(mode)
    seed = _check_int("seed", seed, 0, 2**31 - 1)
    timesteps = _check_int("timesteps", timesteps, 1)
    threads = _check_int("threads", threads, 1)
    if n_envs is not None:
        n_envs = _check_int("n_envs", n_envs, 1)
    if not isinstance(name, str) or not name or "/" in name or "\\" in name or name in (".", ".."):
        raise ValueError(
            f"invalid name: got {name!r}; allowed: a non-empty file stem without path "
            "separators"
        )
    hp = resolve_hyperparameters(trainer, mode, hyperparameters, n_envs)
    env_kwargs = {**train_env_kwargs(mode), **hp["env"]}
    out = Path(out)

    import torch

    torch.set_num_threads(threads)

    venv = make_env(eid, hp["n_envs"], seed, threads, env_kwargs, hp.get("vecnormalize"))
    try:
        kw = model_kwargs(backend, algo, hp["model"], int(venv.action_space.shape[0]))
        cls = model_class(backend, algo)
        extra: dict[str, Any] = {"device": "cpu"} if backend == "sb3" else {}
        model = cls("MlpPolicy", venv, seed=seed, verbose=0, **extra, **kw)
        # A logger without outputs: learn() would otherwise configure SB3's default
        # one, which creates an (empty) folder SB3-<date> in the temporary directory
        # at every run. The curve comes from the callback, not from the logger.
        from stable_baselines3.common.logger import Logger

        model.set_logger(Logger(folder=None, output_formats=[]))
        rec = CurveRecorder()
        t0 = time.perf_counter()
        model.learn(total_timesteps=timesteps, callback=rec.callback,
                    progress_bar=progress and progress_available())
        wall = time.perf_counter() - t0
        out.mkdir(parents=True, exist_ok=True)
        trained = int(model.num_timesteps)
        model_path = save_policy(
            model, venv, out / f"{name}.zip", env_id=eid, env_kwargs=env_kwargs, algo=algo,
            timesteps=trained, seed=seed, backend=backend,
        )
    finally:
        venv.close()
    save_curve(rec.rows, out, f"{name}: {trainer} on {eid}", png=curve_png)
    atomic_write(out / f"{name}.train.json", json_text({
        "trainer": trainer, "mode": mode, "env_id": eid, "env_kwargs": env_kwargs,
        "hyperparameters": hp, "timesteps": trained, "seed": seed, "threads": threads,
        "wall_seconds": round(wall, 3), "steps_per_second": round(trained / wall, 1),
        "versions": _versions(backend),
    }))
    return TrainResult(model_path=model_path, wall_seconds=wall, timesteps=trained,
                       curve=list(rec.rows), hyperparameters=hp)
