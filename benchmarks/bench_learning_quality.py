"""Learning quality on the noise-free Table I oracle: Measure 1 (trials to 10 successes) and the
success rate of the 10 trials after the 10th success, MultiDonut vs uniform random search.

Run: python benchmarks/bench_learning_quality.py [--seeds 200] [--dims 1 2]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from robota_gui.learning import MultiDonut, MultiDonutOptions, measure1, measure2, table1_fitness
from robota_gui.learning.metrics import success_rate_after
from robota_gui.learning.oracles import TABLE1_BOUNDS_1D, TABLE1_BOUNDS_2D

N_INITIAL = 5
MAX_TRIALS = 2000


def run_multidonut(dims: int, seed: int, options: MultiDonutOptions | None = None) -> np.ndarray:
    """Outcomes of one run: 5 uniform random points, then MultiDonut until 10 trials after
    the 10th success (or MAX_TRIALS)."""
    fg = table1_fitness(dims)
    bounds = TABLE1_BOUNDS_1D if dims == 1 else TABLE1_BOUNDS_2D
    md = MultiDonut(bounds=bounds, fitness=fg, seed=seed, options=options)
    init_rng = np.random.default_rng(10_000 + seed)
    lo, hi = np.array(bounds).T
    outcomes: list[bool] = []
    tenth_at = None
    for t in range(MAX_TRIALS):
        x = lo + init_rng.random(dims) * (hi - lo) if t < N_INITIAL else md.ask()
        ok = bool(fg.is_success(x)[0])
        md.tell(x, ok)
        outcomes.append(ok)
        if tenth_at is None and md.n_successes == 10:
            tenth_at = t
        if tenth_at is not None and t >= tenth_at + 10:
            break
    return np.array(outcomes)


def run_random(dims: int, seed: int) -> np.ndarray:
    fg = table1_fitness(dims)
    bounds = TABLE1_BOUNDS_1D if dims == 1 else TABLE1_BOUNDS_2D
    lo, hi = np.array(bounds).T
    rng = np.random.default_rng(20_000 + seed)
    pts = lo + rng.random((MAX_TRIALS, dims)) * (hi - lo)
    return fg.is_success(pts)


def summarise(name: str, runs: list[np.ndarray]) -> None:
    m1 = np.array([np.nan if (m := measure1(r)) is None else m for r in runs], dtype=float)
    after = np.array([success_rate_after(r, 10, 10) for r in runs])
    m2 = np.array([measure2(r) for r in runs])
    q1, med, q3 = np.nanpercentile(m1, [25, 50, 75])
    print(
        f"  {name:<12} Measure 1 median {med:6.1f}  IQR [{q1:.1f}, {q3:.1f}]  "
        f"mean {np.nanmean(m1):6.1f}  never {int(np.isnan(m1).sum())}/{len(runs)}  "
        f"success after 10th (10 trials) {100 * np.nanmean(after):5.1f} %  "
        f"runs >= 90 %: {100 * np.nanmean(after >= 0.9):5.1f} %  "
        f"Measure 2 mean {100 * np.nanmean(m2):5.1f} %"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=200)
    parser.add_argument("--dims", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    print(
        f"Noise-free Table I oracle, {N_INITIAL} uniform random initial points counted as "
        f"trials, {args.seeds} seeds"
    )
    for dims in args.dims:
        t0 = time.perf_counter()
        md_runs = [run_multidonut(dims, s) for s in range(args.seeds)]
        elapsed = time.perf_counter() - t0
        rnd_runs = [run_random(dims, s) for s in range(args.seeds)]
        print(f"{dims}-D ({elapsed:.1f} s for the MultiDonut runs)")
        summarise("MultiDonut", md_runs)
        summarise("random", rnd_runs)


if __name__ == "__main__":
    main()
