"""The learner's value types: `Stage` (which branch of Algorithm 1 builds the positive part),
`Hole` and `HoleTable` (the holes, one by one or as arrays), `ToldTrial` and `PositivePart`.

Split out of `multi_donut` (issue 27: one job per module); `multi_donut` re-exports them.
"""

from __future__ import annotations

import enum
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np
from numpy.typing import NDArray


class Stage(enum.StrEnum):
    """Which branch of Algorithm 1 builds the positive part."""

    EMPTY = "empty"  # nothing told yet: uniform over the bounds (the paper starts from data)
    NO_SUCCESS = "no_success"  # Gaussian over the failed trials
    FEW_SUCCESSES = "few_successes"  # mixture at the successes, Σ0 ∝ Σ_all
    FITTED = "fitted"  # mixture fitted to the successes (their own spread)


@dataclass(frozen=True)
class Hole:
    """One factor ``1 − height·exp(−½ (x−centre)ᵀ covariance⁻¹ (x−centre))``, user units."""

    centre: NDArray[np.float64]
    covariance: NDArray[np.float64]
    height: float
    trial_index: int
    is_adaptation: bool  # a failure where success was expected: the small hole of section IV


class HoleTable(Sequence[Hole]):
    """Every hole as arrays, one row each, in user units: what `MultiDonut.holes` gives as
    `Hole` objects, made in a few numpy operations however many holes there are (a view
    drawing thousands of holes, or a frame handed to another thread, needs no loop over
    them). Indexing gives the same `Hole` objects as `holes`; read-only arrays.
    """

    __slots__ = ("centres", "heights", "is_adaptation", "sds", "trial_indices")

    def __init__(
        self,
        centres: NDArray[np.float64],
        sds: NDArray[np.float64],
        heights: NDArray[np.float64],
        trial_indices: NDArray[np.int64],
        is_adaptation: NDArray[np.bool_],
    ) -> None:
        self.centres = centres  # (K, d)
        self.sds = sds  # (K, d): the covariance is diag(sds**2)
        self.heights = heights  # (K,)
        self.trial_indices = trial_indices  # (K,)
        self.is_adaptation = is_adaptation  # (K,)
        for a in (centres, sds, heights, trial_indices, is_adaptation):
            a.flags.writeable = False

    @classmethod
    def from_holes(cls, holes: Sequence[Hole], dim: int) -> HoleTable:
        """The table of any sequence of `Hole` objects (a table is returned as it is)."""
        if isinstance(holes, HoleTable):
            return holes
        k = len(holes)
        if k == 0:
            return cls(
                np.empty((0, dim)), np.empty((0, dim)), np.empty(0), np.empty(0, np.int64),
                np.empty(0, bool),
            )  # fmt: skip
        return cls(
            np.array([h.centre for h in holes], dtype=float).reshape(k, -1),
            np.sqrt(np.array([np.diag(h.covariance) for h in holes], dtype=float)),
            np.array([h.height for h in holes], dtype=float),
            np.array([h.trial_index for h in holes], dtype=np.int64),
            np.array([h.is_adaptation for h in holes], dtype=bool),
        )

    def __len__(self) -> int:
        return int(self.heights.shape[0])

    @overload
    def __getitem__(self, index: int) -> Hole: ...
    @overload
    def __getitem__(self, index: slice) -> HoleTable: ...
    def __getitem__(self, index: int | slice) -> Hole | HoleTable:
        if isinstance(index, slice):
            return HoleTable(
                self.centres[index].copy(), self.sds[index].copy(),
                self.heights[index].copy(), self.trial_indices[index].copy(),
                self.is_adaptation[index].copy(),
            )  # fmt: skip
        sd = self.sds[index]
        return Hole(
            centre=self.centres[index].copy(),
            covariance=np.diag(sd**2),
            height=float(self.heights[index]),
            trial_index=int(self.trial_indices[index]),
            is_adaptation=bool(self.is_adaptation[index]),
        )

    def __iter__(self) -> Iterator[Hole]:
        for k in range(len(self)):
            yield self[k]

    def __repr__(self) -> str:
        return f"HoleTable({len(self)} holes)"


@dataclass(frozen=True)
class ToldTrial:
    """One told trial: its order, parameters (user units) and outcome."""

    index: int
    x: NDArray[np.float64]
    success: bool


@dataclass(frozen=True)
class PositivePart:
    """The positive part ``Σ_c w_c N(x | means[c], covariance)``, user units."""

    weights: NDArray[np.float64]
    means: NDArray[np.float64]
    covariance: NDArray[np.float64]
