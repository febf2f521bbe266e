"""A procedural family of wear models in the learner's whole space (issue 28), beside the named
ones of `wear_models.py`: each instance is drawn from an instance seed, so a learner can be tuned
on some instances and judged on others it never saw (docs/simulator.md, "The wear family").

An instance has a direction (where the good region of the learner's space goes: ΔT either way,
the launch speed either way, and in 4-D both joints), a shape of the wear over launches
(saturating, linear, a jump after N launches, a random walk along the direction), a rate,
optional narrowing of the timing window, and launch faults that do not depend on the parameters
(the catapult jams on a share of launches), with or without wear. `FamilyPhysics` is a
`RobotaPhysics` whose wear is the instance's; its motor and path noise are the same sequence as
the named models' for a seed, and its faults and random walk draw from streams of their own.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np

from robota_gui.robot.physics import (
    _NOISE_NODES,
    BallFlight,
    PhysicsParams,
    RobotaPhysics,
    WearModel,
    WearState,
)

#: The learner spaces the family is drawn for: in 2-D the wear moves ΔT and the speed, in
#: 4-D the joints too.
FAMILY_DIMS = ("delay,speed", "all")


class Split(StrEnum):
    """Which instances tuning may see; the held-out ones are reported apart, never tuned on."""

    TUNED = "tuned"
    HELD_OUT = "held-out"


#: Instance seeds by split: tune on 0-999 only, report 1000-1999 as held out.
SPLIT_SEEDS = {Split.TUNED: range(0, 1000), Split.HELD_OUT: range(1000, 2000)}


def split_of(seed: int) -> Split:
    """The split an instance seed belongs to (ValueError outside 0-1999)."""
    for split, seeds in SPLIT_SEEDS.items():
        if seed in seeds:
            return split
    raise ValueError(f"instance seed {seed} is in no split (tuned 0-999, held out 1000-1999)")


def instance_seeds(split: Split | str, n: int, start: int = 0) -> range:
    """``n`` instance seeds of ``split`` from its ``start``-th on; never crosses into the other."""
    seeds = SPLIT_SEEDS[Split(split)]
    if n < 0 or start < 0 or start + n > len(seeds):
        raise ValueError(f"{split} has {len(seeds)} instance seeds, not {start}+{n}")
    return seeds[start : start + n]


class Shape(StrEnum):
    """How an instance's wear level goes from 0 (fresh) towards 1 (the whole move) over
    launches."""

    NONE = "none"  # no wear at all (an instance with launch faults only)
    SATURATING = "saturating"  # each launch closes a fraction of the gap to 1
    LINEAR = "linear"  # the same step every launch, past 1 up to LINEAR_MAX_LEVEL
    JUMP = "jump"  # nothing for N launches, then the whole move at once
    RANDOM_WALK = "random-walk"  # a random walk along the direction, both ways


#: Largest moves at level 1 (and the clip at any level): the fresh best ΔT at v = 0.91 is about
#: 280 ms, so earlier than 260 ms would leave no window inside ΔT >= 0; later is bounded by the
#: 2 s box; the good launch speeds (0.75-1.0 fresh) keep at least 0.06 of width.
MAX_LATER_MS = 1000.0
MAX_EARLIER_MS = 250.0
CLIP_LATER_MS = 1400.0
CLIP_EARLIER_MS = 260.0
MAX_SPEED_SHIFT = 0.2
CLIP_SPEED_UP = 0.22
CLIP_SPEED_DOWN = 0.25
MAX_THETA_SHIFT_DEG = 2.0  # twice the racket's half-width: the fresh pose stops hitting
CLIP_THETA_DEG = 3.0
LINEAR_MAX_LEVEL = 1.5
#: Shares of the family: instances with launch faults only (no wear), and wearing ones that
#: also jam; the share of launches that jam; instances whose window also narrows.
FAULTS_ONLY_SHARE = 0.12
FAULTS_WITH_WEAR_SHARE = 0.3
FAULT_SHARE_RANGE = (0.1, 0.35)
NARROWING_SHARE = 0.3
NARROWING_RANGE = (0.35, 0.75)
_REFERENCE_SPEED_SQ = 0.91**2  # rates are quoted for launches at the Table I speed


@dataclass(frozen=True)
class WearInstance:
    """One member of the family: the whole move (level 1) and how the level gets there."""

    seed: int
    dims: str
    shape: Shape
    shift_ms: float  # the good ΔT moves by this (> 0 later: the release; < 0 earlier: the swing)
    speed_shift: float  # the good launch speeds move by this (> 0 harder, < 0 softer)
    theta1_shift_deg: float = 0.0  # the hitting pose moves (4-D only)
    theta2_shift_deg: float = 0.0  # only into the workspace (the fresh pose is at θ2's limit)
    window_scale: float = 1.0  # the timing window at level 1 (1: no narrowing)
    rate: float = 0.0  # saturating: gap fraction per launch; linear: level per launch; walk: SD
    jump_after: int = 0  # jump: launches before the jump
    fault_share: float = 0.0  # share of launches on which the catapult jams

    @property
    def split(self) -> Split:
        return split_of(self.seed)

    @property
    def direction(self) -> tuple[float, ...]:
        """The move in the learner's coordinates (ΔT ms, v[, θ1°, θ2°]) at level 1."""
        d: tuple[float, ...] = (self.shift_ms, self.speed_shift)
        if self.dims == "all":
            d += (self.theta1_shift_deg, self.theta2_shift_deg)
        return d

    def describe(self) -> str:
        if self.shape is Shape.NONE:
            return f"#{self.seed}: no wear, {100 * self.fault_share:.0f} % of launches jam"
        rate = {
            Shape.SATURATING: f"{100 * self.rate:.0f} % of the gap a launch",
            Shape.LINEAR: f"{self.rate:.2f} a launch",
            Shape.JUMP: f"after {self.jump_after} launches",
            Shape.RANDOM_WALK: f"step SD {self.rate:.2f}",
        }[self.shape]
        text = (
            f"#{self.seed}: {self.shape.value} ({rate}), ΔT {self.shift_ms:+.0f} ms, "
            f"v {self.speed_shift:+.3f}"
        )
        if self.dims == "all":
            text += f", θ1 {self.theta1_shift_deg:+.2f}°, θ2 {self.theta2_shift_deg:+.2f}°"
        if self.window_scale < 1.0:
            text += f", window × {self.window_scale:.2f}"
        if self.fault_share > 0:
            text += f", {100 * self.fault_share:.0f} % jam"
        return text


def draw_instance(seed: int, dims: str = "delay,speed") -> WearInstance:
    """The family's instance ``seed`` for a learner in ``dims`` (pure: the same every call).

    The (ΔT, v) move is uniform in angle (so a later strike and a harder launch together is a
    quarter of the instances), of a length in 0.7-1 of each axis's largest move; in 4-D the
    joints move as well, by an angle and a length of their own, and the (ΔT, v) move is the
    2-D form's.
    """
    if dims not in FAMILY_DIMS:
        raise ValueError(f"dims must be one of {', '.join(FAMILY_DIMS)}, not {dims!r}")
    split_of(seed)
    rng = np.random.default_rng([int(seed), 28])
    # Every draw is made whatever the outcome of earlier ones, so an instance's 2-D and 4-D
    # forms share their shape, rate, faults and (ΔT, v) move.
    kind, shape_u, rate_u, jump_n, fault_u, fault_s, narrow_u, narrow_s, length, j_length = (
        rng.random(10)
    )
    unit = rng.normal(size=2)
    unit /= np.linalg.norm(unit)
    joints = rng.normal(size=2)
    joints /= np.linalg.norm(joints)
    c = 0.7 + 0.3 * length
    dt, dv = c * unit
    shift_ms = dt * (MAX_LATER_MS if dt > 0 else MAX_EARLIER_MS)
    speed_shift = dv * MAX_SPEED_SHIFT
    t1 = t2 = 0.0
    if dims == "all":  # the same (ΔT, v) move as the 2-D form, and the joints' own
        cj = (0.5 + 0.5 * j_length) * MAX_THETA_SHIFT_DEG
        t1, t2 = cj * joints[0], -abs(cj * joints[1])
    lo, hi = FAULT_SHARE_RANGE
    faults = lo + fault_s * (hi - lo)
    if kind < FAULTS_ONLY_SHARE:
        return WearInstance(int(seed), dims, Shape.NONE, 0.0, 0.0, fault_share=float(faults))
    shape = (Shape.SATURATING, Shape.LINEAR, Shape.JUMP, Shape.RANDOM_WALK)[int(shape_u * 4)]
    rate = {
        Shape.SATURATING: 0.2 + 0.55 * rate_u,
        Shape.LINEAR: 0.08 + 0.12 * rate_u,
        Shape.JUMP: 0.0,
        Shape.RANDOM_WALK: 0.3 + 0.3 * rate_u,
    }[shape]
    nlo, nhi = NARROWING_RANGE
    return WearInstance(
        int(seed),
        dims,
        shape,
        float(shift_ms),
        float(speed_shift),
        float(t1),
        float(t2),
        window_scale=float(nlo + narrow_s * (nhi - nlo)) if narrow_u < NARROWING_SHARE else 1.0,
        rate=float(rate),
        jump_after=1 + int(jump_n * 6) if shape is Shape.JUMP else 0,
        fault_share=float(faults) if fault_u < FAULTS_WITH_WEAR_SHARE else 0.0,
    )


@dataclass(frozen=True)
class FamilyState(WearState):
    """A `WearState` with the two moves the named models do not make: a slower swing (the
    strike must come earlier) and a ceiling on the ball's speed (a stronger spring throws a
    fast ball over the racket, so the launch must be softer)."""

    swing_extra_ms: float = 0.0
    overshoot_speed: float = math.inf  # effective speeds at or above this fly over the racket


class FamilyPhysics(RobotaPhysics):
    """The simulated robot wearing as ``instance`` says. ``wear`` is the instance's level:
    launches for a jump, the walk's position for a random walk, else 0 → 1 (and on).

    Deterministic for (instance, seed). ``n_faults`` counts the launches that jammed.
    """

    def __init__(
        self, instance: WearInstance, seed: int = 0, *, params: PhysicsParams | None = None
    ) -> None:
        # The base's own wear is off (`state_at`, `wear_after` are this class's).
        super().__init__(seed, params=params, wear_model=WearModel.NONE)
        self.instance = instance
        self._fault_rng = np.random.default_rng([int(seed), 41])
        self._level_walk_rng = np.random.default_rng([int(seed), 43])
        self._swing_ms = 0.0
        self.n_faults = 0

    def state_at(self, wear: float) -> FamilyState:
        inst = self.instance
        if inst.shape is Shape.NONE:
            return FamilyState()
        level = float(wear)
        if inst.shape is Shape.JUMP:
            level = 1.0 if level >= inst.jump_after else 0.0
        shift = min(max(level * inst.shift_ms, -CLIP_EARLIER_MS), CLIP_LATER_MS)
        dv = min(max(level * inst.speed_shift, -CLIP_SPEED_DOWN), CLIP_SPEED_UP)
        # Softer launches: the ball reaches with less speed, and one as fast as the fresh
        # top (v = 1) would now fly over the racket.
        overshoot = 1.0 + dv if dv < 0 else math.inf
        narrow = 1.0 - min(abs(level), 1.0) * (1.0 - inst.window_scale)
        return FamilyState(
            release_extra_ms=max(shift, 0.0),
            swing_extra_ms=max(-shift, 0.0),
            reach_speed_rise=dv,
            window_scale=narrow,
            theta1_offset_deg=min(
                max(level * inst.theta1_shift_deg, -CLIP_THETA_DEG), CLIP_THETA_DEG
            ),
            theta2_offset_deg=min(max(level * inst.theta2_shift_deg, -CLIP_THETA_DEG), 0.0),
            overshoot_speed=overshoot,
        )

    def wear_after(self, wear: float, speed: float) -> float:
        """The level after one more launch at commanded ``speed`` (no randomness: the random
        walk steps in `launch`). Harder launches wear more (× v²/0.91²), as in the named models."""
        inst = self.instance
        v2 = min(max(float(speed), 0.0), 1.0) ** 2 / _REFERENCE_SPEED_SQ
        if inst.shape is Shape.SATURATING:
            return 1.0 - (1.0 - wear) * (1.0 - inst.rate) ** v2
        if inst.shape is Shape.LINEAR:
            return min(wear + inst.rate * v2, LINEAR_MAX_LEVEL)
        if inst.shape is Shape.JUMP:
            return wear + 1.0  # counts launches
        return wear

    def strike_duration_ms(self, theta1_deg: float, theta2_deg: float) -> float:
        # A worn swing is slower by the state's swing_extra_ms: set per launch (for is_hit) and
        # per query (for the ground truth).
        return super().strike_duration_ms(theta1_deg, theta2_deg) + self._swing_ms

    def launch(self, speed: float) -> BallFlight:
        state = self.state_at(self.wear)
        self._swing_ms = state.swing_extra_ms
        # One draw a launch, whatever the parameters or the instance: a jam never depends on
        # where the learner tried.
        jam = bool(self._fault_rng.random() < self.instance.fault_share)
        step = float(self._level_walk_rng.normal())
        flight = super().launch(speed)
        if self.instance.shape is Shape.RANDOM_WALK:
            self.wear = min(max(self.wear + self.instance.rate * step, -1.0), LINEAR_MAX_LEVEL)
        if jam:
            self.n_faults += 1
            return dataclasses.replace(
                flight, reaches_racket=False, arrival_ms=math.inf, meet_earliest_ms=math.inf,
                meet_latest_ms=-math.inf, ball_speed_mps=0.0, lands_at_m=0.0,
            )  # fmt: skip
        if flight.reaches_racket and flight.effective_speed >= state.overshoot_speed:
            return dataclasses.replace(
                flight, reaches_racket=False, arrival_ms=math.inf, meet_earliest_ms=math.inf,
                meet_latest_ms=-math.inf, lands_at_m=2.0 * self.params.flight_distance_m,
            )  # fmt: skip
        return flight

    def maintenance(self) -> None:
        super().maintenance()
        self._swing_ms = 0.0

    # --- ground truth (evaluation only) -------------------------------------------------------

    def hit_probability(
        self,
        speed: float,
        delay_ms: float,
        theta1_deg: float,
        theta2_deg: float,
        wear: float | None = None,
    ) -> float:
        """P(hit), jams included: the base's ground truth with this instance's swing and
        ceiling, times the share of launches that do not jam."""
        state = self.state_at(self.wear if wear is None else float(wear))
        kept, self._swing_ms = self._swing_ms, state.swing_extra_ms
        try:
            p = super().hit_probability(speed, delay_ms, theta1_deg, theta2_deg, wear)
        finally:
            self._swing_ms = kept
        return p * (1.0 - self.instance.fault_share)

    def hit_probability_grid(self, speeds, delays_ms, theta1_deg: float, theta2_deg: float):
        kept, self._swing_ms = self._swing_ms, self.state_at(self.wear).swing_extra_ms
        try:
            grid = super().hit_probability_grid(speeds, delays_ms, theta1_deg, theta2_deg)
        finally:
            self._swing_ms = kept
        return grid * (1.0 - self.instance.fault_share)

    def _launch_terms(
        self, speed: float, theta1_deg: float, theta2_deg: float, st: WearState
    ) -> tuple[Any, tuple[np.ndarray, np.ndarray], np.ndarray] | None:
        terms = super()._launch_terms(speed, theta1_deg, theta2_deg, st)
        ceiling = getattr(st, "overshoot_speed", math.inf)
        if terms is None or not math.isfinite(ceiling):
            return terms
        ndtr, (weights, pose_p), arrival = terms
        # The same speed-noise nodes as the base: a node at or above the ceiling flies over.
        v = min(max(float(speed), 0.0), 1.0)
        u = v * (1.0 - st.speed_loss) + self.params.speed_noise_sd * _NOISE_NODES
        return ndtr, (weights * (u < ceiling), pose_p), arrival
