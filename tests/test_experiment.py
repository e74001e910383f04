"""``uuv-gym experiment`` (issue 8, section 2): validation of experiment files, the tiny
experiment end to end on a local Ray instance, fault tolerance (a worker that dies is
retried, each run is stored once) and resuming without retraining."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest

from uuv_gym.commands.cli import main
from uuv_gym.commands.experiment import config as cfg
from uuv_gym.commands.experiment import run_experiment
from uuv_gym.commands.experiment.runs import FAULT_ENV, FAULT_MARKER, plan_runs
from uuv_gym.commands.report import UserError
from uuv_gym.simulate import METRIC_KEYS

ROOT = Path(__file__).resolve().parents[1]

_MISSING = [m for m in ("ray", "stable_baselines3", "rliable", "matplotlib")
            if importlib.util.find_spec(m) is None]
needs_ray = pytest.mark.skipif(
    bool(_MISSING), reason=f"needs {', '.join(_MISSING)} (the 'experiment' extra)"
)

SHORT_SUITE = """\
name = "short"
[[group]]
name = "helix"
episodes = 3
seed = 7
duration = 100
[group.env]
path = "helix"
"""

#: A small experiment: 2 seeds x 256 steps, 3 episodes of 100 s.
SMALL = """\
name = "small"
[train]
timesteps = 256
n_envs = 2
[[trainer]]
id = "sb3:ppo"
mode = "residual"
seeds = [0, 1]
[trainer.hyperparameters]
model = { n_steps = 128, batch_size = 64, n_epochs = 1 }
env = { max_episode_steps = 64 }
[evaluate]
suites = ["short.toml"]
[select]
suite = "short.toml"
seed_offset = 1000
"""


def _write(tmp: Path, text: str = SMALL) -> Path:
    (tmp / "short.toml").write_text(SHORT_SUITE)
    p = tmp / "exp.toml"
    p.write_text(text)
    return p


# -- configuration ------------------------------------------------------------------------


def test_builtin_experiments_equal_their_copies_in_baselines() -> None:
    for name in cfg.BUILTIN_EXPERIMENTS:
        copy = ROOT / "baselines" / "experiments" / f"{name}.toml"
        assert copy.read_text(encoding="utf-8") == cfg.builtin_text(name), name
    stems = {p.stem for p in (ROOT / "baselines" / "experiments").glob("*.toml")}
    assert stems >= set(cfg.BUILTIN_EXPERIMENTS)


def test_builtin_experiments_resolve() -> None:
    tiny = cfg.load_experiment("tiny")
    assert [(t.id, t.mode, t.seeds) for t in tiny.trainers] == [("sb3:ppo", "residual", (0, 1))]
    assert [s.name for s in tiny.evaluate.suites] == ["disturbance"]
    assert tiny.evaluate.suites[0].groups[0].episodes == 5
    assert tiny.select is not None and tiny.select.suite.groups[0].seed == 1000 + 100_000
    paper = cfg.load_experiment("paper-rl")
    assert {(t.id, t.mode) for t in paper.trainers} == {
        (i, m) for i in ("sbx:ppo", "sbx:sac", "sb3:ppo") for m in ("residual", "gains")
    }
    assert all(t.seeds == (0, 1, 2, 3, 4) for t in paper.trainers)
    assert [s.name for s in paper.evaluate.suites] == ["disturbance", "perturbation", "stress"]
    runs = plan_runs(paper)
    assert len(runs) == 30 and len({r.dirname for r in runs}) == 30


def test_run_hash_covers_the_configuration(tmp_path: Path) -> None:
    a = plan_runs(cfg.load_experiment(str(_write(tmp_path))))
    b = plan_runs(cfg.load_experiment(str(_write(tmp_path, SMALL.replace(
        "n_epochs = 1", "n_epochs = 2")))))
    assert [r.key for r in a] == ["sb3:ppo-residual-s0", "sb3:ppo-residual-s1"]
    assert a[0].hash != a[1].hash  # the seed
    assert [r.hash for r in a] != [r.hash for r in b]  # a hyperparameter
    assert [r.hash for r in a] == [r.hash for r in plan_runs(cfg.load_experiment(
        str(_write(tmp_path))))]  # the same configuration, the same hashes
    (tmp_path / "short.toml").write_text(SHORT_SUITE.replace("episodes = 3", "episodes = 4"))
    d = plan_runs(cfg.load_experiment(str(tmp_path / "exp.toml")))
    assert [r.hash for r in a] != [r.hash for r in d]  # the suite's content


BAD = [
    # (replace this, by that, the message contains all of these)
    ('name = "small"', 'name = "small"\ncolour = 1', ["unknown key 'colour'", "allowed:"]),
    # The core's name rule: a leading "-" would read as an option in a folder name.
    ('name = "small"', 'name = "-small"', ["name", "-small", "starting with a letter"]),
    ("timesteps = 256", "timesteps = 256\nthreds = 1",
     ["unknown key 'train.threds'", "threads"]),
    ("timesteps = 256", 'timesteps = "many"',
     ["train.timesteps", "'many'", "an integer from 1"]),
    ("timesteps = 256", "timesteps = true", ["train.timesteps", "True"]),
    ("timesteps = 256", "timesteps = 0", ["train.timesteps", "got 0"]),
    ('id = "sb3:ppo"', 'id = "sb3:a2c"',
     ["trainer[0].id", "'sb3:a2c'", "sb3:ppo, sb3:sac, sb3:td3, sbx:ppo, sbx:sac"]),
    ('mode = "residual"', 'mode = "direct"', ["trainer[0].mode", "'direct'", "residual, gains"]),
    ("seeds = [0, 1]", "seeds = [0, 1, 0]",
     ["trainer[0].seeds[2]", "duplicate of trainer[0].seeds[0]", "distinct"]),
    ("seeds = [0, 1]", "seeds = []", ["trainer[0].seeds", "non-empty"]),
    ("seeds = [0, 1]", "seeds = [-1]", ["trainer[0].seeds[0]", "-1"]),
    ("seeds = [0, 1]", 'seeds = [0, 1]\nextra = "x"',
     ["unknown key 'trainer[0].extra'", "hyperparameters"]),
    ("[trainer.hyperparameters]", "[trainer.hyperparameters]\nlr = 1",
     ["unknown key 'trainer[0].hyperparameters.lr'", "n_envs", "model"]),
    ('suites = ["short.toml"]', 'suites = ["nowhere"]',
     ["evaluate.suites[0]", "'nowhere'", "disturbance", ".toml"]),
    ('suites = ["short.toml"]', 'suites = ["missing.toml"]',
     ["evaluate.suites[0]", "'missing.toml'", "no such file"]),
    ('suites = ["short.toml"]', 'suites = ["short.toml", "short.toml"]',
     ["evaluate.suites[1]", "'short' is given twice"]),
    ('suites = ["short.toml"]', 'suites = ["short.toml"]\nepisodes = 0',
     ["evaluate.episodes", "got 0"]),
    ("seed_offset = 1000", "seed_offset = 1",
     ["select.seed_offset", "evaluation episodes", "allowed:"]),
    ('suite = "short.toml"\nseed_offset', 'suite = "paper-line"\nseed_offset',
     ["select.suite", "'paper-line'"]),
    ("[select]", "[selection]", ["unknown key 'selection'"]),
]


@pytest.mark.parametrize("old,new,parts", BAD, ids=[b[1].splitlines()[-1] for b in BAD])
def test_invalid_experiments_name_the_key(tmp_path: Path, old: str, new: str,
                                          parts: list[str]) -> None:
    assert old in SMALL
    p = _write(tmp_path, SMALL.replace(old, new, 1))
    with pytest.raises(UserError) as err:
        cfg.load_experiment(str(p))
    msg = str(err.value)
    assert msg.startswith(f"{p}: "), msg
    for part in parts:
        assert part in msg, (part, msg)


def test_second_table_of_the_same_trainer_and_mode_is_rejected(tmp_path: Path) -> None:
    block = SMALL[SMALL.index("[[trainer]]"): SMALL.index("[evaluate]")]
    p = _write(tmp_path, SMALL.replace("[evaluate]", block.replace("[0, 1]", "[2]")
                                       + "[evaluate]"))
    with pytest.raises(UserError, match=r"invalid trainer\[1\]: id 'sb3:ppo' with mode "
                                        r"'residual' is already trainer\[0\]"):
        cfg.load_experiment(str(p))


def test_missing_keys_and_bad_files(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="missing key 'evaluate'"):
        cfg.load_experiment(str(_write(tmp_path, SMALL[: SMALL.index("[evaluate]")])))
    (tmp_path / "broken.toml").write_text("name = ")
    with pytest.raises(UserError, match="broken.toml: invalid TOML"):
        cfg.load_experiment(str(tmp_path / "broken.toml"))
    with pytest.raises(UserError, match="does not exist"):
        cfg.load_experiment(str(tmp_path / "none.toml"))
    with pytest.raises(UserError, match="unknown experiment 'paper'; allowed: tiny, paper-rl"):
        cfg.load_experiment("paper")


def test_cli_user_error_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = _write(tmp_path, SMALL.replace('mode = "residual"', 'mode = "direct"'))
    assert main(["experiment", str(p), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("uuv-gym experiment: error: "), err
    assert "trainer[0].mode" in err[0]
    assert not (tmp_path / "out").exists()


# -- Ray ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def session() -> Iterator[Any]:
    from uuv_gym.commands.ray_engine import ray_session

    with ray_session(workers=2) as s:
        yield s


def _files(out: Path) -> dict[str, bytes]:
    names = ["leaderboard.json", "leaderboard.md", "leaderboard.csv", "runs.csv",
             "profile_disturbance_disturbance.png", "learning_curves.png",
             "best-models/sb3-ppo-residual.json"]
    return {n: (out / n).read_bytes() for n in names}


def _finite(x: Any) -> bool:
    return isinstance(x, float) and math.isfinite(x)


@needs_ray
def test_tiny_experiment_end_to_end(tmp_path: Path, session: Any,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "tiny"
    board = run_experiment("tiny", out, progress=False, session=session)
    keys = ["sb3:ppo-residual-s0", "sb3:ppo-residual-s1"]
    assert sorted(board["trained"]) == keys
    for name in ("leaderboard.md", "leaderboard.csv", "leaderboard.json", "runs.csv",
                 "profile_disturbance_disturbance.png", "learning_curves.png",
                 "best-models/sb3-ppo-residual.zip", "best-models/sb3-ppo-residual.json",
                 "best-models/sb3-ppo-residual.vecnormalize.pkl"):
        assert (out / name).is_file(), name
    data = json.loads((out / "leaderboard.json").read_text())
    assert [r["key"] for r in data["runs"]] == keys
    assert set(data["versions"]) >= {"uuv_gym", "stable_baselines3", "sbx", "torch", "jax",
                                      "ray", "rliable"}
    assert data["experiment"]["name"] == "tiny"
    for r in data["runs"]:
        eps = r["evaluation"]["disturbance"]["disturbance"]
        assert len(eps["seed"]) == 5 and all(_finite(v) for k in METRIC_KEYS for v in eps[k])
        assert r["wall_seconds"]["train"] > 0 and r["timesteps"] >= 2048
    (group,) = data["groups"]
    (row,) = group["rows"]
    assert row["seeds"] == [0, 1]
    for k in METRIC_KEYS:
        m = row["metrics"][k]
        assert all(_finite(m[s]) for s in ("iqm", "mean", "probability_of_improvement"))
        assert m["iqm_ci95"][0] <= m["iqm"] <= m["iqm_ci95"][1]
        assert 0.0 <= m["probability_of_improvement"] <= 1.0
    # One row per run (x group) in runs.csv and the Markdown's runs table.
    lines = (out / "runs.csv").read_text().splitlines()
    assert len(lines) == 1 + 2 and [ln.split(",")[0] for ln in lines[1:]] == keys
    md = (out / "leaderboard.md").read_text()
    assert sum(f"| `{k}` |" in md for k in keys) == 2
    assert len((out / "leaderboard.csv").read_text().splitlines()) == 1 + len(METRIC_KEYS)

    # The best model is the selected run's, and evaluating it again gives the numbers
    # stored in result.json bit for bit.
    best = data["best_models"]["sb3:ppo-residual"]
    chosen = next(r for r in data["runs"] if r["key"] == best["run"])
    assert chosen["selected"] and best["seed"] == chosen["seed"]
    from uuv_gym.commands.bench.running import policy_spec, run_suite
    from uuv_gym.policy import load_policy

    import torch

    policy = load_policy(out / "best-models" / "sb3-ppo-residual.zip")
    suite = cfg.load_experiment("tiny").evaluate.suites[0]
    # One torch thread, as in the run's Ray task (threads = 1): with more, torch may
    # round the actions differently, and the episodes drift apart.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        res = run_suite(suite, [policy_spec(policy)], num_threads=1)[0][0]
    finally:
        torch.set_num_threads(threads)
    stored = chosen["evaluation"]["disturbance"]["disturbance"]
    for j, k in enumerate(METRIC_KEYS):
        assert res.metrics[:, j].tolist() == stored[k], k

    # A rerun trains nothing (no Ray needed) and writes the same bytes.
    before = _files(out)
    mtimes = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("*") if p.is_file()}
    capsys.readouterr()
    assert main(["experiment", "tiny", "--out", str(out), "--no-progress"]) == 0
    assert "2 runs, 2 finished, 0 to train" in capsys.readouterr().err
    assert _files(out) == before
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes

    # leaderboard.json is compact: one line.
    assert (out / "leaderboard.json").read_text().count("\n") == 1
    _check_shipping(out, tmp_path / "shipped")


def _load_ship_models() -> Any:
    """``baselines/ship_models.py`` as a module (baselines/ is not a package)."""
    spec = importlib.util.spec_from_file_location("_ship_models",
                                                  ROOT / "baselines" / "ship_models.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _check_shipping(experiment: Path, dest: Path) -> None:
    """``baselines/ship_models.py`` on an experiment's folder: the per-episode data goes
    compressed, and a shipped model is not copied into best-models/ again."""
    import lzma

    ship = _load_ship_models()
    results, models = dest / "results", dest / "models"
    models.mkdir(parents=True)
    ship.ship(experiment, results, models)
    name = json.loads((experiment / "leaderboard.json").read_text())["experiment"]["name"]
    shipped = results / name
    assert not (shipped / "leaderboard.json").exists()
    assert json.loads(lzma.decompress((shipped / "leaderboard.json.xz").read_bytes())) == \
        json.loads((experiment / "leaderboard.json").read_text())
    # tiny has one (trainer, mode): sb3:ppo residual, shipped as residual_ppo.
    assert (models / "residual_ppo.zip").read_bytes() == \
        (experiment / "best-models" / "sb3-ppo-residual.zip").read_bytes()
    assert sorted(p.name for p in (shipped / "best-models").iterdir()) == ["README.md"]
    md = (shipped / "leaderboard.md").read_text()
    assert "best-models/sb3-ppo-residual.zip" not in md
    assert "../../models/residual_ppo.zip" in md
    assert (shipped / "../../models/residual_ppo.zip").resolve().is_file()


@needs_ray
def test_worker_crash_is_retried_and_a_rerun_resumes(
    tmp_path: Path, session: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    exp = _write(tmp_path)
    out = tmp_path / "out"
    monkeypatch.setenv(FAULT_ENV, "sb3:ppo-residual-s1")
    board = run_experiment(str(exp), out, progress=False, session=session)
    runs = plan_runs(cfg.load_experiment(str(exp)))
    keys = [r.key for r in runs]
    # The first attempt of s1 ended its worker with os._exit(1) after training; Ray's
    # retry finished it: every run once, in order.
    assert (out / "runs" / runs[1].dirname / FAULT_MARKER).is_file()
    assert not (out / "runs" / runs[0].dirname / FAULT_MARKER).exists()
    assert sorted(board["trained"]) == sorted(keys)
    data = json.loads((out / "leaderboard.json").read_text())
    assert [r["key"] for r in data["runs"]] == keys
    assert len((out / "runs.csv").read_text().splitlines()) == 1 + len(keys)
    assert sorted(p.name for p in (out / "runs").iterdir()) == sorted(r.dirname for r in runs)
    for r in runs:
        assert json.loads((out / "runs" / r.dirname / "result.json").read_text())["hash"] \
            == r.hash

    # A rerun resumes: without s0's result only s0 is trained again; s1's files stay.
    monkeypatch.delenv(FAULT_ENV)
    s1 = out / "runs" / runs[1].dirname
    s1_times = {p.name: p.stat().st_mtime_ns for p in s1.iterdir()}
    (out / "runs" / runs[0].dirname / "result.json").unlink()
    board = run_experiment(str(exp), out, progress=False, session=session)
    assert board["trained"] == [keys[0]]
    assert {p.name: p.stat().st_mtime_ns for p in s1.iterdir()} == s1_times
    assert [r["key"] for r in json.loads((out / "leaderboard.json").read_text())["runs"]] \
        == keys
    # And when everything is done, nothing is trained.
    assert run_experiment(str(exp), out, progress=False, session=session)["trained"] == []


@needs_ray
def test_without_ray_the_error_says_how_to_install_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(UserError, match=r"pip install 'uuv-gym\[ray\]'"):
        run_experiment(str(_write(tmp_path)), tmp_path / "out", progress=False)
    assert not list((tmp_path / "out").glob("leaderboard*"))


def test_stored_numbers_are_plain_lists() -> None:
    # The per-episode records are JSON lists of floats (no NumPy scalars).
    from uuv_gym.commands.experiment.runs import evaluate_baseline

    suite = cfg.load_experiment("tiny").evaluate.suites[0].with_overrides(episodes=2)
    rec = evaluate_baseline(suite, num_threads=1)["disturbance"]
    assert all(type(v) is float for v in rec["iae_ye"]) and len(rec["iae_ye"]) == 2
    assert np.isfinite(rec["iae_ye"]).all()


@pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None,
                    reason="needs stable-baselines3")
@pytest.mark.parametrize("old,new,parts", [
    ("n_epochs = 1", "n_epochs = 1, n_epoch = 2",
     ["trainer[0].hyperparameters", "'n_epoch'", "allowed:", "n_epochs"]),
    ("n_epochs = 1", "n_epochs = 1, policy_kwargs = { net = [8] }",
     ["trainer[0].hyperparameters", "'net'", "net_arch"]),
    ("max_episode_steps = 64", "max_episode_step = 64",
     ["unknown key 'trainer[0].hyperparameters.env.max_episode_step'", "max_episode_steps"]),
    ("model = { n_steps = 128, batch_size = 64, n_epochs = 1 }", "model = 5",
     ["trainer[0].hyperparameters", "5", "a mapping"]),
])
def test_hyperparameters_are_checked_before_anything_runs(
    tmp_path: Path, old: str, new: str, parts: list[str]
) -> None:
    p = _write(tmp_path, SMALL.replace(old, new, 1))
    with pytest.raises(UserError) as err:
        cfg.load_experiment(str(p))
    for part in parts:
        assert part in str(err.value), (part, str(err.value))


@needs_ray
def test_ctrl_c_leaves_no_result_and_no_leaderboard(tmp_path: Path) -> None:
    import os
    import signal
    import subprocess

    exp = _write(tmp_path, SMALL.replace("timesteps = 256", "timesteps = 100000"))
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in [str(ROOT), os.environ.get("PYTHONPATH", "")] if p))
    p = subprocess.Popen(
        [sys.executable, "-m", "uuv_gym", "experiment", str(exp), "--out", str(out),
         "--workers", "1", "--no-progress"],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env,
    )
    assert p.stderr is not None
    seen = []
    for line in p.stderr:  # wait until the runs are submitted
        seen.append(line)
        if "Ray local instance" in line:
            break
    import time

    time.sleep(3.0)
    p.send_signal(signal.SIGINT)
    rest = p.stderr.read()
    assert p.wait(timeout=120) == 130, "".join(seen) + rest
    assert "uuv-gym experiment: interrupted" in rest
    assert "Traceback" not in rest
    assert not list(out.rglob("result.json"))
    assert not list(out.glob("leaderboard*")) and not list(out.glob(".uuv-gym-staging*"))


@needs_ray
def test_a_failed_run_does_not_stop_the_others(tmp_path: Path, session: Any,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    exp = _write(tmp_path)
    out = tmp_path / "out"
    runs = plan_runs(cfg.load_experiment(str(exp)))
    # Seed 1's run fails inside the trainer (a seed beyond the trainer's range, passed
    # past the validation by tampering with the planned configuration).
    real = plan_runs

    def tampered(e: Any) -> list[Any]:
        rs = real(e)
        rs[1].config["seed"] = 2**40
        return rs

    monkeypatch.setattr("uuv_gym.commands.experiment.plan_runs", tampered)
    with pytest.raises(UserError) as err:
        run_experiment(str(exp), out, progress=False, session=session)
    msg = str(err.value)
    assert "1 of 2 run(s) failed" in msg and "sb3:ppo-residual-s1: ValueError" in msg
    assert "rerun to retry" in msg
    assert (out / "runs" / runs[0].dirname / "result.json").is_file()
    assert not (out / "runs" / runs[1].dirname).exists()
    assert not (out / "leaderboard.json").exists()
