"""Experiment `init` (Fig 8 of "Learning from Failed Demonstrations in Unreliable Systems",
section III): the MultiDonut started from 5 human demonstrations or 5 random points, in 1-D (ΔT)
and 2-D (ΔT, v), on the noise-free Fitness Gaussian; Measures 1 and 2, with the baselines on the
same seeds and the same initial points."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

from robota_gui.experiments.ablations import STRATEGIES, make_strategy
from robota_gui.experiments.experiment_runs import (
    BOUNDS,
    ExperimentConfig,
    ExperimentError,
    HumanSubject,
    StopFlag,
    fitness_run,
    human_init,
    outcome_metrics,
    random_init,
    run_cells,
    table1_fg,
)
from robota_gui.experiments.runs_summary import (
    Check,
    ExperimentProgress,
    ExperimentResult,
    FigureSpec,
    lookup,
    short_name,
    summarise_rows,
)

NAME = "init"
COLUMNS = (
    "run", "seed", "dims", "init", "strategy", "subject", "n_init_successes", "n_trials",
    "first_success", "measure1", "measure2", "third_block", "after10", "outcomes",
)  # fmt: skip
METRICS = ("measure1", "measure2", "after10", "first_success", "n_trials")


def run(
    config: ExperimentConfig,
    subjects: list[HumanSubject],
    *,
    strategies: tuple[str, ...] = STRATEGIES,
    stop: StopFlag = None,
) -> Iterator[ExperimentProgress | ExperimentResult]:
    """Yields progress after each cell (run × dims × initialisation, every strategy), then the
    `ExperimentResult`. Cells go through `map_cells` on ``config.workers`` processes or
    ``config.dask``; rows come back in cell order, so the files are the same whatever the
    count."""
    usable = [s for s in subjects if len(s.trials) >= config.n_init]
    if not usable:
        raise ExperimentError(
            f"no volunteer has {config.n_init} decided trials; record sessions or run "
            "`robota-gui demo-data` first"
        )
    cells = [
        _Cell(r, dims, init_name, usable[r % len(usable)], config, tuple(strategies))
        for r in range(config.runs)
        for dims in (1, 2)
        for init_name in ("human", "random")
    ]
    rows: list[dict] = []
    yield from run_cells(
        NAME, _run_cell, cells, config, rows, n_per_cell=len(strategies), stop=stop,
        label=lambda c: f"run {c.r + 1}: {c.dims}D {c.init_name}",
    )  # fmt: skip
    if len(rows) < len(cells) * len(strategies):
        return  # stopped
    yield build_result(rows, config, strategies, [s.subject_id for s in usable])


@dataclass(frozen=True)
class _Cell:
    r: int
    dims: int
    init_name: str
    subject: HumanSubject
    config: ExperimentConfig
    strategies: tuple[str, ...]


def _run_cell(cell: _Cell) -> list[dict]:
    """Every strategy of one run, dims and initialisation, on the same seed and points."""
    config, dims = cell.config, cell.dims
    seed = config.seed + cell.r
    fg = table1_fg(dims)
    if cell.init_name == "human":
        init = human_init(cell.subject, dims, config.n_init)
    else:
        init = random_init(dims, seed, config.n_init)
    n_init_ok = int(sum(bool(fg.is_success([p.x])[0]) for p in init))
    rows = []
    for strategy in cell.strategies:
        learner = make_strategy(strategy, BOUNDS[dims], fg, seed, config.md_options)
        events = fitness_run(learner, init, config.max_trials)
        m = outcome_metrics([bool(e.success) for e in events])
        rows.append(
            {
                "run": cell.r + 1,
                "seed": seed,
                "dims": f"{dims}D",
                "init": cell.init_name,
                "strategy": strategy,
                "subject": cell.subject.subject_id if cell.init_name == "human" else "",
                "n_init_successes": n_init_ok,
                **m,
            }
        )
    return rows


def build_result(rows, config, strategies, subject_ids) -> ExperimentResult:
    summary = summarise_rows(rows, ("dims", "init", "strategy"), METRICS)
    result = ExperimentResult(
        name=NAME,
        raw_columns=COLUMNS,
        raw_rows=tuple(rows),
        summary=tuple(summary),
        checks=(),
        figures=(),
    )
    checks = tuple(_checks(result, config))
    figures = []
    for metric, label in (("measure1", "trials to 10 successes"), ("measure2", "success rate")):
        groups = []
        for dims in ("1D", "2D"):
            for init in ("human", "random"):
                for strategy in strategies:
                    vals = tuple(
                        float(x[metric])
                        for x in rows
                        if x["dims"] == dims
                        and x["init"] == init
                        and x["strategy"] == strategy
                        and x[metric] is not None
                        and not _isnan(x[metric])
                    )
                    groups.append((f"{dims} {init[0].upper()} {short_name(strategy)}", vals))
        figures.append(
            FigureSpec(
                name=f"{NAME}_{metric}",
                title=f"Fig 8: {'Measure 1' if metric == 'measure1' else 'Measure 2'}, "
                "H human vs R random initialisation",
                kind="groups",
                y_label=label,
                groups=tuple(groups),
            )
        )
    return ExperimentResult(
        name=NAME,
        raw_columns=COLUMNS,
        raw_rows=tuple(rows),
        summary=tuple(summary),
        checks=checks,
        figures=tuple(figures),
        settings={
            "runs": config.runs,
            "seed": config.seed,
            "learner options": config.md_options or "defaults",
            "n_init": config.n_init,
            "max_trials": config.max_trials,
            "oracle": "Table I Fitness Gaussian (noise-free)",
            "volunteers": ", ".join(subject_ids),
        },
        notes=(
            "Measure 1: trial (initial points included) of the 10th success; Measure 2: success "
            "rate from the first to the 10th success; after10: success rate of the 10 trials "
            "right after the 10th success.",
            f"Runs that never reach 10 successes within {config.max_trials} trials count as "
            "missing in Measure 1.",
        ),
    )


def _isnan(v) -> bool:
    return isinstance(v, float) and math.isnan(v)


def _checks(result: ExperimentResult, config: ExperimentConfig) -> list[Check]:
    m = {
        (d, i): lookup(result, f"{d} / {i} / multidonut", "measure1")
        for d in ("1D", "2D")
        for i in ("human", "random")
    }
    out = []
    if all(s.n for s in m.values()):
        gain1 = m[("1D", "random")].median - m[("1D", "human")].median
        gain2 = m[("2D", "random")].median - m[("2D", "human")].median
        out.append(
            Check(
                "human initialisation helps more in 2D than in 1D (Measure 1)",
                gain2 > gain1,
                f"median Measure 1, random minus human: 1D {gain1:+.1f} trials "
                f"({m[('1D', 'random')].median:.1f} vs {m[('1D', 'human')].median:.1f}), "
                f"2D {gain2:+.1f} trials ({m[('2D', 'random')].median:.1f} vs "
                f"{m[('2D', 'human')].median:.1f}).",
            )
        )
    else:
        out.append(Check("human initialisation helps more in 2D than in 1D", None, "no data"))
    after = [lookup(result, f"{d} / {i} / multidonut", "after10") for d in ("1D", "2D")
             for i in ("human", "random")]  # fmt: skip
    means = [s.mean for s in after if s.n]
    if means:
        lo = min(means)
        out.append(
            Check(
                "after 10 successes the MultiDonut succeeds 90–100 % of the time",
                lo >= 0.9,
                "mean success rate of the 10 trials after the 10th success: "
                + ", ".join(
                    f"{d} {i} {s.mean:.1%}"
                    for (d, i), s in zip(
                        [(d, i) for d in ("1D", "2D") for i in ("human", "random")],
                        after,
                        strict=True,
                    )
                    if s.n
                )
                + ".",
            )
        )
    m1_2d = m[("2D", "human")]
    m1_1d = m[("1D", "human")]
    if m1_1d.n and m1_2d.n:
        out.append(
            Check(
                "the MultiDonut converges faster in 1D than in 2D",
                m1_1d.median < m1_2d.median,
                f"median Measure 1 (human init) 1D {m1_1d.median:.1f}, 2D {m1_2d.median:.1f}.",
            )
        )
    return out
