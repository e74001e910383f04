"""Rewrite the bench tables of ``docs/bench.md`` from ``baselines/evaluate.py``'s results.

Usage::

    python baselines/evaluate.py --out out/bench
    python baselines/readme_tables.py [--bench out/bench] [--file docs/bench.md]

Replaces the text between ``<!-- bench-tables:start -->`` and ``<!-- bench-tables:end
-->`` in the file with one table per suite group (except the paper cases): the mean
over episodes of every metric with the change of the mean against ``opsmc_do``, the IAE
y_e mean's 95 % bootstrap interval, the success and divergence rates, all read from each
suite's ``results.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, Mapping

from uuv_gym.commands.report import fmt_g, fmt_pct, markdown_table

START = "<!-- bench-tables:start -->"
END = "<!-- bench-tables:end -->"
SUITES = ("disturbance", "perturbation", "stress")
METRICS = (("iae_xe", "IAE x_e [m s]"), ("iae_ye", "IAE y_e [m s]"), ("iae_ze", "IAE z_e [m s]"),
           ("isv_tau_u", "ISV tau_u"), ("isv_tau_r", "ISV tau_r"), ("isv_tau_w", "ISV tau_w"))


def _cell(m: Mapping[str, Any], with_ci: bool, baseline: bool) -> str:
    text = fmt_g(m["mean"])
    if with_ci:
        lo, hi = m["ci95"]
        text += f" [{fmt_g(lo)}, {fmt_g(hi)}]"
    if not baseline and m.get("change_vs_opsmc_do_pct") is not None:
        text += f" ({fmt_pct(m['change_vs_opsmc_do_pct'])})"
    return text


def tables(bench: Path) -> str:
    """The Markdown of every group's table."""
    out: list[str] = []
    for suite in SUITES:
        r = json.loads((bench / suite / "results.json").read_text(encoding="utf-8"))
        for g in r["groups"]:
            out.append(
                f"`{suite}` / `{g['name']}` ({g['episodes']} episodes x {g['duration']:g} s); "
                "each cell: mean over episodes (change of the mean against `opsmc_do`); "
                "IAE y_e also with its 95 % bootstrap interval:"
            )
            out.append("")
            head = ["controller"] + [label for _, label in METRICS] + ["success", "diverged"]
            rows = []
            for run in g["runs"]:
                s = run["summary"]
                base = run["controller"] == "opsmc_do"
                rows.append(
                    [f"`{run['controller']}`"]
                    + [_cell(s["metrics"][k], k == "iae_ye", base) for k, _ in METRICS]
                    + [f"{100 * s['success_rate']:.0f} %", f"{100 * s['divergence_rate']:.0f} %"]
                )
            out.extend(markdown_table(head, rows))
            out.append("")
    return "\n".join(out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bench", default="out/bench", type=Path)
    p.add_argument("--file", "--readme", dest="file", type=Path,
                   default=Path(__file__).resolve().parents[1] / "docs" / "bench.md",
                   help="the Markdown file with the marked block (default: docs/bench.md)")
    args = p.parse_args()
    text = args.file.read_text(encoding="utf-8")
    a, b = text.index(START) + len(START), text.index(END)
    args.file.write_text(text[:a] + "\n\n" + tables(args.bench) + "\n" + text[b:],
                         encoding="utf-8")
    print(f"rewrote the bench tables of {args.file}")


if __name__ == "__main__":
    main()
