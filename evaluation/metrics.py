"""Metrics of the open-ended protocol (Sect. 8.2), their tables and the Fig. 4 plots.

- QCI: question/correction iterations (asks) of a run.
- TLC: categories taught.
- AIC: views stored per category, ``(3 per teach + 1 per correction) / TLC``.
- GCA: correct answers / all asks, over the whole run.
- ACA: mean protocol success at the threshold crossings (and at a breakpoint).
- Unknown rate: asks answered ``Unknown`` / all asks (0 for a closed-set learner).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .results import ExperimentResult

__all__ = ["METRICS", "protocol_metrics", "summarise", "write_table", "write_trace",
           "plot_protocol_figures", "accuracy_by_categories", "confusions", "write_confusions"]

METRICS = ("QCI", "TLC", "AIC", "GCA", "ACA")


def protocol_metrics(*, n_asks: int, n_correct: int, n_taught: int, stored_views: int,
                     aca_values: Sequence[float], n_learned: int,
                     n_unknown: int = 0) -> dict[str, float]:
    """QCI, TLC, AIC, GCA, ACA of one run (plus ``learned``: categories past the threshold,
    and ``unknown_rate``: the share of asks answered Unknown).

    Examples
    --------
    >>> m = protocol_metrics(n_asks=10, n_correct=7, n_taught=3, stored_views=12,
    ...                      aca_values=[0.8, 0.7], n_learned=3)
    >>> m["AIC"], m["GCA"], round(m["ACA"], 2)
    (4.0, 0.7, 0.75)
    """
    return {
        "QCI": int(n_asks),
        "TLC": int(n_taught),
        "AIC": stored_views / n_taught if n_taught else math.nan,
        "GCA": n_correct / n_asks if n_asks else math.nan,
        "ACA": float(np.mean(aca_values)) if len(aca_values) else math.nan,
        "learned": int(n_learned),
        "unknown_rate": n_unknown / n_asks if n_asks else math.nan,
    }


def summarise(results: Sequence[ExperimentResult]) -> dict[str, Any]:
    """``runs`` (one object per run) and the ``mean`` and ``std`` of every metric."""
    runs = [r.summary() for r in results]
    mean, std = {}, {}
    for name in (*METRICS, "learned", "unknown_rate"):
        values = np.array([run[name] for run in runs], dtype=float)
        finite = values[np.isfinite(values)]
        mean[name] = float(finite.mean()) if len(finite) else math.nan
        std[name] = float(finite.std(ddof=1)) if len(finite) > 1 else (0.0 if len(finite) else math.nan)
    reasons: dict[str, int] = {}
    for run in runs:
        reasons[run["stop_reason"]] = reasons.get(run["stop_reason"], 0) + 1
    return {"runs": runs, "mean": mean, "std": std, "stop_reasons": reasons}


def _fmt(value: float, digits: int) -> str:
    return "" if value is None or not np.isfinite(value) else f"{value:.{digits}f}"


def write_table(path: str | Path, summary: dict[str, Any]) -> Path:
    """A CSV in the layout of Table 2 (EXP#, #QCI, #TLC, #AIC, GCA (%), ACA (%)), plus the
    stop reason, seed and Unknown rate of each run, then mean and std rows."""
    path = Path(path)
    header = ["EXP#", "#QCI", "#TLC", "#AIC", "GCA (%)", "ACA (%)", "stop_reason", "seed",
              "Unknown (%)"]
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        for i, run in enumerate(summary["runs"], start=1):
            writer.writerow([i, run["QCI"], run["TLC"], _fmt(run["AIC"], 2),
                             _fmt(100 * run["GCA"], 0), _fmt(100 * run["ACA"], 0),
                             run["stop_reason"], run["seed"],
                             _fmt(100 * run.get("unknown_rate", math.nan), 1)])
        for name in ("mean", "std"):
            row = summary[name]
            writer.writerow([name, _fmt(row["QCI"], 1), _fmt(row["TLC"], 1), _fmt(row["AIC"], 2),
                             _fmt(100 * row["GCA"], 1), _fmt(100 * row["ACA"], 1), "", "",
                             _fmt(100 * row["unknown_rate"], 1)])
    return path


def write_trace(path: str | Path, result: ExperimentResult) -> Path:
    """Every ask of a run: iteration, k, true, predicted, correct, unknown, n_known, success,
    view."""
    path = Path(path)
    rows = result.trace.rows()
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["iteration", "k", "true", "predicted",
                                                    "correct", "unknown", "n_known", "success",
                                                    "view"])
        writer.writeheader()
        for row in rows:
            row = dict(row)
            row["correct"] = int(row["correct"])
            row["unknown"] = int(row["unknown"])
            row["success"] = f"{row['success']:.4f}"
            writer.writerow(row)
    return path


def confusions(results: Sequence[ExperimentResult], last_phase_only: bool = False
               ) -> list[dict[str, Any]]:
    """Wrong answers counted by (true category, answer), most frequent first.

    ``last_phase_only`` keeps the asks after the last introduction of each run: where
    a run that stopped at a breakpoint failed.
    """
    counts: dict[tuple[str, str], int] = {}
    asked: dict[str, int] = {}
    for result in results:
        trace = result.trace
        start = 0
        if last_phase_only and result.introductions:
            start = result.introductions[-1]["iteration"]
        for true, predicted, correct in zip(trace.true[start:], trace.predicted[start:],
                                            trace.correct[start:]):
            asked[str(true)] = asked.get(str(true), 0) + 1
            if not correct:
                key = (str(true), str(predicted))
                counts[key] = counts.get(key, 0) + 1
    rows = [{"true": t, "answer": p, "count": c, "share_of_asks": c / asked[t]}
            for (t, p), c in counts.items()]
    return sorted(rows, key=lambda r: (-r["count"], r["true"], r["answer"]))


def write_confusions(path: str | Path, results: Sequence[ExperimentResult]) -> Path:
    """``confusions.csv``: every (true, answer) pair of the wrong answers over all runs,
    with its count and its share of the asks of that true category."""
    path = Path(path)
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["true", "answer", "count", "share_of_asks"])
        writer.writeheader()
        for row in confusions(results):
            writer.writerow({**row, "share_of_asks": f"{row['share_of_asks']:.4f}"})
    return path


def accuracy_by_categories(result: ExperimentResult) -> tuple[np.ndarray, np.ndarray]:
    """Global accuracy so far at the end of each category's phase, against the categories
    known then (the curve of Fig. 4, left)."""
    correct = np.asarray(result.trace.correct, dtype=float)
    n_known = np.asarray(result.trace.n_known)
    if len(correct) == 0:
        return np.zeros(0), np.zeros(0)
    cumulative = np.cumsum(correct) / np.arange(1, len(correct) + 1)
    ends = np.flatnonzero(np.diff(n_known, append=-1) != 0)  # last ask of each phase
    return n_known[ends], cumulative[ends]


def _finish_runs_plot(plt, fig, ax, title: str, n_runs: int, legend_loc: str, path: Path) -> Path:
    """Grid, title and (for at most ten runs) the legend of a one-curve-per-run plot; saved to
    ``path`` and closed."""
    ax.grid(alpha=0.3)
    ax.set_title(title.strip())
    if n_runs <= 10:
        ax.legend(fontsize=7, ncol=2, loc=legend_loc)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_protocol_figures(results: Sequence[ExperimentResult], out: str | Path,
                          threshold: float = 0.67, title: str = "") -> list[Path]:
    """The plots of Fig. 4 (and the protocol success), one PNG each, in ``out``.

    ``global_accuracy.png``: global accuracy against the number of learned categories;
    ``learned_categories.png``: categories learned against protocol iterations;
    ``protocol_success.png``: the success of every iteration with the threshold.
    """
    from .reporting import pyplot

    plt = pyplot()
    out = Path(out)
    colours = plt.cm.tab10(np.linspace(0, 1, 10))
    paths = []

    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    for i, r in enumerate(results):
        x, y = accuracy_by_categories(r)
        ax.plot(x, 100 * y, "-", color=colours[i % 10], lw=1.2, label=f"EXP {i + 1}")
    ax.set_xlabel("number of learned categories")
    ax.set_ylabel("global classification accuracy (%)")
    ax.set_ylim(0, 102)
    paths.append(_finish_runs_plot(plt, fig, ax, f"Global accuracy vs learned categories {title}",
                                   len(results), "lower left", out / "global_accuracy.png"))

    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    for i, r in enumerate(results):
        iterations = [0] + [c["iteration"] for c in r.crossings] + [len(r.trace)]
        learned = [1] + [c["n_known"] for c in r.crossings] + [len(r.crossings) + 1]
        ax.step(iterations, learned, where="post", color=colours[i % 10], lw=1.2,
                label=f"EXP {i + 1}")
    ax.set_xlabel("protocol iterations (asks)")
    ax.set_ylabel("learned categories")
    paths.append(_finish_runs_plot(plt, fig, ax, f"Learned categories vs iterations {title}",
                                   len(results), "lower right", out / "learned_categories.png"))

    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=120)
    first = results[0]
    it = np.asarray(first.trace.iteration)
    ax.plot(it, first.trace.success, color=colours[0], lw=0.8, label="protocol success (EXP 1)")
    for c in first.introductions[2:]:
        ax.axvline(c["iteration"] + 0.5, color="0.75", lw=0.5, zorder=0)
    ax.axhline(threshold, color="tab:red", ls="--", lw=1.0, label=f"threshold {threshold}")
    ax.set_xlabel("protocol iterations (asks)")
    ax.set_ylabel("success over the last 3n asks")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(f"Protocol success (grey lines: a new category) {title}".strip())
    fig.tight_layout()
    paths.append(out / "protocol_success.png")
    fig.savefig(paths[-1])
    plt.close(fig)
    return paths
