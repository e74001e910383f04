"""Plots of an experiment (matplotlib, Agg): performance profiles per suite group and
learning curves with seed bands.

``profile_<suite>_<group>.png``
    One panel per metric: for every (trainer, mode), the fraction of (seed, episode)
    pairs whose per-episode reduction against ``opsmc_do`` exceeds tau [%]
    (:func:`~uuv_gym.commands.experiment.stats.performance_profile`), with its 95 %
    stratified-bootstrap band. A curve above another at every tau dominates it; the
    value at tau = 0 is the share of (seed, episode) pairs better than ``opsmc_do``.
``learning_curves.png``
    Episode return and IAE y_e per decision against training steps. Each seed's curve
    (its curve.csv, one point per finished training episode) is averaged in
    :data:`CURVE_BINS` equal bins of training steps; the line is the mean over the seeds
    of the binned values, the band the seeds' minimum to maximum (bins that some seed
    has no episode in are left out).

PNG files carry no timestamp, so the same numbers give the same bytes with the same
matplotlib.
"""

from __future__ import annotations

import io
from typing import Any, Mapping, Optional, Sequence

import numpy as np
from numpy.typing import NDArray

from uuv_gym.commands.experiment.stats import (
    PROFILE_TAUS,
    episode_reductions,
    performance_profile,
)
from uuv_gym.simulate import METRIC_KEYS, METRIC_LABELS

__all__ = ["CURVE_BINS", "binned_curve", "learning_curves_png", "profile_png"]

#: Bins of training steps of the learning curves.
CURVE_BINS = 40

_PNG_META = {"Software": None}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(fig: Any) -> bytes:
    plt = _pyplot()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, metadata=_PNG_META)
    plt.close(fig)
    return buf.getvalue()


def _line_style(label: str) -> dict[str, Any]:
    """Dashed and on top for SBX rows: SB3 and SBX with equal hyperparameters learn so
    alike that solid lines would hide one under the other."""
    sbx = label.startswith("sbx:")
    return {"ls": "--" if sbx else "-", "zorder": 3 if sbx else 2}


def profile_png(group: Mapping[str, Any], runs: Sequence[Mapping[str, Any]],
                baseline: Mapping[str, Any]) -> bytes:
    """The performance-profile figure of one suite group.

    Parameters
    ----------
    group : mapping
        A leaderboard group (``suite``, ``group``, ``rows``).
    runs : sequence of mapping
        The leaderboard's run records (per-episode evaluation).
    baseline : mapping
        The baseline's per-episode record of the group.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), sharey=True)
    taus = PROFILE_TAUS
    for ax, k in zip(axes.flat, METRIC_KEYS):
        for i, row in enumerate(group["rows"]):
            mine = [r for r in runs if r["label"] == row["label"]]
            x = np.asarray([r["evaluation"][group["suite"]][group["group"]][k]
                            for r in mine], dtype=np.float64)
            red = episode_reductions(x, baseline[k])
            prof, band = performance_profile(red, taus)
            color = f"C{i % 10}"
            ax.plot(taus, prof, color=color, **_line_style(row["label"]),
                    label=f"{row['label']} ({len(mine)} seeds)")
            ax.fill_between(taus, band[0], band[1], color=color, alpha=0.2, lw=0)
        ax.axvline(0.0, color="k", lw=0.6, ls=":")
        ax.set_title(METRIC_LABELS[k])
        ax.set_xlabel("reduction against opsmc_do, tau [%]")
        ax.set_xlim(taus[0], taus[-1])
        ax.set_ylim(0.0, 1.0)
        ax.grid(alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel("fraction of (seed, episode) > tau")
    axes.flat[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"Performance profiles: {group['suite']} / {group['group']} "
                 f"({group['episodes']} episodes)")
    fig.tight_layout()
    return _png(fig)


def binned_curve(rows: Sequence[Sequence[float]], col: int, total: float,
                 bins: int = CURVE_BINS) -> NDArray[np.float64]:
    """Mean of column ``col`` of a curve in ``bins`` equal bins of [0, total] training
    steps (NaN for a bin without a finished episode)."""
    out = np.full(bins, np.nan)
    if not rows or total <= 0:
        return out
    a = np.asarray(rows, dtype=np.float64)
    idx = np.clip((a[:, 0] / total * bins).astype(int), 0, bins - 1)
    for b in range(bins):
        sel = a[idx == b, col]
        sel = sel[np.isfinite(sel)]
        if sel.size:
            out[b] = float(sel.mean())
    return out


def learning_curves_png(curves: Mapping[str, Sequence[tuple[int, Sequence[Any]]]],
                        timesteps: Mapping[str, int]) -> Optional[bytes]:
    """The learning-curve figure.

    Parameters
    ----------
    curves : mapping
        ``<trainer>-<mode>`` -> list of (seed, curve rows).
    timesteps : mapping
        ``<trainer>-<mode>`` -> training steps of its runs.

    Returns
    -------
    bytes or None
        The PNG, or None when no run has a curve.
    """
    if not any(rows for runs in curves.values() for _, rows in runs):
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for i, (label, runs) in enumerate(curves.items()):
        total = float(timesteps[label])
        centers = (np.arange(CURVE_BINS) + 0.5) / CURVE_BINS * total
        color = f"C{i % 10}"
        for ax, col in ((axes[0], 1), (axes[1], 2)):
            m = np.vstack([binned_curve(rows, col, total) for _, rows in runs])
            ok = np.isfinite(m).all(axis=0)
            if not ok.any():
                continue
            ax.plot(centers[ok], m[:, ok].mean(axis=0), color=color, **_line_style(label),
                    label=f"{label} ({len(runs)} seeds)")
            ax.fill_between(centers[ok], m[:, ok].min(axis=0), m[:, ok].max(axis=0),
                            color=color, alpha=0.2, lw=0)
    for ax, title in ((axes[0], "episode return"), (axes[1], "IAE y_e per decision [m s]")):
        ax.set_xlabel("training steps")
        ax.set_ylabel(title)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("Learning curves: mean over seeds, band = min to max over seeds")
    fig.tight_layout()
    return _png(fig)
