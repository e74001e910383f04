"""The native module `uuv_gym._core`.

Type stub of the Rust core's pyo3 binding (``src/python.rs``). Every number of the
project comes from here; :mod:`uuv_gym.simulate` wraps :func:`simulate`'s dict in a
``SimResult``.
"""

from typing import Any, Mapping, Optional, Sequence, final

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "BatchCore",
    "COEFFICIENT_NAMES",
    "DEFAULT_OPSMC_WEIGHTS",
    "DISTURBANCE_FAMILIES",
    "ENV_ARGS",
    "GAIN_NAMES",
    "InternalError",
    "PAPER_INITIAL_STATE",
    "PATH_FAMILIES",
    "RESET_OPTIONS",
    "SCHEDULED_GAINS",
    "StepResult",
    "PAPER_DURATION",
    "__version__",
    "arg_docs",
    "check_name",
    "defaults",
    "keys",
    "limits",
    "observation_layout",
    "paper_gains",
    "parse_suite",
    "ranges",
    "set_simd",
    "simd_info",
    "simulate",
]

__version__: str
"""Version of the Rust crate the module was built from."""

GAIN_NAMES: list[str]
"""Names accepted by ``simulate(gains=...)``, in the core's order: ``k_x1, k_x2, k_y1,
k_y2, k_u, k_psi, k_s1, k_z, k_s2, l_u, l_v, l_w, l_r, l_fu, l_fv, l_fw, l_fr``."""

COEFFICIENT_NAMES: list[str]
"""Names accepted by ``simulate(perturbation=...)``: the NPS AUV II coefficients of SPEC
Section 1 (``X_udot`` ... ``N_prop``, ``C_d0``), ``W`` and ``I_z``."""

class InternalError(RuntimeError):
    """An internal error of the core (a Rust panic caught at the boundary); please
    report it. Configuration and input errors are always ``ValueError``."""

def simulate(scenario: str, controller: str, **kwargs: Any) -> dict[str, Any]:
    """Runs one closed loop and returns its recorded arrays and metrics as a dict.

    The arguments are :func:`uuv_gym.simulate`'s (``t_final``, ``dt``, ``n_sub``,
    ``guidance``, ``derivative``, ``observer_gains``, ``gains``, ``opsmc_weights``,
    ``tau_limits``, ``perturbation``, ``disturbance``, ``initial_state``) plus
    ``record``; omitted ones take :func:`defaults`'s ``"simulate"`` values. They are
    converted into the core's typed configuration (unknown names, wrong types, bools
    for numbers, sets for sequences, cycles and nesting beyond 16 levels are
    ``ValueError`` naming the field path).

    The dict has the float64 NumPy arrays ``t`` (K',), ``state`` (K', 8), ``xe``, ``ye``,
    ``ze``, ``psi_d``, ``u_d``, ``psi_ref``, ``r_ref``, ``rdot_ref``, ``u_ref``,
    ``udot_ref`` (K',), ``p_d``, ``tau_nom``, ``tau`` (K', 3), ``f``, ``fhat`` (K', 4) and
    ``final_state`` (8,); ``metrics`` (dict of str to float), ``diverged`` (bool) and
    ``t_end`` (float). With ``record=False`` the per-sample arrays are empty (length 0)
    while metrics, ``diverged``, ``t_end`` and ``final_state`` are still reported.

    Long runs release the GIL and stop with ``KeyboardInterrupt`` on Ctrl-C.
    """

def defaults() -> dict[str, Any]:
    """Every argument's default: ``{"paper_duration": float, "simulate": {...},
    "env": {...}, "reset": {...}}`` (tuples as lists, None where optional)."""

def observation_layout(mode: str) -> list[dict[str, Any]]:
    """The observation of ``mode`` ("residual", "gains", "direct"), one dict per entry
    with ``index, name, quantity, scale, unit, low, high``."""

def keys() -> dict[str, list[str]]:
    """Key names: ``metrics``, ``reward_terms``, ``step_info``, ``reset_info``,
    ``env_args``, ``reset_options``, ``simulate_args``, ``path_families``,
    ``disturbance_families``, and the accepted names of every choice: ``scenarios``,
    ``env_scenarios``, ``controllers``, ``guidance``, ``derivative``,
    ``observer_gains``, ``simulate_disturbances``, ``render_modes``,
    ``autoreset_modes``."""

def check_name(field: str, value: str) -> None:
    """Raises ``ValueError`` naming ``field`` unless ``value`` is 1 to 64 letters, digits,
    ``_``, ``.`` or ``-`` starting with a letter or digit (suite, group and experiment
    names)."""

def arg_docs() -> list[dict[str, str]]:
    """Every env constructor argument's ``{name, kind, doc}``, in declaration order."""

def limits() -> dict[str, Any]:
    """The documented resource caps (``max_envs``, ``max_recorded_samples``, ...)."""

def ranges() -> list[dict[str, Any]]:
    """The float range table: ``{field, min, max, unit, note}`` per field."""

def parse_suite(suite: Mapping[str, Any], rows: Optional[int] = None) -> dict[str, Any]:
    """Validates a bench suite (``name``, ``description``, ``group`` list) and returns
    it resolved, defaults filled; errors name the field path, e.g.
    ``group[1].env.perturbation``. ``rows`` (default 1) is the number of result rows
    (controllers) kept per episode, for the results-memory cap (``limits()``'s
    ``max_result_bytes``)."""

def simd_info() -> dict[str, Any]:
    """The SIMD dispatch level: ``active`` (str, the level in use), ``detected`` (str,
    the best one of this CPU), ``available`` (list of str, the levels this CPU runs,
    lowest first) and ``lanes`` (int, vehicles the active level's batch steps together).
    At ``avx2`` and ``avx512``, :func:`simulate` and the single env run code compiled
    for AVX2 too (the same bits)."""

def set_simd(level: str | None) -> None:
    """Forces the dispatch level of every later batch step, :func:`simulate` and
    single-env step: ``"scalar"``, ``"avx2"`` or
    ``"avx512"`` (one this CPU supports), or None for the default (``UUV_GYM_SIMD`` when
    set, else the detected level). Raises ``ValueError`` naming ``level``, the value and
    the allowed ones (nothing changes). Results are bitwise the same at every level."""

PAPER_DURATION: float
"""The paper's run length [s] (SPEC Section 3)."""

def paper_gains() -> dict[str, float]:
    """The paper's gains as a dict keyed by :data:`GAIN_NAMES`."""

PAPER_INITIAL_STATE: list[float]
"""The paper's initial state x, y, z, psi, u, v, w, r (SPEC Section 3)."""

DEFAULT_OPSMC_WEIGHTS: list[float]
"""The default OPSMC weights (w1, w2, w3) of SPEC Section 6."""

ENV_ARGS: list[str]
"""Environment constructor arguments the core accepts (besides the front-end names
``render_mode``, ``num_envs``, ``num_threads``, ``autoreset_mode``)."""

RESET_OPTIONS: list[str]
"""Reset options the core accepts (``reset_mask`` is handled by the vector env)."""

PATH_FAMILIES: list[str]
"""Path families of randomised scenarios."""

DISTURBANCE_FAMILIES: list[str]
"""Disturbance families of randomised scenarios."""

SCHEDULED_GAINS: list[str]
"""The nine gains of the TrackGains action, in action order."""

@final
class BatchCore:
    """A batch of environments stepped in one call with the GIL released.

    ``mode`` is "residual", "gains" or "direct"; ``config`` holds constructor arguments
    (validated in the core, front-end names ``render_mode``, ``num_envs``,
    ``num_threads``, ``autoreset_mode`` included: unknown names raise ``ValueError``
    listing the allowed ones); ``num_envs``, ``num_threads`` and ``same_step`` override
    the config's; env i is seeded ``seed + i``.

    ``autoreset_mode`` is "next-step" (default), "same-step" or "park". Park mode resets
    nothing by itself: the step that ends an episode reports it as usual (``terminated``
    or ``truncated``, ``info["ended"]``); from the next step on the env is parked, not
    stepped (its action is ignored and it costs nothing) until :meth:`reset` selects it
    with ``mask``. A parked row repeats the ended episode's final observation and its
    last ``t``, ``xe``, ``ye``, ``ze``, ``diverged``, ``metrics`` and ``saturated``, with
    zero reward and reward terms, ``terminated``, ``truncated``, ``ended`` and
    ``was_reset`` False, and ``info["parked"]`` True.
    """

    def __new__(
        cls,
        mode: str,
        num_envs: int,
        config: dict[str, Any],
        seed: int,
        num_threads: int | None = None,
        same_step: bool | None = None,
    ) -> BatchCore: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def act_dim(self) -> int: ...
    @property
    def decision_period(self) -> float: ...
    @property
    def dt(self) -> float: ...
    @property
    def max_episode_steps(self) -> int: ...
    def obs_bounds(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """(low, high) observation bounds."""
    @property
    def interrupted(self) -> bool:
        """A step was interrupted (Ctrl-C) half-way; stepping raises until every env is
        reset."""
    def reset(
        self,
        seeds: Sequence[int | None] | None = None,
        mask: Any = None,
        options: dict[str, Any] | None = None,
    ) -> NDArray[np.float32]:
        """Resets the envs selected by ``mask`` (or ``options["reset_mask"]``; all when
        None): env i restarts from ``seeds[i]`` when given, else draws its next episode.
        Returns every env's observation (N, obs_dim); on an error nothing changes."""
    def step(
        self, actions: NDArray[np.float32]
    ) -> tuple[
        NDArray[np.float32],
        NDArray[np.float64],
        NDArray[np.bool_],
        NDArray[np.bool_],
        dict[str, NDArray[Any]],
    ]:
        """Steps every env: (obs, reward, terminated, truncated, info arrays)."""
    def step_single(self, action: NDArray[np.float32]) -> StepResult:
        """Steps a batch of one."""
    def keep_track(self, on: bool) -> None:
        """Starts (emptying it) or stops keeping env 0's track in :meth:`step_single`."""
    def take_track(self) -> NDArray[np.float64]:
        """Env 0's track since the last call, (k, 7): t, x, y, z, x_d, y_d, z_d."""
    def env_state(self, i: int) -> dict[str, Any]:
        """State, time and the current sample's quantities of env ``i``."""
    def reset_info(self, rows: NDArray[np.int64]) -> dict[str, NDArray[Any]]:
        """The reset infos (``keys()["reset_info"]``) of the envs ``rows``, one array
        per key over the rows."""
    def to_bytes(self) -> bytes:
        """The whole batch serialised."""
    @staticmethod
    def from_bytes(data: bytes) -> BatchCore:
        """Restores a batch from :meth:`to_bytes`."""

@final
class StepResult:
    """Outcome of :meth:`BatchCore.step_single`."""

    @property
    def obs(self) -> NDArray[np.float32]:
        """Observation (obs_dim,)."""
    @property
    def reward(self) -> float:
        """Reward of the decision."""
    @property
    def terminated(self) -> bool:
        """The episode ended inside the decision."""
    @property
    def truncated(self) -> bool:
        """The episode reached its decision limit."""
    @property
    def t(self) -> float:
        """Time of the new sample [s]."""
    @property
    def info(self) -> dict[str, Any]:
        """Reward terms, ``t``, ``xe``, ``ye``, ``ze``, ``diverged``, ``saturated``, ``metrics``
        (the episode so far)."""
