"""Experiment `humans` (Fig 9 of "Learning from Failed Demonstrations in Unreliable Systems",
section III): the volunteers who reached 10 successes (judged by the Fitness Gaussian, as the
paper does) against the MultiDonut started from their demonstrations, in 1-D and 2-D, Measures
1 and 2; the baselines run on the same seeds and initial points."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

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
    point_of,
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
from robota_gui.experiments.session_stats import StatsError, decided_trials, fitness_separation

NAME = "humans"
COLUMNS = ("run", "seed", "dims", "strategy", "subject", "n_trials", "first_success", "measure1",
           "measure2", "third_block", "after10", "outcomes")  # fmt: skip
METRICS = ("measure1", "measure2", "first_success")


#: Where the Fitness Gaussian comes from: fitted on the volunteers' own hits (section II-F: "a
#: Gaussian on a set of successful human trials", threshold by Youden's J), or Table I's.
FITNESS_SOURCES = ("sessions", "table1")


def fitness_for(subjects: list[HumanSubject], dims: int, source: str = "sessions"):
    """The Fitness Gaussian that judges humans and learners alike in this experiment."""
    if source == "table1":
        return table1_fg(dims)
    if source != "sessions":
        raise ExperimentError(f"fitness must be one of {', '.join(FITNESS_SOURCES)}")
    trials = decided_trials([t for s in subjects for t in s.trials])
    try:
        return fitness_separation(trials, dims).fitness
    except StatsError as exc:
        raise ExperimentError(f"cannot fit the Fitness Gaussian on the sessions: {exc}") from None


def human_outcomes(subject: HumanSubject, dims: int, fg=None) -> list[bool]:
    """The volunteer's trials in order, judged by `fg` (default: Table I's)."""
    fg = fg if fg is not None else table1_fg(dims)
    if not subject.trials:
        return []
    pts = [point_of(t, dims) for t in subject.trials]
    return [bool(x) for x in fg.is_success(pts)]


def run(
    config: ExperimentConfig,
    subjects: list[HumanSubject],
    *,
    strategies: tuple[str, ...] = STRATEGIES,
    fitness: str = "sessions",
    stop: StopFlag = None,
) -> Iterator[ExperimentProgress | ExperimentResult]:
    if not subjects:
        raise ExperimentError(
            "there are no human sessions; record some or run `robota-gui demo-data` first"
        )
    rows = []
    experts: dict[int, list[HumanSubject]] = {}
    fgs = {dims: fitness_for(subjects, dims, fitness) for dims in (1, 2)}
    for dims in (1, 2):
        experts[dims] = []
        for s in subjects:
            outcomes = human_outcomes(s, dims, fgs[dims])
            m = outcome_metrics(outcomes)
            if m["measure1"] is None:
                continue
            experts[dims].append(s)
            rows.append(
                {"run": 0, "seed": "", "dims": f"{dims}D", "strategy": "humans",
                 "subject": s.subject_id, **m}
            )  # fmt: skip
    cells = []
    for r in range(config.runs):
        for dims in (1, 2):
            pool = experts[dims] or [s for s in subjects if len(s.trials) >= config.n_init]
            if not pool:
                raise ExperimentError(f"no volunteer has {config.n_init} decided trials")
            cells.append(_Cell(r, dims, pool[r % len(pool)], fgs[dims], config, tuple(strategies)))
    n_humans = len(rows)
    yield from run_cells(
        NAME, _run_cell, cells, config, rows, n_per_cell=len(strategies), stop=stop,
        label=lambda c: f"run {c.r + 1}: {c.dims}D",
    )  # fmt: skip
    if len(rows) - n_humans < len(cells) * len(strategies):
        return  # stopped
    yield build_result(rows, config, strategies, subjects, experts, fgs, fitness)


@dataclass(frozen=True)
class _Cell:
    r: int
    dims: int
    subject: HumanSubject
    fg: Any
    config: ExperimentConfig
    strategies: tuple[str, ...]


def _run_cell(cell: _Cell) -> list[dict]:
    """Every strategy of one run and dims, from the same volunteer's first trials."""
    config, dims = cell.config, cell.dims
    seed = config.seed + cell.r
    init = human_init(cell.subject, dims, config.n_init)
    rows = []
    for strategy in cell.strategies:
        learner = make_strategy(strategy, BOUNDS[dims], cell.fg, seed, config.md_options)
        events = fitness_run(learner, init, config.max_trials)
        m = outcome_metrics([bool(e.success) for e in events])
        rows.append(
            {"run": cell.r + 1, "seed": seed, "dims": f"{dims}D", "strategy": strategy,
             "subject": cell.subject.subject_id, **m}
        )  # fmt: skip
    return rows


def _fg_text(fg) -> str:
    mean = ", ".join(f"{m:.3g}" for m in fg.mean)
    sd = ", ".join(f"{s:.3g}" for s in fg.sd)
    return f"mean {mean}, SD {sd}, radius {fg.radius_sd:.2f} SD"


def build_result(rows, config, strategies, subjects, experts, fgs, fitness) -> ExperimentResult:
    summary = summarise_rows(rows, ("dims", "strategy"), METRICS)
    partial = ExperimentResult(NAME, COLUMNS, tuple(rows), tuple(summary), (), ())
    checks = []
    h1, h2 = (lookup(partial, f"{d} / humans", "measure1") for d in ("1D", "2D"))
    m1, m2 = (lookup(partial, f"{d} / multidonut", "measure1") for d in ("1D", "2D"))
    hq = [lookup(partial, f"{d} / humans", "measure2") for d in ("1D", "2D")]
    mq = [lookup(partial, f"{d} / multidonut", "measure2") for d in ("1D", "2D")]
    hf = [lookup(partial, f"{d} / humans", "first_success") for d in ("1D", "2D")]
    mf = [lookup(partial, f"{d} / multidonut", "first_success") for d in ("1D", "2D")]
    if h1.n and h2.n and m1.n and m2.n:
        checks.append(
            Check(
                "humans reach success sooner than the MultiDonut (first success)",
                all(h.mean < m.mean for h, m in zip(hf, mf, strict=True) if h.n and m.n),
                "mean first success, humans vs MultiDonut: "
                + ", ".join(
                    f"{d} {h.mean:.2f} vs {m.mean:.2f}"
                    for d, h, m in zip(("1D", "2D"), hf, mf, strict=True)
                )
                + ". The MultiDonut starts from the volunteer's own first 5 trials, so when one "
                "of them is a success both find it at the same trial.",
            )
        )
        checks.append(
            Check(
                "the MultiDonut is more consistent after its first success (Measure 2)",
                all(m.mean > h.mean for h, m in zip(hq, mq, strict=True) if h.n and m.n),
                "mean Measure 2, humans vs MultiDonut: "
                + ", ".join(
                    f"{d} {h.mean:.0%} vs {m.mean:.0%}"
                    for d, h, m in zip(("1D", "2D"), hq, mq, strict=True)
                )
                + ".",
            )
        )
        checks.append(
            Check(
                "humans need about as many trials for 10 successes in 1D as in 2D, while the "
                "MultiDonut needs about twice as many in 2D",
                abs(h2.median - h1.median) <= 0.25 * h1.median and m2.median >= 1.5 * m1.median,
                f"median Measure 1: humans 1D {h1.median:.0f}, 2D {h2.median:.0f}; MultiDonut "
                f"1D {m1.median:.0f}, 2D {m2.median:.0f}. The 2-D success region here is the "
                f"Fitness Gaussian's ({_fg_text(fgs[2])}); a wide region makes 2-D hardly "
                "harder than 1-D for the learner.",
            )
        )
    else:
        checks.append(
            Check(
                "humans against the MultiDonut (Fig 9)",
                None,
                f"volunteers with 10 successes: 1D {len(experts[1])}, 2D {len(experts[2])} of "
                f"{len(subjects)}; Fig 9 needs some in both.",
            )
        )
    figures = []
    for metric, label in (("measure1", "trials to 10 successes"), ("measure2", "success rate")):
        groups = []
        for dims in ("1D", "2D"):
            for strategy in ("humans", *strategies):
                vals = tuple(
                    float(x[metric]) for x in rows
                    if x["dims"] == dims and x["strategy"] == strategy
                    and x[metric] is not None and x[metric] == x[metric]
                )  # fmt: skip
                groups.append((f"{dims} {short_name(strategy)}", vals))
        figures.append(
            FigureSpec(
                name=f"{NAME}_{metric}",
                title=f"Fig 9: {'Measure 1' if metric == 'measure1' else 'Measure 2'}, "
                "volunteers vs MultiDonut",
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
        checks=tuple(checks),
        figures=tuple(figures),
        settings={
            "runs": config.runs,
            "seed": config.seed,
            "volunteers": len(subjects),
            "with 10 successes (1D)": len(experts[1]),
            "with 10 successes (2D)": len(experts[2]),
            "synthetic": all(s.is_synthetic for s in subjects),
            "fitness": fitness,
            "Fitness Gaussian 1D (ΔT)": _fg_text(fgs[1]),
            "Fitness Gaussian 2D (ΔT, v)": _fg_text(fgs[2]),
            "learner options": config.md_options or "defaults",
        },
        notes=(
            "Volunteer rows have run 0: their trials are judged by the Fitness Gaussian in the "
            "order they were played (all their decided trials). With fitness 'sessions' it is "
            "fitted on the volunteers' hits, as the paper fitted its own; Table I's 1 SD "
            "region in 2-D is too small for 10 of 20 synthetic trials.",
            "Each MultiDonut run starts from the first 5 trials of one volunteer with 10 "
            "successes (in turn), as do the baselines of that run.",
        ),
    )
