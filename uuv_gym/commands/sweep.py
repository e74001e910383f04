"""``uuv-gym sweep``: OPSMC weight sweep against SMC+DO (SPEC Section 6, Remark 2).

The paper does not publish its OPSMC weights, only ``w1 > w2 > w3``. This subcommand
runs OPSMC+DO over a grid of ``w2/w1`` and ``w3/w1`` (``w1 = 1``) on both cases and
reports, per grid point, the percent change ``(opsmc - smcdo) / smcdo * 100`` of
IAE x_e, y_e, z_e and of ISV tau_u, tau_r, tau_w against SMC+DO, and whether any weights
give the paper's claimed improvement (IAE reduced by 16 % to 69 %: of all three errors,
or at least of y_e), and at what ISV cost.

Outputs ``sweep.md``, ``sweep.csv``, ``sweep.json`` and a heatmap of the IAE y_e change
per case, ``sweep_iae_ye_<case>.png``. Runs use ``uuv_gym._core.simulate(...,
record=False)`` (metrics only).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import uuv_gym
from uuv_gym import _core
from uuv_gym.commands.limits import LIMITS, PAPER_DURATION
from uuv_gym.commands.report import (
    OutputDir,
    UserError,
    csv_text,
    finite_or_none,
    fmt_pct2,
    json_text,
    markdown_table,
    one_line,
    percent_change,
)
from uuv_gym.simulate import METRIC_KEYS, METRIC_LABELS, SCENARIOS

__all__ = [
    "CLAIM_MIN_REDUCTION",
    "CLAIM_MAX_REDUCTION",
    "DEFAULT_W2",
    "DEFAULT_W3",
    "add_arguments",
    "format_markdown",
    "parse_list",
    "run",
    "run_sweep",
    "summarize",
]

#: Default grid of w2/w1 (log-ish spaced; contains the default 0.2).
DEFAULT_W2: tuple[float, ...] = (0.01, 0.03, 0.1, 0.2, 0.4, 0.7, 0.95)
#: Default grid of w3/w1 (log-ish spaced; contains the default 0.002).
DEFAULT_W3: tuple[float, ...] = (1e-4, 5e-4, 2e-3, 1e-2, 5e-2, 0.2, 0.5)
#: The paper's smallest and largest claimed IAE reductions of OPSMC+DO vs SMC+DO [%]
#: (Table 1: 15.98 % for x_e on the line ... 68.71 % for z_e on the line).
CLAIM_MIN_REDUCTION = 16.0
CLAIM_MAX_REDUCTION = 69.0

#: Largest grid (``--w2`` values x ``--w3`` values).
MAX_GRID_POINTS = 10_000

# The core's metric names, in its order: the tracking errors' IAE (the paper's claims)
# and the inputs' ISV.
_METRICS: list[str] = _core.keys()["metrics"]
_IAE_KEYS: tuple[str, ...] = tuple(k for k in _METRICS if k.startswith("iae_"))
_ISV_KEYS: tuple[str, ...] = tuple(k for k in _METRICS if k.startswith("isv_"))


def parse_list(text: str) -> list[float]:
    """argparse type: a comma-separated list of finite floats > 0 (e.g. ``0.1,0.2``).

    Raises
    ------
    argparse.ArgumentTypeError
        If an item is not a number, not finite or not > 0, or the list is empty.
    """
    values: list[float] = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        try:
            value = float(item)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"not a number: {item!r}") from exc
        if not math.isfinite(value) or value <= 0.0:
            raise argparse.ArgumentTypeError(f"must be finite and > 0, got {item!r}")
        values.append(value)
    if not values:
        raise argparse.ArgumentTypeError("empty list")
    return values


def _positive_float(text: str) -> float:
    """argparse type: a finite float > 0."""
    values = parse_list(text)
    if len(values) != 1:
        raise argparse.ArgumentTypeError(f"expected one number, got {text!r}")
    return values[0]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``uuv-gym sweep`` to ``parser``."""
    parser.add_argument("--out", type=Path, default=Path("out/sweep"), metavar="DIR",
                        help="output directory (default: %(default)s)")
    parser.add_argument("--w2", type=parse_list, default=list(DEFAULT_W2), metavar="LIST",
                        help="comma-separated w2/w1 values (default: "
                        + ",".join(f"{v:g}" for v in DEFAULT_W2) + ")")
    parser.add_argument("--w3", type=parse_list, default=list(DEFAULT_W3), metavar="LIST",
                        help="comma-separated w3/w1 values (default: "
                        + ",".join(f"{v:g}" for v in DEFAULT_W3) + ")")
    parser.add_argument("--t-final", type=_positive_float, default=PAPER_DURATION, metavar="T",
                        help="simulated duration [s] (default: %(default)g)")
    parser.add_argument("--no-figures", action="store_true",
                        help="do not write the heatmaps (no matplotlib needed)")


def _metrics(raw: Mapping[str, Any]) -> dict[str, Optional[float]]:
    return {k: finite_or_none(raw["metrics"][k]) for k in METRIC_KEYS}


def run_sweep(
    w2_values: Sequence[float],
    w3_values: Sequence[float],
    t_final: float = PAPER_DURATION,
    cases: Sequence[str] = SCENARIOS,
    w1: float = 1.0,
    progress: Optional[Any] = None,
) -> dict[str, Any]:
    """Run the sweep and return the JSON-serialisable result (without the summary).

    Parameters
    ----------
    w2_values, w3_values : sequence of float
        Grid of w2/w1 and w3/w1.
    t_final : float
        Duration of every run [s].
    cases : sequence of str
        Scenarios.
    w1 : float, default 1.0
        Weight w1; the grid values are multiplied by it.
    progress : text stream, optional
        Where to print one line per case.

    Returns
    -------
    dict
        ``configuration``, ``baseline`` (SMC+DO per case: metrics, diverged, t_end) and
        ``points`` (one per case and grid point, with absolute metrics, ``change_pct``
        against SMC+DO, ``diverged``, ``t_end`` and ``remark2`` = ``w1 > w2 > w3``).
    """
    baseline: dict[str, Any] = {}
    points: list[dict[str, Any]] = []
    for case in cases:
        start = time.perf_counter()
        base_raw = _core.simulate(case, "smc_do", t_final=t_final, record=False)
        base = _metrics(base_raw)
        baseline[case] = {"metrics": base, "diverged": bool(base_raw["diverged"]),
                          "t_end": float(base_raw["t_end"])}
        for w2 in w2_values:
            for w3 in w3_values:
                weights = [w1, w1 * w2, w1 * w3]
                raw = _core.simulate(case, "opsmc_do", t_final=t_final,
                                     opsmc_weights=weights, record=False)
                metrics = _metrics(raw)
                diverged = bool(raw["diverged"])
                comparable = not diverged and not baseline[case]["diverged"]
                points.append({
                    "case": case,
                    "w1": w1,
                    "w2": weights[1],
                    "w3": weights[2],
                    "w2_over_w1": w2,
                    "w3_over_w1": w3,
                    "remark2": bool(weights[0] > weights[1] > weights[2]),
                    "diverged": diverged,
                    "t_end": float(raw["t_end"]),
                    "metrics": metrics,
                    "change_pct": {k: (percent_change(metrics[k], base[k]) if comparable else None)
                                   for k in METRIC_KEYS},
                })
        if progress is not None:
            n = len(w2_values) * len(w3_values)
            print(f"{case}: {n} grid points + SMC+DO baseline in "
                  f"{time.perf_counter() - start:.2f} s", file=progress, flush=True)
    return {
        "package": "uuv-gym",
        "version": uuv_gym.__version__,
        "command": "uuv-gym sweep",
        "configuration": {
            "t_final": t_final,
            "cases": list(cases),
            "w1": w1,
            "w2_over_w1": list(w2_values),
            "w3_over_w1": list(w3_values),
            "other": "default configuration of SPEC.md (paper gains, ppg, filter, "
                     "dt = 0.1 s, n_sub = 2, paper disturbance)",
        },
        "change_definition": "(opsmc_do - smc_do) / smc_do * 100",
        "claim": {
            "min_reduction_pct": CLAIM_MIN_REDUCTION,
            "max_reduction_pct": CLAIM_MAX_REDUCTION,
            "text": "paper: IAE of OPSMC+DO vs SMC+DO reduced by 15.98 % to 68.71 %",
        },
        "baseline": baseline,
        "points": points,
    }


def _meets(change: Optional[float]) -> bool:
    """Whether a change [%] is a reduction of at least the paper's smallest one."""
    return change is not None and change <= -CLAIM_MIN_REDUCTION


def _lowest(points: Sequence[Mapping[str, Any]], key: str) -> Optional[Mapping[str, Any]]:
    """The point with the lowest ``change_pct[key]`` (``None`` if there is none)."""
    return min(points, key=lambda p: float(p["change_pct"][key]), default=None)


def _point_ref(p: Mapping[str, Any]) -> dict[str, Any]:
    return {"w2_over_w1": p["w2_over_w1"], "w3_over_w1": p["w3_over_w1"],
            "change_pct": dict(p["change_pct"])}


def summarize(result: Mapping[str, Any]) -> dict[str, Any]:
    """Evaluate the paper's claim on a sweep result.

    Criteria per grid point: ``all_three``: IAE of x_e, y_e and z_e each reduced by at
    least :data:`CLAIM_MIN_REDUCTION` %; ``ye``: IAE of y_e reduced by at least that.

    Returns
    -------
    dict
        Per case: the points meeting each criterion (with their ISV changes), the best
        IAE y_e change and the best "worst of the three IAE changes", the number of
        diverged points; and ``both_cases``: the weights meeting each criterion on every
        case.
    """
    cases = list(result["configuration"]["cases"])
    per_case: dict[str, Any] = {}
    sets: dict[str, list[set[tuple[float, float]]]] = {"all_three": [], "ye": []}
    for case in cases:
        pts = [p for p in result["points"] if p["case"] == case]
        valid = [p for p in pts if p["change_pct"]["iae_ye"] is not None]
        all_three = [p for p in valid if all(_meets(p["change_pct"][k]) for k in _IAE_KEYS)]
        ye = [p for p in valid if _meets(p["change_pct"]["iae_ye"])]
        best = {k: _lowest(valid, k) for k in _IAE_KEYS}
        best_all = min(valid, key=lambda p: max(p["change_pct"][k] for k in _IAE_KEYS),
                       default=None)
        per_case[case] = {
            "n_points": len(pts),
            "n_diverged": sum(1 for p in pts if p["diverged"]),
            "n_any_iae_reduced": sum(
                1 for p in valid if any(p["change_pct"][k] < 0.0 for k in _IAE_KEYS)),
            "all_three": [_point_ref(p) for p in all_three],
            "ye": [_point_ref(p) for p in ye],
            "best": {k: (None if p is None else _point_ref(p)) for k, p in best.items()},
            "best_all_three": None if best_all is None else _point_ref(best_all),
        }
        sets["all_three"].append({(p["w2_over_w1"], p["w3_over_w1"]) for p in all_three})
        sets["ye"].append({(p["w2_over_w1"], p["w3_over_w1"]) for p in ye})
    both = {name: sorted(set.intersection(*s)) if s else [] for name, s in sets.items()}
    reproduced = bool(both["all_three"]) or bool(both["ye"])
    return {"per_case": per_case,
            "both_cases": {k: [list(w) for w in v] for k, v in both.items()},
            "claim_reproduced": reproduced}


def _isv_cost(change: Mapping[str, Optional[float]]) -> str:
    return ", ".join(f"{METRIC_LABELS[k]} {fmt_pct2(change[k])} %" for k in _ISV_KEYS)


def _describe(ref: Optional[Mapping[str, Any]], keys: Sequence[str]) -> str:
    if ref is None:
        return "n/a"
    ch = ref["change_pct"]
    return (f"w2/w1 = {ref['w2_over_w1']:g}, w3/w1 = {ref['w3_over_w1']:g}: "
            + ", ".join(f"{METRIC_LABELS[k]} {fmt_pct2(ch[k])} %" for k in keys)
            + f" (ISV cost: {_isv_cost(ch)})")


def format_markdown(result: Mapping[str, Any], summary: Mapping[str, Any]) -> str:
    """Render the sweep and its summary as Markdown (the content of sweep.md)."""
    cfg = result["configuration"]
    w2s, w3s = list(cfg["w2_over_w1"]), list(cfg["w3_over_w1"])
    lines = [
        "# uuv-gym sweep: OPSMC weights vs SMC+DO",
        "",
        f"uuv-gym {result['version']}; OPSMC+DO with w1 = {cfg['w1']:g} over "
        f"{len(w2s)} x {len(w3s)} values of w2/w1 and w3/w1, t_final = "
        f"{cfg['t_final']:g} s, otherwise the default configuration of SPEC.md. "
        "Change = (OPSMC+DO - SMC+DO) / SMC+DO * 100 [%]; negative = OPSMC+DO lower.",
        "",
        "OPSMC applies tau(k) = (w1 tau_nom(k) + w2 tau(k-1)) / (w1 + w2 + w3) per channel "
        "(SPEC Section 6): w2 adds a first-order lag, w3 lowers the DC gain to "
        "w1 / (w1 + w3).",
        "",
        "## Summary",
        "",
        f"Paper's claim: IAE reduced by {CLAIM_MIN_REDUCTION:g} % to "
        f"{CLAIM_MAX_REDUCTION:g} % (all three errors; weaker test: y_e at least). A grid "
        f"point meets a test if the reduction is at least {CLAIM_MIN_REDUCTION:g} %.",
        "",
    ]
    for case, s in summary["per_case"].items():
        b = result["baseline"][case]
        lines.append(f"- `{case}`: {s['n_points']} points, {s['n_diverged']} diverged"
                     + ("; **SMC+DO baseline diverged**" if b["diverged"] else "")
                     + f"; {s['n_any_iae_reduced']} reduce at least one IAE at all. "
                     f"All three IAE reduced by >= {CLAIM_MIN_REDUCTION:g} %: "
                     f"{len(s['all_three'])} points; IAE y_e reduced by >= "
                     f"{CLAIM_MIN_REDUCTION:g} %: {len(s['ye'])} points.")
        for name, key in (("all_three", "all three"), ("ye", "y_e")):
            for ref in s[name]:
                lines.append(f"  - meets ({key}): " + _describe(ref, _IAE_KEYS))
        for k in _IAE_KEYS:
            lines.append(f"  - lowest {METRIC_LABELS[k]} change: "
                         + _describe(s["best"][k], _IAE_KEYS))
        lines.append("  - best worst-of-three IAE: "
                     + _describe(s["best_all_three"], _IAE_KEYS))
    both = summary["both_cases"]
    single = [c for c, s in summary["per_case"].items() if s["all_three"] or s["ye"]]
    if summary["claim_reproduced"]:
        verdict = ("**Some weights reproduce the claimed improvement on every case**: "
                   f"all three: {both['all_three'] or 'none'}; y_e: {both['ye'] or 'none'} "
                   "(as [w2/w1, w3/w1]).")
    elif single:
        verdict = ("**No weights in this grid reproduce the paper's claimed improvement on "
                   "every case**; some do on " + ", ".join(f"`{c}`" for c in single)
                   + " only (see above).")
    else:
        verdict = ("**No weights in this grid reproduce the paper's claimed improvement** "
                   "on any case (neither for all three IAE nor for y_e alone).")
    lines += ["", verdict]
    for case in summary["per_case"]:
        pts = {(p["w2_over_w1"], p["w3_over_w1"]): p for p in result["points"]
               if p["case"] == case}
        rows = []
        for w2 in w2s:
            cells = [f"{w2:g}"]
            for w3 in w3s:
                p = pts.get((w2, w3))
                cells.append("n/a" if p is None else
                             ("diverged" if p["diverged"] else fmt_pct2(p["change_pct"]["iae_ye"])))
            rows.append(cells)
        lines += ["", f"## `{case}`: IAE y_e change [%] (rows w2/w1, columns w3/w1)", ""]
        lines += markdown_table(["w2/w1 \\ w3/w1"] + [f"{w:g}" for w in w3s], rows)
    head = (["case", "w2/w1", "w3/w1", "w1>w2>w3"]
            + [f"{METRIC_LABELS[k]} [%]" for k in METRIC_KEYS] + ["diverged"])
    lines += ["", "## All grid points (change vs SMC+DO)", ""]
    lines += markdown_table(head, (
        [p["case"], f"{p['w2_over_w1']:g}", f"{p['w3_over_w1']:g}",
         "yes" if p["remark2"] else "no", *(fmt_pct2(p["change_pct"][k]) for k in METRIC_KEYS),
         f"at t = {p['t_end']:.1f} s" if p["diverged"] else "no"]
        for p in result["points"]))
    figures = result.get("figures") or []
    if figures:
        lines += ["", "## Figures", ""] + [f"- [{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def format_csv(result: Mapping[str, Any]) -> str:
    """sweep.csv: one row per grid point and case (numbers in full precision)."""
    fields = ["case", "w1", "w2", "w3", "w2_over_w1", "w3_over_w1", "remark2", "diverged",
              "t_end", *METRIC_KEYS, *(f"change_pct_{k}" for k in METRIC_KEYS)]
    rows: list[list[Any]] = []
    for p in result["points"]:
        row: list[Any] = [p[k] for k in fields[:9]]
        row += ["" if p["metrics"][k] is None else repr(p["metrics"][k]) for k in METRIC_KEYS]
        row += ["" if p["change_pct"][k] is None else repr(p["change_pct"][k])
                for k in METRIC_KEYS]
        rows.append(row)
    return csv_text(fields, rows)


def _write_heatmaps(result: Mapping[str, Any], out: OutputDir) -> list[Path]:
    from uuv_gym.commands import plots  # lazy: matplotlib is optional

    cfg = result["configuration"]
    w2s, w3s = list(cfg["w2_over_w1"]), list(cfg["w3_over_w1"])
    written: list[Path] = []
    for case in cfg["cases"]:
        pts = {(p["w2_over_w1"], p["w3_over_w1"]): p for p in result["points"]
               if p["case"] == case}
        values = [[math.nan if (c := pts[(a, b)]["change_pct"]["iae_ye"]) is None else c
                   for b in w3s] for a in w2s]
        diverged = [[pts[(a, b)]["diverged"] for b in w3s] for a in w2s]
        fig = plots.plot_sweep_heatmap(
            w2s, w3s, values, diverged,
            title=f"{case}: OPSMC+DO vs SMC+DO, IAE y_e change [%] (t_final = "
                  f"{cfg['t_final']:g} s)")
        written.append(plots.save_figure(fig, out.path(f"sweep_iae_ye_{case}.png")))
    return written


def run(args: argparse.Namespace) -> int:
    """Run ``uuv-gym sweep``.

    Parameters
    ----------
    args : argparse.Namespace
        ``out``, ``w2``, ``w3``, ``t_final``, ``no_figures`` as added by
        :func:`add_arguments`.

    Returns
    -------
    int
        0 on success, 1 if the heatmaps could not be written (matplotlib missing).
    """
    out_dir = Path(args.out)
    w2s = list(dict.fromkeys(args.w2))
    w3s = list(dict.fromkeys(args.w3))
    t_final = float(args.t_final)
    t_max = float(LIMITS["max_episode_steps"]) * 0.1
    if t_final > t_max:
        raise UserError(f"invalid --t-final: got {t_final:g}; allowed: at most {t_max:g} s "
                        f"({t_max * 10:g} control samples of 0.1 s)")
    if len(w2s) * len(w3s) > MAX_GRID_POINTS:
        raise UserError(f"invalid --w2/--w3: {len(w2s)} x {len(w3s)} grid points; allowed: "
                        f"at most {MAX_GRID_POINTS}")
    status = 0
    with OutputDir(out_dir) as out:  # fails before the runs if --out cannot be written
        try:
            result = run_sweep(w2s, w3s, t_final=t_final, progress=sys.stderr)
        except ValueError as exc:  # a duration the core rejects
            raise UserError(one_line(exc)) from None
        summary = summarize(result)
        result["summary"] = summary
        result["figures"] = []
        if not args.no_figures:
            try:
                result["figures"] = [p.name for p in _write_heatmaps(result, out)]
            except OSError as exc:
                raise out.error("the heatmaps", exc) from None
            except ImportError as exc:
                print(f"uuv-gym sweep: cannot write heatmaps ({exc}); install the 'plot' "
                      "extra (matplotlib) or pass --no-figures", file=sys.stderr)
                status = 1
        md = format_markdown(result, summary)
        out.write_text("sweep.md", md)
        out.write_text("sweep.csv", format_csv(result))
        out.write_text("sweep.json", json_text(result))
        out.commit()
    sys.stdout.write(md)
    print(f"wrote sweep.md, sweep.csv, sweep.json and {len(result['figures'])} heatmaps "
          f"to {out_dir}", file=sys.stderr)
    return status
