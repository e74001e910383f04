"""Resource caps of the commands, checked before anything is allocated, and the paper
duration (:data:`PAPER_DURATION`, from the core).

The core declares its caps once (``uuv_gym._core.limits()``); the commands add what they
keep in Python (recorded runs, per-episode results) and reject a request whose estimated
memory or length is beyond them with a ``ValueError`` that names the argument and the
estimate. Until the core exports ``limits()``, :data:`FALLBACK_LIMITS` stands in.
"""

from __future__ import annotations

from typing import Any

from uuv_gym import _core

__all__ = [
    "BENCH_BYTES_PER_EPISODE",
    "PAPER_DURATION",
    "FALLBACK_LIMITS",
    "MAX_BENCH_CHUNK",
    "MAX_EPISODE_SECONDS",
    "MAX_RESULT_BYTES",
    "RECORDED_BYTES_PER_SAMPLE",
    "core_limits",
    "format_bytes",
]

#: Caps used while ``_core.limits()`` is missing (same keys). They fit a 24-GiB machine:
#: 2**20 envs of about 3.5 kB, 1e8 recorded samples of one ``simulate`` run.
FALLBACK_LIMITS: dict[str, int] = {
    "max_envs": 1 << 20,
    "max_recorded_samples": 100_000_000,
    "max_episodes": 1_000_000,
    "max_episode_steps": 1_000_000_000,
    "max_n_sub": 1000,
}

#: Envs stepped at once by the bench (episodes run in chunks of at most this many).
MAX_BENCH_CHUNK = 1024
#: Memory a recorded ``simulate`` run takes per control sample [bytes] (its arrays).
RECORDED_BYTES_PER_SAMPLE = 288
#: Memory the bench keeps per episode and controller (arrays, results.json text) [bytes].
BENCH_BYTES_PER_EPISODE = 1200
#: Largest memory a command may plan for its results [bytes] (a third of 24 GiB).
MAX_RESULT_BYTES = 8 << 30
#: Largest simulated time of a bench group, episodes x duration [s] (3e10 control
#: periods: hours of CPU time per controller).
MAX_EPISODE_SECONDS = 3e9


def _paper_duration() -> float:
    # TODO(issue 7 merge): _core.defaults() lands from the config/binding branches; drop
    # the getattr and the 3000.0 then.
    fn = getattr(_core, "defaults", None)
    return float(fn()["paper_duration"]) if callable(fn) else 3000.0


#: Duration of the paper's runs [s] (SPEC Section 3; ``_core.defaults()["paper_duration"]``).
PAPER_DURATION: float = _paper_duration()


def core_limits() -> dict[str, Any]:
    """The core's resource caps (``_core.limits()``), or :data:`FALLBACK_LIMITS`.

    Returns
    -------
    dict
        At least the keys of :data:`FALLBACK_LIMITS`.
    """
    out: dict[str, Any] = dict(FALLBACK_LIMITS)
    # TODO(issue 7 merge): _core.limits() lands from the config/binding branches; drop
    # the getattr and FALLBACK_LIMITS then.
    fn = getattr(_core, "limits", None)
    if callable(fn):
        out.update(fn())
    return out


def format_bytes(n: float) -> str:
    """A memory size for messages: ``12.3 GiB``, ``512 MiB``, ``3 kiB``."""
    for unit, size in (("TiB", 1 << 40), ("GiB", 1 << 30), ("MiB", 1 << 20), ("kiB", 1 << 10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} bytes"
