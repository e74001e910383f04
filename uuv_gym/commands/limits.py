"""Resource caps of the commands and the paper duration, all read from the core.

The core declares its caps once (``uuv_gym._core.limits()``) and checks them (a bench
suite's episodes, episodes x duration and result memory in ``_core.parse_suite``); the
commands keep only how they batch their work (:data:`MAX_BENCH_CHUNK`) and reject a
request whose estimated memory is beyond the core's caps with a ``ValueError`` that
names the argument and the estimate.
"""

from __future__ import annotations

from typing import Any

from uuv_gym import _core

__all__ = [
    "LIMITS",
    "MAX_BENCH_CHUNK",
    "MAX_RESULT_BYTES",
    "PAPER_DURATION",
    "RECORDED_BYTES_PER_SAMPLE",
    "format_bytes",
]

#: The core's resource caps (``_core.limits()``).
LIMITS: dict[str, Any] = dict(_core.limits())
#: Envs stepped at once by the bench (episodes run in chunks of at most this many).
MAX_BENCH_CHUNK = 1024
#: Memory a recorded ``simulate`` run takes per control sample [bytes] (the core's
#: ``bytes_per_sample``).
RECORDED_BYTES_PER_SAMPLE: int = int(LIMITS["bytes_per_sample"])
#: Largest memory a command may plan for its results [bytes] (the core's
#: ``max_result_bytes``).
MAX_RESULT_BYTES: int = int(LIMITS["max_result_bytes"])
#: Duration of the paper's runs [s] (SPEC Section 3; ``_core.PAPER_DURATION``).
PAPER_DURATION: float = _core.PAPER_DURATION


def format_bytes(n: float) -> str:
    """A memory size for messages: ``12.3 GiB``, ``512 MiB``, ``3 kiB``."""
    for unit, size in (("TiB", 1 << 40), ("GiB", 1 << 30), ("MiB", 1 << 20), ("kiB", 1 << 10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} bytes"
