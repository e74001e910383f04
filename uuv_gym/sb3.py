"""Stable-Baselines3 front end: a native ``VecEnv`` over one Rust batch.

:func:`make_vec_env` is the counterpart of ``stable_baselines3.common.env_util.
make_vec_env`` for the uuv-gym ids: instead of N Python envs in a ``DummyVecEnv`` it
returns one :class:`TrackVecEnv` whose :meth:`~TrackVecEnv.step_wait` is a single call
into the core (GIL released, ``num_threads`` threads), with SB3's conventions:

- same-step autoreset: when an episode ends, the returned observation is the new
  episode's first, ``infos[i]["terminal_observation"]`` holds the last one and
  ``infos[i]["TimeLimit.truncated"]`` tells truncation (and not termination);
- ``infos[i]`` holds the single env's step info (reward terms, ``t``, ``xe``, ``ye``,
  ``ze``, ``diverged``) and, at episode end, ``metrics``; ``reset_infos[i]`` holds the
  reset info of env i's current episode;
- :meth:`~TrackVecEnv.seed` and :meth:`~TrackVecEnv.set_options` take effect at the
  next :meth:`~TrackVecEnv.reset` (env i gets ``seed + i``), as in SB3's VecEnvs;
- rewards are float32, observations float32 (N, obs_dim), dones bool.

The ``"episode"`` statistics come from ``VecMonitor``; ``VecNormalize`` and
``evaluate_policy`` work as with any VecEnv. This module imports ``stable_baselines3``
and so needs the ``rl`` extra (``pip install uuv-gym[rl]``).
"""

from __future__ import annotations

import copy
from typing import Any, Iterable, Optional, Sequence

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from uuv_gym import _core
from uuv_gym._pickle import CorePickle
from uuv_gym.envs import MODES, TrackEnv, fresh_seed, spec_with_limit
from uuv_gym.vector import (
    METRIC_KEYS,
    STEP_INFO_KEYS,
    check_actions,
    reset_batch,
    reset_info_rows,
    seed_range,
)

__all__ = ["TrackVecEnv", "make_vec_env"]

#: Methods :meth:`TrackVecEnv.env_method` supports.
ENV_METHODS: tuple[str, ...] = ("env_state", "get_wrapper_attr", "render")


# obs (N, obs_dim) float32, rewards (N,) float32, dones (N,) bool, an info dict per env.
_StepReturn = tuple[
    NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_], list[dict[str, Any]]
]


def make_vec_env(
    env_id: str,
    n_envs: int = 1,
    seed: Optional[int] = None,
    num_threads: int = 1,
    **env_kwargs: Any,
) -> TrackVecEnv:
    """A Stable-Baselines3 VecEnv of ``n_envs`` uuv-gym envs in one Rust batch.

    Parameters
    ----------
    env_id : str
        A registered id: ``"uuv_gym/TrackResidual-v0"``, ``"uuv_gym/TrackGains-v0"`` or
        ``"uuv_gym/TrackDirect-v0"``.
    n_envs : int
        Number of envs.
    seed : int, optional
        Env i's first episode is seeded ``seed + i`` (as ``vec_env.seed(seed)``; the
        action space is seeded too). Without it the generators start from fresh OS
        entropy.
    num_threads : int
        Threads the core steps on (results do not depend on it).
    **env_kwargs
        Environment arguments (as for ``gymnasium.make``), on top of the id's
        registered ones; ``render_mode`` is accepted but the VecEnv does not render.

    Returns
    -------
    TrackVecEnv
        The VecEnv (wrap it in ``VecMonitor`` for episode statistics).

    Raises
    ------
    ValueError
        For an unknown id, or invalid or unknown environment arguments (the message
        lists the allowed ones).
    """
    import uuv_gym  # noqa: F401  (registers the ids)

    try:
        spec: Optional[gymnasium.envs.registration.EnvSpec] = gymnasium.spec(env_id)
    except gymnasium.error.Error:
        spec = None
    key = spec.id if spec is not None else env_id
    if key not in MODES:
        raise ValueError(
            f"invalid env_id: got {env_id!r}; allowed: "
            + ", ".join(repr(k) for k in MODES)
        )
    kwargs = dict(spec.kwargs) if spec is not None else {}
    kwargs.update(env_kwargs)
    env = TrackVecEnv(MODES[key], n_envs, seed=seed, num_threads=num_threads, **kwargs)
    if spec is not None:
        made = copy.deepcopy(spec)
        made.kwargs = dict(kwargs)
        # max_episode_steps: the envs' own limit, as a made single env's spec says it.
        env.spec = spec_with_limit(made, env._episode_limit)
    return env


class TrackVecEnv(CorePickle, VecEnv):
    """SB3 VecEnv over one :class:`uuv_gym._core.BatchCore` (see the module docstring).

    Parameters
    ----------
    mode : str
        ``"residual"``, ``"gains"`` or ``"direct"``.
    num_envs : int
        Number of envs.
    seed : int, optional
        Seed of the first reset (env i: ``seed + i``).
    num_threads : int
        Threads the core steps on.
    render_mode : str, optional
        Accepted for compatibility; :meth:`render` returns None.
    **kwargs
        Environment arguments, validated by the core.

    Notes
    -----
    The envs of the batch share one Python object, so :meth:`get_attr` returns this
    object's attribute for every index, :meth:`set_attr` sets it for all envs at once
    (only with every index selected), :meth:`env_method` supports ``env_state`` (the
    core's sample of each env), ``get_wrapper_attr`` and ``render``, and
    :meth:`env_is_wrapped` is False (no Gymnasium wrappers inside).
    """

    def __init__(
        self,
        mode: str,
        num_envs: int = 1,
        *,
        seed: Optional[int] = None,
        num_threads: int = 1,
        render_mode: Optional[str] = None,
        **kwargs: Any,
    ) -> None:
        self._kwargs: dict[str, Any] = dict(kwargs)
        # The core validates every argument (num_envs, num_threads and render_mode too).
        try:
            self._core: Optional[_core.BatchCore] = _core.BatchCore(
                mode,
                num_envs,
                {**kwargs, "render_mode": render_mode},
                fresh_seed() % 2**63,
                num_threads,
                True,
            )
        except ValueError as exc:
            msg = str(exc)
            if msg.startswith("invalid num_envs"):  # SB3 calls it n_envs
                raise ValueError("invalid n_envs" + msg[len("invalid num_envs") :]) from None
            raise
        core = self._core
        n = core.num_envs
        if seed is not None:
            seed = seed_range(seed, n)[0]
        self.num_envs = n
        self.render_mode = render_mode
        self.mode = mode
        self.num_threads = num_threads
        self.spec: Optional[gymnasium.envs.registration.EnvSpec] = None
        low, high = core.obs_bounds()
        obs_space = spaces.Box(low=low, high=high, dtype=np.float32)
        act_space = spaces.Box(
            low=-1.0, high=1.0, shape=(core.act_dim,), dtype=np.float32
        )
        self._act_shape: tuple[int, int] = (n, core.act_dim)
        # Decisions per episode of the configured scenario (the core's limit).
        self._episode_limit = int(core.env_state(0)["limit"])
        self._actions: Optional[NDArray[Any]] = None
        self.closed = False
        super().__init__(n, obs_space, act_space)
        if seed is not None:
            self.seed(seed)
            self.action_space.seed(seed)
            self.observation_space.seed(seed)

    # -- VecEnv API -------------------------------------------------------------------

    def reset(self) -> NDArray[np.float32]:
        """Resets every env with the seeds of :meth:`seed` and the options of
        :meth:`set_options` (each used once), filling :attr:`reset_infos`.

        Returns
        -------
        ndarray of float32, shape (num_envs, obs_dim)
            First observations.

        Raises
        ------
        ValueError
            For invalid seeds or options (then no env changes).
        """
        core = self._live_core()
        n = self.num_envs
        try:
            seeds = list(self._seeds)  # one per env; the core validates them
            groups = _option_groups(self._options, n)
            if len(groups) == 1:
                opts, mask = groups[0]
                obs = reset_batch(core, seeds, None, opts or None)
            else:
                # Several option sets: one masked reset each; undo them all on an error.
                snapshot = core.to_bytes()
                try:
                    for opts, mask in groups:
                        obs = reset_batch(core, seeds, mask, opts or None)
                except Exception:
                    self._core = core = _core.BatchCore.from_bytes(snapshot)
                    raise
        finally:
            # Seeds and options are used once, also when they made the reset fail.
            self._reset_seeds()
            self._reset_options()
        vals = reset_info_rows(core, range(n))
        self.reset_infos = [{k: vals[k][i] for k in vals} for i in range(n)]
        return obs

    def step(self, actions: NDArray[Any]) -> _StepReturn:
        """:meth:`step_async` then :meth:`step_wait`."""
        self.step_async(actions)
        return self.step_wait()

    def step_async(self, actions: NDArray[Any]) -> None:
        """Stores the actions of the next :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self) -> _StepReturn:
        """Steps every env in one core call (same-step autoreset).

        Returns
        -------
        obs : ndarray of float32, shape (num_envs, obs_dim)
        rewards : ndarray of float32, shape (num_envs,)
        dones : ndarray of bool, shape (num_envs,)
        infos : list of dict
            One per env (see the module docstring).

        Raises
        ------
        ValueError
            For actions of the wrong shape or dtype, or non-finite ones (then no env
            changes).
        """
        core = self._live_core()
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        actions, self._actions = self._actions, None
        a = check_actions(actions, self._act_shape)
        obs, reward, terminated, truncated, ci = core.step(a)
        dones = terminated | truncated
        cols = {k: ci[k].tolist() for k in STEP_INFO_KEYS}
        term = terminated.tolist()
        trunc = truncated.tolist()
        infos: list[dict[str, Any]] = []
        for i in range(self.num_envs):
            info = {k: cols[k][i] for k in STEP_INFO_KEYS}
            info["TimeLimit.truncated"] = trunc[i] and not term[i]
            infos.append(info)
        rows = np.flatnonzero(dones)
        if rows.size:
            final_obs = ci["final_obs"]
            metrics = ci["metrics"]
            vals = reset_info_rows(core, rows.tolist(), ci)
            for j, i in enumerate(rows.tolist()):
                infos[i]["terminal_observation"] = final_obs[i].copy()
                infos[i]["metrics"] = dict(zip(METRIC_KEYS, metrics[i].tolist()))
                self.reset_infos[i] = {k: vals[k][j] for k in vals}
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        """Releases the core (safe to call more than once)."""
        self._core = None
        self.closed = True

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """This object's attribute ``attr_name``, once per selected env.

        Raises
        ------
        AttributeError
            When there is no such attribute.
        """
        value = getattr(self, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(
        self, attr_name: str, value: Any, indices: VecEnvIndices = None
    ) -> None:
        """Sets ``attr_name`` on this object (shared by every env of the batch).

        Raises
        ------
        ValueError
            When ``indices`` does not select every env.
        """
        idx = sorted(set(self._get_indices(indices)))
        if idx != list(range(self.num_envs)):
            raise ValueError(
                f"set_attr({attr_name!r}): the envs of the native batch share their "
                f"attributes; got indices {idx}; allowed: None or all of "
                f"0..{self.num_envs - 1}"
            )
        setattr(self, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Calls a per-env method: ``env_state`` (the core's sample of each env, as the
        single env's ``core_state``), ``get_wrapper_attr`` (see :meth:`get_attr`) or
        ``render`` (None).

        Raises
        ------
        AttributeError
            For any other method name.
        """
        idx = list(self._get_indices(indices))
        if method_name == "env_state":
            core = self._live_core()
            return [core.env_state(int(i)) for i in idx]
        if method_name == "get_wrapper_attr":
            if len(method_args) != 1 or method_kwargs:
                raise TypeError("get_wrapper_attr takes one argument: the name")
            return self.get_attr(method_args[0], indices=idx)
        if method_name == "render":
            return [None for _ in idx]
        raise AttributeError(
            f"env_method({method_name!r}) is not available on the native batch; "
            f"allowed: {', '.join(ENV_METHODS)}"
        )

    def env_is_wrapped(
        self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        """False for every env: the batch holds no Gymnasium wrappers."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[Optional[NDArray[Any]]]:
        """No images: ``[None] * num_envs``."""
        return [None for _ in range(self.num_envs)]

    def render(self, mode: Optional[str] = None) -> Optional[NDArray[Any]]:
        """Returns None: the VecEnv does not render (render a single env instead)."""
        return None

    def __repr__(self) -> str:
        ident = self.spec.id if self.spec is not None else self.mode
        return f"{type(self).__name__}({ident}, num_envs={self.num_envs})"

    # -- internals --------------------------------------------------------------------

    def _live_core(self) -> _core.BatchCore:
        if self._core is None:
            raise RuntimeError(f"{type(self).__name__} is closed")
        return self._core


def _same_options(a: Any, b: Any) -> bool:
    if a is b:
        return True
    try:
        return bool(a == b)
    except Exception:  # e.g. NumPy arrays inside: ambiguous truth value
        return False


def _option_groups(
    options: Iterable[Optional[dict[str, Any]]], num_envs: int
) -> list[tuple[Optional[dict[str, Any]], NDArray[np.bool_]]]:
    """Groups the envs by identical reset options: (options, mask) per group."""
    groups: list[tuple[Optional[dict[str, Any]], NDArray[np.bool_]]] = []
    for i, o in enumerate(options):
        if o is not None and not isinstance(o, dict):
            raise ValueError(
                f"invalid options for env {i}: got {type(o).__name__}; allowed: a dict"
            )
        opts = o or None
        for g, mask in groups:
            if _same_options(g, opts):
                mask[i] = True
                break
        else:
            mask = np.zeros(num_envs, dtype=np.bool_)
            mask[i] = True
            groups.append((opts, mask))
    return groups


