"""Physics-like model of the ping-pong set-up: catapult, ball flight, striking arm, and a
family of wear models (`WearModel`) selectable by name.

Used by the simulated firmware and, for evaluation only, as ground truth (`hit_probability`).
The constants, how each was calibrated to the paper, and each wear model's physics are in
docs/simulator.md.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from robota_gui.robot.wear_models import (
    HELD_OUT_WEAR_MODELS,
    TUNED_WEAR_MODELS,
    WEAR_MODELS,
    WearModel,
    WearModelInfo,
    parse_wear_model,
)

#: The arm pose at which the racket crosses the ball's path (Table I of the paper:
#: every success had theta1 ~ 0 deg and theta2 at its workspace limit 21.27 deg).
HITTING_THETA1_DEG = 0.0
HITTING_THETA2_DEG = 21.27

__all__ = [
    "HELD_OUT_WEAR_MODELS",
    "TUNED_WEAR_MODELS",
    "WEAR_MODELS",
    "BallFlight",
    "PhysicsParams",
    "RobotaPhysics",
    "WearModel",
    "WearModelInfo",
    "WearState",
    "parse_wear_model",
]

#: Per-launch wear of the paper-like robot (fraction of launch speed lost by the first
#: launch at full commanded speed; later launches add less as wear levels off at
#: `PhysicsParams.worn_wear`): one repeated strategy stops hitting after about four
#: launches (Fig. 3), while a strategy that moves its delay can find the worn robot's window.
DEFAULT_WEAR_PER_LAUNCH = 0.01

#: Wear never exceeds this (a motor that lost half its speed would be repaired first).
MAX_WEAR = 0.5


#: Saturating models: (worn level, fraction of the remaining gap one launch at v = 0.91
#: closes at the default rate). The original model's fraction follows from its constants.
_SATURATING = {
    WearModel.FAST_SATURATION: (0.025, 0.7),
    WearModel.RISING_THRESHOLD: (1.0, 0.45),
    WearModel.NARROWING_WINDOW: (1.0, 0.35),
    WearModel.POSE_DRIFT: (1.0, 0.3),
}
_REFERENCE_SPEED_SQ = 0.91**2  # the Table I speed at which the fractions above are quoted
SUDDEN_BREAK_AFTER_LAUNCHES = 3
SLOW_DRIFT_MS_PER_LAUNCH = 60.0
SLOW_DRIFT_MAX_MS = 1500.0
RANDOM_WALK_STEP_MS = 90.0
RANDOM_WALK_STEP_SPEED = 0.012


@dataclass(frozen=True)
class WearState:
    """What the wear does to one launch (all zero / one on a fresh robot)."""

    speed_loss: float = 0.0  # fraction of the commanded speed lost
    release_extra_ms: float = 0.0  # the ball leaves the catapult this much later
    reach_speed_rise: float = 0.0  # the ball needs this much more effective speed to reach
    window_scale: float = 1.0  # the timing window (hold and linger) is scaled by this
    theta1_offset_deg: float = 0.0  # the hitting pose moves by these
    theta2_offset_deg: float = 0.0


FRESH = WearState()


@dataclass(frozen=True)
class PhysicsParams:
    """The model's constants (docs/simulator.md says where each number comes from)."""

    # Catapult: effective speed u = v * (1 - wear) + N(0, speed_noise_sd).
    speed_noise_sd: float = 0.013
    # The catapult's spring preload eats the first part of the arm's speed: the ball's
    # horizontal speed is ball_speed_full_mps * (u - dead_zone) / (1 - dead_zone).
    catapult_dead_zone: float = 0.32
    # Below reach_speed the lob falls short of the racket (only high speeds can be hit).
    reach_speed: float = 0.74
    flight_distance_m: float = 1.0
    ball_speed_full_mps: float = 2.5
    apex_height_m: float = 0.25
    # From the launch command until the ball leaves the catapult, on a fresh robot.
    launch_latency_ms: float = 70.0
    # The worn launching motor also takes up slack before it moves, so the ball leaves
    # later: extra release delay per unit of wear (the worn state 0.025 -> 800 ms).
    release_delay_ms_per_wear: float = 32000.0
    # Wear levels off at this worn state: each launch closes part of the remaining gap
    # (wear_after), so the motor settles into a worn regime within a handful of launches
    # (about 28 % of the gap per launch at v = 0.91 with the default wear rate).
    worn_wear: float = 0.025
    # Ball path noise: arrival-time jitter, and a sideways deviation (seen from the
    # shoulder) that grows with flight time: sd = hypot(base, rate * flight_s).
    arrival_jitter_ms: float = 70.0
    path_deviation_base_deg: float = 0.4
    path_deviation_deg_per_s: float = 1.2
    # Racket face half-width, as an angle of the arm around the hitting pose.
    racket_half_width_deg: float = 1.0
    # Striking arm: both joints move at the same constant speed from the rest pose.
    rest_theta1_deg: float = 0.0
    rest_theta2_deg: float = -60.0
    strike_speed_deg_per_s: float = 450.0
    strike_latency_ms: float = 20.0
    # Timing: the racket may reach the pose up to racket_hold_ms before the ball (it holds
    # there, then drops back) or up to ball_linger_ms after the ball crossed the racket plane.
    racket_hold_ms: float = 360.0
    ball_linger_ms: float = 270.0


@dataclass(frozen=True)
class BallFlight:
    """One launch: what the catapult actually did (after noise and wear)."""

    commanded_speed: float
    effective_speed: float  # after wear and motor noise
    reaches_racket: bool
    arrival_ms: float  # time after launch when the ball crosses the racket plane (nominal)
    window_ms: float  # half-width of the time window in which a swing can meet it
    wear_at_launch: float = 0.0  # fraction of launch speed lost to wear at this launch
    release_ms: float = 0.0  # when the ball left the catapult, after the launch command
    meet_earliest_ms: float = math.inf  # earliest racket arrival that can still hit (nominal)
    meet_latest_ms: float = -math.inf  # latest racket arrival that can still hit (nominal)
    ball_speed_mps: float = 0.0  # horizontal ball speed
    lands_at_m: float = 0.0  # where a short ball hits the table (flight_distance_m if it reaches)
    state: WearState = FRESH  # what the wear did to this launch (timing window, hitting pose)


class RobotaPhysics:
    """Deterministic for a seed. Not thread-safe: one firmware thread owns it.

    `wear` is the wear model's level (for the original `slower-launches`, the fraction of
    launch speed the catapult motor has lost); each launch wears it further (`wear_after`;
    `state_at` says what a level does to a launch) and `maintenance()` resets it.
    `wear_per_launch` sets the rate of every model, relative to `DEFAULT_WEAR_PER_LAUNCH`
    (0 never wears).
    """

    def __init__(
        self,
        seed: int = 0,
        wear_per_launch: float = DEFAULT_WEAR_PER_LAUNCH,
        *,
        params: PhysicsParams | None = None,
        wear_model: WearModel | str = WearModel.SLOWER_LAUNCHES,
    ) -> None:
        if not wear_per_launch >= 0:
            raise ValueError(f"wear_per_launch must be a number >= 0, not {wear_per_launch}")
        self.wear_model = parse_wear_model(wear_model)
        self._rng = np.random.default_rng(seed)
        # The random walk draws from its own stream, so the motor and path noise of every
        # model stay the same sequence for a seed.
        self._walk_rng = np.random.default_rng([int(seed), 31])
        self.params = params if params is not None else PhysicsParams()
        if not self.params.worn_wear > 0:
            raise ValueError(f"worn_wear must be a number > 0, not {self.params.worn_wear}")
        self.wear_per_launch = float(wear_per_launch)
        self.wear = 0.0
        self._walk = FRESH
        self.n_launches = 0

    @property
    def wear_state(self) -> WearState:
        """What the wear does to the next launch."""
        return self.state_at(self.wear)

    def state_at(self, wear: float) -> WearState:
        """What the model's wear level `wear` does to a launch (no randomness; the random
        walk's current position stands in for its level)."""
        p = self.params
        m = self.wear_model
        w = float(wear)
        if m is WearModel.NONE:
            return FRESH
        if m in (WearModel.SLOWER_LAUNCHES, WearModel.FAST_SATURATION):
            return WearState(speed_loss=w, release_extra_ms=p.release_delay_ms_per_wear * w)
        if m is WearModel.RISING_THRESHOLD:
            # A tired spring: the ball is slower and a slower ball needs a harder launch to
            # clear the net; at v = 0.91 the worn ball no longer reaches the racket.
            return WearState(speed_loss=0.12 * w, release_extra_ms=250.0 * w,
                             reach_speed_rise=0.08 * w)  # fmt: skip
        if m is WearModel.SLOW_DRIFT:
            return WearState(release_extra_ms=min(1000.0 * w, SLOW_DRIFT_MAX_MS))
        if m is WearModel.SUDDEN_BREAK:
            # A slipping coupling: nothing until it gives, then the full worn shift at once.
            if w < SUDDEN_BREAK_AFTER_LAUNCHES:
                return FRESH
            return WearState(speed_loss=0.02, release_extra_ms=600.0)
        if m is WearModel.NARROWING_WINDOW:
            # The racket's rubber hardens: the ball bounces off unless met squarely in time.
            return WearState(release_extra_ms=150.0 * w, window_scale=1.0 - 0.7 * w)
        if m is WearModel.RANDOM_WALK:
            return self._walk
        # POSE_DRIFT: the striking arm's joints creep, so the pose that meets the ball moves
        # into the workspace (θ2's limit is the fresh hitting pose).
        return WearState(release_extra_ms=100.0 * w, theta1_offset_deg=1.5 * w,
                         theta2_offset_deg=-1.5 * w)  # fmt: skip

    # --- catapult and flight -------------------------------------------------------------

    def wear_after(self, wear: float, speed: float) -> float:
        """Wear after one more launch at commanded `speed` (no randomness).

        The first launches add about `wear_per_launch * v**2` each; then wear levels off
        towards the worn state `params.worn_wear` (each launch closes the fraction
        ``1 - exp(-wear_per_launch * v**2 / worn_wear)`` of the remaining gap).
        """
        v = _clip01(speed)
        m = self.wear_model
        rate = self.wear_per_launch / DEFAULT_WEAR_PER_LAUNCH
        if m is WearModel.NONE or rate == 0.0:
            return wear
        if m is WearModel.SUDDEN_BREAK or m is WearModel.RANDOM_WALK:
            return wear + rate  # counts launches (scaled by the rate)
        if m is WearModel.SLOW_DRIFT:
            return wear + rate * SLOW_DRIFT_MS_PER_LAUNCH / 1000.0 * v * v / _REFERENCE_SPEED_SQ
        if m is WearModel.SLOWER_LAUNCHES:
            worn = min(self.params.worn_wear, MAX_WEAR)
            k = self.wear_per_launch / worn
        else:
            worn, fraction = _SATURATING[m]
            k = -rate * math.log1p(-fraction) / _REFERENCE_SPEED_SQ
        if wear >= worn:
            return min(wear, MAX_WEAR) if m is WearModel.SLOWER_LAUNCHES else wear
        return worn - (worn - wear) * math.exp(-k * v * v)

    def flight_ms_for(self, effective_speed: float, reach_speed_rise: float = 0.0) -> float:
        """Release-to-racket flight time of a ball of this effective speed (inf if short)."""
        p = self.params
        if effective_speed <= p.reach_speed + reach_speed_rise:
            return math.inf
        return 1000.0 * p.flight_distance_m / self._ball_speed(effective_speed)

    def path_deviation_sd_deg(self, flight_ms: float) -> float:
        """Sideways scatter of the ball's path at the racket; longer flights scatter more."""
        p = self.params
        return math.hypot(p.path_deviation_base_deg, p.path_deviation_deg_per_s * flight_ms / 1e3)

    def _ball_speed(self, u: float) -> float:
        p = self.params
        return max(
            0.0,
            p.ball_speed_full_mps * (u - p.catapult_dead_zone) / (1.0 - p.catapult_dead_zone),
        )

    def launch(self, speed: float) -> BallFlight:
        """Fire the catapult at commanded speed 0..1; wears the motor (consumes randomness)."""
        p = self.params
        v = _clip01(speed)
        wear = self.wear
        state = self.state_at(wear)
        u = max(0.0, v * (1.0 - state.speed_loss) + float(self._rng.normal(0.0, p.speed_noise_sd)))
        self.wear = self.wear_after(wear, v)
        if self.wear_model is WearModel.RANDOM_WALK and self.wear_per_launch > 0:
            self._step_walk()
        self.n_launches += 1
        s = self._ball_speed(u)
        release = max(0.0, p.launch_latency_ms + state.release_extra_ms)
        reach_speed = p.reach_speed + state.reach_speed_rise
        reaches = u > reach_speed
        hold_ms = p.racket_hold_ms * state.window_scale
        linger_ms = p.ball_linger_ms * state.window_scale
        if reaches:
            arrival = release + self.flight_ms_for(u, state.reach_speed_rise)
            lands = p.flight_distance_m
            earliest, latest = arrival - hold_ms, arrival + linger_ms
        else:
            # A lob's range grows with the square of its speed; at reach_speed it just
            # makes the racket plane.
            s_reach = self._ball_speed(reach_speed)
            lands = p.flight_distance_m * (s / s_reach) ** 2 if s_reach > 0 else 0.0
            arrival, earliest, latest = math.inf, math.inf, -math.inf
        return BallFlight(
            commanded_speed=v,
            effective_speed=u,
            reaches_racket=reaches,
            arrival_ms=arrival,
            window_ms=0.5 * (hold_ms + linger_ms),
            wear_at_launch=wear,
            release_ms=release,
            meet_earliest_ms=earliest,
            meet_latest_ms=latest,
            ball_speed_mps=s,
            lands_at_m=lands,
            state=state,
        )

    def _step_walk(self) -> None:
        # Both ways in both parameters; bounded so the ball still leaves the catapult and
        # the motor neither gains nor loses more than a plausible fraction of its speed.
        rate = math.sqrt(self.wear_per_launch / DEFAULT_WEAR_PER_LAUNCH)
        d_ms, d_speed = self._walk_rng.normal(0.0, 1.0, 2)
        w = self._walk
        self._walk = WearState(
            speed_loss=min(max(w.speed_loss + rate * RANDOM_WALK_STEP_SPEED * d_speed, -0.05), 0.1),
            release_extra_ms=min(
                max(w.release_extra_ms + rate * RANDOM_WALK_STEP_MS * d_ms, -60.0), 1200.0
            ),
        )

    # --- striking arm ----------------------------------------------------------------------

    def strike_duration_ms(self, theta1_deg: float, theta2_deg: float) -> float:
        """Time the constant-speed swing takes from rest to the given end angles."""
        p = self.params
        travel_deg = max(abs(theta1_deg - p.rest_theta1_deg), abs(theta2_deg - p.rest_theta2_deg))
        return p.strike_latency_ms + 1000.0 * travel_deg / p.strike_speed_deg_per_s

    def is_hit(
        self, flight: BallFlight, strike_onset_ms: float, theta1_deg: float, theta2_deg: float
    ) -> bool:
        """Does a swing started `strike_onset_ms` after the launch command hit this ball?

        Consumes randomness (ball path noise): always exactly two draws, hit or not, so
        one trial's outcome never shifts the noise of the next.
        """
        p = self.params
        jitter = float(self._rng.normal(0.0, 1.0))
        deviation = float(self._rng.normal(0.0, 1.0))
        if not flight.reaches_racket:
            return False
        st = flight.state
        meet_ms = strike_onset_ms + self.strike_duration_ms(theta1_deg, theta2_deg)
        lag_ms = meet_ms - (flight.arrival_ms + p.arrival_jitter_ms * jitter)
        if not (
            -p.racket_hold_ms * st.window_scale <= lag_ms <= p.ball_linger_ms * st.window_scale
        ):
            return False
        sd_deg = self.path_deviation_sd_deg(flight.arrival_ms - flight.release_ms)
        offset = _worn_pose_offset_deg(theta1_deg, theta2_deg, st)
        return abs(offset - sd_deg * deviation) <= p.racket_half_width_deg

    def play_trial(
        self, speed: float, delay_ms: float, theta1_deg: float, theta2_deg: float
    ) -> bool:
        """One whole trial with perfect timing: launch, strike `delay_ms` later, outcome."""
        return self.is_hit(self.launch(speed), delay_ms, theta1_deg, theta2_deg)

    # --- drawing -----------------------------------------------------------------------------

    def ball_position(self, flight: BallFlight, t_since_launch_ms: float) -> tuple[float, float]:
        """Ball (x, y) in metres for drawing: catapult at x = 0, racket plane at x = 1."""
        p = self.params
        t_s = (t_since_launch_ms - flight.release_ms) / 1000.0
        if t_s <= 0 or flight.ball_speed_mps <= 0:
            return 0.0, 0.0
        x = flight.ball_speed_mps * t_s
        span = max(flight.lands_at_m, 1e-6)
        if x >= span and not flight.reaches_racket:
            return span, 0.0  # fell short and lies on the table
        # A parabolic lob whose apex scales with the distance it covers; a ball that
        # reaches the racket plane carries on past it and drops behind the robot.
        frac = min(x / span, 1.3)
        height = p.apex_height_m * min(span / p.flight_distance_m, 1.0)
        return frac * span, max(0.0, 4.0 * height * frac * (1.0 - frac))

    # --- ground truth --------------------------------------------------------------------------

    def hit_probability(
        self,
        speed: float,
        delay_ms: float,
        theta1_deg: float,
        theta2_deg: float,
        wear: float | None = None,
    ) -> float:
        """Ground truth for evaluation only; never sent over the wire.

        Probability that a launch at `speed` followed by a strike `delay_ms` later to
        (theta1, theta2) hits, at the given wear (default: the current wear). It integrates
        the same noise that `launch` and `is_hit` draw, so it matches their long-run frequency.
        """
        st = self.state_at(self.wear if wear is None else float(wear))
        terms = self._launch_terms(speed, theta1_deg, theta2_deg, st)
        if terms is None:
            return 0.0
        ndtr, weighted, arrival = terms
        p = self.params
        # lag = meet - (arrival + jitter) must lie in [-hold, linger].
        c = delay_ms + self.strike_duration_ms(theta1_deg, theta2_deg) - arrival
        sd_t = p.arrival_jitter_ms
        hold, linger = p.racket_hold_ms * st.window_scale, p.ball_linger_ms * st.window_scale
        timing_p = ndtr((c + hold) / sd_t) - ndtr((c - linger) / sd_t)
        return float(np.sum(weighted[0] * timing_p * weighted[1]))

    def hit_probability_grid(
        self,
        speeds: Sequence[float] | np.ndarray,
        delays_ms: Sequence[float] | np.ndarray,
        theta1_deg: float,
        theta2_deg: float,
    ) -> np.ndarray:
        """`hit_probability` at the current wear on every (speed, delay) pair: shape
        (len(speeds), len(delays_ms)), each value equal to the scalar call's bit for bit (the
        same operations in the same order, the delays broadcast), at a small part of its cost.
        Ground truth for evaluation only (the clairvoyant bound of the wear sweep)."""
        st = self.wear_state
        p = self.params
        delays = np.asarray(delays_ms, dtype=float)
        out = np.zeros((len(speeds), delays.size))
        meet = delays + self.strike_duration_ms(theta1_deg, theta2_deg)
        sd_t = p.arrival_jitter_ms
        hold, linger = p.racket_hold_ms * st.window_scale, p.ball_linger_ms * st.window_scale
        for i, speed in enumerate(speeds):
            terms = self._launch_terms(float(speed), theta1_deg, theta2_deg, st)
            if terms is None:
                continue
            ndtr, weighted, arrival = terms
            c = meet[:, None] - arrival[None, :]
            timing_p = ndtr((c + hold) / sd_t) - ndtr((c - linger) / sd_t)
            out[i] = np.sum(weighted[0] * timing_p * weighted[1], axis=1)
        return out

    def _launch_terms(
        self, speed: float, theta1_deg: float, theta2_deg: float, st: WearState
    ) -> tuple[Any, tuple[np.ndarray, np.ndarray], np.ndarray] | None:
        """What `hit_probability` needs of one commanded speed, over the speed-noise nodes:
        (ndtr, (node weight × reaches, pose probability), arrival ms); None if no node reaches."""
        # Imported here: the simulator process never needs it, and scipy.special was 40% of
        # that process's start (which a fast run waits for).
        from scipy.special import ndtr

        p = self.params
        v = _clip01(speed)
        u = v * (1.0 - st.speed_loss) + p.speed_noise_sd * _NOISE_NODES
        reaches = u > p.reach_speed + st.reach_speed_rise
        if not reaches.any():
            return None
        s = p.ball_speed_full_mps * (np.where(reaches, u, 1.0) - p.catapult_dead_zone)
        flight_ms = 1000.0 * p.flight_distance_m * (1.0 - p.catapult_dead_zone) / s
        arrival = max(0.0, p.launch_latency_ms + st.release_extra_ms) + flight_ms
        # |offset - deviation| <= half-width, deviation ~ N(0, sd(flight)).
        sd_deg = np.hypot(p.path_deviation_base_deg, p.path_deviation_deg_per_s * flight_ms / 1e3)
        offset = _worn_pose_offset_deg(theta1_deg, theta2_deg, st)
        half = p.racket_half_width_deg
        pose_p = ndtr((offset + half) / sd_deg) - ndtr((offset - half) / sd_deg)
        return ndtr, (_NOISE_WEIGHTS * reaches, pose_p), arrival

    def maintenance(self) -> None:
        """Resets wear, like re-tightening the catapult and re-zeroing the motors."""
        self.wear = 0.0
        self._walk = FRESH


def _worn_pose_offset_deg(theta1_deg: float, theta2_deg: float, state: WearState) -> float:
    return math.hypot(
        theta1_deg - HITTING_THETA1_DEG - state.theta1_offset_deg,
        theta2_deg - HITTING_THETA2_DEG - state.theta2_offset_deg,
    )


def _clip01(x: float) -> float:
    return min(max(float(x), 0.0), 1.0)


def _speed_noise_grid(n: int) -> tuple[np.ndarray, np.ndarray]:
    # A dense midpoint grid over +-6 SD rather than Gauss-Hermite: the integrand has a step
    # at reach_speed, which polynomial quadrature handles badly.
    x = np.linspace(-6.0, 6.0, n)
    w = np.exp(-0.5 * x * x)
    return x, w / w.sum()


_NOISE_NODES, _NOISE_WEIGHTS = _speed_noise_grid(601)
