"""Train a gain-scheduling agent for OPSMC+DO (``uuv_gym/TrackGains-v0``) with PPO.

Usage::

    python baselines/train_gains.py [--timesteps N] [--seed S] [--n-envs N] [--out DIR]
        [--eval-suite disturbance]

The agent's nine actions set k_x1, k_x2, k_y1, k_y2, k_u, k_psi, k_s1, k_z, k_s2 to the
paper's values times ``gain_range ** a`` once per decision. The default budget finishes
within 20 minutes on a 2-core machine. Outputs in ``DIR/gains_ppo/`` as for
``train_residual.py``.
"""

from __future__ import annotations

from typing import Any

from common import TRAIN_ENV, base_parser, train

#: Gains-mode environment arguments on top of the training scenario distribution.
ENV_KWARGS: dict[str, Any] = {**TRAIN_ENV, "baseline": "opsmc_do", "gain_range": 4.0}


def main() -> None:
    p = base_parser(__doc__.splitlines()[0], timesteps=2_000_000, n_envs=16)
    args = p.parse_args()
    model_kwargs: dict[str, Any] = dict(
        n_steps=256, batch_size=512, n_epochs=10, learning_rate=3e-4, gamma=0.99,
        gae_lambda=0.95, clip_range=0.2, ent_coef=0.0,
        policy_kwargs=dict(net_arch=[64, 64], log_std_init=-1.5),
    )
    name = args.name or "gains_ppo"
    train("ppo", "uuv_gym/TrackGains-v0", ENV_KWARGS, args, model_kwargs, name)


if __name__ == "__main__":
    main()
