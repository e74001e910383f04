"""``uuv-gym reproduce``: the paper's experiments (Section 5, Tables 1-2, Figs. 4-19).

Runs both cases (``paper-line``, ``paper-curve``) with the three controllers (``smc``,
``smc_do``, ``opsmc_do``) in the default configuration of SPEC.md, and writes

* ``results.md``, ``results.csv``, ``results.json``: our IAE/ISV beside the paper's
  Tables 1 and 2 (SPEC Section 10), and the paper-style percent change of OPSMC+DO
  against SMC+DO, ``(opsmc - smcdo) / smcdo * 100``, for ours and for the paper's;
* ``<case>_<figure>.png``: the paper-style figures of :mod:`uuv_gym.commands.plots`.

A run that leaves the validity envelope (SPEC Section 2) is reported as
"diverged at t = ... s" instead of numbers; its metrics over the samples before
divergence are kept in ``results.json``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence, TextIO

import uuv_gym
from uuv_gym import _core
from uuv_gym.commands.limits import (
    LIMITS,
    MAX_RESULT_BYTES,
    PAPER_DURATION,
    RECORDED_BYTES_PER_SAMPLE,
    format_bytes,
)
from uuv_gym.commands.report import (
    OutputDir,
    UserError,
    csv_text,
    finite_or_none,
    fmt_e,
    fmt_pct2,
    json_text,
    markdown_table,
    one_line,
    percent_change,
)
from uuv_gym.simulate import CONTROLLERS, METRIC_KEYS, METRIC_TITLES, SCENARIOS, SimResult

__all__ = [
    "PAPER_VALUES",
    "PAPER_T_FINAL",
    "SIM_CONFIG",
    "RunRecord",
    "add_arguments",
    "build_report",
    "format_markdown",
    "percent_change",
    "run",
    "run_experiments",
    "write_outputs",
]

#: Duration of the paper's runs [s] (SPEC Section 3; from the core).
PAPER_T_FINAL = PAPER_DURATION

#: Options passed to :func:`uuv_gym.simulate` besides scenario, controller, t_final and
#: gains (the paper's, :func:`uuv_gym.paper_gains`): the default configuration of
#: SPEC.md, spelled out so that results.json records exactly what was run.
SIM_CONFIG: dict[str, Any] = {
    "dt": 0.1,
    "n_sub": 2,
    "guidance": "ppg",
    "derivative": "filter",
    "observer_gains": "default",
    "opsmc_weights": list(_core.DEFAULT_OPSMC_WEIGHTS),
    "tau_limits": None,
    "perturbation": None,
    "disturbance": "paper",
    "initial_state": list(_core.PAPER_INITIAL_STATE),
}

#: Paper values, Tables 1 and 2 (SPEC Section 10); ``None`` where the paper has none.
PAPER_VALUES: dict[tuple[str, str], dict[str, Optional[float]]] = {
    ("paper-line", "opsmc_do"): dict(
        iae_xe=3.05e4, iae_ye=2.11e5, iae_ze=1.74e3,
        isv_tau_u=2.74e9, isv_tau_r=6.75e10, isv_tau_w=1.36e11,
    ),
    ("paper-line", "smc_do"): dict(
        iae_xe=3.63e4, iae_ye=2.88e5, iae_ze=5.56e3,
        isv_tau_u=2.75e9, isv_tau_r=6.77e10, isv_tau_w=1.37e11,
    ),
    ("paper-line", "smc"): dict(
        iae_xe=3.15e5, iae_ye=7.86e5, iae_ze=1.71e4,
        isv_tau_u=None, isv_tau_r=None, isv_tau_w=None,
    ),
    ("paper-curve", "opsmc_do"): dict(
        iae_xe=5.38e4, iae_ye=1.89e5, iae_ze=1.70e3,
        isv_tau_u=2.90e9, isv_tau_r=6.04e9, isv_tau_w=1.56e8,
    ),
    ("paper-curve", "smc_do"): dict(
        iae_xe=6.89e4, iae_ye=2.71e5, iae_ze=3.84e3,
        isv_tau_u=2.91e9, isv_tau_r=6.04e9, isv_tau_w=1.57e8,
    ),
    ("paper-curve", "smc"): dict(
        iae_xe=2.18e5, iae_ye=5.77e5, iae_ze=1.53e4,
        isv_tau_u=None, isv_tau_r=None, isv_tau_w=None,
    ),
}

_CASE_NAMES: dict[str, str] = {"paper-line": "Case 1 (straight line)",
                               "paper-curve": "Case 2 (curve)"}
_CONTROLLER_NAMES: dict[str, str] = {"opsmc_do": "OPSMC+DO", "smc_do": "SMC+DO",
                                     "smc": "SMC"}
#: Table row order, as in the paper's tables.
_TABLE_ORDER: tuple[str, ...] = ("opsmc_do", "smc_do", "smc")
_CHANGE_ROW = "OPSMC+DO vs SMC+DO [%]"


@dataclass(frozen=True)
class RunRecord:
    """One simulated run and its wall-clock time.

    Attributes
    ----------
    case, controller : str
        Scenario and controller names.
    result : SimResult
        The recorded run.
    wall_time : float
        Wall-clock time of the simulation [s].
    """

    case: str
    controller: str
    result: SimResult
    wall_time: float


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``uuv-gym reproduce`` to ``parser``."""
    parser.add_argument("--out", type=Path, default=Path("out/reproduce"), metavar="DIR",
                        help="output directory (default: %(default)s)")
    parser.add_argument("--t-final", type=float, default=PAPER_T_FINAL,
                        metavar="T", help="simulated duration [s] (default: %(default)g, "
                        "as in the paper)")
    parser.add_argument("--no-figures", action="store_true",
                        help="write the tables only (no matplotlib needed)")
    parser.add_argument("--dpi", type=int, default=110, help="figure resolution, "
                        f"{MIN_DPI} to {MAX_DPI} (default: %(default)s)")


#: Range of ``--dpi``.
MIN_DPI, MAX_DPI = 10, 1000


def check_t_final(t_final: float, runs: int, option: str = "--t-final") -> float:
    """Check a duration of ``runs`` recorded runs against the memory caps.

    Parameters
    ----------
    t_final : float
        Duration of every run [s].
    runs : int
        Recorded runs kept in memory at once.
    option : str
        Name of the argument (for the message).

    Returns
    -------
    float
        ``t_final``.

    Raises
    ------
    ValueError
        If ``t_final`` is not finite and > 0, or the recordings would need more samples
        than the core records or more memory than :data:`MAX_RESULT_BYTES`; the message
        names the argument and the estimated memory.
    """
    dt = float(SIM_CONFIG["dt"])
    cap_samples = min(
        int(LIMITS["max_recorded_samples"]),
        MAX_RESULT_BYTES // (runs * RECORDED_BYTES_PER_SAMPLE),
    )
    t_max = cap_samples * dt
    if not (isinstance(t_final, float) and math.isfinite(t_final) and 0.0 < t_final):
        raise ValueError(
            f"invalid {option}: got {t_final!r}; allowed: a finite number of seconds in "
            f"(0, {t_max:g}]"
        )
    if t_final > t_max:
        samples = t_final / dt
        raise ValueError(
            f"invalid {option}: got {t_final:g}; allowed: at most {t_max:g} s ({runs} "
            f"recorded runs of {samples:.3g} samples of dt = {dt:g} s would take about "
            f"{format_bytes(runs * samples * RECORDED_BYTES_PER_SAMPLE)}; the cap is "
            f"{format_bytes(MAX_RESULT_BYTES)})"
        )
    return t_final


def run_experiments(
    t_final: float = PAPER_T_FINAL,
    cases: Sequence[str] = SCENARIOS,
    controllers: Sequence[str] = CONTROLLERS,
    progress: Optional[TextIO] = None,
) -> list[RunRecord]:
    """Simulate every case with every controller in the default configuration.

    Parameters
    ----------
    t_final : float
        Duration [s].
    cases, controllers : sequence of str
        Scenarios and controllers to run.
    progress : text stream, optional
        Where to print one line per run (e.g. ``sys.stderr``).

    Returns
    -------
    list of RunRecord
        In the order case-major, controller-minor.
    """
    records: list[RunRecord] = []
    total = len(cases) * len(controllers)
    for case in cases:
        for controller in controllers:
            start = time.perf_counter()
            result = uuv_gym.simulate(case, controller, t_final=t_final,
                                      gains=uuv_gym.paper_gains(), **SIM_CONFIG)
            wall = time.perf_counter() - start
            records.append(RunRecord(case, controller, result, wall))
            if progress is not None:
                status = (f"diverged at t = {result.t_end:.1f} s" if result.diverged
                          else "ok")
                print(f"[{len(records)}/{total}] {case:<11} {controller:<8} "
                      f"{t_final:g} s simulated in {wall * 1e3:.1f} ms: {status}",
                      file=progress, flush=True)
    return records


def build_report(records: Sequence[RunRecord], t_final: float) -> dict[str, Any]:
    """Collect configuration, our metrics, the paper's values and the percent changes.

    Parameters
    ----------
    records : sequence of RunRecord
        Output of :func:`run_experiments`.
    t_final : float
        Duration the runs used [s].

    Returns
    -------
    dict
        JSON-serialisable report (the content of results.json).
    """
    cases = list(dict.fromkeys(r.case for r in records))
    controllers = list(dict.fromkeys(r.controller for r in records))
    by_key = {(r.case, r.controller): r for r in records}
    runs = [
        {
            "case": r.case,
            "controller": r.controller,
            "diverged": bool(r.result.diverged),
            "t_end": float(r.result.t_end),
            "n_samples": len(r.result),
            "wall_time_s": r.wall_time,
            "metrics": {k: finite_or_none(float(r.result.metrics[k])) for k in METRIC_KEYS},
            "final_state": [finite_or_none(float(x)) for x in r.result.final_state],
        }
        for r in records
    ]
    paper = [
        {"case": case, "controller": controller, "metrics": dict(values)}
        for (case, controller), values in PAPER_VALUES.items()
        if case in cases
    ]
    change: dict[str, dict[str, dict[str, Optional[float]]]] = {"ours": {}, "paper": {}}
    for case in cases:
        op, base = by_key.get((case, "opsmc_do")), by_key.get((case, "smc_do"))
        ours: dict[str, Optional[float]] = {}
        for k in METRIC_KEYS:
            if op is None or base is None or op.result.diverged or base.result.diverged:
                ours[k] = None
            else:
                ours[k] = percent_change(op.result.metrics[k], base.result.metrics[k])
        change["ours"][case] = ours
        p_op = PAPER_VALUES.get((case, "opsmc_do"), {})
        p_base = PAPER_VALUES.get((case, "smc_do"), {})
        change["paper"][case] = {k: percent_change(p_op.get(k), p_base.get(k))
                                 for k in METRIC_KEYS}
    configuration: dict[str, Any] = {"t_final": t_final, **SIM_CONFIG,
                                     "gains": dict(uuv_gym.paper_gains())}
    return {
        "package": "uuv-gym",
        "version": uuv_gym.__version__,
        "command": "uuv-gym reproduce",
        "configuration": configuration,
        "cases": cases,
        "controllers": controllers,
        "runs": runs,
        "paper": paper,
        "paper_t_final": PAPER_T_FINAL,
        "change_pct": change,
        "change_definition": "(opsmc_do - smc_do) / smc_do * 100",
        "figures": [],
    }


def _table_rows(report: Mapping[str, Any], case: str) -> list[tuple[str, str, list[str]]]:
    """Rows ``(controller, source, cells)`` of one case's table."""
    runs = {r["controller"]: r for r in report["runs"] if r["case"] == case}
    paper = {p["controller"]: p["metrics"] for p in report["paper"] if p["case"] == case}
    rows: list[tuple[str, str, list[str]]] = []
    order = [c for c in _TABLE_ORDER if c in runs or c in paper]
    order += [c for c in runs if c not in order]
    for controller in order:
        name = _CONTROLLER_NAMES.get(controller, controller)
        if controller in runs:
            r = runs[controller]
            if r["diverged"]:
                cells = [f"diverged at t = {r['t_end']:.1f} s"] + ["-"] * (len(METRIC_KEYS) - 1)
            else:
                cells = [fmt_e(r["metrics"][k]) for k in METRIC_KEYS]
            rows.append((name, "ours", cells))
        if controller in paper:
            rows.append((name, "paper", [fmt_e(paper[controller][k], 3) for k in METRIC_KEYS]))
    for source in ("ours", "paper"):
        values = report["change_pct"][source].get(case, {})
        rows.append((_CHANGE_ROW, source, [fmt_pct2(values.get(k)) for k in METRIC_KEYS]))
    return rows


def format_markdown(report: Mapping[str, Any]) -> str:
    """Render the report as Markdown (the content of results.md)."""
    t_final = float(report["configuration"]["t_final"])
    lines = [
        "# uuv-gym reproduce: Liu, Zhang, Zhang (2024), Tables 1 and 2",
        "",
        f"uuv-gym {report['version']}; default configuration of SPEC.md, "
        f"t_final = {t_final:g} s, dt = {report['configuration']['dt']:g} s. "
        "Paper values: SPEC Section 10 (3000 s runs).",
        "Change row: (OPSMC+DO - SMC+DO) / SMC+DO * 100; negative = OPSMC+DO is lower.",
    ]
    if t_final != PAPER_T_FINAL:
        lines.append(f"**Note:** t_final = {t_final:g} s differs from the paper's "
                     f"{PAPER_T_FINAL:g} s; the integrals are not comparable.")
    head = ["controller", "source"] + [METRIC_TITLES[k] for k in METRIC_KEYS]
    for case in report["cases"]:
        lines += ["", f"## {_CASE_NAMES.get(case, case)}: `{case}`", ""]
        lines += markdown_table(head, ([controller, source, *cells]
                                       for controller, source, cells in _table_rows(report, case)))
    lines += [
        "",
        "A diverged run left the validity envelope of SPEC Section 2 (revision 2: "
        "0 <= u <= 25 m/s, |v|, |w| <= 10 m/s, |r| <= 5 rad/s, every state finite) or "
        "computed a non-finite input; its metrics over the samples before divergence are in "
        "results.json. The paper reports no ISV for SMC. The ISV columns are not "
        "comparable with the paper (SPEC Section 10).",
        "",
        "The paper's change row is computed from its rounded table entries; its text "
        "quotes IAE -15.98 / -26.74 / -68.71 % and ISV -0.36 / -0.296 / -0.730 % (line), "
        "IAE -21.79 / -30.26 / -55.21 % and ISV -0.344 / -0.0496 / -0.636 % (curve).",
    ]
    figures = report.get("figures") or []
    if figures:
        lines += ["", "## Figures", ""] + [f"- [{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def format_csv(report: Mapping[str, Any]) -> str:
    """The table as CSV (numbers in full precision; blank where none)."""
    fields = ["case", "controller", "source", "status", "t_end", *METRIC_KEYS]
    rows: list[list[Any]] = []
    for case in report["cases"]:
        for r in (r for r in report["runs"] if r["case"] == case):
            status = f"diverged at t = {r['t_end']:.1f} s" if r["diverged"] else "ok"
            rows.append([case, r["controller"], "ours", status, repr(r["t_end"])] + [
                "" if r["diverged"] or r["metrics"][k] is None else repr(r["metrics"][k])
                for k in METRIC_KEYS
            ])
        for p in (p for p in report["paper"] if p["case"] == case):
            rows.append([case, p["controller"], "paper", "", repr(report["paper_t_final"])]
                        + ["" if p["metrics"][k] is None else repr(p["metrics"][k])
                           for k in METRIC_KEYS])
        for source in ("ours", "paper"):
            values = report["change_pct"][source][case]
            rows.append([case, "opsmc_do_vs_smc_do", f"{source}_change_pct", "", ""]
                        + ["" if values[k] is None else repr(values[k])
                           for k in METRIC_KEYS])
    return csv_text(fields, rows)


def write_outputs(report: dict[str, Any], out_dir: Path) -> list[Path]:
    """Write results.md, results.csv and results.json into ``out_dir``, all or none.

    Returns
    -------
    list of Path
        The written files.

    Raises
    ------
    UserError
        If the folder or a file in it cannot be written (then none is).
    """
    with OutputDir(out_dir) as out:
        _stage_outputs(report, out)
        return out.commit()


def _stage_outputs(report: Mapping[str, Any], out: OutputDir) -> None:
    """Stage results.md, results.csv and results.json in ``out``."""
    out.write_text("results.md", format_markdown(report))
    out.write_text("results.csv", format_csv(report))
    out.write_text("results.json", json_text(report))


def _write_figures(records: Sequence[RunRecord], out: OutputDir, dpi: int,
                   progress: TextIO) -> list[Path]:
    """Stage the paper-style figures of every case in ``out``."""
    from uuv_gym.commands import plots  # lazy: matplotlib is optional

    written: list[Path] = []
    for case in dict.fromkeys(r.case for r in records):
        start = time.perf_counter()
        runs = {r.controller: r.result for r in records if r.case == case}
        for stem in plots.CASE_FIGURES:
            out.path(f"{case}_{stem}.png")  # register the names for the commit
        files = plots.save_case_figures(runs, out.stage, case, dpi=dpi)
        written += files
        print(f"figures {case}: {len(files)} PNG in {time.perf_counter() - start:.1f} s",
              file=progress, flush=True)
    return written


def run(args: argparse.Namespace) -> int:
    """Run ``uuv-gym reproduce``.

    Parameters
    ----------
    args : argparse.Namespace
        ``out``, ``t_final``, ``no_figures``, ``dpi`` as added by :func:`add_arguments`.

    Returns
    -------
    int
        0 on success, 1 if the figures could not be written (matplotlib missing).
    """
    out_dir = Path(args.out)
    t_final = float(args.t_final)
    try:
        check_t_final(t_final, len(SCENARIOS) * len(CONTROLLERS))
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if not MIN_DPI <= args.dpi <= MAX_DPI:
        raise UserError(
            f"invalid --dpi: got {args.dpi}; allowed: an integer from {MIN_DPI} to {MAX_DPI}"
        )
    status = 0
    with OutputDir(out_dir) as out:  # fails before the runs if --out cannot be written
        try:
            records = run_experiments(t_final=t_final, progress=sys.stderr)
        except ValueError as exc:  # a duration the core rejects
            raise UserError(one_line(exc)) from None
        report = build_report(records, t_final)
        if not args.no_figures:
            try:
                figures = _write_figures(records, out, int(args.dpi), sys.stderr)
            except OSError as exc:
                raise out.error("the figures", exc) from None
            except ImportError as exc:
                print(f"uuv-gym reproduce: cannot write figures ({exc}); install the "
                      "'plot' extra (matplotlib) or pass --no-figures", file=sys.stderr)
                status = 1
            else:
                report["figures"] = [p.name for p in figures]
        _stage_outputs(report, out)
        files = [p for p in out.commit() if p.suffix != ".png"]
    sys.stdout.write(format_markdown(report))
    print("wrote " + ", ".join(p.name for p in files)
          + (f" and {len(report['figures'])} figures" if report["figures"] else "")
          + f" to {out_dir}", file=sys.stderr)
    return status
