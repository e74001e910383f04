"""The leaderboard of an experiment: changes against ``opsmc_do``, the aggregates per
(suite group, trainer, mode), the selection of each (trainer, mode)'s best seed, and
leaderboard.json / .csv / .md and runs.csv.

Everything here is a function of the stored run results, the baseline's per-episode
metrics, the learning curves and the library versions: the same inputs give the same
bytes (no timestamps; wall times are the runs' recorded ones).

Selection rule (``[select]``)
-----------------------------
Every run is also evaluated on the selection suite (a held-out suite: its seeds are
offset so that its episodes are not evaluation episodes). A run is *Pareto* on it when
in every group of that suite each IAE mean is at most ``opsmc_do``'s (change <= 0 %) and
each ISV mean at most :data:`PARETO_ISV_TOLERANCE` (5 %) above it. Per (trainer, mode)
the best run is the first of: the Pareto runs before the others, then the lowest IAE y_e
change (the mean over the selection suite's groups of the per-run change), then the
order of the seeds in the file. Its model is copied to ``best-models/<trainer>-<mode>``.
"""

from __future__ import annotations

import json
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from uuv_gym.commands.experiment.config import Experiment
from uuv_gym.commands.experiment.runs import BASELINE, RunSpec
from uuv_gym.commands.experiment.stats import (
    BOOTSTRAP_REPS,
    BOOTSTRAP_SEED,
    CONFIDENCE,
    PROFILE_REPS,
    aggregate_with_intervals,
    probability_of_improvement,
    run_changes,
)
from uuv_gym.commands.report import (
    csv_text,
    finite_or_none,
    fmt_g,
    fmt_pct,
    markdown_table,
    percent_change,
)
from uuv_gym.simulate import METRIC_KEYS, METRIC_LABELS

__all__ = [
    "FORMAT",
    "LEADERBOARD_COLUMNS",
    "PARETO_ISV_TOLERANCE",
    "RUNS_COLUMNS",
    "build_leaderboard",
    "format_csv",
    "format_json",
    "format_markdown",
    "format_runs_csv",
    "is_pareto",
    "select_best",
    "selection_rank",
]

#: Format tag of leaderboard.json.
FORMAT = "uuv-gym-experiment/1"
#: Largest ISV increase against opsmc_do of a Pareto run [%].
PARETO_ISV_TOLERANCE = 5.0

#: Columns of leaderboard.csv (one row per suite group x trainer-mode x metric).
LEADERBOARD_COLUMNS: tuple[str, ...] = (
    "suite", "group", "episodes", "trainer", "mode", "seeds", "metric",
    "iqm_change_pct", "iqm_ci95_low", "iqm_ci95_high",
    "mean_change_pct", "mean_ci95_low", "mean_ci95_high",
    "probability_of_improvement", "baseline_mean", "runs_mean",
)
#: Columns of runs.csv (one row per run x suite group).
RUNS_COLUMNS: tuple[str, ...] = (
    "run", "trainer", "mode", "seed", "hash", "timesteps", "train_seconds",
    "steps_per_second", "evaluate_seconds", "suite", "group", "episodes",
    *[f"{k}_{s}" for k in METRIC_KEYS for s in ("mean", "change_pct")],
    "select_pareto", "selected",
)


def _matrix(runs: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    return np.asarray([r[key] for r in runs], dtype=np.float64)


def _changes(evaluation: Mapping[str, Any], baseline: Mapping[str, Any]) -> dict[str, Any]:
    """Per group and metric: the change of the run's episode mean against the
    baseline's [%] (``None`` when undefined)."""
    out: dict[str, Any] = {}
    for g, eps in evaluation.items():
        base = baseline[g]
        out[g] = {
            k: percent_change(float(np.mean(eps[k])), float(np.mean(base[k])))
            for k in METRIC_KEYS
        }
    return out


def is_pareto(changes: Mapping[str, Mapping[str, Optional[float]]]) -> bool:
    """Whether every group's IAE changes are <= 0 % and ISV changes <=
    :data:`PARETO_ISV_TOLERANCE` (an undefined change fails)."""
    for per_metric in changes.values():
        for k in METRIC_KEYS:
            c = per_metric[k]
            limit = 0.0 if k.startswith("iae") else PARETO_ISV_TOLERANCE
            if c is None or c > limit:
                return False
    return True


def _select_score(changes: Mapping[str, Mapping[str, Optional[float]]]) -> Optional[float]:
    vals = [c["iae_ye"] for c in changes.values()]
    if not vals or any(v is None for v in vals):
        return None
    return float(np.mean(np.asarray(vals, dtype=np.float64)))


def selection_rank(pareto: bool, iae_ye_change_pct: Optional[float]) -> tuple[int, float]:
    """The selection rule's sort key (lower is better): Pareto runs first, then the
    lowest IAE y_e change (a run without one last)."""
    return (0 if pareto else 1,
            float("inf") if iae_ye_change_pct is None else float(iae_ye_change_pct))


def select_best(runs: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """The best run of every (trainer, mode) by the selection rule (module docstring).

    Parameters
    ----------
    runs : sequence of dict
        Leaderboard run records (with ``select_summary``), in file order.

    Returns
    -------
    dict
        ``<trainer>-<mode>`` -> ``{"run", "seed", "pareto", "iae_ye_change_pct"}``.
    """
    best: dict[str, dict[str, Any]] = {}
    order: dict[str, list[tuple[tuple[int, float, int], Mapping[str, Any]]]] = {}
    for i, r in enumerate(runs):
        s = r["select_summary"]
        if s is None:
            continue
        key = (*selection_rank(s["pareto"], s["iae_ye_change_pct"]), i)
        order.setdefault(r["label"], []).append((key, r))
    for label, cands in order.items():
        _, r = min(cands, key=lambda c: c[0])
        best[label] = {
            "run": r["key"],
            "dirname": r["dirname"],
            "trainer": r["trainer"],
            "mode": r["mode"],
            "seed": r["seed"],
            "pareto": r["select_summary"]["pareto"],
            "iae_ye_change_pct": r["select_summary"]["iae_ye_change_pct"],
        }
    return best


def build_leaderboard(
    exp: Experiment,
    spec: str,
    runs: Sequence[RunSpec],
    results: Sequence[Mapping[str, Any]],
    baseline: Mapping[str, Mapping[str, Any]],
    select_baseline: Optional[Mapping[str, Any]],
    versions: Mapping[str, Optional[str]],
) -> dict[str, Any]:
    """The content of leaderboard.json.

    Parameters
    ----------
    exp : Experiment
        The experiment.
    spec : str
        How it was given on the command line (``tiny``, a file).
    runs, results : sequences
        Every run and its stored result, in file order.
    baseline : mapping
        Suite name -> group name -> the baseline's per-episode record.
    select_baseline : mapping, optional
        Group name -> the baseline's per-episode record on the selection suite.
    versions : mapping
        Library versions.
    """
    run_records: list[dict[str, Any]] = []
    for run, res in zip(runs, results):
        changes = {s: _changes(ev, baseline[s]) for s, ev in res["evaluation"].items()}
        sel = None
        if res.get("select") is not None and select_baseline is not None:
            sc = _changes(res["select"], select_baseline)
            sel = {"pareto": is_pareto(sc), "iae_ye_change_pct": _select_score(sc),
                   "changes": sc}
        wall = res["wall_seconds"]
        train_s = float(wall["train"])
        run_records.append({
            "key": run.key,
            "label": run.label,
            "dirname": run.dirname,
            "hash": run.hash,
            "trainer": run.trainer,
            "mode": run.mode,
            "seed": run.seed,
            "timesteps": res["timesteps"],
            "hyperparameters": res["hyperparameters"],
            "versions": res["versions"],
            "wall_seconds": {"train": train_s, "evaluate": float(wall["evaluate"])},
            "steps_per_second": res["timesteps"] / train_s if train_s > 0 else None,
            "changes": changes,
            "select_summary": sel,
            "evaluation": res["evaluation"],
            "select": res.get("select"),
        })
    best = select_best(run_records) if exp.select is not None else {}
    chosen = {b["run"] for b in best.values()}
    for r in run_records:
        r["selected"] = r["key"] in chosen

    labels: list[str] = []
    for r in run_records:
        if r["label"] not in labels:
            labels.append(r["label"])
    groups: list[dict[str, Any]] = []
    for suite in exp.evaluate.suites:
        for g in suite.groups:
            base = baseline[suite.name][g.name]
            rows = []
            for label in labels:
                mine = [r for r in run_records if r["label"] == label]
                eps = [r["evaluation"][suite.name][g.name] for r in mine]
                scores = np.column_stack([
                    run_changes(_matrix(eps, k), base[k]) for k in METRIC_KEYS
                ])
                agg = aggregate_with_intervals(scores)
                metrics: dict[str, Any] = {}
                for j, k in enumerate(METRIC_KEYS):
                    x = _matrix(eps, k)
                    metrics[k] = {
                        **agg[j],
                        "probability_of_improvement": probability_of_improvement(x, base[k]),
                        "per_run_change_pct": [finite_or_none(v) for v in scores[:, j]],
                        "baseline_mean": float(np.mean(base[k])),
                        "runs_mean": float(np.mean(x)),
                    }
                rows.append({
                    "label": label,
                    "trainer": mine[0]["trainer"],
                    "mode": mine[0]["mode"],
                    "seeds": [r["seed"] for r in mine],
                    "metrics": metrics,
                })
            groups.append({"suite": suite.name, "group": g.name, "episodes": g.episodes,
                           "rows": rows})

    training = []
    for label in labels:
        mine = [r for r in run_records if r["label"] == label]
        tr = np.asarray([r["wall_seconds"]["train"] for r in mine], dtype=np.float64)
        ev = np.asarray([r["wall_seconds"]["evaluate"] for r in mine], dtype=np.float64)
        steps = np.asarray([r["timesteps"] for r in mine], dtype=np.float64)
        training.append({
            "label": label, "trainer": mine[0]["trainer"], "mode": mine[0]["mode"],
            "runs": len(mine), "timesteps_mean": float(steps.mean()),
            "train_seconds_mean": float(tr.mean()),
            "train_seconds_total": float(tr.sum()),
            "steps_per_second": float(steps.sum() / tr.sum()) if tr.sum() > 0 else None,
            "evaluate_seconds_mean": float(ev.mean()),
        })

    return {
        "format": FORMAT,
        "name": exp.name,
        "command": f"uuv-gym experiment {spec}",
        "versions": dict(versions),
        "experiment": exp.to_dict(),
        "statistics": {
            "baseline": BASELINE,
            "score": "per-run change of the episode mean against the baseline's on the "
                     "same episodes [%] (lower is better)",
            "aggregates": "IQM (25 % trimmed mean) and mean over seeds, stratified "
                          "bootstrap (rliable), percentile intervals",
            "confidence": CONFIDENCE,
            "bootstrap_reps": BOOTSTRAP_REPS,
            "bootstrap_seed": BOOTSTRAP_SEED,
            "probability_of_improvement": "rliable on per-episode metrics, episodes as "
                                          "tasks: P(seed's metric < baseline's)",
            "profile": "fraction of (seed, episode) pairs whose per-episode reduction "
                       "against the baseline exceeds tau",
            "profile_reps": PROFILE_REPS,
            "pareto": f"IAE change <= 0 %, ISV change <= {PARETO_ISV_TOLERANCE:g} % in "
                      "every group",
            "select": "Pareto runs first, then the lowest IAE y_e change (mean over the "
                      "selection suite's groups), then seed order",
        },
        "baseline": {"controller": BASELINE, "evaluation": baseline,
                     "select": select_baseline},
        "groups": groups,
        "training": training,
        "best_models": best if exp.select is not None else None,
        "runs": run_records,
    }


def format_json(board: Mapping[str, Any]) -> str:
    """leaderboard.json text: compact JSON on one line, with a final newline.

    The board holds every run's per-episode metrics, so indentation would more than
    double the file; ``json.load`` reads it the same, and ``python -m json.tool`` shows
    it indented.
    """
    return json.dumps(board, separators=(",", ":"), allow_nan=False) + "\n"


def _ci(v: Optional[Sequence[float]]) -> str:
    if v is None:
        return ""
    return f" [{v[0]:+.1f}, {v[1]:+.1f}]"


def _poi(v: Optional[float]) -> str:
    return "-" if v is None else f"{v:.2f}"


def format_markdown(board: Mapping[str, Any]) -> str:
    """leaderboard.md: per suite group the IQM, mean and probability of improvement
    tables, then the runs and the best models."""
    exp = board["experiment"]
    v = board["versions"]
    lines = [f"# Experiment `{board['name']}`", ""]
    if exp["description"]:
        lines += [exp["description"], ""]
    lines += [
        f"Reproduce: `{board['command']}`.",
        "",
        "Versions: " + ", ".join(f"{k} {x}" for k, x in v.items() if x is not None) + ".",
        "",
        f"Changes against `{BASELINE}` on the same episodes [%], lower is better. Score "
        "of a run: the change of its episode mean. IQM (25 % trimmed mean) and mean over "
        f"the seeds with {int(CONFIDENCE * 100)} % stratified-bootstrap intervals "
        f"(rliable, {BOOTSTRAP_REPS} resamples, percentile method). P(improvement): the "
        f"probability that a seed's metric on an episode is below `{BASELINE}`'s "
        "(rliable, episodes as tasks).",
        "",
    ]
    head = ["trainer", "mode", "seeds", *[METRIC_LABELS[k] for k in METRIC_KEYS]]
    for g in board["groups"]:
        lines += [f"## {g['suite']} / {g['group']} ({g['episodes']} episodes)", ""]
        for title, stat in (("IQM over seeds", "iqm"), ("Mean over seeds", "mean")):
            lines += [f"{title} [95 % CI]:", ""]
            rows = [
                [r["trainer"], r["mode"], str(len(r["seeds"])),
                 *[fmt_pct(r["metrics"][k][stat]) + _ci(r["metrics"][k][f"{stat}_ci95"])
                   for k in METRIC_KEYS]]
                for r in g["rows"]
            ]
            lines += markdown_table(head, rows) + [""]
        lines += [f"P(improvement over {BASELINE}):", ""]
        rows = [
            [r["trainer"], r["mode"], str(len(r["seeds"])),
             *[_poi(r["metrics"][k]["probability_of_improvement"]) for k in METRIC_KEYS]]
            for r in g["rows"]
        ]
        lines += markdown_table(head, rows) + [""]

    lines += [
        "## Training", "",
        "Wall times of `model.learn` and of the evaluation per run (each run on "
        f"{exp['train']['threads']} thread(s)); steps/s = all steps / all training time.",
        "",
    ]
    rows = [
        [t["trainer"], t["mode"], str(t["runs"]), fmt_g(t["timesteps_mean"]),
         f"{t['train_seconds_mean']:.1f}", fmt_g(t["steps_per_second"]),
         f"{t['evaluate_seconds_mean']:.1f}"]
        for t in board["training"]
    ]
    lines += markdown_table(["trainer", "mode", "runs", "timesteps", "train [s] (mean)",
                             "steps/s", "evaluate [s] (mean)"], rows) + [""]

    lines += ["## Runs", ""]
    group_cols = [(g["suite"], g["group"]) for g in board["groups"]]
    rhead = ["run", "timesteps", "train [s]", "steps/s", "evaluate [s]",
             *[f"IAE y_e {s}/{gn}" for s, gn in group_cols]]
    if board["best_models"] is not None:
        rhead += ["select: Pareto", "select: IAE y_e", "best"]
    rows = []
    for r in board["runs"]:
        row = [f"`{r['key']}`", str(r["timesteps"]), f"{r['wall_seconds']['train']:.1f}",
               fmt_g(r["steps_per_second"]), f"{r['wall_seconds']['evaluate']:.1f}",
               *[fmt_pct(r["changes"][s][gn]["iae_ye"]) for s, gn in group_cols]]
        if board["best_models"] is not None:
            sel = r["select_summary"]
            row += ["yes" if sel["pareto"] else "no", fmt_pct(sel["iae_ye_change_pct"]),
                    "yes" if r["selected"] else ""]
        rows.append(row)
    lines += markdown_table(rhead, rows) + [""]

    if board["best_models"] is not None:
        sel = exp["select"]
        lines += [
            "## Best models", "",
            f"Chosen per (trainer, mode) on the held-out suite `{sel['suite']}` (seed "
            f"offset {sel['seed_offset']}, episodes "
            f"{sel['episodes'] if sel['episodes'] is not None else 'as the suite'}): "
            f"Pareto runs first (IAE <= {BASELINE}, ISV <= +{PARETO_ISV_TOLERANCE:g} % in "
            "every group), then the lowest IAE y_e change.", "",
        ]
        rows = [
            [b["trainer"], b["mode"], f"`{b['run']}`", "yes" if b["pareto"] else "no",
             fmt_pct(b["iae_ye_change_pct"]), f"best-models/{label.replace(':', '-')}.zip"]
            for label, b in board["best_models"].items()
        ]
        lines += markdown_table(
            ["trainer", "mode", "run", "Pareto", "IAE y_e change", "model"], rows
        ) + [""]
    return "\n".join(lines)


def format_csv(board: Mapping[str, Any]) -> str:
    """leaderboard.csv: one row per suite group x (trainer, mode) x metric."""
    rows: list[list[Any]] = []
    for g in board["groups"]:
        for r in g["rows"]:
            for k in METRIC_KEYS:
                m = r["metrics"][k]
                iqm_ci = m["iqm_ci95"] or [None, None]
                mean_ci = m["mean_ci95"] or [None, None]
                rows.append([
                    g["suite"], g["group"], g["episodes"], r["trainer"], r["mode"],
                    len(r["seeds"]), k, m["iqm"], iqm_ci[0], iqm_ci[1], m["mean"],
                    mean_ci[0], mean_ci[1], m["probability_of_improvement"],
                    m["baseline_mean"], m["runs_mean"],
                ])
    return csv_text(LEADERBOARD_COLUMNS, rows)


def format_runs_csv(board: Mapping[str, Any]) -> str:
    """runs.csv: one row per run x suite group."""
    rows: list[list[Any]] = []
    for r in board["runs"]:
        sel = r["select_summary"]
        for suite, per_group in r["evaluation"].items():
            for gname, eps in per_group.items():
                ch = r["changes"][suite][gname]
                cells: list[Any] = []
                for k in METRIC_KEYS:
                    cells += [float(np.mean(eps[k])), ch[k]]
                rows.append([
                    r["key"], r["trainer"], r["mode"], r["seed"], r["hash"],
                    r["timesteps"], r["wall_seconds"]["train"], r["steps_per_second"],
                    r["wall_seconds"]["evaluate"], suite, gname, len(eps["seed"]),
                    *cells, None if sel is None else sel["pareto"], r["selected"],
                ])
    return csv_text(RUNS_COLUMNS, rows)
