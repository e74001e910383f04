"""``uuv-gym bench --ray``: the Ray bench writes the same bytes as the local bench; its
options, its errors and the message without Ray.

One local Ray instance (2 CPUs) serves the whole module: the command's ``ray_session``
is replaced by one that hands out that instance (``bench --ray`` would otherwise start
and stop its own for every test, about 5 s each)."""

from __future__ import annotations

import builtins
import shutil
import json
import re
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Iterator, Optional

import numpy as np
import pytest

from uuv_gym.commands import bench
from uuv_gym.commands.bench import running, suites
from uuv_gym.commands.cli import main
from uuv_gym.commands.ray_engine import RAY_MISSING

MODELS = Path(__file__).resolve().parents[1] / "baselines" / "models"
OUTPUTS = ("results.json", "results.csv", "results.md")

SHORT = """\
name = "short"

[[group]]
name = "helix"
episodes = 5
seed = 11
duration = 100

[group.env]
path = "helix"
disturbance = ["gauss-markov", "steps"]
disturbance_scale = [0.5, 1.5]
perturbation = 0.1
"""


def run_cli(*argv: str) -> int:
    return main(["bench", *argv, "--no-progress", "--quiet", "--no-plots"])


@pytest.fixture(scope="module")
def session() -> Iterator[Any]:
    pytest.importorskip("ray")
    from uuv_gym.commands.ray_engine import ray_session

    with ray_session(workers=2) as s:
        yield s


@pytest.fixture()
def shared_ray(session: Any, monkeypatch: pytest.MonkeyPatch) -> list[tuple[Any, ...]]:
    """``bench --ray`` runs on the module's instance; returns the arguments it asked
    ``ray_session`` for."""
    asked: list[tuple[Any, ...]] = []

    @contextmanager
    def fake(address: Optional[str] = None, workers: Optional[int] = None,
             threads: int = 1) -> Iterator[Any]:
        asked.append((address, workers, threads))
        yield session

    monkeypatch.setattr(bench, "ray_session", fake)
    return asked


def assert_same_outputs(a: Path, b: Path) -> None:
    for name in OUTPUTS:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


# -- chunking (no Ray needed) -----------------------------------------------------------


def test_chunking_does_not_change_results() -> None:
    suite = suites.load_suite("stress").with_overrides(episodes=5)
    g = replace(suite.groups[0], duration=200.0)
    for spec in (running.classical_spec("smc"), running.zero_spec()):
        whole = running.run_group(g, spec, num_threads=1)
        parts = running.concat_results(
            [running.run_chunk(g, spec, a, b, num_threads=1) for a, b in ((0, 2), (2, 3), (3, 5))]
        )
        for f in ("metrics", "diverged", "out_of_bounds", "t_end", "final_errors",
                  "saturated", "samples"):
            np.testing.assert_array_equal(getattr(whole, f), getattr(parts, f), err_msg=f)
            assert getattr(whole, f).dtype == getattr(parts, f).dtype
        assert whole.decisions == parts.decisions == running.run_group(g, spec, chunk=1).decisions
    with pytest.raises(ValueError, match=r"invalid episode range \[3, 3\)"):
        running.run_chunk(g, running.zero_spec(), 3, 3)


def _net_spec() -> Any:
    """A policy row (its policy is never called here)."""
    fake: Any = SimpleNamespace(path=None, obs_dim=28, act_dim=3)
    return replace(running.zero_spec(), label="net", kind="policy", policy=fake)


def test_ray_chunks_cover_every_episode_once() -> None:
    suite = suites.load_suite("perturbation").with_overrides(episodes=7)
    specs = [*bench.build_specs(["smc", "opsmc_do"], ["zero"]), _net_spec()]
    for workers in (1, 2, 3, 8):
        plan = running.ray_chunks(suite, specs, workers)
        assert len(plan) >= running.RAY_TASKS_PER_WORKER * workers or all(
            b - a == 1 for *_, a, b in plan if specs[_[1]].policy is None
        )
        # The policy rows (one per group) keep the local batches, and go first.
        assert [(s, a, b) for _, s, a, b in plan[:2]] == [(3, 0, 7)] * 2
        for gi in range(len(suite.groups)):
            for si in range(len(specs)):
                spans = sorted((a, b) for g, s, a, b in plan if (g, s) == (gi, si))
                assert spans[0][0] == 0 and spans[-1][1] == 7
                assert all(b0 == a1 for (_, b0), (a1, _) in zip(spans, spans[1:]))
                sizes = [b - a for a, b in spans]
                assert max(sizes) - min(sizes) <= 1 and sizes == sorted(sizes, reverse=True)
    # The disturbance suite on 2 workers: 3 controllers x 4 chunks of 25 episodes.
    plan = running.ray_chunks(suites.load_suite("disturbance"),
                            bench.build_specs(["smc", "smc_do", "opsmc_do"], []), 2)
    assert sorted(b - a for *_, a, b in plan) == [25] * 12
    # With a policy row: 1 + 3 x 3 tasks (a whole number per worker), longest first.
    plan = running.ray_chunks(suites.load_suite("disturbance"),
                            [*bench.build_specs(["smc", "smc_do", "opsmc_do"], []),
                             _net_spec()], 2)
    assert [b - a for *_, a, b in plan] == [100] + [34] * 3 + [33] * 6


# -- options -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--ray", "nowhere"], "invalid --ray: got 'nowhere'; allowed: no value"),
        (["--ray", "head:0"], "invalid --ray: got 'head:0'"),
        (["--ray", "head:65536"], "invalid --ray: got 'head:65536'"),
        (["--ray", ":6379"], "invalid --ray: got ':6379'"),
        (["--ray", "a b:1"], "invalid --ray: got 'a b:1'"),
        (["--workers", "2"], "invalid --workers: got 2; it sizes the local Ray instance"),
        (["--ray", "auto", "--workers", "2"], "invalid --workers: got 2; allowed only with"),
        (["--ray", "--workers", "0"], "invalid --workers: got 0; allowed: an integer from 1"),
        (["--ray", "--workers", "-3"], "invalid --workers: got -3; allowed: an integer"),
        (["--ray", "--workers", "5000"], "invalid --workers: got 5000; allowed: an integer"),
        (["--ray", "--threads", "2"], "invalid --threads: got 2; with --ray every task"),
    ],
)
def test_invalid_ray_options(argv: list[str], message: str,
                             capsys: pytest.CaptureFixture[str]) -> None:
    assert run_cli("--suite", "paper", *argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("uuv-gym bench: error: ") and err.count("\n") == 1, err
    assert message in err, err


def test_workers_not_an_integer(capsys: pytest.CaptureFixture[str]) -> None:
    assert run_cli("--suite", "paper", "--ray", "--workers", "two") == 2
    assert "--workers: invalid int value: 'two'" in capsys.readouterr().err


def test_ray_addresses() -> None:
    assert bench.ray_address(None) is None and bench.ray_address("") is None
    for a in ("auto", "10.0.0.5:6379", "head-node.local:6379", "[::1]:6379"):
        assert bench.ray_address(a) == a


def test_ray_missing(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
                     tmp_path: Path) -> None:
    real_import = builtins.__import__

    def no_ray(name: str, *args: Any, **kwargs: Any) -> Any:
        if name == "ray" or name.startswith("ray."):
            raise ImportError("No module named 'ray'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    assert run_cli("--suite", "paper", "--ray", "--out", str(tmp_path / "o")) == 2
    assert capsys.readouterr().err == f"uuv-gym bench: error: {RAY_MISSING}\n"
    assert not (tmp_path / "o").exists()


# -- runs --------------------------------------------------------------------------------


def test_builtin_suite_bytes_equal_local(shared_ray: list[tuple[Any, ...]], tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    # stress: actuator limits (saturation counts); smc's episodes 1-4 diverge or leave
    # the bounds within 120 s, so the chunks' core calls differ (the row reports the
    # largest); 3 rows x 5 episodes on 2 workers -> chunks of 2, 1, 1, 1.
    argv = ["--suite", "stress", "--episodes", "5", "--controllers", "smc,opsmc_do",
            "--policy", "zero"]
    assert run_cli(*argv, "--out", str(tmp_path / "local")) == 0
    capsys.readouterr()
    assert run_cli(*argv, "--ray", "--workers", "2", "--out", str(tmp_path / "ray")) == 0
    err = capsys.readouterr().err
    assert shared_ray == [(None, 2, 1)]
    assert_same_outputs(tmp_path / "local", tmp_path / "ray")
    assert "bench: Ray: a local instance with 2 CPUs, started in" in err
    # Both start-up tasks may land on one worker when it starts fast: 1 or 2 processes.
    assert re.search(r"bench: Ray: [12] worker process(es)? ready in", err), err
    assert "bench: stress/zero: 5 episodes, 3000 decisions of 1 s in 4 Ray tasks" in err
    assert "bench: suite 'stress':" in err and "(12 Ray tasks on 2 workers" in err


def test_two_groups_bytes_equal_local(shared_ray: list[tuple[Any, ...]],
                                      tmp_path: Path) -> None:
    # Two groups, every classical controller, one chunk per row; a joined cluster's
    # address reaches ray_session as given, without --workers.
    argv = ["--suite", "perturbation", "--episodes", "2"]
    assert run_cli(*argv, "--out", str(tmp_path / "local")) == 0
    assert run_cli(*argv, "--ray", "auto", "--out", str(tmp_path / "ray")) == 0
    assert shared_ray == [("auto", None, 1)]
    assert_same_outputs(tmp_path / "local", tmp_path / "ray")


def test_trained_policy_bytes_equal_local(shared_ray: list[tuple[Any, ...]],
                                          tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("stable_baselines3")
    suite = tmp_path / "short.toml"
    suite.write_text(SHORT)
    model = MODELS / "residual_ppo.zip"
    argv = ["--suite", str(suite), "--controllers", "opsmc_do", "--policy", str(model)]
    assert run_cli(*argv, "--out", str(tmp_path / "local")) == 0
    capsys.readouterr()
    assert run_cli(*argv, "--ray", "--out", str(tmp_path / "ray")) == 0
    assert_same_outputs(tmp_path / "local", tmp_path / "ray")
    assert "residual_ppo" in (tmp_path / "ray" / "results.md").read_text()
    err = capsys.readouterr().err
    assert re.search(r"bench: Ray: [12] worker process(es)?, 1 policy loaded, ready in", err), err
    # The policy row keeps the local batch: one task; opsmc_do's 5 episodes are split.
    assert "bench: helix/residual_ppo: 5 episodes, 100 decisions of 1 s in 1 Ray task," in err
    assert "bench: helix/opsmc_do: 5 episodes, 10 decisions of 10 s in 5 Ray tasks" in err


def _copy_policy(src: str, dst: Path) -> Path:
    for ext in (".zip", ".json", ".vecnormalize.pkl"):
        shutil.copy(MODELS / f"{src}{ext}", dst / f"{src}{ext}")
    return dst / f"{src}.zip"


def test_policy_changed_after_loading_is_one_line_error(
    session: Any, monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The workers load the policy from its file; one that differs from the file the
    driver loaded (changed, or another on a cluster node) fails the task, one line."""
    pytest.importorskip("stable_baselines3")
    model = _copy_policy("residual_ppo", tmp_path)

    @contextmanager
    def swap_file(address: Optional[str] = None, workers: Optional[int] = None,
                  threads: int = 1) -> Iterator[Any]:
        shutil.copy(MODELS / "gains_ppo.zip", model)  # after the driver loaded it
        yield session

    monkeypatch.setattr(bench, "ray_session", swap_file)
    out = tmp_path / "out"
    assert run_cli("--suite", "paper", "--controllers", "", "--policy", str(model),
                   "--ray", "--out", str(out)) == 2
    err = capsys.readouterr().err.splitlines()
    msg = [line for line in err if line.startswith("uuv-gym bench: error:")]
    assert len(msg) == 1 and err[-1] == msg[0], err
    # The workers load the policy when they start, before the bench's tasks.
    assert re.search(r"error: Ray worker start-up [12]/2 failed: UserError: --policy ", msg[0])
    assert "a different file (SHA-256" in msg[0] and "same path" in msg[0]
    assert out.is_dir() and not any(out.iterdir())  # created up front, left empty


def test_run_checked_before_ray_starts(monkeypatch: pytest.MonkeyPatch,
                                       tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    """A run that cannot be set up fails in the driver, before Ray starts: here a policy
    whose metadata asks for 3-s decisions in a 100-s group."""
    pytest.importorskip("ray")
    pytest.importorskip("stable_baselines3")
    model = _copy_policy("residual_ppo", tmp_path)
    meta_path = model.with_suffix(".json")
    meta = json.loads(meta_path.read_text())
    meta["env_kwargs"]["decision_period"] = 3.0
    meta_path.write_text(json.dumps(meta))

    @contextmanager
    def must_not_start(*args: Any, **kwargs: Any) -> Iterator[Any]:
        raise AssertionError("Ray started")
        yield None  # pragma: no cover

    monkeypatch.setattr(bench, "ray_session", must_not_start)
    suite = tmp_path / "short.toml"
    suite.write_text(SHORT)
    assert run_cli("--suite", str(suite), "--controllers", "", "--policy", str(model),
                   "--ray") == 2
    err = capsys.readouterr().err
    assert err.startswith("uuv-gym bench: error: group 'helix', controller 'residual_ppo': "
                          "duration 100.0 s is not a whole multiple of the decision "
                          "period 3.0 s"), err


def test_policy_without_file(session: Any) -> None:
    with pytest.raises(ValueError, match="controller 'net': the Ray bench loads policies"):
        running.run_suite(suites.load_suite("paper"), [_net_spec()], session=session)
