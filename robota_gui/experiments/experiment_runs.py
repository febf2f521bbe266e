"""What the paper's experiments share: the registry of experiments, learning runs of any strategy
on the Fitness Gaussian or a robot (through the issue-7 `LearningRun`), human demonstrations
from sessions, and simulated robots on a virtual clock. Headless."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robota_gui.experiments.runs_summary import ExperimentProgress
from robota_gui.experiments.sweep_executor import map_cells
from robota_gui.learning import measure1, measure2, success_rate_after, third_block_rate
from robota_gui.learning.oracles import TABLE1_SPEED_MEAN, table1_fitness
from robota_gui.learning.run_loop import (
    InitialPoint,
    LearningRun,
    OutcomeSource,
    RunSettings,
    TrialEvent,
)
from robota_gui.storage import SessionStore, TrialRecord, has_value

#: The experiments, in the order the CLI and the tab list them.
EXPERIMENTS = ("unreliability", "init", "humans", "adaptation")
#: The search box of the paper (section II): ΔT in [0, 2000] ms, v in [0, 1].
BOUNDS = {1: ((0.0, 2000.0),), 2: ((0.0, 2000.0), (0.0, 1.0))}
#: 1-D runs strike at Table I's mean hit speed.
FIXED_SPEED_1D = TABLE1_SPEED_MEAN


class ExperimentError(ValueError):
    """An experiment cannot run with these inputs (said in words)."""


@dataclass(frozen=True)
class ExperimentConfig:
    """``runs`` seeds ``seed``, ``seed + 1``, ...; every strategy of a run uses the same seed."""

    runs: int = 20
    seed: int = 0
    max_trials: int = 400  # cap of a run on the Fitness Gaussian (random search in 2-D needs many)
    n_init: int = 5
    #: MultiDonutOptions fields for the MultiDonut (and the no-holes ablation), e.g.
    #: {"forget_half_life_trials": 3}; empty = the defaults (the paper's algorithm).
    md_options: Mapping[str, Any] = field(default_factory=dict)
    #: How the simulated robot wears (robota_gui.robot.physics.WearModel; docs/simulator.md).
    wear_model: str = "slower-launches"
    #: Local worker processes for the experiments that run their cells in parallel (1: here).
    workers: int = 1
    #: Or an existing Dask cluster's scheduler address (optional extra ``dask``).
    dask: str | None = None

    def __post_init__(self) -> None:
        if self.runs < 1:
            raise ExperimentError("--runs must be at least 1")
        if self.workers < 1:
            raise ExperimentError("--workers must be at least 1")
        from robota_gui.robot.physics import parse_wear_model

        try:
            object.__setattr__(self, "wear_model", parse_wear_model(self.wear_model).value)
        except ValueError as exc:
            raise ExperimentError(f"--wear-model: {exc}") from None
        if self.max_trials < 20:
            raise ExperimentError("max_trials must be at least 20")
        if self.n_init < 1:
            raise ExperimentError("n_init must be at least 1")
        from robota_gui.learning import MultiDonutOptions

        try:
            MultiDonutOptions(**self.md_options)
        except (TypeError, ValueError) as exc:
            raise ExperimentError(f"learner options: {exc}") from None
        object.__setattr__(self, "md_options", dict(self.md_options))


StopFlag = Callable[[], bool] | None


def run_cells(
    name: str,
    fn: Callable[[Any], list[dict]],
    cells: Sequence[Any],
    config: ExperimentConfig,
    rows: list[dict],
    *,
    n_per_cell: int,
    label: Callable[[Any], str],
    stop: StopFlag = None,
) -> Iterator[ExperimentProgress]:
    """Every cell's rows appended to ``rows`` in cell order, through `map_cells` on
    ``config.workers`` processes or ``config.dask`` (one worker: here, one cell at a time, so
    ``stop`` is seen between cells); progress after each cell. Whatever runs them, the rows
    are the same, so the files are byte for byte; ``rows`` is short of the last cells only
    when ``stop`` ended the run."""
    total = len(cells) * n_per_cell
    n_done = 0
    results = map_cells(fn, cells, workers=config.workers, dask=config.dask, stop=stop)
    for cell, cell_rows in zip(cells, results, strict=False):
        rows.extend(cell_rows)
        n_done += len(cell_rows)
        yield ExperimentProgress(name, n_done, total, label(cell))


def point_of(record: TrialRecord, dims: int) -> tuple[float, ...]:
    """A trial as a learner point: (ΔT,) or (ΔT, v), clipped into the search box."""
    lo = [b[0] for b in BOUNDS[dims]]
    hi = [b[1] for b in BOUNDS[dims]]
    raw = (record.delay_ms,) if dims == 1 else (record.delay_ms, record.speed)
    return tuple(float(min(max(v, a), b)) for v, a, b in zip(raw, lo, hi, strict=True))


@dataclass(frozen=True)
class HumanSubject:
    """One volunteer's decided trials in order (all their human sessions together)."""

    subject_id: str
    session_ids: tuple[str, ...]
    trials: tuple[TrialRecord, ...]
    is_synthetic: bool


def human_subjects(store: SessionStore) -> list[HumanSubject]:
    """Volunteers with decided trials in the store's human sessions (pilots left out).

    A decided trial without a ΔT or a speed (a ball that met the racket resting at the pose,
    with no strike: no value on record) is no point of the paper's (ΔT, v) space, so it is no
    demonstration either; it stays in its session, not in the learner's start."""
    by_subject: dict[str, list[tuple[str, str, list[TrialRecord], bool]]] = {}
    for s in store.list():
        if s.kind != "human" or s.pilot or s.n_hits + s.n_misses == 0:
            continue
        loaded = store.load(s.session_id)
        decided = [
            t
            for t in loaded.trials
            if t.outcome in ("hit", "miss")
            and not t.discarded
            and has_value(t.delay_ms)
            and has_value(t.speed)
        ]
        subject = s.subject_id or s.session_id
        by_subject.setdefault(subject, []).append(
            (s.created_at, s.session_id, decided, s.synthetic)
        )
    out = []
    for subject, sessions in sorted(by_subject.items()):
        sessions.sort()
        out.append(
            HumanSubject(
                subject_id=subject,
                session_ids=tuple(x[1] for x in sessions),
                trials=tuple(t for x in sessions for t in x[2]),
                is_synthetic=all(x[3] for x in sessions),
            )
        )
    return out


def random_init(dims: int, seed: int, n: int) -> list[InitialPoint]:
    """`n` uniform points in the box from their own generator (as issue 7's `plan` does)."""
    rng = np.random.default_rng([seed, 5])
    lo = np.array([b[0] for b in BOUNDS[dims]])
    width = np.array([b[1] - b[0] for b in BOUNDS[dims]])
    return [
        InitialPoint(x=tuple(float(v) for v in lo + rng.random(dims) * width), label="random")
        for _ in range(n)
    ]


def human_init(subject: HumanSubject, dims: int, n: int) -> list[InitialPoint]:
    """The subject's first `n` demonstrations (outcome judged by the Fitness Gaussian, as
    Algorithm 1 judges every trial)."""
    return [
        InitialPoint(x=point_of(t, dims), label=f"{subject.subject_id} trial {t.trial_index}")
        for t in subject.trials[:n]
    ]


def fitness_run(
    learner,
    init: Sequence[InitialPoint],
    max_trials: int,
    n_successes: int = 20,
) -> tuple[TrialEvent, ...]:
    """A noise-free run on the learner's Fitness Gaussian until `n_successes` successes after
    the initial points, or `max_trials` trials."""
    run = LearningRun(
        learner,
        RunSettings(source=OutcomeSource.FITNESS, n_trials=max_trials, n_successes=n_successes),
        init=list(init),
    )
    run.run()
    return run.events


def outcome_text(outcomes: Sequence[bool | None]) -> str:
    """Outcomes as text for the raw CSV: H hit, x miss, - aborted."""
    return "".join("H" if o else ("x" if o is False else "-") for o in outcomes)


def outcome_metrics(outcomes: Sequence[bool]) -> dict[str, float | int | str | None]:
    """The paper's measures (section III, Fig 7) of one run, every told trial counted."""
    arr = [bool(o) for o in outcomes]
    hits = [i + 1 for i, o in enumerate(arr) if o]
    return {
        "outcomes": outcome_text(arr),
        "n_trials": len(arr),
        "first_success": hits[0] if hits else None,
        "measure1": measure1(arr) if arr else None,
        "measure2": measure2(arr) if arr else math.nan,
        "third_block": third_block_rate(arr) if arr else math.nan,
        "after10": success_rate_after(arr, 10, 10) if arr else math.nan,
    }


def table1_fg(dims: int):
    return table1_fitness(dims)


@contextlib.contextmanager
def simulated_robot(
    seed: int, wear_per_launch: float | None = None, wear_model: str = "slower-launches"
) -> Iterator[object]:
    """A simulated Robota on a virtual clock (`VirtualRobot`): the simulator's firmware and
    physics in this process, no pty and no timeouts, so a cell's outcomes depend on its seed
    alone, at any load and in any worker."""
    from robota_gui.experiments.virtual_robot import VirtualRobot

    robot = VirtualRobot(seed, wear_per_launch, wear_model)
    robot.connect()
    try:
        yield robot
    finally:
        robot.disconnect()
