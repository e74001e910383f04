"""Tests of the command line: ``uuv-gym reproduce``, ``uuv-gym sweep``, the subcommand
registry and ``python -m uuv_gym``.

Short runs only (t_final = 20 s, 2 x 2 sweep grid); the figures are rendered once.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

import uuv_gym
from uuv_gym.commands import plots
from uuv_gym.commands import cli, reproduce, sweep
from uuv_gym.simulate import CONTROLLERS, METRIC_KEYS, SCENARIOS

T_SHORT = 20.0
W2 = (0.1, 0.5)
W3 = (0.001, 0.05)


def _load_json(path: Path) -> Any:
    return json.loads(path.read_text())


@pytest.fixture(scope="module")
def reproduce_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("reproduce")
    assert cli.main(["reproduce", "--out", str(out), "--t-final", str(T_SHORT)]) == 0
    return out


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sweep")
    argv = ["sweep", "--out", str(out), "--t-final", str(T_SHORT),
            "--w2", ",".join(map(str, W2)), "--w3", ",".join(map(str, W3))]
    assert cli.main(argv) == 0
    return out


def test_reproduce_writes_tables_and_figures(reproduce_dir: Path) -> None:
    for name in ("results.md", "results.csv", "results.json"):
        assert (reproduce_dir / name).stat().st_size > 0
    pngs = sorted(p.name for p in reproduce_dir.glob("*.png"))
    expected = sorted(f"{case}_{stem}.png" for case in SCENARIOS
                      for stem in plots.CASE_FIGURES)
    assert pngs == expected
    for name in pngs:
        assert (reproduce_dir / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = _load_json(reproduce_dir / "results.json")
    assert sorted(report["figures"]) == expected
    md = (reproduce_dir / "results.md").read_text()
    for name in pngs:
        assert name in md


def test_reproduce_json_matches_simulate(reproduce_dir: Path) -> None:
    report = _load_json(reproduce_dir / "results.json")
    assert report["version"] == uuv_gym.__version__
    assert report["configuration"]["t_final"] == T_SHORT
    assert report["configuration"]["gains"] == uuv_gym.paper_gains()
    runs = {(r["case"], r["controller"]): r for r in report["runs"]}
    assert set(runs) == {(c, k) for c in SCENARIOS for k in CONTROLLERS}
    for (case, controller), r in runs.items():
        ref = uuv_gym.simulate(case, controller, t_final=T_SHORT)
        assert r["metrics"] == ref.metrics
        assert r["diverged"] == ref.diverged
        assert r["t_end"] == ref.t_end
        assert r["n_samples"] == len(ref)
        assert r["final_state"] == [float(x) for x in ref.final_state]
    for case in SCENARIOS:
        op = runs[(case, "opsmc_do")]["metrics"]
        base = runs[(case, "smc_do")]["metrics"]
        ours = report["change_pct"]["ours"][case]
        for k in METRIC_KEYS:
            assert ours[k] == pytest.approx((op[k] - base[k]) / base[k] * 100.0, rel=1e-12)
    # The paper's change row, from SPEC Section 10 (Table 1, line: -15.98 % for x_e).
    assert report["change_pct"]["paper"]["paper-line"]["iae_xe"] == pytest.approx(
        (3.05e4 - 3.63e4) / 3.63e4 * 100.0)


def test_reproduce_csv_and_md_agree_with_json(reproduce_dir: Path) -> None:
    report = _load_json(reproduce_dir / "results.json")
    runs = {(r["case"], r["controller"]): r for r in report["runs"]}
    with (reproduce_dir / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    ours = [row for row in rows if row["source"] == "ours"]
    assert len(ours) == len(runs)
    for row in ours:
        r = runs[(row["case"], row["controller"])]
        for k in METRIC_KEYS:
            assert float(row[k]) == r["metrics"][k]
    paper = [row for row in rows if row["source"] == "paper"]
    assert len(paper) == len(reproduce.PAPER_VALUES)
    md = (reproduce_dir / "results.md").read_text()
    assert "3.05e4" in md and "2.88e5" in md  # paper values
    assert "-15.98" in md  # paper-style percent change, line x_e


def test_reproduce_reports_divergence(tmp_path: Path) -> None:
    assert cli.main(["reproduce", "--out", str(tmp_path), "--t-final", "250",
                     "--no-figures"]) == 0
    assert not list(tmp_path.glob("*.png"))
    md = (tmp_path / "results.md").read_text()
    report = _load_json(tmp_path / "results.json")
    for case in SCENARIOS:
        ref = uuv_gym.simulate(case, "smc", t_final=250.0)
        assert ref.diverged  # specified behaviour (SPEC Section 10)
        assert f"diverged at t = {ref.t_end:.1f} s" in md
        (run,) = [r for r in report["runs"] if r["case"] == case and r["controller"] == "smc"]
        assert run["diverged"] and run["t_end"] == ref.t_end
        assert run["metrics"] == ref.metrics  # metrics over the samples before divergence


def test_sweep_writes_outputs(sweep_dir: Path) -> None:
    for name in ("sweep.md", "sweep.csv", "sweep.json"):
        assert (sweep_dir / name).stat().st_size > 0
    for case in SCENARIOS:
        png = sweep_dir / f"sweep_iae_ye_{case}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (sweep_dir / "sweep.md").read_text()
    assert "## Summary" in md and "IAE y_e change" in md


def test_sweep_numbers_are_consistent(sweep_dir: Path) -> None:
    result = _load_json(sweep_dir / "sweep.json")
    assert result["version"] == uuv_gym.__version__
    points = result["points"]
    assert len(points) == len(SCENARIOS) * len(W2) * len(W3)
    assert {(p["w2_over_w1"], p["w3_over_w1"]) for p in points} == {
        (a, b) for a in W2 for b in W3}
    for case in SCENARIOS:
        base = uuv_gym.simulate(case, "smc_do", t_final=T_SHORT).metrics
        assert result["baseline"][case]["metrics"] == base
        for p in (p for p in points if p["case"] == case):
            ref = uuv_gym.simulate(case, "opsmc_do", t_final=T_SHORT,
                                   opsmc_weights=(1.0, p["w2"], p["w3"]))
            assert p["metrics"] == ref.metrics
            assert p["diverged"] == ref.diverged
            assert p["remark2"] == (1.0 > p["w2"] > p["w3"])
            for k in METRIC_KEYS:
                assert p["change_pct"][k] == pytest.approx(
                    (ref.metrics[k] - base[k]) / base[k] * 100.0, rel=1e-12)
    with (sweep_dir / "sweep.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(points)
    for row, p in zip(rows, points):
        assert row["case"] == p["case"]
        assert float(row["change_pct_iae_ye"]) == p["change_pct"]["iae_ye"]
    summary = result["summary"]
    for case, s in summary["per_case"].items():
        best = s["best"]["iae_ye"]["change_pct"]["iae_ye"]
        assert best == min(p["change_pct"]["iae_ye"] for p in points if p["case"] == case)
        assert len(s["ye"]) == sum(
            1 for p in points
            if p["case"] == case and p["change_pct"]["iae_ye"] <= -sweep.CLAIM_MIN_REDUCTION)
    assert isinstance(summary["claim_reproduced"], bool)


def test_sweep_splits_the_cores_metrics() -> None:
    """The sweep's IAE and ISV keys are the core's metric names, each once, in order."""
    from uuv_gym import _core
    from uuv_gym.commands import sweep

    names = _core.keys()["metrics"]
    assert list(sweep._IAE_KEYS + sweep._ISV_KEYS) == names
    assert len(sweep._IAE_KEYS) == len(sweep._ISV_KEYS) == 3


def test_sweep_default_grid_contains_default_weights() -> None:
    assert 0.2 in sweep.DEFAULT_W2 and 0.002 in sweep.DEFAULT_W3
    assert all(0.0 < w < 1.0 for w in sweep.DEFAULT_W2 + sweep.DEFAULT_W3)


@pytest.mark.parametrize("bad", ["0,0.1", "abc", "", "nan", "-1"])
def test_sweep_rejects_bad_lists(bad: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["sweep", "--w2", bad]) == 2
    assert "--w2" in capsys.readouterr().err


def test_python_m_help() -> None:
    proc = subprocess.run([sys.executable, "-m", "uuv_gym", "--help"], capture_output=True,
                          text=True, check=False)
    assert proc.returncode == 0
    for name in ("reproduce", "sweep", "perf"):
        assert name in proc.stdout


def test_unknown_subcommand_exits_nonzero(capsys: pytest.CaptureFixture[str]) -> None:
    proc = subprocess.run([sys.executable, "-m", "uuv_gym", "no-such-command"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode != 0
    assert "invalid choice" in proc.stderr
    assert cli.main(["no-such-command"]) != 0
    assert cli.main([]) != 0  # no subcommand: usage on stderr
    capsys.readouterr()


def test_subcommand_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["reproduce", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--t-final" in out and "--no-figures" in out and "--out" in out
    assert cli.main(["sweep", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--w2" in out and "--w3" in out


def test_missing_subcommand_module_is_a_clear_error(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    registry = dict(cli.SUBCOMMANDS)
    registry["ghost"] = cli.Subcommand("uuv_gym._no_such_module", "a missing subcommand")
    monkeypatch.setattr(cli, "SUBCOMMANDS", registry)
    assert cli.main(["ghost"]) == 2
    err = capsys.readouterr().err
    assert "ghost" in err and "not available" in err and "uuv_gym._no_such_module" in err
    # The other subcommands and the top-level help still work.
    assert cli.main(["--help"]) == 0
    assert "ghost" in capsys.readouterr().out


def test_subcommands_are_imported_lazily() -> None:
    code = ("import sys; from uuv_gym.commands import cli; cli.build_parser(); "
            "print(any(m in sys.modules for m in "
            "('uuv_gym.commands.reproduce', 'uuv_gym.commands.sweep', "
            "'uuv_gym.commands.perf', 'uuv_gym.commands.bench', 'matplotlib')))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert proc.stdout.strip() == "False"


def test_percent_change_helper() -> None:
    assert reproduce.percent_change(90.0, 100.0) == pytest.approx(-10.0)
    assert reproduce.percent_change(None, 1.0) is None
    assert reproduce.percent_change(1.0, 0.0) is None
    assert math.isclose(reproduce.percent_change(3.05e4, 3.63e4) or 0.0, -15.977961,
                        rel_tol=1e-6)


def test_perf_pairs_each_figure_with_the_baseline_timings_around_it() -> None:
    """``paired`` times the baseline before the first figure and after every figure, and
    gives each figure the mean of the two timings on either side of it."""
    from uuv_gym.commands.perf import paired

    events: list[str] = []
    clock_values = iter([10.0, 20.0, 40.0, 100.0, 7.0])

    def clock() -> float:
        events.append("clock")
        return next(clock_values)

    def figure(name: str) -> Any:
        def run() -> str:
            events.append(name)
            return name
        return run

    out = paired([figure("a"), figure("b"), figure("c")], clock)
    assert events == ["clock", "a", "clock", "b", "clock", "c", "clock"]
    assert out == [("a", 15.0), ("b", 30.0), ("c", 70.0)]
    assert paired([], clock) == [] and events[-1] == "clock"


def test_perf_quick_runs_and_writes_json(tmp_path: Path) -> None:
    """``uuv-gym perf --quick`` runs every section and writes its JSON (no timing is
    asserted: the numbers are only checked to be positive)."""
    from uuv_gym.commands.cli import main

    out = tmp_path / "perf.json"
    assert main(["perf", "--quick", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["sim"]["ms_per_run"] > 0 and data["sim"]["speedup"] > 0
    assert all(v > 0 for row in data["env"]["native"].values() for v in row.values())
    # Resident-set growth: 0 is possible for the small quick batch (reused free pages).
    assert data["env"]["single_0p1"] > 0 and data["env"]["bytes_per_env"] >= 0
    # The dispatch level used, and every figure at every level this CPU runs.
    from uuv_gym import _core

    info = _core.simd_info()
    simd = data["simd"]
    assert simd["active"] == info["active"] and simd["available"] == info["available"]
    assert simd["detected"] == info["detected"] and simd["lanes"] == info["lanes"]
    assert set(data["levels"]) == set(info["available"])
    for level in info["available"]:
        sim, env = data["levels"][level]["sim"], data["levels"][level]["env"]
        assert sim["speedup"] > 0 and sim["speedup_recorded"] > 0 and sim["paired"]
        lo, hi = sim["speedup_range"]
        assert 0 < lo <= sim["speedup"] <= hi
        assert env["paired"] and len(env["numpy_us_per_step_at"]["2"]) == len(env["native"]["2"])
        assert set(env["native"]) == {"1", "2"}
        assert all(v > 0 for row in env["ratio_numpy"].values() for v in row.values())
        assert "256" in env["native"]["2"] and env["single_ratio_numpy"] > 0
    assert data["env"]["native"] == data["levels"][info["active"]]["env"]["native"]
    assert data["numpy"]["numpy_us_per_step"] > 0
    lo, hi = data["numpy_us_per_step_range"]
    assert 0 < lo <= hi
    assert data["targets"]["vector_256_2threads"] == 700e3
    assert _core.simd_info() == info  # the forced levels were undone
