"""Statistics of an experiment with rliable (Agarwal et al. 2021): score matrices,
IQM and mean with stratified-bootstrap intervals, the probability of improvement and
performance profiles.

Score matrices
--------------
For one suite group, one metric m (lower is better for all six) and one (trainer,
mode) with S seeds, let ``x[s, e]`` be seed s's metric on episode e (e = 1..E, the
group's episodes, the same for every run) and ``b[e]`` the ``opsmc_do`` baseline's.

Per-run change [%] (:func:`run_changes`), the score of the aggregates
    ``c[s] = 100 * (mean_e x[s, e] - mean_e b[e]) / mean_e b[e]``, the change of the
    run's episode mean against the baseline's episode mean on the same episodes (the
    bench's ``change_vs_opsmc_do_pct`` of that run). The score matrix of a (group,
    trainer-mode) is ``C[s, m] = c[s]`` of metric m: runs x the six metrics, each metric
    a column (rliable's task axis).
IQM and mean over seeds (:func:`aggregate_with_intervals`)
    Per column of ``C``: the IQM (``rliable.metrics.aggregate_iqm`` of the column, the
    25 % trimmed mean ``scipy.stats.trim_mean(c, 0.25)``, computed by
    :func:`iqm_columns`) and the mean, each with a 95 % stratified-bootstrap interval
    (``rliable.library.get_interval_estimates``, percentile method,
    :data:`BOOTSTRAP_REPS` resamples; the stratified bootstrap resamples the seeds
    within each column, so every metric's interval is the bootstrap of its own S
    scores). rliable draws its resamples from NumPy's global generator; it is seeded
    with :data:`BOOTSTRAP_SEED` before every (group, trainer-mode) estimate and restored
    afterwards, so the numbers are reproducible and do not depend on the order of the
    estimates. With fewer than 4 seeds the IQM trims nothing and equals the mean.
Probability of improvement (:func:`probability_of_improvement`)
    ``rliable.metrics.probability_of_improvement`` on per-episode metrics, with every
    episode a task: the runs' ``-x`` (S, E) against the baseline's ``-b`` (1, E) (negated
    because rliable's "improvement" is a higher score). Per episode it is the fraction
    of seeds whose metric is below the baseline's (ties count one half), averaged over
    the episodes: the probability that a random seed beats ``opsmc_do`` on a random
    episode of the group.
Performance profiles (:func:`performance_profile`)
    Per-episode reductions ``r[s, e] = 100 * (b[e] - x[s, e]) / b[e]`` [%] (the negated
    per-episode change; episodes with ``b[e] = 0`` are left out), an (S, E) matrix; the
    profile at tau is the fraction of (seed, episode) pairs with ``r > tau``
    (``rliable.library.create_performance_profile``, score distributions, at
    :data:`PROFILE_TAUS`), with a 95 % stratified-bootstrap band (the seeds resampled
    within every episode, :data:`PROFILE_REPS` resamples).

rliable is the optional extra ``stats`` (``pip install 'uuv-gym[stats]'``); it is
imported when the statistics are computed.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from types import ModuleType
from typing import Any, Iterator, Optional

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uuv_gym.commands.report import UserError

__all__ = [
    "BOOTSTRAP_REPS",
    "BOOTSTRAP_SEED",
    "CONFIDENCE",
    "PROFILE_REPS",
    "PROFILE_TAUS",
    "aggregate_with_intervals",
    "episode_reductions",
    "import_rliable",
    "iqm_columns",
    "performance_profile",
    "probability_of_improvement",
    "run_changes",
]

#: Bootstrap resamples of the IQM and mean intervals.
BOOTSTRAP_REPS = 5000
#: Bootstrap resamples of the performance profiles' bands.
PROFILE_REPS = 250
#: Seed of NumPy's global generator before every bootstrap (rliable uses it).
BOOTSTRAP_SEED = 20240
#: Interval coverage.
CONFIDENCE = 0.95
#: Thresholds of the performance profiles: reduction against opsmc_do [%].
PROFILE_TAUS: NDArray[np.float64] = np.linspace(-100.0, 100.0, 51)

STATS_MISSING = (
    "rliable is not installed; install the extra with: pip install 'uuv-gym[stats]' "
    "(rliable>=1.2 with arch<8 and pandas<3)"
)


def import_rliable() -> tuple[ModuleType, ModuleType]:
    """``(rliable.library, rliable.metrics)``, or a :class:`UserError` saying how to
    install them."""
    try:
        from rliable import library, metrics
    except ImportError:
        raise UserError(STATS_MISSING) from None
    return library, metrics


@contextlib.contextmanager
def seeded_global_rng(seed: int = BOOTSTRAP_SEED) -> Iterator[None]:
    """Seeds NumPy's global generator (which rliable's bootstrap draws from) and
    restores its previous state afterwards."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def run_changes(x: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Per-run change of the episode mean against the baseline's [%].

    Parameters
    ----------
    x : array, shape (S, E)
        Per-seed, per-episode metric.
    b : array, shape (E,)
        The baseline's metric on the same episodes.

    Returns
    -------
    ndarray, shape (S,)
        ``100 * (x.mean(1) - b.mean()) / b.mean()``; NaN where the baseline's mean is 0.
    """
    xs = np.asarray(x, dtype=np.float64)
    bm = float(np.mean(np.asarray(b, dtype=np.float64)))
    if bm == 0.0:
        return np.full(xs.shape[0], np.nan)
    out: NDArray[np.float64] = (xs.mean(axis=1) - bm) / bm * 100.0
    return out


def iqm_columns(scores: ArrayLike) -> NDArray[np.float64]:
    """The interquartile mean of every column: ``rliable.metrics.aggregate_iqm`` of the
    column (``scipy.stats.trim_mean(column, 0.25)``: the mean after dropping
    ``floor(S / 4)`` values at each end), vectorised over the columns (scipy's wrapper
    costs a millisecond per call, which the bootstrap's thousands of calls feel).

    Parameters
    ----------
    scores : array, shape (S, M)
        S >= 1 runs of M columns.
    """
    x = np.sort(np.asarray(scores, dtype=np.float64), axis=0)
    n = x.shape[0]
    cut = int(0.25 * n)
    out: NDArray[np.float64] = x[cut : n - cut].mean(axis=0)
    return out


def aggregate_with_intervals(
    changes: ArrayLike, reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED
) -> list[dict[str, Any]]:
    """IQM and mean over runs of every column of per-run scores, each with a
    stratified-bootstrap 95 % interval.

    Parameters
    ----------
    changes : array, shape (S,) or (S, M)
        Per-run scores of M metrics (a vector is one metric). The columns are rliable's
        tasks: the stratified bootstrap resamples the runs of each column; the IQM and
        mean are taken per column.
    reps : int
        Bootstrap resamples.
    seed : int
        Seed of the global generator for this estimate.

    Returns
    -------
    list of dict
        Per column: ``iqm``, ``iqm_ci95`` ([low, high]), ``mean``, ``mean_ci95`` and
        ``runs`` (S); the statistics are ``None`` for a column with a non-finite score
        (a baseline mean of 0).
    """
    c = np.asarray(changes, dtype=np.float64)
    if c.ndim == 1:
        c = c[:, None]
    if c.ndim != 2:
        raise ValueError(f"changes has shape {c.shape}; expected (S,) or (S, M)")
    runs, m = c.shape
    out: list[dict[str, Any]] = [
        {"iqm": None, "iqm_ci95": None, "mean": None, "mean_ci95": None, "runs": runs}
        for _ in range(m)
    ]
    cols = [j for j in range(m) if runs > 0 and np.isfinite(c[:, j]).all()]
    if not cols:
        return out
    rly, _ = import_rliable()
    k = len(cols)

    def per_column(scores: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.concatenate([iqm_columns(scores), scores.mean(axis=0)])

    with seeded_global_rng(seed), warnings.catch_warnings():
        # arch warns when every resample is the same (one seed, or equal scores).
        warnings.simplefilter("ignore")
        point, interval = rly.get_interval_estimates(
            {"x": c[:, cols]}, per_column, reps=reps, confidence_interval_size=CONFIDENCE
        )
    p, ci = point["x"], interval["x"]
    for i, j in enumerate(cols):
        out[j] = {
            "iqm": float(p[i]),
            "iqm_ci95": [float(ci[0, i]), float(ci[1, i])],
            "mean": float(p[k + i]),
            "mean_ci95": [float(ci[0, k + i]), float(ci[1, k + i])],
            "runs": runs,
        }
    return out


def probability_of_improvement(x: ArrayLike, b: ArrayLike) -> Optional[float]:
    """Probability that a seed's per-episode metric is lower than the baseline's.

    Parameters
    ----------
    x : array, shape (S, E)
        Per-seed, per-episode metric.
    b : array, shape (E,)
        The baseline's metric on the same episodes.

    Returns
    -------
    float or None
        ``rliable.metrics.probability_of_improvement(-x, -b[None])``: per episode the
        fraction of seeds below the baseline (ties one half), averaged over episodes;
        ``None`` for non-finite input.
    """
    xs = np.asarray(x, dtype=np.float64)
    bs = np.asarray(b, dtype=np.float64).reshape(1, -1)
    if xs.ndim != 2 or xs.shape[1] != bs.shape[1]:
        raise ValueError(f"x has shape {xs.shape}; expected (S, {bs.shape[1]})")
    if xs.size == 0 or not (np.isfinite(xs).all() and np.isfinite(bs).all()):
        return None
    _, metrics = import_rliable()
    v = float(metrics.probability_of_improvement(-xs, -bs))
    return v if math.isfinite(v) else None


def episode_reductions(x: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Per-episode reductions against the baseline, ``100 * (b - x) / b`` [%], for the
    episodes whose baseline metric is not 0 (an (S, E') matrix)."""
    xs = np.asarray(x, dtype=np.float64)
    bs = np.asarray(b, dtype=np.float64)
    keep = bs != 0.0
    out: NDArray[np.float64] = (bs[keep] - xs[:, keep]) / bs[keep] * 100.0
    return out


def performance_profile(
    reductions: ArrayLike,
    taus: ArrayLike = PROFILE_TAUS,
    reps: int = PROFILE_REPS,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The score-distribution profile of per-episode reductions, with its band.

    Parameters
    ----------
    reductions : array, shape (S, E)
        From :func:`episode_reductions`.
    taus : array
        Thresholds [%].
    reps : int
        Bootstrap resamples of the band.
    seed : int
        Seed of the global generator.

    Returns
    -------
    profile : ndarray, shape (len(taus),)
        Fraction of (seed, episode) pairs with a reduction above tau.
    band : ndarray, shape (2, len(taus))
        95 % interval (low, high) at every tau.
    """
    r = np.asarray(reductions, dtype=np.float64)
    t = np.asarray(taus, dtype=np.float64)
    if r.size == 0:
        nan = np.full(t.shape, np.nan)
        return nan, np.vstack([nan, nan])
    rly, _ = import_rliable()
    with seeded_global_rng(seed), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prof, band = rly.create_performance_profile(
            {"x": r}, t, reps=reps, confidence_interval_size=CONFIDENCE
        )
    return np.asarray(prof["x"], dtype=np.float64), np.asarray(band["x"], dtype=np.float64)
