"""`MultiDonut`: the paper's stochastic search (sections II.D–II.G, Algorithm 1) as an ask/tell
learner. Its options (`MultiDonutOptions`, in `donut_options`) and value types (`Hole`,
`HoleTable`, `PositivePart`, `Stage`, `ToldTrial`, in `donut_values`) are re-exported here.

All internal work happens in standardised coordinates: each parameter mapped to [0, 1] by its
bounds (the paper also scaled ΔT to [0, 1]). See docs/learning.md for every constant.

Over 800 lines on purpose: Algorithm 1's ask and tell share the learner's state (samples,
holes, stage) at every step; its options and value types are modules of their own.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robota_gui.learning.density import (
    hole_coefficients,
    hole_factor,
    log_holes,
    log_positive,
    positive_sample,
)
from robota_gui.learning.density_grid import DensityGrid
from robota_gui.learning.donut_options import MultiDonutOptions
from robota_gui.learning.donut_values import Hole, HoleTable, PositivePart, Stage, ToldTrial
from robota_gui.learning.fitness_gaussian import FitnessGaussian
from robota_gui.learning.wear_hypotheses import WearHypotheses
from robota_gui.learning.wear_tracker import WearMixture, WearTracker

# Re-exported: the value types and options were defined here before the split (issue 27).
__all__ = [
    "Hole",
    "HoleTable",
    "MultiDonut",
    "MultiDonutOptions",
    "PositivePart",
    "Stage",
    "ToldTrial",
]


class _Rows:
    """Append-only (n, d) float array with amortised O(1) append."""

    def __init__(self, d: int) -> None:
        self._a = np.empty((16, d))
        self.n = 0

    def append(self, row: NDArray[np.float64]) -> None:
        if self.n == self._a.shape[0]:
            self._a = np.concatenate([self._a, np.empty_like(self._a)])
        self._a[self.n] = row
        self.n += 1

    @property
    def view(self) -> NDArray[np.float64]:
        return self._a[: self.n]


@dataclass
class _Told:
    u: _Rows
    x: _Rows
    success: list[bool] = field(default_factory=list)
    weight: list[float] = field(default_factory=list)  # fitness weight of successes
    shift: list[float] = field(default_factory=list)  # drift option: moved along drift_axis
    wearing: list[bool] = field(default_factory=list)  # told with wearing=True


class MultiDonut:
    """Ask/tell MultiDonut learner over a box of parameters (user units, order of ``bounds``).

    ``tell(x, success)`` records a trial (demonstrations are told before the first ask);
    ``ask()`` draws the next parameters from
    ``P(x) ∝ positive(x) · Π_k (1 − h_k exp(−½ (x−μ_k)ᵀ Σ_k⁻¹ (x−μ_k)))`` restricted to the box.
    Deterministic for a given seed and sequence of calls; no clock, no I/O.
    """

    def __init__(
        self,
        bounds: Sequence[tuple[float, float]],
        fitness: FitnessGaussian | None = None,
        seed: int | None = None,
        options: MultiDonutOptions | None = None,
    ) -> None:
        b = np.asarray(bounds, dtype=float)
        if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
            raise ValueError("bounds must be a sequence of (low, high) pairs, one per parameter")
        if not np.all(np.isfinite(b)) or np.any(b[:, 1] <= b[:, 0]):
            raise ValueError(f"every bound must be finite with low < high, got {b.tolist()}")
        if fitness is not None and fitness.dim != b.shape[0]:
            raise ValueError(
                f"the Fitness Gaussian is {fitness.dim}-D but bounds give {b.shape[0]} parameters"
            )
        self._bounds = b
        self._lo = b[:, 0].copy()
        self._width = b[:, 1] - b[:, 0]
        self._fitness = fitness
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self.options = options if options is not None else MultiDonutOptions()
        d = b.shape[0]
        if (self.options.drift_step or self.options.track_wear) and self.options.drift_axis >= d:
            raise ValueError(
                f"drift_axis {self.options.drift_axis} names no parameter of a {d}-D learner"
            )
        self._told = _Told(u=_Rows(d), x=_Rows(d))
        self._hole_c = _Rows(d)
        self._hole_sd = _Rows(d)
        self._hole_h0: list[float] = []
        self._hole_trial: list[int] = []
        self._hole_adapt: list[bool] = []
        self._success_idx: list[int] = []
        self._positive_version = 0
        self._hole_epoch = 0
        self._positive_cache: tuple | None = None
        self._positive_cache_version = -1
        self._fallback_grid = None
        self._fallback_cdf: NDArray[np.float64] | None = None
        self._acc_estimate = 1.0
        self._asks_since_probe = 0
        self._probe_stage = Stage.EMPTY
        self._coeff_cache: tuple | None = None
        #: Accepted / proposed in the last rejection attempt (NaN before the first ask; while
        #: collapsed onto the fallback it keeps the last probe's value).
        self.acceptance_rate = math.nan
        #: Which sampler produced the last ask: "uniform", "rejection", "grid", "resample" or
        #: "wear-plan" (`track_plan`).
        self.last_sampler = "none"
        self.n_asks = 0
        if fitness is not None:
            self._fg_mean_u = (fitness.mean - self._lo) / self._width
        # track_wear: the learner keeps every told trial in a frame that moves with the wear.
        # A trial's frame position is its position plus ``_off`` (minus where the tracker put
        # the region at that trial, fixed once told); the world is the frame plus ``_shift``
        # (where the region is now). A robot outcome moves ``_shift`` alone, so what is
        # cached in frame coordinates (positive part, hole coefficients, the sampler's grid)
        # stays valid; ``_shift_version`` tells world-coordinate grids to re-evaluate.
        self._tracker: WearTracker | WearMixture | None = None
        # track_every_axis: (parameter index, its tracker) for the other parameters.
        self._axis_trackers: list[tuple[int, WearMixture]] = []
        self._off = np.zeros(0)
        self._planner: WearHypotheses | None = None  # track_plan
        self._shift_version = 0
        self._frame_grid = None

    # ------------------------------------------------------------------ state, read-only
    @property
    def dim(self) -> int:
        return int(self._bounds.shape[0])

    @property
    def bounds(self) -> NDArray[np.float64]:
        return self._bounds.copy()

    @property
    def bounds_low(self) -> NDArray[np.float64]:
        return self._lo.copy()

    @property
    def bounds_width(self) -> NDArray[np.float64]:
        return self._width.copy()

    @property
    def fitness(self) -> FitnessGaussian | None:
        return self._fitness

    @property
    def seed(self) -> int | None:
        return self._seed

    @property
    def n_trials(self) -> int:
        return len(self._told.success)

    @property
    def n_successes(self) -> int:
        return len(self._success_idx)

    @property
    def n_holes(self) -> int:
        return len(self._hole_h0)

    @property
    def told_points(self) -> NDArray[np.float64]:
        """(n, d) every told trial, in order, user units."""
        return self._told.x.view.copy()

    @property
    def told_successes(self) -> NDArray[np.bool_]:
        """(n,) outcomes of the told trials, in order."""
        return np.array(self._told.success, dtype=bool)

    @property
    def history(self) -> tuple[ToldTrial, ...]:
        """Every told trial in order (replay any prefix with `at_trial`)."""
        xs = self._told.x.view
        return tuple(
            ToldTrial(index=i, x=xs[i].copy(), success=s) for i, s in enumerate(self._told.success)
        )

    @property
    def stage(self) -> Stage:
        if self.n_trials == 0:
            return Stage.EMPTY
        if self.n_successes == 0:
            return Stage.NO_SUCCESS
        if self.n_successes < self.options.n_successes_to_fit:
            return Stage.FEW_SUCCESSES
        return Stage.FITTED

    @property
    def holes(self) -> tuple[Hole, ...]:
        """Current holes in user units (heights include forgetting, if on)."""
        return tuple(self.hole_table)

    @property
    def hole_table(self) -> HoleTable:
        """The holes of `holes` as arrays (no loop over them: cheap for thousands)."""
        c, s, h = self._hole_arrays()
        return HoleTable(
            centres=self._lo + c * self._width,
            sds=s * self._width,
            heights=np.array(h, dtype=float),
            trial_indices=np.array(self._hole_trial, dtype=np.int64).reshape(-1),
            is_adaptation=np.array(self._hole_adapt, dtype=bool).reshape(-1),
        )

    @property
    def positive(self) -> PositivePart | None:
        """The positive part in user units; None while nothing is told (uniform)."""
        pos = self._positive_unit()
        if pos is None:
            return None
        w, m, chol = pos
        cov_u = chol @ chol.T
        scale = np.diag(self._width)
        return PositivePart(
            weights=w / w.sum(),
            means=self._lo + m * self._width,
            covariance=scale @ cov_u @ scale,
        )

    @property
    def wear_moved(self) -> float | None:
        """How far (user units, along ``drift_axis``) the wear tracker estimates the success
        region has moved since the first robot outcome; None while nothing is tracked."""
        tr = self._tracker
        if tr is None:
            return None
        ax = self.options.drift_axis
        return float((tr.centre - tr.centre_at(0)) * self._width[ax])

    def __repr__(self) -> str:
        return (
            f"MultiDonut(dim={self.dim}, stage={self.stage.value}, n_trials={self.n_trials}, "
            f"n_successes={self.n_successes}, n_holes={self.n_holes})"
        )

    # ------------------------------------------------------------------ ask / tell
    def tell(self, x: ArrayLike, success: bool, *, wearing: bool = False) -> None:
        """Record a trial at ``x`` (user units, shape (d,)) and its binary outcome.

        ``wearing``: the outcome came from the (wearing) robot just now, so the ``track_wear``
        option may learn from it how the success region moves; demonstrations, recorded
        trials and Fitness Gaussian judgements are told without it.
        """
        xa = np.asarray(x, dtype=float).reshape(-1)
        if xa.size != self.dim:
            raise ValueError(f"x must have {self.dim} values (one per bound), got {xa.size}")
        if not np.all(np.isfinite(xa)):
            raise ValueError(f"x must be finite, got {xa.tolist()}")
        if not isinstance(success, bool | np.bool_):
            raise ValueError(f"success must be True or False, got {success!r}")
        success = bool(success)
        u = (xa - self._lo) / self._width
        index = self.n_trials
        o = self.options
        retracted = False
        # track_wear: the Fitness Gaussian describes the fresh robot, so a robot trial is judged
        # where it lies relative to the region that has since moved (the model moved with it).
        x_fg = xa
        if wearing and self._tracker is not None:
            x_fg = xa.copy()
            x_fg[o.drift_axis] -= self.wear_moved or 0.0
        if success:
            f = 1.0
            if self._fitness is not None:
                f = float(self._fitness.fitness(x_fg)[0])
            self._told.weight.append(max(f, o.min_weight))
            self._success_idx.append(index)
            if o.success_fills_holes < 1.0:
                self._fill_holes(u)
        else:
            self._told.weight.append(0.0)
            retracted = self._add_hole(x_fg, u, index)
        self._told.u.append(u)
        self._told.x.append(xa)
        self._told.success.append(success)
        self._told.shift.append(0.0)
        self._told.wearing.append(bool(wearing))
        self._off = np.append(self._off, 0.0)
        if wearing and o.track_wear:
            self._track(float(u[o.drift_axis]), success)
            for j, tracker in self._axis_trackers:
                tracker.tell(float(u[j]), success)
        if wearing and o.track_plan:
            if self._planner is None:
                self._planner = self._new_planner()
            self._planner.tell(u, success)
            self._shift_version += 1  # the tilt (what the heatmap draws of it) changed
        # In the FITTED stage the positive part depends on the successes only (forgetting
        # scales all their weights alike), so a failure leaves it, and cached grids, alone.
        if (
            success
            or retracted
            or self.stage is not Stage.FITTED
            or o.success_half_life_trials is not None
        ):
            self._positive_version += 1
        if self.options.forget_half_life_trials is not None:
            self._hole_epoch += 1  # every height decays by one more trial

    def ask(self) -> NDArray[np.float64]:
        """Next parameters to try: ndarray (d,), inside the bounds."""
        self.n_asks += 1
        if self._planner is not None:  # track_plan, from the second robot trial on
            u = self._planner.best()
            self.last_sampler = "wear-plan"
        elif (pos := self._positive_unit(frame=True)) is None:
            u = self._rng.random(self.dim)
            self.acceptance_rate = 1.0
            self.last_sampler = "uniform"
        else:
            u = self._sample_unit(pos)
        x = self._lo + u * self._width
        # Rounding guard only (u is in [0, 1]): lo + u·width can exceed hi by one ulp.
        return np.minimum(np.maximum(x, self._bounds[:, 0]), self._bounds[:, 1])

    def log_density(self, points: ArrayLike) -> NDArray[np.float64]:
        """(n,) unnormalised log P(x) for (n, d) points in user units; −inf outside bounds.

        The constant differs from the user-unit density by the box's log volume (the work is
        done in standardised coordinates), which does not matter unnormalised.
        """
        x = np.asarray(points, dtype=float)
        if x.ndim == 1:
            x = x.reshape(-1, 1) if self.dim == 1 else x.reshape(1, -1)
        if x.ndim != 2 or x.shape[1] != self.dim:
            raise ValueError(f"points must have shape (n, {self.dim}), got {x.shape}")
        u = (x - self._lo) / self._width
        return self._log_density_unit(u)

    # ------------------------------------------------------------------ copies and replay
    def copy(self) -> MultiDonut:
        """Independent deep copy (state, random generator and caches)."""
        return copy.deepcopy(self)

    def at_trial(self, n: int) -> MultiDonut:
        """A fresh learner (same settings and seed) told only the first ``n`` trials.

        For a scrubber that redraws the distribution as it was after trial ``n``: the density
        depends only on what was told, so this is exact.
        """
        if not 0 <= n <= self.n_trials:
            raise ValueError(f"n must be between 0 and {self.n_trials}, got {n}")
        return MultiDonut.replay(
            self._told.x.view[:n],
            self._told.success[:n],
            wearing=self._told.wearing[:n],
            bounds=self._bounds,
            fitness=self._fitness,
            seed=self._seed,
            options=self.options,
        )

    @classmethod
    def replay(
        cls,
        points: ArrayLike,
        outcomes: Sequence[bool] | ArrayLike,
        bounds: Sequence[tuple[float, float]] | ArrayLike,
        fitness: FitnessGaussian | None = None,
        seed: int | None = None,
        options: MultiDonutOptions | None = None,
        wearing: Sequence[bool] | ArrayLike | None = None,
    ) -> MultiDonut:
        """A learner told ``points`` (n, d) with ``outcomes`` (n,) in order (and, per trial,
        ``wearing`` flags as `tell` takes them; default all False)."""
        md = cls(bounds=bounds, fitness=fitness, seed=seed, options=options)
        pts = np.asarray(points, dtype=float).reshape(-1, md.dim)
        outs = np.asarray(outcomes, dtype=bool).reshape(-1)
        if pts.shape[0] != outs.size:
            raise ValueError(f"{pts.shape[0]} points but {outs.size} outcomes")
        wear = np.zeros(outs.size, bool) if wearing is None else np.asarray(wearing, bool)
        if wear.shape != outs.shape:
            raise ValueError(f"{outs.size} outcomes but {wear.size} wearing flags")
        for p, s, w in zip(pts, outs, wear, strict=True):
            md.tell(p, bool(s), wearing=bool(w))
        return md

    # ------------------------------------------------------------------ internals
    def _add_hole(self, x: NDArray[np.float64], u: NDArray[np.float64], index: int) -> bool:
        """Adds the hole of a failure; True if it retracted earlier successes' weights."""
        o = self.options
        fg = self._fitness
        near_success = False
        retracted = False
        if self._success_idx:
            su = self._success_means()
            near = np.linalg.norm(su - u, axis=1) <= o.adaptation_hole_sd
            near_success = bool(near.any())
            if near_success and o.drift_step:
                for i in np.asarray(self._success_idx)[near]:
                    self._told.shift[i] += o.drift_step
                retracted = True  # the positive part moved
            if near_success and o.adaptation_retract < 1.0:
                for i in np.asarray(self._success_idx)[near]:
                    self._told.weight[i] = max(
                        self._told.weight[i] * o.adaptation_retract, o.min_weight * 1e-6
                    )
                retracted = True
        if (fg is not None and bool(fg.is_success(x)[0])) or near_success:
            h, s, adapt = o.adaptation_hole_height, o.adaptation_hole_sd, True
        elif fg is None:
            h, s, adapt = o.plain_hole_height, o.plain_hole_sd, False
        else:
            badness = 1.0 - float(fg.fitness(x)[0]) / fg.threshold
            h = o.hole_height_near + (o.hole_height_far - o.hole_height_near) * badness
            dist = float(np.linalg.norm((x - self._lo) / self._width - self._fg_mean_u))
            s = min(max(o.hole_sd_per_distance * dist, o.hole_sd_min), o.hole_sd_max)
            adapt = False
        self._hole_c.append(u)
        self._hole_sd.append(np.full(self.dim, s))
        self._hole_h0.append(h)
        self._hole_trial.append(index)
        self._hole_adapt.append(adapt)
        return retracted

    def _success_means(self, frame: bool = False) -> NDArray[np.float64]:
        """(n_successes, d) the successes as the positive part sees them (drift options), in
        the world (default) or in the frame that moves with the wear."""
        means = self._told.u.view[self._success_idx]
        if self.options.drift_step or self._tracker is not None:
            shift = (np.asarray(self._told.shift) + self._off)[self._success_idx]
            if not frame:
                shift = shift + self._shift
            means = means.copy()
            means[:, self.options.drift_axis] += shift
        return means

    @property
    def _tracked_axis(self) -> int | None:
        """The parameter the wear tracker moves the frame along; None while not tracking."""
        return None if self._tracker is None else self.options.drift_axis

    @property
    def _shift(self) -> float:
        """Where the moving frame is now (standardised): the tracker's centre; 0 untracked."""
        return 0.0 if self._tracker is None else self._tracker.centre

    def _to_frame(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """World points (n, d) in the frame that moves with the wear (a copy if it moved)."""
        if self._shift == 0.0:
            return u
        v = u.copy()
        v[:, self.options.drift_axis] -= self._shift
        return v

    def _to_world(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """Frame points (n, d) in the world (a copy if the frame moved)."""
        if self._shift == 0.0:
            return v
        u = v.copy()
        u[:, self.options.drift_axis] += self._shift
        return u

    def _track(self, u_axis: float, success: bool) -> None:
        """Feed a robot outcome to the wear tracker and move the frame (track_wear option)."""
        o = self.options
        if self._tracker is None:
            ax = o.drift_axis
            region = self._region(ax)
            common: dict[str, Any] = {"max_step": o.track_wear, "hit_rate": o.track_hit_rate,
                      "edge_sd": o.track_edge_sd}  # fmt: skip
            if o.track_unknown_direction:
                self._tracker = WearMixture(
                    *region, still_weight=o.track_unknown_direction, **common
                )
                if o.track_every_axis:
                    self._axis_trackers = [
                        (j, self._axis_mixture(j, region[2])) for j in range(self.dim) if j != ax
                    ]
            else:
                self._tracker = WearTracker(*region, still_prior=o.track_still_prior, **common)
        tr = self._tracker
        tr.tell(u_axis, success)
        # Where the region was at each told trial: tracked ones have their own estimate;
        # trials told before tracking began saw the region as the first tracked trial did.
        # Estimates are final once made, so only the first tracked trial re-frames old ones.
        if tr.n_told == 1:
            self._off = np.full(self.n_trials, -tr.centre_at(0))
            self._positive_version += 1
            self._hole_epoch += 1
            self._coeff_cache = None
        else:
            # Only this trial's own frame position is new: `tell` has already marked what it
            # changes, and every cache is rebuilt lazily, after this.
            self._off[-1] = -tr.centre_at(tr.n_told - 1)
        self._shift_version += 1

    def _region(self, j: int) -> tuple[float, float, float]:
        """(centre, its SD, half-width) of the success region along parameter ``j`` on the
        fresh robot, standardised: the Fitness Gaussian's mean, SD and success radius."""
        fg = self._fitness
        if fg is None:  # no model: the region is somewhere in the box, about a tenth of it wide
            return 0.5, 0.5, 0.1
        sd = float(fg.sd[j] / self._width[j])
        return float(self._fg_mean_u[j]), max(sd, 1e-3), max(fg.radius_sd * sd, 1e-3)

    def _axis_mixture(self, j: int, drift_half: float) -> WearMixture:
        """The `track_every_axis` tracker of parameter ``j``: the same moves as along the
        drift axis, measured in region widths (a joint's 1-degree window is not a 650 ms one)."""
        o = self.options
        centre, sd, half = self._region(j)
        step = min(abs(o.track_wear) * half / drift_half, 1.0)
        # Edges as soft relative to the region as along the drift axis.
        edge = o.track_edge_sd * half / drift_half
        return WearMixture(
            centre, sd, half, max_step=step, still_weight=o.track_unknown_direction,
            hit_rate=o.track_hit_rate, edge_sd=edge, cell=min(0.01, half / 4),
        )  # fmt: skip

    def _new_planner(self) -> WearHypotheses:
        """The `track_plan` posterior, over the region the Fitness Gaussian gives on every
        parameter; its edges as soft, relative to the region, as ``track_edge_sd`` along
        ``drift_axis``."""
        region = np.array([self._region(j) for j in range(self.dim)])  # (d, 3)
        centre, sd, half = region.T
        edge = self.options.track_edge_sd * half / half[self.options.drift_axis]
        return WearHypotheses(
            centre, sd, half, edge, seed=self._seed, main_axis=self.options.drift_axis
        )

    @property
    def planner(self) -> WearHypotheses | None:
        """The `track_plan` posterior once a robot outcome has been told, else None."""
        return self._planner

    def _fill_holes(self, u: NDArray[np.float64]) -> None:
        """Shrink the ordinary holes whose reach covers a new success (option)."""
        o = self.options
        if not self._hole_h0:
            return
        c, sd, _ = self._hole_arrays()
        z = np.sqrt(np.sum(((u - c) / sd) ** 2, axis=1))
        hit = (z <= o.success_fills_holes_sd) & ~np.asarray(self._hole_adapt, dtype=bool)
        if hit.any():
            for k in np.flatnonzero(hit):
                self._hole_h0[k] *= o.success_fills_holes
            self._hole_epoch += 1  # heights changed: grids re-evaluate every hole

    def _decay(self, trial_indices: NDArray[np.int64]) -> NDArray[np.float64]:
        hl = self.options.forget_half_life_trials
        if hl is None:
            return np.ones(trial_indices.shape)
        age = (self.n_trials - 1) - trial_indices
        # Floored so that very old successes keep a (negligible) weight instead of a 0 whose
        # log would be -inf, and all-forgotten weights still normalise.
        return np.maximum(np.exp2(-age / hl), 1e-280)

    def _tilt_log(self, u: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """(n,) log of the tracker's factor on the density at (n, d) world points; None if
        off: (predicted hit probability / its best in the box) ** track_sharpness. With
        `track_plan` the prediction is the planner's, along the lines through its next trial."""
        if self._planner is not None:
            return self.options.track_sharpness * self._planner.line_log_ratio(u)
        tilt = self._tilt_axis(u[:, self.options.drift_axis])
        for j, tracker in self._axis_trackers:
            more = self._tilt_axis(u[:, j], tracker)
            if tilt is not None and more is not None:
                tilt = tilt + more
        return tilt

    def _tilt_axis(
        self, x: NDArray[np.float64], tracker: WearTracker | WearMixture | None = None
    ) -> NDArray[np.float64] | None:
        tr = self._tracker if tracker is None else tracker
        k = self.options.track_sharpness
        if tr is None or k == 0.0:
            return None
        best = float(np.max(tr.hit_probability(np.linspace(0.0, 1.0, 201))))
        p = tr.hit_probability(x) / max(best, 1e-300)
        return k * np.log(np.clip(p, 1e-300, 1.0))

    def _hole_arrays(self, frame: bool = False) -> tuple[NDArray, NDArray, NDArray]:
        """(centres, sds, heights) of the holes, standardised, in the world or the frame."""
        h = np.asarray(self._hole_h0, dtype=float)
        if self.options.forget_half_life_trials is not None and h.size:
            h = h * self._decay(np.asarray(self._hole_trial))
        c = self._hole_c.view
        if self._tracker is not None and h.size:
            c = c.copy()
            moved = self._off[np.asarray(self._hole_trial)]
            c[:, self.options.drift_axis] += moved if frame else moved + self._shift
        return c, self._hole_sd.view, h

    def _positive_unit(self, frame: bool = False) -> tuple[NDArray, NDArray, NDArray] | None:
        """(weights, means, chol of the shared covariance) in standardised units, cached in
        the frame; in the world (default) the means are moved by the current shift."""
        if self._positive_cache_version != self._positive_version:
            self._positive_cache = self._build_positive()
            self._positive_cache_version = self._positive_version
        pos = self._positive_cache
        if frame or pos is None or self._shift == 0.0:
            return pos
        w, m, chol = pos
        m = m.copy()
        m[:, self.options.drift_axis] += self._shift
        return w, m, chol

    def _build_positive(self) -> tuple[NDArray, NDArray, NDArray] | None:
        o = self.options
        stage = self.stage
        d = self.dim
        if stage is Stage.EMPTY:
            return None
        u_all = self._told.u.view
        if self._tracker is not None:  # every trial where it sits in the moving frame
            u_all = u_all.copy()
            u_all[:, o.drift_axis] += self._off
        fg = self._fitness
        if (
            stage is Stage.NO_SUCCESS
            and o.fitness_prior_cov_scale
            and fg is not None
            and self._tracker is None
        ):
            # The Fitness Gaussian in standardised units: where a success is expected.
            cov = o.fitness_prior_cov_scale * fg.cov / np.outer(self._width, self._width)
            mean = self._fg_mean_u[None, :]
            return np.ones(1), mean, np.linalg.cholesky(_floor_sd(cov, o.min_sd))
        if stage is Stage.NO_SUCCESS:
            pts = u_all
            mean = pts.mean(axis=0, keepdims=True)
            cov = _cov(pts, None, d)
            cov = _floor_sd(cov, o.no_success_min_sd)
            return np.ones(1), mean, np.linalg.cholesky(cov)
        idx = np.asarray(self._success_idx)
        means = self._success_means(frame=True)
        weights = np.asarray(self._told.weight)[idx] * self._decay(idx)
        if o.success_half_life_trials is not None:
            age = (self.n_trials - 1) - idx
            weights = weights * np.maximum(np.exp2(-age / o.success_half_life_trials), 1e-280)
        if stage is Stage.FEW_SUCCESSES:
            cov = o.few_successes_cov_scale * _cov(u_all, None, d)
        else:
            cov = o.fitted_cov_scale * _cov(means, weights, d)
        cov = _floor_sd(cov, o.min_sd)
        return weights, means, np.linalg.cholesky(cov)

    def _log_density_unit(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        v = self._to_frame(u)
        pos = self._positive_unit(frame=True)
        out = np.zeros(u.shape[0]) if pos is None else log_positive(v, *pos)
        c, s, h = self._hole_arrays(frame=True)
        out += log_holes(v, c, s, h, self._coefficients())
        tilt = self._tilt_log(u)
        if tilt is not None:
            out += tilt
        inside = np.all((u >= 0.0) & (u <= 1.0), axis=1)
        out[~inside] = -np.inf
        return out

    def _sample_unit(self, pos: tuple[NDArray, NDArray, NDArray]) -> NDArray[np.float64]:
        o = self.options
        low_dim = self.dim <= 2
        collapsed = self._acc_estimate < (
            o.grid_below_acceptance if low_dim else 1.0 / o.rejection_max_proposals
        )
        budget = o.rejection_max_proposals
        if collapsed:
            # Holes only ever lower the acceptance, so re-probe now and then (and whenever
            # the positive part moved to a new stage) rather than on every ask.
            self._asks_since_probe += 1
            if self._asks_since_probe < o.probe_every_asks and self.stage is self._probe_stage:
                budget = 0
            else:
                budget = o.collapsed_probe_proposals
        proposed = 0
        accepted = 0
        first: NDArray[np.float64] | None = None
        if budget:
            self._asks_since_probe = 0
            self._probe_stage = self.stage
            _, _, h = self._hole_arrays(frame=True)
            coeffs = self._coefficients()
            # One batch of about 1/acceptance usually suffices; grow if it does not.
            batch = int(min(max(16, math.ceil(1.0 / max(self._acc_estimate, 1e-9))), 1024))
            while proposed < budget and first is None:
                n = min(batch, budget - proposed)
                # Proposed in the moving frame (where the positive part and holes are
                # cached), kept if inside the box in the world.
                cand_v = positive_sample(self._rng, n, *pos)
                proposed += n
                cand = self._to_world(cand_v)
                inside = np.all((cand >= 0.0) & (cand <= 1.0), axis=1)
                cand, cand_v = cand[inside], cand_v[inside]
                if cand.shape[0]:
                    factor = hole_factor(cand_v, h, coeffs)
                    tilt = self._tilt_log(cand)
                    if tilt is not None:
                        factor = factor * np.exp(tilt)
                    ok = self._rng.random(cand.shape[0]) < factor
                    n_ok = int(ok.sum())
                    if n_ok:
                        accepted += n_ok
                        first = cand[int(np.argmax(ok))]
                batch = min(batch * 4, 1024)
            rate = accepted / proposed
            self.acceptance_rate = rate
            # Smoothed estimate used only to size batches and to notice a collapse.
            self._acc_estimate = 0.5 * self._acc_estimate + 0.5 * rate
        if first is not None:
            self.last_sampler = "rejection"
            return first
        if low_dim:
            self.last_sampler = "grid"
            return self._sample_grid()
        self.last_sampler = "resample"
        return self._sample_resample(pos)

    def _coefficients(self) -> tuple:
        """Hole coefficients in frame coordinates (cached: they move only when re-framed)."""
        if self._coeff_cache is None or self._coeff_cache[0] != self.n_holes:
            c, s, _ = self._hole_arrays(frame=True)
            self._coeff_cache = (self.n_holes, hole_coefficients(c, s))
        return self._coeff_cache[1]

    def _sample_grid(self) -> NDArray[np.float64]:
        """Exact-to-the-cell inverse-CDF sampling on a fine grid over the whole box."""
        o = self.options
        if self._tracker is not None:
            return self._sample_frame_grid()
        if self._fallback_grid is None:
            shape = o.fallback_cells_1d if self.dim == 1 else o.fallback_cells_2d
            self._fallback_grid = DensityGrid(
                self,
                *[(float(lo), float(lo + w)) for lo, w in zip(self._lo, self._width, strict=True)],
                shape=shape,
            )
        grid = self._fallback_grid
        if grid.update() or self._fallback_cdf is None:
            v = grid.values.ravel()
            p = np.exp(v - np.max(v))
            self._fallback_cdf = np.cumsum(p)
        cdf = self._fallback_cdf
        i = int(np.searchsorted(cdf, self._rng.random() * cdf[-1], side="right"))
        i = min(i, cdf.size - 1)
        shape = grid.values.shape
        idx = np.unravel_index(i, shape)
        # Uniform within the chosen cell: cells tile the box, so the draw stays inside it.
        offset = self._rng.random(self.dim)
        return np.array([(idx[j] + offset[j]) / shape[j] for j in range(self.dim)])

    def _sample_frame_grid(self) -> NDArray[np.float64]:
        """`_sample_grid` for a learner that tracks wear: the grid lies in the moving frame and
        reaches 1.5 ranges beyond the box along the drift axis, so a move of the frame only
        changes which of its cells are inside the box (and the tracker's factor on them),
        and the grid itself is updated as cheaply as without tracking."""
        o = self.options
        ax = o.drift_axis
        n = o.fallback_cells_1d if self.dim == 1 else o.fallback_cells_2d
        margin = 1.5
        if self._frame_grid is None:
            ranges, shape = [], []
            for j, (lo, w) in enumerate(zip(self._lo, self._width, strict=True)):
                if j == ax:
                    ranges.append((float(lo - margin * w), float(lo + (1 + margin) * w)))
                    shape.append(round(n * (1 + 2 * margin)))
                else:
                    ranges.append((float(lo), float(lo + w)))
                    shape.append(n)
            self._frame_grid = DensityGrid(self, *ranges, shape=shape, frame=True)
        grid = self._frame_grid
        grid.update()
        values = grid.values
        n_ax = values.shape[ax]
        cell = (1.0 + 2 * margin) / n_ax  # standardised width of a cell along the axis
        edges = -margin + cell * np.arange(n_ax)  # frame coordinate of each cell's low edge
        world_mid = edges + 0.5 * cell + self._shift
        inside = np.flatnonzero((world_mid >= 0.0) & (world_mid <= 1.0))
        sub = np.take(values, inside, axis=ax)
        tilt = self._tilt_axis(world_mid[inside])
        if tilt is not None:
            sub = sub + (tilt if self.dim == 1 else np.expand_dims(tilt, 1 - ax))
        for j, tracker in self._axis_trackers:  # 2-D: the other axis, on its cells' middles
            more = self._tilt_axis((np.arange(sub.shape[j]) + 0.5) / sub.shape[j], tracker)
            if more is not None:
                sub = sub + np.expand_dims(more, ax)
        p = np.exp(sub - np.max(sub)).ravel()
        cdf = np.cumsum(p)
        i = min(int(np.searchsorted(cdf, self._rng.random() * cdf[-1], side="right")), p.size - 1)
        idx = np.unravel_index(i, sub.shape)
        other = [j for j in range(self.dim) if j != ax]
        for _ in range(16):  # a cell at the box's edge lies partly outside: draw again there
            offset = self._rng.random(self.dim)
            u = np.empty(self.dim)
            u[ax] = edges[inside[idx[ax]]] + offset[ax] * cell + self._shift
            for j in other:
                u[j] = (idx[j] + offset[j]) / sub.shape[j]
            if 0.0 <= u[ax] <= 1.0:
                return u
        return np.clip(u, 0.0, 1.0)

    def _sample_resample(self, pos: tuple[NDArray, NDArray, NDArray]) -> NDArray[np.float64]:
        """Importance resampling (3-D and up): approximate, error shrinking like 1/draws.

        Proposal: half the positive mixture, half uniform on the box (a defensive mixture, so
        regions the holes push mass into are still proposed); weights target/proposal in logs.
        """
        n = self.options.resample_draws
        n_pos = int(self._rng.binomial(n, 0.5))
        # ``pos`` is in the moving frame; the uniform half and the box are in the world.
        draws = np.concatenate(
            [
                self._to_world(positive_sample(self._rng, n_pos, *pos)),
                self._rng.random((n - n_pos, self.dim)),
            ]
        )
        draws = draws[np.all((draws >= 0.0) & (draws <= 1.0), axis=1)]
        v = self._to_frame(draws)
        log_pos = log_positive(v, *pos)
        log_q = np.logaddexp(log_pos, 0.0) + np.log(0.5)
        c, s, h = self._hole_arrays(frame=True)
        coeffs = self._coefficients()
        log_ratio = log_pos - log_q
        # The linear-space hole product is cheaper than the log1p sum; only if it underflows
        # for every draw are the logs needed to rank them.
        tilt = self._tilt_log(draws)
        if tilt is not None:
            log_ratio = log_ratio + tilt
        w = np.exp(log_ratio - np.max(log_ratio)) * hole_factor(v, h, coeffs)
        if not np.any(w > 0.0):
            log_w = log_ratio + log_holes(v, c, s, h, coeffs)
            w = np.exp(log_w - np.max(log_w))
        i = int(self._rng.choice(draws.shape[0], p=w / w.sum()))
        return draws[i]


def _cov(pts: NDArray[np.float64], weights: NDArray[np.float64] | None, d: int) -> NDArray:
    if pts.shape[0] < 2:
        return np.zeros((d, d))
    if weights is None:
        return np.atleast_2d(np.cov(pts, rowvar=False))
    w = weights / weights.sum()
    mean = w @ pts
    diff = pts - mean
    return np.atleast_2d((diff * w[:, None]).T @ diff)


def _floor_sd(cov: NDArray[np.float64], min_sd: float) -> NDArray[np.float64]:
    """Raise every per-axis SD to at least ``min_sd`` (keeps correlations of wide axes)."""
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    cov = cov + np.diag(np.maximum(sd, min_sd) ** 2 - sd**2)
    # A tiny ridge keeps Cholesky working when points are collinear.
    return cov + np.eye(cov.shape[0]) * (min_sd**2) * 1e-6
