"""Physics-like model of the ping-pong set-up: catapult, ball flight, striking arm, wear.

PLACEHOLDER BODY: the interface below is fixed; the model itself is being calibrated.
Used by the simulated firmware and, for evaluation only, as ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BallFlight:
    """One launch: what the catapult actually did (after noise and wear)."""

    commanded_speed: float
    effective_speed: float  # after wear and motor noise
    reaches_racket: bool
    arrival_ms: float  # time after launch when the ball crosses the racket plane
    window_ms: float  # half-width of the time window in which a swing can meet it


class RobotaPhysics:
    """Deterministic for a seed. Not thread-safe: one firmware thread owns it."""

    def __init__(self, seed: int = 0, wear_per_launch: float = 0.05) -> None:
        self._rng = np.random.default_rng(seed)
        self.wear_per_launch = wear_per_launch
        self.wear = 0.0

    def launch(self, speed: float) -> BallFlight:
        eff = speed * (1.0 - 0.1 * self.wear) + self._rng.normal(0.0, 0.03)
        self.wear += self.wear_per_launch
        reaches = eff > 0.8
        return BallFlight(speed, eff, reaches, 300.0 + 400.0 * (1.0 - eff), 120.0)

    def strike_duration_ms(self, theta1_deg: float, theta2_deg: float) -> float:
        """Time the constant-speed swing takes from rest to the given end angles."""
        return 150.0

    def is_hit(
        self, flight: BallFlight, strike_onset_ms: float, theta1_deg: float, theta2_deg: float
    ) -> bool:
        """Consumes randomness (ball path noise)."""
        if not flight.reaches_racket:
            return False
        meet = strike_onset_ms + self.strike_duration_ms(theta1_deg, theta2_deg)
        return abs(meet - flight.arrival_ms) < flight.window_ms and theta2_deg > 19.0

    def ball_position(self, flight: BallFlight, t_since_launch_ms: float) -> tuple[float, float]:
        """Ball (x, y) in metres for drawing, racket plane at x = 1."""
        x = min(t_since_launch_ms / max(flight.arrival_ms, 1.0), 1.5)
        return x, 0.3 * x * (1.0 - x) * flight.effective_speed

    def hit_probability(
        self,
        speed: float,
        delay_ms: float,
        theta1_deg: float,
        theta2_deg: float,
        wear: float | None = None,
    ) -> float:
        """Ground truth for evaluation only; never sent over the wire."""
        return 0.0

    def maintenance(self) -> None:
        """Resets wear, like re-tightening the catapult and re-zeroing the motors."""
        self.wear = 0.0
