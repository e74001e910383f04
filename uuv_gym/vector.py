"""Native vector environments: a batch of tracking episodes stepped in one Rust call.

``gymnasium.make_vec("uuv_gym/TrackResidual-v0", num_envs=N)`` (and the Gains and
Direct ids) builds one of the classes here through the ids' ``vector_entry_point``. Each
holds a single :class:`uuv_gym._core.BatchCore` of N environments; :meth:`step` is one
call into the core, which releases the GIL and spreads the envs over ``num_threads``
threads. Env i owns its generator, so results never depend on the thread count: row i
of ``reset(seed=s)`` and of every later step is bitwise what the single environment
(:mod:`uuv_gym.envs`) gives after ``reset(seed=s + i)`` with the same actions.

The vector env reproduces :class:`gymnasium.vector.SyncVectorEnv` over the single env
step for step, in both autoreset modes, including the layout of ``infos``:

``AutoresetMode.NEXT_STEP`` (default)
    The step after an episode ended resets that env and ignores its action: its
    reward is 0, ``terminated`` and ``truncated`` are False and its row of ``infos``
    holds the reset info (``t``, ``xe``, ``ye``, ``ze``, ``diverged``), so the reward
    terms are masked out (``infos["_reward_tracking"][i]`` is False). Every step reports
    ``infos["metrics"]`` (the episode-so-far values, a dict of arrays with ``_iae_xe``
    ... masks) with ``infos["_metrics"]`` True for the envs that stepped.

``AutoresetMode.SAME_STEP``
    The step that ends an episode also resets the env: the returned observation is the
    new episode's first; ``infos["final_obs"]`` (object array, ``None`` for the other
    envs) holds the last observation of the episode and ``infos["final_info"]`` its
    info (a dict of arrays with masks, including ``metrics``), with ``_final_obs`` and
    ``_final_info`` masks. The top level of ``infos`` holds, for those envs, the new
    episode's reset info. The keys appear only at steps where some episode ended.

Every key ``k`` of ``infos`` comes with a boolean mask ``infos["_k"]`` (Gymnasium's
vector-info convention); all arrays are fresh at every call.

Actions outside the Box [-1, 1] are clipped to it (by the core, as in the single env);
wrong shapes or dtypes raise ``ValueError`` with the expected and given shapes, and
non-finite actions raise ``ValueError`` before any env changes.
"""

from __future__ import annotations

import operator
from typing import Any, ClassVar, Optional, Sequence, Union

import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import ArrayLike, NDArray

from uuv_gym import _core
from uuv_gym._pickle import CorePickle
from uuv_gym.envs import TrackEnv, check_action, fresh_seed, spec_with_limit

__all__ = [
    "STEP_INFO_KEYS",
    "RESET_INFO_KEYS",
    "TrackDirectVectorEnv",
    "TrackGainsVectorEnv",
    "TrackResidualVectorEnv",
    "TrackVectorEnv",
    "check_actions",
    "reset_batch",
    "reset_info_rows",
    "seed_list",
    "seed_range",
]

_KEYS: dict[str, list[str]] = _core.keys()
#: Keys of a single env's step info (besides ``metrics``, the episode so far).
STEP_INFO_KEYS: tuple[str, ...] = tuple(_KEYS["reward_terms"]) + tuple(
    k for k in _KEYS["step_info"] if k != "metrics"
)
#: Keys of a single env's reset info.
RESET_INFO_KEYS: tuple[str, ...] = tuple(_KEYS["reset_info"])
#: Metric names, in the core's order.
METRIC_KEYS: tuple[str, ...] = tuple(_KEYS["metrics"])

_SEED_LIMIT = 2**64
#: Entropy seeds are drawn below this, so that seed + i never wraps (num_envs is capped
#: far below 2**63 by the core).
_SEED_HALF = 2**63

ObsArray = NDArray[np.float32]
ActArray = NDArray[np.float32]
BoolArray = NDArray[np.bool_]


# -- helpers shared with uuv_gym.sb3 -------------------------------------------------


def seed_list(seed: Any, num_envs: int) -> Optional[list[Any]]:
    """Per-env seeds of ``reset(seed=...)``, for the core to validate.

    The core checks every seed of the list (an int in [0, 2**64) or None, not a bool),
    and the list's length, raising ``ValueError`` that names ``seed`` or ``seed[i]``, the
    value and what is allowed; on an error nothing changes. What is left here is the
    conversion of a single int ``s`` into the list ``s, s + 1, ...``.

    Parameters
    ----------
    seed : None, int or sequence of (int or None)
        ``None``: no reseeding; an int ``s``: env i gets ``s + i``; a list, tuple or
        array: one seed (or ``None``) per env.
    num_envs : int
        Number of envs.

    Returns
    -------
    list or None
        None for ``seed=None``, else one entry per env (a sequence as given).

    Raises
    ------
    ValueError
        For a single seed that is no integer, or one whose ``s + num_envs - 1`` leaves
        [0, 2**64) (a sequence is checked by the core).
    """
    if seed is None:
        return None
    if isinstance(seed, (list, tuple, np.ndarray)):
        return list(seed)
    return seed_range(
        seed, num_envs, f"None, a sequence of {num_envs} seeds (int or None), or "
    )


def seed_range(seed: Any, num_envs: int, alternatives: str = "") -> list[int]:
    """The seeds ``s, s + 1, ..., s + num_envs - 1`` of one seed ``s``.

    Parameters
    ----------
    seed : int
        The first env's seed (a Python or NumPy integer, not a bool).
    num_envs : int
        Number of envs.
    alternatives : str
        The caller's other accepted forms, prefixed to the error's "allowed".

    Returns
    -------
    list of int
        One seed per env.

    Raises
    ------
    ValueError
        Naming ``seed``, the value and what is allowed, for a seed that is no integer or
        whose ``s + num_envs - 1`` leaves [0, 2**64) (the core's seed range).
    """
    allowed = (
        f"{alternatives}an integer s with 0 <= s and s + num_envs - 1 < 2**64 (env i is "
        f"seeded s + i; num_envs = {num_envs})"
    )
    try:
        if isinstance(seed, (bool, np.bool_)):
            raise TypeError  # as the core rejects bools in a sequence of seeds
        s = operator.index(seed)
    except TypeError:
        raise ValueError(f"invalid seed: got {seed!r}; allowed: {allowed}") from None
    # The core would reject the expanded list too, but as seed[i] with the value s + i,
    # which the caller never gave.
    if not 0 <= s <= _SEED_LIMIT - num_envs:
        raise ValueError(f"invalid seed: got {s}; allowed: {allowed}")
    return [s + i for i in range(num_envs)]


def reset_batch(
    core: _core.BatchCore,
    seeds: Optional[Sequence[Any]],
    mask: Optional[NDArray[np.bool_]],
    options: Optional[dict[str, Any]],
) -> ObsArray:
    """Resets the envs of ``core`` selected by ``mask`` (all when None), in one call.

    Envs with an int seed restart their generator from it, envs with ``None`` draw
    their next episode. ``options`` go to the core, which validates them (an unknown
    name raises ``ValueError`` listing the allowed ones); on an error nothing changes.

    Parameters
    ----------
    core : BatchCore
        The batch.
    seeds : sequence of (int or None), or None
        One entry per env (validated by the core), or None for no reseeding.
    mask : ndarray of bool, optional
        Envs to reset (also accepted as ``options["reset_mask"]``).
    options : dict, optional
        Reset options for every selected env.

    Returns
    -------
    ndarray of float32, shape (N, obs_dim)
        Every env's current observation.
    """
    return core.reset(
        seeds=None if seeds is None else list(seeds), mask=mask, options=options
    )


check_actions = check_action


def reset_info_rows(
    core: _core.BatchCore,
    rows: Sequence[int],
    step_info: Optional[dict[str, NDArray[Any]]] = None,
) -> dict[str, list[Any]]:
    """Reset-info values (:data:`RESET_INFO_KEYS`) of the envs ``rows``, one list per
    key: from a step's core info (its ``reset_*`` arrays, for the envs that step reset)
    or, after :meth:`reset`, from the core's state of each env."""
    if step_info is not None:
        return {k: step_info[f"reset_{k}"][list(rows)].tolist() for k in RESET_INFO_KEYS}
    got = core.reset_info(np.asarray(rows, dtype=np.int64))
    return {k: got[k].tolist() for k in RESET_INFO_KEYS}


def _parse_autoreset(mode: Union[str, AutoresetMode]) -> AutoresetMode:
    allowed = (
        "AutoresetMode.NEXT_STEP ('NextStep', 'next-step') or "
        "AutoresetMode.SAME_STEP ('SameStep', 'same-step')"
    )
    core_names = {"next-step": AutoresetMode.NEXT_STEP, "same-step": AutoresetMode.SAME_STEP}
    if isinstance(mode, AutoresetMode):
        m = mode
    elif isinstance(mode, str) and mode in core_names:
        # The core's spelling, as `_core.defaults()["env"]["autoreset_mode"]` shows it.
        m = core_names[mode]
    else:
        try:
            m = AutoresetMode(mode)
        except ValueError:
            try:
                m = AutoresetMode[str(mode).upper()]
            except KeyError:
                raise ValueError(
                    f"invalid autoreset_mode: got {mode!r}; allowed: {allowed}"
                ) from None
    if m not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
        raise ValueError(f"invalid autoreset_mode: got {m}; allowed: {allowed}")
    return m


# -- the vector env ------------------------------------------------------------------


class TrackVectorEnv(CorePickle, VectorEnv[ObsArray, ActArray, NDArray[Any]]):
    """A batch of trajectory-tracking envs in one Rust core (see the module docstring).

    Parameters
    ----------
    num_envs : int
        Number of envs (>= 1).
    num_threads : int
        Threads the core steps the envs on (at most ``_core.limits()["max_threads"]``);
        results do not depend on it.
    autoreset_mode : str or AutoresetMode
        ``NEXT_STEP`` (default) or ``SAME_STEP``; in ``metadata["autoreset_mode"]``.
    render_mode : str or None
        Accepted for compatibility with the single env (``"rgb_array"``, ``"human"``);
        the vector env does not render (:meth:`render` returns None): render a single
        env, e.g. ``gymnasium.make(id, render_mode="rgb_array")``, instead.
    **kwargs
        Environment arguments, as for the single env (validated by the core: unknown
        names raise ``ValueError`` listing the allowed ones).

    Notes
    -----
    - ``reset(seed=s)`` seeds env i with ``s + i``; a list gives one seed (or None) per
      env. Without a seed the first reset draws from generators seeded from fresh OS
      entropy at construction.
    - ``reset(options={"reset_mask": m})`` resets only the envs where ``m`` (bool array
      of shape (num_envs,)) is True and returns every env's current observation; other
      options (``scenario``, ``path``, ``disturbance``, ``perturbation``,
      ``initial_state``) apply to every env reset.
    - Actions are clipped to [-1, 1]; see :func:`check_actions` for validation.
    - Envs survive ``pickle`` and ``copy.deepcopy`` mid-episode (the core is serialised
      whole, generators included). ``close()`` may be called more than once; ``step``
      and ``reset`` then raise ``RuntimeError``.
    """

    metadata: dict[str, Any] = {
        **TrackEnv.metadata,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    #: Action mode of the class.
    mode: ClassVar[str] = "residual"

    def __init__(
        self,
        num_envs: int = 1,
        *,
        num_threads: int = 1,
        autoreset_mode: Union[str, AutoresetMode] = AutoresetMode.NEXT_STEP,
        render_mode: Optional[str] = None,
        **kwargs: Any,
    ) -> None:
        self.autoreset_mode = _parse_autoreset(autoreset_mode)
        self._kwargs: dict[str, Any] = dict(kwargs)
        # The core validates every argument (num_envs, num_threads and render_mode too).
        self._core: Optional[_core.BatchCore] = _core.BatchCore(
            self.mode,
            num_envs,
            {**kwargs, "render_mode": render_mode},
            fresh_seed() % _SEED_HALF,
            num_threads,
            self.autoreset_mode == AutoresetMode.SAME_STEP,
        )
        core = self._core
        n = core.num_envs
        self.num_envs = n
        self.render_mode = render_mode
        #: Threads the core steps on (validated by the core).
        self.num_threads = int(num_threads)
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        low, high = core.obs_bounds()
        self.single_observation_space = spaces.Box(low=low, high=high, dtype=np.float32)
        self.single_action_space = spaces.Box(
            low=-1.0, high=1.0, shape=(core.act_dim,), dtype=np.float32
        )
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self._act_shape: tuple[int, int] = (n, core.act_dim)
        # Decisions per episode of the configured scenario, as the single env's.
        self._episode_limit = int(core.env_state(0)["limit"])
        self._spec: Optional[EnvSpec] = None
        self.closed = False

    @property  # type: ignore[override]
    def spec(self) -> Optional[EnvSpec]:
        """The spec ``gymnasium.make_vec`` set, with ``max_episode_steps`` the decisions
        after which every env truncates its episodes (as the single env's ``spec``)."""
        return spec_with_limit(self._spec, self._episode_limit)

    @spec.setter
    def spec(self, value: Optional[EnvSpec]) -> None:
        self._spec = value

    # -- Gymnasium API ----------------------------------------------------------------

    def reset(
        self,
        *,
        seed: Union[int, Sequence[Optional[int]], None] = None,
        options: Optional[dict[str, Any]] = None,
    ) -> tuple[ObsArray, dict[str, Any]]:
        """Resets every env, or those selected by ``options["reset_mask"]``.

        Parameters
        ----------
        seed : int, sequence of (int or None), or None
            An int ``s`` seeds env i with ``s + i``; a sequence gives one seed per env;
            None draws the next episode of every env's generator.
        options : dict, optional
            ``reset_mask`` (bool array of shape (num_envs,)) and the single env's reset
            options, applied to every env reset.

        Returns
        -------
        obs : ndarray of float32, shape (num_envs, obs_dim)
            Every env's current observation.
        infos : dict
            Reset info (``t``, ``xe``, ``ye``, ``ze``, ``diverged``) of the envs reset,
            with ``_key`` masks.

        Raises
        ------
        ValueError
            For invalid seeds, masks or options (nothing changes then).
        """
        core = self._live_core()
        seeds = seed_list(seed, self.num_envs)
        if options is not None and not isinstance(options, dict):
            raise ValueError(
                f"invalid options: got {type(options).__name__}; allowed: a dict or "
                "None"
            )
        mask = None if not options else options.get("reset_mask")
        if mask is not None and not np.any(np.asarray(mask) == True):  # noqa: E712
            # Gymnasium's rule: a partial reset selects at least one env (the core, which
            # checks the mask's type and length, would reset none).
            raise ValueError(
                'invalid options["reset_mask"]: no env selected; allowed: a bool array '
                f"of shape ({self.num_envs},) with at least one True"
            )
        obs = reset_batch(core, seeds, None, options)
        if seeds is not None and not isinstance(seed, (list, tuple, np.ndarray)):
            super().reset(seed=seeds[0])
        rows = (
            np.arange(self.num_envs)
            if mask is None
            else np.flatnonzero(np.asarray(mask, dtype=np.bool_))
        )
        vals = reset_info_rows(core, rows.tolist())
        infos: dict[str, Any] = {}
        sel = np.zeros(self.num_envs, dtype=np.bool_)
        sel[rows] = True
        for k in RESET_INFO_KEYS:
            dtype = np.bool_ if k == "diverged" else np.float64
            arr = np.zeros(self.num_envs, dtype=dtype)
            arr[rows] = vals[k]
            infos[k] = arr
            infos[f"_{k}"] = sel.copy()
        return obs, infos

    def step(
        self, actions: ArrayLike
    ) -> tuple[ObsArray, NDArray[np.float64], BoolArray, BoolArray, dict[str, Any]]:
        """Steps every env (autoresetting as set by ``autoreset_mode``).

        Parameters
        ----------
        actions : array_like, shape (num_envs, act_dim)
            float32 (other real dtypes, e.g. float64, are cast), clipped to [-1, 1].

        Returns
        -------
        obs : ndarray of float32, shape (num_envs, obs_dim)
        rewards : ndarray of float64, shape (num_envs,)
        terminations, truncations : ndarray of bool, shape (num_envs,)
        infos : dict
            Dict of arrays with ``_key`` masks (see the module docstring).

        Raises
        ------
        ValueError
            For a wrong shape or dtype, or non-finite values (then no env changes).
        """
        core = self._live_core()
        a = check_actions(actions, self._act_shape)
        obs, rewards, terminated, truncated, ci = core.step(a)
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            infos = self._same_step_infos(core, ci)
        else:
            infos = self._next_step_infos(ci)
        return obs, rewards, terminated, truncated, infos

    def render(self) -> None:
        """Does nothing and returns None: the vector env does not render.

        Render a single env instead (``gymnasium.make(id, render_mode="rgb_array")``),
        e.g. reset with the seed of the row of interest.
        """
        return None

    def close_extras(self, **kwargs: Any) -> None:
        """Releases the core (``close()`` may be called more than once)."""
        self._core = None

    # -- extras -----------------------------------------------------------------------

    def env_state(self, i: int) -> dict[str, Any]:
        """The core's current sample of env ``i`` (as the single env's
        ``core_state``)."""
        return self._live_core().env_state(i)

    def __repr__(self) -> str:
        name = type(self).__name__
        ident = f"{self.spec.id}, " if self.spec is not None else ""
        return (
            f"{name}({ident}num_envs={self.num_envs}, "
            f"autoreset_mode={self.autoreset_mode})"
        )

    # -- internals --------------------------------------------------------------------

    def _live_core(self) -> _core.BatchCore:
        if self._core is None:
            raise RuntimeError(f"{type(self).__name__} is closed")
        return self._core

    def _next_step_infos(self, ci: dict[str, NDArray[Any]]) -> dict[str, Any]:
        n = self.num_envs
        stepped = ~ci["was_reset"]
        # The core fills a reset row with its reset info and zeros elsewhere.
        infos: dict[str, Any] = {}
        for k in STEP_INFO_KEYS:
            mask = np.ones(n, dtype=np.bool_) if k in RESET_INFO_KEYS else stepped.copy()
            if mask.any():
                infos[k] = ci[k]
                infos[f"_{k}"] = mask
        if stepped.any():
            infos["metrics"] = _metrics_info(ci["metrics"], stepped)
            infos["_metrics"] = stepped.copy()
        return infos

    def _same_step_infos(
        self, core: _core.BatchCore, ci: dict[str, NDArray[Any]]
    ) -> dict[str, Any]:
        n = self.num_envs
        ended = ci["ended"]
        infos: dict[str, Any] = {}
        if not ended.any():
            for k in STEP_INFO_KEYS:
                infos[k] = ci[k]
                infos[f"_{k}"] = np.ones(n, dtype=np.bool_)
            infos["metrics"] = _metrics_info(ci["metrics"], None)
            infos["_metrics"] = np.ones(n, dtype=np.bool_)
            return infos
        rows = np.flatnonzero(ended)
        final_obs = np.full(n, None, dtype=object)
        fo = ci["final_obs"]
        for i in rows:
            final_obs[i] = fo[i].copy()
        infos["final_obs"] = final_obs
        infos["_final_obs"] = ended.copy()
        final: dict[str, Any] = {}
        for k in STEP_INFO_KEYS:
            v = ci[k]
            final[k] = np.where(ended, v, np.zeros((), dtype=v.dtype))
            final[f"_{k}"] = ended.copy()
        final["metrics"] = _metrics_info(ci["metrics"], ended)
        final["_metrics"] = ended.copy()
        infos["final_info"] = final
        infos["_final_info"] = ended.copy()
        vals = reset_info_rows(core, rows.tolist(), ci)
        kept = ~ended
        for k in STEP_INFO_KEYS:
            arr = ci[k].copy()
            if k in RESET_INFO_KEYS:
                arr[rows] = vals[k]
                mask = np.ones(n, dtype=np.bool_)
            else:
                arr[rows] = 0
                mask = kept.copy()
            if mask.any():
                infos[k] = arr
                infos[f"_{k}"] = mask
        if kept.any():
            infos["metrics"] = _metrics_info(ci["metrics"], kept)
            infos["_metrics"] = kept.copy()
        return infos


def _metrics_info(
    metrics: NDArray[np.float64], rows: Optional[NDArray[np.bool_]]
) -> dict[str, Any]:
    """The ``metrics`` sub-dict of a vector info: one masked array per metric, for the
    envs ``rows`` (all when None)."""
    out: dict[str, Any] = {}
    n = metrics.shape[0]
    for j, k in enumerate(METRIC_KEYS):
        if rows is None:
            out[k] = metrics[:, j].copy()
            out[f"_{k}"] = np.ones(n, dtype=np.bool_)
        else:
            out[k] = np.where(rows, metrics[:, j], 0.0)
            out[f"_{k}"] = rows.copy()
    return out


class TrackResidualVectorEnv(TrackVectorEnv):
    """Vector ``uuv_gym/TrackResidual-v0``: residual on the baseline's input."""

    mode = "residual"


class TrackGainsVectorEnv(TrackVectorEnv):
    """Vector ``uuv_gym/TrackGains-v0``: scheduling of the baseline's gains."""

    mode = "gains"


class TrackDirectVectorEnv(TrackVectorEnv):
    """Vector ``uuv_gym/TrackDirect-v0``: the input itself."""

    mode = "direct"
