"""The recipes of docs/integrations.md: RL Zoo, RLlib, CleanRL-style loops, SBX and
Gymnasium's RecordVideo, each run for real on a tiny budget.

Recipes whose tool is missing are skipped. The page's snippets and RL Zoo commands are
read from it and run as they stand. The slow ones (the rl_zoo3 train/enjoy/record-video
round trip in fresh interpreters, the SBX snippet, RLlib with the plain id) carry the
``heavy`` marker and run with ``pytest -m heavy``.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import subprocess
import sys
import textwrap
from pathlib import Path
from types import ModuleType
from typing import Any, Iterator

import gymnasium as gym
import numpy as np
import pytest

import uuv_gym  # noqa: F401  (registers the ids in this process)

ROOT = Path(__file__).resolve().parents[1]
BASELINES = ROOT / "baselines"
ZOO = BASELINES / "zoo"


def _load_script(name: str) -> ModuleType:
    """Imports ``baselines/<name>.py`` as a module."""
    spec = importlib.util.spec_from_file_location(f"_eco_{name}", BASELINES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def _fresh_python(code: str, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    """Runs ``code`` in a fresh interpreter (no ``uuv_gym`` imported) from ``ROOT``."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)}
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code), *args], cwd=ROOT, env=env,
        capture_output=True, text=True, timeout=timeout, check=False,
    )


# -- the module-prefixed id ----------------------------------------------------------


def test_module_prefixed_id_in_a_fresh_interpreter() -> None:
    """A process that never imported uuv_gym needs the ``uuv_gym:`` prefix (what Ray
    workers and rl_zoo3 subprocesses are); the plain id fails there."""
    res = _fresh_python(
        """
        import gymnasium as gym
        try:
            gym.make("uuv_gym/TrackResidual-v0")
        except gym.error.NamespaceNotFound as exc:
            print("plain:", type(exc).__name__)
        v = gym.make_vec("uuv_gym:uuv_gym/TrackResidual-v0", num_envs=3,
                         vectorization_mode="vector_entry_point")
        e = gym.make("uuv_gym:uuv_gym/TrackGains-v0")
        print("prefixed:", type(v).__name__, v.num_envs, type(e.unwrapped).__name__)
        try:
            gym.spec("uuv_gym:uuv_gym/TrackResidual-v0")
        except gym.error.NamespaceNotFound:
            print("spec: no prefix")
        """
    )
    assert res.returncode == 0, res.stderr
    assert "plain: NamespaceNotFound" in res.stdout
    assert "prefixed: TrackResidualVectorEnv 3 TrackGainsEnv" in res.stdout
    # gym.spec does not import the module (docs/integrations.md says so for rl_zoo3).
    assert "spec: no prefix" in res.stdout


# -- RLlib -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ray_local() -> Iterator[Any]:
    pytest.importorskip("ray.rllib")
    from uuv_gym.commands.ray_engine import ray_session

    with ray_session(workers=2) as session:
        yield session


def test_rllib_one_iteration(ray_local: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                             monkeypatch: pytest.MonkeyPatch) -> None:
    """baselines/train_rllib.py: one PPO iteration on a local Ray instance, sampled by a
    remote EnvRunner on the native vector env; the checkpoint's policy acts."""
    from ray import cloudpickle
    from ray.tune.trainable import trainable

    # The algorithm (a Tune Trainable built in this process) makes its log folder in
    # ~/ray_results unless told otherwise: into tmp_path instead.
    monkeypatch.setattr(trainable, "DEFAULT_STORAGE_PATH", str(tmp_path / "ray_results"))

    train_rllib = _load_script("train_rllib")
    # Ray ships the script's functions to the workers by value, as for a script run as
    # __main__ (the workers cannot import a module loaded from a file path).
    cloudpickle.register_pickle_by_value(train_rllib)
    args = train_rllib.parser().parse_args([
        "--iterations", "1", "--num-env-runners", "1", "--envs-per-runner", "4",
        "--train-batch", "256", "--minibatch", "128", "--epochs", "1",
        "--out", str(tmp_path / "rllib"),
    ])
    rows = train_rllib.train(args)
    out = capsys.readouterr().out
    assert "env runners: 1 x uuv_gym.vector.TrackResidualVectorEnv(num_envs=4)" in out
    assert len(rows) == 1 and rows[0].iteration == 1
    assert rows[0].env_steps == 256 and rows[0].env_steps_total == 256
    assert rows[0].steps_per_second > 0
    assert "iteration    1:" in out and "steps/s" in out
    progress = (tmp_path / "rllib" / "progress.csv").read_text().splitlines()
    assert progress[0].startswith("iteration,env_steps") and len(progress) == 2

    import torch
    from ray.rllib.core.columns import Columns
    from ray.rllib.core.rl_module.rl_module import RLModule

    module_dir = (tmp_path / "rllib" / "checkpoint" / "learner_group" / "learner"
                  / "rl_module" / "default_policy")
    module = RLModule.from_checkpoint(str(module_dir))
    env = gym.make("uuv_gym/TrackResidual-v0", **train_rllib.ENV_KWARGS["residual"])
    obs, _ = env.reset(seed=0)
    with torch.no_grad():
        dist_inputs = module.forward_inference({Columns.OBS: torch.from_numpy(obs[None])})[
            Columns.ACTION_DIST_INPUTS]
    # A diagonal Gaussian over the 3 residuals: means and log-stds.
    assert tuple(dist_inputs.shape) == (1, 6)
    assert torch.isfinite(dist_inputs).all()


@pytest.mark.heavy
def test_rllib_plain_id_fails_in_the_workers(ray_local: Any) -> None:
    """The friction that docs/integrations.md documents: with the plain id the remote
    EnvRunners cannot make the env (NamespaceNotFound there), which RLlib reports as an
    IndexError while it collects the spaces."""
    from ray import cloudpickle

    train_rllib = _load_script("train_rllib")
    cloudpickle.register_pickle_by_value(train_rllib)
    train_rllib.ENV_IDS["residual"] = "uuv_gym/TrackResidual-v0"
    args = train_rllib.parser().parse_args([
        "--iterations", "1", "--num-env-runners", "1", "--envs-per-runner", "2",
        "--train-batch", "64", "--minibatch", "32", "--epochs", "1",
    ])
    with pytest.raises(IndexError):
        train_rllib.train(args)


@pytest.mark.parametrize("mode,env_id", [
    ("residual", "uuv_gym/TrackResidual-v0"),
    ("gains", "uuv_gym/TrackGains-v0"),
])
def test_rllib_env_is_the_baselines(mode: str, env_id: str) -> None:
    """train_rllib trains on the SB3 baselines' environment arguments and the
    module-prefixed form of their id."""
    train_rllib = _load_script("train_rllib")
    assert train_rllib.ENV_KWARGS[mode] == _baseline_env_kwargs(env_id)
    assert train_rllib.ENV_IDS[mode] == f"uuv_gym:{env_id}"


def test_rllib_rejects_bad_numbers() -> None:
    train_rllib = _load_script("train_rllib")
    with pytest.raises(ValueError, match=r"invalid --envs-per-runner: got 0; allowed"):
        train_rllib.check_args(train_rllib.parser().parse_args(["--envs-per-runner", "0"]))
    with pytest.raises(ValueError, match=r"invalid --minibatch: got 512; allowed: at most"):
        train_rllib.check_args(train_rllib.parser().parse_args(["--train-batch", "256"]))
    assert train_rllib.main(["--iterations", "0"]) == 2


# -- the snippets of docs/integrations.md ----------------------------------------------

DOC = ROOT / "docs" / "integrations.md"


def _section() -> str:
    return DOC.read_text(encoding="utf-8")


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", _section(), re.S)


def _python_block(needle: str) -> str:
    """The one Python block of the section that contains ``needle``."""
    found = [b for b in _blocks("python") if needle in b]
    assert len(found) == 1, f"{len(found)} Python blocks contain {needle!r}"
    return found[0]


def _bash_commands(needle: str) -> list[list[str]]:
    """The commands (continuation lines joined, split as the shell would) of the bash
    blocks that contain ``needle``."""
    cmds = []
    for block in _blocks("bash"):
        if needle in block:
            for cmd in block.replace("\\\n", " ").strip().splitlines():
                cmds.append(shlex.split(cmd))
    assert cmds, f"no bash block contains {needle!r}"
    return cmds


# -- RecordVideo -----------------------------------------------------------------------


def test_record_video_snippet(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The page's RecordVideo snippet writes a 300-frame MP4 headless."""
    pytest.importorskip("moviepy")
    iio = pytest.importorskip("imageio.v3")
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("DISPLAY", raising=False)
    exec(compile(_python_block("RecordVideo("), "integrations.md:RecordVideo", "exec"), {})
    frames = iio.imread(tmp_path / "videos" / "paper-curve-episode-0.mp4", index=None)
    assert frames.shape == (300, 300, 600, 3)
    # Not blank: the track is drawn on a white canvas.
    assert frames[-1].min() < 128 and frames[-1].max() > 200


# -- CleanRL ---------------------------------------------------------------------------


def test_cleanrl_style_ppo_loop() -> None:
    """The page's CleanRL env set-up under a CleanRL-style PPO loop (rollout, GAE,
    clipped surrogate), with the next-step reset steps masked out of the loss."""
    torch = pytest.importorskip("torch")
    from torch import nn
    from torch.distributions.normal import Normal

    ns: dict[str, Any] = {}
    exec(compile(_python_block("gym.wrappers.vector.RecordEpisodeStatistics"),
                 "integrations.md:CleanRL", "exec"), ns)
    envs, next_obs = ns["envs"], ns["next_obs"]
    n, obs_dim = next_obs.shape
    act_dim = envs.single_action_space.shape[0]
    assert type(envs.unwrapped).__name__ == "TrackResidualVectorEnv" and n == 16

    torch.manual_seed(0)
    critic = nn.Sequential(nn.Linear(obs_dim, 64), nn.Tanh(), nn.Linear(64, 1))
    actor_mean = nn.Sequential(nn.Linear(obs_dim, 64), nn.Tanh(), nn.Linear(64, act_dim))
    actor_logstd = nn.Parameter(torch.full((1, act_dim), -1.5))
    params = [*critic.parameters(), *actor_mean.parameters(), actor_logstd]
    optimizer = torch.optim.Adam(params, lr=3e-4, eps=1e-5)

    num_steps, gamma, gae_lambda = 640, 0.99, 0.95  # one 600-decision episode per env
    obs = torch.zeros((num_steps, n, obs_dim))
    actions = torch.zeros((num_steps, n, act_dim))
    logprobs = torch.zeros((num_steps, n))
    rewards = torch.zeros((num_steps, n))
    dones = torch.zeros((num_steps, n))
    values = torch.zeros((num_steps, n))
    episodes: list[tuple[float, int]] = []
    next_o = torch.as_tensor(next_obs, dtype=torch.float32)
    next_done = torch.zeros(n)
    for step in range(num_steps):
        obs[step], dones[step] = next_o, next_done
        with torch.no_grad():
            dist = Normal(actor_mean(next_o), actor_logstd.exp().expand(n, act_dim))
            action = dist.sample()
            logprobs[step] = dist.log_prob(action).sum(1)
            values[step] = critic(next_o).flatten()
        actions[step] = action
        o, r, term, trunc, infos = envs.step(action.numpy())
        rewards[step] = torch.as_tensor(r, dtype=torch.float32)
        next_o = torch.as_tensor(o, dtype=torch.float32)
        next_done = torch.as_tensor(np.logical_or(term, trunc), dtype=torch.float32)
        if "episode" in infos:
            for i in np.flatnonzero(infos["_episode"]):
                episodes.append((float(infos["episode"]["r"][i]), int(infos["episode"]["l"][i])))
    # Every env ran one full episode (600 decisions, truncated), recorded once.
    assert len(episodes) == n and {length for _, length in episodes} == {600}
    assert all(np.isfinite(ret) for ret, _ in episodes)
    # Next-step autoreset: the step after an episode end is a reset step (reward 0).
    reset_steps = dones.bool()
    assert int(reset_steps.sum()) == n and bool((rewards[reset_steps] == 0).all())

    with torch.no_grad():
        next_value = critic(next_o).flatten()
    advantages = torch.zeros_like(rewards)
    lastgaelam = torch.zeros(n)
    for t in reversed(range(num_steps)):
        nextnonterminal = 1.0 - (next_done if t == num_steps - 1 else dones[t + 1])
        nextvalues = next_value if t == num_steps - 1 else values[t + 1]
        delta = rewards[t] + gamma * nextvalues * nextnonterminal - values[t]
        lastgaelam = delta + gamma * gae_lambda * nextnonterminal * lastgaelam
        advantages[t] = lastgaelam
    returns = advantages + values
    keep = ~reset_steps.flatten()  # the reset steps' actions were ignored
    b_obs = obs.reshape(-1, obs_dim)[keep]
    b_act = actions.reshape(-1, act_dim)[keep]
    b_logp, b_adv, b_ret = (x.flatten()[keep] for x in (logprobs, advantages, returns))
    b_adv = (b_adv - b_adv.mean()) / (b_adv.std() + 1e-8)
    dist = Normal(actor_mean(b_obs), actor_logstd.exp().expand(len(b_obs), act_dim))
    ratio = (dist.log_prob(b_act).sum(1) - b_logp).exp()
    pg_loss = torch.max(-b_adv * ratio, -b_adv * ratio.clamp(0.8, 1.2)).mean()
    v_loss = 0.5 * ((critic(b_obs).flatten() - b_ret) ** 2).mean()
    loss = pg_loss + 0.5 * v_loss
    before = [p.detach().clone() for p in params]
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    assert torch.isfinite(loss)
    # The first update leaves the ratio at 1 (same policy): the surrogate is -mean(adv) = 0.
    assert abs(pg_loss.item()) < 1e-5
    assert any(not torch.equal(a, p.detach()) for a, p in zip(before, params))
    envs.close()


# -- RL Zoo ----------------------------------------------------------------------------


def _zoo_entries() -> list[tuple[str, str, dict[str, Any]]]:
    yaml = pytest.importorskip("yaml")
    out = []
    for path in sorted(ZOO.glob("*.yml")):
        for env_id, hp in yaml.safe_load(path.read_text()).items():
            out.append((path.stem, env_id, hp))
    return out


#: Keys of a zoo entry that rl_zoo3 consumes itself (the rest go to the SB3 constructor).
ZOO_KEYS = {"n_envs", "n_timesteps", "policy", "normalize", "env_kwargs"}


def _baseline_env_kwargs(env_id: str) -> dict[str, Any]:
    """The SB3 baselines' environment arguments for ``env_id``
    (``uuv_gym.commands.training``)."""
    from uuv_gym.commands import training

    mode = {"uuv_gym/TrackResidual-v0": "residual", "uuv_gym/TrackGains-v0": "gains"}[env_id]
    return dict(training.train_env_kwargs(mode))


def test_zoo_files_cover_the_baselines() -> None:
    entries = {(algo, env_id) for algo, env_id, _ in _zoo_entries()}
    assert entries == {
        ("ppo", "uuv_gym/TrackResidual-v0"),
        ("ppo", "uuv_gym/TrackGains-v0"),
        ("sac", "uuv_gym/TrackResidual-v0"),
    }


@pytest.mark.parametrize("algo,env_id", [
    ("ppo", "uuv_gym/TrackResidual-v0"),
    ("ppo", "uuv_gym/TrackGains-v0"),
    ("sac", "uuv_gym/TrackResidual-v0"),
])
def test_zoo_hyperparameters_are_the_baselines(algo: str, env_id: str) -> None:
    """Each zoo entry has the baselines' environment arguments, VecNormalize, and
    builds its SB3 model; with ``uuv_gym.commands.training`` present, its n_envs and
    model arguments are that module's defaults."""
    pytest.importorskip("stable_baselines3")
    import stable_baselines3
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    hp = next(h for a, e, h in _zoo_entries() if (a, e) == (algo, env_id))
    assert hp["normalize"] is True and hp["policy"] == "MlpPolicy"
    assert hp["env_kwargs"] == _baseline_env_kwargs(env_id)
    model_kwargs = {k: v for k, v in hp.items() if k not in ZOO_KEYS}
    model_kwargs["policy_kwargs"] = eval(model_kwargs["policy_kwargs"])  # as rl_zoo3 does
    try:
        from uuv_gym.commands import training  # type: ignore[attr-defined]
    except ImportError:
        pass
    else:
        mode = "residual" if "Residual" in env_id else "gains"
        defaults = training.default_hyperparameters(f"sb3:{algo}", mode)
        assert hp["n_envs"] == defaults["n_envs"]
        for key, value in defaults["model"].items():
            assert model_kwargs.get(key) == value, key
    env = DummyVecEnv([lambda: gym.make(env_id, **hp["env_kwargs"])] * hp["n_envs"])
    cls = getattr(stable_baselines3, algo.upper())
    model = cls(hp["policy"], VecNormalize(env, gamma=hp["gamma"]), seed=0, **model_kwargs)
    assert model.policy is not None
    env.close()


@pytest.mark.heavy
def test_zoo_train_enjoy_record_video(tmp_path: Path) -> None:
    """The page's RL Zoo commands, each in a fresh interpreter, into a temporary log
    folder: train writes the model and its VecNormalize statistics, enjoy plays one
    600-decision episode, the record-video wrapper writes a 300-frame MP4."""
    pytest.importorskip("rl_zoo3")
    pytest.importorskip("moviepy")
    iio = pytest.importorskip("imageio.v3")
    log = tmp_path / "zoo"
    # SB3_LOGDIR: SB3's logger folder (by default SB3-<date> in the temporary directory).
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p),
        "SB3_LOGDIR": str(tmp_path / "sb3-log")}
    outputs = []
    commands = _bash_commands("rl_zoo3.train") + _bash_commands("rl_zoo3.record_video")
    assert [c[2] if c[1] == "-m" else "record_video" for c in commands] == [
        "rl_zoo3.train", "rl_zoo3.enjoy", "record_video"]
    for cmd in commands:
        assert cmd[0] == "python"
        cmd = [sys.executable] + [a.replace("runs/zoo", str(log)) for a in cmd[1:]]
        res = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                             timeout=600, check=False)
        assert res.returncode == 0, f"{cmd}\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}"
        outputs.append(res.stdout)
    run = log / "ppo" / "uuv_gym-TrackResidual-v0_1"
    assert (run / "uuv_gym-TrackResidual-v0.zip").is_file()
    assert (run / "uuv_gym-TrackResidual-v0" / "vecnormalize.pkl").is_file()
    assert "Episode Length 600" in outputs[1]
    video = log / "videos" / "final-model-ppo-uuv_gym-TrackResidual-v0-step-0-to-step-300.mp4"
    assert iio.imread(video, index=None).shape == (300, 300, 600, 3)


# -- SBX -------------------------------------------------------------------------------


@pytest.mark.heavy
def test_sbx_snippet(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The page's SBX snippet learns its 4096 steps; the policy acts on the batch."""
    pytest.importorskip("sbx")
    # SB3's logger folder (by default SB3-<date> in the temporary directory).
    monkeypatch.setenv("SB3_LOGDIR", str(tmp_path / "sb3-log"))
    ns: dict[str, Any] = {}
    exec(compile(_python_block("from sbx import PPO"), "integrations.md:SBX", "exec"), ns)
    model, venv = ns["model"], ns["venv"]
    assert model.num_timesteps == 4096
    assert model.policy_kwargs["ortho_init"] is True
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (16, 3) and np.isfinite(action).all()
    venv.close()
