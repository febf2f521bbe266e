"""`DensityGrid`: the MultiDonut log-density on a regular 1-D or 2-D grid, kept up to date
incrementally (a new hole only touches the cells within its reach), for heatmaps and sampling.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robota_gui.learning.density import HOLE_TOLERANCE, hole_reach_sd, log_positive
from robota_gui.learning.grid_source import GridSource

#: A hole whose window covers at least this fraction of a 2-D grid is "wide" (see _add_wide_holes).
_WIDE_HOLE_FRACTION = 0.25
#: Wide holes multiplied per matrix product: rank 2**3 = 8 keeps the product small enough that
#: BLAS runs it on one thread (threads only lose on a busy 2-core machine).
_GROUP_HOLES = 3
#: Groups of wide holes whose matrices are built together (the product is per group).
_WIDE_CHUNK_GROUPS = 16
#: Narrow holes are gathered by the tile (cells per side) where their window starts, and by
#: window widths within a ratio of 1.25 (the union of a gathering's windows, where it is
#: evaluated, is then 1.17 times their area on a learner's run, against 1.28 for a ratio of 2).
_TILE = 8
_LOG_WIDTH_RATIO = float(np.log(1.25))
#: Cells × holes evaluated in one array (2 MB of float64): cache-sized blocks.
_CHUNK_ELEMENTS = 1 << 17


def _cell_centres(lo: float, hi: float, n: int) -> NDArray[np.float64]:
    edges = np.linspace(lo, hi, n + 1)
    return 0.5 * (edges[:-1] + edges[1:])


class DensityGrid:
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
        md: GridSource,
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
        self._ranges = [(float(r[0]), float(r[1])) for r in ranges if r is not None]
        self._fixed = None if fixed is None else lo + fixed_u * width
        self.centres: list[NDArray[np.float64]] = [
            _cell_centres(float(r[0]), float(r[1]), n) for r, n in zip(ranges, shape_t, strict=True)
        ]
        self._centres_u = [
            (c - lo[a]) / width[a] for c, a in zip(self.centres, axes_t, strict=True)
        ]
        self._outside = np.zeros(shape_t, bool) if frame else self._outside_box()
        # A world grid of a learner that tracks wear along one of its axes reads its holes and
        # positive part off a grid in the moving frame (see `_update_tracked`).
        self._tracked: DensityGrid | None = None
        self._tracked_first = 0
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

    def _outside_box(self) -> NDArray[np.bool_]:
        """Cells whose centre lies outside the learner's box (all, if a fixed one does)."""
        inside = [(cu >= 0.0) & (cu <= 1.0) for cu in self._centres_u]
        out_side = np.logical_not(inside[0])
        if len(inside) == 2:
            out_side = np.logical_not(np.logical_and.outer(inside[0], inside[1]))
        other = self._fixed_u[self._other]
        if self._other and np.any((other < 0) | (other > 1)):
            out_side = np.ones(self._shape, bool)
        return out_side

    def update(self) -> bool:
        """Bring the grid up to date with the learner; True if anything changed."""
        md = self._md
        if not self._frame and md._tracked_axis is not None and md._tracked_axis in self._axes:
            return self._update_tracked()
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

    def recompute(self) -> None:
        """Evaluate everything from scratch (what `update` does after a forgetting step)."""
        self._hole_epoch_seen = None
        self._positive_version_seen = None
        self._shift_version_seen = -1
        self._tracked = None
        self.update()

    def _update_tracked(self) -> bool:
        """`update` for a learner that tracks wear (``track_wear``), in the world.

        Every robot outcome moves the learner's frame, and every hole and the positive part
        with it, by the same amount along the drift axis: evaluated in the world, all of them
        had to be evaluated again per trial. Here the cells along that axis move with the
        frame instead, on a lattice fixed in the frame: the grid shows the cells of that
        lattice nearest to its nominal ones (less than half a cell from them, so
        ``x_centres`` moves by that much, and a new grid of the same state has the same
        cells). Their holes and positive part are read off a grid in the frame, which only
        adds new holes (and is made anew when the frame has moved by a quarter of the range); only
        the tracker's factor and the box are evaluated in the world per trial.
        """
        md = self._md
        axis = md._tracked_axis
        assert axis is not None  # update() comes here only for a tracking learner
        p = self._axes.index(axis)
        n = self._shape[p]
        r0, r1 = self._ranges[p]
        cell = (r1 - r0) / n
        width = float(md.bounds_width[axis])
        shift = md._shift * width  # world minus frame, user units
        first = int(np.round(-shift / cell))  # the lattice cell shown first
        inner = self._tracked
        covered = inner is not None and (
            self._tracked_first <= first and first + n <= self._tracked_first + inner._shape[p]
        )
        if inner is None or not covered:
            margin = max(n // 4, 1)  # a rebuild (1.5 grids) every quarter range moved
            ranges = list(self._ranges)
            ranges[p] = (r0 + (first - margin) * cell, r0 + (first + n + margin) * cell)
            shape = list(self._shape)
            shape[p] = n + 2 * margin
            inner = DensityGrid(
                md, ranges[0], ranges[1] if len(ranges) > 1 else None, shape=shape,
                axes=self._axes, fixed=self._fixed, frame=True,
            )  # fmt: skip
            self._tracked, self._tracked_first = inner, first - margin
            changed = True
        else:
            changed = inner.update()
        moved = (md._shift_version, first) != self._hole_epoch_seen
        if not (changed or moved):
            return False
        self._hole_epoch_seen = (md._shift_version, first)
        at = [slice(None)] * len(self._shape)
        at[p] = slice(first - self._tracked_first, first - self._tracked_first + n)
        self._holes = inner._holes[tuple(at)].copy()
        self._positive = inner._positive[tuple(at)].copy()
        self.centres[p] = inner.centres[p][at[p]] + shift
        a = self._axes[p]
        self._centres_u[p] = (self.centres[p] - md.bounds_low[a]) / md.bounds_width[a]
        self._outside = self._outside_box()
        tilt = md._tilt_log(self._cell_points_u())
        self._tilt = np.zeros(self._shape) if tilt is None else tilt.reshape(self._shape)
        self._shift_version_seen = md._shift_version
        np.add(self._positive, self._holes, out=self._values)
        self._values += self._tilt
        self._values[self._outside] = -np.inf
        return True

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
        """Many holes at once (a new grid, or a re-evaluation), with no loop over them.

        Holes that cover most of the grid go through grouped matrix products
        (`_add_wide_holes`). The others are gathered by where their cell windows start
        (`_TILE` cells) and by window size; each gathering is evaluated on the union of its
        windows in one array, its factors multiplied in linear space (a multiply per cell and
        hole instead of a log1p) and the product's log added to the grid. Every hole is cut
        off at its own window, as `_add_hole` cuts it: a grid built at once equals one built
        hole by hole, up to rounding.
        """
        h = np.asarray(heights, dtype=float).copy()
        if self._other:
            z = (self._fixed_u[self._other] - centres[:, self._other]) / sds[:, self._other]
            h *= np.exp(-0.5 * np.einsum("kj,kj->k", z, z))
        keep = h >= HOLE_TOLERANCE
        centres, sds, h = centres[keep], sds[keep], h[keep]
        if h.size == 0:
            return
        reach = hole_reach_sd(h)
        los, his = [], []
        for cu, a in zip(self._centres_u, self._axes, strict=True):
            los.append(np.searchsorted(cu, centres[:, a] - reach * sds[:, a], side="left"))
            his.append(np.searchsorted(cu, centres[:, a] + reach * sds[:, a], side="right"))
        lengths = [hi - lo for lo, hi in zip(los, his, strict=True)]
        seen = np.logical_and.reduce([n > 0 for n in lengths])
        area = np.prod(lengths, axis=0)
        wide = seen & (area >= _WIDE_HOLE_FRACTION * np.prod(self._shape))
        if len(self._axes) == 2 and wide.any():
            self._add_wide_holes(
                centres[wide], sds[wide], h[wide], [lo[wide] for lo in los],
                [hi[wide] for hi in his],
            )  # fmt: skip
            seen &= ~wide
        if seen.any():
            self._add_narrow_holes(
                centres[seen], sds[seen], h[seen], [lo[seen] for lo in los],
                [hi[seen] for hi in his],
            )  # fmt: skip

    def _profiles(
        self, axis: int, centres: NDArray, sds: NDArray, lo: int, hi: int, own: tuple
    ) -> NDArray[np.float64]:
        """(k, hi - lo) Gaussian profiles exp(-z²/2) of k holes on cells lo..hi of an axis,
        0 outside each hole's own window ``own`` = (first cells, ends)."""
        a = self._axes[axis]
        cu = self._centres_u[axis][lo:hi]
        z = (cu[None, :] - centres[:, a, None]) / sds[:, a, None]
        z *= z
        z *= -0.5
        np.exp(z, out=z)
        cells = np.arange(lo, hi)[None, :]
        inside = cells >= own[0][:, None]
        inside &= cells < own[1][:, None]
        z *= inside
        return z

    def _add_narrow_holes(
        self, centres: NDArray, sds: NDArray, h: NDArray, los: list, his: list
    ) -> None:
        two_d = len(self._axes) == 2
        # Gatherings: window size class per axis (widths within `_LOG_WIDTH_RATIO`), then
        # the tile of the window's first cell.
        key = np.zeros(h.size, np.int64)
        for lo, hi, n in zip(los, his, self._shape, strict=True):
            width_class = np.floor(np.log(hi - lo) / _LOG_WIDTH_RATIO).astype(np.int64)
            key = (key * 64 + width_class) * (n // _TILE + 1) + lo // _TILE
        order = np.argsort(key, kind="stable")
        key = key[order]
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        ends = np.r_[starts[1:], key.size]
        # Chunks small enough for the cache and for the product (every factor is at least
        # 1 - h: the product of a chunk stays above 1e-280).
        log1m_h = np.log1p(-h[order])
        holes = self._holes if two_d else self._holes[:, None]
        buffer = np.empty(_CHUNK_ELEMENTS)  # reused: fresh large arrays cost page faults
        for g0, g1 in zip(starts, ends, strict=True):
            idx = order[g0:g1]
            x0, x1 = int(los[0][idx].min()), int(his[0][idx].max())
            y0, y1 = (int(los[1][idx].min()), int(his[1][idx].max())) if two_d else (0, 1)
            cells = (x1 - x0) * (y1 - y0)
            # The gathering's profiles at once; its cell × hole blocks chunk by chunk.
            fx = self._profiles(0, centres[idx], sds[idx], x0, x1, (los[0][idx], his[0][idx]))
            fx *= -h[idx, None]
            if two_d:
                fy = self._profiles(1, centres[idx], sds[idx], y0, y1, (los[1][idx], his[1][idx]))
            for a, b in _chunks(log1m_h[g0:g1], max(1, _CHUNK_ELEMENTS // cells)):
                block = buffer[: (b - a) * cells].reshape(b - a, x1 - x0, y1 - y0)
                if two_d:
                    np.multiply(fx[a:b, :, None], fy[a:b, None, :], out=block)
                else:
                    block[...] = fx[a:b, :, None]
                block += 1.0
                product = _product_of_slabs(block)
                holes[x0:x1, y0:y1] += np.log(product, out=product)

    def _add_wide_holes(
        self, centres: NDArray, sds: NDArray, h: NDArray, los: list, his: list
    ) -> None:
        """Holes covering most of the grid, `_GROUP_HOLES` at a time, with one matrix product
        per group.

        A hole's factor 1 - h f(x) g(y) is a rank-2 matrix, so the product of m of them expands
        exactly into a rank-2^m one: A(x)ᵀ B(y) with A, B built by doubling (A <- [A, -h f A]),
        here for a whole chunk of groups at once. One small BLAS product per group then
        replaces m passes of elementwise work over the grid, and the groups' products are
        multiplied into one grid kept in the cache. Every factor lies in [1 - h, 1], so the
        expansion's value is at least Π(1 - h) and no cancellation below that can occur
        beyond float64 rounding.
        """
        gx, gy = self._shape
        m = _GROUP_HOLES
        step = m * _WIDE_CHUNK_GROUPS
        product = np.ones(self._shape)
        factor = np.empty(self._shape)
        log_floor = 0.0
        for k0 in range(0, h.size, step):
            k1 = min(k0 + step, h.size)
            n_groups = -(-(k1 - k0) // m)
            sel = slice(k0, k1)
            # Rows past the last hole stay 0: holes of height 0, factors of exactly 1.
            fx = np.zeros((n_groups * m, gx))
            fy = np.zeros((n_groups * m, gy))
            fx[: k1 - k0] = self._profiles(
                0, centres[sel], sds[sel], 0, gx, (los[0][sel], his[0][sel])
            )
            fy[: k1 - k0] = self._profiles(
                1, centres[sel], sds[sel], 0, gy, (los[1][sel], his[1][sel])
            )
            fx[: k1 - k0] *= -h[sel, None]
            gfx = fx.reshape(n_groups, m, gx)  # by group
            gfy = fy.reshape(n_groups, m, gy)
            a = np.ones((n_groups, 1, gx))
            b = np.ones((n_groups, 1, gy))
            for j in range(m):
                a = np.concatenate((a, gfx[:, j, None, :] * a), axis=1)
                b = np.concatenate((b, gfy[:, j, None, :] * b), axis=1)
            # (groups, Gx, 2^m), rows contiguous: what numpy's matmul hands to BLAS.
            a_t = np.ascontiguousarray(a.transpose(0, 2, 1))
            for g in range(n_groups):
                np.matmul(a_t[g], b[g], out=factor)
                product *= factor
            # Each group's product is at least Π(1 - h) >= 0.05**3 = 1.25e-4.
            log_floor += float(np.log1p(-h[sel]).sum())
            if log_floor < -600.0:
                self._holes += np.log(product)
                product.fill(1.0)
                log_floor = 0.0
        self._holes += np.log(product)


def _chunks(log1m_h: NDArray[np.float64], step: int) -> list[tuple[int, int]]:
    """(start, end) runs of at most ``step`` holes whose factors' product stays above
    e^-640 (every factor is at least 1 - h, of log ``log1m_h``): clear of underflow."""
    out = []
    depth = np.cumsum(log1m_h)
    a, n = 0, log1m_h.size
    while a < n:
        base = depth[a - 1] if a else 0.0
        deep = int(np.searchsorted(-(depth[a : a + step] - base), 640.0, side="right"))
        b = a + max(1, deep)
        out.append((a, b))
        a = b
    return out


def _product_of_slabs(block: NDArray[np.float64]) -> NDArray[np.float64]:
    """The product over axis 0 of a (n, ...) array, in place (``block`` is overwritten; the
    result is a view of ``block[0]``): halves multiplied pairwise, so every pass is one
    contiguous multiply (twice as fast as ``np.prod(axis=0)``) and there are log2(n) of them."""
    n = block.shape[0]
    while n > 1:
        half = n // 2
        np.multiply(block[:half], block[n - half : n], out=block[:half])
        n -= half
    return block[0]
