"""Heatmap cost: a 256×256 `DensityGrid` of a 2-D MultiDonut with K = 1000 holes — full
evaluation, incremental update per added hole, and a naive `log_density` on every cell.

Run: python benchmarks/bench_learning_heatmap.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from robota_gui.learning import DensityGrid, MultiDonut, table1_fitness
from robota_gui.learning.oracles import TABLE1_BOUNDS_2D

G = 256
K = 1000
TARGET_FULL_MS = 30.0
TARGET_INCREMENTAL_MS = 1.0


def build(n_successes: int, n_holes: int, seed: int = 0) -> tuple[MultiDonut, np.random.Generator]:
    """A learner with successes near the Table I mean and failures at uniform points."""
    fg = table1_fitness(2)
    md = MultiDonut(bounds=TABLE1_BOUNDS_2D, fitness=fg, seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(n_successes):
        md.tell(fg.mean + 0.4 * fg.sd * rng.standard_normal(2), True)
    told = 0
    while told < n_holes:
        x = next_failure(fg, rng)
        md.tell(x, False)
        told += 1
    return md, rng


def build_from_run(n_holes: int, seed: int = 0) -> tuple[MultiDonut, np.random.Generator]:
    """A learner's own long run on an unreliable oracle (a success-region trial succeeds with
    probability 0.5), so its holes sit where it searched: near misses and adaptation holes."""
    fg = table1_fitness(2)
    md = MultiDonut(bounds=TABLE1_BOUNDS_2D, fitness=fg, seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(5):
        md.tell(rng.uniform([0.0, 0.0], [2000.0, 1.0]), False)
    while md.n_holes < n_holes:
        x = md.ask()
        md.tell(x, bool(fg.is_success(x)[0]) and bool(rng.random() < 0.5))
    return md, rng


def next_failure(fg, rng: np.random.Generator) -> np.ndarray:
    lo, hi = np.array(TABLE1_BOUNDS_2D).T
    while True:
        x = lo + rng.random(2) * (hi - lo)
        if not fg.is_success(x)[0]:
            return x


def ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    fg = table1_fitness(2)
    print(f"{G}x{G} grid over the whole box, K = {K} holes, median of {args.repeats} repeats")
    scenarios = (
        ("random failures (wide holes), fitted stage", lambda: build(12, K)),
        ("random failures (wide holes), 3 successes", lambda: build(3, K)),
        ("holes from a learner's own unreliable run", lambda: build_from_run(K)),
    )
    for stage_name, make in scenarios:
        md, rng = make()
        full, naive, incr = [], [], []
        pts = None
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            grid = DensityGrid(md, (0.0, 2000.0), (0.0, 1.0), shape=G)
            full.append(ms(t0))
            if pts is None:
                gx, gy = np.meshgrid(grid.x_centres, grid.y_centres, indexing="ij")
                pts = np.column_stack([gx.ravel(), gy.ravel()])
            t0 = time.perf_counter()
            direct = md.log_density(pts).reshape(G, G)
            naive.append(ms(t0))
        err_full = float(np.max(np.abs(grid.values - direct)))
        for _ in range(50):
            md.tell(next_failure(fg, rng), False)
            t0 = time.perf_counter()
            grid.update()
            incr.append(ms(t0))
        direct = md.log_density(pts).reshape(G, G)
        err_incr = float(np.max(np.abs(grid.values - direct)))
        f, n, i = np.median(full), np.median(naive), np.median(incr)
        print(f"  {stage_name} (stage {md.stage.value}):")
        print(f"    full DensityGrid      {f:8.2f} ms   (target <= {TARGET_FULL_MS} ms)")
        print(f"    naive log_density     {n:8.2f} ms   ratio naive/full {n / f:6.1f}x")
        print(
            f"    incremental per hole  {i:8.3f} ms   p90 {np.percentile(incr, 90):.3f} ms   "
            f"ratio naive/incremental {n / i:7.1f}x   (target <= {TARGET_INCREMENTAL_MS} ms)"
        )
        print(f"    max |grid - direct|: full {err_full:.2e}, after 50 increments {err_incr:.2e}")


if __name__ == "__main__":
    main()
