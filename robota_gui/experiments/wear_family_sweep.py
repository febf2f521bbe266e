"""Section IV on the wear family (issue 28; `robot/wear_family.py`): every learner of the wear
sweep (`wear_sweep.py`), the planner-off robust mode and the time-varying GP peers, on the same
instance seeds, tuned (0-999) and held out (1000-1999) apart, in 2-D and 4-D, and on the named
wear models beside them. A cell trains on the Fitness Gaussian until a proposed success (at most
`MAX_TRAINING_TRIALS`), then runs `N_ROBOT_TRIALS` on the wearing robot (bare physics); a cell
whose training finds no success is a defect, counted apart and not scored as 0. Cells go through
`sweep_executor.map_cells`.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from robota_gui.experiments.ablations import make_strategy
from robota_gui.experiments.baselines import repeat_point
from robota_gui.experiments.experiment_runs import FIXED_SPEED_1D
from robota_gui.experiments.learning_session import (
    ADAPT_TO_WEAR_OPTIONS,
    THETA_SD_DEG,
    ParameterSpace,
)
from robota_gui.experiments.peer_tvgp import TvgpPeer, make_tvgp_peer
from robota_gui.experiments.peers import Peer, make_peer
from robota_gui.experiments.sweep_executor import map_cells
from robota_gui.experiments.wear_sweep import N_INIT, N_ROBOT_TRIALS, ONE_WAY_PRESET_OPTIONS, Score
from robota_gui.learning.run_loop import (
    Execution,
    InitialPoint,
    LearningRun,
    OutcomeSource,
    Phase,
    RunSettings,
)
from robota_gui.robot.physics import WEAR_MODELS, RobotaPhysics, WearModel
from robota_gui.robot.wear_family import (
    FamilyPhysics,
    Split,
    draw_instance,
    instance_seeds,
    split_of,
)

#: A training phase that finds no Fitness Gaussian success in this many trials is a defect.
MAX_TRAINING_TRIALS = 300
#: The model name of the family's cells (the others are `WearModel` names).
FAMILY = "family"
#: The clairvoyant's grid: every hittable speed of the family lies in 0.5-1.0.
_CLAIRVOYANT_SPEEDS = np.arange(0.5, 1.0001, 0.025)
_CLAIRVOYANT_DELAYS = np.arange(0.0, 2001.0, 20.0)


class FamilyLearner(StrEnum):
    """Every strategy the family is scored on, in the order tables list them."""

    ROBUST = "multidonut-robust"  # ADAPT_TO_WEAR_OPTIONS, as `learn --adapt` builds it
    ROBUST_NO_PLAN = "multidonut-robust-no-plan"  # the same with the wear planner off
    PRESET = "multidonut-wear-preset"  # the earlier one-direction preset
    DEFAULTS = "multidonut"  # the paper's algorithm
    UNIFORM = "uniform-random"
    REPEAT_FIRST = "repeat-first-success"
    GRID_THOMPSON = Peer.GRID_THOMPSON.value
    GP_THOMPSON = Peer.GP_THOMPSON.value
    GP_EXPECTED = Peer.GP_EXPECTED.value
    GP_THOMPSON_FORGET = Peer.GP_THOMPSON_FORGET.value
    GP_EXPECTED_FORGET = Peer.GP_EXPECTED_FORGET.value
    TVGP_EXPECTED = TvgpPeer.TVGP_EXPECTED.value
    TVGP_THOMPSON = TvgpPeer.TVGP_THOMPSON.value
    CLAIRVOYANT = "clairvoyant"  # told the worn optimum before every trial: a bound


#: The peers a robust mode is measured against (told nothing it is not told).
UNTOLD_PEERS = tuple(
    m
    for m in FamilyLearner
    if m not in (FamilyLearner.ROBUST, FamilyLearner.PRESET, FamilyLearner.CLAIRVOYANT)
)

_MULTIDONUT_OPTIONS: dict[str, dict[str, float]] = {
    FamilyLearner.ROBUST: dict(ADAPT_TO_WEAR_OPTIONS),
    FamilyLearner.ROBUST_NO_PLAN: {**ADAPT_TO_WEAR_OPTIONS, "track_plan": 0.0},
    FamilyLearner.PRESET: dict(ONE_WAY_PRESET_OPTIONS),
    FamilyLearner.DEFAULTS: {},
}


@dataclass(frozen=True)
class FamilyCell:
    model: str  # FAMILY or a named wear model
    dims: str  # the learner's space: "delay,speed" or "all"
    learner: str
    seed: int  # the instance seed (family) or the run's seed (named)


@dataclass(frozen=True)
class FamilyResult:
    model: str
    dims: str
    split: str  # "tuned" / "held-out": by instance seed (family) or by model (named)
    learner: str
    seed: int
    n_successes: int
    n_training: int
    defect: bool  # the training found no success in MAX_TRAINING_TRIALS: no robot trials
    outcomes: str  # H hit, x miss, - aborted


def cell_split(model: str, seed: int) -> Split:
    if model == FAMILY:
        return split_of(seed)
    return Split.HELD_OUT if WEAR_MODELS[WearModel(model)].is_held_out else Split.TUNED


def space_of(dims: str) -> ParameterSpace:
    return ParameterSpace(dims, fixed_speed=FIXED_SPEED_1D)


def make_robot(cell: FamilyCell) -> RobotaPhysics:
    """A fresh robot for the cell; every learner of a seed meets the same one. Its noise seed
    differs from the learner's, as in the wear sweep."""
    if cell.model == FAMILY:
        return FamilyPhysics(draw_instance(cell.seed, cell.dims), cell.seed + 1000)
    return RobotaPhysics(cell.seed + 1000, wear_model=cell.model)


def initial_points(space: ParameterSpace, seed: int) -> list[InitialPoint]:
    """5 points uniform in ΔT and v (the wear sweep's); in 4-D the joints at the hitting pose
    with the Fitness Gaussian's spread (1°), as every Table I demonstration had them: uniform
    joints over their ±105° range never meet the 1° success region in 300 trials."""
    rng = np.random.default_rng([seed, 5])
    lo, hi = np.array(space.bounds).T
    points = lo + rng.random((N_INIT, len(lo))) * (hi - lo)
    if space.dim == 4:
        pose = np.array([space.theta1_deg, space.theta2_deg])
        points[:, 2:] = np.clip(pose + rng.normal(0.0, THETA_SD_DEG, (N_INIT, 2)), lo[2:], hi[2:])
    return [InitialPoint(x=tuple(float(v) for v in p)) for p in points]


def _learner(name: str, space: ParameterSpace, seed: int):
    fg = space.fitness()
    if name in _MULTIDONUT_OPTIONS:
        return make_strategy("multidonut", space.bounds, fg, seed, _MULTIDONUT_OPTIONS[name])
    if name == FamilyLearner.UNIFORM:
        return make_strategy("uniform-random", space.bounds, fg, seed)
    if name in {p.value for p in TvgpPeer}:
        return make_tvgp_peer(name, space.bounds, fg, seed)
    return make_peer(name, space.bounds, fg, seed)


def _learn(cell: FamilyCell, name: str) -> tuple[list[bool | None], int, tuple[float, ...] | None]:
    space = space_of(cell.dims)
    robot = make_robot(cell)
    run = LearningRun(
        _learner(name, space, cell.seed),
        RunSettings(
            source=OutcomeSource.FITNESS_THEN_ROBOT,
            n_trials=N_ROBOT_TRIALS,
            max_training_trials=MAX_TRAINING_TRIALS,
        ),
        execute=lambda x: Execution(robot.play_trial(*space.to_trial(list(x)))),
        init=initial_points(space, cell.seed),
    )
    run.run()
    robot_events = [e for e in run.events if e.phase is Phase.ROBOT]
    first = robot_events[0].x if robot_events else None
    return [e.success for e in robot_events], len(run.events) - len(robot_events), first


def _clairvoyant(cell: FamilyCell) -> list[bool | None]:
    """Each trial at the best (ΔT, v) of the robot's wear now, at its worn pose in 4-D."""
    space = space_of(cell.dims)
    robot = make_robot(cell)
    outcomes: list[bool | None] = []
    for _ in range(N_ROBOT_TRIALS):
        st = robot.wear_state
        t1 = space.theta1_deg + (st.theta1_offset_deg if space.dim == 4 else 0.0)
        t2 = space.theta2_deg + (st.theta2_offset_deg if space.dim == 4 else 0.0)
        grid = robot.hit_probability_grid(_CLAIRVOYANT_SPEEDS, _CLAIRVOYANT_DELAYS, t1, t2)
        i, j = np.unravel_index(int(np.argmax(grid)), grid.shape)
        v, d = float(_CLAIRVOYANT_SPEEDS[i]), float(_CLAIRVOYANT_DELAYS[j])
        outcomes.append(robot.play_trial(v, d, t1, t2))
    return outcomes


def run_cell(cell: FamilyCell) -> FamilyResult:
    """One (model, dims, learner, seed): its successes in the robot trials after training."""
    n_training = 0
    defect = False
    if cell.learner == FamilyLearner.CLAIRVOYANT:
        outcomes = _clairvoyant(cell)
    elif cell.learner == FamilyLearner.REPEAT_FIRST:
        # Repeat the paper's MultiDonut's first proposed success on a fresh robot.
        _, n_training, first = _learn(cell, FamilyLearner.DEFAULTS)
        outcomes = []
        defect = first is None
        if first is not None:
            space = space_of(cell.dims)
            robot = make_robot(cell)
            res = repeat_point(
                lambda x: Execution(robot.play_trial(*space.to_trial(list(x)))),
                first,
                N_ROBOT_TRIALS,
            )
            outcomes = list(res.outcomes)
    else:
        outcomes, n_training, first = _learn(cell, cell.learner)
        defect = first is None
    return FamilyResult(
        model=cell.model,
        dims=cell.dims,
        split=cell_split(cell.model, cell.seed).value,
        learner=str(cell.learner),
        seed=cell.seed,
        n_successes=sum(1 for o in outcomes if o),
        n_training=n_training,
        defect=defect,
        outcomes="".join("H" if o else ("x" if o is False else "-") for o in outcomes),
    )


def family_cells(
    dims: Iterable[str], splits: Iterable[Split | str], learners: Iterable[str], n: int
) -> list[FamilyCell]:
    """The family's cells: the first ``n`` instance seeds of each split (never the other's)."""
    learners = list(learners)
    return [
        FamilyCell(FAMILY, d, str(lrn), s)
        for d in dims
        for split in splits
        for lrn in learners
        for s in instance_seeds(split, n)
    ]


def named_cells(
    models: Iterable[str], dims: Iterable[str], learners: Iterable[str], n: int
) -> list[FamilyCell]:
    """The named wear models' cells in the same spaces, seeds 0..n-1."""
    learners = list(learners)
    return [
        FamilyCell(str(WearModel(m)), d, str(lrn), s)
        for d in dims
        for m in models
        for lrn in learners
        for s in range(n)
    ]


def sweep(
    cells: Sequence[FamilyCell], *, workers: int = 1, dask: str | None = None
) -> Iterator[FamilyResult]:
    """Every cell, in order, through `map_cells`."""
    yield from map_cells(run_cell, list(cells), workers=workers, dask=dask)


def group_of(r: FamilyResult) -> tuple[str, str, str]:
    """(model, split, dims): a table's column."""
    return (r.model, r.split, r.dims)


@dataclass(frozen=True)
class GroupScore:
    """A learner's score on a column: over the runs that trained, and the defects apart."""

    score: Score
    n_defects: int
    n_runs: int


def group_scores(
    results: Iterable[FamilyResult],
) -> dict[tuple[tuple[str, str, str], str], GroupScore]:
    """((model, split, dims), learner) -> its score over the trained runs and its defects."""
    by: dict[tuple[tuple[str, str, str], str], list[FamilyResult]] = {}
    for r in results:
        by.setdefault((group_of(r), r.learner), []).append(r)
    return {
        k: GroupScore(
            Score.of([r.n_successes for r in rs if not r.defect]),
            sum(r.defect for r in rs),
            len(rs),
        )
        for k, rs in by.items()
    }


def paired_margin(
    results: Sequence[FamilyResult], group: tuple[str, str, str], a: str, b: str
) -> tuple[float, float]:
    """Mean of (a − b) over the seeds of ``group`` where both trained, and its SE."""
    va = {
        r.seed: r.n_successes
        for r in results
        if group_of(r) == group and r.learner == a and not r.defect
    }
    vb = {
        r.seed: r.n_successes
        for r in results
        if group_of(r) == group and r.learner == b and not r.defect
    }
    d = np.array([va[s] - vb[s] for s in sorted(set(va) & set(vb))], dtype=float)
    if d.size < 2:
        return (float(d.mean()) if d.size else float("nan")), float("nan")
    return float(d.mean()), float(d.std(ddof=1) / np.sqrt(d.size))
