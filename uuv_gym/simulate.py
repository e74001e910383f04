"""Closed-loop simulation of the paper's method: a thin wrapper over the Rust core.

Every number comes from :func:`uuv_gym._core.simulate`; this module only names the
arguments, documents them and wraps the returned arrays in :class:`SimResult`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Optional, Sequence

import numpy as np
from numpy.typing import NDArray

from uuv_gym import _core

__all__ = [
    "CONTROLLERS",
    "DEFAULTS",
    "METRIC_KEYS",
    "METRIC_LABELS",
    "METRIC_TITLES",
    "METRIC_UNITS",
    "PAPER_DURATION",
    "SCENARIOS",
    "SimResult",
    "simulate",
]

#: Named paper scenarios (SPEC Section 3), from the core.
SCENARIOS: tuple[str, ...] = tuple(_core.keys()["scenarios"])
#: Controllers (SPEC Section 6), from the core.
CONTROLLERS: tuple[str, ...] = tuple(_core.keys()["controllers"])
#: Keys of :attr:`SimResult.metrics` (Eq. 28, SPEC Section 10), from the core.
METRIC_KEYS: tuple[str, ...] = tuple(_core.keys()["metrics"])
#: The defaults of :func:`simulate`'s arguments, from the core.
DEFAULTS: dict[str, Any] = _core.defaults()["simulate"]
#: The paper's run length [s] (SPEC Section 3), from the core.
PAPER_DURATION: float = _core.PAPER_DURATION

#: Short labels of the metrics.
METRIC_LABELS: dict[str, str] = {
    "iae_xe": "IAE x_e",
    "iae_ye": "IAE y_e",
    "iae_ze": "IAE z_e",
    "isv_tau_u": "ISV tau_u",
    "isv_tau_r": "ISV tau_r",
    "isv_tau_w": "ISV tau_w",
}
#: SI units of the metrics.
METRIC_UNITS: dict[str, str] = {
    "iae_xe": "m s",
    "iae_ye": "m s",
    "iae_ze": "m s",
    "isv_tau_u": "N^2 s",
    "isv_tau_r": "N^2 m^2 s",
    "isv_tau_w": "N^2 s",
}
#: Table and axis titles of the metrics, e.g. ``"IAE x_e [m s]"``.
METRIC_TITLES: dict[str, str] = {
    k: f"{METRIC_LABELS[k]} [{METRIC_UNITS[k]}]" for k in METRIC_KEYS
}

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class SimResult:
    """Recorded closed-loop run over the control samples ``k = 0 .. K'-1``.

    ``K'`` is ``round(t_final / dt)``, or the number of samples before the run left the
    validity envelope (SPEC Section 2) when ``diverged`` is true.

    Attributes
    ----------
    t : ndarray, shape (K',)
        Sample times ``t_k = k dt`` [s].
    state : ndarray, shape (K', 8)
        Plant state x, y, z [m], psi [rad] (unwrapped), u, v, w [m/s], r [rad/s].
    xe, ye, ze : ndarray, shape (K',)
        Along-track, cross-track and depth errors [m].
    psi_d, u_d : ndarray, shape (K',)
        Raw guidance outputs: heading (wrapped to (-pi, pi]) [rad] and speed [m/s].
    psi_ref, r_ref, rdot_ref, u_ref, udot_ref : ndarray, shape (K',)
        References the controller used: psi_d, psi_d', psi_d'', u_d, u_d'.
    p_d : ndarray, shape (K', 3)
        Reference position x_d, y_d, z_d [m].
    tau_nom, tau : ndarray, shape (K', 3)
        SMC(+DO) output and applied input, order tau_u [N], tau_r [N m], tau_w [N].
    f, fhat : ndarray, shape (K', 4)
        True disturbance and observer estimate, order u, v, w [N], r [N m].
    metrics : dict of str to float
        ``iae_xe``, ``iae_ye``, ``iae_ze`` [m s], ``isv_tau_u``, ``isv_tau_r``,
        ``isv_tau_w`` over the recorded samples.
    diverged : bool
        Whether the run left the validity envelope (SPEC Section 2, revision 2:
        0 <= u <= 25 m/s, |v|, |w| <= 10 m/s, |r| <= 5 rad/s, every state finite) or
        computed a non-finite input; it ends at that sample.
    t_end : float
        Time of divergence, else ``K * dt`` (the end of the last period) [s].
    final_state : ndarray, shape (8,)
        Plant state at ``t_end``.

    Notes
    -----
    The recorded arrays are writeable, C-contiguous views on buffers the core reuses
    (their ``base`` is a ``uuv_gym._core.PooledBuffer``; ``flags.owndata`` is false): a
    buffer goes back to the core's bounded pool only when the last array on it is freed.
    """

    t: F64
    state: F64
    xe: F64
    ye: F64
    ze: F64
    psi_d: F64
    u_d: F64
    psi_ref: F64
    r_ref: F64
    rdot_ref: F64
    u_ref: F64
    udot_ref: F64
    p_d: F64
    tau_nom: F64
    tau: F64
    f: F64
    fhat: F64
    metrics: dict[str, float] = field(default_factory=dict)
    diverged: bool = False
    t_end: float = 0.0
    final_state: F64 = field(default_factory=lambda: np.zeros(8))

    def __len__(self) -> int:
        return int(self.t.shape[0])


def simulate(
    scenario: str,
    controller: str,
    t_final: Optional[float] = DEFAULTS["t_final"],
    dt: float = DEFAULTS["dt"],
    n_sub: int = DEFAULTS["n_sub"],
    guidance: str = DEFAULTS["guidance"],
    derivative: str = DEFAULTS["derivative"],
    observer_gains: str = DEFAULTS["observer_gains"],
    gains: Optional[Mapping[str, float]] = DEFAULTS["gains"],
    opsmc_weights: Optional[Sequence[float]] = None,
    tau_limits: Optional[Sequence[float]] = DEFAULTS["tau_limits"],
    perturbation: Optional[Mapping[str, float]] = DEFAULTS["perturbation"],
    disturbance: str = DEFAULTS["disturbance"],
    initial_state: Optional[Sequence[float]] = DEFAULTS["initial_state"],
) -> SimResult:
    """Simulate one closed loop of the paper's method (SPEC.md, default configuration).

    Parameters
    ----------
    scenario : {"paper-line", "paper-curve"}
        The paper's Case 1 or Case 2 (path and initial state, SPEC Section 3).
    controller : {"smc", "smc_do", "opsmc_do"}
        SMC without observer compensation, SMC with the disturbance observer, or SMC+DO
        followed by the input optimisation (the paper's OPSMC+DO).
    t_final : float or None, default None
        Duration [s]; ``None`` means the paper's (:data:`PAPER_DURATION`).
        ``K = round(t_final / dt)``.
    dt : float, default 0.1
        Control period [s] (zero-order hold).
    n_sub : int, default 2
        RK4 steps per control period.
    guidance : {"ppg", "ppg-atan2"}, default "ppg"
        The paper's Eq. (7) with guards, or the singularity-free atan2 form.
    derivative : {"filter", "difference"}, default "filter"
        Command filter (w_f = 2 rad/s, zeta_f = 1) or backward differences for the
        reference derivatives (SPEC Section 5).
    observer_gains : {"default", "literal-gains"}, default "default"
        kappa_i = nominal inertia (default) or 1 (the literal Eq. 25).
    gains : mapping, optional
        Overrides of any of ``k_x1, k_x2, k_y1, k_y2, k_u, k_psi, k_s1, k_z, k_s2, l_u,
        l_v, l_w, l_r, l_fu, l_fv, l_fw, l_fr`` (finite, >= 0).
    opsmc_weights : (w1, w2, w3), optional
        OPSMC weights (each > 0); None means ``DEFAULTS["opsmc_weights"]`` (SPEC
        Section 6).
    tau_limits : (tau_u_max, tau_r_max, tau_w_max), optional
        Symmetric actuator limits [N, N m, N] applied after the optimisation; none by
        default.
    perturbation : mapping, optional
        Relative deltas of plant coefficients by SPEC Section 1 name (``"Y_v"``,
        ``"N_r"``, ``"C_d0"``, ``"W"``, ``"I_z"``, ...), each finite and > -1.
    disturbance : {"paper", "none"}, default "paper"
        Eq. (27) or no disturbance.
    initial_state : sequence of 8 floats, optional
        x, y, z, psi, u, v, w, r; default the paper's (50, 200, 0, 0, 7, 0, 0, 0).

    Returns
    -------
    SimResult
        Arrays over the control samples, metrics, divergence flag and final state.

    Raises
    ------
    ValueError
        For an unknown name or option, or an out-of-range number; the message names the
        parameter, the value given and what is allowed.

    Examples
    --------
    >>> import uuv_gym
    >>> r = uuv_gym.simulate("paper-line", "opsmc_do", t_final=10.0)
    >>> r.state.shape, r.diverged
    ((100, 8), False)
    """
    kwargs: dict[str, Any] = {
        "t_final": t_final,
        "dt": dt,
        "n_sub": n_sub,
        "guidance": guidance,
        "derivative": derivative,
        "observer_gains": observer_gains,
        "gains": gains,
        "tau_limits": tau_limits,
        "perturbation": perturbation,
        "disturbance": disturbance,
        "initial_state": initial_state,
    }
    if opsmc_weights is not None:
        kwargs["opsmc_weights"] = opsmc_weights
    # The core converts and validates every argument (errors name the parameter).
    raw = _core.simulate(scenario, controller, **kwargs)
    return SimResult(**raw)
