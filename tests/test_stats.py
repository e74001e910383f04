"""The experiment's statistics against hand computations on fixed numbers (IQM and
intervals), the selection rule and the leaderboard's determinism."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("rliable") is None, reason="needs rliable (the 'stats' extra)"
)

from uuv_gym.commands.experiment import stats  # noqa: E402
from uuv_gym.commands.experiment.leaderboard import (  # noqa: E402
    build_leaderboard,
    format_csv,
    format_json,
    format_markdown,
    format_runs_csv,
    is_pareto,
    select_best,
)
from uuv_gym.simulate import METRIC_KEYS  # noqa: E402


def test_iqm_by_hand() -> None:
    from rliable import metrics

    # 1..8: drop 2 at each end, mean of 3, 4, 5, 6.
    assert stats.iqm_columns(np.arange(1.0, 9.0)[:, None]).tolist() == [4.5]
    assert metrics.aggregate_iqm(np.arange(1.0, 9.0)[:, None]) == 4.5
    # 5 values: floor(5 / 4) = 1 dropped at each end: mean(2, 3, 4) = 3.
    assert stats.iqm_columns(np.array([[100.0], [2.0], [3.0], [1.0], [4.0]])).tolist() == [3.0]
    # Fewer than 4 runs: nothing is dropped, the IQM is the mean.
    assert stats.iqm_columns(np.array([[1.0], [5.0], [6.0]])).tolist() == [4.0]
    # Per column, equal to rliable's aggregate_iqm of the column.
    x = np.random.default_rng(3).normal(size=(7, 4))
    got = stats.iqm_columns(x)
    for j in range(4):
        assert got[j] == pytest.approx(metrics.aggregate_iqm(x[:, j:j + 1]), rel=1e-14)


def test_point_estimates_and_intervals_by_hand() -> None:
    (a,) = stats.aggregate_with_intervals(np.arange(1.0, 9.0))
    assert a["iqm"] == 4.5 and a["mean"] == 4.5 and a["runs"] == 8
    assert a["iqm_ci95"][0] < 4.5 < a["iqm_ci95"][1]
    # Two runs {0, 1}: a resample's mean is 0, 1/2 or 1 with probabilities 1/4, 1/2, 1/4,
    # so the 2.5 % and 97.5 % percentiles are 0 and 1.
    (b,) = stats.aggregate_with_intervals([0.0, 1.0])
    assert b["mean"] == 0.5 and b["mean_ci95"] == [0.0, 1.0]
    assert b["iqm"] == 0.5 and b["iqm_ci95"] == [0.0, 1.0]
    # One run: every resample is that run.
    (c,) = stats.aggregate_with_intervals([-42.0])
    assert c["iqm"] == c["mean"] == -42.0 and c["mean_ci95"] == [-42.0, -42.0]
    # Equal runs: a degenerate interval.
    (d,) = stats.aggregate_with_intervals([7.0, 7.0, 7.0, 7.0, 7.0])
    assert d["iqm_ci95"] == [7.0, 7.0] and d["mean_ci95"] == [7.0, 7.0]


def test_intervals_of_three_runs_by_hand() -> None:
    # Three runs {0, 3, 6}: a resample's mean is 0, 1, ..., 6 with probabilities
    # 1, 3, 6, 7, 6, 3, 1 (/27). P(0) = P(6) = 1/27 = 3.7 % > 2.5 %, so the 2.5 % and
    # 97.5 % percentiles are 0 and 6 (the bootstrap's 5000 resamples put 3.7 % +- 0.3 %
    # at each end).
    (r,) = stats.aggregate_with_intervals([0.0, 3.0, 6.0])
    assert r["mean"] == 3.0 and r["mean_ci95"] == [0.0, 6.0]
    # With 3 runs the IQM drops nothing (floor(3 / 4) = 0): the same numbers.
    assert r["iqm"] == 3.0 and r["iqm_ci95"] == [0.0, 6.0]
    # Four runs {0, 0, 0, 8}: the IQM drops one at each end; P(resample IQM = 0) is the
    # chance that at most one of the four draws is the 8: (3/4)^4 + 4 (1/4)(3/4)^3 =
    # 189/256 = 74 %, and P(IQM = 8) = P(at least three 8s) = 13/256 = 5.1 % > 2.5 %.
    (q,) = stats.aggregate_with_intervals([0.0, 0.0, 0.0, 8.0])
    assert q["iqm"] == 0.0 and q["mean"] == 2.0
    assert q["iqm_ci95"] == [0.0, 8.0]


def test_intervals_are_reproducible_and_leave_the_global_generator_alone() -> None:
    x = np.random.default_rng(0).normal(size=(5, 6))
    np.random.seed(123)
    state = np.random.get_state()
    a = stats.aggregate_with_intervals(x)
    after = np.random.get_state()
    assert all(np.array_equal(s, t) if isinstance(s, np.ndarray) else s == t
               for s, t in zip(state, after))
    assert stats.aggregate_with_intervals(x) == a
    # A column's estimate does not depend on the other columns being finite.
    y = x.copy()
    y[0, 3] = np.nan
    b = stats.aggregate_with_intervals(y)
    assert b[3]["iqm"] is None and b[3]["mean_ci95"] is None
    assert b[0]["iqm"] == a[0]["iqm"] and b[0]["mean"] == a[0]["mean"]


def test_run_changes_and_reductions_by_hand() -> None:
    # Episode means 2 and 3 against the baseline's 2: 0 % and +50 %.
    assert stats.run_changes([[1.0, 3.0], [2.0, 4.0]], [2.0, 2.0]).tolist() == [0.0, 50.0]
    assert np.isnan(stats.run_changes([[1.0]], [0.0])).all()
    # Per-episode reductions 100 (b - x) / b; the episode with b = 0 is left out.
    red = stats.episode_reductions([[1.0, 5.0, 2.0], [4.0, 1.0, 5.0]], [2.0, 0.0, 4.0])
    assert red.tolist() == [[50.0, 50.0], [-100.0, -25.0]]


def test_probability_of_improvement_by_hand() -> None:
    base = [10.0, 10.0]
    # Episode 1: both seeds below the baseline (1); episode 2: one of two (1/2).
    assert stats.probability_of_improvement([[5.0, 20.0], [5.0, 5.0]], base) == 0.75
    # Ties count one half.
    assert stats.probability_of_improvement([[10.0, 10.0], [10.0, 10.0]], base) == 0.5
    assert stats.probability_of_improvement([[10.0, 10.0]], base) == 0.5
    assert stats.probability_of_improvement([[1.0, 2.0]], base) == 1.0
    assert stats.probability_of_improvement([[11.0, 12.0], [30.0, 99.0]], base) == 0.0
    # Three seeds, one episode: two below, one tie -> (2 + 0.5) / 3.
    assert stats.probability_of_improvement([[1.0], [2.0], [10.0]], [10.0]) \
        == pytest.approx(2.5 / 3)
    assert stats.probability_of_improvement([[np.nan]], [1.0]) is None
    with pytest.raises(ValueError, match="expected"):
        stats.probability_of_improvement([[1.0, 2.0, 3.0]], base)


def test_performance_profile_by_hand() -> None:
    red = np.array([[10.0, -10.0], [30.0, 50.0]])
    prof, band = stats.performance_profile(red, [-20.0, 0.0, 20.0, 60.0], reps=200)
    # Fractions of the 4 (seed, episode) pairs above -20, 0, 20 and 60 %.
    assert prof.tolist() == [1.0, 0.75, 0.5, 0.0]
    assert band.shape == (2, 4)
    assert (band[0] <= prof).all() and (prof <= band[1]).all()
    assert band[:, 0].tolist() == [1.0, 1.0] and band[:, 3].tolist() == [0.0, 0.0]


def test_pareto_and_selection_rule() -> None:
    ok = {k: (-1.0 if k.startswith("iae") else 4.9) for k in METRIC_KEYS}
    assert is_pareto({"g": ok})
    assert not is_pareto({"g": ok, "h": {**ok, "iae_xe": 0.1}})
    assert not is_pareto({"g": {**ok, "isv_tau_u": 5.1}})
    assert not is_pareto({"g": {**ok, "iae_ze": None}})

    def rec(key: str, seed: int, pareto: bool, ye: float) -> dict[str, Any]:
        return {"key": key, "label": "sb3:ppo-residual", "dirname": key, "trainer": "sb3:ppo",
                "mode": "residual", "seed": seed,
                "select_summary": {"pareto": pareto, "iae_ye_change_pct": ye}}

    # A Pareto run beats a better y_e that is not Pareto; then the lowest y_e; then order.
    runs = [rec("a", 0, False, -90.0), rec("b", 1, True, -50.0), rec("c", 2, True, -60.0),
            rec("d", 3, True, -60.0)]
    assert select_best(runs)["sb3:ppo-residual"]["run"] == "c"
    assert select_best(runs[:1])["sb3:ppo-residual"]["run"] == "a"


def _fake_results(tmp_path: Path) -> tuple[Any, ...]:
    """An experiment and made-up stored results (no training)."""
    from uuv_gym.commands.experiment.config import load_experiment
    from uuv_gym.commands.experiment.runs import plan_runs

    (tmp_path / "short.toml").write_text(
        'name = "short"\n[[group]]\nname = "g"\nepisodes = 4\nseed = 1\nduration = 100\n'
    )
    (tmp_path / "exp.toml").write_text(
        'name = "fake"\n[train]\ntimesteps = 10\n'
        '[[trainer]]\nid = "sb3:ppo"\nmode = "residual"\nseeds = [0, 1, 2]\n'
        '[[trainer]]\nid = "sbx:sac"\nmode = "gains"\nseeds = [5, 6]\n'
        '[evaluate]\nsuites = ["short.toml"]\n'
        '[select]\nsuite = "short.toml"\nseed_offset = 100\n'
    )
    exp = load_experiment(str(tmp_path / "exp.toml"))
    runs = plan_runs(exp)
    rng = np.random.default_rng(7)
    base = {k: (rng.uniform(1, 2, 4) * 100).tolist() for k in METRIC_KEYS}
    base_rec = {"seed": [1, 2, 3, 4], **base}

    def eps(scale: float) -> dict[str, Any]:
        return {"seed": [1, 2, 3, 4], **{k: [v * scale for v in base[k]] for k in METRIC_KEYS}}

    results = []
    for i, r in enumerate(runs):
        results.append({
            "timesteps": 10, "hyperparameters": {}, "versions": {},
            "wall_seconds": {"train": 1.0 + i, "evaluate": 0.5},
            "evaluation": {"short": {"g": eps(0.5 + 0.1 * i)}},
            "select": {"g": eps(0.9 - 0.05 * i)},
        })
    return exp, runs, results, {"short": {"g": base_rec}}, {"g": base_rec}


def test_leaderboard_by_hand_and_deterministic(tmp_path: Path) -> None:
    exp, runs, results, baseline, sel = _fake_results(tmp_path)
    versions = {"uuv_gym": "0"}
    a = build_leaderboard(exp, "exp.toml", runs, results, baseline, sel, versions)
    b = build_leaderboard(exp, "exp.toml", runs, results, baseline, sel, versions)
    for fmt in (format_json, format_markdown, format_csv, format_runs_csv):
        assert fmt(a) == fmt(b)
    json.loads(format_json(a))
    (group,) = a["groups"]
    ppo, sac = group["rows"]
    # Every metric of run i is (0.5 + 0.1 i) x the baseline's: changes -50, -40, -30 %.
    m = ppo["metrics"]["iae_ye"]
    assert m["per_run_change_pct"] == pytest.approx([-50.0, -40.0, -30.0])
    assert m["mean"] == pytest.approx(-40.0) and m["iqm"] == pytest.approx(-40.0)
    assert m["probability_of_improvement"] == 1.0
    assert sac["metrics"]["isv_tau_u"]["per_run_change_pct"] == pytest.approx([-20.0, -10.0])
    # Selection: all Pareto; lowest y_e change on the selection suite = the last seed.
    assert a["best_models"]["sb3:ppo-residual"]["seed"] == 2
    assert a["best_models"]["sbx:sac-gains"]["seed"] == 6
    assert [r["selected"] for r in a["runs"]] == [False, False, True, False, True]
    # Training wall times 1, 2, 3 s for 10 steps each: 30 steps in 6 s.
    assert a["training"][0]["train_seconds_mean"] == 2.0
    assert a["training"][0]["steps_per_second"] == 5.0
    assert "## Training" in format_markdown(a)
    assert len(format_runs_csv(a).splitlines()) == 1 + 5
    assert len(format_csv(a).splitlines()) == 1 + 2 * len(METRIC_KEYS)
