"""Train PPO with RLlib (new API stack) on the native vector env of ``uuv_gym``.

Usage::

    python baselines/train_rllib.py [--mode residual|gains] [--iterations N]
        [--num-env-runners R] [--envs-per-runner E] [--threads T] [--train-batch B]
        [--minibatch M] [--epochs K] [--lr LR] [--seed S] [--address ADDR]
        [--workers W] [--out DIR]

Each EnvRunner builds its envs with ``gymnasium.make_vec`` in the
``vector_entry_point`` mode, so its ``E`` envs are one Rust batch
(:class:`uuv_gym.vector.TrackVectorEnv`, ``T`` threads) instead of ``E`` Python envs.
The env id is module-prefixed (``uuv_gym:uuv_gym/TrackResidual-v0``): an EnvRunner is
a fresh Ray worker process that has never imported ``uuv_gym``, and the prefix makes
Gymnasium import the package (which registers the ids) before it looks the id up.
Without it the worker fails with ``NamespaceNotFound``, which RLlib reports as an
``IndexError`` in ``get_spaces``.

Without ``--address`` a local Ray instance with ``--workers`` CPUs (default: all
cores) is started and stopped at the end; ``--address auto|HOST:PORT`` joins a running
cluster (``ray start --head`` on the first machine, ``ray start --address=HEAD:6379``
on the others; every node needs the same ``uuv-gym`` installed). Ray and RLlib are the
extra ``rllib`` (``pip install 'uuv-gym[rllib]'``).

The environment arguments are the SB3 baselines' (``baselines/train_residual.py``,
``baselines/train_gains.py``): the default random scenario mix, 600-s episodes of 1-s
decisions, ``residual_scale`` 2000 or ``gain_range`` 4. PPO's settings follow the SB3
PPO baseline where RLlib has the same knob (4096 steps per update, minibatches of 512,
10 epochs, learning rate 3e-4, gamma 0.99, GAE lambda 0.95, clip 0.2, no entropy
bonus, value-loss weight 0.5, gradients clipped at a global norm of 0.5, no KL term,
64x64 tanh networks for policy and value); observations are normalised by
RLlib's ``MeanStdFilter`` connector (clipped at 10, as VecNormalize does). RLlib's
default module has no ``log_std_init``; rewards are not normalised.

Every iteration prints its mean episode return (``n/a`` until an episode has ended:
episodes are 600 decisions), the env steps sampled and the sampling throughput. With
``--out DIR`` the algorithm's checkpoint is saved to ``DIR/checkpoint`` (restore it with
``ray.rllib.algorithms.algorithm.Algorithm.from_checkpoint``, or only the policy with
``RLModule.from_checkpoint(DIR/checkpoint/learner_group/learner/rl_module/default_policy)``)
and the per-iteration figures to ``DIR/progress.csv``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional, Sequence

from uuv_gym.commands import training

#: Action mode -> registered id (module-prefixed for the Ray workers).
ENV_IDS: dict[str, str] = {m: f"uuv_gym:{training.env_id(m)}" for m in training.TRAIN_MODES}

#: Per-mode environment arguments: the SB3/SBX baselines' (``uuv_gym.commands.training``).
ENV_KWARGS: dict[str, dict[str, Any]] = {
    m: training.train_env_kwargs(m) for m in training.TRAIN_MODES
}


@dataclass(frozen=True)
class IterationResult:
    """Figures of one training iteration.

    Attributes
    ----------
    iteration : int
        1-based iteration number.
    env_steps : int
        Env steps sampled in this iteration.
    env_steps_total : int
        Env steps sampled so far.
    episode_return : float
        Mean return of the episodes ended recently (RLlib's smoothing window); NaN until
        one has ended.
    episodes_total : int
        Episodes ended so far.
    seconds : float
        Wall time of the iteration (sampling and learning).
    steps_per_second : float
        ``env_steps / seconds``.
    """

    iteration: int
    env_steps: int
    env_steps_total: int
    episode_return: float
    episodes_total: int
    seconds: float
    steps_per_second: float


def _positive(name: str, value: Any, low: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"invalid {name}: got {value!r}; allowed: an integer >= {low}")
    return value


def parser() -> argparse.ArgumentParser:
    """The command-line arguments."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--mode", choices=tuple(ENV_IDS), default="residual",
                   help="action mode: residual (TrackResidual-v0) or gains (TrackGains-v0)")
    p.add_argument("--iterations", type=int, default=100, help="training iterations")
    p.add_argument("--num-env-runners", type=int, default=2,
                   help="remote EnvRunner actors (0: sample in the driver)")
    p.add_argument("--envs-per-runner", type=int, default=8,
                   help="envs per EnvRunner (one Rust batch)")
    p.add_argument("--threads", type=int, default=1, help="Rust threads of each batch")
    p.add_argument("--train-batch", type=int, default=4096,
                   help="env steps per training iteration")
    p.add_argument("--minibatch", type=int, default=512, help="SGD minibatch size")
    p.add_argument("--epochs", type=int, default=10, help="SGD epochs per iteration")
    p.add_argument("--lr", type=float, default=3e-4, help="learning rate")
    p.add_argument("--seed", type=int, default=0, help="seed of RLlib and the envs")
    p.add_argument("--address", default=None,
                   help="join a Ray cluster (auto or HOST:PORT) instead of starting one")
    p.add_argument("--workers", type=int, default=None,
                   help="CPUs of the local Ray instance (default: all cores)")
    p.add_argument("--out", default=None, help="save the checkpoint and progress.csv here")
    return p


def check_args(args: argparse.Namespace) -> None:
    """Validates the numbers (``ValueError`` naming the option, value and allowed)."""
    _positive("--iterations", args.iterations)
    _positive("--num-env-runners", args.num_env_runners, low=0)
    _positive("--envs-per-runner", args.envs_per_runner)
    _positive("--threads", args.threads)
    _positive("--train-batch", args.train_batch)
    _positive("--minibatch", args.minibatch)
    _positive("--epochs", args.epochs)
    _positive("--seed", args.seed, low=0)
    if args.minibatch > args.train_batch:
        raise ValueError(
            f"invalid --minibatch: got {args.minibatch}; allowed: at most --train-batch "
            f"({args.train_batch})"
        )
    if not (math.isfinite(args.lr) and args.lr > 0):
        raise ValueError(f"invalid --lr: got {args.lr!r}; allowed: a finite number > 0")


def observation_filter(env: Any, spaces: Any = None, device: Any = None) -> Any:
    """The EnvRunners' observation normalisation (RLlib calls it with the vector env,
    the spaces and the device): running mean and std, clipped at 10 as VecNormalize."""
    from ray.rllib.connectors.env_to_module import MeanStdFilter

    return MeanStdFilter(clip_by_value=10.0)


def build_config(args: argparse.Namespace) -> Any:
    """The :class:`~ray.rllib.algorithms.ppo.PPOConfig` of ``args`` (new API stack)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    env_config = {**ENV_KWARGS[args.mode], "num_threads": args.threads}
    runners = max(1, args.num_env_runners)
    fragment = max(1, math.ceil(args.train_batch / (runners * args.envs_per_runner)))
    return (
        PPOConfig()
        .environment(env=ENV_IDS[args.mode], env_config=env_config)
        .env_runners(
            num_env_runners=args.num_env_runners,
            num_envs_per_env_runner=args.envs_per_runner,
            # The id's vector_entry_point builds the whole batch in one Rust core.
            gym_env_vectorize_mode="vector_entry_point",
            rollout_fragment_length=fragment,
            env_to_module_connector=observation_filter,
        )
        .training(
            train_batch_size_per_learner=args.train_batch,
            minibatch_size=args.minibatch,
            num_epochs=args.epochs,
            lr=args.lr,
            gamma=0.99,
            lambda_=0.95,
            clip_param=0.2,
            entropy_coeff=0.0,
            use_kl_loss=False,
            # SB3's value-loss weight and gradient clipping; no clipping of the value
            # loss (RLlib's default clips it at 10, SB3 does not).
            vf_loss_coeff=0.5,
            grad_clip=0.5,
            grad_clip_by="global_norm",
            vf_clip_param=float("inf"),
        )
        .rl_module(
            model_config=DefaultModelConfig(
                fcnet_hiddens=[64, 64], fcnet_activation="tanh", vf_share_layers=False
            )
        )
        .debugging(seed=args.seed)
    )


def _summary(i: int, result: dict[str, Any], seconds: float) -> IterationResult:
    from ray.rllib.utils.metrics import (
        ENV_RUNNER_RESULTS,
        EPISODE_RETURN_MEAN,
        NUM_ENV_STEPS_SAMPLED,
        NUM_ENV_STEPS_SAMPLED_LIFETIME,
        NUM_EPISODES_LIFETIME,
    )

    runners = result.get(ENV_RUNNER_RESULTS, {})
    steps = int(runners.get(NUM_ENV_STEPS_SAMPLED, 0))
    return IterationResult(
        iteration=i,
        env_steps=steps,
        env_steps_total=int(runners.get(NUM_ENV_STEPS_SAMPLED_LIFETIME, 0)),
        episode_return=float(runners.get(EPISODE_RETURN_MEAN, math.nan)),
        episodes_total=int(runners.get(NUM_EPISODES_LIFETIME, 0)),
        seconds=seconds,
        steps_per_second=steps / seconds if seconds > 0 else math.nan,
    )


def train(args: argparse.Namespace) -> list[IterationResult]:
    """Builds the algorithm in the current Ray instance, trains ``args.iterations``
    iterations (printing one line each), saves the checkpoint when ``args.out`` is
    set and returns the per-iteration figures."""
    check_args(args)
    algo = build_config(args).build_algo()
    rows: list[IterationResult] = []
    try:
        remote = args.num_env_runners > 0
        envs = runner_envs(algo, remote=remote)
        where = "env runners" if remote else "env runner in the driver"
        print(f"{where}: {len(envs)} x {envs[0]} ({ENV_IDS[args.mode]})", flush=True)
        for i in range(1, args.iterations + 1):
            t0 = time.perf_counter()
            result = algo.train()
            row = _summary(i, result, time.perf_counter() - t0)
            rows.append(row)
            ret = "n/a" if math.isnan(row.episode_return) else f"{row.episode_return:.1f}"
            print(
                f"iteration {i:4d}: episode return {ret:>8} | env steps {row.env_steps} "
                f"(total {row.env_steps_total}, {row.episodes_total} episodes) | "
                f"{row.steps_per_second:,.0f} steps/s ({row.seconds:.1f} s)",
                flush=True,
            )
        if args.out is not None:
            save(algo, Path(args.out), rows)
    finally:
        algo.stop()
    return rows


def _describe_env(runner: Any) -> str:
    env = runner.env.unwrapped
    return f"{type(env).__module__}.{type(env).__name__}(num_envs={env.num_envs})"


def runner_envs(algo: Any, remote: bool = True) -> list[str]:
    """The class and size of every EnvRunner's env (``remote=False``: the driver's
    local EnvRunner, which samples when there are no remote ones), e.g.
    ``uuv_gym.vector.TrackResidualVectorEnv(num_envs=8)``."""
    return list(
        algo.env_runner_group.foreach_env_runner(
            _describe_env, local_env_runner=not remote
        )
    )


def save(algo: Any, out: Path, rows: Sequence[IterationResult]) -> Path:
    """Saves the algorithm to ``out/checkpoint`` and the figures to ``out/progress.csv``;
    returns the checkpoint folder."""
    from uuv_gym.commands.report import atomic_write, csv_text

    out.mkdir(parents=True, exist_ok=True)
    ckpt = out / "checkpoint"
    algo.save_to_path(str(ckpt.resolve()))
    fields = list(IterationResult.__dataclass_fields__)
    table = [[round(v, 4) if isinstance(v, float) else v for v in
              (getattr(r, f) for f in fields)] for r in rows]
    atomic_write(out / "progress.csv", csv_text(fields, table))
    print(f"saved the checkpoint to {ckpt}", flush=True)
    return ckpt


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point: parses ``argv``, starts or joins Ray, trains."""
    args = parser().parse_args(argv)
    try:
        check_args(args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from uuv_gym.commands.ray_engine import import_ray, ray_session
    from uuv_gym.commands.report import UserError

    try:
        ray = import_ray()
        if ray.is_initialized():
            train(args)
            return 0
        # The local Ray instance runs every EnvRunner on one CPU and one thread of
        # torch (ray_session's per-task thread limits); the learner runs in this process.
        with ray_session(address=args.address, workers=args.workers, threads=1):
            train(args)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
