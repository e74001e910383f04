"""The command line's robustness: every user error is one line on stderr with exit
status 2 and no traceback, outputs appear all or none, Ctrl-C exits with 130 and leaves
nothing behind, and the bench rejects oversized runs before allocating them. Plus the
shared report toolkit."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from uuv_gym.commands import report
from uuv_gym.commands.bench import running, suites
from uuv_gym.commands.cli import main
from uuv_gym.commands.report import OutputDir, UserError

ROOT = Path(__file__).resolve().parents[1]
TINY = """\
name = "tiny"

[[group]]
name = "g0"
episodes = 2
seed = 5
duration = 100

[group.env]
path = "helix"
"""


def _one_line_error(err: str, prog: str) -> str:
    """The single stderr line of a user error (no traceback; timing lines of a run that
    failed at the end may come before it)."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err
    assert [ln for ln in lines if not ln.startswith(f"{prog}: ")] == lines[-1:], err
    assert lines[-1].startswith(f"uuv-gym {prog}: error: "), err
    return lines[-1]


@pytest.fixture()
def tiny(tmp_path: Path) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return p


def _bench(*argv: str) -> int:
    return main(["bench", *argv, "--no-progress", "--quiet", "--no-plots"])


@pytest.mark.parametrize("content", [b"", b"PK\x03\x04garbage", b"\x00" * 64])
def test_corrupt_policy_is_a_user_error(
    tmp_path: Path, content: bytes, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("stable_baselines3")
    meta = json.loads((ROOT / "baselines" / "models" / "residual_ppo.json").read_text())
    meta.pop("vecnormalize", None)
    (tmp_path / "m.json").write_text(json.dumps(meta))
    (tmp_path / "m.zip").write_bytes(content)
    assert _bench("--suite", "paper", "--policy", str(tmp_path / "m.zip"),
                  "--out", str(tmp_path / "out")) == 2
    line = _one_line_error(capsys.readouterr().err, "bench")
    assert "--policy" in line and "m.zip" in line
    assert not (tmp_path / "out").exists()


def test_truncated_policy_is_a_user_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("stable_baselines3")
    src = ROOT / "baselines" / "models"
    for suffix in (".json", ".vecnormalize.pkl"):
        (tmp_path / f"residual_ppo{suffix}").write_bytes(
            (src / f"residual_ppo{suffix}").read_bytes())
    data = (src / "residual_ppo.zip").read_bytes()
    (tmp_path / "residual_ppo.zip").write_bytes(data[: len(data) // 2])
    assert _bench("--suite", "paper", "--policy", str(tmp_path / "residual_ppo.zip")) == 2
    _one_line_error(capsys.readouterr().err, "bench")


def test_unwritable_out_is_a_user_error(
    tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert _bench("--suite", str(tiny), "--out", str(blocker / "sub")) == 2
    assert "--out" in _one_line_error(capsys.readouterr().err, "bench")
    assert main(["reproduce", "--out", str(blocker), "--t-final", "10",
                 "--no-figures"]) == 2
    _one_line_error(capsys.readouterr().err, "reproduce")
    assert main(["sweep", "--out", str(blocker), "--t-final", "10", "--w2", "0.1",
                 "--w3", "0.01", "--no-figures"]) == 2
    _one_line_error(capsys.readouterr().err, "sweep")


def test_failed_csv_leaves_no_complete_looking_outputs(
    tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    (out / "results.csv").mkdir(parents=True)  # results.csv cannot be written
    assert _bench("--suite", str(tiny), "--out", str(out)) == 2
    assert "results.csv" in _one_line_error(capsys.readouterr().err, "bench")
    assert sorted(p.name for p in out.iterdir()) == ["results.csv"]


def test_failed_commit_restores_previous_files(tmp_path: Path) -> None:
    (tmp_path / "a.txt").write_text("old a")
    (tmp_path / "c.txt").mkdir()
    with OutputDir(tmp_path) as out:
        out.write_text("a.txt", "new a")
        out.write_text("b.txt", "new b")
        with pytest.raises(UserError, match="c.txt"):
            out.write_text("c.txt", "new c")
            out.commit()
    assert (tmp_path / "a.txt").read_text() == "old a"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "c.txt"]
    with OutputDir(tmp_path) as out:
        out.write_text("a.txt", "new a")
        out.write_text("b.txt", "new b")
        written = out.commit()
    assert [p.name for p in written] == ["a.txt", "b.txt"]
    assert (tmp_path / "a.txt").read_text() == "new a"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt", "c.txt"]


def test_atomic_write(tmp_path: Path) -> None:
    p = report.atomic_write(tmp_path / "d" / "x.json", "{}\n")
    assert p.read_text() == "{}\n" and os.listdir(p.parent) == ["x.json"]
    with pytest.raises(UserError, match="--json"):
        report.atomic_write(p / "y.json", "{}", option="--json")


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["reproduce", "--t-final", "1e300"], "--t-final"),
        (["reproduce", "--t-final", "nan"], "--t-final"),
        (["reproduce", "--t-final", "abc"], "--t-final"),
        (["reproduce", "--dpi", "100000"], "--dpi"),
        (["sweep", "--t-final", "1e300"], "--t-final"),
        (["bench", "--suite", "paper", "--episodes", str(10**12)], "GiB"),
        (["bench", "--suite", "paper", "--threads", str(10**6)], "--threads"),
        (["bench"], "--suite"),
        (["perf", "--section", "nope"], "--section"),
        (["perf", "--seconds", "1e300"], "--seconds"),
    ],
)
def test_bad_arguments_are_one_line(
    argv: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([*argv, "--out" if argv[0] != "perf" else "--json",
                 str(tmp_path / "out")]) == 2
    assert needle in _one_line_error(capsys.readouterr().err, argv[0])
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "old,new,pattern",
    [
        ("episodes = 2", "episodes = 10000000", r"group\[0\]\.episodes: .*GiB"),
        ("duration = 100", "duration = 1e12", r"group\[0\]\.duration"),
        ("episodes = 2", "episodes = 1000000\nseed = 0",
         r"duplicate key|Cannot overwrite"),  # bad TOML
        ('path = "helix"', "path = [", r"invalid TOML"),
        ("episodes = 2", "episodes = 999999", r"episodes x duration"),
    ],
)
def test_oversized_or_bad_suites_are_rejected_before_running(
    tmp_path: Path, old: str, new: str, pattern: str, capsys: pytest.CaptureFixture[str]
) -> None:
    p = tmp_path / "s.toml"
    text = TINY.replace(old, new)
    if "999999" in new:
        text = text.replace("duration = 100", "duration = 10000")
    p.write_text(text)
    t0 = time.perf_counter()
    assert _bench("--suite", str(p), "--out", str(tmp_path / "out")) == 2
    assert time.perf_counter() - t0 < 5.0  # nothing ran
    line = _one_line_error(capsys.readouterr().err, "bench")
    assert line.startswith(f"uuv-gym bench: error: {p}")
    import re

    assert re.search(pattern, line), line
    with pytest.raises(ValueError, match=pattern):
        suites.load_suite(str(p))


def test_chunked_batches_give_the_same_results() -> None:
    (g,) = suites.load_suite("disturbance").with_overrides(episodes=9).groups
    spec = running.classical_spec("smc")
    a = running.run_group(g, spec)
    b = running.run_group(g, spec, chunk=4)
    assert running.chunks_of(9, 4) == 3
    for name in ("metrics", "diverged", "out_of_bounds", "t_end", "final_errors",
                 "saturated", "samples"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.decisions == b.decisions


def test_ctrl_c_exits_130_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "out"
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "uuv_gym", "bench", "--suite", "disturbance",
         "--episodes", "2000", "--no-plots", "--quiet", "--out", str(out)],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env,
    )
    assert proc.stderr is not None
    deadline = time.monotonic() + 60
    while not out.exists() and time.monotonic() < deadline:  # the run has started
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    _, err = proc.communicate(timeout=60)
    assert time.monotonic() - t0 < 5.0
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "uuv-gym bench: interrupted"
    assert "Traceback" not in err
    assert list(out.iterdir()) == []


def test_report_toolkit() -> None:
    assert report.fmt_g(16330.0) == "1.633e4" and report.fmt_g(None) == "-"
    assert report.fmt_g(1.5e-7) == "1.5e-7" and report.fmt_g(512.25) == "512.2"
    assert report.fmt_e(30500.0) == "3.050e4" and report.fmt_e(0.0) == "0"
    assert report.fmt_e(float("inf")) == "-" and report.fmt_e(2.0e-3, 3) == "2.00e-3"
    assert report.fmt_pct(3.21) == "+3.2 %" and report.fmt_pct(2e5) == "+2e5 %"
    assert report.fmt_pct2(None) == "n/a" and report.fmt_pct2(-15.977) == "-15.98"
    assert report.percent_change(90.0, 100.0) == pytest.approx(-10.0)
    assert report.percent_change(1.0, 0.0) is None
    assert report.percent_change(1e308, 1e-10) is None  # not finite
    assert report.finite_or_none(float("nan")) is None
    assert report.markdown_table(["a", "b"], [["1", "2"]]) == [
        "| a | b |", "|---|---|", "| 1 | 2 |"]
    assert report.csv_text(["a", "b"], [[1.5, None]], "\n") == "a,b\n1.5,\n"
    assert report.json_text({"a": 1}) == '{\n  "a": 1\n}\n'
    with pytest.raises(ValueError):
        report.json_text({"a": float("nan")})
    assert report.one_line("a\n  b", 10) == "a b"
    assert report.one_line("x" * 50, 10) == "xxxxxxx..."


def test_suites_are_validated_by_the_core_alone(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``_core.parse_suite`` is the bench's one suite validator: what it accepts loads,
    what it rejects fails with its message (prefixed with the file), and the bench's
    result rows reach its memory cap."""
    from uuv_gym import _core

    real = _core.parse_suite
    seen: list[tuple[object, int]] = []

    def parse_suite(d: dict[str, object], rows: int = 1) -> dict[str, object]:
        seen.append((d, rows))
        if d["name"] == "rejected":
            raise ValueError("invalid group[0].episodes: got 2; allowed: from the core")
        out: dict[str, object] = real(d, rows=rows)
        return out

    p = tmp_path / "s.toml"
    p.write_text(TINY)
    native = suites.load_suite(str(p))
    monkeypatch.setattr(_core, "parse_suite", parse_suite)
    assert suites.load_suite(str(p)) == native and len(seen) == 1
    native.with_overrides(rows=5)
    assert seen[-1][1] == 5
    p.write_text(TINY.replace('name = "tiny"', 'name = "rejected"'))
    with pytest.raises(ValueError, match=rf"^{p}: invalid group\[0\]\.episodes: .*the core$"):
        suites.load_suite(str(p))
    monkeypatch.setattr(_core, "parse_suite", real)
    assert native.with_overrides(episodes=400_000).groups[0].episodes == 400_000
    with pytest.raises(ValueError, match=r"--episodes 400000: .*group\[0\]\.episodes: .*GiB"):
        native.with_overrides(episodes=400_000, rows=20)


def test_bench_parses_its_suite_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``uuv-gym bench --episodes N --seed S`` validates the suite with its overrides and
    the result rows in one call of the core's suite parser; a group without a seed gets
    the core's default seed plus S."""
    from uuv_gym import _core

    real = _core.parse_suite
    seen: list[tuple[dict[str, Any], int]] = []

    def parse_suite(d: dict[str, Any], rows: int = 1) -> dict[str, Any]:
        seen.append((d, rows))
        out: dict[str, Any] = real(d, rows=rows)
        return out

    p = tmp_path / "s.toml"
    two = TINY.replace("seed = 5\n", "", 1) + TINY[TINY.index("[[group]]"):].replace(
        '"g0"', '"g1"')
    p.write_text(two)
    default_seed = real({"name": "x", "group": [{"name": "g", "episodes": 1,
                                                 "duration": 10.0}]})["group"][0]["seed"]
    monkeypatch.setattr(_core, "parse_suite", parse_suite)
    out = tmp_path / "out"
    assert _bench("--suite", str(p), "--episodes", "1", "--seed", "3",
                  "--controllers", "smc,opsmc_do", "--out", str(out)) == 0
    assert len(seen) == 1
    d, rows = seen[0]
    assert rows == 2
    assert [(g["episodes"], g.get("seed")) for g in d["group"]] == [
        (1, default_seed + 3), (1, 5 + 3)]
    data = json.loads((out / "results.json").read_text())
    assert [(g["episodes"], g["seed"]) for g in data["groups"]] == [
        (1, default_seed + 3), (1, 8)]
    # An error names the file, the overrides and the field.
    p.write_text(TINY.replace("seed = 5", "seed = true", 1))
    assert _bench("--suite", str(p), "--seed", "3", "--out", str(out / "x")) == 2
    line = _one_line_error(capsys.readouterr().err, "bench")
    assert line.startswith(f"uuv-gym bench: error: {p}: --seed 3: invalid group[0].seed: "
                           "got True"), line


def test_perf_soak_smoke(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``uuv-gym perf --soak 2000``: every id and autoreset mode, nothing non-finite."""
    out = tmp_path / "soak.json"
    assert main(["perf", "--soak", "2000", "--soak-envs", "8", "--out", str(out)]) == 0
    table = capsys.readouterr().out
    assert "resident memory" in table and "TrackDirect-v0 | SAME_STEP" in table
    data = json.loads(out.read_text())["soak"]
    assert {(r["id"], r["autoreset_mode"]) for r in data["runs"]} == {
        (i, m) for i in ("uuv_gym/TrackResidual-v0", "uuv_gym/TrackGains-v0",
                         "uuv_gym/TrackDirect-v0") for m in ("NEXT_STEP", "SAME_STEP")}
    assert data["total"]["steps"] >= 2000
    for k in ("non_finite_obs", "out_of_bounds_obs", "non_finite_reward", "non_finite_info"):
        assert data["total"][k] == 0, k
    assert data["rss_start_bytes"] > 0 and data["rss_end_bytes"] > 0


def test_soak_counts_masked_info_floats() -> None:
    from uuv_gym.commands.perf import _count_info

    nan = float("nan")
    info = {
        "t": np.array([1.0, nan]), "_t": np.array([True, True]),
        "xe": np.array([nan, 0.0]), "_xe": np.array([False, True]),  # masked out
        "metrics": {"iae_xe": np.array([np.inf, 1.0]), "_iae_xe": np.array([True, True])},
        "_metrics": np.array([True, True]),
        "diverged": np.array([True, False]),
    }
    assert _count_info(info) == 2


@pytest.mark.parametrize("argv", [
    ["sweep", "--t-final", "100000", "--no-figures"],
    ["reproduce", "--t-final", "100000", "--no-figures"],
])
def test_ctrl_c_stops_reproduce_and_sweep(tmp_path: Path, argv: list[str]) -> None:
    out = tmp_path / "out"
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "uuv_gym", *argv, "--out", str(out)],
                            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                            env=env)
    deadline = time.monotonic() + 60
    while not out.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == f"uuv-gym {argv[0]}: interrupted"
    assert list(out.iterdir()) == []
