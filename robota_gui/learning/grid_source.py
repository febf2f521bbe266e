"""`GridSource`: what a `DensityGrid` reads of its learner, and nothing more.

`MultiDonut` is one (the only one today). The grid depends on this interface rather than on
`multi_donut`, so that the learner can build grids for its own sampler without the two
modules importing each other (issue 27). The members with a leading underscore are the
learner's internals the grid shares: standardised (unit-box) coordinates and the counters
that say what changed since the grid last looked.
"""

from __future__ import annotations

from typing import Protocol

from numpy.typing import NDArray


class GridSource(Protocol):
    """A learner whose unnormalised log-density a `DensityGrid` evaluates on cells."""

    #: Bumped when every hole changes (heights decay, the frame re-framed them): re-evaluate.
    _hole_epoch: int
    #: Bumped when the positive part changes.
    _positive_version: int
    #: Bumped when the wear tracker's frame or tilt moves.
    _shift_version: int

    @property
    def dim(self) -> int: ...

    @property
    def bounds_low(self) -> NDArray: ...

    @property
    def bounds_width(self) -> NDArray: ...

    @property
    def n_holes(self) -> int:
        """Holes so far; new holes are appended, so the grid adds only the ones it lacks."""
        ...

    @property
    def _tracked_axis(self) -> int | None:
        """The parameter along which the learner's frame moves with the wear; None if not."""
        ...

    @property
    def _shift(self) -> float:
        """Where the moving frame is now along `_tracked_axis` (standardised)."""
        ...

    def _hole_arrays(self, frame: bool = False) -> tuple[NDArray, NDArray, NDArray]:
        """(centres, sds, heights) of every hole, standardised, in the world or the frame."""
        ...

    def _positive_unit(self, frame: bool = False) -> tuple[NDArray, NDArray, NDArray] | None:
        """(weights, means, Cholesky factor of the shared covariance), or None (uniform)."""
        ...

    def _tilt_log(self, u: NDArray) -> NDArray | None:
        """(n,) log of the wear tracker's factor at world points (n, d); None if off."""
        ...
