"""The "Robot learns" heatmap, before and after issue 26, in one run: the full redraw (a new
256 × 256 `DensityGrid`, the density frame, `show_state` and the paint) and the per-trial
update (the replica's `tell`, `grid.update()`, frame, `show_state`, paint) at K holes, with
the old code (benchmarks/bench_density_legacy.py: the per-hole loops) beside the new, and
the naive `log_density` on every cell. Targets (issue 26): full redraw <= 30 ms at K = 1 000
and <= 100 ms at K = 10 000, per-trial update <= 5 ms at any K, on one core.

Times are medians over the repeats: wall clock, and CPU of this process (BLAS on one thread,
so the CPU is one core's work). The BLAS part times the full grid with BLAS's own threads
(one per core) against one thread.

    QT_QPA_PLATFORM=offscreen python benchmarks/bench_density_heatmap.py [--cells 256]
        [--repeats 5] [--trials 30] [--busy-per-core 0] [--quick]
"""

from __future__ import annotations

import argparse
import logging
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

log = logging.getLogger("bench_density_heatmap")

TARGET_FULL_MS = {1000: 30.0, 10000: 100.0}
TARGET_TRIAL_MS = 5.0
BOUNDS = ((0.0, 2000.0), (0.0, 1.0))


def like_a_run(n_holes: int, seed: int = 0, options=None, wearing: bool = False):
    """A learner with the failures a learner's own run leaves (most inside the success
    region: adaptation holes; some near it: narrow near misses; some anywhere: deep and
    wide), and the generator of more of them."""
    from robota_gui.learning import MultiDonut, table1_fitness

    fg = table1_fitness(2)
    md = MultiDonut(BOUNDS, fitness=fg, seed=seed, options=options)
    rng = np.random.default_rng(seed)
    lo, hi = np.array(BOUNDS).T
    reach = fg.sd * fg.radius_sd

    def next_failure() -> np.ndarray:
        r = rng.random()
        if r < 0.7:
            x = fg.mean + 0.7 * reach * rng.uniform(-1, 1, 2)
        elif r < 0.85:
            x = fg.mean + 2.0 * reach * rng.uniform(-1, 1, 2)
        else:
            x = lo + rng.random(2) * (hi - lo)
        return np.clip(x, lo, hi)

    for _ in range(12):
        md.tell(fg.mean + 0.4 * fg.sd * rng.standard_normal(2), True, wearing=wearing)
    while md.n_holes < n_holes:
        md.tell(next_failure(), False, wearing=wearing)
    return md, next_failure


def random_failures(n_holes: int, seed: int = 0):
    """Failures at uniform points (deep and wide holes: the old benchmark's worst case)."""
    from robota_gui.learning import MultiDonut, table1_fitness

    fg = table1_fitness(2)
    md = MultiDonut(BOUNDS, fitness=fg, seed=seed)
    rng = np.random.default_rng(seed)
    lo, hi = np.array(BOUNDS).T

    def next_failure() -> np.ndarray:
        while True:
            x = lo + rng.random(2) * (hi - lo)
            if not fg.is_success(x)[0]:
                return x

    for _ in range(12):
        md.tell(fg.mean + 0.4 * fg.sd * rng.standard_normal(2), True)
    while md.n_holes < n_holes:
        md.tell(next_failure(), False)
    return md, next_failure


class Clock:
    """Wall and process CPU time of a block, in ms."""

    def __enter__(self) -> Clock:
        self.wall0, self.cpu0 = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc) -> None:
        self.wall = (time.perf_counter() - self.wall0) * 1e3
        self.cpu = (time.process_time() - self.cpu0) * 1e3


def timed(fn: Callable[[], object], repeats: int) -> tuple[float, float, object]:
    """Median wall and CPU ms of ``fn`` over ``repeats`` calls, and its last result."""
    walls, cpus, out = [], [], None
    for _ in range(repeats):
        with Clock() as c:
            out = fn()
        walls.append(c.wall)
        cpus.append(c.cpu)
    return statistics.median(walls), statistics.median(cpus), out


class Pipeline:
    """One implementation of the heatmap: its grid class, frame maker and view."""

    def __init__(self, name: str, grid_cls, view, worker, make_frame, cells: int) -> None:
        self.name, self.grid_cls, self.view, self.worker = name, grid_cls, view, worker
        self.make_frame, self.cells = make_frame, cells
        self.grid = None

    def new_grid(self, md):
        self.grid = self.grid_cls(md, *BOUNDS, shape=self.cells)
        return self.grid

    def draw(self, md, full: bool) -> None:
        self.make_frame(self.worker, md, self.grid)
        self.show(full)

    def show(self, full: bool) -> None:
        """The window's part: the frame handed to the view, and the paint."""
        from robota_gui.gui.density_view import ViewTrials

        frame = self.worker.latest()
        if full:
            self.view._generation += 1  # every cached key stale: all is drawn anew
        trials = ViewTrials(points=frame.points, outcomes=frame.outcomes)
        last = frame.points[-1] if frame.n_trials else None
        self.view.show_state(frame, frame.holes, trials, None, last)
        self.view.plot_widget.viewport().repaint()  # the paint, now, on this thread

    def full_redraw(self, md) -> None:
        self.new_grid(md)
        self.draw(md, full=True)


def pipelines(app, cells: int) -> tuple[Pipeline, Pipeline]:
    from bench_density_legacy import LegacyDensityGrid, legacy_frame, legacy_view_class

    from robota_gui.gui.density_view import DensityView
    from robota_gui.gui.density_worker import DensityWorker
    from robota_gui.learning import DensityGrid, MultiDonut

    out = []
    for name, grid_cls, view_cls, make_frame in (
        ("old", LegacyDensityGrid, legacy_view_class(), legacy_frame),
        ("new", DensityGrid, DensityView, lambda w, md, g: w._publish(md, g, None)),
    ):
        view = view_cls()
        view.resize(1000, 700)
        view.show()
        view.configure(("delay_ms", "speed"), BOUNDS, None)
        app.processEvents()
        stub = MultiDonut(BOUNDS, seed=0)
        worker = DensityWorker(
            stub, lambda m: DensityGrid(m, *BOUNDS, shape=8), lut=view.lut,
            hole_lut=view.hole_lut,
        )  # fmt: skip
        deadline = time.monotonic() + 30.0
        while worker.latest() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        worker.stop()  # its thread is done: frames are made here, on this thread
        out.append(Pipeline(name, grid_cls, view, worker, make_frame, cells))
    return out[0], out[1]


def compare_full(old: Pipeline, new: Pipeline, md, repeats: int, naive: bool) -> dict:
    """Full grid and full redraw, old and new interleaved (so load hits both alike)."""
    res: dict = {}
    steps = (("grid", Pipeline.new_grid), ("redraw", Pipeline.full_redraw))
    for label, step in steps:
        o_w, o_c, n_w, n_c = [], [], [], []
        for _ in range(repeats):
            for p, w, c in ((old, o_w, o_c), (new, n_w, n_c)):
                with Clock() as clock:
                    step(p, md)
                w.append(clock.wall)
                c.append(clock.cpu)
        res[label] = tuple(statistics.median(v) for v in (o_w, o_c, n_w, n_c))
    reference = old.grid
    moved = float(new.grid.x_centres[0] - reference.x_centres[0])
    if moved:  # a tracking learner's cells move with its frame: the old grid on the same cells
        (x0, x1), y_range = BOUNDS
        reference = old.grid_cls(md, (x0 + moved, x1 + moved), y_range, shape=old.cells)
    fin = np.isfinite(reference.values)
    res["old_vs_new"] = float(np.max(np.abs(reference.values[fin] - new.grid.values[fin])))
    if naive:
        gx, gy = np.meshgrid(new.grid.x_centres, new.grid.y_centres, indexing="ij")
        pts = np.column_stack([gx.ravel(), gy.ravel()])
        with Clock() as clock:
            direct = md.log_density(pts).reshape(gx.shape)
        res["naive"] = (clock.wall, clock.cpu)
        res["new_vs_naive"] = float(np.max(np.abs(new.grid.values[fin] - direct[fin])))
        res["old_vs_naive"] = float(np.max(np.abs(reference.values[fin] - direct[fin])))
    return res


def compare_trials(old: Pipeline, new: Pipeline, md, next_failure, n_trials: int) -> dict:
    """Per-trial update: each pipeline's own replica told the same failures. Split as the app
    splits it: the density thread (the replica's tell, the grid, the frame) and the window
    (show_state and the paint)."""
    mds = {"old": md.copy(), "new": md.copy()}
    for p in (old, new):
        p.new_grid(mds[p.name])
        p.draw(mds[p.name], full=True)
    # Per pipeline: total wall, total CPU, tell wall, density-thread CPU, window CPU.
    times: dict = {"old": ([], [], [], [], []), "new": ([], [], [], [], [])}
    for _ in range(n_trials):
        x = next_failure()
        for p in (old, new):
            m = mds[p.name]
            with Clock() as tell:
                m.tell(x, False, wearing=m._tracker is not None)
            with Clock() as density:
                p.grid.update()
                p.make_frame(p.worker, m, p.grid)
            with Clock() as window:
                p.show(full=False)
            t = times[p.name]
            t[0].append(tell.wall + density.wall + window.wall)
            t[1].append(tell.cpu + density.cpu + window.cpu)
            t[2].append(tell.wall)
            t[3].append(tell.cpu + density.cpu)
            t[4].append(window.cpu)
    return {k: tuple(statistics.median(v) for v in t) for k, t in times.items()} | {
        "p90": {k: float(np.percentile(t[0], 90)) for k, t in times.items()}
    }


def blas_gain(new: Pipeline, old: Pipeline, md, repeats: int) -> dict:
    from busy_loops import n_cores
    from threadpoolctl import threadpool_limits

    out = {}
    for threads in (n_cores(), 1):
        with threadpool_limits(limits=threads, user_api="blas"):
            for p in (old, new):
                w, c, _ = timed(lambda p=p: p.new_grid(md), repeats)
                out[p.name, threads] = (w, c)
    return out


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, default=256, help="cells per side (tab: 200)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--trials", type=int, default=30, help="per-trial updates timed")
    parser.add_argument("--busy-per-core", type=int, default=0, help="busy loops beside it")
    parser.add_argument("--quick", action="store_true", help="K up to 1 000 only")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)

    from busy_loops import BusyLoops, load_average, load_words, n_cores
    from PySide6.QtWidgets import QApplication

    from robota_gui.experiments.learning_session import ADAPT_TO_WEAR_OPTIONS
    from robota_gui.learning import MultiDonutOptions
    from robota_gui.learning.blas import blas_thread_counts, one_blas_thread

    app = QApplication.instance() or QApplication([])
    one_blas_thread()  # as the app does at start-up
    old, new = pipelines(app, args.cells)
    sizes = (100, 1000) if args.quick else (100, 1000, 3000, 10000)
    scenarios = [(f"a learner's run, K = {k}", k, lambda k=k: like_a_run(k)) for k in sizes]
    scenarios += [
        (f"random far failures (wide holes), K = {k}", k, lambda k=k: random_failures(k))
        for k in ((1000,) if args.quick else (1000, 10000))
    ]
    adapt = MultiDonutOptions(**ADAPT_TO_WEAR_OPTIONS)
    scenarios.append(
        ("adapt to wear (every robot trial moves every hole), K = 1000", 1000,
         lambda: like_a_run(1000, options=adapt, wearing=True)),
    )  # fmt: skip

    busy = BusyLoops(args.busy_per_core) if args.busy_per_core else None
    if busy is not None:
        busy.start()
    try:
        print(
            f"{args.cells}x{args.cells} heatmap, old (per-hole loops) vs new in one run; "
            f"{n_cores()} cores, {busy.n_loops if busy else 0} busy loops beside it, BLAS "
            f"threads {blas_thread_counts()}, load {load_words(load_average())}; medians of "
            f"{args.repeats} (per trial: {args.trials}); wall / CPU ms"
        )
        summary = []
        for title, k, make in scenarios:
            md, next_failure = make()
            print(f"  {title} ({md.n_trials} trials, stage {md.stage.value}):")
            full = compare_full(old, new, md, args.repeats, naive=k <= 10000)
            for label in ("grid", "redraw"):
                o_w, o_c, n_w, n_c = full[label]
                print(
                    f"    full {label:7s} old {o_w:7.1f} / {o_c:7.1f}   new {n_w:7.1f} / "
                    f"{n_c:7.1f}   old/new {o_w / n_w:5.1f}x wall, {o_c / n_c:5.1f}x CPU"
                )
            if "naive" in full:
                n_w, n_c = full["naive"]
                print(
                    f"    naive log_density on every cell {n_w:8.1f} / {n_c:8.1f}: naive/full "
                    f"grid {n_w / full['grid'][2]:.1f}x (old grid {n_w / full['grid'][0]:.1f}x)"
                )
                print(
                    f"    max |grid - log_density|: new {full['new_vs_naive']:.1e}, old "
                    f"{full['old_vs_naive']:.1e}; max |new - old| {full['old_vs_new']:.1e}"
                )
            trials = compare_trials(old, new, md, next_failure, args.trials)
            (ow, oc, ot, od, og), (nw, nc, nt, nd, ng) = trials["old"], trials["new"]
            print(
                f"    per trial    old {ow:7.1f} / {oc:7.1f}   new {nw:7.1f} / {nc:7.1f}   "
                f"old/new {ow / nw:5.1f}x wall (p90 old {trials['p90']['old']:.1f}, new "
                f"{trials['p90']['new']:.1f}; the replica's tell {ot:.1f} / {nt:.1f} wall)"
            )
            print(
                f"      CPU split: density thread (tell, grid, frame) old {od:.1f}, new "
                f"{nd:.1f}; window (show_state, paint) old {og:.1f}, new {ng:.1f}"
            )
            target = TARGET_FULL_MS.get(k)
            if target is not None and "learner's run" in title:
                summary.append(
                    (f"full redraw K = {k} <= {target:.0f} ms", full["redraw"][3], target)
                )
            summary.append(
                (f"per trial, {title}: <= {TARGET_TRIAL_MS:.0f} ms", nc, TARGET_TRIAL_MS)
            )
            summary.append(("  of which the density thread's update", nd, TARGET_TRIAL_MS))
        md, _ = like_a_run(1000)
        gain = blas_gain(new, old, md, args.repeats)
        cores = n_cores()
        print("  BLAS threads, full grid at K = 1000 (a learner's run), wall / CPU ms:")
        for name in ("old", "new"):
            (w_n, c_n), (w_1, c_1) = gain[name, cores], gain[name, 1]
            print(
                f"    {name}: {cores} threads {w_n:7.1f} / {c_n:7.1f}, 1 thread {w_1:7.1f} / "
                f"{c_1:7.1f}: {w_n / w_1:.2f}x the wall, {c_n / c_1:.2f}x the CPU"
            )
        print(f"  targets (new code, CPU of one core); load now {load_words(load_average())}:")
        for what, value, limit in summary:
            print(f"    {what}: {value:.1f} ms {'met' if value <= limit else 'MISSED'}")
    finally:
        if busy is not None:
            busy.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
