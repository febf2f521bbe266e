"""Experiment `adaptation` (section IV and Fig 10 of "Learning from Failed Demonstrations in
Unreliable Systems"): a 1-D MultiDonut trained on the Fitness Gaussian until it proposes a
success, then 10 trials on the wearing simulated robot (on a virtual clock), updating
from every outcome; against repeating that first success, and the baselines, on the same robot
seeds (each strategy gets a fresh robot with the same seed)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

from robota_gui.experiments.ablations import STRATEGIES, make_strategy
from robota_gui.experiments.baselines import repeat_point
from robota_gui.experiments.experiment_runs import (
    BOUNDS,
    FIXED_SPEED_1D,
    ExperimentConfig,
    HumanSubject,
    StopFlag,
    human_init,
    random_init,
    run_cells,
    simulated_robot,
    table1_fg,
)
from robota_gui.experiments.learning_session import (
    ADAPT_TO_WEAR_OPTIONS,
    ParameterSpace,
    RobotExecutor,
)
from robota_gui.experiments.peers import Peer
from robota_gui.experiments.runs_summary import (
    Check,
    ExperimentProgress,
    ExperimentResult,
    FigureSpec,
    Summary,
    lookup,
    short_name,
    summarise_rows,
)
from robota_gui.learning.run_loop import LearningRun, OutcomeSource, RunSettings

NAME = "adaptation"
N_ROBOT_TRIALS = 10
#: The MultiDonut in its robust adaptive mode (learning_session.ADAPT_TO_WEAR_OPTIONS, beyond
#: the paper): it runs beside the paper's algorithm, never instead of it.
ADAPTED = "multidonut-adapt"
#: Strategies of this experiment: the paper's two, the adapted learner, the baselines and the
#: honest peers of issue 16 (experiments/peers.py), all on the same robot seeds.
ADAPT_STRATEGIES = (
    "multidonut",
    "repeat-first-success",
    ADAPTED,
    *(s for s in STRATEGIES if s != "multidonut"),
    *(p.value for p in Peer),
)
COLUMNS = (
    "run", "seed", "init", "strategy", "start_delay_ms", "n_training", "n_successes",
    "last_success_trial", "hits_after_4", "outcomes",
)  # fmt: skip
METRICS = ("n_successes", "last_success_trial", "hits_after_4", "n_training")


def _outcome_text(outcomes) -> str:
    return "".join("H" if o else ("x" if o is False else "-") for o in outcomes)


def run(
    config: ExperimentConfig,
    subjects: list[HumanSubject] | None = None,
    *,
    strategies: tuple[str, ...] = ADAPT_STRATEGIES,
    wear_per_launch: float | None = None,
    stop: StopFlag = None,
) -> Iterator[ExperimentProgress | ExperimentResult]:
    """``wear_per_launch`` None is the paper-like wear of `RobotaPhysics` (0.01). Each (run,
    initialisation) is one cell of every strategy, run through `map_cells` on
    ``config.workers`` local processes; rows come back in the same order whatever the count."""
    usable = [s for s in (subjects or []) if len(s.trials) >= config.n_init]
    inits = ["random"] + (["human"] if usable else [])
    cells = [
        _SeedCell(
            r,
            init_name,
            None if init_name == "random" else usable[r % len(usable)],
            config,
            tuple(strategies),
            wear_per_launch,
        )
        for r in range(config.runs)
        for init_name in inits
    ]
    rows: list[dict] = []
    yield from run_cells(
        NAME, _run_seed_cell, cells, config, rows, n_per_cell=len(strategies), stop=stop,
        label=lambda c: f"run {c.r + 1}: {c.init_name}",
    )  # fmt: skip
    if len(rows) < len(cells) * len(strategies):
        return  # stopped
    yield build_result(rows, config, strategies, wear_per_launch)


@dataclass(frozen=True)
class _SeedCell:
    r: int
    init_name: str
    subject: HumanSubject | None
    config: ExperimentConfig
    strategies: tuple[str, ...]
    wear_per_launch: float | None


def _run_seed_cell(cell: _SeedCell) -> list[dict]:
    """Every strategy of one run and initialisation, each on a fresh robot with the run's
    seed."""
    config, r, init_name = cell.config, cell.r, cell.init_name
    strategies, wear_per_launch = cell.strategies, cell.wear_per_launch
    fg = table1_fg(1)
    space = ParameterSpace("delay", fixed_speed=FIXED_SPEED_1D)
    seed = config.seed + r
    init = (
        random_init(1, seed, config.n_init)
        if cell.subject is None
        else human_init(cell.subject, 1, config.n_init)
    )
    rows: list[dict] = []
    start_point: tuple[float, ...] | None = None
    n_training_md = 0
    for strategy in strategies:
        with simulated_robot(seed, wear_per_launch, config.wear_model) as robot:
            execute = RobotExecutor(robot, space)
            if strategy == "repeat-first-success":
                if start_point is None:
                    outcomes: list[bool | None] = []
                    n_training = 0
                else:
                    res = repeat_point(execute, start_point, N_ROBOT_TRIALS)
                    outcomes = list(res.outcomes)
                    n_training = n_training_md
                start = start_point
            else:
                name, options = strategy, config.md_options
                if strategy == ADAPTED:
                    name = "multidonut"
                    options = {**ADAPT_TO_WEAR_OPTIONS, **config.md_options}
                learner = make_strategy(name, BOUNDS[1], fg, seed, options)
                lrun = LearningRun(
                    learner,
                    RunSettings(
                        source=OutcomeSource.FITNESS_THEN_ROBOT,
                        n_trials=N_ROBOT_TRIALS,
                        max_training_trials=config.max_trials,
                    ),
                    execute=execute,
                    init=init,
                )
                lrun.run()
                robot_events = [e for e in lrun.events if e.phase.value == "robot"]
                outcomes = [e.success for e in robot_events]
                n_training = len(lrun.events) - len(robot_events)
                start = robot_events[0].x if robot_events else None
                if strategy == "multidonut":
                    start_point, n_training_md = start, n_training
        hits = [i + 1 for i, o in enumerate(outcomes) if o]
        rows.append(
            {
                "run": r + 1,
                "seed": seed,
                "init": init_name,
                "strategy": strategy,
                "start_delay_ms": None if start is None else float(start[0]),
                "n_training": n_training,
                "n_successes": len(hits),
                "last_success_trial": hits[-1] if hits else 0,
                "hits_after_4": sum(1 for h in hits if h > 4),
                "outcomes": _outcome_text(outcomes),
            }
        )
    return rows


def build_result(rows, config, strategies, wear_per_launch) -> ExperimentResult:
    summary = summarise_rows(rows, ("init", "strategy"), METRICS)
    partial = ExperimentResult(NAME, COLUMNS, tuple(rows), tuple(summary), (), ())
    md = lookup(partial, "random / multidonut", "n_successes")
    rep = lookup(partial, "random / repeat-first-success", "n_successes")
    rep_last = lookup(partial, "random / repeat-first-success", "last_success_trial")
    rep_after = lookup(partial, "random / repeat-first-success", "hits_after_4")
    adapted = lookup(partial, f"random / {ADAPTED}", "n_successes")
    checks = []
    for label, res in (("the paper's MultiDonut", md), ("the MultiDonut adapted to wear", adapted)):
        if not res.n:
            continue
        holds = 5.0 <= res.mean <= 8.0
        why = ""
        if not holds and res is md:
            why = (
                " Why: the worn robot's hit window lies 600–800 ms later than the fresh one "
                "(docs/simulator.md), outside the Fitness Gaussian's success region where "
                "training dug deep holes, and the paper's learner keeps weighting its old "
                "successes; the adapted options (docs/learning.md: a wear tracker follows "
                "how far the hit window has moved from the robot's outcomes, and the "
                "MultiDonut searches in a frame that moves with it) let it follow the drift."
            )
        checks.append(
            Check(
                f"on the worn robot {label} scores about 6 of 10 (5–8)",
                holds,
                f"{res.mean:.1f} ± {res.sd:.1f} of 10 (median {res.median:.0f}) over "
                f"{res.n} runs, random initialisation.{why}",
            )
        )
    if rep.n:
        checks.append(
            Check(
                "repeating the first success stops hitting after about 4 repetitions",
                rep_after.mean <= 0.5,
                f"repetition {rep.mean:.1f} ± {rep.sd:.1f} of 10; its last hit at trial "
                f"{rep_last.median:.0f} (median; mean {rep_last.mean:.1f}); hits after the 4th "
                f"trial {rep_after.mean:.2f} per run.",
            )
        )
    for label, res in (("the paper's MultiDonut", md), ("the MultiDonut adapted to wear", adapted)):
        if res.n and rep.n:
            checks.append(beats_repetition(label, res, rep))
    inits = sorted({r["init"] for r in rows})
    rows_fig = []
    for r in rows[: 8 * len(strategies) * len(inits)]:
        if r["init"] == "random" and r["strategy"] in (
            "multidonut",
            ADAPTED,
            "repeat-first-success",
        ):
            rows_fig.append(
                (
                    f"run {r['run']} {r['strategy']}",
                    tuple({"H": True, "x": False}.get(c) for c in r["outcomes"]),
                )
            )
    groups = tuple(
        (
            f"{i[0].upper()} {short_name(s)}",
            tuple(float(r["n_successes"]) for r in rows if r["init"] == i and r["strategy"] == s),
        )
        for i in inits
        for s in strategies
    )
    figures = (
        FigureSpec(
            name=f"{NAME}_successes",
            title="Section IV: successes of 10 on the wearing robot (R random, H human init)",
            kind="groups",
            y_label="successes of 10",
            groups=groups,
        ),
        FigureSpec(
            name=f"{NAME}_outcomes",
            title="Fig 10: outcomes, MultiDonut vs repeating the first success",
            kind="outcomes",
            rows=tuple(rows_fig),
        ),
    )
    wear = "the paper-like default" if wear_per_launch is None else wear_per_launch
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
            "learner options": config.md_options or "defaults (the paper's algorithm)",
            f"{ADAPTED} options": {**ADAPT_TO_WEAR_OPTIONS, **config.md_options},
            "robot": f"simulated, wear model {config.wear_model} (rate {wear}), on a virtual clock",
            "dims": "1D (ΔT), speed fixed at 0.91",
            "robot_trials": N_ROBOT_TRIALS,
        },
        notes=(
            "Every strategy of a run plays on a fresh simulated robot with the run's seed, so "
            "they meet the same noise; training on the Fitness Gaussian does not launch.",
            "repeat-first-success repeats the MultiDonut's first proposed success; "
            "repeat-last-success starts from its own first success and keeps repeating the "
            "latest hit (identical unless a different point hits).",
            "outcomes: H hit, x miss, - aborted.",
        ),
    )


def beats_repetition(label: str, res: Summary, rep: Summary) -> Check:
    """Holds when the learner's mean beats repetition's by more than twice the standard
    error of the difference (a single run each has no spread: then any margin counts)."""
    se = math.sqrt(res.sd**2 / res.n + rep.sd**2 / rep.n)
    if not math.isfinite(se):
        se = 0.0
    return Check(
        f"{label} beats repetition on the worn robot",
        res.mean - rep.mean > 2.0 * se,
        f"{res.mean:.1f} vs {rep.mean:.1f} successes of 10 (difference "
        f"{res.mean - rep.mean:+.1f}, standard error {se:.2f}).",
    )
