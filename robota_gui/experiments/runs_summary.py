"""Summaries of experiment runs: mean ± SD, median and IQR per group, the checks of the paper's
qualitative results, and writing them as CSV and Markdown (no Qt, no devices)."""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: Short strategy names for figure axes (the full names are in the CSV and the tables).
SHORT_NAMES = {
    "multidonut": "MD",
    "multidonut-adapt": "MD-adapt",
    "uniform-random": "rand",
    "repeat-last-success": "rep-last",
    "repeat-first-success": "rep-1st",
    "repeat-fixed": "fixed",
    "gaussian-no-holes": "no-holes",
    "humans": "humans",
}
STRATEGY_LEGEND = (
    "MD MultiDonut · MD-adapt MultiDonut with the wear options · "
    "rand uniform random · rep-last / rep-1st repeat last / first success · "
    "no-holes ablation"
)


def short_name(strategy: str) -> str:
    return SHORT_NAMES.get(strategy, strategy)


SUMMARY_COLUMNS = ("group", "metric", "n", "mean", "sd", "median", "q1", "q3", "n_missing")


@dataclass(frozen=True)
class Summary:
    """Statistics of one metric over runs; NaN values (e.g. never reached) are counted apart."""

    n: int
    mean: float
    sd: float
    median: float
    q1: float
    q3: float
    n_missing: int = 0

    @classmethod
    def of(cls, values: Iterable[float | None]) -> Summary:
        raw = [math.nan if v is None else float(v) for v in values]
        a = np.array([v for v in raw if math.isfinite(v)], dtype=float)
        missing = len(raw) - a.size
        if a.size == 0:
            return cls(0, math.nan, math.nan, math.nan, math.nan, math.nan, missing)
        q1, med, q3 = np.percentile(a, [25, 50, 75])
        sd = float(a.std(ddof=1)) if a.size > 1 else math.nan
        return cls(int(a.size), float(a.mean()), sd, float(med), float(q1), float(q3), missing)

    def text(self, digits: int = 1) -> str:
        if self.n == 0:
            return "n/a"
        return (
            f"{self.mean:.{digits}f} ± {self.sd:.{digits}f} (median {self.median:.{digits}f}, "
            f"IQR {self.q1:.{digits}f}–{self.q3:.{digits}f})"
        )


@dataclass(frozen=True)
class Check:
    """A qualitative result of the paper and whether it holds here (None: cannot tell)."""

    claim: str
    holds: bool | None
    detail: str

    @property
    def verdict(self) -> str:
        return {True: "holds", False: "does NOT hold", None: "undecided"}[self.holds]


@dataclass(frozen=True)
class FigureSpec:
    """A figure described without Qt; `robota_gui.gui.figures` renders it.

    kind "groups": per group a set of values (drawn as points with mean ± SD); "outcomes": rows
    of hit/miss squares (Fig 3, Fig 10), ``rows`` = (label, outcomes) with True/False/None.
    """

    name: str
    title: str
    kind: str
    y_label: str = ""
    groups: tuple[tuple[str, tuple[float, ...]], ...] = ()
    rows: tuple[tuple[str, tuple[bool | None, ...]], ...] = ()


@dataclass(frozen=True)
class ExperimentResult:
    """Everything an experiment produced: raw per-run rows, the summary, checks, figures."""

    name: str
    raw_columns: tuple[str, ...]
    raw_rows: tuple[Mapping[str, Any], ...]
    summary: tuple[tuple[str, str, Summary], ...]  # (group, metric, summary)
    checks: tuple[Check, ...]
    figures: tuple[FigureSpec, ...]
    settings: Mapping[str, Any] = field(default_factory=dict)
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class ExperimentProgress:
    """Progress of a running experiment (immutable: crosses to the GUI thread)."""

    name: str
    n_done: int
    n_total: int
    message: str = ""


def summarise_rows(
    rows: Sequence[Mapping[str, Any]], group_key: str | Sequence[str], metrics: Sequence[str]
) -> list[tuple[str, str, Summary]]:
    """Group `rows` by `group_key` (one column or several joined by " / ") and summarise each
    metric column, in first-seen group order."""
    keys = (group_key,) if isinstance(group_key, str) else tuple(group_key)
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(" / ".join(str(row[k]) for k in keys), []).append(row)
    out = []
    for g, members in groups.items():
        for m in metrics:
            out.append((g, m, Summary.of(_num(r.get(m)) for r in members)))
    return out


def _num(v: Any) -> float:
    if v is None or v == "":
        return math.nan
    if isinstance(v, bool):
        return float(v)
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def lookup(result: ExperimentResult, group: str, metric: str) -> Summary:
    for g, m, s in result.summary:
        if g == group and m == metric:
            return s
    return Summary.of([])


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return ""
        return repr(round(v, 6))
    if isinstance(v, bool):
        return "true" if v else "false"
    if v is None:
        return ""
    return str(v)


def write_result(result: ExperimentResult, out_dir: str | Path) -> list[Path]:
    """Write ``<name>_runs.csv``, ``<name>_summary.csv`` and ``<name>_summary.md``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    raw = out / f"{result.name}_runs.csv"
    with raw.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(result.raw_columns)
        for row in result.raw_rows:
            w.writerow([_fmt(row.get(c)) for c in result.raw_columns])
    summ = out / f"{result.name}_summary.csv"
    with summ.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(SUMMARY_COLUMNS)
        for g, m, s in result.summary:
            w.writerow(
                [
                    g,
                    m,
                    s.n,
                    _fmt(s.mean),
                    _fmt(s.sd),
                    _fmt(s.median),
                    _fmt(s.q1),
                    _fmt(s.q3),
                    s.n_missing,
                ]
            )
    md = out / f"{result.name}_summary.md"
    md.write_text(markdown(result), encoding="utf-8")
    return [raw, summ, md]


def markdown(result: ExperimentResult) -> str:
    """The summary as Markdown: settings, the table, the paper's claims checked, notes."""
    lines = [f"# Experiment `{result.name}`", ""]
    if result.settings:
        lines.append(
            "Settings: " + ", ".join(f"{k} = {v}" for k, v in result.settings.items()) + "."
        )
        lines.append("")
    lines += [
        "| group | metric | n | mean ± SD | median | IQR | missing |",
        "|---|---|---|---|---|---|---|",
    ]
    for g, m, s in result.summary:
        if s.n:
            ms = f"{s.mean:.3g} ± {s.sd:.3g}" if math.isfinite(s.sd) else f"{s.mean:.3g}"
            lines.append(
                f"| {g} | {m} | {s.n} | {ms} | {s.median:.3g} | {s.q1:.3g}–{s.q3:.3g} | "
                f"{s.n_missing} |"
            )
        else:
            lines.append(f"| {g} | {m} | 0 | n/a | n/a | n/a | {s.n_missing} |")
    lines += ["", "## The paper's results, checked in our simulator", ""]
    for c in result.checks:
        lines.append(f"- **{c.verdict}**: {c.claim}. {c.detail}")
    if result.notes:
        lines += ["", "## Notes", ""]
        lines += [f"- {n}" for n in result.notes]
    lines.append("")
    return "\n".join(lines)
