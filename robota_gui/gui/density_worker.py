"""`DensityWorker`: keeps a replica of the run's learner and its `DensityGrid` on a thread of its
own, so evaluating the density (a mixture of up to thousands of Gaussians on a 200 × 200 grid)
never stalls the GUI thread; it publishes immutable `DensityFrame`s that the tab draws.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from robota_gui.gui.worker_threads import FrameGate, lower_thread_priority
from robota_gui.learning import DensityGrid, MultiDonut, Stage
from robota_gui.learning.blas import one_blas_thread
from robota_gui.learning.multi_donut import HoleTable
from robota_gui.learning.run_loop import TrialEvent

#: Fixed colour levels, so colours keep their meaning from frame to frame (no flicker):
#: linear density relative to the current peak, or its log10 over six decades.
LINEAR_LEVELS = (0.0, 1.0)
LOG_LEVELS = (-6.0, 0.0)
#: The 2-D map by rank: the share of the box's cells less dense than the cell, 0 to 1.
RANK_LEVELS = (0.0, 1.0)
#: The map of the holes alone: their factor Π(1 − h·e), 0 (carved out) to 1 (untouched).
HOLE_LEVELS = (0.0, 1.0)
#: Frames are not made faster than the window redraws (30 per second).
MIN_FRAME_INTERVAL_S = 1.0 / 30.0


def relative_density(values: np.ndarray, log_scale: bool) -> np.ndarray:
    """Grid log-density (natural log) to what is drawn: exp(v − max), or log10 of it,
    clipped to the fixed levels; cells outside the bounds (−inf) show as the lowest level."""
    peak = float(np.max(values)) if values.size else -math.inf
    if peak == -math.inf:
        return np.full(values.shape, LOG_LEVELS[0] if log_scale else 0.0)
    if not math.isfinite(peak):  # NaN or +inf cells (never made by a grid): shown as outside
        return _relative_density_of_finite(values, log_scale)
    # In place on one copy: −inf stays −inf, whose exp is 0 and whose log is clipped to the
    # lowest level, as the cells outside the bounds are shown.
    rel = np.subtract(values, peak)
    if log_scale:
        np.divide(rel, math.log(10.0), out=rel)
        return np.clip(rel, *LOG_LEVELS, out=rel)
    return np.exp(rel, out=rel)


def density_rank(values: np.ndarray) -> np.ndarray:
    """Per cell, the share of the box's cells (finite values) less dense than it, 0 to 1
    (ties share their mean rank); cells outside the box (−inf) are 0.

    Why (issue 25): after a run that adapts to wear the distribution sits in a few cells
    (its 99th percentile was 1e-11 of the peak), so a map of the density relative to its
    peak, even over six decades of a log scale, was dark all over. Ranks show where the
    learner would look next in order, whatever the spread of the values."""
    out = np.zeros(values.shape)
    finite = np.isfinite(values)
    v = values[finite]
    if v.size < 2:
        out[finite] = 1.0
        return out
    # Ranked through one argsort: searching the sorted values for every cell at random
    # missed the branch predictor: 10 to 21 ms on 256² cells, against 4 to 5 ms here.
    order = np.argsort(v)
    ordered = v[order]
    first = np.empty(v.size, bool)  # where a run of equal values starts, in sorted order
    first[0] = True
    np.not_equal(ordered[1:], ordered[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    ends = np.append(starts[1:], v.size)
    # Below it, plus half of the others equal to it: ties share their mean rank.
    mean_rank = (starts + ends - 1) * (0.5 / (v.size - 1))
    rank = np.empty(v.size)
    rank[order] = mean_rank[np.cumsum(first) - 1]
    out[finite] = rank
    return out


def _relative_density_of_finite(values: np.ndarray, log_scale: bool) -> np.ndarray:
    finite = np.isfinite(values)
    rel = values - values[finite].max()
    if log_scale:
        out = np.where(finite, rel / math.log(10.0), LOG_LEVELS[0])
        return np.clip(out, *LOG_LEVELS)
    return np.where(finite, np.exp(rel), 0.0)


@dataclass(frozen=True)
class DensityFrame:
    """Everything drawn for one state of the learner (copies: safe on any thread).

    ``scrub`` is None for the live state, else the number of told trials replayed.
    """

    serial: int
    scrub: int | None
    n_trials: int
    n_live_trials: int
    values: np.ndarray
    x_centres: np.ndarray
    y_centres: np.ndarray | None
    holes: HoleTable  # a Sequence of `Hole`, held as arrays (thousands cost no loop)
    points: np.ndarray
    outcomes: np.ndarray
    stage: Stage
    relative_linear: np.ndarray  # what is drawn: exp(values - max), see relative_density
    relative_log: np.ndarray
    rgba_linear: np.ndarray | None = None  # 2-D only: colours ready to blit, (nx, ny, 4) uint8
    # (a view whose (y, x) order is contiguous)
    rgba_log: np.ndarray | None = None
    wear_moved: float | None = None  # MultiDonut.wear_moved (the wear tracker's estimate)
    wear_axis: int = 0  # the parameter it moved along
    #: The holes alone: Π(1 − h·e) per cell, 1 where nothing is carved (section II-D).
    hole_factor: np.ndarray | None = None
    rgba_holes: np.ndarray | None = None  # 2-D: the hole factor coloured, as rgba_linear
    #: 2-D: `density_rank` of the values, and coloured (None in 1-D).
    relative_rank: np.ndarray | None = None
    rgba_rank: np.ndarray | None = None


class DensityWorker:
    """Tells a replica learner the run's outcomes and re-evaluates its grid, off the GUI thread.

    The replica is told exactly what the run's learner was told (the density depends only on
    that), so its grid is the run's distribution. Thread-safe: `add_events`, `request_scrub`,
    `latest`, `wait_idle` and `stop` may be called from any thread.
    """

    def __init__(
        self,
        md: MultiDonut,
        make_grid: Callable[[MultiDonut], DensityGrid],
        lut: np.ndarray | None = None,
        gate: FrameGate | None = None,
        hole_lut: np.ndarray | None = None,
    ) -> None:
        self.md = md  # owned by the worker thread; read it only after wait_idle()
        self._make_grid = make_grid
        self._lut = lut  # (256, 4) uint8 colour map: 2-D frames come with their colours
        self._hole_lut = hole_lut  # the same for the map of the holes alone
        #: Colour the holes' map too (the view shows it); set from the GUI thread, read here.
        self.is_hole_map_wanted = False
        #: The 2-D map's scale the view shows ("rank", "linear" or "log"): only its colours
        #: are made per frame (each costs about a millisecond here); set from the GUI thread.
        self.scale_wanted = "rank"
        self._gate = gate  # the window's frame: new frames are made between its paints
        self._cond = threading.Condition()
        self._pending: list[TrialEvent] = []
        self._scrub: int | None = None
        self._scrub_dirty = False
        self._is_stopped = False
        self._is_busy = False
        self._frame: DensityFrame | None = None
        self._serial = 0
        self.error = ""
        # One BLAS thread before the density thread starts (a no-op if the app did it first):
        # the grid's products are small, and BLAS's own threads took the window's CPU.
        one_blas_thread()
        self._thread = threading.Thread(target=self._run, name="density", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ any thread
    def add_events(self, events: Sequence[TrialEvent]) -> None:
        told = [e for e in events if e.success is not None]
        if not told:
            return
        with self._cond:
            self._pending.extend(told)
            self._cond.notify_all()

    def request_scrub(self, n: int | None) -> None:
        """Show the distribution after ``n`` told trials (None: live)."""
        with self._cond:
            if n != self._scrub:
                self._scrub = n
                self._scrub_dirty = True
                self._cond.notify_all()

    def latest(self) -> DensityFrame | None:
        with self._cond:
            return self._frame

    def wait_idle(self, timeout_s: float = 10.0) -> bool:
        """Block until every event given so far is in the published frame."""
        with self._cond:
            return self._cond.wait_for(
                lambda: (
                    self._is_stopped
                    or (not self._pending and not self._scrub_dirty and not self._is_busy)
                ),
                timeout_s,
            )

    def stop(self) -> None:
        with self._cond:
            self._is_stopped = True
            self._cond.notify_all()
        self._thread.join(5.0)

    # ------------------------------------------------------------------ worker thread
    def _run(self) -> None:
        lower_thread_priority()
        grid = self._make_grid(self.md)
        self._publish(self.md, grid, None)
        scrub_md: MultiDonut | None = None
        scrub_grid: DensityGrid | None = None
        last_publish_s = 0.0
        while True:
            with self._cond:
                self._cond.wait_for(
                    lambda: self._is_stopped or bool(self._pending) or self._scrub_dirty
                )
                # No more frames than the window draws: trials arriving meanwhile are told
                # in one batch (and the GIL stays free for the GUI thread).
                rest_s = last_publish_s + MIN_FRAME_INTERVAL_S - time.monotonic()
                if rest_s > 0 and not self._scrub_dirty:
                    self._cond.wait_for(lambda: self._is_stopped or self._scrub_dirty, rest_s)
                if self._is_stopped:
                    return
                new, self._pending = self._pending, []
                scrub, scrub_dirty = self._scrub, self._scrub_dirty
                self._scrub_dirty = False
                self._is_busy = True
            # Paced from the start of each frame's work, so its cost does not lower the rate.
            last_publish_s = time.monotonic()
            if self._gate is not None:
                self._gate.wait()
            try:
                for event in new:
                    self.md.tell(np.asarray(event.x), bool(event.success), wearing=event.shows_wear)
                if scrub is None:
                    scrub_md = scrub_grid = None
                    grid.update()
                    self._publish(self.md, grid, None)
                elif scrub_dirty or scrub_grid is None:
                    scrub_md = self.md.at_trial(min(scrub, self.md.n_trials))
                    scrub_grid = self._make_grid(scrub_md)
                    self._publish(scrub_md, scrub_grid, scrub)
                else:  # replaying the past while the run goes on: only the live count moved
                    assert scrub_md is not None
                    self._publish(scrub_md, scrub_grid, scrub)
            except Exception as exc:  # reported by the tab; the run itself is unaffected
                self.error = f"{type(exc).__name__}: {exc}"
            finally:
                with self._cond:
                    self._is_busy = False
                    self._cond.notify_all()

    def _colour(
        self, rel: np.ndarray, levels: tuple[float, float], lut: np.ndarray | None = None
    ) -> np.ndarray | None:
        lut = self._lut if lut is None else lut
        if lut is None or rel.ndim != 2:
            return None
        lo, hi = levels
        n = lut.shape[0]
        # Coloured in (y, x) memory order and handed out as an (x, y) view: the image item
        # swaps the axes back and finds rows it can blit, instead of copying 160 kB per frame.
        level = np.subtract(rel.T, lo, order="C")
        level *= (n - 1) / (hi - lo)
        np.clip(level, 0, n - 1, out=level)
        # One 4-byte gather per cell (the colour as a word) instead of four 1-byte ones.
        words = np.ascontiguousarray(lut, dtype=np.uint8).view(np.uint32).reshape(n)
        rgba = words[level.astype(np.intp)].view(np.uint8).reshape(*level.shape, 4)
        return rgba.swapaxes(0, 1)

    def _publish(self, md: MultiDonut, grid: DensityGrid, scrub: int | None) -> None:
        n = md.n_trials
        values = np.array(grid.values)
        hole_factor = np.exp(grid.hole_log_factor)
        scale = self.scale_wanted
        rank = density_rank(values) if values.ndim == 2 and scale == "rank" else None
        frame = DensityFrame(
            serial=self._serial + 1,
            scrub=scrub,
            n_trials=n,
            n_live_trials=self.md.n_trials,
            values=values,
            x_centres=grid.x_centres.copy(),
            y_centres=None if grid.y_centres is None else grid.y_centres.copy(),
            holes=md.hole_table,
            points=md.told_points if n else np.empty((0, md.dim)),
            outcomes=md.told_successes,
            stage=md.stage,
            relative_linear=(linear := relative_density(values, log_scale=False)),
            relative_log=(log := relative_density(values, log_scale=True)),
            rgba_linear=self._colour(linear, LINEAR_LEVELS) if scale == "linear" else None,
            rgba_log=self._colour(log, LOG_LEVELS) if scale == "log" else None,
            wear_moved=md.wear_moved,
            wear_axis=md.options.drift_axis,
            hole_factor=hole_factor,
            rgba_holes=(
                self._colour(hole_factor, HOLE_LEVELS, self._hole_lut)
                if self._hole_lut is not None and self.is_hole_map_wanted
                else None
            ),
            relative_rank=rank,
            rgba_rank=None if rank is None else self._colour(rank, RANK_LEVELS),
        )
        with self._cond:
            self._serial += 1
            self._frame = frame
