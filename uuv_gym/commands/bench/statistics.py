"""Statistics of a bench run: bootstrap intervals and per-row summaries."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from uuv_gym.commands.bench.running import EpisodeResults
from uuv_gym.simulate import METRIC_KEYS

__all__ = [
    "BOOTSTRAP_RESAMPLES",
    "BOOTSTRAP_SEED",
    "CONFIDENCE",
    "bootstrap_summary",
    "summarize_run",
]

#: Bootstrap resamples of the 95 % interval of the mean.
BOOTSTRAP_RESAMPLES = 2000
#: Seed of the bootstrap generator.
BOOTSTRAP_SEED = 20240
#: Confidence level of the interval.
CONFIDENCE = 0.95


def bootstrap_summary(
    values: NDArray[np.float64],
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> list[dict[str, Any]]:
    """Mean, median and 95 % bootstrap interval of the mean of every column.

    Parameters
    ----------
    values : ndarray, shape (N, M)
        N >= 1 episodes of M metrics, all finite (the core hands back finite metrics
        only: since SPEC revision 2 a run ends at the first sample outside the validity
        envelope, so also a diverged episode's metrics are finite).
    resamples : int
        Bootstrap resamples (drawn once, used for every column).
    seed : int
        Seed of ``numpy.random.default_rng``.

    Returns
    -------
    list of dict
        Per column: ``mean``, ``median``, ``ci95`` ([low, high], percentile method) and
        ``non_finite`` (0; kept in results.json format ``uuv-gym-bench/1``).

    Raises
    ------
    ValueError
        If a value is not finite (a broken promise of the core).
    """
    x = np.asarray(values, dtype=np.float64)
    if not np.isfinite(x).all():
        raise ValueError("bootstrap_summary: non-finite metrics (the core returns finite ones)")
    n, m = x.shape
    rng = np.random.default_rng(seed)
    means = np.empty((resamples, m))
    chunk = max(1, 2_000_000 // max(1, n))
    alpha = (1.0 - CONFIDENCE) / 2.0
    for a in range(0, resamples, chunk):
        b = min(resamples, a + chunk)
        idx = rng.integers(0, n, size=(b - a, n))
        for j in range(m):
            means[a:b, j] = x[idx, j].mean(axis=1)
    lo = np.percentile(means, 100 * alpha, axis=0)
    hi = np.percentile(means, 100 * (1 - alpha), axis=0)
    mean = x.mean(axis=0)
    median = np.median(x, axis=0)
    out = []
    for j in range(m):
        out.append(
            {
                "mean": float(mean[j]),
                "median": float(median[j]),
                "ci95": [float(lo[j]), float(hi[j])],
                "non_finite": 0,
            }
        )
    return out


def summarize_run(r: EpisodeResults, has_limits: bool) -> dict[str, Any]:


    """The ``summary`` of one row: bootstrap statistics of every metric over all episodes
    and over those that did not diverge, and the success, divergence, out-of-bounds and
    (with ``has_limits``) saturation rates."""
    n = r.metrics.shape[0]
    stats = bootstrap_summary(r.metrics)
    kept = ~r.diverged
    nd = int(kept.sum())
    out: dict[str, Any] = {
        "episodes": n,
        "metrics": dict(zip(METRIC_KEYS, stats)),
        "success_rate": float(r.success.mean()),
        "divergence_rate": float(r.diverged.mean()),
        "out_of_bounds_rate": float(r.out_of_bounds.mean()),
        "saturation_rate": (
            float(r.saturated.sum() / max(1, int(r.samples.sum())))
            if has_limits
            else None
        ),
        "not_diverged": {
            "episodes": nd,
            "metrics": (
                dict(zip(METRIC_KEYS, bootstrap_summary(r.metrics[kept]))) if nd else None
            ),
        },
    }
    return out
