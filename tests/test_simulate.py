"""Tests of ``uuv_gym.simulate`` (and the native ``uuv_gym._core.simulate``) against the
numerical contract SPEC.md (Sections 2, 3, 5, 6, 8, 9, 10, 11; docs/model.md restates it).
SPEC.md ships beside the repository: a clone with ``shared/`` next to it, so
``<repo>/../shared/SPEC.md``. The tests that read it skip when it is absent.

Full 3000-s runs take ~20 ms each, so the paper runs are used freely; the default runs
are cached (tests must not modify the returned arrays).
"""

from __future__ import annotations

import dataclasses
import math
import re
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import uuv_gym
from uuv_gym import _core
from uuv_gym.simulate import CONTROLLERS, METRIC_KEYS, SCENARIOS, SimResult

DT = 0.1
K_PAPER = 30000  # round(3000 / 0.1)

#: The numerical contract, found relative to the repository (see the module docstring).
SPEC = Path(__file__).resolve().parents[1].parent / "shared" / "SPEC.md"
needs_spec = pytest.mark.skipif(not SPEC.is_file(), reason=f"no SPEC.md at {SPEC}")


@needs_spec
def test_spec_is_revision_3_with_the_paper_table_we_report() -> None:
    """The SPEC beside the clone is revision 3 (the one docs/model.md restates), and its
    Section 10 table of the paper's values is the one ``uuv-gym reproduce`` prints."""
    from uuv_gym.commands.reproduce import PAPER_VALUES

    text = SPEC.read_text(encoding="utf-8")
    assert "(revision 3)" in text.splitlines()[0]
    names = {"OPSMC+DO": "opsmc_do", "SMC+DO": "smc_do", "SMC": "smc"}
    rows = re.findall(r"^\| (line|curve) \| ([A-Z+]+) \|(.*)\|$", text, re.M)
    table = {
        (f"paper-{case}", names[ctl]): [float(c) if c.strip() else None
                                        for c in cells.split("|")]
        for case, ctl, cells in rows
    }
    assert table == {key: list(v.values()) for key, v in PAPER_VALUES.items()}

#: Per-sample arrays of SimResult and their trailing shape.
ARRAY_SHAPES: dict[str, tuple[int, ...]] = {
    "t": (),
    "state": (8,),
    "xe": (),
    "ye": (),
    "ze": (),
    "psi_d": (),
    "u_d": (),
    "psi_ref": (),
    "r_ref": (),
    "rdot_ref": (),
    "u_ref": (),
    "udot_ref": (),
    "p_d": (3,),
    "tau_nom": (3,),
    "tau": (3,),
    "f": (4,),
    "fhat": (4,),
}

PAPER_INITIAL_STATE = (50.0, 200.0, 0.0, 0.0, 7.0, 0.0, 0.0, 0.0)
OPSMC_WEIGHTS = (1.0, 0.2, 0.002)


def _freeze(v: Any) -> Any:
    if isinstance(v, dict):
        return ("__dict__", tuple(sorted(v.items())))
    if isinstance(v, list):
        return ("__list__", tuple(v))
    return v


def _thaw(v: Any) -> Any:
    if isinstance(v, tuple) and len(v) == 2 and v[0] == "__dict__":
        return dict(v[1])
    if isinstance(v, tuple) and len(v) == 2 and v[0] == "__list__":
        return list(v[1])
    return v


@lru_cache(maxsize=None)
def _cached(scenario: str, controller: str, frozen: tuple[tuple[str, Any], ...]) -> SimResult:
    return uuv_gym.simulate(scenario, controller, **{k: _thaw(v) for k, v in frozen})


def run(scenario: str, controller: str, **kw: Any) -> SimResult:
    """A cached simulation (do not modify the result's arrays)."""
    frozen = tuple(sorted((k, _freeze(v)) for k, v in kw.items()))
    return _cached(scenario, controller, frozen)


def arrays(r: SimResult) -> dict[str, np.ndarray]:
    out = {name: getattr(r, name) for name in ARRAY_SHAPES}
    out["final_state"] = r.final_state
    return out


def assert_bitwise_equal(a: SimResult, b: SimResult) -> None:
    for name, x in arrays(a).items():
        y = getattr(b, name)
        assert x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), f"{name} differs"
    assert a.metrics == b.metrics
    assert a.diverged == b.diverged
    assert a.t_end == b.t_end


def wrap(a: np.ndarray) -> np.ndarray:
    """Wrap to (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


# --------------------------------------------------------------------------------------
# Shapes, dtypes, time base (SPEC Sections 8, 11)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("t_final", "dt", "k"),
    [(12.3, 0.1, 123), (1.0, 0.1, 10), (0.7, 0.1, 7), (5.0, 0.05, 100), (3.0, 0.2, 15)],
)
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_shapes_and_dtypes(t_final: float, dt: float, k: int, controller: str) -> None:
    r = uuv_gym.simulate("paper-line", controller, t_final=t_final, dt=dt)
    assert isinstance(r, SimResult)
    assert len(r) == k == round(t_final / dt)
    for name, trailing in ARRAY_SHAPES.items():
        a = getattr(r, name)
        assert isinstance(a, np.ndarray), name
        assert a.dtype == np.float64, name
        assert a.shape == (k, *trailing), name
    assert isinstance(r.final_state, np.ndarray)
    assert r.final_state.dtype == np.float64
    assert r.final_state.shape == (8,)
    assert isinstance(r.metrics, dict)
    assert tuple(sorted(r.metrics)) == tuple(sorted(METRIC_KEYS))
    assert all(isinstance(v, float) for v in r.metrics.values())
    assert isinstance(r.diverged, bool) and not r.diverged
    assert isinstance(r.t_end, float)
    assert r.t_end == pytest.approx(t_final, rel=1e-12)
    # t_k = k dt computed as a product, never accumulated (SPEC Section 8).
    assert r.t.tobytes() == (np.arange(k, dtype=np.float64) * dt).tobytes()


def test_result_fields_cover_spec_section_11() -> None:
    names = {f.name for f in dataclasses.fields(SimResult)}
    assert set(ARRAY_SHAPES) | {"metrics", "diverged", "t_end", "final_state"} == names


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_time_base_exact_full_run(scenario: str) -> None:
    r = run(scenario, "opsmc_do")
    assert len(r) == K_PAPER
    assert r.t.tobytes() == (np.arange(K_PAPER, dtype=np.float64) * DT).tobytes()
    assert r.t_end == 3000.0


def test_t_final_none_is_3000_s() -> None:
    r = uuv_gym.simulate("paper-line", "opsmc_do", t_final=None)
    assert len(r) == K_PAPER
    assert r.state.shape == (K_PAPER, 8)
    assert r.t_end == 3000.0
    assert_bitwise_equal(r, run("paper-line", "opsmc_do"))
    # The native default is t_final=None as well.
    raw = _core.simulate("paper-line", "opsmc_do")
    assert raw["t"].shape == (K_PAPER,)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_initial_sample(scenario: str) -> None:
    r = run(scenario, "opsmc_do")
    assert tuple(r.state[0]) == PAPER_INITIAL_STATE
    s0 = (10.0, -20.0, 5.0, 0.3, 6.0, 0.1, 0.0, 0.01)
    q = uuv_gym.simulate(scenario, "opsmc_do", t_final=5.0, initial_state=s0)
    assert tuple(q.state[0]) == s0
    assert np.isfinite(q.state).all()


# --------------------------------------------------------------------------------------
# Metrics recomputed from the arrays (SPEC Section 10)
# --------------------------------------------------------------------------------------

METRIC_CASES: list[tuple[str, str, dict[str, Any]]] = [
    (sc, c, {}) for sc in SCENARIOS for c in CONTROLLERS
] + [
    ("paper-line", "opsmc_do", {"tau_limits": [8000.0, 4000.0, 4000.0]}),
    ("paper-curve", "smc_do", {"tau_limits": [8000.0, 4000.0, 4000.0]}),
    ("paper-curve", "opsmc_do", {"perturbation": {"Y_v": 0.2, "N_r": -0.2}}),
    ("paper-line", "smc_do", {"derivative": "difference", "dt": 0.05}),
]


@pytest.mark.parametrize(("scenario", "controller", "kw"), METRIC_CASES)
def test_metrics_recomputed_from_arrays(
    scenario: str, controller: str, kw: dict[str, Any]
) -> None:
    r = run(scenario, controller, **kw)
    dt = kw.get("dt", DT)
    expected = {
        "iae_xe": math.fsum(np.abs(r.xe)) * dt,
        "iae_ye": math.fsum(np.abs(r.ye)) * dt,
        "iae_ze": math.fsum(np.abs(r.ze)) * dt,
        "isv_tau_u": math.fsum(r.tau[:, 0] ** 2) * dt,
        "isv_tau_r": math.fsum(r.tau[:, 1] ** 2) * dt,
        "isv_tau_w": math.fsum(r.tau[:, 2] ** 2) * dt,
    }
    for key in METRIC_KEYS:
        assert r.metrics[key] == pytest.approx(expected[key], rel=1e-9, abs=1e-300), key
        assert r.metrics[key] > 0.0, key


def test_isv_uses_applied_tau_not_tau_nom() -> None:
    lim = [8000.0, 4000.0, 4000.0]
    r = run("paper-line", "smc_do", tau_limits=lim)
    for i, key in enumerate(("isv_tau_u", "isv_tau_r", "isv_tau_w")):
        applied = math.fsum(r.tau[:, i] ** 2) * DT
        nominal = math.fsum(r.tau_nom[:, i] ** 2) * DT
        assert r.metrics[key] == pytest.approx(applied, rel=1e-9)
        assert abs(nominal - applied) > 1e-6 * applied, key


@pytest.mark.parametrize(("scenario", "controller"), [("paper-line", "smc"), ("paper-curve", "opsmc_do")])
def test_record_false_reports_same_summary(scenario: str, controller: str) -> None:
    full = _core.simulate(scenario, controller)
    bare = _core.simulate(scenario, controller, record=False)
    for name, trailing in ARRAY_SHAPES.items():
        assert bare[name].shape == (0, *trailing), name
        assert bare[name].dtype == np.float64, name
    assert bare["metrics"] == full["metrics"]
    assert bare["diverged"] == full["diverged"]
    assert bare["t_end"] == full["t_end"]
    assert bare["final_state"].tobytes() == full["final_state"].tobytes()


# --------------------------------------------------------------------------------------
# Bad inputs: ValueError naming the parameter, the value and what is allowed
# --------------------------------------------------------------------------------------

# The core states allowed ranges as bounds or as intervals ("in (0, 30] m/s").
POSITIVE = r"(> ?0|greater than 0|positive|in [\[(])"
NONNEG = r"(>= ?0|non-?negative|at least 0|in [\[(])"


def _spellings(v: Any) -> list[str]:
    """Acceptable spellings of a given value inside a message (lower case)."""
    if isinstance(v, str):
        return [v.lower()]
    if isinstance(v, bool):
        return [str(v).lower()]
    if isinstance(v, int):
        return [str(v)]
    if isinstance(v, float):
        out = [repr(v).lower()]
        if math.isfinite(v) and v.is_integer():
            out.append(str(int(v)))
        return out
    raise TypeError(v)


def _bad(
    pid: str,
    kw: dict[str, Any],
    names: list[str],
    values: list[Any],
    allowed: list[str],
) -> Any:
    return pytest.param(kw, names, values, allowed, id=pid)


NAN, INF = math.nan, math.inf

BAD_CASES = [
    _bad("scenario", {"scenario": "paper-spiral"}, ["scenario"], ["paper-spiral"], ["paper-line", "paper-curve"]),
    _bad("controller", {"controller": "pid"}, ["controller"], ["pid"], ["smc", "smc_do", "opsmc_do"]),
    _bad("guidance", {"guidance": "los"}, ["guidance"], ["los"], ["ppg", "ppg-atan2"]),
    _bad("derivative", {"derivative": "spline"}, ["derivative"], ["spline"], ["filter", "difference"]),
    _bad("observer_gains", {"observer_gains": "huge"}, ["observer_gains"], ["huge"], ["default", "literal-gains"]),
    _bad("disturbance", {"disturbance": "wind"}, ["disturbance"], ["wind"], ["paper", "none"]),
    _bad("gain-name", {"gains": {"k_zz": 1.0}}, ["gains"], ["k_zz"], list(_core.GAIN_NAMES)),
    _bad("coefficient-name", {"perturbation": {"Y_vv": 0.1}}, ["perturbation"], ["Y_vv"], list(_core.COEFFICIENT_NAMES)),
    _bad("dt-nan", {"dt": NAN}, ["dt"], [NAN], ["finite", POSITIVE]),
    _bad("dt-inf", {"dt": INF}, ["dt"], [INF], ["finite", POSITIVE]),
    _bad("dt-zero", {"dt": 0.0}, ["dt"], [0.0], ["finite", POSITIVE]),
    _bad("dt-negative", {"dt": -0.1}, ["dt"], [-0.1], ["finite", POSITIVE]),
    _bad("t_final-nan", {"t_final": NAN}, ["t_final"], [NAN], ["finite", POSITIVE]),
    _bad("t_final-inf", {"t_final": INF}, ["t_final"], [INF], ["finite", POSITIVE]),
    _bad("t_final-neg-inf", {"t_final": -INF}, ["t_final"], [-INF], ["finite", POSITIVE]),
    _bad("t_final-zero", {"t_final": 0.0}, ["t_final"], [0.0], ["finite", POSITIVE]),
    _bad("t_final-negative", {"t_final": -5.5}, ["t_final"], [-5.5], ["finite", POSITIVE]),
    _bad("t_final-below-one-sample", {"t_final": 0.01}, ["t_final"], [0.01], [r"\b1\b"]),
    _bad("n_sub-zero", {"n_sub": 0}, ["n_sub"], [0], [r"(>= ?1|from 1|at least 1)"]),
    _bad("n_sub-negative", {"n_sub": -3}, ["n_sub"], [-3], [r"(>= ?1|from 1|at least 1|non-negative)"]),
    _bad("initial_state-short", {"initial_state": [1.5, 2.5]}, ["initial_state"], [1.5, 2.5], [r"\b8\b"]),
    _bad("initial_state-long", {"initial_state": [0.5] * 9}, ["initial_state"], [0.5], [r"\b8\b"]),
    _bad(
        "initial_state-nan",
        {"initial_state": [50.0, 200.0, 0.0, 0.0, NAN, 0.0, 0.0, 0.0]},
        ["initial_state"],
        [NAN],
        ["finite"],
    ),
    _bad("tau_limits-zero", {"tau_limits": [1234.5, 0.0, 3000.5]}, ["tau_limits"], [0.0], [POSITIVE]),
    _bad("tau_limits-negative", {"tau_limits": [1234.5, -2.5, 3000.5]}, ["tau_limits"], [-2.5], [POSITIVE]),
    _bad("tau_limits-nan", {"tau_limits": [NAN, 1.5, 1.5]}, ["tau_limits"], [NAN], [POSITIVE, "finite"]),
    _bad("tau_limits-short", {"tau_limits": [1234.5, 2000.5]}, ["tau_limits"], [1234.5, 2000.5], [r"\b3\b"]),
    _bad("tau_limits-long", {"tau_limits": [1.5, 2.5, 3.5, 4.5]}, ["tau_limits"], [4.5], [r"\b3\b"]),
    _bad("opsmc_weights-negative", {"opsmc_weights": [1.5, -0.2, 0.002]}, ["opsmc_weights"], [-0.2], [POSITIVE]),
    _bad("opsmc_weights-zero", {"opsmc_weights": [1.5, 0.25, 0.0]}, ["opsmc_weights"], [0.0], [POSITIVE]),
    _bad("opsmc_weights-inf", {"opsmc_weights": [INF, 0.25, 0.5]}, ["opsmc_weights"], [INF], [POSITIVE]),
    _bad("opsmc_weights-short", {"opsmc_weights": [1.5, 0.25]}, ["opsmc_weights"], [1.5, 0.25], [r"\b3\b"]),
    _bad("gain-negative", {"gains": {"k_u": -0.5}}, ["gains", "k_u"], [-0.5], ["finite", NONNEG]),
    _bad("gain-nan", {"gains": {"l_fr": NAN}}, ["gains", "l_fr"], [NAN], ["finite", NONNEG]),
    _bad("gain-inf", {"gains": {"k_s1": INF}}, ["gains", "k_s1"], [INF], ["finite", NONNEG]),
    _bad("perturbation-minus-one", {"perturbation": {"Y_v": -1.0}}, ["perturbation", "Y_v"], [-1.0], [r"-1"]),
    _bad("perturbation-below-minus-one", {"perturbation": {"I_z": -1.5}}, ["perturbation", "I_z"], [-1.5], [r"-1"]),
    _bad("perturbation-nan", {"perturbation": {"C_d0": NAN}}, ["perturbation", "C_d0"], [NAN], ["finite"]),
]


@pytest.mark.parametrize(("kw", "names", "values", "allowed"), BAD_CASES)
def test_bad_input_raises_value_error(
    kw: dict[str, Any], names: list[str], values: list[Any], allowed: list[str]
) -> None:
    args: dict[str, Any] = {"scenario": "paper-line", "controller": "opsmc_do", "t_final": 1.0}
    args.update(kw)
    with pytest.raises(ValueError) as exc:
        uuv_gym.simulate(**args)
    msg = str(exc.value)
    low = msg.lower()
    for name in names:
        assert name in msg, f"parameter {name!r} not named in: {msg}"
    for v in values:
        assert any(s in low for s in _spellings(v)), f"value {v!r} not in: {msg}"
    for pattern in allowed:
        assert re.search(pattern.lower(), low), f"allowed {pattern!r} not in: {msg}"


def test_bad_input_native_module_too() -> None:
    with pytest.raises(ValueError, match="scenario"):
        _core.simulate("nowhere", "smc")
    with pytest.raises(ValueError, match="n_sub"):
        _core.simulate("paper-line", "smc", t_final=1.0, n_sub=0, record=False)


# --------------------------------------------------------------------------------------
# Known values (SPEC Sections 2, 6, 10)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_smc_leaves_validity_envelope_near_190_s(scenario: str) -> None:
    r = run(scenario, "smc")
    assert r.diverged is True
    assert 150.0 < r.t_end < 230.0
    assert len(r) == round(r.t_end / DT)
    assert r.t_end == pytest.approx(len(r) * DT, rel=1e-12)
    # The run ends at the first sample with u < 0: every recorded sample is valid, the
    # final state (at t_end) is not.
    assert (r.state[:, 4] >= 0.0).all()
    assert r.final_state[4] < 0.0
    assert np.isfinite(r.final_state).all()


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("controller", ["smc_do", "opsmc_do"])
def test_observer_controllers_stay_in_envelope(scenario: str, controller: str) -> None:
    r = run(scenario, controller)
    assert r.diverged is False
    assert r.t_end == 3000.0
    assert len(r) == K_PAPER
    assert (r.state[:, 4] > 0.0).all()
    assert r.final_state[4] > 0.0


#: Relative tolerance of OPSMC+DO's IAE against SMC+DO's. The curve's depth IAE is small
#: (about 113 m s) and the OPSMC's DC gain 0.9983 (SPEC Section 6) leaves a slightly
#: larger depth offset on the ramp z_d = 0.1 t, about 2.2 %.
IAE_TOL = {
    ("paper-line", "iae_xe"): 0.015,
    ("paper-line", "iae_ye"): 0.015,
    ("paper-line", "iae_ze"): 0.015,
    ("paper-curve", "iae_xe"): 0.015,
    ("paper-curve", "iae_ye"): 0.015,
    ("paper-curve", "iae_ze"): 0.03,
}


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("key", ["iae_xe", "iae_ye", "iae_ze"])
def test_opsmc_do_close_to_smc_do(scenario: str, key: str) -> None:
    ops = run(scenario, "opsmc_do").metrics[key]
    smc = run(scenario, "smc_do").metrics[key]
    assert ops == pytest.approx(smc, rel=IAE_TOL[(scenario, key)])
    # "OPSMC+DO behaves almost exactly like SMC+DO, slightly worse in IAE."
    assert ops >= smc


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_opsmc_recursion(scenario: str) -> None:
    """tau(k) = (w1 tau_nom(k) + w2 tau(k-1)) / (w1 + w2 + w3), tau(-1) = tau_nom(0)."""
    r = run(scenario, "opsmc_do")
    w1, w2, w3 = OPSMC_WEIGHTS
    prev = np.vstack([r.tau_nom[:1], r.tau[:-1]])
    expected = (w1 * r.tau_nom + w2 * prev) / (w1 + w2 + w3)
    np.testing.assert_allclose(r.tau, expected, rtol=1e-12, atol=1e-9)


def test_opsmc_weights_are_used() -> None:
    w = [1.0, 0.5, 0.1]
    r = uuv_gym.simulate("paper-line", "opsmc_do", t_final=50.0, opsmc_weights=w)
    prev = np.vstack([r.tau_nom[:1], r.tau[:-1]])
    expected = (w[0] * r.tau_nom + w[1] * prev) / sum(w)
    np.testing.assert_allclose(r.tau, expected, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("controller", ["smc", "smc_do"])
def test_no_optimisation_without_opsmc(scenario: str, controller: str) -> None:
    r = run(scenario, controller)
    assert r.tau.tobytes() == r.tau_nom.tobytes()


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_smc_ignores_but_records_fhat(scenario: str) -> None:
    r = run(scenario, "smc")
    # The observer runs under every controller and its estimate is recorded...
    assert np.abs(r.fhat).max() > 100.0
    assert (np.abs(r.fhat[1:]).max(axis=0) > 0.0).all()
    assert (r.fhat[0] == 0.0).all()  # fhat(0) = 0 (SPEC Section 7)
    # ...but not used: different observer gains change fhat, not the loop.
    q = uuv_gym.simulate(
        scenario, "smc", gains={"l_fu": 5.0, "l_fv": 0.5, "l_fw": 3.0, "l_fr": 0.7, "l_u": 2.0}
    )
    assert not np.array_equal(q.fhat, r.fhat)
    for name in ("state", "tau", "tau_nom", "xe", "ye", "ze", "u_ref", "psi_ref"):
        assert getattr(q, name).tobytes() == getattr(r, name).tobytes(), name
    assert q.metrics == r.metrics
    assert q.t_end == r.t_end


def test_smc_do_uses_fhat() -> None:
    r = run("paper-line", "smc_do")
    q = uuv_gym.simulate("paper-line", "smc_do", gains={"l_fu": 5.0})
    assert not np.array_equal(q.state, r.state)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_perturbation_changes_plant_only(scenario: str) -> None:
    base = run(scenario, "opsmc_do")
    # A zero delta is no perturbation.
    zero = run(scenario, "opsmc_do", perturbation={"Y_v": 0.0, "W": 0.0})
    assert_bitwise_equal(zero, base)
    p = run(scenario, "opsmc_do", perturbation={"Y_v": 0.2, "N_r": -0.2})
    assert not p.diverged
    assert np.isfinite(p.state).all()
    assert not np.array_equal(p.state, base.state)
    assert p.metrics != base.metrics
    # Controller and observer keep the nominal model: at k = 0 (same state, fhat = 0)
    # the controller output is identical; only the plant's response differs.
    assert p.tau_nom[0].tobytes() == base.tau_nom[0].tobytes()
    assert p.state[0].tobytes() == base.state[0].tobytes()
    assert p.state[1].tobytes() != base.state[1].tobytes()
    # The reference path does not depend on the plant.
    assert p.p_d.tobytes() == base.p_d.tobytes()


@pytest.mark.parametrize("name", ["W", "I_z", "C_d0", "X_udot", "N_rdot"])
def test_each_perturbation_kind_changes_results(name: str) -> None:
    base = uuv_gym.simulate("paper-curve", "smc_do", t_final=100.0)
    p = uuv_gym.simulate("paper-curve", "smc_do", t_final=100.0, perturbation={name: 0.1})
    assert not np.array_equal(p.state, base.state)
    assert np.isfinite(p.state).all()


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_tau_limits_respected_and_change_results(scenario: str, controller: str) -> None:
    lim = np.array([8000.0, 4000.0, 4000.0])
    base = run(scenario, controller)
    r = run(scenario, controller, tau_limits=lim.tolist())
    assert np.isfinite(r.tau).all()
    assert (np.abs(r.tau) <= lim).all()
    # The limits are active: the applied input reaches them and the unsaturated
    # controller output exceeds them.
    assert (np.abs(r.tau) == lim).any(axis=0).all()
    assert (np.abs(r.tau_nom) > lim).any()
    assert not np.array_equal(r.tau[: min(len(r), len(base))], base.tau[: min(len(r), len(base))])
    assert r.metrics != base.metrics
    # A limit no input reaches changes nothing.
    hi = next(r["max"] for r in _core.ranges() if r["field"] == "tau_limits")
    assert np.abs(base.tau).max() < hi
    loose = run(scenario, controller, tau_limits=[hi, hi, hi])
    assert_bitwise_equal(loose, base)


def test_tau_limits_after_optimisation() -> None:
    """Saturation applies after the OPSMC, whose memory holds the applied input."""
    lim = np.array([8000.0, 4000.0, 4000.0])
    r = run("paper-line", "opsmc_do", tau_limits=lim.tolist())
    w1, w2, w3 = OPSMC_WEIGHTS
    prev = np.vstack([np.clip(r.tau_nom[:1], -lim, lim), r.tau[:-1]])
    # At k = 0 the memory is tau_nom(0) itself (unsaturated).
    prev[0] = r.tau_nom[0]
    expected = np.clip((w1 * r.tau_nom + w2 * prev) / (w1 + w2 + w3), -lim, lim)
    np.testing.assert_allclose(r.tau, expected, rtol=1e-12, atol=1e-9)


# --------------------------------------------------------------------------------------
# Consistency of the recorded arrays with SPEC Sections 3, 4, 5, 9
# --------------------------------------------------------------------------------------


def _reference(scenario: str, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """p_d(t) and (x_d', y_d') of SPEC Section 3."""
    if scenario == "paper-line":
        s0, s1 = t < 1000.0, (t >= 1000.0) & (t < 2000.0)
        xd = np.where(s0, 5.0 * t, np.where(s1, 4.0 * t + 1000.0, 3.0 * t + 3000.0))
        yd = np.where(s0, 0.0, np.where(s1, t - 1000.0, 2.0 * t - 3000.0))
        zd = np.where(s0, 20.0, 30.0)
        dx = np.where(s0, 5.0, np.where(s1, 4.0, 3.0))
        dy = np.where(s0, 0.0, np.where(s1, 1.0, 2.0))
    else:
        xd = 4.5 * t
        yd = 250.0 * np.sin(0.0025 * t)
        zd = 0.1 * t
        dx = np.full_like(t, 4.5)
        dy = 250.0 * 0.0025 * np.cos(0.0025 * t)
    return np.stack([xd, yd, zd], axis=1), np.stack([dx, dy], axis=1)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_reference_and_errors(scenario: str) -> None:
    r = run(scenario, "opsmc_do")
    p_d, dp = _reference(scenario, r.t)
    np.testing.assert_allclose(r.p_d, p_d, rtol=1e-12, atol=1e-9)
    theta = np.arctan2(dp[:, 1], dp[:, 0])
    dxp, dyp = r.state[:, 0] - p_d[:, 0], r.state[:, 1] - p_d[:, 1]
    xe = dxp * np.cos(theta) + dyp * np.sin(theta)
    ye = -dxp * np.sin(theta) + dyp * np.cos(theta)
    np.testing.assert_allclose(r.xe, xe, rtol=1e-9, atol=1e-7)
    np.testing.assert_allclose(r.ye, ye, rtol=1e-9, atol=1e-7)
    np.testing.assert_allclose(r.ze, r.state[:, 2] - p_d[:, 2], rtol=0, atol=1e-9)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_guidance_output_ranges(scenario: str) -> None:
    r = run(scenario, "opsmc_do")
    assert (r.psi_d > -np.pi).all() and (r.psi_d <= np.pi).all()
    assert (r.u_d >= 0.0).all() and (r.u_d <= 10.0).all()


def test_disturbance_eq27() -> None:
    r = run("paper-curve", "smc_do")
    t = r.t
    f = np.stack(
        [
            4e3 * (np.sin(0.02 * t) + np.cos(0.05 * t)),
            1e3 * (np.sin(0.01 * t) + np.cos(0.04 * t)),
            2e3 * (np.sin(0.01 * t) + np.cos(0.04 * t)),
            3e3 * (np.sin(0.05 * t) + np.cos(0.03 * t)),
        ],
        axis=1,
    )
    np.testing.assert_allclose(r.f, f, rtol=0, atol=1e-7)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_no_disturbance(scenario: str) -> None:
    r = uuv_gym.simulate(scenario, "smc_do", disturbance="none")
    assert not r.diverged
    assert (r.f == 0.0).all()
    # Nominal plant and no disturbance: the observer error starts and stays at zero.
    assert np.abs(r.fhat).max() < 1e-6
    for name, a in arrays(r).items():
        assert np.isfinite(a).all(), name


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_filter_references_start(scenario: str) -> None:
    r = run(scenario, "smc_do")
    assert r.psi_ref[0] == r.psi_d[0]
    assert r.u_ref[0] == r.u_d[0]
    assert r.r_ref[0] == 0.0 and r.udot_ref[0] == 0.0


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_difference_references(scenario: str) -> None:
    r = uuv_gym.simulate(scenario, "smc_do", t_final=600.0, derivative="difference")
    assert r.r_ref[0] == 0.0 and r.rdot_ref[0] == 0.0 and r.udot_ref[0] == 0.0
    np.testing.assert_array_equal(r.u_ref, r.u_d)
    dpsi = wrap(np.diff(r.psi_d))
    np.testing.assert_allclose(r.r_ref[1:], dpsi / DT, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(r.rdot_ref[1:], np.diff(r.r_ref) / DT, rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(r.udot_ref[1:], np.diff(r.u_d) / DT, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(wrap(r.psi_ref - r.psi_d), 0.0, atol=1e-9)


# --------------------------------------------------------------------------------------
# Determinism, causality, options, finiteness
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(("scenario", "controller"), [("paper-line", "opsmc_do"), ("paper-curve", "smc")])
def test_deterministic(scenario: str, controller: str) -> None:
    kw: dict[str, Any] = {"perturbation": {"Y_v": 0.1}, "tau_limits": [9000.0, 5000.0, 5000.0]}
    a = uuv_gym.simulate(scenario, controller)
    b = uuv_gym.simulate(scenario, controller)
    assert_bitwise_equal(a, b)
    c = uuv_gym.simulate(scenario, controller, **kw)
    d = uuv_gym.simulate(scenario, controller, **kw)
    assert_bitwise_equal(c, d)


def test_shorter_run_is_prefix_of_longer() -> None:
    short = uuv_gym.simulate("paper-curve", "opsmc_do", t_final=100.0)
    long = run("paper-curve", "opsmc_do")
    k = len(short)
    for name in ARRAY_SHAPES:
        assert getattr(short, name).tobytes() == getattr(long, name)[:k].tobytes(), name
    # final_state is the plant state at t_end = t_K.
    assert short.final_state.tobytes() == long.state[k].tobytes()


def test_paper_gains_are_the_defaults() -> None:
    g = _core.paper_gains()
    assert list(g) == list(_core.GAIN_NAMES) == list(uuv_gym.GAIN_NAMES)
    expected = {
        "k_x1": 1.2, "k_x2": 0.005, "k_y1": 0.62, "k_y2": 0.05,
        "k_u": 0.15, "k_psi": 0.2, "k_s1": math.pi / 4, "k_z": 0.2, "k_s2": 0.3,
        "l_u": 1.0, "l_v": 1.0, "l_w": 1.0, "l_r": 1.0,
        "l_fu": 1.8, "l_fv": 1.8, "l_fw": 1.8, "l_fr": 1.8,
    }  # fmt: skip
    assert g == expected
    assert_bitwise_equal(run("paper-line", "opsmc_do", gains=g), run("paper-line", "opsmc_do"))
    assert len(_core.COEFFICIENT_NAMES) == 25
    assert {"X_udot", "C_d0", "Y_v", "N_r", "N_prop", "W", "I_z"} <= set(_core.COEFFICIENT_NAMES)
    assert isinstance(_core.__version__, str) and _core.__version__ == uuv_gym.__version__


OPTIONS = [
    {"guidance": "ppg-atan2"},
    {"derivative": "difference"},
    {"observer_gains": "literal-gains"},
    {"disturbance": "none"},
    {"n_sub": 1},
    {"n_sub": 8},
]


@pytest.mark.parametrize("opts", OPTIONS, ids=lambda o: "-".join(f"{k}={v}" for k, v in o.items()))
@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_options_run_without_nan(opts: dict[str, Any], scenario: str, controller: str) -> None:
    r = run(scenario, controller, **opts)
    assert len(r) > 0
    assert len(r) == K_PAPER or r.diverged
    for name, a in arrays(r).items():
        assert np.isfinite(a).all(), name
    assert all(math.isfinite(v) for v in r.metrics.values())
    # Each option changes the run (relative to the defaults).
    base = run(scenario, controller)
    assert r.metrics != base.metrics or not np.array_equal(r.fhat, base.fhat)


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_default_runs_have_no_nan(scenario: str, controller: str) -> None:
    r = run(scenario, controller)
    for name, a in arrays(r).items():
        assert np.isfinite(a).all(), name
    assert all(math.isfinite(v) for v in r.metrics.values())
    assert math.isfinite(r.t_end)


def test_recorded_arrays_survive_buffer_reuse() -> None:
    """The recorded arrays live on buffers that go back to the core's pool when freed
    (``uuv_gym._core.PooledBuffer``): an array still in use is never handed out again,
    a reused buffer holds only the new run's values, and the arrays behave as owned
    ones (writeable, C-contiguous, independent of one another)."""
    kw: dict[str, Any] = {"t_final": 300.0}
    first = uuv_gym.simulate("paper-line", "opsmc_do", **kw)
    kept = first.state
    expected = kept.copy()
    del first
    # Other runs, each freed at once: their buffers cycle through the pool; a diverged
    # run (shorter arrays) and a longer one in between.
    for scenario, controller, t_final in [("paper-curve", "smc", 300.0),
                                          ("paper-line", "smc", 400.0),
                                          ("paper-curve", "opsmc_do", 600.0)]:
        r = uuv_gym.simulate(scenario, controller, t_final=t_final)
        assert len(r) == r.state.shape[0] == r.fhat.shape[0]
        del r
    assert kept.tobytes() == expected.tobytes()
    again = uuv_gym.simulate("paper-line", "opsmc_do", **kw)
    assert again.state.tobytes() == expected.tobytes()
    assert type(again.state.base).__name__ == "PooledBuffer"
    for name in ARRAY_SHAPES:
        a = getattr(again, name)
        assert a.flags.writeable and a.flags.c_contiguous, name
    others = {name: getattr(again, name).tobytes() for name in ARRAY_SHAPES if name != "state"}
    again.state[0, 0] = 1e9
    assert kept[0, 0] == expected[0, 0]
    assert all(getattr(again, name).tobytes() == b for name, b in others.items())


def test_recorded_runs_from_threads_match_sequential_ones() -> None:
    """Runs from several threads at once (the core releases the GIL, so they take and
    return pooled buffers concurrently) give each run its own buffers: every result is
    bitwise the one of the same run made alone."""
    from concurrent.futures import ThreadPoolExecutor

    jobs = [(s, c, t) for s in SCENARIOS for c in CONTROLLERS for t in (50.0, 230.0, 400.0)]
    alone = [uuv_gym.simulate(s, c, t_final=t) for s, c, t in jobs]
    with ThreadPoolExecutor(max_workers=4) as ex:
        for _ in range(3):
            together = list(ex.map(lambda j: uuv_gym.simulate(j[0], j[1], t_final=j[2]),
                                   jobs))
            for a, b in zip(alone, together):
                assert_bitwise_equal(a, b)
            del together
