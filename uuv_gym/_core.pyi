"""The native module `uuv_gym._core`.

Type stub of the Rust core's pyo3 binding (``src/python.rs``). Every number of the
project comes from here; :mod:`uuv_gym.simulate` wraps :func:`simulate`'s dict in a
``SimResult``.
"""

from typing import Any, Mapping, Sequence, final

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
    "__version__",
    "paper_gains",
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

def simulate(
    scenario: str,
    controller: str,
    t_final: float | None = None,
    dt: float | None = None,
    n_sub: int | None = None,
    guidance: str | None = None,
    derivative: str | None = None,
    observer_gains: str | None = None,
    gains: Mapping[str, float] | None = None,
    opsmc_weights: Sequence[float] | None = None,
    tau_limits: Sequence[float] | None = None,
    perturbation: Mapping[str, float] | None = None,
    disturbance: str | None = None,
    initial_state: Sequence[float] | None = None,
    record: bool = True,
) -> dict[str, Any]:
    """Runs one closed loop and returns its recorded arrays and metrics as a dict.

    ``scenario`` is "paper-line" or "paper-curve"; ``controller`` "smc", "smc_do" or
    "opsmc_do"; ``t_final=None`` means the scenario's 3000 s; ``guidance`` "ppg" or
    "ppg-atan2"; ``derivative`` "filter" or "difference"; ``observer_gains`` "default" or
    "literal-gains"; ``disturbance`` "paper" or "none". ``gains`` and ``perturbation``
    must be dicts (keys from :data:`GAIN_NAMES` / :data:`COEFFICIENT_NAMES`);
    ``opsmc_weights`` and ``tau_limits`` take 3 numbers > 0, ``initial_state`` 8 finite
    numbers.

    The dict has the float64 NumPy arrays ``t`` (K',), ``state`` (K', 8), ``xe``, ``ye``,
    ``ze``, ``psi_d``, ``u_d``, ``psi_ref``, ``r_ref``, ``rdot_ref``, ``u_ref``,
    ``udot_ref`` (K',), ``p_d``, ``tau_nom``, ``tau`` (K', 3), ``f``, ``fhat`` (K', 4) and
    ``final_state`` (8,); ``metrics`` (dict of str to float), ``diverged`` (bool) and
    ``t_end`` (float). With ``record=False`` the per-sample arrays are empty (length 0)
    while metrics, ``diverged``, ``t_end`` and ``final_state`` are still reported.

    ``dt`` and ``n_sub`` default (None) to SPEC's 0.1 s and 2.

    Raises ``ValueError`` naming the parameter, the given value and what is allowed.
    Long runs release the GIL and stop with ``KeyboardInterrupt`` on Ctrl-C.
    """

def paper_gains() -> dict[str, float]:
    """The paper's gains as a dict keyed by :data:`GAIN_NAMES`."""

PAPER_INITIAL_STATE: list[float]
"""The paper's initial state x, y, z, psi, u, v, w, r (SPEC Section 3)."""

DEFAULT_OPSMC_WEIGHTS: list[float]
"""The default OPSMC weights (w1, w2, w3) of SPEC Section 6."""

ENV_ARGS: list[str]
"""Environment constructor arguments the core accepts."""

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
    (validated in the core: unknown names raise ``ValueError`` listing the allowed ones,
    including ``extra_args``); env i is seeded ``seed + i``.
    """

    def __new__(
        cls,
        mode: str,
        num_envs: int,
        config: dict[str, Any],
        seed: int,
        num_threads: int | None = None,
        same_step: bool = False,
        extra_args: list[str] = ...,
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
        seeds: Sequence[int] | None = None,
        mask: NDArray[np.bool_] | None = None,
        options: dict[str, Any] | None = None,
        extra_options: list[str] = ...,
    ) -> NDArray[np.float32]:
        """Resets the selected envs; returns every env's observation (N, obs_dim)."""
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
        """Reward terms, ``t``, ``xe``, ``ye``, ``ze``, ``diverged`` and ``metrics``
        (the episode so far)."""
