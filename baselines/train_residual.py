"""Train a residual agent on top of OPSMC+DO (``uuv_gym/TrackResidual-v0``) with PPO, SAC
or TD3, on Stable-Baselines3 (torch) or SBX (JAX).

Usage::

    python baselines/train_residual.py --algo ppo|sac|td3 [--backend sb3|sbx]
        [--timesteps N] [--seed S] [--n-envs N] [--threads T] [--out DIR]
        [--eval-suite disturbance]

The default budgets (PPO 2 M steps, SAC and TD3 300 k) finish within 20 minutes on a
2-core machine. The agent's action is a residual on (tau_u, tau_r, tau_w) of
``residual_scale`` per unit; its reward is the environment's default (tracking error in
the spirit of IAE, effort in the spirit of ISV, a small action penalty). The
hyperparameters are :func:`uuv_gym.commands.training.default_hyperparameters` (the same
for both backends; SBX PPO starts from ``ortho_init=True``). Outputs in
``DIR/residual_<algo>/`` (SBX: ``residual_<algo>_sbx``): the model, its VecNormalize
statistics and metadata (loadable by ``uuv-gym bench --policy``), ``<name>.train.json``,
the learning curve (curve.png, curve.csv), TensorBoard logs when installed, and the bench
table on the held-out suite.
"""

from __future__ import annotations

from common import base_parser, train

#: Budgets (env steps) that finish within 20 minutes on 2 cores.
BUDGET = {"ppo": 2_000_000, "sac": 300_000, "td3": 300_000}


def main() -> None:
    p = base_parser(__doc__.splitlines()[0], "PPO 2000000, SAC/TD3 300000")
    p.add_argument("--algo", choices=("ppo", "sac", "td3"), default="ppo")
    args = p.parse_args()
    if args.backend == "sbx" and args.algo == "td3":
        p.error("--algo td3 needs --backend sb3 (trainers: sb3:ppo, sb3:sac, sb3:td3, "
                "sbx:ppo, sbx:sac)")
    timesteps = args.timesteps if args.timesteps is not None else BUDGET[args.algo]
    suffix = "" if args.backend == "sb3" else "_sbx"
    name = args.name or f"residual_{args.algo}{suffix}"
    train(f"{args.backend}:{args.algo}", "residual", args, name, timesteps)


if __name__ == "__main__":
    main()
