"""Alignment check: the Rust core against the independent NumPy reference of SPEC.md.

:func:`uuv_gym._numpy_reference.simulate_reference` was written from ``SPEC.md`` alone.
Both implementations follow the same contract, so on every configuration they must
agree to round-off. Horizons are short (60-250 s) so that round-off has no time to be
amplified by the closed loop; each case compares every recorded array column by column
and every metric with a normwise relative tolerance ``max|a - b| <= RTOL max|b|``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import uuv_gym
from uuv_gym._numpy_reference import simulate_reference

#: Normwise relative tolerance per column / metric. Observed differences are 1e-16 to
#: 1e-12 on these horizons; 1e-9 leaves room for round-off growth only.
RTOL = 1e-9
#: Absolute floor of the scale, per field, for columns that are identically zero on one
#: side and round-off on the other (e.g. the observer estimate with no disturbance and
#: a nominal plant).
ATOL = {"fhat": 1e-9, "tau_nom": 1e-9, "tau": 1e-9}

ARRAY_FIELDS = (
    "t",
    "state",
    "xe",
    "ye",
    "ze",
    "psi_d",
    "u_d",
    "psi_ref",
    "r_ref",
    "rdot_ref",
    "u_ref",
    "udot_ref",
    "p_d",
    "tau_nom",
    "tau",
    "f",
    "fhat",
)

PERTURBATION = {"Y_v": 0.2, "N_r": -0.1, "W": 0.05, "C_d0": 0.3}
TAU_LIMITS = (2000.0, 3000.0, 5000.0)

#: Runs that leave the revision-2 envelope mid-run, each through one bound:
#: name -> simulate kwargs. u > 25 (no speed feedback, forward disturbance), |v| > 10
#: (no heading feedback at a high sway speed and yaw rate), |w| > 10 (a depth gain too
#: stiff for the 0.1-s hold), |r| > 5 (heading gains too stiff).
RUN_AWAYS: dict[str, dict[str, Any]] = {
    "u": dict(
        scenario="paper-line",
        controller="smc",
        t_final=20.0,
        gains={"k_u": 0.0},
        initial_state=(50.0, 200.0, 0.0, 0.0, 24.9, 0.0, 0.0, 0.0),
    ),
    "v": dict(
        scenario="paper-line",
        controller="smc_do",
        t_final=20.0,
        gains={"k_s1": 0.0, "k_psi": 0.0},
        initial_state=(50.0, 200.0, 0.0, 0.0, 20.0, 9.0, 0.0, -4.5),
    ),
    "w": dict(scenario="paper-line", controller="smc_do", t_final=20.0, gains={"k_s2": 30.0}),
    "r": dict(
        scenario="paper-line",
        controller="smc_do",
        t_final=20.0,
        gains={"k_psi": 20.0, "k_s1": 2.0},
    ),
}

CASES: list[tuple[str, dict[str, Any]]] = [
    # Default configuration: both scenarios x the three controllers. "smc" leaves the
    # envelope at about 190 s, so its default-matrix runs stop at 150 s.
    ("line-smc", dict(scenario="paper-line", controller="smc", t_final=150.0)),
    ("line-smc_do", dict(scenario="paper-line", controller="smc_do", t_final=200.0)),
    ("line-opsmc_do", dict(scenario="paper-line", controller="opsmc_do", t_final=200.0)),
    ("curve-smc", dict(scenario="paper-curve", controller="smc", t_final=150.0)),
    ("curve-smc_do", dict(scenario="paper-curve", controller="smc_do", t_final=200.0)),
    (
        "curve-opsmc_do",
        dict(scenario="paper-curve", controller="opsmc_do", t_final=200.0),
    ),
    # "smc" until it leaves the validity envelope (u < 0 near 190 s).
    (
        "line-smc-diverge",
        dict(scenario="paper-line", controller="smc", t_final=250.0),
    ),
    (
        "curve-smc-diverge",
        dict(scenario="paper-curve", controller="smc", t_final=250.0),
    ),
    # Options.
    (
        "line-ppg-atan2",
        dict(scenario="paper-line", controller="opsmc_do", t_final=200.0, guidance="ppg-atan2"),
    ),
    (
        "curve-ppg-atan2",
        dict(scenario="paper-curve", controller="smc_do", t_final=200.0, guidance="ppg-atan2"),
    ),
    (
        "line-difference",
        dict(scenario="paper-line", controller="smc_do", t_final=200.0, derivative="difference"),
    ),
    (
        "curve-difference",
        dict(
            scenario="paper-curve",
            controller="opsmc_do",
            t_final=200.0,
            derivative="difference",
        ),
    ),
    (
        "line-literal-gains",
        dict(
            scenario="paper-line",
            controller="smc_do",
            t_final=150.0,
            observer_gains="literal-gains",
        ),
    ),
    (
        "curve-literal-gains",
        dict(
            scenario="paper-curve",
            controller="opsmc_do",
            t_final=150.0,
            observer_gains="literal-gains",
        ),
    ),
    (
        "line-no-disturbance",
        dict(scenario="paper-line", controller="opsmc_do", t_final=200.0, disturbance="none"),
    ),
    (
        "curve-no-disturbance-smc",
        dict(scenario="paper-curve", controller="smc", t_final=200.0, disturbance="none"),
    ),
    (
        "line-perturbation",
        dict(
            scenario="paper-line",
            controller="opsmc_do",
            t_final=200.0,
            perturbation=PERTURBATION,
        ),
    ),
    (
        "curve-perturbation-I_z",
        dict(
            scenario="paper-curve",
            controller="smc_do",
            t_final=200.0,
            perturbation={"I_z": -0.2, "X_udot": 0.5, "Z_w": 0.1, "N_prop": 0.3},
        ),
    ),
    (
        "line-tau-limits",
        dict(scenario="paper-line", controller="opsmc_do", t_final=200.0, tau_limits=TAU_LIMITS),
    ),
    (
        "curve-tau-limits",
        dict(scenario="paper-curve", controller="smc_do", t_final=200.0, tau_limits=TAU_LIMITS),
    ),
    (
        "line-opsmc-weights",
        dict(
            scenario="paper-line",
            controller="opsmc_do",
            t_final=200.0,
            opsmc_weights=(2.0, 1.5, 0.1),
        ),
    ),
    (
        "line-gains",
        dict(
            scenario="paper-line",
            controller="opsmc_do",
            t_final=200.0,
            gains={"k_u": 0.3, "k_s1": 0.5, "k_x1": 1.0, "k_y2": 0.03, "l_fu": 2.5, "l_r": 0.7},
        ),
    ),
    (
        "curve-gains",
        dict(
            scenario="paper-curve",
            controller="smc_do",
            t_final=200.0,
            gains={"k_psi": 0.3, "k_z": 0.1, "k_s2": 0.5, "k_x2": 0.01, "l_fv": 1.0},
        ),
    ),
    (
        "line-initial-state",
        dict(
            scenario="paper-line",
            controller="opsmc_do",
            t_final=200.0,
            initial_state=(0.0, -150.0, 10.0, 0.8, 4.0, 0.3, -0.2, 0.02),
        ),
    ),
    (
        "curve-initial-state-reverse-heading",
        dict(
            scenario="paper-curve",
            controller="smc_do",
            t_final=200.0,
            initial_state=(100.0, 300.0, 5.0, 3.0, 6.0, 0.0, 0.0, 0.0),
        ),
    ),
    ("line-n_sub-1", dict(scenario="paper-line", controller="opsmc_do", t_final=200.0, n_sub=1)),
    ("curve-n_sub-4", dict(scenario="paper-curve", controller="smc_do", t_final=200.0, n_sub=4)),
    ("line-dt-0.2", dict(scenario="paper-line", controller="smc_do", t_final=200.0, dt=0.2)),
    # Saturating but inside the envelope (the (2000, 3000, 5000) cases above leave it
    # near 179 s, which both implementations must also agree on).
    (
        "line-tau-limits-gentle",
        dict(
            scenario="paper-line",
            controller="opsmc_do",
            t_final=200.0,
            tau_limits=(6000.0, 20000.0, 20000.0),
        ),
    ),
    # Heading far from the path: psi - psi_d leaves (-pi, pi] at every sample (wrap),
    # the "ppg" c_min guard and u_d_max are active.
    (
        "line-reverse-heading-wrap",
        dict(
            scenario="paper-line",
            controller="smc_do",
            t_final=200.0,
            initial_state=(50.0, 300.0, 0.0, 3.1, 6.0, 0.0, 0.0, 0.0),
        ),
    ),
    (
        "line-reverse-heading-wrap-difference",
        dict(
            scenario="paper-line",
            controller="opsmc_do",
            t_final=200.0,
            derivative="difference",
            initial_state=(50.0, 300.0, 0.0, 3.1, 6.0, 0.0, 0.0, 0.0),
        ),
    ),
    # Large sideslip: psi_d = theta - beta + asin(1) exceeds pi and is wrapped, so the
    # heading filter has to unwrap its command (psi_ref runs down to about -6.4).
    (
        "curve-psi_d-wrap-filter",
        dict(
            scenario="paper-curve",
            controller="smc_do",
            t_final=100.0,
            initial_state=(0.0, -200.0, 0.0, 0.0, 0.01, -0.6, 0.0, 0.0),
        ),
    ),
    (
        "curve-psi_d-wrap-difference",
        dict(
            scenario="paper-curve",
            controller="smc_do",
            t_final=100.0,
            derivative="difference",
            initial_state=(0.0, -200.0, 0.0, 0.0, 0.01, -0.6, 0.0, 0.0),
        ),
    ),
    # Time base: K = round(t_final / dt) with a tie (2.5 -> 3), and a run whose state at
    # t = K dt (after the last sample) is already outside the envelope.
    ("K-rounding-tie", dict(scenario="paper-line", controller="smc_do", t_final=1.25, dt=0.5)),
    ("end-state-outside", dict(scenario="paper-line", controller="smc", t_final=189.9)),
    (
        "initial-u-negative",
        dict(
            scenario="paper-line",
            controller="opsmc_do",
            t_final=5.0,
            initial_state=(50.0, 200.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0),
        ),
    ),
    # Revision 2 envelope: a run-away past each velocity bound mid-run (the reason is
    # asserted in test_run_aways_leave_through_each_bound).
    *[(f"run-away-{name}", kw) for name, kw in RUN_AWAYS.items()],
    # Crosses the t = 1000 s corner of the line (segment switch, z_d step).
    (
        "line-corner",
        dict(
            scenario="paper-line",
            controller="opsmc_do",
            t_final=60.0,
            initial_state=(4800.0, 0.0, 20.0, 0.0, 5.0, 0.0, 0.0, 0.0),
        ),
    ),
]


def _relative_differences(ref: dict[str, Any], core: uuv_gym.SimResult) -> dict[str, float]:
    """Normwise relative difference per array column and per metric."""
    out: dict[str, float] = {}
    for name in ARRAY_FIELDS:
        a = np.asarray(ref[name], dtype=float)
        b = np.asarray(getattr(core, name), dtype=float)
        assert a.shape == b.shape, f"{name}: shape {a.shape} (reference) vs {b.shape} (core)"
        if a.size == 0:
            continue
        a2 = a.reshape(a.shape[0], -1)
        b2 = b.reshape(b.shape[0], -1)
        for col in range(a2.shape[1]):
            scale = max(float(np.max(np.abs(b2[:, col]))), ATOL.get(name, 0.0), 1e-300)
            d = float(np.max(np.abs(a2[:, col] - b2[:, col]))) / scale
            key = name if a2.shape[1] == 1 else f"{name}[{col}]"
            out[key] = d
    for key, val in ref["metrics"].items():
        other = core.metrics[key]
        out[f"metrics.{key}"] = abs(val - other) / max(abs(other), 1e-300)
    fs = np.asarray(ref["final_state"])
    out["final_state"] = float(np.max(np.abs(fs - core.final_state))) / max(
        float(np.max(np.abs(core.final_state))), 1e-300
    )
    return out


@pytest.mark.parametrize("kwargs", [c[1] for c in CASES], ids=[c[0] for c in CASES])
def test_core_matches_numpy_reference(kwargs: dict[str, Any]) -> None:
    ref = simulate_reference(**kwargs)
    core = uuv_gym.simulate(**kwargs)
    assert len(core) == len(ref["t"]), (
        f"length: core {len(core)} samples, reference {len(ref['t'])}"
    )
    assert core.diverged == ref["diverged"]
    assert core.t_end == pytest.approx(ref["t_end"], rel=1e-12, abs=1e-12)
    np.testing.assert_array_equal(core.t, ref["t"])
    diffs = _relative_differences(ref, core)
    worst = sorted(diffs.items(), key=lambda kv: -kv[1])[:5]
    assert all(v <= RTOL for v in diffs.values()), f"worst relative differences: {worst}"


def test_divergence_cases_do_diverge() -> None:
    """The 250 s "smc" runs leave the envelope near 190 s on both implementations."""
    for scenario in ("paper-line", "paper-curve"):
        ref = simulate_reference(scenario, "smc", t_final=250.0)
        assert ref["diverged"]
        assert 150.0 < ref["t_end"] < 250.0
        assert ref["final_state"][4] < 0.0


def test_tau_limits_saturate() -> None:
    """The limits used above are active, so the saturation path is exercised."""
    ref = simulate_reference("paper-line", "opsmc_do", t_final=200.0, tau_limits=TAU_LIMITS)
    lim = np.asarray(TAU_LIMITS)
    saturated = np.isclose(np.abs(ref["tau"]), lim, rtol=0.0, atol=0.0)
    assert saturated[:, 0].any() and saturated[:, 1].any() and saturated[:, 2].any()
    assert not np.array_equal(ref["tau"], ref["tau_nom"])


def _outside(state: np.ndarray) -> list[str]:
    """Which revision-2 envelope bounds a plant state violates."""
    u, v, w, r = (float(q) for q in state[4:8])
    checks = [("u", not 0.0 <= u <= 25.0), ("v", abs(v) > 10.0), ("w", abs(w) > 10.0)]
    checks.append(("r", abs(r) > 5.0))
    return [name for name, bad in checks if bad]


@pytest.mark.parametrize("name", sorted(RUN_AWAYS))
def test_run_aways_leave_through_each_bound(name: str) -> None:
    """Each run-away stops mid-run at the first sample outside, through its own bound."""
    kwargs = RUN_AWAYS[name]
    ref = simulate_reference(**kwargs)
    core = uuv_gym.simulate(**kwargs)
    from_core: dict[str, Any] = {
        "diverged": core.diverged,
        "final_state": core.final_state,
        "t": core.t,
        "state": core.state,
        "metrics": core.metrics,
    }
    for res in (ref, from_core):
        assert res["diverged"]
        assert _outside(np.asarray(res["final_state"])) == [name]
        assert len(res["t"]) >= 1
        assert all(not _outside(s) for s in np.asarray(res["state"]))
        assert all(np.isfinite(v) for v in res["metrics"].values())


def test_end_state_outside_the_envelope_is_diverged() -> None:
    """``smc`` on the line, t_final = 189.9 s: all 1899 samples are valid, but u < 0 at
    t = 189.9 s, so the run is flagged diverged at t_final (revision 2)."""
    ref = simulate_reference("paper-line", "smc", t_final=189.9)
    core = uuv_gym.simulate("paper-line", "smc", t_final=189.9)
    for diverged, n, t_end, final in (
        (ref["diverged"], len(ref["t"]), ref["t_end"], ref["final_state"]),
        (core.diverged, len(core), core.t_end, core.final_state),
    ):
        assert diverged is True
        assert n == 1899
        assert t_end == pytest.approx(189.9, rel=1e-12)
        assert final[4] < 0.0


NON_FINITE_INPUTS: list[dict[str, Any]] = [
    dict(opsmc_weights=(1e308, 1e308, 1e308)),
    dict(opsmc_weights=(1e308, 1.0, 1.0)),
    dict(gains={"k_u": 1e308}),
    dict(gains={"k_s2": 1e308}, initial_state=(50.0, 200.0, 1.0, 0.0, 7.0, 0.0, 0.0, 0.0)),
]


@pytest.mark.parametrize("extra", NON_FINITE_INPUTS, ids=lambda e: str(e))
def test_non_finite_input_ends_the_run_as_diverged(extra: dict[str, Any]) -> None:
    """Extreme OPSMC weights or gains make the input non-finite at the first sample: the
    run is flagged diverged there, with nothing non-finite reported (revision 2)."""
    kwargs: dict[str, Any] = dict(scenario="paper-line", controller="opsmc_do", t_final=50.0)
    kwargs.update(extra)
    ref = simulate_reference(**kwargs)
    assert ref["diverged"] and len(ref["t"]) == 0 and ref["t_end"] == 0.0
    assert all(np.isfinite(v) for v in ref["metrics"].values())
    try:
        core = uuv_gym.simulate(**kwargs)
    except ValueError:
        return  # a configuration range that rejects the value up front is fine too
    assert core.diverged and len(core) == 0 and core.t_end == 0.0
    assert all(np.isfinite(v) for v in core.metrics.values())
    assert np.all(np.isfinite(core.tau)) and np.all(np.isfinite(core.tau_nom))
    np.testing.assert_array_equal(core.final_state, ref["final_state"])
