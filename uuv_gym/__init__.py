"""uuv-gym: trajectory tracking of an underactuated UUV as Gymnasium environments.

The numerics (NPS AUV II plant, PPG guidance, SMC/OPSMC, disturbance observer, RK4) live
in the Rust core :mod:`uuv_gym._core`; this package holds thin Python front ends:
:func:`simulate` for the paper's closed loop, the environments ``uuv_gym/TrackResidual-v0``,
``uuv_gym/TrackGains-v0`` and ``uuv_gym/TrackDirect-v0`` (registered on import, each with a
native vector entry point), and the ``uuv-gym`` command line.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from uuv_gym._core import COEFFICIENT_NAMES, GAIN_NAMES, __version__, paper_gains
from uuv_gym.simulate import (
    CONTROLLERS,
    METRIC_KEYS,
    METRIC_LABELS,
    METRIC_TITLES,
    METRIC_UNITS,
    SCENARIOS,
    SimResult,
    simulate,
)

__all__ = [
    "COEFFICIENT_NAMES",
    "CONTROLLERS",
    "ENV_IDS",
    "GAIN_NAMES",
    "METRIC_KEYS",
    "METRIC_LABELS",
    "METRIC_TITLES",
    "METRIC_UNITS",
    "SCENARIOS",
    "SimResult",
    "__version__",
    "paper_gains",
    "simulate",
]

#: The registered environment ids.
ENV_IDS: tuple[str, ...] = (
    "uuv_gym/TrackResidual-v0",
    "uuv_gym/TrackGains-v0",
    "uuv_gym/TrackDirect-v0",
)


def _register() -> None:
    for env_id in ENV_IDS:
        name = env_id.split("/")[1].split("-")[0]
        if env_id in registry:
            continue
        register(
            id=env_id,
            entry_point=f"uuv_gym.envs:{name}Env",
            vector_entry_point=f"uuv_gym.vector:{name}VectorEnv",
            # No TimeLimit: the env truncates itself (the core's max_episode_steps for
            # random scenarios, the paper's full duration for the paper ones, which a
            # TimeLimit at the random scenarios' limit would cut short); the made env's
            # spec reports its limit (uuv_gym.envs.spec_with_limit).
            max_episode_steps=None,
        )


_register()
