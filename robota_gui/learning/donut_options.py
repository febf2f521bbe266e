"""`MultiDonutOptions`: every constant of the MultiDonut learner, with its range checks.

Split out of `multi_donut` (issue 27: one job per module); `multi_donut` re-exports it.
docs/learning.md says why each value was chosen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class MultiDonutOptions:
    """Constants of the learner. Lengths are in standardised units (1 = a parameter's range).

    Defaults reproduce the paper's algorithm; docs/learning.md says why each value was chosen
    and which benchmark figures it gives.
    """

    #: Hole height for a failure just outside the success threshold (a near miss) ...
    hole_height_near: float = 0.5
    #: ... rising with badness ``1 − fitness/threshold`` to this for a failure far away.
    hole_height_far: float = 0.95
    #: Hole SD = this × Euclidean distance (standardised) from the Fitness Gaussian's mean
    #: (section IV: width proportional to that distance), kept within [min, max].
    hole_sd_per_distance: float = 0.4
    hole_sd_min: float = 0.01
    hole_sd_max: float = 0.3
    #: The small hole of section IV: a failure where the Fitness Gaussian (or an earlier success
    #: within ``adaptation_hole_sd``) says the point succeeds.
    adaptation_hole_height: float = 0.5
    adaptation_hole_sd: float = 0.02
    #: Holes when the learner has no Fitness Gaussian (e.g. a live robot with no model yet).
    plain_hole_height: float = 0.9
    plain_hole_sd: float = 0.05
    #: Stage NO_SUCCESS: per-axis SD floor of the Gaussian over failures.
    no_success_min_sd: float = 0.1
    #: Stage FEW_SUCCESSES: Σ0 = this × Σ_all (covariance of every trial so far).
    few_successes_cov_scale: float = 0.05
    #: Stage FITTED: Σ0 = this × fitness-weighted covariance of the successes.
    fitted_cov_scale: float = 0.3
    #: Per-axis SD floor of the positive part in the success stages.
    min_sd: float = 0.005
    #: Successes needed for the FITTED stage (the paper's 10).
    n_successes_to_fit: int = 10
    #: Fitness weight floor, so a success the model rates ~0 still counts a little.
    min_weight: float = 1e-3
    #: Option beyond the paper: outcomes lose weight with age (hole heights and success weights
    #: halve every this many trials). None = off (paper).
    forget_half_life_trials: float | None = None
    #: Options beyond the paper for a robot that wears (section IV; docs/learning.md), all off
    #: by default. Successes alone lose weight with age (their weights halve every this many
    #: trials; holes keep their height). None = off.
    success_half_life_trials: float | None = None
    #: A failure within ``adaptation_hole_sd`` of an earlier success (the robot changed: that
    #: success is stale) multiplies the weight of those successes by this factor. 1.0 = off.
    adaptation_retract: float = 1.0
    #: A success inside an earlier ordinary hole (within ``success_fills_holes_sd`` of its
    #: SDs) multiplies that hole's height by this factor: the robot contradicts a failure the
    #: model judged. 1.0 = off.
    success_fills_holes: float = 1.0
    success_fills_holes_sd: float = 1.0
    #: Option beyond the paper: the deterioration has a known direction (section IV: the
    #: motors' errors make the launch slower, so a strategy needs a later strike). A failure
    #: within ``adaptation_hole_sd`` of a success moves that success, as the positive part
    #: sees it, by ``drift_step`` (standardised units, signed) along parameter
    #: ``drift_axis``: the next samples look where the success region went. 0.0 = off.
    drift_step: float = 0.0
    drift_axis: int = 0
    #: Option beyond the paper: a `WearTracker` follows where the success region has moved
    #: along ``drift_axis`` from the outcomes told with ``wearing=True`` (trials on the robot),
    #: and every success and hole is seen shifted by the region's estimated move since its
    #: trial, so the MultiDonut searches in a frame that moves with the wear. The value is the
    #: largest move per trial considered (standardised, signed: the direction of the wear).
    #: 0.0 = off. ``track_hit_rate``: the best hit rate the robot allows; ``track_edge_sd``:
    #: how soft the region's edges are (timing noise), standardised.
    track_wear: float = 0.0
    track_hit_rate: float = 0.8
    track_edge_sd: float = 0.035
    #: With ``track_wear``, the density is also multiplied by the tracker's predicted hit
    #: probability (relative to its best) to this power: samples go where the moved region
    #: most likely is now. 0 = the frame shift alone.
    track_sharpness: float = 5.0
    #: With ``track_wear``, the prior probability that the region does not move at all. 0.0
    #: = it wears (section IV); higher values cost hits on a wearing robot and save them on
    #: one that does not wear (docs/learning.md gives both figures).
    track_still_prior: float = 0.0
    #: With ``track_wear``, nobody knows the direction (or whether it wears at all): a
    #: `WearMixture` weighs "moves up", "moves down" and "stays" by how well each predicted
    #: the outcomes; the sign of ``track_wear`` is then ignored, and this is the prior
    #: probability of "stays". 0.0 = off (one direction, the sign's).
    track_unknown_direction: float = 0.0
    #: With ``track_wear`` and ``track_unknown_direction``: 1.0 follows every other parameter
    #: too (launch speed, the joints), each with a `WearMixture` of its own fed the same
    #: outcomes, whose largest move per trial is ``track_wear`` scaled by that parameter's
    #: region width over ``drift_axis``'s; their predicted hit probabilities join the density's
    #: tilt (the frame moves along ``drift_axis`` only). 0.0 = ``drift_axis`` alone.
    track_every_axis: float = 0.0
    #: Option beyond the paper: 1.0 chooses every robot trial after the first (outcomes told
    #: with ``wearing=True``) at the best point of a `WearHypotheses` posterior over whole
    #: stories of the wear (which way, how far, how fast, how narrow), fed the same robot
    #: outcomes, instead of sampling the density (docs/learning.md, "The wear planner").
    #: The density's tilt is then the planner's prediction, so the heatmap shows it; holes,
    #: successes and the trackers' frame are kept as without it. 0.0 = off.
    track_plan: float = 0.0
    #: Option beyond the paper: until the first success, the positive part is the Fitness
    #: Gaussian itself, its covariance scaled by this, instead of a Gaussian over the failures
    #: (the peers are seeded from the Fitness Gaussian too; docs/learning.md). Only while no
    #: wear is tracked. 0.0 = off (paper).
    fitness_prior_cov_scale: float = 0.0
    #: Rejection sampling budget per ask before switching to the exact fallback.
    rejection_max_proposals: int = 4096
    #: In 1-D and 2-D, below this smoothed acceptance rate (over 100 proposals per sample)
    #: rejection counts as collapsed and the grid sampler is used. In 3-D and 4-D the fallback
    #: is approximate, so rejection is kept down to 1/rejection_max_proposals.
    grid_below_acceptance: float = 0.01
    #: While collapsed, every this many asks (and at each stage change) a probe of
    #: ``collapsed_probe_proposals`` rejection proposals checks whether acceptance recovered.
    probe_every_asks: int = 8
    collapsed_probe_proposals: int = 64
    #: Fallback grid: cells in 1-D, cells per side in 2-D.
    fallback_cells_1d: int = 4096
    fallback_cells_2d: int = 256
    #: Fallback in 3-D and 4-D: importance-resampling draws (defensive mixture proposal).
    resample_draws: int = 2048

    def __post_init__(self) -> None:
        for name in ("hole_height_near", "hole_height_far", "adaptation_hole_height"):
            v = getattr(self, name)
            if not 0.0 <= v < 1.0:
                raise ValueError(f"{name} must be in [0, 1) so the density stays positive")
        if not 0.0 <= self.plain_hole_height < 1.0:
            raise ValueError("plain_hole_height must be in [0, 1)")
        for name in (
            "hole_sd_min",
            "hole_sd_max",
            "adaptation_hole_sd",
            "plain_hole_sd",
            "no_success_min_sd",
            "few_successes_cov_scale",
            "fitted_cov_scale",
            "min_sd",
            "hole_sd_per_distance",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
        if self.hole_sd_max < self.hole_sd_min:
            raise ValueError("hole_sd_max must be >= hole_sd_min")
        if self.n_successes_to_fit < 1:
            raise ValueError("n_successes_to_fit must be >= 1")
        if self.forget_half_life_trials is not None and not self.forget_half_life_trials > 0:
            raise ValueError("forget_half_life_trials must be > 0 or None")
        if self.success_half_life_trials is not None and not self.success_half_life_trials > 0:
            raise ValueError("success_half_life_trials must be > 0 or None")
        if not 0.0 < self.adaptation_retract <= 1.0:
            raise ValueError("adaptation_retract must be in (0, 1]")
        if not 0.0 <= self.success_fills_holes <= 1.0:
            raise ValueError("success_fills_holes must be in [0, 1]")
        if not self.success_fills_holes_sd > 0:
            raise ValueError("success_fills_holes_sd must be > 0")
        if not (math.isfinite(self.drift_step) and abs(self.drift_step) <= 1.0):
            raise ValueError("drift_step must be a number between -1 and 1 (parameter ranges)")
        axis: object = self.drift_axis  # typed int, but options parsed from text give floats
        if isinstance(axis, float) and axis.is_integer():  # `--option drift_axis=0` gives 0.0
            object.__setattr__(self, "drift_axis", int(axis))
        if not (isinstance(self.drift_axis, int) and self.drift_axis >= 0):
            raise ValueError("drift_axis must be a parameter index >= 0")
        if not (math.isfinite(self.track_wear) and abs(self.track_wear) <= 1.0):
            raise ValueError("track_wear must be a number between -1 and 1 (parameter ranges)")
        if not 0.0 < self.track_hit_rate <= 1.0:
            raise ValueError("track_hit_rate must be in (0, 1]")
        if not self.track_edge_sd > 0:
            raise ValueError("track_edge_sd must be > 0")
        if not (math.isfinite(self.track_sharpness) and self.track_sharpness >= 0):
            raise ValueError("track_sharpness must be a number >= 0")
        if not 0.0 <= self.track_unknown_direction < 1.0:
            raise ValueError("track_unknown_direction must be in [0, 1)")
        if not 0.0 <= self.track_still_prior < 1.0:
            raise ValueError("track_still_prior must be in [0, 1)")
        if self.track_every_axis not in (0.0, 1.0):
            raise ValueError("track_every_axis must be 0 (off) or 1 (on)")
        if self.track_plan not in (0.0, 1.0):
            raise ValueError("track_plan must be 0 (off) or 1 (on)")
        if not (math.isfinite(self.fitness_prior_cov_scale) and self.fitness_prior_cov_scale >= 0):
            raise ValueError("fitness_prior_cov_scale must be a number >= 0")
