"""The wear sweep's fast path (issue 16, second round) gives the outcomes the slow one gave:
the clairvoyant's ground truth on a (speed, delay) grid is the scalar ground truth bit for bit,
and cells run with BLAS on one thread give the same outcomes as with BLAS's own threads."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from robota_gui.experiments import wear_sweep as W
from robota_gui.experiments.sweep_executor import map_cells, single_thread_blas
from robota_gui.robot.physics import RobotaPhysics, WearModel


@pytest.mark.parametrize("model", list(WearModel))
def test_ground_truth_grid_is_the_scalar_ground_truth_bit_for_bit(model: WearModel) -> None:
    robot = RobotaPhysics(7, wear_model=model)
    speeds = [0.5, 0.8, 0.86, 0.91, 0.97, 1.0]
    delays = np.arange(0.0, 2001.0, 125.0)
    poses = [(0.0, 21.27), (0.9, 20.1)]
    n_nonzero = 0
    for _ in range(5):  # fresh, then worn by a few launches
        for t1, t2 in poses:
            grid = robot.hit_probability_grid(speeds, delays, t1, t2)
            scalar = [[robot.hit_probability(v, d, t1, t2) for d in delays] for v in speeds]
            assert grid.tolist() == scalar
            n_nonzero += int(np.count_nonzero(grid))
        robot.play_trial(0.91, 300.0, 0.0, 21.27)
    assert n_nonzero > 50  # the comparison covered hittable cells, not only zeros


def _clairvoyant_scalar(cell: W.Cell) -> str:
    space = W.space_for(cell.model)
    robot = W._robot(cell.model, cell.seed)
    delays = np.arange(0.0, 2001.0, 20.0)
    speeds = (W.FIXED_SPEED_1D,) if space.dim == 1 else np.arange(0.85, 1.0001, 0.025)
    out = []
    for _ in range(W.N_ROBOT_TRIALS):
        t1, t2 = space.theta1_deg, space.theta2_deg
        _, d, v = max((robot.hit_probability(v, d, t1, t2), d, v) for v in speeds for d in delays)
        out.append(robot.play_trial(float(v), float(d), t1, t2))
    return W._text(out)


@pytest.mark.parametrize("model", ["slower-launches", "random-walk"])
def test_clairvoyant_on_the_grid_plays_what_the_scalar_search_played(model: str) -> None:
    for seed in (0, 1):
        cell = W.Cell(model, W.Learner.CLAIRVOYANT.value, seed)
        assert W.run_cell(cell).outcomes == _clairvoyant_scalar(cell)


#: One seed of each BLAS-heavy learner on a 2-D model: 6 cells, seconds idle.
_BLAS_CELLS = [
    W.Cell(m, lrn.value, 3)
    for m in ("fast-saturation", "rising-threshold")
    for lrn in (W.Learner.GP_THOMPSON, W.Learner.GP_THOMPSON_FORGET, W.Learner.ROBUST)
]

#: Runs `_BLAS_CELLS` in a child whose BLAS has two threads; prints their outcomes.
_CHILD = """
import json, sys
import threadpoolctl
from robota_gui.experiments import wear_sweep as W
threads = [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]
cells = [W.Cell(*c) for c in json.loads(sys.argv[1])]
print(json.dumps({"threads": threads, "outcomes": [W.run_cell(c).outcomes for c in cells]}))
"""


def test_cells_on_one_blas_thread_give_the_outcomes_of_blas_threads() -> None:
    """The BLAS-threaded side runs in a child told to use two threads, so the comparison holds
    whatever this process was given (CI runs the tests on one BLAS thread, as the app does)."""
    pytest.importorskip("threadpoolctl")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "2", "OMP_NUM_THREADS": "2",
           "MKL_NUM_THREADS": "2"}  # fmt: skip
    cells = json.dumps([[c.model, c.learner, c.seed] for c in _BLAS_CELLS])
    child = subprocess.run(
        [sys.executable, "-c", _CHILD, cells],
        env=env, capture_output=True, text=True, check=True,
    )  # fmt: skip
    threaded = json.loads(child.stdout.splitlines()[-1])
    assert threaded["threads"] and all(n == 2 for n in threaded["threads"])
    one_thread = [r.outcomes for r in map_cells(W.run_cell, _BLAS_CELLS, workers=1)]
    assert one_thread == threaded["outcomes"]
    in_processes = [r.outcomes for r in map_cells(W.run_cell, _BLAS_CELLS, workers=2)]
    assert in_processes == threaded["outcomes"]


def test_single_thread_blas_limits_blas_while_it_is_entered() -> None:
    threadpoolctl = pytest.importorskip("threadpoolctl")
    blas = [i for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]
    if not blas:
        pytest.skip("no BLAS library is loaded")
    with single_thread_blas():
        inside = [i["num_threads"] for i in threadpoolctl.threadpool_info()
                  if i["user_api"] == "blas"]  # fmt: skip
    assert inside and all(n == 1 for n in inside)
