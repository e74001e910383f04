"""Straightforward NumPy re-implementation of SPEC.md: benchmark baseline and cross-check.

This module is **not** used by the environments or by :func:`uuv_gym.simulate`. It is a
second, independent implementation of the numerical contract in ``SPEC.md`` (NPS AUV II
4-DOF plant, PPG guidance, command filter, SMC / OPSMC, disturbance observer, zero-order
hold + RK4, Eq. (28) metrics), written from the specification alone, for two purposes:

* the *baseline* that ``uuv-gym perf`` times the Rust core against: a plain per-step
  Python loop over one augmented NumPy state vector (plant 8, observer 8, command filter
  4), integrated with classical RK4, neither micro-optimised nor artificially slow;
* an *alignment check* (in the spirit of envpool's ``run_align_check``): the default
  configuration of both implementations must agree to round-off, so any larger
  difference is a bug in one of them (``tests/test_reference_alignment.py``).

Readings of points SPEC leaves open
-----------------------------------
* ``wrap`` maps to (-pi, pi] as ``a - 2 pi ceil((a - pi) / (2 pi))``; it returns ``a``
  unchanged (bit for bit) when ``a`` is already in (-pi, pi].
* Validity envelope (revision 2 of Sections 2 and 11): at every control sample
  ``k = 0 .. K-1``, before anything else is computed for it, the whole augmented state
  (plant, observer, filters) must be finite and the plant inside ``0 <= u <= 25``,
  ``|v| <= 10``, ``|w| <= 10`` [m/s], ``|r| <= 5`` [rad/s]. Then ``tau_nom`` and the
  applied ``tau`` of the sample must be finite, and so must every metric with the
  sample added (the reading of "nothing reported is non-finite unless the run is
  flagged as diverged": a finite ``tau`` above 1.3e154 would overflow ``tau^2``). When
  any check fails at sample ``k`` the run stops there: samples ``0 .. k-1`` are
  reported, ``t_end = k dt`` and ``final_state`` is the plant state at ``t_k``. The
  state reached at ``t = K dt`` after the last integration is checked the same way
  (state part only); when it is outside, the run is flagged diverged with all ``K``
  samples reported. When the run does not stop, ``t_end = K dt`` (equal to ``t_final``
  whenever ``t_final`` is a multiple of ``dt``, as for every configuration the project
  uses).
* ``K = round(t_final / dt)`` rounds halves away from zero (``t_final = 1.25``,
  ``dt = 0.5`` gives ``K = 3``), the usual mathematical convention, not Python's
  half-to-even ``round``.
* Command filter, heading: ``q_cmd = psi_f + wrap(psi_d - psi_f)`` is formed at the
  sample and held, like ``u_cmd = u_d``, over the control period. Under
  ``derivative="difference"`` the filter states are not used and are held constant.
* ``"difference"``: ``psi_ref(k) = psi_d(0) + sum_{i=1..k} wrap(psi_d(i) - psi_d(i-1))``,
  accumulated sample by sample; ``r_ref = psi_d'(k)``, ``rdot_ref = psi_d''(k)``,
  ``u_ref = u_d(k)``, ``udot_ref = u_d'(k)``.
* Metrics are ``sum_k (|e_k| dt)`` and ``sum_k (tau_k^2 dt)`` over the recorded samples
  (``numpy.sum``, i.e. pairwise summation; a different summation order only changes the
  last digits).
* Actuator limits are symmetric, ``tau_i`` clipped to ``[-lim_i, lim_i]``; they apply to
  every controller (for "smc" / "smc_do" the applied input is ``tau_nom`` clipped).
* Perturbation keys are the names of Section 1 (the hydrodynamic derivatives, ``C_d0``,
  ``W`` and ``I_z``); ``W`` changes the plant's mass ``m = W / g`` everywhere it appears
  in the plant (``m`` in ``F_u``, ``F_v`` and in ``m11``, ``m22``, ``m33``).
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Optional, Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["simulate_reference", "PAPER_GAINS", "NOMINAL_COEFFICIENTS"]

F64 = NDArray[np.float64]

RHO = 1025.0
L = 5.3
G = 9.81

#: Section 1 coefficients (nondimensional derivatives, W in N, I_z in kg m^2).
NOMINAL_COEFFICIENTS: dict[str, float] = {
    "X_udot": -7.6e-3,
    "X_rr": 4.0e-3,
    "X_vr": 2.0e-2,
    "X_vv": 5.3e-2,
    "X_ww": 1.7e-1,
    "C_d0": 3.85e-3,
    "Y_vdot": -5.5e-2,
    "Y_r": 3.0e-2,
    "Y_wr": -1.9e-2,
    "Y_v": -1.0e-1,
    "Y_vw": 6.8e-2,
    "Z_wdot": -2.4e-1,
    "Z_rr": -7.4e-3,
    "Z_vr": 4.5e-2,
    "Z_w": -3.0e-1,
    "Z_vv": -6.8e-2,
    "Z_wn": -5.1e-3,
    "N_rdot": -3.4e-3,
    "N_r": -1.6e-2,
    "N_wr": 7.4e-3,
    "N_v": -7.4e-3,
    "N_vw": -2.7e-2,
    "N_prop": 0.0,
    "W": 53400.0,
    "I_z": 13587.0,
}

#: Sections 4, 6 and 7 gains.
PAPER_GAINS: dict[str, float] = {
    "k_x1": 1.2,
    "k_x2": 0.005,
    "k_y1": 0.62,
    "k_y2": 0.05,
    "k_u": 0.15,
    "k_psi": 0.2,
    "k_s1": math.pi / 4.0,
    "k_z": 0.2,
    "k_s2": 0.3,
    "l_u": 1.0,
    "l_v": 1.0,
    "l_w": 1.0,
    "l_r": 1.0,
    "l_fu": 1.8,
    "l_fv": 1.8,
    "l_fw": 1.8,
    "l_fr": 1.8,
}

U_MIN = 0.1
C_MIN = 0.1
U_D_MAX = 10.0
W_F = 2.0
ZETA_F = 1.0
DEFAULT_OPSMC_WEIGHTS = (1.0, 0.2, 0.002)
PAPER_INITIAL_STATE = (50.0, 200.0, 0.0, 0.0, 7.0, 0.0, 0.0, 0.0)
#: Validity envelope of Section 2 (revision 2): u in [U_LOW, U_HIGH] [m/s], |v| <= V_MAX,
#: |w| <= W_MAX [m/s], |r| <= R_MAX [rad/s].
U_LOW, U_HIGH, V_MAX, W_MAX, R_MAX = 0.0, 25.0, 10.0, 10.0, 5.0
SCENARIO_NAMES = ("paper-line", "paper-curve")
CONTROLLER_NAMES = ("smc", "smc_do", "opsmc_do")


def wrap(a: float) -> float:
    """Wrap an angle to (-pi, pi].

    Parameters
    ----------
    a : float
        Angle [rad].

    Returns
    -------
    float
        ``a - 2 pi n`` in (-pi, pi]; ``a`` itself when already in range.
    """
    if -math.pi < a <= math.pi:
        return a
    return a - 2.0 * math.pi * math.ceil((a - math.pi) / (2.0 * math.pi))


class _Model:
    """Eq. (2) hydrodynamics for one coefficient set (nominal or perturbed).

    Parameters
    ----------
    c : mapping of str to float
        Coefficients of Section 1 by name.
    """

    def __init__(self, c: Mapping[str, float]) -> None:
        r2 = RHO / 2.0 * L**2
        r3 = RHO / 2.0 * L**3
        r4 = RHO / 2.0 * L**4
        r5 = RHO / 2.0 * L**5
        self.m = c["W"] / G
        self.m11 = self.m - r3 * c["X_udot"]
        self.m22 = self.m - r3 * c["Y_vdot"]
        self.m33 = self.m - r3 * c["Z_wdot"]
        self.i11 = c["I_z"] - r5 * c["N_rdot"]
        # Dimensional products of the F_* terms.
        self.xrr = r4 * c["X_rr"]
        self.xvr = r3 * c["X_vr"]
        self.xvv = r2 * c["X_vv"]
        self.xww = r2 * c["X_ww"]
        self.cd0 = r2 * c["C_d0"]
        self.yr = r3 * c["Y_r"]
        self.ywr = r3 * c["Y_wr"]
        self.yv = r2 * c["Y_v"]
        self.yvw = r2 * c["Y_vw"]
        self.zrr = r4 * c["Z_rr"]
        self.zvr = r3 * c["Z_vr"]
        self.zw = r2 * c["Z_w"]
        self.zvv = r2 * c["Z_vv"]
        self.zwn = r2 * c["Z_wn"]
        self.nr = r4 * c["N_r"]
        self.nwr = r4 * c["N_wr"]
        self.nv = r3 * c["N_v"]
        self.nvw = r3 * c["N_vw"]
        self.nprop = r3 * c["N_prop"]

    def f_u(self, u: float, v: float, w: float, r: float) -> float:
        """Surge hydrodynamic force F_u [N]."""
        return (
            self.m * v * r
            + self.xrr * r * r
            + self.xvr * v * r
            + self.xvv * v * v
            + self.xww * w * w
            - self.cd0 * u * abs(u)
        )

    def f_v(self, u: float, v: float, w: float, r: float) -> float:
        """Sway hydrodynamic force F_v [N]."""
        return (
            self.yr * u * r
            + self.ywr * w * r
            - self.m * u * r
            + self.yv * u * v
            + self.yvw * v * w
        )

    def f_w(self, u: float, v: float, w: float, r: float) -> float:
        """Heave hydrodynamic force F_w [N]."""
        return (
            self.zrr * r * r
            + self.zvr * v * r
            + self.zw * u * w
            + self.zvv * v * v
            + self.zwn * u * w
        )

    def f_r(self, u: float, v: float, w: float, r: float) -> float:
        """Yaw hydrodynamic moment F_r [N m]."""
        return (
            self.nr * u * r
            + self.nwr * w * r
            + self.nv * u * v
            + self.nvw * v * w
            + self.nprop * u * u
        )


def _reference(scenario: str, t: float) -> tuple[F64, F64, F64]:
    """Reference position and its first two derivatives (Section 3).

    Parameters
    ----------
    scenario : {"paper-line", "paper-curve"}
        Path.
    t : float
        Time [s].

    Returns
    -------
    p, dp, ddp : ndarray, shape (3,)
        ``(x_d, y_d, z_d)`` and its first and second time derivatives.
    """
    if scenario == "paper-line":
        if t < 1000.0:
            p = (5.0 * t, 0.0, 20.0)
            dp = (5.0, 0.0, 0.0)
        elif t < 2000.0:
            p = (4.0 * t + 1000.0, t - 1000.0, 30.0)
            dp = (4.0, 1.0, 0.0)
        else:
            p = (3.0 * t + 3000.0, 2.0 * t - 3000.0, 30.0)
            dp = (3.0, 2.0, 0.0)
        ddp = (0.0, 0.0, 0.0)
    else:
        a = 0.0025 * t
        p = (4.5 * t, 250.0 * math.sin(a), 0.1 * t)
        dp = (4.5, 250.0 * 0.0025 * math.cos(a), 0.1)
        ddp = (0.0, -250.0 * 0.0025 * 0.0025 * math.sin(a), 0.0)
    return np.array(p), np.array(dp), np.array(ddp)


def _disturbance(kind: str, t: float) -> F64:
    """Eq. (27) disturbance (Section 9), or zero.

    Parameters
    ----------
    kind : {"paper", "none"}
        Disturbance model.
    t : float
        Time [s].

    Returns
    -------
    ndarray, shape (4,)
        ``(f_u, f_v, f_w, f_r)`` [N, N, N, N m].
    """
    if kind == "none":
        return np.zeros(4)
    return np.array(
        [
            4e3 * (math.sin(0.02 * t) + math.cos(0.05 * t)),
            1e3 * (math.sin(0.01 * t) + math.cos(0.04 * t)),
            2e3 * (math.sin(0.01 * t) + math.cos(0.04 * t)),
            3e3 * (math.sin(0.05 * t) + math.cos(0.03 * t)),
        ]
    )


def _guidance(
    law: str, g: Mapping[str, float], s: F64, p: F64, dp: F64, ddp: F64
) -> tuple[float, float, float, float, float]:
    """PPG guidance (Section 4).

    Parameters
    ----------
    law : {"ppg", "ppg-atan2"}
        Heading and speed law.
    g : mapping of str to float
        Gains (``k_x1, k_x2, k_y1, k_y2`` used).
    s : ndarray, shape (8,)
        Plant state.
    p, dp, ddp : ndarray, shape (3,)
        Reference position and derivatives.

    Returns
    -------
    x_e, y_e, z_e, psi_d, u_d : float
        Errors [m], wrapped heading command [rad], speed command [m/s].
    """
    x, y, z, psi, u, v = (float(q) for q in s[:6])
    xd, yd, zd = (float(q) for q in p)
    dxd, dyd = float(dp[0]), float(dp[1])
    ddxd, ddyd = float(ddp[0]), float(ddp[1])
    theta = math.atan2(dyd, dxd)
    dtheta = (dxd * ddyd - dyd * ddxd) / (dxd * dxd + dyd * dyd)
    ct, st = math.cos(theta), math.sin(theta)
    xe = (x - xd) * ct + (y - yd) * st
    ye = -(x - xd) * st + (y - yd) * ct
    ze = z - zd
    big_u = math.sqrt(u * u + v * v)
    beta = math.atan2(v, u)
    xi_x = -(dxd * ct + dyd * st) + dtheta * ye
    xi_y = -dtheta * xe
    a = -g["k_x1"] * math.tanh(g["k_x2"] * xe) - xi_x
    b = -g["k_y1"] * math.tanh(g["k_y2"] * ye) - xi_y
    if law == "ppg":
        psi_d = theta - beta + math.asin(min(max(b / max(big_u, U_MIN), -1.0), 1.0))
        c = max(math.cos(psi + beta - theta), C_MIN)
        q = a / c
        u_d = min(math.sqrt(max(q * q - v * v, 0.0)), U_D_MAX)
    else:
        psi_d = theta - beta + math.atan2(b, a)
        u_d = min(math.sqrt(max(a * a + b * b - v * v, 0.0)), U_D_MAX)
    return xe, ye, ze, wrap(psi_d), u_d


def _valid(y: F64) -> bool:
    """Whether the augmented state ``y`` is finite and its plant inside the envelope."""
    vals = y.tolist()
    u, v, w, r = vals[4:8]
    return (
        all(map(math.isfinite, vals))
        and U_LOW <= u <= U_HIGH
        and abs(v) <= V_MAX
        and abs(w) <= W_MAX
        and abs(r) <= R_MAX
    )


def _rk4(f: Any, y: F64, t: float, h: float) -> F64:
    """One classical RK4 step of ``y' = f(t, y)`` with stages at ``t + {0, h/2, h/2, h}``.

    Parameters
    ----------
    f : callable
        ``f(t, y) -> ndarray``.
    y : ndarray
        State at ``t``.
    t : float
        Step start time.
    h : float
        Step size.

    Returns
    -------
    ndarray
        State at ``t + h``.
    """
    k1 = f(t, y)
    k2 = f(t + 0.5 * h, y + 0.5 * h * k1)
    k3 = f(t + 0.5 * h, y + 0.5 * h * k2)
    k4 = f(t + h, y + h * k3)
    return y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def simulate_reference(
    scenario: str,
    controller: str,
    t_final: Optional[float] = 3000.0,
    dt: float = 0.1,
    n_sub: int = 2,
    guidance: str = "ppg",
    derivative: str = "filter",
    observer_gains: str = "default",
    gains: Optional[Mapping[str, float]] = None,
    opsmc_weights: Optional[Sequence[float]] = None,
    tau_limits: Optional[Sequence[float]] = None,
    perturbation: Optional[Mapping[str, float]] = None,
    disturbance: str = "paper",
    initial_state: Optional[Sequence[float]] = None,
) -> dict[str, Any]:
    """Simulate one closed loop of SPEC.md in plain Python/NumPy (baseline, cross-check).

    Same arguments and same result fields as :func:`uuv_gym.simulate`; see there and
    SPEC.md for their meaning, and the module docstring for the readings of points SPEC
    leaves open.

    Parameters
    ----------
    scenario : {"paper-line", "paper-curve"}
        Reference path (Section 3).
    controller : {"smc", "smc_do", "opsmc_do"}
        Controller (Section 6).
    t_final : float or None, default 3000.0
        Duration [s]; ``None`` means 3000 s. ``K = round(t_final / dt)`` samples.
    dt : float, default 0.1
        Control period [s].
    n_sub : int, default 2
        RK4 steps per control period.
    guidance : {"ppg", "ppg-atan2"}, default "ppg"
        Guidance law (Section 4).
    derivative : {"filter", "difference"}, default "filter"
        Reference derivatives (Section 5).
    observer_gains : {"default", "literal-gains"}, default "default"
        ``kappa_i`` = nominal inertia, or 1 (Section 7).
    gains : mapping, optional
        Overrides of :data:`PAPER_GAINS` entries.
    opsmc_weights : (w1, w2, w3), optional
        OPSMC weights; default (1.0, 0.2, 0.002).
    tau_limits : (tau_u_max, tau_r_max, tau_w_max), optional
        Symmetric limits on the applied input, after the optimisation.
    perturbation : mapping, optional
        Relative deltas ``delta_c`` of plant coefficients (plant only).
    disturbance : {"paper", "none"}, default "paper"
        Eq. (27) or none.
    initial_state : sequence of 8 floats, optional
        Plant initial state; default (50, 200, 0, 0, 7, 0, 0, 0).

    Returns
    -------
    dict of str to Any
        ``t`` (K',), ``state`` (K', 8), ``xe``, ``ye``, ``ze``, ``psi_d``, ``u_d``,
        ``psi_ref``, ``r_ref``, ``rdot_ref``, ``u_ref``, ``udot_ref`` (K',), ``p_d``
        (K', 3), ``tau_nom``, ``tau`` (K', 3), ``f``, ``fhat`` (K', 4), ``metrics``
        (dict), ``diverged`` (bool), ``t_end`` (float), ``final_state`` (8,).

    Raises
    ------
    ValueError
        For an unknown name or option.
    """
    if scenario not in SCENARIO_NAMES:
        raise ValueError(f"scenario: unknown {scenario!r}; expected one of {SCENARIO_NAMES}")
    if controller not in CONTROLLER_NAMES:
        raise ValueError(
            f"controller: unknown {controller!r}; expected one of {CONTROLLER_NAMES}"
        )
    if guidance not in ("ppg", "ppg-atan2"):
        raise ValueError(f"guidance: unknown {guidance!r}")
    if derivative not in ("filter", "difference"):
        raise ValueError(f"derivative: unknown {derivative!r}")
    if observer_gains not in ("default", "literal-gains"):
        raise ValueError(f"observer_gains: unknown {observer_gains!r}")
    if disturbance not in ("paper", "none"):
        raise ValueError(f"disturbance: unknown {disturbance!r}")

    if t_final is None:
        t_final = 3000.0
    g = dict(PAPER_GAINS)
    for key, val in (gains or {}).items():
        if key not in g:
            raise ValueError(f"gains: unknown gain {key!r}")
        g[key] = float(val)
    w1, w2, w3 = (float(q) for q in (opsmc_weights or DEFAULT_OPSMC_WEIGHTS))
    lim = None if tau_limits is None else np.asarray(tau_limits, dtype=float)
    coeff = dict(NOMINAL_COEFFICIENTS)
    for key, val in (perturbation or {}).items():
        if key not in coeff:
            raise ValueError(f"perturbation: unknown coefficient {key!r}")
        coeff[key] = coeff[key] * (1.0 + float(val))
    nom = _Model(NOMINAL_COEFFICIENTS)
    plant = _Model(coeff)
    if observer_gains == "default":
        kappa = (nom.m11, nom.m22, nom.m33, nom.i11)
    else:
        kappa = (1.0, 1.0, 1.0, 1.0)
    l_obs = (g["l_u"], g["l_v"], g["l_w"], g["l_r"])
    lf_k = tuple(lf * k for lf, k in zip((g["l_fu"], g["l_fv"], g["l_fw"], g["l_fr"]), kappa))
    use_filter = derivative == "filter"
    wf2 = W_F * W_F
    two_zw = 2.0 * ZETA_F * W_F

    ratio = t_final / dt
    n_samples = int(math.floor(ratio))
    if ratio - n_samples >= 0.5:  # round half away from zero (not Python's half-even)
        n_samples += 1
    h = dt / n_sub

    def rhs(t: float, y: F64, tau: F64, cmd: tuple[float, float]) -> F64:
        """Augmented ODE: plant (0:8), observer (8:16), command filters (16:20)."""
        x, yy, z, psi, u, v, w, r = y[:8].tolist()
        uh, vh, wh, rh, fu_h, fv_h, fw_h, fr_h = y[8:16].tolist()
        tu, tr, tw = tau.tolist()
        f = _disturbance(disturbance, t)
        dy = np.empty(20)
        # math.cos raises on inf; a heading blown up inside a step gives nan like Rust.
        cp, sp = (math.cos(psi), math.sin(psi)) if math.isfinite(psi) else (math.nan,) * 2
        dy[0] = u * cp - v * sp
        dy[1] = u * sp + v * cp
        dy[2] = w
        dy[3] = r
        dy[4] = (plant.f_u(u, v, w, r) + tu + f[0]) / plant.m11
        dy[5] = (plant.f_v(u, v, w, r) + f[1]) / plant.m22
        dy[6] = (plant.f_w(u, v, w, r) + tw + f[2]) / plant.m33
        dy[7] = (plant.f_r(u, v, w, r) + tr + f[3]) / plant.i11
        dy[8] = (nom.f_u(uh, v, w, r) + tu + fu_h) / nom.m11 - l_obs[0] * (uh - u)
        dy[9] = (nom.f_v(u, vh, w, r) + fv_h) / nom.m22 - l_obs[1] * (vh - v)
        dy[10] = (nom.f_w(u, v, wh, r) + tw + fw_h) / nom.m33 - l_obs[2] * (wh - w)
        dy[11] = (nom.f_r(u, v, w, rh) + tr + fr_h) / nom.i11 - l_obs[3] * (rh - r)
        dy[12] = -lf_k[0] * (uh - u)
        dy[13] = -lf_k[1] * (vh - v)
        dy[14] = -lf_k[2] * (wh - w)
        dy[15] = -lf_k[3] * (rh - r)
        if use_filter:
            pf, dpf, uf, duf = y[16:20].tolist()
            dy[16] = dpf
            dy[17] = wf2 * (cmd[0] - pf) - two_zw * dpf
            dy[18] = duf
            dy[19] = wf2 * (cmd[1] - uf) - two_zw * duf
        else:
            dy[16:20] = 0.0
        return dy

    s0 = np.asarray(
        PAPER_INITIAL_STATE if initial_state is None else initial_state, dtype=float
    )
    if s0.shape != (8,):
        raise ValueError("initial_state: expected 8 values")
    y = np.zeros(20)
    y[:8] = s0
    y[8:12] = s0[4:8]

    rec: dict[str, list[Any]] = {
        k: []
        for k in (
            "t state xe ye ze psi_d u_d psi_ref r_ref rdot_ref u_ref udot_ref p_d "
            "tau_nom tau f fhat"
        ).split()
    }
    tau_prev = np.zeros(3)
    # "difference" memory
    psi_d_prev = u_d_prev = dpsi_prev = psi_unwrapped = 0.0
    diverged = False
    t_end = n_samples * dt
    # Running sums of the metrics, only to stop before one of them overflows.
    iae_run: tuple[float, ...] = (0.0, 0.0, 0.0)
    isv_run: tuple[float, ...] = (0.0, 0.0, 0.0)

    # Overflow to inf/nan is detected by the checks below, not warned about.
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(n_samples):
            t = k * dt
            s = y[:8]
            if not _valid(y):
                diverged = True
                t_end = t
                break
            p, dp, ddp = _reference(scenario, t)
            xe, ye, ze, psi_d, u_d = _guidance(guidance, g, s, p, dp, ddp)

            # Reference derivatives (Section 5).
            if use_filter:
                if k == 0:
                    y[16:20] = (psi_d, 0.0, u_d, 0.0)
                pf, dpf, uf, duf = y[16:20].tolist()
                q_cmd = pf + wrap(psi_d - pf)
                psi_ref, r_ref = pf, dpf
                rdot_ref = wf2 * (q_cmd - pf) - two_zw * dpf
                u_ref, udot_ref = uf, duf
            else:
                if k == 0:
                    psi_unwrapped, dpsi, ddpsi, dud = psi_d, 0.0, 0.0, 0.0
                else:
                    inc = wrap(psi_d - psi_d_prev)
                    psi_unwrapped = psi_unwrapped + inc
                    dpsi = inc / dt
                    ddpsi = (dpsi - dpsi_prev) / dt
                    dud = (u_d - u_d_prev) / dt
                psi_d_prev, u_d_prev, dpsi_prev = psi_d, u_d, dpsi
                q_cmd = psi_unwrapped
                psi_ref, r_ref, rdot_ref = psi_unwrapped, dpsi, ddpsi
                u_ref, udot_ref = u_d, dud

            # Controller (Section 6), nominal model at the measured state.
            _, _, _, psi, u, v, w, r = s.tolist()
            fhat = y[12:16].copy()
            fh = fhat if controller != "smc" else np.zeros(4)
            u_e = u - u_ref
            tau_u = nom.m11 * (-g["k_u"] * u_e + udot_ref) - nom.f_u(u, v, w, r) - fh[0]
            psi_e = wrap(psi - psi_ref)
            dpsi_e = r - r_ref
            s_psi = g["k_psi"] * psi_e + dpsi_e
            tau_r = (
                nom.i11 * (-g["k_s1"] * s_psi + rdot_ref - g["k_psi"] * dpsi_e)
                - nom.f_r(u, v, w, r)
                - fh[3]
            )
            dze = w - dp[2]
            s_z = g["k_z"] * ze + dze
            tau_w = (
                nom.m33 * (-g["k_s2"] * s_z + ddp[2] - g["k_z"] * dze)
                - nom.f_w(u, v, w, r)
                - fh[2]
            )
            tau_nom = np.array([tau_u, tau_r, tau_w])
            if controller == "opsmc_do":
                if k == 0:
                    tau_prev = tau_nom.copy()
                tau = (w1 * tau_nom + w2 * tau_prev) / (w1 + w2 + w3)
            else:
                tau = tau_nom.copy()
            if lim is not None:
                tau = np.clip(tau, -lim, lim)
            iae_next = tuple(a + abs(e) * dt for a, e in zip(iae_run, (xe, ye, ze)))
            isv_next = tuple(a + q * q * dt for a, q in zip(isv_run, tau.tolist()))
            checked = (*tau_nom.tolist(), *tau.tolist(), *iae_next, *isv_next)
            if not all(map(math.isfinite, checked)):
                diverged = True
                t_end = t
                break
            iae_run, isv_run = iae_next, isv_next
            tau_prev = tau

            rec["t"].append(t)
            rec["state"].append(s.copy())
            rec["xe"].append(xe)
            rec["ye"].append(ye)
            rec["ze"].append(ze)
            rec["psi_d"].append(psi_d)
            rec["u_d"].append(u_d)
            rec["psi_ref"].append(psi_ref)
            rec["r_ref"].append(r_ref)
            rec["rdot_ref"].append(rdot_ref)
            rec["u_ref"].append(u_ref)
            rec["udot_ref"].append(udot_ref)
            rec["p_d"].append(p)
            rec["tau_nom"].append(tau_nom)
            rec["tau"].append(tau)
            rec["f"].append(_disturbance(disturbance, t))
            rec["fhat"].append(fhat)

            # ZOH integration over [t_k, t_k + dt] (Section 8).
            cmd = (q_cmd, u_d)
            for j in range(n_sub):
                y = _rk4(lambda tt, yy: rhs(tt, yy, tau, cmd), y, t + j * h, h)

    if not diverged and not _valid(y):
        # The state at t_final = K dt is checked too (Sections 2 and 11, revision 2).
        diverged = True

    n = len(rec["t"])
    out: dict[str, Any] = {}
    shapes = {"state": 8, "p_d": 3, "tau_nom": 3, "tau": 3, "f": 4, "fhat": 4}
    for key, vals in rec.items():
        if key in shapes:
            out[key] = np.array(vals, dtype=float).reshape(n, shapes[key])
        else:
            out[key] = np.array(vals, dtype=float).reshape(n)
    out["metrics"] = {
        "iae_xe": float(np.sum(np.abs(out["xe"]) * dt)),
        "iae_ye": float(np.sum(np.abs(out["ye"]) * dt)),
        "iae_ze": float(np.sum(np.abs(out["ze"]) * dt)),
        "isv_tau_u": float(np.sum(out["tau"][:, 0] ** 2 * dt)),
        "isv_tau_r": float(np.sum(out["tau"][:, 1] ** 2 * dt)),
        "isv_tau_w": float(np.sum(out["tau"][:, 2] ** 2 * dt)),
    }
    out["diverged"] = diverged
    out["t_end"] = float(t_end)
    out["final_state"] = y[:8].copy()
    return out
