"""The bench's outputs: results.json (deterministic), results.csv, results.md and the box
plots, written all or none."""

from __future__ import annotations

import platform
import re
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from uuv_gym import _core
from uuv_gym.commands.bench.running import ControllerSpec, EpisodeResults
from uuv_gym.commands.bench.statistics import (
    BOOTSTRAP_RESAMPLES,
    BOOTSTRAP_SEED,
    CONFIDENCE,
    summarize_run,
)
from uuv_gym.commands.bench.suites import (
    CLASSICAL_DECISION_PERIOD,
    SUCCESS_MAX_CROSS_TRACK,
    SUCCESS_MAX_DEPTH_ERROR,
    ZERO_DECISION_PERIOD,
    Group,
    Suite,
    core_config,
    format_value,
    plain,
)
from uuv_gym.commands.report import (
    OutputDir,
    csv_text,
    fmt_g,
    fmt_pct,
    json_text,
    markdown_table,
    percent_change,
)
from uuv_gym.simulate import METRIC_KEYS, METRIC_TITLES

__all__ = [
    "CSV_COLUMNS",
    "FORMAT",
    "build_report",
    "format_csv",
    "format_markdown",
    "safe_name",
    "stage_outputs",
    "versions",
    "write_outputs",
]

#: Format tag of results.json.
FORMAT = "uuv-gym-bench/1"


def episodes_json(group: Group, r: EpisodeResults) -> dict[str, Any]:
    """Per-episode seeds, metrics, outcome and end state of one row, as lists (the
    ``episodes`` entry of a run in results.json)."""
    d: dict[str, Any] = {"seed": group.seeds}
    for j, k in enumerate(METRIC_KEYS):
        d[k] = r.metrics[:, j].tolist()
    d["diverged"] = r.diverged.tolist()
    d["out_of_bounds"] = r.out_of_bounds.tolist()
    d["success"] = r.success.tolist()
    d["t_end"] = r.t_end.tolist()
    for j, k in enumerate(("final_xe", "final_ye", "final_ze")):
        d[k] = r.final_errors[:, j].tolist()
    d["saturated_samples"] = r.saturated.tolist()
    d["samples"] = r.samples.tolist()
    return d


def versions(with_policy: bool) -> dict[str, str]:
    """Versions of everything a run's numbers depend on."""
    import gymnasium

    import uuv_gym

    v = {
        "uuv_gym": uuv_gym.__version__,
        "core": _core.__version__,
        "numpy": np.__version__,
        "gymnasium": gymnasium.__version__,
        "python": platform.python_version(),
    }
    if with_policy:
        import stable_baselines3
        import torch

        v["stable_baselines3"] = stable_baselines3.__version__
        v["torch"] = str(torch.__version__)
    return v


def build_report(
    suite: Suite,
    specs: Sequence[ControllerSpec],
    results: Sequence[Sequence[EpisodeResults]],
    args: Optional[Mapping[str, Any]] = None,
) -> dict[str, Any]:
    """The content of results.json (deterministic: no timings).

    Parameters
    ----------
    suite : Suite
        The suite that was run (after overrides).
    specs : sequence of ControllerSpec
        The rows.
    results : list of list of EpisodeResults
        From :func:`run_suite`.
    args : mapping, optional
        The command's arguments to record (``suite``, ``controllers``, ``policy``,
        ``episodes``, ``seed``).
    """
    args = dict(args or {})
    groups = []
    for g, row in zip(suite.groups, results):
        has_limits = g.resolved_env().get("tau_limits") is not None
        runs = []
        summaries = [summarize_run(r, has_limits) for r in row]
        ref = next(
            (s for sp, s in zip(specs, summaries) if sp.label == "opsmc_do"), None
        )
        for sp, r, s in zip(specs, row, summaries):
            for k in METRIC_KEYS:
                s["metrics"][k]["change_vs_opsmc_do_pct"] = (
                    None
                    if ref is None
                    else percent_change(s["metrics"][k]["mean"], ref["metrics"][k]["mean"])
                )
            cfg = core_config(g, sp.config)
            runs.append(
                {
                    "controller": sp.label,
                    "spec": sp.info,
                    "mode": sp.mode,
                    "config": plain(cfg),
                    "decisions": r.decisions,
                    "summary": s,
                    "episodes": episodes_json(g, r),
                }
            )
        groups.append(
            {
                "name": g.name,
                "episodes": g.episodes,
                "seed": g.seed,
                "duration": g.duration,
                "env": g.resolved_env(),
                "runs": runs,
            }
        )
    return {
        "format": FORMAT,
        "command": command_line(args),
        "args": args,
        "versions": versions(any(sp.kind == "policy" for sp in specs)),
        "settings": {
            "success_max_cross_track": SUCCESS_MAX_CROSS_TRACK,
            "success_max_depth_error": SUCCESS_MAX_DEPTH_ERROR,
            "classical_decision_period": CLASSICAL_DECISION_PERIOD,
            "zero_decision_period": ZERO_DECISION_PERIOD,
            "bootstrap_resamples": BOOTSTRAP_RESAMPLES,
            "bootstrap_seed": BOOTSTRAP_SEED,
            "confidence": CONFIDENCE,
            "metrics": list(METRIC_KEYS),
        },
        "suite": suite.to_dict(),
        "groups": groups,
    }


def command_line(args: Mapping[str, Any]) -> str:


    """The command that reproduces a run, from its recorded arguments."""
    parts = ["uuv-gym", "bench", "--suite", str(args.get("suite", "?"))]
    ctrl = args.get("controllers")
    if ctrl is not None:
        parts += ["--controllers", ",".join(ctrl) if ctrl else "''"]
    for p in args.get("policy") or []:
        parts += ["--policy", str(p)]
    if args.get("episodes") is not None:
        parts += ["--episodes", str(args["episodes"])]
    parts += ["--seed", str(args.get("seed", 0))]
    return " ".join(parts)


# -- outputs -----------------------------------------------------------------------------


def _rate(rate: float, n: int) -> str:
    return f"{rate * 100:.0f} % ({int(round(rate * n))}/{n})"


def _mean_cell(m: Mapping[str, Any]) -> str:
    """``mean [low, high]``."""
    return f"{fmt_g(m['mean'])} [{fmt_g(m['ci95'][0])}, {fmt_g(m['ci95'][1])}]"


def format_markdown(report: Mapping[str, Any]) -> str:
    """results.md: per group, a table of means [95 % CI] and rates, one of medians and
    changes against opsmc_do, and (when episodes diverged) one of means over the
    episodes that did not diverge."""
    s = report["suite"]
    v = report["versions"]
    st = report["settings"]
    lines = [
        f"# uuv-gym bench: suite `{s['name']}`",
        "",
        s["description"],
        "",
        f"Command: `{report['command']}`  ",
        "Versions: " + ", ".join(f"{k} {val}" for k, val in v.items()) + "  ",
        f"Success: not diverged, within the termination bounds, final |y_e| <= "
        f"{st['success_max_cross_track']:g} m and |z_e| <= {st['success_max_depth_error']:g} "
        f"m. Intervals: 95 % bootstrap of the mean ({st['bootstrap_resamples']} resamples). "
        "Diverged and out-of-bounds episodes count with their metrics up to their end.",
        "",
    ]
    titles = [METRIC_TITLES[k] for k in METRIC_KEYS]
    for g in report["groups"]:
        env = ", ".join(f"{k}={format_value(val)}" for k, val in g["env"].items())
        n_ep = g["episodes"]
        seeds = (
            f"seed {g['seed']}" if n_ep == 1 else f"seeds {g['seed']}..{g['seed'] + n_ep - 1}"
        )
        lines += [
            f"## {g['name']}",
            "",
            f"{n_ep} episode{'s' if n_ep != 1 else ''} x {g['duration']:g} s, {seeds}; {env}",
            "",
        ]
        sat = any(r["summary"]["saturation_rate"] is not None for r in g["runs"])
        head = ["controller"] + titles + ["success", "diverged", "out of bounds"]
        if sat:
            head.append("saturated")
        lines += ["Mean [95 % CI] over all episodes:", ""]
        rows: list[list[str]] = []
        for r in g["runs"]:
            sm = r["summary"]
            n = sm["episodes"]
            cells = [f"`{r['controller']}`"]
            cells += [_mean_cell(sm["metrics"][k]) for k in METRIC_KEYS]
            cells += [
                _rate(sm["success_rate"], n),
                _rate(sm["divergence_rate"], n),
                _rate(sm["out_of_bounds_rate"], n),
            ]
            if sat:
                sr = sm["saturation_rate"]
                cells.append("-" if sr is None else f"{sr * 100:.1f} %")
            rows.append(cells)
        lines += markdown_table(head, rows)
        lines += ["", "Median (change of the mean vs `opsmc_do`):", ""]
        head2 = ["controller"] + titles
        rows = []
        for r in g["runs"]:
            sm = r["summary"]
            cells = [f"`{r['controller']}`"]
            for k in METRIC_KEYS:
                m = sm["metrics"][k]
                ch = m["change_vs_opsmc_do_pct"]
                cells.append(fmt_g(m["median"]) + ("" if ch is None else f" ({fmt_pct(ch)})"))
            rows.append(cells)
        lines += markdown_table(head2, rows)
        if any(r["summary"]["divergence_rate"] > 0 for r in g["runs"]):
            lines += [
                "",
                "Mean [95 % CI] over the episodes that did not diverge (a diverging "
                "episode ends at its first control sample outside the validity envelope, "
                "0 <= u <= 25 m/s, |v|, |w| <= 10 m/s, |r| <= 5 rad/s, every state "
                "finite, or with a non-finite input):",
                "",
            ]
            head3 = ["controller", "episodes"] + titles
            rows = []
            for r in g["runs"]:
                nd = r["summary"]["not_diverged"]
                cells = [f"`{r['controller']}`", str(nd["episodes"])]
                if nd["metrics"] is None:
                    cells += ["-"] * len(METRIC_KEYS)
                else:
                    cells += [_mean_cell(nd["metrics"][k]) for k in METRIC_KEYS]
                rows.append(cells)
            lines += markdown_table(head3, rows)
        lines.append("")
    return "\n".join(lines)


CSV_COLUMNS: tuple[str, ...] = (
    "group",
    "controller",
    "metric",
    "episodes",
    "mean",
    "median",
    "ci95_low",
    "ci95_high",
    "non_finite",
    "change_vs_opsmc_do_pct",
    "success_rate",
    "divergence_rate",
    "out_of_bounds_rate",
    "saturation_rate",
    "episodes_not_diverged",
    "mean_not_diverged",
    "median_not_diverged",
    "ci95_low_not_diverged",
    "ci95_high_not_diverged",
)


def format_csv(report: Mapping[str, Any]) -> str:
    """results.csv: one row per group x controller x metric (:data:`CSV_COLUMNS`)."""
    def cell(v: Any) -> Any:
        return "" if v is None else v

    rows: list[list[Any]] = []
    for g in report["groups"]:
        for r in g["runs"]:
            sm = r["summary"]
            nd = sm["not_diverged"]
            for k in METRIC_KEYS:
                m = sm["metrics"][k]
                q = nd["metrics"][k] if nd["metrics"] is not None else None
                rows.append(
                    [
                        g["name"],
                        r["controller"],
                        k,
                        sm["episodes"],
                        cell(m["mean"]),
                        cell(m["median"]),
                        cell(m["ci95"][0]),
                        cell(m["ci95"][1]),
                        m["non_finite"],
                        cell(m["change_vs_opsmc_do_pct"]),
                        sm["success_rate"],
                        sm["divergence_rate"],
                        sm["out_of_bounds_rate"],
                        cell(sm["saturation_rate"]),
                        nd["episodes"],
                        "" if q is None else cell(q["mean"]),
                        "" if q is None else cell(q["median"]),
                        "" if q is None else cell(q["ci95"][0]),
                        "" if q is None else cell(q["ci95"][1]),
                    ]
                )
    return csv_text(CSV_COLUMNS, rows, lineterminator="\n")


def safe_name(name: str) -> str:


    """``name`` with every character but letters, digits and ``_.-`` replaced by ``_``."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


#: Box plots clip the value axis at this factor above the largest upper quartile (so that
#: diverged episodes with astronomically large metrics do not flatten the boxes).
_PLOT_CLIP = 1e3


def _box_plots(report: Mapping[str, Any], out: OutputDir, dpi: int = 110) -> list[Path]:


    """Stage one box-plot PNG per group in ``out``; returns their destination paths."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullLocator

    paths = []
    for g in report["groups"]:
        labels = [r["controller"] for r in g["runs"]]
        fig = Figure(figsize=(3.0 + 2.4 * len(labels), 6.5))
        FigureCanvasAgg(fig)
        # Fixed margins: constrained layout would triple the drawing time.
        fig.subplots_adjust(left=0.07, right=0.98, bottom=0.1, top=0.88, wspace=0.32,
                            hspace=0.42)
        axes = fig.subplots(2, 3)
        for ax, k in zip(axes.flat, METRIC_KEYS):
            data = [np.array(r["episodes"][k], dtype=float) for r in g["runs"]]
            ax.boxplot(data, tick_labels=labels, showmeans=True)
            flat = np.concatenate(data) if data else np.zeros(0)
            if flat.size and np.all(flat > 0):
                ax.set_yscale("log")
                ax.yaxis.set_minor_locator(NullLocator())
                q3 = max(float(np.percentile(d, 75)) for d in data if d.size)
                top = q3 * _PLOT_CLIP
                off = int((flat > top).sum())
                if off:
                    ax.set_ylim(top=top)
                    ax.text(0.98, 0.97, f"{off} above the axis", transform=ax.transAxes,
                            ha="right", va="top", fontsize=7, color="tab:red")
            ax.set_title(METRIC_TITLES[k], fontsize=10)
            ax.tick_params(axis="x", labelrotation=20, labelsize=8)
            ax.grid(alpha=0.3, axis="y")
        fig.suptitle(
            f"{report['suite']['name']} / {g['name']}: {g['episodes']} episodes x "
            f"{g['duration']:g} s (triangle: mean)"
        )
        name = f"box_{safe_name(g['name'])}.png"
        fig.savefig(out.path(name), dpi=dpi)
        paths.append(out.dest / name)
    return paths


def write_outputs(report: Mapping[str, Any], out_dir: Path, plots: bool = True) -> list[Path]:
    """Writes results.json, results.csv, results.md and (with ``plots``) the box plots,
    all or none (see :class:`uuv_gym.commands.report.OutputDir`).

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    UserError
        If ``out_dir`` or a file in it cannot be written (then none is).
    """
    with OutputDir(out_dir) as out:
        stage_outputs(report, out, plots)
        return out.commit()


def stage_outputs(report: Mapping[str, Any], out: OutputDir, plots: bool) -> None:
    """Stage results.json, results.csv, results.md and the box plots in ``out``."""
    out.write_text("results.json", json_text(report))
    out.write_text("results.csv", format_csv(report))
    out.write_text("results.md", format_markdown(report))
    if plots:
        try:
            _box_plots(report, out)
        except OSError as exc:
            raise out.error("the box plots", exc) from None
