"""Speed of the wear sweep (docs/experiments.md, "Sweep speed"): the same cells run the way
they ran before issue 16's second round (BLAS with its own threads, the clairvoyant searching
the ground truth one (speed, delay) at a time) and the way they run now (BLAS on one thread,
the clairvoyant on `RobotaPhysics.hit_probability_grid`), in one process, in the same run.
Prints the time of each learner, both totals, their ratio, and whether every cell's outcomes
are the same.

Run: python benchmarks/bench_sweep_speed.py [--seeds 3] [--seed0 100]
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import numpy as np

from robota_gui.experiments import wear_sweep as W
from robota_gui.experiments.sweep_executor import single_thread_blas
from robota_gui.robot.physics import WearModel


def clairvoyant_scalar(cell: W.Cell) -> list[bool | None]:
    """The clairvoyant as it was: one scalar ground-truth call per (speed, delay)."""
    space = W.space_for(cell.model)
    robot = W._robot(cell.model, cell.seed)
    delays = np.arange(0.0, 2001.0, 20.0)
    speeds = (W.FIXED_SPEED_1D,) if space.dim == 1 else np.arange(0.85, 1.0001, 0.025)
    outcomes: list[bool | None] = []
    for _ in range(W.N_ROBOT_TRIALS):
        st = robot.wear_state
        t1 = space.theta1_deg + (st.theta1_offset_deg if space.dim == 4 else 0.0)
        t2 = space.theta2_deg + (st.theta2_offset_deg if space.dim == 4 else 0.0)
        _, d, v = max((robot.hit_probability(v, d, t1, t2), d, v) for v in speeds for d in delays)
        outcomes.append(robot.play_trial(float(v), float(d), t1, t2))
    return outcomes


def run_before(cell: W.Cell) -> str:
    if cell.learner == W.Learner.CLAIRVOYANT:
        return W._text(clairvoyant_scalar(cell))
    return W.run_cell(cell).outcomes


def run_now(cell: W.Cell) -> str:
    with single_thread_blas():
        return W.run_cell(cell).outcomes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--seed0", type=int, default=100)
    args = parser.parse_args()
    models = [m.value for m in WearModel if m is not WearModel.POSE_DRIFT]
    cells = [
        W.Cell(m, lrn.value, s)
        for m in models
        for lrn in W.Learner
        for s in range(args.seed0, args.seed0 + args.seeds)
    ]
    times: dict[str, dict[str, float]] = {"before": defaultdict(float), "now": defaultdict(float)}
    outcomes: dict[str, list[str]] = {"before": [], "now": []}
    for cell in cells:  # interleaved, so machine load falls on both alike
        for name, fn in (("before", run_before), ("now", run_now)):
            t0 = time.perf_counter()
            outcomes[name].append(fn(cell))
            times[name][cell.learner] += time.perf_counter() - t0
    print(f"{len(cells)} cells ({len(models)} models, {args.seeds} seeds), one process")
    print(f"{'learner':<26} {'before s':>9} {'now s':>8} {'ratio':>6}")
    for lrn in W.Learner:
        b, n = times["before"][lrn.value], times["now"][lrn.value]
        print(f"{lrn.value:<26} {b:9.2f} {n:8.2f} {b / n:6.1f}")
    tb, tn = sum(times["before"].values()), sum(times["now"].values())
    print(f"{'total':<26} {tb:9.2f} {tn:8.2f} {tb / tn:6.1f}")
    same = sum(a == b for a, b in zip(outcomes["before"], outcomes["now"], strict=True))
    print(f"cells with the same outcomes: {same} of {len(cells)}")


if __name__ == "__main__":
    main()
