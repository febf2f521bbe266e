"""`MultiDonut.ask()` latency (p50, p99) with K = 10 ... 10 000 holes in 1-D, 2-D and 4-D.

Holes come from failures at uniform random points under a Table I-like Fitness Gaussian (their
widths and heights follow the learner's rule), plus three successes so the positive part is the
paper's mixture. Also prints the sampler used and the acceptance rate; then the robust adaptive
mode's cost per robot trial (`ask` and `tell` of a wearing outcome) with and without its wear
planner (`track_plan`), in 1-D, 2-D and 4-D.
Run: python benchmarks/bench_learning_ask.py [--asks 200] [--robot-runs 10]
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import numpy as np

from robota_gui.learning import FitnessGaussian, MultiDonut

TARGET_P50_MS_2D_K1000 = 1.0


def build(dims: int, n_holes: int, seed: int = 0, near: bool = False) -> MultiDonut:
    mean = np.array([298.04, 0.91, 0.0, 0.0][:dims])
    sd = np.array([325.43, 0.08, 0.1, 0.1][:dims])
    fg = FitnessGaussian.from_mean_sd(mean, sd)
    bounds = [(0.0, 2000.0), (0.0, 1.0), (-1.0, 1.0), (-1.0, 1.0)][:dims]
    md = MultiDonut(bounds=bounds, fitness=fg, seed=seed)
    rng = np.random.default_rng(seed)
    lo, hi = np.array(bounds).T
    for _ in range(3):
        md.tell(mean + 0.3 * sd * rng.standard_normal(dims), True)
    told = 0
    while told < n_holes:
        if near:
            # Where a learner searches: around the success region, 1-3 SD out.
            x = mean + sd * rng.standard_normal(dims) * 2.0
            if np.any(x < lo) or np.any(x > hi):
                continue
        else:
            x = lo + rng.random(dims) * (hi - lo)
        if not fg.is_success(x)[0]:
            md.tell(x, False)
            told += 1
    return md


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--asks", type=int, default=200)
    parser.add_argument("--robot-runs", type=int, default=10)
    args = parser.parse_args()
    print(f"ask() latency over {args.asks} asks (after 3 warm-up asks)")
    for near, label in ((False, "uniform random failures"), (True, "failures near the region")):
        print(f"holes from {label}:")
        run(args.asks, near)
    print(f"target: p50 <= {TARGET_P50_MS_2D_K1000} ms at K=1000 in 2-D")
    robot_phase(args.robot_runs)


def robot_phase(runs: int) -> None:
    """Median ms per robot trial of the robust mode: 10 robot trials after a training success,
    outcomes drawn at random (seeded), over ``runs`` runs."""
    from robota_gui.experiments.learning_session import ADAPT_TO_WEAR_OPTIONS
    from robota_gui.learning import MultiDonutOptions

    print(f"robust adaptive mode, per robot trial (median of {runs} runs x 10 trials):")
    for dims in (1, 2, 4):
        mean = np.array([298.04, 0.91, 0.0, 21.27][:dims])
        sd = np.array([325.43, 0.08, 0.5, 0.5][:dims])
        bounds = [(0.0, 2000.0), (0.0, 1.0), (-10.0, 10.0), (10.0, 30.0)][:dims]
        fg = FitnessGaussian.from_mean_sd(mean, sd)
        for plan in (1.0, 0.0):
            opts = MultiDonutOptions(**{**ADAPT_TO_WEAR_OPTIONS, "track_plan": plan})
            asks, tells = [], []
            for seed in range(runs):
                rng = np.random.default_rng([seed, 11])
                md = MultiDonut(bounds=bounds, fitness=fg, seed=seed, options=opts)
                md.tell(mean, True)
                for _ in range(10):
                    t0 = time.perf_counter()
                    x = md.ask()
                    t1 = time.perf_counter()
                    md.tell(x, bool(rng.random() < 0.6), wearing=True)
                    t2 = time.perf_counter()
                    asks.append(t1 - t0)
                    tells.append(t2 - t1)
            a, t = np.median(asks) * 1e3, np.median(tells) * 1e3
            label = "with the planner   " if plan else "without the planner"
            print(f"  {dims}-D {label}: ask {a:7.2f} ms  tell {t:7.2f} ms")


def run(asks: int, near: bool) -> None:
    for dims in (1, 2, 4):
        for k in (10, 100, 1000, 10_000):
            md = build(dims, k, near=near)
            for _ in range(3):
                md.ask()
            times = []
            samplers: Counter[str] = Counter()
            rates = []
            n = asks if k < 10_000 or dims < 4 else max(20, asks // 10)
            for _ in range(n):
                t0 = time.perf_counter()
                md.ask()
                times.append(time.perf_counter() - t0)
                samplers[md.last_sampler] += 1
                rates.append(md.acceptance_rate)
            p50, p99 = np.percentile(np.array(times) * 1e3, [50, 99])
            used = ", ".join(f"{name} {c}" for name, c in samplers.most_common())
            print(
                f"  {dims}-D K={k:>6}: p50 {p50:8.3f} ms  p99 {p99:8.3f} ms  "
                f"acceptance {np.mean(rates):.3g}  sampler: {used}"
            )


if __name__ == "__main__":
    main()
