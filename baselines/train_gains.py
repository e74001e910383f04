"""Train a gain-scheduling agent for OPSMC+DO (``uuv_gym/TrackGains-v0``) with PPO, on
Stable-Baselines3 (torch) or SBX (JAX).

Usage::

    python baselines/train_gains.py [--backend sb3|sbx] [--timesteps N] [--seed S]
        [--n-envs N] [--threads T] [--out DIR] [--eval-suite disturbance]

The agent's nine actions set k_x1, k_x2, k_y1, k_y2, k_u, k_psi, k_s1, k_z, k_s2 to the
paper's values times ``gain_range ** a`` once per decision. The default budget (2 M steps)
finishes within 20 minutes on a 2-core machine. Outputs in ``DIR/gains_ppo/`` (SBX:
``gains_ppo_sbx``) as for ``train_residual.py``.
"""

from __future__ import annotations

from common import base_parser, train


def main() -> None:
    p = base_parser(__doc__.splitlines()[0], "2000000")
    args = p.parse_args()
    timesteps = args.timesteps if args.timesteps is not None else 2_000_000
    suffix = "" if args.backend == "sb3" else "_sbx"
    name = args.name or f"gains_ppo{suffix}"
    train(f"{args.backend}:ppo", "gains", args, name, timesteps)


if __name__ == "__main__":
    main()
