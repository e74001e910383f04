"""``uuv-gym bench`` (uuv_gym.commands.bench) and saved policies (uuv_gym.policy): suites load and
validate, ``--policy zero`` equals opsmc_do, runs are reproducible byte for byte, a tiny
suite runs end to end, and a trained model loads and evaluates. No timing is asserted."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from uuv_gym import METRIC_KEYS, _core, simulate
from uuv_gym.commands.bench import report as bench_report
from uuv_gym.commands.bench import statistics, suites
from uuv_gym.commands.cli import main

TINY = """\
name = "tiny"
description = "two 100-s episodes per group"

[[group]]
name = "g0"
episodes = 2
seed = 5
duration = 100

[group.env]
path = ["helix", "sinusoid"]
disturbance = ["gauss-markov", "steps"]
disturbance_scale = [0.5, 1.5]
perturbation = 0.1

[[group]]
name = "limited"
episodes = 2
seed = 5
duration = 100

[group.env]
path = "polyline"
disturbance = "steps"
tau_limits = [4e3, 4e3, 4e3]
"""

EXAMPLE = Path(__file__).resolve().parents[1] / "baselines" / "suites" / "example.toml"


@pytest.fixture()
def tiny(tmp_path: Path) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return p


def run_cli(*argv: str) -> int:
    return main(["bench", *argv, "--no-progress", "--quiet"])


def load(out: Path) -> dict[str, Any]:
    with open(out / "results.json", encoding="utf-8") as f:
        data: dict[str, Any] = json.load(f)
    return data


def run_by_label(group: dict[str, Any], label: str) -> dict[str, Any]:
    for r in group["runs"]:
        if r["controller"] == label:
            return dict(r)
    raise KeyError(label)


# -- suites ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(suites.BUILTIN_SUITES))
def test_builtin_suites_validate(name: str) -> None:
    s = suites.load_suite(name)
    assert s.name == name and s.description and s.groups
    assert s.source == "built-in"
    for g in s.groups:
        assert g.episodes >= 1 and g.duration == 3000.0
        assert set(g.env) <= set(suites.SCENARIO_KEYS)
    assert s.to_dict()["group"] == suites.BUILTIN_SUITES[name]["group"]


def test_builtin_suite_definitions() -> None:
    paper = suites.load_suite("paper")
    assert [g.env["scenario"] for g in paper.groups] == ["paper-line", "paper-curve"]
    assert all(g.paper and g.episodes == 1 for g in paper.groups)
    (d,) = suites.load_suite("disturbance").groups
    assert d.episodes >= 100 and d.env["disturbance_scale"] == [0.5, 1.5]
    assert d.env["disturbance"] == ["fourier", "gauss-markov", "steps"]
    pert = suites.load_suite("perturbation").groups
    assert [g.env["perturbation"] for g in pert] == [0.2, 0.4]
    assert all(g.env["disturbance"] == "paper" for g in pert)
    (st,) = suites.load_suite("stress").groups
    assert st.env["disturbance_scale"] == [2.0, 2.0] and st.env["perturbation"] == 0.3
    assert st.env["tau_limits"] is not None


def test_list(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--list"]) == 0
    out = capsys.readouterr().out
    for name in suites.BUILTIN_SUITES:
        assert f"{name}:" in out
    assert "|y_e| <= 10 m" in out


def test_scenario_defaults_match_the_core() -> None:
    """An empty env and SCENARIO_DEFAULTS draw the same episodes."""
    cfg = {"decision_period": 10.0, "max_episode_steps": 3}
    a = _core.BatchCore("residual", 4, dict(cfg), 11)
    b = _core.BatchCore("residual", 4, {**cfg, **suites.SCENARIO_DEFAULTS}, 11)
    mask = np.zeros(4, dtype=np.bool_)
    assert np.array_equal(a.reset(mask=mask), b.reset(mask=mask))
    zeros = np.zeros((4, 3), dtype=np.float32)
    for _ in range(3):
        ra, rb = a.step(zeros), b.step(zeros)
        assert np.array_equal(ra[0], rb[0])
        assert np.array_equal(ra[4]["metrics"], rb[4]["metrics"])


def test_toml_suite_loads(tiny: Path) -> None:
    s = suites.load_suite(str(tiny))
    assert s.name == "tiny" and s.source == str(tiny)
    assert [g.name for g in s.groups] == ["g0", "limited"]
    g0 = s.groups[0]
    assert (g0.episodes, g0.seed, g0.duration) == (2, 5, 100.0)
    assert g0.seeds == [5, 6]
    assert g0.env["path"] == ["helix", "sinusoid"]
    resolved = g0.resolved_env()
    assert set(resolved) == set(suites.SCENARIO_KEYS)
    assert resolved["max_cross_offset"] == 50.0 and resolved["perturbation"] == 0.1
    o = s.with_overrides(episodes=3, seed_offset=10)
    assert [g.seeds for g in o.groups] == [[15, 16, 17]] * 2


def test_example_toml_loads() -> None:
    s = suites.load_suite(str(EXAMPLE))
    assert s.name == "example" and len(s.groups) == 2


BAD_TOML = [
    # (replace this, with this, error pattern): the core's suite parser's messages,
    # "invalid <field path>: got <value>; allowed: <what>".
    ('seed = 5\nduration = 100\n\n[group.env]\npath = "polyline"',
     'seed = 5\nduration = 100\nepisods = 3\n\n[group.env]\npath = "polyline"',
     r'invalid group\[1\]\.episods: got unknown name "episods"; allowed: name, episodes'),
    ("episodes = 2\nseed = 5\nduration = 100\n\n[group.env]\npath = [",
     'episodes = "two"\nseed = 5\nduration = 100\n\n[group.env]\npath = [',
     r'invalid group\[0\]\.episodes: got "two"; allowed: an integer from 1 to 1000000$'),
    ("episodes = 2\nseed = 5\nduration = 100\n\n[group.env]\npath = [",
     "episodes = 0\nseed = 5\nduration = 100\n\n[group.env]\npath = [",
     r"invalid group\[0\]\.episodes: got 0; allowed: an integer from 1 to 1000000"),
    ("duration = 100\n\n[group.env]\npath = [",
     "duration = 25\n\n[group.env]\npath = [",
     r"invalid group\[0\]\.duration: got 25; allowed: a whole multiple of 10 s"),
    ("seed = 5\nduration = 100\n\n[group.env]\npath = [",
     "seed = -1\nduration = 100\n\n[group.env]\npath = [",
     r"invalid group\[0\]\.seed: got -1; allowed: an integer from 0 to"),
    ("perturbation = 0.1", 'perturbation = 0.1\nbaseline = "smc"',
     r'invalid group\[0\]\.env\.baseline: got unknown name "baseline"; allowed: scenario,'),
    ("perturbation = 0.1", "perturbation = 0.1\nwind = 3",
     r'invalid group\[0\]\.env\.wind: got unknown name "wind"; allowed: scenario,'),
    ('disturbance = "steps"', 'disturbance = "wind"',
     r'invalid group\[1\]\.env\.disturbance: got "wind"; allowed: .*"steps"'),
    ("disturbance_scale = [0.5, 1.5]", "disturbance_scale = [1.5, 0.5]",
     r"invalid group\[0\]\.env\.disturbance_scale: got \[1\.5, 0\.5\]; allowed: "
     r"\[low, high\] with low <= high"),
    ("perturbation = 0.1", "perturbation = 1.5",
     r"invalid group\[0\]\.env\.perturbation: got 1\.5; allowed: a finite number in "
     r"\[0, 0\.9\]"),
    ("tau_limits = [4e3, 4e3, 4e3]", "tau_limits = [4e3, 4e3]",
     r"invalid group\[1\]\.env\.tau_limits: got \[4000, 4000\]; allowed: 3 numbers"),
    ('name = "limited"', 'name = "g0"',
     r'invalid group\[1\]\.name: got "g0"; allowed: a name no other group has'),
    ('name = "tiny"', 'nmae = "tiny"',
     r'invalid nmae: got unknown name "nmae"; allowed: name, description, group'),
    ('name = "tiny"', 'name = "tiny suite"',
     r'invalid name: got "tiny suite"; allowed: 1 to 64 letters, digits'),
    ("[group", "[grupo",  # every [[group]] and [group.env]
     r'invalid grupo: got unknown name "grupo"; allowed: name, description, group'),
    ('path = "polyline"', 'path = "polyline"\nscenario = "paper-line"',
     r"invalid group\[1\]\.duration: got 100; allowed: 3000 \(the paper scenarios always "
     r"run 3000 s\)"),
    ('path = ["helix", "sinusoid"]', 'path = ["helix", sinusoid]', r"invalid TOML"),
]


@pytest.mark.parametrize("old,new,pattern", BAD_TOML)
def test_bad_toml_names_the_field(tmp_path: Path, old: str, new: str, pattern: str) -> None:
    assert old in TINY, old
    p = tmp_path / "bad.toml"
    p.write_text(TINY.replace(old, new, -1 if old == "[group" else 1))
    with pytest.raises(ValueError, match=pattern) as exc:
        suites.load_suite(str(p))
    assert str(exc.value).startswith(str(p)), str(exc.value)


def test_bad_suite_arguments(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ValueError, match="unknown suite 'nope'"):
        suites.load_suite("nope")
    with pytest.raises(FileNotFoundError):
        suites.load_suite(str(tmp_path / "missing.toml"))
    with pytest.raises(ValueError, match=r"group\[0\]"):
        suites.load_suite("paper").with_overrides(seed_offset=-1)
    assert run_cli("--suite", "nope") == 2
    assert run_cli("--suite", "paper", "--controllers", "smc,pid") == 2
    assert run_cli("--suite", "paper", "--policy", str(tmp_path / "none.zip")) == 2
    assert run_cli("--suite", "paper", "--controllers", "") == 2
    err = capsys.readouterr().err
    assert "unknown suite" in err and "'pid'" in err and "none.zip" in err
    assert "nothing to run" in err


def test_bootstrap_summary() -> None:
    x = np.column_stack([np.arange(1.0, 11.0), np.full(10, 3.0)])
    a = statistics.bootstrap_summary(x)
    assert a == statistics.bootstrap_summary(x)  # fixed seed
    assert a[0]["mean"] == 5.5 and a[0]["median"] == 5.5
    lo, hi = a[0]["ci95"]
    assert 2.0 < lo < 5.5 < hi < 9.0
    assert a[1] == {"mean": 3.0, "median": 3.0, "ci95": [3.0, 3.0], "non_finite": 0}
    # The core hands back finite metrics only (SPEC revision 2): anything else is a bug.
    x[0, 1] = np.inf
    with pytest.raises(ValueError, match="non-finite"):
        statistics.bootstrap_summary(x)


# -- runs --------------------------------------------------------------------------------

_SAMPLING = {"samples", "saturated_samples"}  # depend on the decision period


def test_policy_zero_equals_opsmc_do(tiny: Path, tmp_path: Path) -> None:
    for suite, out in ((str(tiny), tmp_path / "tiny"), ("paper", tmp_path / "paper")):
        assert run_cli("--suite", suite, "--controllers", "opsmc_do", "--policy", "zero",
                       "--out", str(out), "--no-plots") == 0
        report = load(out)
        for g in report["groups"]:
            ref, zero = run_by_label(g, "opsmc_do"), run_by_label(g, "zero")
            assert zero["config"]["decision_period"] == 1.0
            assert ref["config"]["decision_period"] == 10.0
            # Equality holds because no episode left the termination bounds.
            assert not any(ref["episodes"]["out_of_bounds"])
            for k, v in ref["episodes"].items():
                if k not in _SAMPLING:
                    assert zero["episodes"][k] == v, (g["name"], k)
            s_ref, s_zero = dict(ref["summary"]), dict(zero["summary"])
            s_ref.pop("saturation_rate")
            s_zero.pop("saturation_rate")
            for k in METRIC_KEYS:
                assert s_zero["metrics"][k]["change_vs_opsmc_do_pct"] == 0.0
            assert s_zero == s_ref
    # The paper suite's rows are the paper runs of simulate(), bitwise.
    report = load(tmp_path / "paper")
    for g in report["groups"]:
        sim = simulate(g["name"], "opsmc_do")
        ep = run_by_label(g, "zero")["episodes"]
        assert [ep[k][0] for k in METRIC_KEYS] == [sim.metrics[k] for k in METRIC_KEYS]


def test_paper_suite_reports_divergence(tmp_path: Path) -> None:
    out = tmp_path / "paper"
    assert run_cli("--suite", "paper", "--controllers", "smc,opsmc_do", "--out", str(out),
                   "--no-plots") == 0
    report = load(out)
    for g in report["groups"]:
        for label in ("smc", "opsmc_do"):
            sim = simulate(g["name"], label)
            r = run_by_label(g, label)
            ep, sm = r["episodes"], r["summary"]
            assert [ep[k][0] for k in METRIC_KEYS] == [sim.metrics[k] for k in METRIC_KEYS]
            assert ep["diverged"] == [sim.diverged]
            assert ep["out_of_bounds"] == [False]  # the paper groups have no bounds
            assert ep["success"] == [not sim.diverged]
            if sim.diverged:  # smc leaves the validity envelope at t = 190 s
                assert ep["t_end"][0] == pytest.approx(sim.t_end)
                assert sm["divergence_rate"] == 1.0
                assert sm["not_diverged"] == {"episodes": 0, "metrics": None}
            else:
                assert ep["t_end"][0] == pytest.approx(3000.0)
                nd = sm["not_diverged"]["metrics"]
                for k in METRIC_KEYS:
                    m = dict(sm["metrics"][k])
                    m.pop("change_vs_opsmc_do_pct")
                    assert nd[k] == m
    md = (out / "results.md").read_text()
    assert md.count("over the episodes that did not diverge") == 2


def test_identical_json(tiny: Path, tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    args = ("--suite", str(tiny), "--episodes", "3", "--seed", "2", "--no-plots")
    assert run_cli(*args, "--out", str(a), "--threads", "1") == 0
    assert run_cli(*args, "--out", str(b), "--threads", "2") == 0
    assert (a / "results.json").read_bytes() == (b / "results.json").read_bytes()
    assert (a / "results.csv").read_bytes() == (b / "results.csv").read_bytes()
    assert (a / "results.md").read_bytes() == (b / "results.md").read_bytes()
    report = load(a)
    assert [g["seed"] for g in report["groups"]] == [7, 7]
    assert report["groups"][0]["runs"][0]["episodes"]["seed"] == [7, 8, 9]
    assert report["args"]["seed"] == 2 and report["args"]["episodes"] == 3


def test_tiny_suite_end_to_end(tiny: Path, tmp_path: Path,
                               capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main(["bench", "--suite", str(tiny), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "# uuv-gym bench: suite `tiny`" in captured.out  # results.md on stdout
    try:
        import tqdm  # noqa: F401
    except ImportError:
        pass
    else:
        assert "100%" in captured.err  # the progress bar
    for name in ("results.json", "results.csv", "results.md", "box_g0.png",
                 "box_limited.png"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "box_g0.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = load(out)
    assert report["format"] == bench_report.FORMAT
    assert set(report["versions"]) >= {"uuv_gym", "numpy", "gymnasium", "python"}
    assert "stable_baselines3" not in report["versions"]
    assert report["suite"]["name"] == "tiny" and len(report["suite"]["group"]) == 2
    assert report["command"].startswith("uuv-gym bench --suite ")
    for g in report["groups"]:
        assert [r["controller"] for r in g["runs"]] == ["smc", "smc_do", "opsmc_do"]
        assert set(g["env"]) == set(suites.SCENARIO_KEYS)
        for r in g["runs"]:
            ep, sm = r["episodes"], r["summary"]
            assert ep["seed"] == [5, 6]
            assert all(len(ep[k]) == 2 for k in METRIC_KEYS)
            assert all(v is not None and v >= 0 for k in METRIC_KEYS for v in ep[k])
            assert r["config"]["max_episode_steps"] == 10
            assert r["config"]["baseline"] == r["controller"]
            for k in METRIC_KEYS:
                m = sm["metrics"][k]
                assert m["mean"] == pytest.approx(np.mean(ep[k]))
                assert m["ci95"][0] <= m["mean"] <= m["ci95"][1]
            assert sm["success_rate"] == np.mean(ep["success"])
            assert sm["divergence_rate"] == np.mean(ep["diverged"])
            for i in range(2):
                if ep["success"][i]:
                    assert abs(ep["final_ye"][i]) <= suites.SUCCESS_MAX_CROSS_TRACK
                    assert abs(ep["final_ze"][i]) <= suites.SUCCESS_MAX_DEPTH_ERROR
                    assert ep["t_end"][i] == pytest.approx(100.0)
    # Saturation is reported only with actuator limits; 4e3 N binds in 100 s.
    g0, lim = report["groups"]
    assert all(r["summary"]["saturation_rate"] is None for r in g0["runs"])
    assert run_by_label(lim, "opsmc_do")["summary"]["saturation_rate"] > 0
    with open(out / "results.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 3 * len(METRIC_KEYS)
    assert tuple(rows[0]) == bench_report.CSV_COLUMNS
    row = rows[0]
    assert (row["group"], row["controller"], row["metric"]) == ("g0", "smc", "iae_xe")
    assert math.isclose(float(row["mean"]), g0["runs"][0]["summary"]["metrics"]["iae_xe"]
                        ["mean"])
    md = (out / "results.md").read_text()
    assert "## g0" in md and "## limited" in md and "saturated" in md


# -- trained policies --------------------------------------------------------------------


def _train_tiny_ppo(env_kwargs: dict[str, Any], logdir: Path) -> tuple[Any, Any]:
    """PPO for 128 steps on the native SB3 VecEnv (or gym.make as a fallback); SB3's
    logger writes into ``logdir`` (by default it would create a folder in the system's
    temporary directory)."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)
    try:
        from uuv_gym.sb3 import make_vec_env
    except ImportError:  # pragma: no cover - the native VecEnv is part of the package
        import gymnasium as gym

        import uuv_gym  # noqa: F401

        venv: Any = DummyVecEnv(
            [lambda: gym.make("uuv_gym/TrackResidual-v0", **env_kwargs)] * 2
        )
        venv.seed(0)
    else:
        venv = make_vec_env("uuv_gym/TrackResidual-v0", n_envs=2, seed=0, **env_kwargs)
    vn = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0)
    model = PPO("MlpPolicy", vn, n_steps=64, batch_size=64, n_epochs=1, seed=0,
                device="cpu", policy_kwargs={"net_arch": [16, 16]}, verbose=0)
    model.set_logger(configure(str(logdir), ["csv"]))
    model.learn(total_timesteps=128)
    return model, vn


def test_trained_model_loads_and_evaluates(tiny: Path, tmp_path: Path) -> None:
    from uuv_gym.policy import load_policy, save_policy

    env_kwargs = {"max_episode_steps": 20, "perturbation": 0.05, "residual_scale": 500.0}
    model, vn = _train_tiny_ppo(env_kwargs, tmp_path / "sb3-log")
    path = save_policy(model, vn, tmp_path / "models" / "tiny_ppo.zip",
                       env_id="uuv_gym/TrackResidual-v0", env_kwargs=env_kwargs,
                       algo="ppo", timesteps=128, seed=0)
    assert path == tmp_path / "models" / "tiny_ppo.zip" and path.is_file()
    meta = json.loads((tmp_path / "models" / "tiny_ppo.json").read_text())
    assert meta == {"backend": "sb3", "trainer": "sb3:ppo",
                    "algo": "ppo", "env_id": "uuv_gym/TrackResidual-v0", "mode": "residual",
                    "env_kwargs": env_kwargs, "vecnormalize": "tiny_ppo.vecnormalize.pkl",
                    "timesteps": 128, "seed": 0}
    assert (tmp_path / "models" / "tiny_ppo.vecnormalize.pkl").is_file()

    pol = load_policy(path)
    assert pol.name == "tiny_ppo" and pol.mode == "residual"
    assert (pol.obs_dim, pol.act_dim) == (28, 3)
    assert load_policy(tmp_path / "models" / "tiny_ppo").name == "tiny_ppo"
    # Normalisation and actions as VecNormalize + predict give them.
    core = _core.BatchCore("residual", 5, {}, 3)
    obs = core.reset(mask=np.zeros(5, dtype=np.bool_))
    assert pol.normalizer is not None
    norm = vn.normalize_obs(obs)
    assert np.array_equal(pol.normalizer(obs), norm)
    expected, _ = model.predict(norm, deterministic=True)
    got = pol.act(obs)
    assert got.dtype == np.float32 and got.shape == (5, 3)
    assert np.array_equal(got, expected.astype(np.float32))
    with pytest.raises(ValueError, match="observations have shape"):
        pol.act(obs[:, :10])

    # Without statistics.
    raw = save_policy(model, None, tmp_path / "models" / "raw", "uuv_gym/TrackResidual-v0",
                      env_kwargs, "ppo", 128, 0)
    pol_raw = load_policy(raw)
    assert pol_raw.normalizer is None
    assert np.array_equal(pol_raw.act(obs), model.predict(obs, deterministic=True)[0])

    # Evaluated by bench: the group's scenario distribution, the policy's own settings.
    out = tmp_path / "bench"
    assert run_cli("--suite", str(tiny), "--controllers", "opsmc_do", "--policy", str(path),
                   "--policy", "zero", "--out", str(out)) == 0
    report = load(out)
    assert "stable_baselines3" in report["versions"] and "torch" in report["versions"]
    assert report["args"]["policy"] == [str(path), "zero"]
    for g in report["groups"]:
        assert [r["controller"] for r in g["runs"]] == ["opsmc_do", "tiny_ppo", "zero"]
        r = run_by_label(g, "tiny_ppo")
        assert r["mode"] == "residual" and r["spec"]["kind"] == "policy"
        assert r["spec"]["algo"] == "ppo" and len(r["spec"]["sha256"]) == 64
        cfg = r["config"]
        assert cfg["residual_scale"] == 500.0 and cfg["max_episode_steps"] == 100
        assert cfg.get("perturbation", suites.SCENARIO_DEFAULTS["perturbation"]) == (
            g["env"]["perturbation"]
        )
        assert r["decisions"] >= 1
        for k in METRIC_KEYS:
            assert all(v is not None and math.isfinite(v) for v in r["episodes"][k])
    assert (out / "box_g0.png").is_file()


def test_policy_metadata_errors(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    from uuv_gym.policy import PolicyMetadata, load_policy

    (tmp_path / "m.zip").write_bytes(b"")
    (tmp_path / "m.json").write_text(json.dumps(
        {"algo": "dqn", "env_id": "uuv_gym/TrackResidual-v0", "env_kwargs": {}}))
    with pytest.raises(ValueError, match="invalid algo"):
        load_policy(tmp_path / "m.zip")
    with pytest.raises(ValueError, match="mode"):
        PolicyMetadata.from_dict({"algo": "ppo", "env_id": "uuv_gym/TrackGains-v0",
                                  "mode": "residual", "env_kwargs": {}}, "x")
    with pytest.raises(ValueError, match="unknown field 'extra'"):
        PolicyMetadata.from_dict({"algo": "ppo", "env_id": "uuv_gym/TrackGains-v0",
                                  "env_kwargs": {}, "extra": 1}, "x")
    with pytest.raises(FileNotFoundError, match="missing"):
        load_policy(tmp_path / "other.zip")
