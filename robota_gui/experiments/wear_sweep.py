"""Section IV of "Learning from Failed Demonstrations in Unreliable Systems" on every wear model
of the simulator, for every learner and peer on the same seeds: train on the Fitness Gaussian
until a proposed success, then 10 trials on the wearing robot (bare physics, no link, so 200
seeds × 9 models × 12 learners fit in minutes). Cells are independent and go through
`sweep_executor.map_cells`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from robota_gui.experiments.ablations import make_strategy
from robota_gui.experiments.baselines import repeat_point
from robota_gui.experiments.experiment_runs import FIXED_SPEED_1D
from robota_gui.experiments.learning_session import ADAPT_TO_WEAR_OPTIONS, ParameterSpace
from robota_gui.experiments.peers import Peer, make_peer
from robota_gui.experiments.sweep_executor import map_cells
from robota_gui.learning.run_loop import (
    Execution,
    InitialPoint,
    LearningRun,
    OutcomeSource,
    Phase,
    RunSettings,
)
from robota_gui.robot.physics import (
    DEFAULT_WEAR_PER_LAUNCH,
    WEAR_MODELS,
    RobotaPhysics,
    WearModel,
)

#: The earlier "adapt to wear" preset: a wear tracker told the direction (later ΔT), tuned on
#: `slower-launches` alone (docs/learning.md); kept as a peer.
ONE_WAY_PRESET_OPTIONS: dict[str, float] = {
    "track_wear": 0.25,
    "drift_axis": 0,
    "fallback_cells_1d": 1024,
    "fallback_cells_2d": 128,
}
ROBUST_ADAPT_OPTIONS = ADAPT_TO_WEAR_OPTIONS
N_ROBOT_TRIALS = 10
N_INIT = 5
MAX_TRAINING_TRIALS = 400


class Learner(StrEnum):
    """Every strategy of the sweep, in the order tables list them."""

    ROBUST = "multidonut-robust"  # the adaptive mode of the tab and --adapt
    PRESET = "multidonut-wear-preset"  # the earlier one-direction preset (track_wear=0.25)
    DEFAULTS = "multidonut"  # the paper's algorithm
    UNIFORM = "uniform-random"
    REPEAT_FIRST = "repeat-first-success"  # the paper's Fig 10 comparison
    GRID_THOMPSON = Peer.GRID_THOMPSON.value
    GP_THOMPSON = Peer.GP_THOMPSON.value
    GP_EXPECTED = Peer.GP_EXPECTED.value
    GP_THOMPSON_FORGET = Peer.GP_THOMPSON_FORGET.value
    GP_EXPECTED_FORGET = Peer.GP_EXPECTED_FORGET.value
    CLAIRVOYANT = "clairvoyant"  # knows the worn robot's best strike: an upper bound


#: The learners a target is measured against (the clairvoyant is a bound, not a peer).
PEERS = tuple(m for m in Learner if m not in (Learner.ROBUST, Learner.CLAIRVOYANT))
#: The peers that are told nothing the robust mode is not told: the one-way preset is told the
#: direction of the wear, so tables report the margin over it apart.
UNTOLD_PEERS = tuple(m for m in PEERS if m is not Learner.PRESET)


@dataclass(frozen=True)
class Cell:
    model: str
    learner: str
    seed: int
    options: tuple[tuple[str, float], ...] = ()  # overrides for the robust mode (tuning)
    wear_scale: float = 1.0  # the robot's wear rate over the simulator's default


@dataclass(frozen=True)
class CellResult:
    model: str
    learner: str
    seed: int
    n_successes: int
    n_training: int
    outcomes: str  # H hit, x miss, - aborted


def space_for(model: WearModel | str) -> ParameterSpace:
    """The learner space a wear model needs (docs/simulator.md)."""
    return ParameterSpace(WEAR_MODELS[WearModel(model)].dims, fixed_speed=FIXED_SPEED_1D)


def _robot(model: str, seed: int, wear_scale: float = 1.0) -> RobotaPhysics:
    # The robot's seed differs from the learner's, as on the serial path (each strategy of a
    # seed meets a fresh robot with the same noise).
    rate = DEFAULT_WEAR_PER_LAUNCH * wear_scale
    return RobotaPhysics(seed + 1000, wear_model=model, wear_per_launch=rate)


def _init(space: ParameterSpace, seed: int) -> list[InitialPoint]:
    rng = np.random.default_rng([seed, 5])
    lo, hi = np.array(space.bounds).T
    return [InitialPoint(x=tuple(lo + rng.random(len(lo)) * (hi - lo))) for _ in range(N_INIT)]


def _text(outcomes: Sequence[bool | None]) -> str:
    return "".join("H" if o else ("x" if o is False else "-") for o in outcomes)


def _learn(cell: Cell, name: str) -> tuple[list[bool | None], int, tuple[float, ...] | None]:
    space = space_for(cell.model)
    fg = space.fitness()
    if name in (Learner.ROBUST, Learner.PRESET, Learner.DEFAULTS):
        options = {
            Learner.ROBUST: {**ROBUST_ADAPT_OPTIONS, **dict(cell.options)},
            Learner.PRESET: dict(ONE_WAY_PRESET_OPTIONS),
            Learner.DEFAULTS: {},
        }[Learner(name)]
        learner = make_strategy("multidonut", space.bounds, fg, cell.seed, options)
    elif name == Learner.UNIFORM:
        learner = make_strategy("uniform-random", space.bounds, fg, cell.seed)
    else:
        learner = make_peer(name, space.bounds, fg, cell.seed)
    robot = _robot(cell.model, cell.seed, cell.wear_scale)
    run = LearningRun(
        learner,
        RunSettings(
            source=OutcomeSource.FITNESS_THEN_ROBOT,
            n_trials=N_ROBOT_TRIALS,
            max_training_trials=MAX_TRAINING_TRIALS,
        ),
        execute=lambda x: Execution(robot.play_trial(*space.to_trial(list(x)))),
        init=_init(space, cell.seed),
    )
    run.run()
    robot_events = [e for e in run.events if e.phase is Phase.ROBOT]
    first = robot_events[0].x if robot_events else None
    return [e.success for e in robot_events], len(run.events) - len(robot_events), first


def _clairvoyant(cell: Cell) -> list[bool | None]:
    """Each trial at the best strike of the robot's current wear (it reads the ground truth)."""
    space = space_for(cell.model)
    robot = _robot(cell.model, cell.seed, cell.wear_scale)
    delays = np.arange(0.0, 2001.0, 20.0)
    # Every hittable speed lies in 0.85-1.0 (docs/simulator.md); a coarse grid there is enough
    # for a bound and keeps the ground truth's cost (601 nodes a call) to seconds a run.
    speeds = [FIXED_SPEED_1D] if space.dim == 1 else np.arange(0.85, 1.0001, 0.025).tolist()
    outcomes: list[bool | None] = []
    for _ in range(N_ROBOT_TRIALS):
        st = robot.wear_state
        t1 = space.theta1_deg + (st.theta1_offset_deg if space.dim == 4 else 0.0)
        t2 = space.theta2_deg + (st.theta2_offset_deg if space.dim == 4 else 0.0)
        grid = robot.hit_probability_grid(speeds, delays, t1, t2)
        # max over (probability, delay, speed) tuples: ties go to the later delay, then the
        # higher speed, as the scalar search this replaces (tests/experiments/test_peers.py).
        _, d, v = max(
            (p, d, v)
            for v, row in zip(speeds, grid.tolist(), strict=True)
            for d, p in zip(delays.tolist(), row, strict=True)
        )
        outcomes.append(robot.play_trial(float(v), float(d), t1, t2))
    return outcomes


def run_cell(cell: Cell) -> CellResult:
    """One (wear model, learner, seed): its successes in the 10 robot trials."""
    n_training = 0
    if cell.learner == Learner.CLAIRVOYANT:
        outcomes = _clairvoyant(cell)
    elif cell.learner == Learner.REPEAT_FIRST:
        # The paper's comparison: repeat the MultiDonut's first proposed success on a fresh
        # robot with the same seed.
        _, n_training, first = _learn(cell, Learner.DEFAULTS)
        space = space_for(cell.model)
        outcomes = []
        if first is not None:
            robot = _robot(cell.model, cell.seed, cell.wear_scale)
            res = repeat_point(
                lambda x: Execution(robot.play_trial(*space.to_trial(list(x)))),
                first,
                N_ROBOT_TRIALS,
            )
            outcomes = list(res.outcomes)
    else:
        outcomes, n_training, _ = _learn(cell, cell.learner)
    return CellResult(
        model=str(cell.model),
        learner=str(cell.learner),
        seed=cell.seed,
        n_successes=sum(1 for o in outcomes if o),
        n_training=n_training,
        outcomes=_text(outcomes),
    )


def sweep(
    models: Iterable[str],
    learners: Iterable[str],
    seeds: Iterable[int],
    *,
    workers: int = 1,
    dask: str | None = None,
    options: dict[str, float] | None = None,
    wear_scale: float = 1.0,
) -> Iterator[CellResult]:
    """Every (model, learner, seed) cell, in that order, through `map_cells`. ``options``
    override the robust mode's; ``wear_scale`` multiplies every robot's wear rate."""
    if not wear_scale >= 0:
        raise ValueError(f"wear_scale must be a number >= 0, not {wear_scale}")
    opts = tuple(sorted((options or {}).items()))
    cells = [
        Cell(str(m), str(lrn), int(s), opts, float(wear_scale))
        for m in models
        for lrn in learners
        for s in seeds
    ]
    yield from map_cells(run_cell, cells, workers=workers, dask=dask)


@dataclass(frozen=True)
class Score:
    """Mean successes of 10 over seeds, with its standard error."""

    n: int
    mean: float
    se: float

    @classmethod
    def of(cls, values: Sequence[float]) -> Score:
        a = np.asarray(values, dtype=float)
        se = float(a.std(ddof=1) / math.sqrt(a.size)) if a.size > 1 else math.nan
        return cls(int(a.size), float(a.mean()) if a.size else math.nan, se)


def read_results(path: str) -> list[CellResult]:
    """The cells a sweep wrote with ``--csv`` (bench_learning_quality.py), in file order."""
    import csv

    with open(path, encoding="utf-8", newline="") as f:
        return [
            CellResult(
                model=r["model"],
                learner=r["learner"],
                seed=int(r["seed"]),
                n_successes=int(r["n_successes"]),
                n_training=int(r["n_training"]),
                outcomes=r["outcomes"],
            )
            for r in csv.DictReader(f)
        ]


def scores(results: Iterable[CellResult]) -> dict[tuple[str, str], Score]:
    """(model, learner) -> Score."""
    by: dict[tuple[str, str], list[int]] = {}
    for r in results:
        by.setdefault((r.model, r.learner), []).append(r.n_successes)
    return {k: Score.of(v) for k, v in by.items()}


def paired_margin(results: Sequence[CellResult], model: str, a: str, b: str) -> tuple[float, float]:
    """Mean of (a − b) over the seeds both ran, and its standard error (same seeds, paired)."""
    va = {r.seed: r.n_successes for r in results if r.model == model and r.learner == a}
    vb = {r.seed: r.n_successes for r in results if r.model == model and r.learner == b}
    common = sorted(set(va) & set(vb))
    d = np.array([va[s] - vb[s] for s in common], dtype=float)
    if d.size < 2:
        return (float(d.mean()) if d.size else math.nan), math.nan
    return float(d.mean()), float(d.std(ddof=1) / math.sqrt(d.size))
