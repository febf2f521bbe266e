"""`WearHypotheses`: which way, how far, how fast and how narrow the robot's success region
has gone, as a posterior over whole wear histories; each robot trial at its best guess.

Section IV of "Learning from Failed Demonstrations in Unreliable Systems" asks the learner to
keep hitting on a robot whose good strategies stop working after a few repeats, without being
told how the robot changes. The `WearTracker` filters move one region step by step and read
every miss as a move; this model instead weighs complete, simple stories of the change, each
told from the first robot trial on, by how well it predicted every hit and miss so far.

A story (one hypothesis), per parameter ``j`` of the learner, in standardised units:

* the region is an interval, centred at ``c0_j`` when the robot trials begin; ``c0_j`` is near
  the Fitness Gaussian's mean (its prior SD is a fraction of that Gaussian's SD: the model of
  the fresh robot the operator gave);
* from then on, after ``t`` launches the centre is ``c0_j + A_j (1 - (1 - k)^t)``: a move of
  amplitude ``A_j`` (either sign, or none), of which a fraction ``k`` is made each launch (wear
  levels off; ``k = 1`` is a sudden break). Along ``main_axis`` (ΔT, where timing lives) a
  story draws its amplitude among all of them; every other parameter (launch speed, the
  joints) stays put in a share ``1 - other_move_prior`` of the stories, so a move of ΔT alone
  is not a rare story in 2-D and 4-D;
* the half-width shrinks the same way towards ``s`` times its fresh value (a window that
  narrows; ``s = 1`` does not);
* a trial inside the region hits with probability ``hit_rate``; the edges are soft (a normal
  of SD ``edge_sd``: timing noise).

A share ``still_prior`` of the stories is "nothing changes". No story lets a region's centre
leave the box: a region out of the box could not be hit anyway, so the box, not a told
direction, is what makes "later" likelier than "earlier" for a region that starts near ΔT = 0.
Stories are drawn once, at random from that prior (``n_hypotheses`` of them, seeded), and
their weights are updated exactly after each outcome. `best` is the point of the highest
predicted hit probability for the next trial (greedy: in prototypes a two- or three-trial
lookahead scored less, because it plans on a model that is only roughly right).

Deterministic for a seed. Its cost per robot trial is printed by
`benchmarks/bench_learning_ask.py`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import ndtr

#: Amplitudes of a move, in fresh half-widths of the region (both signs are drawn, and "no
#: move" as often as each of them). Small moves are as likely as large ones, up to 3.7
#: half-widths (1.2 s of ΔT for the Table I region).
AMPLITUDES = (0.3, 0.6, 0.9, 1.2, 1.8, 2.5, 3.1, 3.7)
#: Fraction of the remaining move made at each launch.
MOVE_FRACTIONS = (0.15, 0.3, 0.5, 1.0)
#: Worn half-width over fresh half-width.
WIDTH_SCALES = (1.0, 0.5, 0.3)
#: Rounds of drawing before the fresh centres are clipped into the box.
MAX_DRAW_ROUNDS = 20
#: Candidate points per parameter for `best`.
N_CANDIDATES = 101
#: `best` leaves out the stories that weigh less than this fraction of the likeliest one.
NEGLIGIBLE_WEIGHT = 1e-20


class WearHypotheses:
    """Posterior over wear stories of a ``d``-parameter success region (standardised units)."""

    def __init__(
        self,
        centre: ArrayLike,
        sd: ArrayLike,
        half_width: ArrayLike,
        edge_sd: ArrayLike,
        *,
        seed: int | None = None,
        n_hypotheses: int = 10_000,
        still_prior: float = 0.3,
        hit_rate: float = 0.85,
        centre_sd_scale: float = 0.3,
        main_axis: int = 0,
        other_move_prior: float = 0.5,
    ) -> None:
        c = np.atleast_1d(np.asarray(centre, dtype=float))
        sd_a, half, edge = (np.broadcast_to(np.asarray(a, dtype=float), c.shape).copy()
                            for a in (sd, half_width, edge_sd))  # fmt: skip
        if not (np.all(sd_a > 0) and np.all(half > 0) and np.all(edge > 0)):
            raise ValueError("sd, half_width and edge_sd must be > 0")
        if not 0.0 <= still_prior < 1.0:
            raise ValueError("still_prior must be in [0, 1)")
        if not 0.0 < hit_rate <= 1.0:
            raise ValueError("hit_rate must be in (0, 1]")
        if n_hypotheses < 1:
            raise ValueError("n_hypotheses must be >= 1")
        if not 0 <= main_axis < c.size:
            raise ValueError(f"main_axis {main_axis} names no parameter of a {c.size}-D region")
        if not 0.0 <= other_move_prior <= 1.0:
            raise ValueError("other_move_prior must be in [0, 1]")
        rng = np.random.default_rng([0 if seed is None else int(seed), 4242])
        d = c.size
        amps = np.concatenate([[0.0], AMPLITUDES, -np.asarray(AMPLITUDES)])
        c0, move, frac_k, scale = [], [], [], []
        n_kept = 0
        # Draw, keep the stories whose worn centre stays in the box, until there are enough.
        # A Fitness Gaussian centred on or past the box's edge (a pose at its limit) rejects
        # many draws; after enough rounds the fresh centres are clipped into the box, so a
        # story that does not move is always kept and the loop ends whatever the centre.
        rounds = 0
        while n_kept < n_hypotheses:
            m = n_hypotheses
            cc = c + rng.standard_normal((m, d)) * (centre_sd_scale * sd_a)
            rounds += 1
            if rounds > MAX_DRAW_ROUNDS:
                cc = np.clip(cc, 0.0, 1.0)
            aa = amps[rng.integers(0, amps.size, (m, d))] * half
            stay = rng.random((m, d)) >= other_move_prior
            stay[:, main_axis] = False
            aa[stay] = 0.0
            kk = np.asarray(MOVE_FRACTIONS)[rng.integers(0, len(MOVE_FRACTIONS), m)]
            ss = np.asarray(WIDTH_SCALES)[rng.integers(0, len(WIDTH_SCALES), m)]
            still = rng.random(m) < still_prior
            aa[still] = 0.0
            ss[still] = 1.0
            end = cc + aa
            ok = np.all((end >= 0.0) & (end <= 1.0) & (cc >= 0.0) & (cc <= 1.0), axis=1)
            c0.append(cc[ok])
            move.append(aa[ok])
            frac_k.append(kk[ok])
            scale.append(ss[ok])
            n_kept += int(ok.sum())
        self._c0 = np.concatenate(c0)[:n_hypotheses]
        self._move = np.concatenate(move)[:n_hypotheses]
        self._k = np.concatenate(frac_k)[:n_hypotheses]
        self._scale = np.concatenate(scale)[:n_hypotheses]
        self._half = half
        self._edge = edge
        self.hit_rate = float(hit_rate)
        self._log_w = np.zeros(n_hypotheses)
        self.n_told = 0
        # Candidates per parameter: where any story can put a hit, on a fine line.
        lo = np.clip(self._c0.min(0) + np.minimum(self._move.min(0), 0.0) - 1.5 * half, 0, 1)
        hi = np.clip(self._c0.max(0) + np.maximum(self._move.max(0), 0.0) + 1.5 * half, 0, 1)
        self._candidates = [np.linspace(lo[j], hi[j], N_CANDIDATES) for j in range(d)]
        self._solved: tuple[int, NDArray[np.float64], list[NDArray[np.float64]]] | None = None

    @property
    def dim(self) -> int:
        return int(self._half.size)

    @property
    def weights(self) -> NDArray[np.float64]:
        """Posterior probability of each story."""
        w = np.exp(self._log_w - self._log_w.max())
        return w / w.sum()

    @property
    def still_weight(self) -> float:
        """Posterior probability that nothing has changed (no move, no narrowing)."""
        still = np.all(self._move == 0.0, axis=1) & (self._scale == 1.0)
        return float(self.weights[still].sum())

    def _state(self, t: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(centres, half-widths), each (n, d), of every story at robot trial ``t``."""
        done = 1.0 - (1.0 - self._k) ** t
        centre = self._c0 + self._move * done[:, None]
        half = self._half[None, :] * (1.0 - (1.0 - self._scale) * done)[:, None]
        return centre, half

    def _inside(
        self, j: int, x: NDArray[np.float64], centre: NDArray, half: NDArray
    ) -> NDArray[np.float64]:
        """(n, len(x)): probability that a trial at ``x`` along parameter ``j`` is inside."""
        d = x[None, :] - centre[:, j : j + 1]
        h = half[:, j : j + 1]
        e = self._edge[j]
        return ndtr((d + h) / e) - ndtr((d - h) / e)

    def hit_probability(self, u: ArrayLike) -> NDArray[np.float64]:
        """Predicted hit probability of the next trial at each of ``u`` (n, d)."""
        pts = np.atleast_2d(np.asarray(u, dtype=float))
        centre, half = self._state(self.n_told)
        w = self.weights
        out = np.empty(len(pts))
        for i, p in enumerate(pts):
            inside = np.ones_like(w)
            for j in range(self.dim):
                inside *= self._inside(j, p[j : j + 1], centre, half)[:, 0]
            out[i] = self.hit_rate * float(w @ inside)
        return out

    def best(self) -> NDArray[np.float64]:
        """(d,) the point of the highest predicted hit probability for the next trial: exact
        on the candidate line in 1-D, by coordinate ascent over the lines beyond."""
        return self._solve()[1].copy()

    def line_log_ratio(self, u: ArrayLike) -> NDArray[np.float64]:
        """(n,) for points ``u`` (n, d): the sum over parameters of log(predicted hit
        probability along the line through `best` parallel to that parameter, over the best):
        0 at `best`, exact in 1-D; what the density's tilt shows of the planner."""
        pts = np.atleast_2d(np.asarray(u, dtype=float))
        _, _, lines = self._solve()
        out = np.zeros(len(pts))
        for j, line in enumerate(lines):
            ratio = np.interp(pts[:, j], self._candidates[j], line / max(float(line.max()), 1e-300))
            out += np.log(np.clip(ratio, 1e-300, 1.0))
        return out

    def _solve(self) -> tuple[int, NDArray[np.float64], list[NDArray[np.float64]]]:
        """(n_told, best point, hit probability along each line through it), cached."""
        if self._solved is not None and self._solved[0] == self.n_told:
            return self._solved
        centre, half = self._state(self.n_told)
        w = self.weights
        # Stories the outcomes have all but ruled out are left out of the candidate tables:
        # after 40 robot trials 95 % of them weigh less than 1e-20 of the likeliest, and the
        # tables (two normal CDFs per story and candidate) were 90-160 ms of every ask, on the
        # learner's thread and again on the heatmap's. What they add to a line is below its
        # rounding wherever the line is not itself negligible.
        live = w >= NEGLIGIBLE_WEIGHT * float(w.max())
        if not live.all():
            centre, half, w = centre[live], half[live], w[live]
        tables = [self._inside(j, self._candidates[j], centre, half) for j in range(self.dim)]
        lines = [w @ tab for tab in tables]
        pick = [int(np.argmax(line)) for line in lines]
        for _ in range(3 if self.dim > 1 else 0):
            for j in range(self.dim):
                others = w.copy()
                for m in range(self.dim):
                    if m != j:
                        others *= tables[m][:, pick[m]]
                lines[j] = others @ tables[j]
                pick[j] = int(np.argmax(lines[j]))
        best = np.array([self._candidates[j][pick[j]] for j in range(self.dim)])
        self._solved = (self.n_told, best, [self.hit_rate * line for line in lines])
        return self._solved

    def tell(self, u: Sequence[float] | NDArray[np.float64], success: bool) -> None:
        """One robot outcome at ``u`` (d,); then one launch of wear."""
        x = np.asarray(u, dtype=float).reshape(-1)
        if x.size != self.dim:
            raise ValueError(f"u must have {self.dim} values, got {x.size}")
        centre, half = self._state(self.n_told)
        p = np.full(len(self._log_w), self.hit_rate)
        for j in range(self.dim):
            p *= self._inside(j, x[j : j + 1], centre, half)[:, 0]
        p = np.clip(p, 1e-9, 1.0 - 1e-9)
        self._log_w += np.log(p if success else 1.0 - p)
        self.n_told += 1
