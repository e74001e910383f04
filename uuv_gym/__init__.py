"""uuv-gym: trajectory tracking of an underactuated UUV as Gymnasium environments.

The numerics (NPS AUV II plant, PPG guidance, SMC/OPSMC, disturbance observer, RK4) live
in the Rust core :mod:`uuv_gym._core`; this package holds thin Python front ends.
"""

from __future__ import annotations

from uuv_gym._core import COEFFICIENT_NAMES, GAIN_NAMES, __version__, paper_gains
from uuv_gym.simulate import CONTROLLERS, METRIC_KEYS, SCENARIOS, SimResult, simulate

__all__ = [
    "COEFFICIENT_NAMES",
    "CONTROLLERS",
    "GAIN_NAMES",
    "METRIC_KEYS",
    "SCENARIOS",
    "SimResult",
    "__version__",
    "paper_gains",
    "simulate",
]
