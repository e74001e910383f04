"""Train a residual agent on top of OPSMC+DO (``uuv_gym/TrackResidual-v0``) with PPO or SAC.

Usage::

    python baselines/train_residual.py --algo ppo [--timesteps N] [--seed S]
        [--n-envs N] [--out DIR] [--eval-suite disturbance]

The default budgets finish within 20 minutes on a 2-core machine. The agent's action is
a residual on (tau_u, tau_r, tau_w) of ``residual_scale`` per unit; its reward is the
environment's default (tracking error in the spirit of IAE, effort in the spirit of ISV,
a small action penalty). Outputs in ``DIR/residual_<algo>/``: the model, its
VecNormalize statistics and metadata (loadable by ``uuv-gym bench --policy``), the
learning curve (curve.png, curve.csv), TensorBoard logs when installed, and the bench
table on the held-out suite.
"""

from __future__ import annotations

from typing import Any

from common import TRAIN_ENV, base_parser, train

#: Residual-mode environment arguments on top of the training scenario distribution.
ENV_KWARGS: dict[str, Any] = {**TRAIN_ENV, "baseline": "opsmc_do", "residual_scale": 2000.0}

#: Budgets (env steps) that finish within 20 minutes on 2 cores.
BUDGET = {"ppo": 2_000_000, "sac": 300_000}


def main() -> None:
    p = base_parser(__doc__.splitlines()[0], timesteps=0, n_envs=16)
    p.add_argument("--algo", choices=("ppo", "sac"), default="ppo")
    args = p.parse_args()
    if args.timesteps <= 0:
        args.timesteps = BUDGET[args.algo]
    env_kwargs = dict(ENV_KWARGS)
    if args.algo == "ppo":
        model_kwargs: dict[str, Any] = dict(
            n_steps=256, batch_size=512, n_epochs=10, learning_rate=3e-4, gamma=0.99,
            gae_lambda=0.95, clip_range=0.2, ent_coef=0.0,
            policy_kwargs=dict(net_arch=[64, 64], log_std_init=-1.5),
        )
    else:
        if args.n_envs == 16:
            args.n_envs = 4
        model_kwargs = dict(
            learning_rate=3e-4, buffer_size=200_000, batch_size=256, gamma=0.99, tau=0.005,
            train_freq=4, gradient_steps=2, learning_starts=2_000,
            policy_kwargs=dict(net_arch=[64, 64], log_std_init=-2.0),
        )
    name = args.name or f"residual_{args.algo}"
    train(args.algo, "uuv_gym/TrackResidual-v0", env_kwargs, args, model_kwargs, name)


if __name__ == "__main__":
    main()
