"""Gymnasium environments: trajectory tracking with the paper's PPG + OPSMC + DO loop.

The classes here are thin: each holds a :class:`uuv_gym._core.BatchCore` of one
environment (the same Rust code the vector environments and :func:`uuv_gym.simulate`
run), builds the spaces from the core's declared bounds, turns the core's outputs into
``info`` dicts and draws pictures. No physics is computed in Python.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any, ClassVar, Optional, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from numpy.typing import NDArray

from uuv_gym import _core
from uuv_gym._pickle import CorePickle
from uuv_gym.render import TrackCanvas
from uuv_gym.simulate import METRIC_KEYS  # noqa: F401  (re-exported)

__all__ = [
    "ENV_IDS",
    "MODES",
    "REWARD_TERMS",
    "TrackDirectEnv",
    "TrackEnv",
    "TrackGainsEnv",
    "TrackResidualEnv",
    "fresh_seed",
    "spec_with_limit",
]

#: Registered ids and their action modes.
MODES: dict[str, str] = {
    "uuv_gym/TrackResidual-v0": "residual",
    "uuv_gym/TrackGains-v0": "gains",
    "uuv_gym/TrackDirect-v0": "direct",
}
#: Registered ids.
ENV_IDS: tuple[str, ...] = tuple(MODES)
#: Names of the reward terms, in the order the core reports them; each is in ``info``.
REWARD_TERMS: tuple[str, ...] = tuple(_core.keys()["reward_terms"])

ObsType = NDArray[np.float32]
ActType = NDArray[np.float32]


def fresh_seed() -> int:
    """A 64-bit seed from operating-system entropy."""
    return int(np.random.SeedSequence().entropy) % (2**64)  # type: ignore[arg-type]


def check_action(action: Any, shape: tuple[int, ...]) -> NDArray[np.float32]:
    """Validates an action (or a batch of actions) and returns it as float32.

    Parameters
    ----------
    action : array_like
        The action, or one row per env.
    shape : tuple of int
        Expected shape: ``(act_dim,)`` or ``(num_envs, act_dim)``.

    Returns
    -------
    ndarray of float32, C-contiguous
        The action. Other real dtypes (e.g. float64) are cast; their finite values are
        first clipped to the Box [-1, 1] so that a large finite value stays finite.
        Non-finite values are passed on: the core rejects them with a ``ValueError`` and
        leaves every state unchanged.

    Raises
    ------
    ValueError
        For a non-numeric dtype or a wrong shape (the message names the expected and the
        given shape).
    """
    a = np.asarray(action)
    if a.dtype.kind not in "fiu":
        raise ValueError(
            f"action has dtype {a.dtype} and shape {a.shape}; expected a real "
            f"numeric (float32) array of shape {shape}"
        )
    if a.shape != shape:
        raise ValueError(f"action has shape {a.shape}; expected shape {shape}")
    if a.dtype == np.float32:
        return np.ascontiguousarray(a)
    a64 = a.astype(np.float64)
    with np.errstate(invalid="ignore"):
        a64 = np.where(np.isfinite(a64), np.clip(a64, -1.0, 1.0), a64)
    return np.ascontiguousarray(a64, dtype=np.float32)


def spec_with_limit(spec: Optional[EnvSpec], limit: int) -> Optional[EnvSpec]:
    """``spec`` with ``max_episode_steps`` set to ``limit``, the decisions after which the
    env truncates its episodes itself.

    The ids are registered without ``max_episode_steps``, so that ``gymnasium.make``
    adds no ``TimeLimit`` (one at the random scenarios' 600 decisions would cut the
    paper scenarios' full runs short); the made env's spec reports its own limit
    instead, as a ``TimeLimit`` would.

    Parameters
    ----------
    spec : EnvSpec or None
        The spec ``gymnasium.make`` or ``gymnasium.make_vec`` set (None for an env
        constructed directly).
    limit : int
        The core's episode limit for the env's configured scenario.

    Returns
    -------
    EnvSpec or None
        A copy with the limit (``spec`` itself when it already says so).
    """
    if spec is None or spec.max_episode_steps == limit:
        return spec
    return dataclasses.replace(spec, max_episode_steps=limit)


def _human_window_problem() -> Optional[str]:
    """Why ``render_mode="human"`` cannot show its matplotlib window here, or None.

    The window needs an interactive matplotlib backend; without a display (no
    ``DISPLAY`` or ``WAYLAND_DISPLAY``) matplotlib falls back to Agg, which draws the
    frames off-screen and shows nothing. Without matplotlib, None: rendering then
    raises ``ImportError`` naming it.
    """
    try:
        import matplotlib
        import matplotlib.pyplot  # noqa: F401  (resolves matplotlib's automatic backend)
    except ImportError:
        return None
    backend = str(matplotlib.get_backend())
    try:
        from matplotlib.backends import BackendFilter, backend_registry

        off_screen = backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE)
    except ImportError:  # matplotlib < 3.9
        from matplotlib import rcsetup

        off_screen = list(getattr(rcsetup, "non_interactive_bk", []))
    if backend.lower() in (b.lower() for b in off_screen):
        return f"matplotlib's backend is {backend!r}, which draws off-screen"
    return None


class TrackEnv(CorePickle, gym.Env[ObsType, ActType]):
    """Trajectory tracking of the NPS AUV II with the paper's guidance and control.

    ## Description

    A 4-DOF underactuated underwater vehicle (surge, sway, heave, yaw; Eq. 2 of Liu,
    Zhang, Zhang 2024, NPS AUV II coefficients) tracks a 3-D reference trajectory. The
    baseline is the paper's method: projected perpendicular guidance (Eqs. 3-7) turns the
    path errors into a virtual heading and speed, sliding-mode controllers (Eqs. 10-20)
    with a disturbance observer (Eq. 25) compute the surge force, yaw moment and heave
    force, and an input optimisation (Eq. 23) smooths them. Everything follows the
    project's ``SPEC.md`` (control period 0.1 s, zero-order hold, RK4). The agent acts
    once per *decision* (``decision_period``, @decision_period@ s by default: whole control
    periods with the action held) in one of three modes:

    - ``TrackResidual-v0``: adds a residual to the baseline's input;
    - ``TrackGains-v0``: schedules the baseline's nine guidance and controller gains;
    - ``TrackDirect-v0``: sets the input itself (no baseline).

    A zero action in the residual and gains modes reproduces the baseline exactly: with
    ``scenario="paper-line"`` an episode of zero actions is bitwise the trajectory of
    ``uuv_gym.simulate("paper-line", "opsmc_do")``.

    ## Action Space

    ``Box(-1, 1, (n,), float32)``; values outside are clipped to the box.

    | mode | n | applied input |
    |---|---|---|
    | residual | 3 | tau = tau_base + a * residual_scale (tau_u [N], tau_r [N m], tau_w [N]) |
    | gains | 9 | baseline with gain_i = paper_gain_i * gain_range ** a_i, gains k_x1, k_x2, k_y1, k_y2, k_u, k_psi, k_s1, k_z, k_s2 |
    | direct | 3 | tau = a * tau_max |

    Actuator limits (``tau_limits``), when set, saturate the applied input; the OPSMC
    recursion runs on the baseline's own output and the observer sees the applied input.

    ## Observation Space

    ``Box(low, high, (@OBS_DIM@,), float32)`` (@OBS_DIMS@; the table below is this
    class's, from ``uuv_gym._core.observation_layout``).
    Each entry is a scaled physical quantity clipped to its bounds (+-10 unless given),
    evaluated at the decision's sample. The set is what a policy needs to act like (and
    better than) the controller: the path-frame errors the guidance works on, heading and
    speed errors against the references the controller follows, the velocities, the
    sliding variables the SMC drives to zero, the observer's disturbance estimate, the
    path's turn rate and speed (the feed-forward the guidance uses), the elapsed time
    (saturating, so the initial transient is recognisable whatever the episode
    length; truncation is handled by the learner's bootstrapping), the baseline's input (so
    that a residual is relative to something seen) and the previous action.

    @OBSERVATION_TABLE@

    ## Rewards

    The reward of a decision is the sum of four terms, each in ``info``; tracking and
    effort are means over the decision's control samples, in the spirit of the paper's
    IAE and ISV (Eq. 28):

    - ``reward_tracking`` = -(w_xe |x_e| + w_ye |y_e| + w_ze |z_e|), defaults @w_xe@,
      @w_ye@, @w_ze@ per m (depth errors are an order of magnitude smaller than the others under
      the baseline, so they weigh more per metre);
    - ``reward_effort`` = -w_effort * sum_i (tau_i / 5e3)^2, default @w_effort@;
    - ``reward_action`` = -w_action * mean_i a_i^2 (residual and gains modes), default
      @w_action@;
    - ``reward_termination`` = -w_termination (default @w_termination@) when the episode terminates.

    ## Starting State

    ``scenario="random"`` (default) draws per episode, from the env's own generator: a
    path (paper line, paper curve, 3-D polyline of 3-6 segments at 3-6 m/s, sinusoid,
    helix), a disturbance (Eq. 27 with random phases, random Fourier series at
    0.005-0.1 rad/s, first-order Gauss-Markov, random steps, none, or a mixture) scaled by
    ``disturbance_scale`` in @disturbance_scale@ of the paper's amplitudes, a plant perturbation of
    every coefficient, W and I_z in [-p, p] (``perturbation``, @perturbation@; controller and
    observer stay nominal), and an initial state offset from the path's start by up to
    @max_along_offset@ m along, @max_cross_offset@ m across, @max_depth_offset@ m in depth
    and @max_heading_error@ rad in heading, at a surge speed in @speed_range@ m/s (the
    defaults).
    ``scenario="paper-line"`` or ``"paper-curve"`` runs the paper's case exactly as
    ``simulate`` does. ``reset(options=...)`` can fix any part for one episode:
    ``scenario``, ``path`` (a family name, a list of names, or a dict such as
    ``{"type": "helix", "radius": 500, "omega": 0.01}``), ``disturbance`` (family name or
    dict such as ``{"type": "paper", "scale": 1.2}``), ``perturbation`` (a maximum p or a
    dict of relative deltas by coefficient name) and ``initial_state`` (8 numbers).

    ## Episode End

    - Termination: the state leaves the validity envelope of the model (SPEC revision 2:
      0 <= u <= 25 m/s, |v|, |w| <= 10 m/s, |r| <= 5 rad/s, every state finite) or the
      computed input is non-finite (``info["diverged"]``), or |y_e| > ``max_cross_track`` (@max_cross_track@ m) or
      |z_e| > ``max_depth_error`` (@max_depth_error@ m), at the first control sample where it happens
      (also inside a decision).
    - Truncation: ``max_episode_steps`` decisions (@max_episode_steps@) for random
      scenarios; the paper scenarios run their full @PAPER_DURATION@ s. The env
      truncates itself, and the made env's ``spec.max_episode_steps`` is that limit
      (no TimeLimit is added). ``gym.make(..., max_episode_steps=N)`` is Gymnasium's
      own argument: it adds a TimeLimit of N decisions on top (the spec then says N),
      which can only shorten episodes; to lengthen them, pass ``max_episode_steps``
      to the env class or to ``gym.make_vec``, where it is the env's argument.

    ``info["metrics"]`` holds the episode's IAE and ISV so far (the keys of
    ``simulate``) at every step, so it is there at every episode end, also when an outer
    ``TimeLimit`` truncates. Nothing returned is ever NaN.

    ## Arguments

    >>> import gymnasium as gym
    >>> import uuv_gym
    >>> env = gym.make("@ENV_ID@", scenario="paper-line")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (@OBS_DIM@,)
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample() * 0)
    >>> sorted(k for k in info if k.startswith("reward_"))
    ['reward_action', 'reward_effort', 'reward_termination', 'reward_tracking']

    @ARGUMENTS_TABLE@

    ## Version History

    - v0: initial release.
    """

    metadata: ClassVar[dict[str, Any]] = {  # type: ignore[misc]
        "render_modes": ["rgb_array", "human"],
        "render_fps": 30,
    }
    #: Action mode of the class.
    mode: ClassVar[str] = "residual"
    _transient: ClassVar[tuple[str, ...]] = ("_human",)

    def __init__(self, render_mode: Optional[str] = None, **kwargs: Any) -> None:
        num_envs = kwargs.pop("num_envs", 1)
        if num_envs != 1 or isinstance(num_envs, bool):
            raise ValueError(
                f"invalid num_envs: got {num_envs!r}; allowed: 1 (a single env; "
                "gymnasium.make_vec builds a batch)"
            )
        self._kwargs: dict[str, Any] = dict(kwargs)
        # The core validates every argument, render_mode included.
        self._core = _core.BatchCore(
            self.mode, 1, {**kwargs, "render_mode": render_mode}, fresh_seed()
        )
        self.render_mode = render_mode
        low, high = self._core.obs_bounds()
        self.observation_space = spaces.Box(low=low, high=high, dtype=np.float32)
        self.action_space = spaces.Box(
            low=-1.0, high=1.0, shape=(self._core.act_dim,), dtype=np.float32
        )
        self._act_shape: tuple[int, ...] = (self._core.act_dim,)
        # Decisions per episode of the configured scenario (the core has drawn the first
        # episode): max_episode_steps for random scenarios, the paper's duration for the
        # paper ones; reported by `spec`.
        self._episode_limit = int(self._core.env_state(0)["limit"])
        self._spec: Optional[EnvSpec] = None
        self._canvas: Optional[TrackCanvas] = None
        self._human: Any = None
        self._closed = False
        if render_mode == "human":
            problem = _human_window_problem()
            if problem is not None:
                gym.logger.warn(
                    f'render_mode="human" cannot show a window: {problem}, so the '
                    "frames are drawn and never seen. Use render_mode=\"rgb_array\" to "
                    "get them as arrays (to save or display yourself, e.g. with "
                    "gymnasium.wrappers.RecordVideo), or run with a display (DISPLAY set) "
                    "and an interactive backend (e.g. MPLBACKEND=TkAgg or QtAgg).",
                    stacklevel=2,
                )

    # -- Gymnasium API ---------------------------------------------------------------

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[ObsType, dict[str, Any]]:
        """Start an episode.

        Parameters
        ----------
        seed : int, optional
            Restarts the env's generator (the episode then depends on ``seed`` only).
        options : dict, optional
            Fixes parts of this episode: ``scenario``, ``path``, ``disturbance``,
            ``perturbation``, ``initial_state`` (see the class docstring).

        Returns
        -------
        obs : ndarray of float32
            First observation.
        info : dict
            ``t``, ``xe``, ``ye``, ``ze`` and ``diverged`` at the first sample.
        """
        if self._closed:
            raise RuntimeError(f"{type(self).__name__} is closed; create a new env")
        # The core validates the seed and the options first: on an error nothing changes.
        obs = self._core.reset(
            seeds=None if seed is None else [seed], options=options
        )[0]
        super().reset(seed=seed)
        st = self._core.env_state(0)
        info = {
            "t": st["t"],
            "xe": st["xe"],
            "ye": st["ye"],
            "ze": st["ze"],
            "diverged": st["diverged"],
        }
        if self.render_mode is not None:
            # The core keeps the track (positions per step) until a frame is drawn.
            self._core.keep_track(True)
            self._canvas = TrackCanvas()
            self._record(st)
            if self.render_mode == "human":
                self.render()
        return obs, info

    def step(
        self, action: ActType
    ) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        """Take one decision.

        Parameters
        ----------
        action : ndarray of shape (n,)
            Action in [-1, 1] (clipped).

        Returns
        -------
        obs, reward, terminated, truncated, info
            ``info`` holds every reward term, ``t``, ``xe``, ``ye``, ``ze``,
            ``diverged``, ``saturated`` (control samples at an actuator limit so far) and
            ``metrics`` (the episode so far).

        Raises
        ------
        ValueError
            For an action of the wrong shape or dtype or with non-finite values (the
            state is then unchanged).
        """
        if self._closed:
            raise RuntimeError(f"{type(self).__name__} is closed; create a new env")
        a = check_action(action, self._act_shape)
        res = self._core.step_single(a)
        info = res.info
        if self.render_mode == "human":
            self.render()
        return res.obs, res.reward, res.terminated, res.truncated, info

    def render(self) -> Optional[NDArray[np.uint8]]:  # type: ignore[override]
        """Picture of the track so far: plan view (left) and depth against time (right).

        Returns
        -------
        ndarray of uint8, shape (H, W, 3), or None
            The frame for ``render_mode="rgb_array"``; ``"human"`` shows it in a
            matplotlib window and returns None (which needs a display and an
            interactive backend: with an off-screen one such as Agg the env warns at
            construction).
        """
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; returning None")
            return None
        if self._canvas is None:
            self._canvas = TrackCanvas()
            self._record(self._core.env_state(0))
        self._flush()
        frame = self._canvas.draw()
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def close(self) -> None:
        """Release the window, if any (safe to call more than once); ``step`` and
        ``reset`` then raise ``RuntimeError``."""
        if self._human is not None:
            try:
                import matplotlib.pyplot as plt

                plt.close(self._human[0])
            except Exception:  # pragma: no cover - best effort on shutdown
                pass
            self._human = None
        self._closed = True

    @property  # type: ignore[override]
    def spec(self) -> Optional[EnvSpec]:
        """The spec ``gymnasium.make`` set, with ``max_episode_steps`` the decisions
        after which this env truncates (the core's limit for its configured scenario:
        ``max_episode_steps`` for random ones, the paper's duration in decisions for the
        paper ones); None when constructed directly."""
        return spec_with_limit(self._spec, self._episode_limit)

    @spec.setter
    def spec(self, value: Optional[EnvSpec]) -> None:
        self._spec = value

    # -- state of the core -----------------------------------------------------

    def core_state(self) -> dict[str, Any]:
        """The current sample of the core: ``state`` (x, y, z, psi, u, v, w, r), ``t``,
        ``k``, ``p_d``, errors, ``tau_base``, ``fhat``, ``metrics`` and episode counters.
        """
        return self._core.env_state(0)

    def __getstate__(self) -> dict[str, Any]:
        self._flush()
        return super().__getstate__()

    def __setstate__(self, state: dict[str, Any]) -> None:
        super().__setstate__(state)
        if self._core is not None and self.render_mode is not None:
            self._core.keep_track(True)

    # -- helpers -----------------------------------------------------------------------------

    def _flush(self) -> None:
        """Hands the core's track since the last frame to the canvas."""
        if self._canvas is not None and self._core is not None:
            for row in self._core.take_track():
                self._canvas.add(row[0], row[1:4], row[4:7])

    def _record(self, st: dict[str, Any]) -> None:
        if self._canvas is not None:
            self._canvas.add(st["t"], st["state"][:3], st["p_d"])

    def _show(self, frame: NDArray[np.uint8]) -> None:
        import matplotlib.pyplot as plt

        if self._human is None:
            fig, ax = plt.subplots(figsize=(frame.shape[1] / 100, frame.shape[0] / 100))
            ax.set_axis_off()
            im = ax.imshow(frame)
            self._human = (fig, im)
            plt.show(block=False)
        else:
            self._human[1].set_data(frame)
        plt.pause(1.0 / self.metadata["render_fps"])


#: Type and description of every constructor argument, from the core's declaration
#: (defaults come from ``_core.defaults()``).
ARG_DOCS: dict[str, tuple[str, str]] = {
    d["name"]: (d["kind"], d["doc"]) for d in _core.arg_docs()
}


def _fmt(v: Any) -> str:
    """A default value as the docstring tables show it."""
    if v is None:
        return "None"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, tuple)):
        if len(set(map(repr, v))) == 1 and len(v) == 3:
            return _fmt(v[0])
        return "(" + ", ".join(_fmt(x) for x in v) + ")"
    return str(v)


def _observation_table(mode: str) -> str:
    rows = ["| index | name | quantity | scale | min | max |", "|---|---|---|---|---|---|"]
    for e in _core.observation_layout(mode):
        unit = f" {e['unit']}" if e["unit"] else ""
        rows.append(
            f"| {e['index']} | {e['name']} | {e['quantity']} | {e['scale']:g}{unit} "
            f"| {e['low']:g} | {e['high']:g} |"
        )
    return "\n    ".join(rows)


def _arguments_table() -> str:
    defaults = _core.defaults()["env"]
    rows = ["| parameter | type | default | description |", "|---|---|---|---|"]
    for name, value in defaults.items():
        kind, what = ARG_DOCS.get(name, ("", ""))
        rows.append(f"| {name} | {kind} | {_fmt(value)} | {what} |")
    return "\n    ".join(rows)


def _doc(mode: str, env_id: str) -> str:
    """The class docstring of ``mode``: the template above with the core's observation
    layout, defaults and paper duration filled in (no copies of them here)."""
    defaults = _core.defaults()["env"]
    doc = (_TEMPLATE or "").replace(
        "@OBSERVATION_TABLE@", _observation_table(mode)
    )
    doc = doc.replace("@ARGUMENTS_TABLE@", _arguments_table())
    doc = doc.replace("@OBS_DIM@", str(len(_core.observation_layout(mode))))
    doc = doc.replace("@ENV_ID@", env_id)
    dims = ", ".join(
        f"{len(_core.observation_layout(m))} in the {m} mode"
        for m in ("residual", "gains", "direct")
    )
    doc = doc.replace("@OBS_DIMS@", dims)
    doc = doc.replace("@PAPER_DURATION@", f"{_core.PAPER_DURATION:g}")
    return re.sub(r"@([a-z_]+)@", lambda m: _fmt(defaults[m.group(1)]), doc)


_TEMPLATE = TrackEnv.__doc__
TrackEnv.__doc__ = _doc("residual", "uuv_gym/TrackResidual-v0")


class TrackResidualEnv(TrackEnv):
    __doc__ = TrackEnv.__doc__
    mode = "residual"


class TrackGainsEnv(TrackEnv):
    __doc__ = _doc("gains", "uuv_gym/TrackGains-v0")
    mode = "gains"


class TrackDirectEnv(TrackEnv):
    __doc__ = _doc("direct", "uuv_gym/TrackDirect-v0")
    mode = "direct"
