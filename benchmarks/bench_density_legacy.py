"""The heatmap as it was drawn before issue 26, kept verbatim so that
`bench_density_heatmap.py` can time it beside the current code in the same run:
`LegacyDensityGrid` (robota_gui/learning/density_grid.py at 462c87a: the holes added one
window at a time in a Python loop), `legacy_holes` (`MultiDonut.holes` as a loop) and
`LegacyDensityView` (`DensityView` with its per-hole drawing loop and `ScatterPlotItem`s).

Benchmark helper only; nothing in the app imports it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robota_gui.learning.density import HOLE_TOLERANCE, hole_reach_sd, log_positive
from robota_gui.learning.multi_donut import Hole

if TYPE_CHECKING:
    from robota_gui.learning.multi_donut import MultiDonut, Stage


#: A hole whose window covers at least this fraction of a 2-D grid is "wide" (see _add_wide_holes).
_WIDE_HOLE_FRACTION = 0.25
#: Wide holes multiplied per matrix product: rank 2**3 = 8 keeps the product small enough that
#: BLAS runs it on one thread (threads only lose on a busy 2-core machine).
_GROUP_HOLES = 3


def _cell_centres(lo: float, hi: float, n: int) -> NDArray[np.float64]:
    edges = np.linspace(lo, hi, n + 1)
    return 0.5 * (edges[:-1] + edges[1:])


class LegacyDensityGrid:
    """Unnormalised log-density of a `MultiDonut` on cell centres of a rectangle.

    ``values[i, j]`` is the log-density at ``(x_centres[i], y_centres[j])``: axis 0 runs along
    x, as pyqtgraph's ``ImageItem`` expects (for matplotlib's ``imshow`` pass ``values.T`` with
    ``origin="lower"``). A 1-D learner gives a grid of shape ``(G,)``. Cells outside the
    learner's bounds are ``-inf``. For a learner with more than two parameters the grid is the
    slice through ``fixed`` (user units, one value per parameter, those on ``axes`` ignored;
    default: the centre of the box).

    The GUI calls ``update()`` after each ``md.tell(...)`` (or on its redraw timer; it costs
    nothing when the learner has not changed) and then redraws from ``values``. Holes are added
    cell-window by cell-window; the positive part (cheap: a few Gaussians) is re-evaluated when
    it changes; with forgetting on, every hole's height changes per trial, so ``update()`` then
    re-evaluates everything.
    """

    def __init__(
        self,
        md: MultiDonut,
        x_range: tuple[float, float],
        y_range: tuple[float, float] | None = None,
        shape: int | Sequence[int] = 256,
        axes: Sequence[int] = (0, 1),
        fixed: ArrayLike | None = None,
        *,
        frame: bool = False,
    ) -> None:
        # frame=True (the learner's own sampler, with track_wear): the density in the frame
        # that moves with the wear, without the tracker's factor and without the box (the
        # ranges are frame coordinates, the box moves through them).
        self._md = md
        self._frame = bool(frame)
        dim = md.dim
        n_axes = 1 if dim == 1 else 2
        if n_axes == 2 and y_range is None:
            raise ValueError("a 2-D (or higher) learner needs y_range as well as x_range")
        axes_t = tuple(int(a) for a in axes)[:n_axes] if dim > 1 else (0,)
        if len(set(axes_t)) != n_axes or any(not 0 <= a < dim for a in axes_t):
            raise ValueError(f"axes must name {n_axes} distinct parameters in 0..{dim - 1}")
        shape_t = (int(shape),) * n_axes if np.isscalar(shape) else tuple(int(s) for s in shape)
        if len(shape_t) != n_axes or min(shape_t) < 1:
            raise ValueError(f"shape must be {n_axes} positive cell counts, got {shape}")
        ranges = [x_range] if n_axes == 1 else [x_range, y_range]
        for r in ranges:
            if r is None or not (np.isfinite(r[0]) and np.isfinite(r[1]) and r[1] > r[0]):
                raise ValueError(f"a range must be finite with low < high, got {r}")
        lo, width = md.bounds_low, md.bounds_width
        if fixed is None:
            fixed_u = np.full(dim, 0.5)
        else:
            fixed_arr = np.broadcast_to(np.asarray(fixed, dtype=float), (dim,))
            fixed_u = (fixed_arr - lo) / width
        self._axes = axes_t
        self._shape = shape_t
        self._other = [j for j in range(dim) if j not in axes_t]
        self._fixed_u = fixed_u
        self.centres: list[NDArray[np.float64]] = [
            _cell_centres(float(r[0]), float(r[1]), n) for r, n in zip(ranges, shape_t, strict=True)
        ]
        self._centres_u = [
            (c - lo[a]) / width[a] for c, a in zip(self.centres, axes_t, strict=True)
        ]
        inside = [(cu >= 0.0) & (cu <= 1.0) for cu in self._centres_u]
        out_side = np.logical_not(inside[0])
        if n_axes == 2:
            out_side = np.logical_not(np.logical_and.outer(inside[0], inside[1]))
        if self._other and np.any((fixed_u[self._other] < 0) | (fixed_u[self._other] > 1)):
            out_side = np.ones(shape_t, bool)
        self._outside = np.zeros(shape_t, bool) if frame else out_side
        self._holes = np.zeros(shape_t)
        self._positive = np.zeros(shape_t)
        self._values = np.zeros(shape_t)
        self._n_holes_seen = 0
        self._hole_epoch_seen: tuple | None = None
        self._positive_version_seen: tuple | None = None
        self._tilt = np.zeros(shape_t)
        self._shift_version_seen = 0
        self.update()

    @property
    def x_centres(self) -> NDArray[np.float64]:
        return self.centres[0]

    @property
    def y_centres(self) -> NDArray[np.float64] | None:
        return self.centres[1] if len(self.centres) > 1 else None

    @property
    def values(self) -> NDArray[np.float64]:
        """Log-density per cell (read-only view; copy before modifying)."""
        view = self._values.view()
        view.flags.writeable = False
        return view

    @property
    def hole_log_factor(self) -> NDArray[np.float64]:
        """log Π_k (1 − h_k·e_k) per cell: the holes alone, without the positive part (0 where
        nothing is carved). Read-only view; kept current by ``update()``."""
        view = self._holes.view()
        view.flags.writeable = False
        return view

    def update(self) -> bool:
        """Bring the grid up to date with the learner; True if anything changed."""
        md = self._md
        changed = False
        # In the world, a move of the learner's frame (track_wear) moves every hole and the
        # positive part; in the frame itself it moves nothing.
        moved = () if self._frame else (md._shift_version,)
        if (md._hole_epoch, *moved) != self._hole_epoch_seen:
            self._holes[...] = 0.0
            self._n_holes_seen = 0
            self._hole_epoch_seen = (md._hole_epoch, *moved)
            changed = True
        n_holes = md.n_holes
        if n_holes > self._n_holes_seen:
            centres, sds, heights = md._hole_arrays(frame=self._frame)
            new = slice(self._n_holes_seen, n_holes)
            if n_holes - self._n_holes_seen == 1:
                self._add_hole(centres[new][0], sds[new][0], float(heights[new][0]))
            else:
                self._add_holes(centres[new], sds[new], heights[new])
            self._n_holes_seen = n_holes
            changed = True
        if (md._positive_version, *moved) != self._positive_version_seen:
            self._positive = self._evaluate_positive()
            self._positive_version_seen = (md._positive_version, *moved)
            changed = True
        if not self._frame and md._shift_version != self._shift_version_seen:
            tilt = md._tilt_log(self._cell_points_u())
            self._tilt = np.zeros(self._shape) if tilt is None else tilt.reshape(self._shape)
            self._shift_version_seen = md._shift_version
            changed = True
        if changed:
            np.add(self._positive, self._holes, out=self._values)
            self._values += self._tilt
            self._values[self._outside] = -np.inf
        return changed

    # recompute() left out: the benchmark never calls it.

    def _cell_points_u(self) -> NDArray[np.float64]:
        dim = self._md.dim
        if len(self._axes) == 1:
            pts = np.tile(self._fixed_u, (self._shape[0], 1))
            pts[:, self._axes[0]] = self._centres_u[0]
            return pts
        gx, gy = np.meshgrid(self._centres_u[0], self._centres_u[1], indexing="ij")
        pts = np.tile(self._fixed_u, (gx.size, 1)).reshape(gx.size, dim)
        pts[:, self._axes[0]] = gx.ravel()
        pts[:, self._axes[1]] = gy.ravel()
        return pts

    def _evaluate_positive(self) -> NDArray[np.float64]:
        pos = self._md._positive_unit(frame=self._frame)
        if pos is None:
            return np.zeros(self._shape)
        weights, means, chol = pos
        if len(self._axes) == 1:
            return log_positive(self._cell_points_u(), weights, means, chol)
        return self._positive_on_plane(weights, means, chol)

    def _positive_on_plane(
        self, weights: NDArray[np.float64], means: NDArray[np.float64], chol: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """log Σ_c w_c N(u | m_c, S) on the 2-D grid with one matrix product.

        With a shared precision P, ``log w_c − ½(u−m_c)ᵀP(u−m_c)`` is ``−½uᵀPu`` plus a term
        linear in u, and a linear term's exponential factorises into an x part times a y part,
        so the sum over components is (G×m)·(m×G). Each part is shifted by its maximum over
        components so nothing overflows; the few cells where the product then underflows are
        evaluated directly.
        """
        d = self._md.dim
        prec = np.linalg.inv(chol @ chol.T)
        log_norm = -0.5 * d * np.log(2.0 * np.pi) - float(np.sum(np.log(np.diag(chol))))
        ax, ay = self._axes
        f = self._fixed_u.copy()
        f[ax] = 0.0
        f[ay] = 0.0
        xs = self._centres_u[0]
        ys = self._centres_u[1]
        pf = prec @ f
        pm = means @ prec  # (m, d): row c is (P m_c)ᵀ
        gamma = np.log(weights / weights.sum()) - 0.5 * np.einsum("cj,cj->c", pm, means) + pm @ f
        a = np.multiply.outer(pm[:, ax], xs)  # (m, Gx)
        b = np.multiply.outer(pm[:, ay], ys) + gamma[:, None]  # (m, Gy)
        a_max = a.max(axis=0)
        b_max = b.max(axis=0)
        total = np.exp(a - a_max).T @ np.exp(b - b_max)
        # −½uᵀPu split into x-only, y-only and one cross term, plus the shifts.
        vx = a_max - 0.5 * (prec[ax, ax] * xs**2 + 2.0 * pf[ax] * xs)
        vy = b_max - 0.5 * (prec[ay, ay] * ys**2 + 2.0 * pf[ay] * ys)
        with np.errstate(divide="ignore"):
            out = np.log(total)
        out += np.multiply.outer(-prec[ax, ay] * xs, ys)
        out += vx[:, None]
        out += vy[None, :] + (log_norm - 0.5 * float(f @ pf))
        low = total < 1e-250
        if np.any(low):
            pts = self._cell_points_u().reshape(*self._shape, d)[low]
            out[low] = log_positive(pts, weights, means, chol)
        return out

    def _hole_window(
        self, centre: NDArray[np.float64], sd: NDArray[np.float64], height: float
    ) -> tuple[float, list[slice], list[NDArray[np.float64]]] | None:
        """The hole's effective height on this slice, its cell window and 1-D profiles."""
        # Parameters off the grid's axes scale the hole's height on this slice (separable).
        if self._other:
            z = (self._fixed_u[self._other] - centre[self._other]) / sd[self._other]
            height *= float(np.exp(-0.5 * np.dot(z, z)))
        if height < HOLE_TOLERANCE:
            return None
        reach = float(hole_reach_sd(np.array([height]))[0])
        factors = []
        windows = []
        for cu, a in zip(self._centres_u, self._axes, strict=True):
            lo_i = int(np.searchsorted(cu, centre[a] - reach * sd[a], side="left"))
            hi_i = int(np.searchsorted(cu, centre[a] + reach * sd[a], side="right"))
            if hi_i <= lo_i:
                return None
            z = (cu[lo_i:hi_i] - centre[a]) / sd[a]
            factors.append(np.exp(-0.5 * z * z))
            windows.append(slice(lo_i, hi_i))
        return height, windows, factors

    def _add_hole(
        self, centre: NDArray[np.float64], sd: NDArray[np.float64], height: float
    ) -> None:
        found = self._hole_window(centre, sd, height)
        if found is None:
            return
        h, windows, factors = found
        if len(factors) == 1:
            self._holes[windows[0]] += np.log1p(-h * factors[0])
        else:
            # The hole's kernel is separable: an outer product of two 1-D profiles.
            self._holes[windows[0], windows[1]] += np.log1p(
                np.multiply.outer(-h * factors[0], factors[1])
            )

    def _add_holes(self, centres: NDArray, sds: NDArray, heights: NDArray) -> None:
        """Many holes at once: profiles and windows computed for all holes together, then the
        factors multiplied in linear space (one multiply per cell and hole instead of a
        log1p), taking the log before the product could underflow."""
        h = np.asarray(heights, dtype=float).copy()
        if self._other:
            z = (self._fixed_u[self._other] - centres[:, self._other]) / sds[:, self._other]
            h *= np.exp(-0.5 * np.einsum("kj,kj->k", z, z))
        keep = h >= HOLE_TOLERANCE
        centres, sds, h = centres[keep], sds[keep], h[keep]
        if h.size == 0:
            return
        reach = hole_reach_sd(h)
        profiles, los, his = [], [], []
        for cu, a in zip(self._centres_u, self._axes, strict=True):
            z = (cu[None, :] - centres[:, a, None]) / sds[:, a, None]
            profiles.append(np.exp(-0.5 * z * z))
            los.append(np.searchsorted(cu, centres[:, a] - reach * sds[:, a], side="left"))
            his.append(np.searchsorted(cu, centres[:, a] + reach * sds[:, a], side="right"))
        one_d = len(profiles) == 1
        if not one_d:
            # Holes that cover most of the grid (far failures: deep and wide) go through the
            # grouped product below; the rest are added window by window.
            area = (his[0] - los[0]) * (his[1] - los[1])
            wide = area >= _WIDE_HOLE_FRACTION * self._shape[0] * self._shape[1]
            if np.count_nonzero(wide) >= _GROUP_HOLES:
                self._add_wide_holes(profiles[0][wide], profiles[1][wide], h[wide])
                keep = ~wide
                profiles = [profiles[0][keep], profiles[1][keep]]
                los = [los[0][keep], los[1][keep]]
                his = [his[0][keep], his[1][keep]]
                h = h[keep]
        product = np.ones(self._shape)
        log_floor = 0.0
        tmp = np.empty(self._shape)
        log1m_h = np.log1p(-h)
        for k in range(h.size):
            x0, x1 = los[0][k], his[0][k]
            if x1 <= x0:
                continue
            if one_d:
                product[x0:x1] *= 1.0 - h[k] * profiles[0][k, x0:x1]
            else:
                y0, y1 = los[1][k], his[1][k]
                if y1 <= y0:
                    continue
                block = tmp[: x1 - x0, : y1 - y0]
                np.multiply.outer(-h[k] * profiles[0][k, x0:x1], profiles[1][k, y0:y1], out=block)
                block += 1.0
                product[x0:x1, y0:y1] *= block
            # Each factor is at least 1 - h; flush to logs well before 1e-300.
            log_floor += log1m_h[k]
            if log_floor < -600.0:
                self._holes += np.log(product)
                product.fill(1.0)
                log_floor = 0.0
        self._holes += np.log(product)

    def _add_wide_holes(self, fx: NDArray, fy: NDArray, h: NDArray) -> None:
        """Holes covering the whole grid, `_GROUP_HOLES` at a time, with one matrix product each.

        A hole's factor 1 - h f(x) g(y) is a rank-2 matrix, so the product of m of them expands
        exactly into a rank-2^m one: A(x)ᵀ B(y) with A, B built by doubling (A <- [A, -h f A]).
        One small BLAS product then replaces m passes of elementwise work over the grid. Every
        factor lies in [1 - h, 1], so the expansion's value is at least Π(1 - h) and no
        cancellation below that can occur beyond float64 rounding.
        """
        gx, gy = self._shape
        product = np.ones(self._shape)
        log_floor = 0.0
        log1m_h = np.log1p(-h)
        for g0 in range(0, h.size, _GROUP_HOLES):
            idx = range(g0, min(g0 + _GROUP_HOLES, h.size))
            a = np.ones((1, gx))
            b = np.ones((1, gy))
            for k in idx:
                a = np.concatenate((a, -h[k] * fx[k] * a))
                b = np.concatenate((b, fy[k] * b))
            product *= a.T @ b
            log_floor += float(log1m_h[g0 : g0 + _GROUP_HOLES].sum())
            if log_floor < -600.0:
                self._holes += np.log(product)
                product.fill(1.0)
                log_floor = 0.0
        self._holes += np.log(product)


# ---------------------------------------------------------------------- the holes and the view


def legacy_holes(md: MultiDonut) -> tuple[Hole, ...]:
    """`MultiDonut.holes` at 462c87a: one `Hole` per hole, made in a Python loop."""
    c, s, h = md._hole_arrays()
    out = []
    for k in range(c.shape[0]):
        sd_user = s[k] * md._width
        out.append(
            Hole(
                centre=md._lo + c[k] * md._width,
                covariance=np.diag(sd_user**2),
                height=float(h[k]),
                trial_index=md._hole_trial[k],
                is_adaptation=md._hole_adapt[k],
            )
        )
    return tuple(out)


def legacy_frame(worker, md: MultiDonut, grid) -> None:
    """`DensityWorker._publish` at 462c87a (the holes as `legacy_holes`), on ``worker``."""
    from robota_gui.gui.density_worker import (
        HOLE_LEVELS,
        LINEAR_LEVELS,
        LOG_LEVELS,
        DensityFrame,
        relative_density,
    )

    n = md.n_trials
    values = np.array(grid.values)
    hole_factor = np.exp(grid.hole_log_factor)
    stage: Stage = md.stage
    frame = DensityFrame(
        serial=worker._serial + 1,
        scrub=None,
        n_trials=n,
        n_live_trials=worker.md.n_trials,
        values=values,
        x_centres=grid.x_centres.copy(),
        y_centres=None if grid.y_centres is None else grid.y_centres.copy(),
        holes=legacy_holes(md),  # type: ignore[arg-type]
        points=md.told_points if n else np.empty((0, md.dim)),
        outcomes=md.told_successes,
        stage=stage,
        relative_linear=(linear := relative_density(values, log_scale=False)),
        relative_log=(log := relative_density(values, log_scale=True)),
        rgba_linear=worker._colour(linear, LINEAR_LEVELS),
        rgba_log=worker._colour(log, LOG_LEVELS),
        wear_moved=md.wear_moved,
        wear_axis=md.options.drift_axis,
        hole_factor=hole_factor,
        rgba_holes=(
            worker._colour(hole_factor, HOLE_LEVELS, worker._hole_lut)
            if worker._hole_lut is not None and worker.is_hole_map_wanted
            else None
        ),
    )
    with worker._cond:
        worker._serial += 1
        worker._frame = frame


def legacy_view_class():
    """`DensityView` with its drawing at 462c87a: `show_state` and `_draw_holes` verbatim,
    with `ScatterPlotItem`s for the hole centres and the trials (made on first use: Qt)."""
    import math

    import pyqtgraph as pg
    from PySide6.QtCore import QRectF
    from PySide6.QtGui import QPainterPath

    from robota_gui.gui import density_view as dv
    from robota_gui.gui.density_view import (
        HOLE_LEVELS,
        LINEAR_LEVELS,
        LOG_LEVELS,
        MAX_HOLE_OUTLINES,
        N_DEPTH_CLASSES,
        DensityView,
        ViewTrials,
        relative_density,
    )

    _hole_factor = dv._hole_factor
    # The names the verbatim code's annotations use.
    DensityGrid = LegacyDensityGrid
    DensityFrame = object

    class LegacyDensityView(DensityView):
        def __init__(self, parent=None) -> None:
            super().__init__(parent)
            self.hole_centres = pg.ScatterPlotItem(size=6, pen=None, brush=self._depth_brushes[-1])
            self.successes = pg.ScatterPlotItem(
                size=9, symbol="o", pen=pg.mkPen(dv._SUCCESS, width=1.5), brush=pg.mkBrush(None)
            )
            self.failures = pg.ScatterPlotItem(
                size=7, symbol="x", pen=pg.mkPen(dv._FAILURE, width=1),
                brush=pg.mkBrush(dv._FAILURE),
            )  # fmt: skip
            # The old code swapped legends when the first hole for wear came; today's view
            # has one legend per dimension (issue 25), so the swap only shows that one.
            self._has_adaptation = False

        def _show_legend(self, dim: int, has_adaptation: bool = False) -> None:
            super()._show_legend(dim)

        def show_state(
            self,
            grid: DensityGrid | DensityFrame | None,
            holes: Sequence[Hole],
            trials: ViewTrials,
            next_point: Sequence[float] | None,
            last_point: Sequence[float] | None,
        ) -> None:
            """Redraw from a grid (or a `DensityFrame`: anything with ``values`` and
            ``x_centres``) and the learner's holes (user units)."""
            self.n_redraws += 1
            ax = self._axes
            if grid is not None:
                # A frame brings both scalings ready-made (computed off the GUI thread).
                rel = getattr(grid, "relative_log" if self.log_scale else "relative_linear", None)
                if rel is None:
                    rel = relative_density(np.asarray(grid.values), self.log_scale)
                self.shown_values = rel
                factor = _hole_factor(grid)
                if self._dim == 1:
                    floor = (LOG_LEVELS if self.log_scale else LINEAR_LEVELS)[0]
                    if self.curve.opts["fillLevel"] != floor:
                        self.curve.setFillLevel(floor)
                    self.curve.setData(grid.x_centres, rel)
                    if self.log_scale:
                        with np.errstate(divide="ignore"):
                            factor = np.clip(np.log10(factor), *LOG_LEVELS)
                    # The holes change with failures, not with every frame: a curve handed the same
                    # data is laid out again all the same.
                    last = self._hole_curve_data
                    if (
                        last is None
                        or last.shape != factor.shape
                        or not np.array_equal(last, factor)
                    ):
                        self._hole_curve_data = factor
                        self.hole_curve.setData(grid.x_centres, factor)
                elif self.is_hole_map:
                    self.shown_values = factor
                    rgba = getattr(grid, "rgba_holes", None)
                    if rgba is not None:
                        self.image.setLookupTable(None)
                        self.image.setImage(rgba, autoLevels=False, levels=None)
                    else:
                        self.image.setColorMap(self.hole_cmap)
                        self.image.setImage(factor, levels=HOLE_LEVELS, autoLevels=False)
                    self.image.setRect(self._rect)
                else:
                    rgba = getattr(grid, "rgba_log" if self.log_scale else "rgba_linear", None)
                    if rgba is not None:  # coloured off the GUI thread: a plain blit here
                        self.image.setLookupTable(None)
                        self.image.setImage(rgba, autoLevels=False, levels=None)
                    else:
                        levels = LOG_LEVELS if self.log_scale else LINEAR_LEVELS
                        self.image.setColorMap(self.cmap)
                        self.image.setImage(rel, levels=levels, autoLevels=False)
                    self.image.setRect(self._rect)
            # Only what changed is handed to pyqtgraph: each setData costs a re-layout.
            last_hole = holes[-1] if holes else None
            hole_key = (
                self._generation,
                len(holes),
                # The centre too: a wear tracker's frame moves every hole without adding one.
                None
                if last_hole is None
                else (last_hole.trial_index, last_hole.height, tuple(last_hole.centre)),
            )
            if hole_key != self._hole_key:
                self._hole_key = hole_key
                self._draw_holes(holes)
                has_adaptation = any(h.is_adaptation for h in holes)
                if has_adaptation != self._has_adaptation:
                    self._has_adaptation = has_adaptation
                    self._show_legend(self._dim, has_adaptation)
            pts = trials.points
            marker_key = (
                self._generation,
                pts.shape[0],
                None if next_point is None else tuple(next_point),
                None if last_point is None else tuple(last_point),
            )
            if marker_key == self._marker_key:
                return
            self._marker_key = marker_key
            ok = trials.outcomes.astype(bool)
            if self._dim == 1:
                y_mark = self._trial_row_y()
                self.successes.setData(pts[ok, 0], np.full(int(ok.sum()), y_mark))
                self.failures.setData(pts[~ok, 0], np.full(int((~ok).sum()), y_mark))
                for line, p in ((self.next_line, next_point), (self.last_line, last_point)):
                    line.setVisible(p is not None)
                    if p is not None:
                        line.setValue(float(p[0]))
            else:
                self.successes.setData(pts[ok, ax[0]], pts[ok, ax[1]])
                self.failures.setData(pts[~ok, ax[0]], pts[~ok, ax[1]])
                for marker, p in ((self.next_marker, next_point), (self.last_marker, last_point)):
                    marker.setVisible(p is not None)
                    if p is not None:
                        marker.setPos(float(p[ax[0]]), float(p[ax[1]]))

        def _axis_y(self) -> float:
            """1-D: the row under the curve where the holes sit (Fig 5)."""
            levels = LOG_LEVELS if self.log_scale else LINEAR_LEVELS
            return levels[0] - 0.08 * (levels[1] - levels[0])

        def _trial_row_y(self) -> float:
            """1-D: the row under the holes where the trials are marked."""
            levels = LOG_LEVELS if self.log_scale else LINEAR_LEVELS
            return levels[0] - 0.17 * (levels[1] - levels[0])

        def _draw_holes(self, holes: Sequence[Hole]) -> None:
            ax = self._axes
            paths = [QPainterPath() for _ in range(N_DEPTH_CLASSES)]
            adapt = QPainterPath()
            xs: list[float] = []
            ys: list[float] = []
            brushes: list = []
            y_axis = self._axis_y()
            first_outline = max(0, len(holes) - MAX_HOLE_OUTLINES)
            for i, h in enumerate(holes):
                cx = float(h.centre[ax[0]])
                sx = math.sqrt(float(h.covariance[ax[0], ax[0]]))
                k = min(int(h.height * N_DEPTH_CLASSES), N_DEPTH_CLASSES - 1)
                path = adapt if h.is_adaptation else paths[k]
                brushes.append(self._adapt_brush if h.is_adaptation else self._depth_brushes[k])
                if i < first_outline:
                    xs.append(cx)
                    ys.append(y_axis if self._dim == 1 else float(h.centre[ax[1]]))
                    continue
                if self._dim == 1:
                    # Fig 5: the hole on the axis, its width a bar of ±1 SD, its depth the bar
                    # height.
                    span = LOG_LEVELS[1] - LOG_LEVELS[0] if self.log_scale else 1
                    tick = 0.04 * h.height * span
                    path.moveTo(cx - sx, y_axis)
                    path.lineTo(cx + sx, y_axis)
                    path.moveTo(cx, y_axis - tick)
                    path.lineTo(cx, y_axis + tick)
                    xs.append(cx)
                    ys.append(y_axis)
                else:
                    cy = float(h.centre[ax[1]])
                    sy = math.sqrt(float(h.covariance[ax[1], ax[1]]))
                    path.addEllipse(QRectF(cx - sx, cy - sy, 2 * sx, 2 * sy))
                    xs.append(cx)
                    ys.append(cy)
            for item, path in zip(self.hole_items, paths, strict=True):
                item.setPath(path)
            self.adapt_item.setPath(adapt)
            self.hole_centres.setData(xs, ys, brush=brushes)

    return LegacyDensityView
