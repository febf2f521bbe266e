"""Experiment `unreliability` (Fig 3 and section I-A of "Learning from Failed Demonstrations in
Unreliable Systems"): 8 starting points (successes and failures on a fresh robot) each repeated
7 times in a row on the wearing simulated robot (on a virtual clock); the baselines play 7
trials from the same starting point on a robot with the same seed."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

from robota_gui.experiments.ablations import STRATEGIES, make_strategy
from robota_gui.experiments.experiment_runs import (
    BOUNDS,
    ExperimentConfig,
    StopFlag,
    run_cells,
    simulated_robot,
    table1_fg,
)
from robota_gui.experiments.learning_session import ParameterSpace, RobotExecutor
from robota_gui.experiments.runs_summary import (
    Check,
    ExperimentProgress,
    ExperimentResult,
    FigureSpec,
    Summary,
    short_name,
    summarise_rows,
)
from robota_gui.learning.run_loop import InitialPoint, LearningRun, OutcomeSource, RunSettings

NAME = "unreliability"
N_REPEATS = 7
#: (speed, ΔT ms): four that hit on a fresh robot, four that miss (late, later, too slow twice).
STARTS: tuple[tuple[float, float], ...] = (
    (0.95, 260.0),
    (0.92, 300.0),
    (0.90, 150.0),
    (0.97, 400.0),
    (0.92, 650.0),
    (0.85, 700.0),
    (0.70, 300.0),
    (0.60, 900.0),
)
UNRELIABILITY_STRATEGIES = ("repeat-fixed", *STRATEGIES)
COLUMNS = ("run", "seed", "start", "start_speed", "start_delay_ms", "strategy", "first_outcome",
           "n_successes", "last_success_trial", "hits_after_4", "outcomes")  # fmt: skip
METRICS = ("n_successes", "last_success_trial", "hits_after_4")


def _text(outcomes) -> str:
    return "".join("H" if o else ("x" if o is False else "-") for o in outcomes)


def run(
    config: ExperimentConfig,
    *,
    strategies: tuple[str, ...] = UNRELIABILITY_STRATEGIES,
    wear_per_launch: float | None = None,
    stop: StopFlag = None,
) -> Iterator[ExperimentProgress | ExperimentResult]:
    """Each (run, starting point) is one cell of every strategy, run through `map_cells` on
    ``config.workers`` processes or ``config.dask``; rows come back in the same order
    whatever the count, and each robot is on a virtual clock, so the files do not depend on
    the machine's load."""
    cells = [
        _Cell(r, j, config, tuple(strategies), wear_per_launch)
        for r in range(config.runs)
        for j in range(len(STARTS))
    ]
    rows: list[dict] = []
    yield from run_cells(
        NAME, _run_cell, cells, config, rows, n_per_cell=len(strategies), stop=stop,
        label=lambda c: f"run {c.r + 1}: start {c.j + 1}",
    )  # fmt: skip
    if len(rows) < len(cells) * len(strategies):
        return  # stopped
    yield build_result(rows, config, strategies, wear_per_launch)


@dataclass(frozen=True)
class _Cell:
    r: int
    j: int
    config: ExperimentConfig
    strategies: tuple[str, ...]
    wear_per_launch: float | None


def _run_cell(cell: _Cell) -> list[dict]:
    """Every strategy from one starting point, each on a fresh robot with the same seed."""
    config = cell.config
    fg = table1_fg(2)
    space = ParameterSpace("delay,speed", fixed_speed=0.91)
    v, d = STARTS[cell.j]
    # One robot seed per (run, start point); every strategy meets the same robot.
    seed = (config.seed + cell.r) * 100 + cell.j
    rows = []
    for strategy in cell.strategies:
        with simulated_robot(seed, cell.wear_per_launch, config.wear_model) as robot:
            execute = RobotExecutor(robot, space)
            if strategy == "repeat-fixed":
                outcomes = [execute((d, v)).success for _ in range(N_REPEATS)]
            else:
                learner = make_strategy(strategy, BOUNDS[2], fg, seed, config.md_options)
                lrun = LearningRun(
                    learner,
                    RunSettings(source=OutcomeSource.ROBOT, n_trials=N_REPEATS - 1),
                    execute=execute,
                    init=[InitialPoint(x=(d, v), label="starting point")],
                )
                lrun.run()
                outcomes = [e.success for e in lrun.events]
        hits = [i + 1 for i, o in enumerate(outcomes) if o]
        rows.append(
            {
                "run": cell.r + 1,
                "seed": seed,
                "start": cell.j + 1,
                "start_speed": v,
                "start_delay_ms": d,
                "strategy": strategy,
                "first_outcome": "hit" if outcomes and outcomes[0] else "miss",
                "n_successes": len(hits),
                "last_success_trial": hits[-1] if hits else 0,
                "hits_after_4": sum(1 for h in hits if h > 4),
                "outcomes": _text(outcomes),
            }
        )
    return rows


def per_repeat_rates(rows, strategy: str = "repeat-fixed") -> list[float]:
    """Hit rate at each of the 7 repeats over every run and starting point."""
    seqs = [r["outcomes"] for r in rows if r["strategy"] == strategy]
    if not seqs:
        return []
    return [sum(s[i] == "H" for s in seqs if len(s) > i) / len(seqs) for i in range(N_REPEATS)]


def build_result(rows, config, strategies, wear_per_launch) -> ExperimentResult:
    summary = summarise_rows(rows, "strategy", METRICS)
    fixed = [r for r in rows if r["strategy"] == "repeat-fixed"]
    rates = per_repeat_rates(rows)
    for i, rate in enumerate(rates):
        summary.append(("repeat-fixed", f"hit_rate_repeat_{i + 1}", Summary.of([rate])))
    checks = []
    if fixed:
        late = [r["hits_after_4"] for r in fixed]
        fresh_hit = [r for r in fixed if r["start"] <= 4]
        late_fresh = sum(r["hits_after_4"] for r in fresh_hit)
        checks.append(
            Check(
                "a repeated input that succeeded at first never succeeds after four repetitions",
                late_fresh == 0,
                f"hits at repetitions 5–7 from the four starts that hit on a fresh robot: "
                f"{late_fresh} in {len(fresh_hit)} sequences.",
            )
        )
        checks.append(
            Check(
                "repeating one input never succeeds after four consecutive repetitions "
                "(any starting point)",
                sum(late) == 0,
                f"hits at repetitions 5–7: {sum(late)} in {len(fixed)} sequences. Hit rate per "
                "repetition: " + ", ".join(f"{x:.2f}" for x in rates) + ". In our simulator a "
                "delay placed after the fresh hit window meets the ball later as the robot "
                "wears (the ball is slower and released later, docs/simulator.md), so starts "
                "5–6 hit from the 2nd repetition on and can keep hitting past the 4th.",
            )
        )
        failed_start_hits = [r for r in fixed if r["first_outcome"] == "miss" and r["n_successes"]]
        checks.append(
            Check(
                "success can follow a failed starting point",
                bool(failed_start_hits),
                f"{len(failed_start_hits)} of {sum(r['first_outcome'] == 'miss' for r in fixed)} "
                "sequences that began with a miss hit later.",
            )
        )
    fig_rows = tuple(
        (f"start {r['start']} (v {r['start_speed']:.2f}, ΔT {r['start_delay_ms']:.0f})",
         tuple({"H": True, "x": False}.get(c) for c in r["outcomes"]))
        for r in fixed if r["run"] == 1
    )  # fmt: skip
    groups = tuple(
        (short_name(s), tuple(float(r["n_successes"]) for r in rows if r["strategy"] == s))
        for s in strategies
    )
    figures = (
        FigureSpec(
            name=f"{NAME}_outcomes",
            title="Fig 3: the same input repeated 7 times (run 1)",
            kind="outcomes",
            rows=fig_rows,
        ),
        FigureSpec(
            name=f"{NAME}_successes",
            title="Successes in 7 trials from each starting point",
            kind="groups",
            y_label="successes of 7",
            groups=groups,
        ),
    )
    wear = 0.01 if wear_per_launch is None else wear_per_launch
    return ExperimentResult(
        name=NAME,
        raw_columns=COLUMNS,
        raw_rows=tuple(rows),
        summary=tuple(summary),
        checks=tuple(checks),
        figures=figures,
        settings={
            "runs": config.runs,
            "seed": config.seed,
            "learner options": config.md_options or "defaults",
            "starting points": len(STARTS),
            "repeats": N_REPEATS,
            "robot": f"simulated, wear {wear} per launch (× v²), on a virtual clock",
        },
        notes=(
            "Starting points 1–4 hit on a fresh robot, 5–8 miss (5–6 strike after the fresh "
            "window, 7–8 launch too slowly to reach the racket).",
            "Baselines start from the same point (their first trial) and choose the next 6 "
            "trials in (ΔT, v) from the robot's outcomes.",
        ),
    )
