"""Paper-style figures of closed-loop runs (Liu, Zhang, Zhang 2024, Figs. 4-19).

Every plotting function takes :class:`uuv_gym.SimResult` objects and returns a
:class:`matplotlib.figure.Figure` rendered by the Agg canvas; pyplot is never imported,
so the functions work headless, do not touch global backend state and leak no figures.
matplotlib is an optional dependency (extra ``plot``) and is imported only by this
module, never by the core package.

Multi-run functions take a mapping ``controller -> SimResult`` with controller names of
:data:`uuv_gym.CONTROLLERS` (``"smc"``, ``"smc_do"``, ``"opsmc_do"``); other keys are
plotted too, with default colours. A run that left the validity envelope (``diverged``)
is drawn over its recorded samples, its last sample is marked with a cross and its
divergence time with a dotted vertical line.

Examples
--------
>>> import uuv_gym
>>> from uuv_gym.commands import plots
>>> runs = {c: uuv_gym.simulate("paper-line", c, t_final=50.0) for c in uuv_gym.CONTROLLERS}
>>> fig = plots.plot_errors(runs)
>>> fig.savefig("errors.png")  # doctest: +SKIP
"""

from __future__ import annotations

import io

from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence, Union, cast

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.patches import Rectangle
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.axes3d import Axes3D
from numpy.typing import ArrayLike, NDArray

from uuv_gym.commands.report import atomic_write
from uuv_gym.simulate import SimResult

__all__ = [
    "COLORS",
    "LABELS",
    "CASE_FIGURES",
    "plot_track_3d",
    "plot_track_xy",
    "plot_errors",
    "plot_heading_speed",
    "plot_velocities",
    "plot_inputs",
    "plot_disturbance",
    "plot_estimation_error",
    "plot_sweep_heatmap",
    "save_case_figures",
    "save_figure",
]

F64 = NDArray[np.float64]
Runs = Mapping[str, SimResult]

#: Line colours as in the paper: OPSMC+DO red, SMC+DO blue, SMC green, reference black.
COLORS: dict[str, str] = {
    "opsmc_do": "tab:red",
    "smc_do": "tab:blue",
    "smc": "tab:green",
    "reference": "black",
}
#: Display names of the controllers.
LABELS: dict[str, str] = {"opsmc_do": "OPSMC+DO", "smc_do": "SMC+DO", "smc": "SMC"}
#: Line styles: OPSMC+DO dashed on top, so that it does not hide the nearly equal SMC+DO.
_STYLES: dict[str, str] = {"opsmc_do": "--", "smc_do": "-", "smc": "-"}
#: Drawing order (later is on top).
_ORDER: tuple[str, ...] = ("smc", "smc_do", "opsmc_do")
_CASE_TITLES: dict[str, str] = {
    "paper-line": "Case 1, straight line",
    "paper-curve": "Case 2, curve",
}


def _figure(
    nrows: int = 1, ncols: int = 1, figsize: tuple[float, float] = (8.0, 6.0)
) -> Figure:
    """Create a figure attached to an Agg canvas (no pyplot)."""
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _axes_grid(fig: Figure, nrows: int, ncols: int = 1, sharex: bool = True) -> list[Axes]:
    """Return the ``nrows x ncols`` axes of ``fig`` as a flat list (row-major)."""
    grid = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)
    return [cast(Axes, ax) for ax in np.asarray(grid).ravel()]


def _ordered(runs: Runs) -> list[tuple[str, SimResult]]:
    """Runs in drawing order: known controllers first (SMC, SMC+DO, OPSMC+DO)."""
    known = [(c, runs[c]) for c in _ORDER if c in runs]
    other = [(c, r) for c, r in runs.items() if c not in _ORDER]
    return known + other


def _label(controller: str, result: SimResult) -> str:
    """Legend label, with the divergence time for a run that left the envelope."""
    name = LABELS.get(controller, controller)
    if result.diverged:
        return f"{name} (diverged at t = {result.t_end:.1f} s)"
    return name


def _style(controller: str) -> dict[str, Any]:
    """Keyword arguments for ``Axes.plot`` of one controller's line."""
    style: dict[str, Any] = {"linestyle": _STYLES.get(controller, "-"), "linewidth": 1.1}
    if controller in COLORS:
        style["color"] = COLORS[controller]
    return style


def _reference_run(runs: Runs) -> SimResult:
    """The longest run (its ``p_d`` covers the whole reference)."""
    if not runs:
        raise ValueError("runs: at least one SimResult is needed")
    return max(runs.values(), key=len)


def _mark_divergence(ax: Axes, controller: str, result: SimResult) -> None:
    """Draw a dotted vertical line at the divergence time of ``result`` (if any)."""
    if result.diverged:
        ax.axvline(result.t_end, color=COLORS.get(controller, "gray"), linestyle=":",
                   linewidth=1.0)


def _wrap(angle: ArrayLike) -> F64:
    """Wrap angles to (-pi, pi]."""
    a = np.asarray(angle, dtype=np.float64)
    return np.asarray(np.pi - np.mod(np.pi - a, 2.0 * np.pi), dtype=np.float64)


def _suptitle(fig: Figure, title: Optional[str]) -> None:
    if title:
        fig.suptitle(title)


def plot_track_3d(runs: Runs, title: Optional[str] = None) -> Figure:
    """3-D track of each run against the reference (paper Figs. 4 and 12).

    Parameters
    ----------
    runs : mapping of str to SimResult
        Controller name -> run of the same scenario.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        Depth axis pointing down (z is positive down).
    """
    fig = _figure(figsize=(8.0, 6.5))
    ax = cast(Axes3D, fig.add_subplot(projection="3d"))
    ref = _reference_run(runs)
    ax.plot(ref.p_d[:, 0], ref.p_d[:, 1], ref.p_d[:, 2], color=COLORS["reference"],
            linewidth=1.4, label="reference")
    for controller, r in _ordered(runs):
        if len(r) == 0:
            continue
        ax.plot(r.state[:, 0], r.state[:, 1], r.state[:, 2], label=_label(controller, r),
                **_style(controller))
        if r.diverged:
            ax.scatter([r.state[-1, 0]], [r.state[-1, 1]], [r.state[-1, 2]], marker="x",
                       s=60, color=COLORS.get(controller, "gray"))
    ax.set_xlabel("x (north) [m]")
    ax.set_ylabel("y (east) [m]")
    ax.set_zlabel("z (depth) [m]")
    ax.invert_zaxis()
    ax.legend(loc="upper left")
    _suptitle(fig, title)
    return fig


def plot_track_xy(runs: Runs, title: Optional[str] = None) -> Figure:
    """Track projected onto the horizontal plane (paper Figs. 5 and 13).

    Parameters
    ----------
    runs : mapping of str to SimResult
        Controller name -> run of the same scenario.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = _figure(figsize=(8.0, 6.0))
    (ax,) = _axes_grid(fig, 1)
    ref = _reference_run(runs)
    ax.plot(ref.p_d[:, 0], ref.p_d[:, 1], color=COLORS["reference"], linewidth=1.4,
            label="reference")
    for controller, r in _ordered(runs):
        if len(r) == 0:
            continue
        ax.plot(r.state[:, 0], r.state[:, 1], label=_label(controller, r),
                **_style(controller))
        if r.diverged:
            ax.plot([r.state[-1, 0]], [r.state[-1, 1]], marker="x", markersize=8,
                    color=COLORS.get(controller, "gray"), linestyle="none")
    ax.plot([ref.state[0, 0]], [ref.state[0, 1]], marker="o", color="gray",
            linestyle="none", label="initial position")
    ax.set_xlabel("x (north) [m]")
    ax.set_ylabel("y (east) [m]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    _suptitle(fig, title)
    return fig


def _time_series(
    runs: Runs,
    series: Sequence[tuple[str, Callable[[SimResult], F64]]],
    title: Optional[str],
    figsize: tuple[float, float] = (9.0, 8.0),
) -> Figure:
    """One panel per ``(ylabel, extractor)`` with every run drawn against time."""
    fig = _figure(figsize=figsize)
    axes = _axes_grid(fig, len(series))
    for ax, (ylabel, extract) in zip(axes, series):
        for controller, r in _ordered(runs):
            ax.plot(r.t, extract(r), label=_label(controller, r),
                    **_style(controller))
            _mark_divergence(ax, controller, r)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("t [s]")
    _suptitle(fig, title)
    return fig


def plot_errors(runs: Runs, title: Optional[str] = None) -> Figure:
    """Tracking errors x_e, y_e, z_e against time (paper Figs. 6 and 14).

    Parameters
    ----------
    runs : mapping of str to SimResult
        Controller name -> run of the same scenario.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    return _time_series(
        runs,
        [
            ("x_e [m]", lambda r: r.xe),
            ("y_e [m]", lambda r: r.ye),
            ("z_e [m]", lambda r: r.ze),
        ],
        title,
    )


def plot_heading_speed(runs: Runs, title: Optional[str] = None) -> Figure:
    """Virtual heading and speed against the actual ones (paper Figs. 7 and 15).

    One column per run. Top: the heading reference the controller used (``psi_ref``,
    the command-filter state), the raw guidance output ``psi_d`` and the actual ``psi``,
    in degrees; ``psi`` and ``psi_ref`` are continuous (unwrapped), the raw ``psi_d`` is
    wrapped consistently onto ``psi_ref`` (``psi_ref + wrap(psi_d - psi_ref)``).
    Bottom: ``u_ref``, raw ``u_d`` and actual ``u``.

    Parameters
    ----------
    runs : mapping of str to SimResult
        Controller name -> run of the same scenario.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ordered = _ordered(runs)
    ncols = max(len(ordered), 1)
    fig = _figure(figsize=(4.5 * ncols, 6.5))
    grid = fig.subplots(2, ncols, sharex=True, squeeze=False)
    for col, (controller, r) in enumerate(ordered):
        ax_h = cast(Axes, grid[0, col])
        ax_u = cast(Axes, grid[1, col])
        color = COLORS.get(controller, "tab:purple")
        psi_raw = r.psi_ref + _wrap(r.psi_d - r.psi_ref)
        ax_h.plot(r.t, np.degrees(psi_raw), color="tab:orange", linewidth=0.9,
                  label="psi_d (raw guidance)")
        ax_h.plot(r.t, np.degrees(r.psi_ref), color="black", linestyle="--",
                  linewidth=1.1, label="psi_ref (filtered)")
        ax_h.plot(r.t, np.degrees(r.state[:, 3]), color=color, linewidth=1.1,
                  label="psi (actual)")
        ax_u.plot(r.t, r.u_d, color="tab:orange", linewidth=0.9,
                  label="u_d (raw guidance)")
        ax_u.plot(r.t, r.u_ref, color="black", linestyle="--", linewidth=1.1,
                  label="u_ref (filtered)")
        ax_u.plot(r.t, r.state[:, 4], color=color, linewidth=1.1, label="u (actual)")
        for ax in (ax_h, ax_u):
            _mark_divergence(ax, controller, r)
            ax.grid(True, alpha=0.3)
        ax_h.set_title(_label(controller, r), fontsize="medium")
        ax_u.set_xlabel("t [s]")
        if col == 0:
            ax_h.set_ylabel("heading [deg]")
            ax_u.set_ylabel("surge speed [m/s]")
            ax_h.legend(loc="best", fontsize="small")
            ax_u.legend(loc="best", fontsize="small")
    _suptitle(fig, title)
    return fig


def plot_velocities(runs: Runs, title: Optional[str] = None) -> Figure:
    """Body velocities u, v, w and yaw rate r (paper Figs. 8 and 16).

    Parameters
    ----------
    runs : mapping of str to SimResult
        Controller name -> run of the same scenario.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        ``r`` in deg/s.
    """
    return _time_series(
        runs,
        [
            ("u [m/s]", lambda r: r.state[:, 4]),
            ("v [m/s]", lambda r: r.state[:, 5]),
            ("w [m/s]", lambda r: r.state[:, 6]),
            ("r [deg/s]", lambda r: np.degrees(r.state[:, 7])),
        ],
        title,
        figsize=(9.0, 9.0),
    )


def plot_inputs(runs: Runs, title: Optional[str] = None) -> Figure:
    """Applied inputs tau_u, tau_r, tau_w (paper Figs. 9 and 17).

    Parameters
    ----------
    runs : mapping of str to SimResult
        Controller name -> run of the same scenario.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    return _time_series(
        runs,
        [
            ("tau_u [N]", lambda r: r.tau[:, 0]),
            ("tau_r [N m]", lambda r: r.tau[:, 1]),
            ("tau_w [N]", lambda r: r.tau[:, 2]),
        ],
        title,
    )


_DISTURBANCE_LABELS: tuple[str, ...] = ("f_u [N]", "f_v [N]", "f_w [N]", "f_r [N m]")


def plot_disturbance(result: SimResult, title: Optional[str] = None) -> Figure:
    """True disturbance f against the observer estimate fhat (paper Figs. 10 and 18).

    Parameters
    ----------
    result : SimResult
        One run (the paper shows OPSMC+DO).
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = _figure(figsize=(9.0, 9.0))
    axes = _axes_grid(fig, 4)
    for i, ax in enumerate(axes):
        ax.plot(result.t, result.f[:, i], color="tab:red", linewidth=1.2, label="actual f")
        ax.plot(result.t, result.fhat[:, i], color="tab:blue", linestyle="--",
                linewidth=1.1, label="estimate fhat")
        ax.set_ylabel(_DISTURBANCE_LABELS[i])
        ax.grid(True, alpha=0.3)
        _mark_divergence(ax, "", result)
    axes[0].legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("t [s]")
    _suptitle(fig, title)
    return fig


def plot_estimation_error(result: SimResult, title: Optional[str] = None) -> Figure:
    """Disturbance estimation error f - fhat (paper Figs. 11 and 19).

    Parameters
    ----------
    result : SimResult
        One run (the paper shows OPSMC+DO).
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = _figure(figsize=(9.0, 9.0))
    axes = _axes_grid(fig, 4)
    err = result.f - result.fhat
    for i, ax in enumerate(axes):
        ax.plot(result.t, err[:, i], color="tab:purple", linewidth=1.0)
        ax.axhline(0.0, color="black", linewidth=0.6)
        ax.set_ylabel("error " + _DISTURBANCE_LABELS[i])
        ax.grid(True, alpha=0.3)
        _mark_divergence(ax, "", result)
    axes[-1].set_xlabel("t [s]")
    _suptitle(fig, title)
    return fig


def plot_sweep_heatmap(
    w2: Sequence[float],
    w3: Sequence[float],
    values: ArrayLike,
    diverged: Optional[ArrayLike] = None,
    title: Optional[str] = None,
    colorbar_label: str = "IAE y_e change vs SMC+DO [%]",
    highlight: Optional[tuple[float, float]] = (0.2, 0.002),
) -> Figure:
    """Heatmap of a sweep quantity over the OPSMC weight grid.

    Parameters
    ----------
    w2, w3 : sequence of float
        Grid values of w2/w1 (rows) and w3/w1 (columns).
    values : array_like, shape (len(w2), len(w3))
        Quantity per grid point (e.g. percent change); NaN cells are left blank.
    diverged : array_like of bool, same shape, optional
        Cells to mark as diverged.
    title : str, optional
        Axes title.
    colorbar_label : str
        Label of the colour bar.
    highlight : (w2, w3), optional
        Grid point ``(w2/w1, w3/w1)`` to outline (default: the default weights 0.2,
        0.002), if it is on the grid.

    Returns
    -------
    matplotlib.figure.Figure
        Diverging colour map centred on 0 (blue = lower than SMC+DO, red = higher) on a
        symmetric ``sign(v) log10(1 + |v|)`` scale, so that changes of 0.1 % and of
        100 % are both visible; each cell is annotated with its value.
    """
    vals = np.asarray(values, dtype=np.float64)
    if vals.shape != (len(w2), len(w3)):
        raise ValueError(
            f"values: shape {vals.shape} does not match the grid ({len(w2)}, {len(w3)})"
        )
    div = (np.zeros(vals.shape, dtype=bool) if diverged is None
           else np.asarray(diverged, dtype=bool))
    fig = _figure(figsize=(1.15 * len(w3) + 3.2, 0.75 * len(w2) + 2.0))
    (ax,) = _axes_grid(fig, 1)
    shown = np.sign(vals) * np.log10(1.0 + np.abs(vals))
    finite = np.abs(shown[np.isfinite(shown)])
    limit = float(max(finite.max(), 0.05)) if finite.size else 1.0
    image = ax.imshow(np.ma.masked_invalid(shown), cmap="RdBu_r", vmin=-limit, vmax=limit,
                      aspect="auto", origin="lower")
    for i in range(vals.shape[0]):
        for j in range(vals.shape[1]):
            if div[i, j]:
                text = "diverged"
            elif np.isfinite(vals[i, j]):
                text = f"{vals[i, j]:+.3g}"
            else:
                text = "n/a"
            dark = bool(np.isfinite(shown[i, j]) and abs(shown[i, j]) > 0.6 * limit)
            ax.text(j, i, text, ha="center", va="center", fontsize="small",
                    color="white" if dark else "black")
    xlabel = "w3 / w1"
    if highlight is not None and highlight[0] in w2 and highlight[1] in w3:
        i, j = list(w2).index(highlight[0]), list(w3).index(highlight[1])
        ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1.0, 1.0, fill=False, edgecolor="black",
                               linewidth=2.0))
        xlabel += (f"    (outlined: w2/w1 = {highlight[0]:g}, w3/w1 = {highlight[1]:g}, "
                   "the default weights)")
    ax.set_xticks(range(len(w3)), [f"{v:g}" for v in w3])
    ax.set_yticks(range(len(w2)), [f"{v:g}" for v in w2])
    ax.set_xlabel(xlabel)
    ax.set_ylabel("w2 / w1")
    cbar = fig.colorbar(image, ax=ax)
    ticks = np.array([-1000.0, -100.0, -10.0, -1.0, 0.0, 1.0, 10.0, 100.0, 1000.0])
    positions = np.sign(ticks) * np.log10(1.0 + np.abs(ticks))
    keep = np.abs(positions) <= limit + 1e-12
    cbar.set_ticks(list(positions[keep]),
                   labels=[("0" if t == 0 else f"{t:+g}") for t in ticks[keep]])
    cbar.set_label(colorbar_label + " (log-scaled)")
    if title:
        ax.set_title(title)
    return fig


#: Per-case figures: file stem -> (what it shows, paper figure numbers line/curve).
CASE_FIGURES: dict[str, tuple[str, tuple[int, int]]] = {
    "track3d": ("3-D track", (4, 12)),
    "track_xy": ("track in the xy plane", (5, 13)),
    "errors": ("tracking errors", (6, 14)),
    "heading_speed": ("virtual heading and speed", (7, 15)),
    "velocities": ("velocities", (8, 16)),
    "inputs": ("control inputs", (9, 17)),
    "disturbance": ("disturbance and its estimate (OPSMC+DO)", (10, 18)),
    "estimation_error": ("disturbance estimation error (OPSMC+DO)", (11, 19)),
}


def save_figure(fig: Figure, path: Union[str, Path], dpi: int = 110) -> Path:
    """Save ``fig`` as ``path`` (format from the suffix, PNG without one) and return the
    path. The file is written atomically (a temporary file in the same directory, fsync,
    rename), so an interrupted save leaves no partial image.

    Raises
    ------
    uuv_gym.commands.report.UserError
        If the file cannot be written (a ``ValueError``).
    """
    out = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=out.suffix.lstrip(".").lower() or "png", dpi=dpi)
    atomic_write(out, buf.getvalue())
    return out


def save_case_figures(
    runs: Runs,
    out_dir: Union[str, Path],
    case: str,
    dpi: int = 110,
    estimate_of: str = "opsmc_do",
) -> list[Path]:
    """Write the eight paper-style figures of one case as ``<case>_<stem>.png``.

    Parameters
    ----------
    runs : mapping of str to SimResult
        Controller name -> run of scenario ``case``.
    out_dir : str or Path
        Output directory (created if missing).
    case : str
        Scenario name; used in file names and titles.
    dpi : int, default 110
        Resolution.
    estimate_of : str, default "opsmc_do"
        Controller whose observer estimate the disturbance figures show (falls back to
        the longest run if missing).

    Returns
    -------
    list of Path
        The written files, in the order of :data:`CASE_FIGURES`.
    """
    observer_run = runs[estimate_of] if estimate_of in runs else _reference_run(runs)
    observer_name = LABELS.get(estimate_of, estimate_of) if estimate_of in runs else ""
    case_title = _CASE_TITLES.get(case, case)
    index = 1 if case == "paper-curve" else 0
    makers: dict[str, Callable[[str], Figure]] = {
        "track3d": lambda t: plot_track_3d(runs, t),
        "track_xy": lambda t: plot_track_xy(runs, t),
        "errors": lambda t: plot_errors(runs, t),
        "heading_speed": lambda t: plot_heading_speed(runs, t),
        "velocities": lambda t: plot_velocities(runs, t),
        "inputs": lambda t: plot_inputs(runs, t),
        "disturbance": lambda t: plot_disturbance(observer_run, t),
        "estimation_error": lambda t: plot_estimation_error(observer_run, t),
    }
    written: list[Path] = []
    for stem, (what, numbers) in CASE_FIGURES.items():
        what_shown = what.replace("(OPSMC+DO)", f"({observer_name})") if observer_name \
            else what.replace(" (OPSMC+DO)", "")
        title = f"{case_title}: {what_shown}"
        if case in _CASE_TITLES:
            title += f" (cf. paper Fig. {numbers[index]})"
        fig = makers[stem](title)
        written.append(save_figure(fig, Path(out_dir) / f"{case}_{stem}.png", dpi=dpi))
    return written
