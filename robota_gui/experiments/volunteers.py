"""Simulated volunteers: novices who learn the ping-pong game over about 20 trials, each with
habits of their own, playing through the real teleop path (scripted stick -> `TeleopLoop` ->
`SerialRobot` -> simulated Robota on a pty) for demo data, or, for the experiments, on the
simulator's firmware on a virtual clock (`record_virtual_sessions`), whose outcomes do not
depend on the machine's load. A physics-only runner of the same volunteer is kept for
calibration (benchmarks).

The volunteer model is ours (the paper gives none): "Learning from Failed Demonstrations in
Unreliable Systems", section II-B, only says 13 novices played about 20 trials each and 53 of
266 trials hit. A volunteer keeps a belief of a good (speed, ΔT), draws each trial around it with
a spread that shrinks with practice, moves the belief towards what hit, raises the speed after a
ball visibly fell short and strikes earlier after striking too late.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass

import numpy as np

from robota_gui.robot.interface import JointLimits
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG, RobotaPhysics

log = logging.getLogger(__name__)

#: A ball whose drawn position never passes this (metres from the catapult) fell short.
SHORT_BALL_X_M = 0.97


@dataclass(frozen=True)
class VolunteerProfile:
    """One simulated volunteer's habits (all drawn by `make_profiles` from one seed).

    Speeds are colour-bar levels 0..1, times robot ms. ``learn_rate`` is how far a hit pulls
    the belief towards itself; ``practice_trials`` is how many trials halve the spread;
    ``edge_push_prob`` is the chance of pushing the stick right to the corner (the hitting pose
    is at the edge of the workspace, Table I); otherwise θ2 stops short of it.
    """

    subject_id: str
    seed: int
    speed_mean: float
    speed_sd: float
    delay_mean_ms: float
    delay_sd_ms: float
    learn_rate: float
    practice_trials: float
    speed_step: float
    late_step_ms: float
    edge_push_prob: float
    theta1_sd_deg: float
    think_ms: float = 150.0

    def to_json(self) -> dict[str, float | str | int]:
        return asdict(self)


def make_profiles(n_subjects: int, seed: int = 0, prefix: str = "SIM") -> list[VolunteerProfile]:
    """`n_subjects` volunteers with individual differences, deterministic for `seed`."""
    if n_subjects < 1:
        raise ValueError("at least one subject is needed")
    rng = np.random.default_rng([seed, 8008])
    profiles = []
    for i in range(n_subjects):
        profiles.append(
            VolunteerProfile(
                subject_id=f"{prefix}{i + 1:02d}",
                seed=int(rng.integers(0, 2**31 - 1)),
                speed_mean=float(rng.uniform(0.5, 0.95)),
                speed_sd=float(rng.uniform(0.25, 0.38)),
                delay_mean_ms=float(rng.uniform(400.0, 1100.0)),
                delay_sd_ms=float(rng.uniform(300.0, 500.0)),
                learn_rate=float(rng.uniform(0.05, 0.3)),
                practice_trials=float(rng.uniform(20.0, 60.0)),
                speed_step=float(rng.uniform(0.01, 0.05)),
                late_step_ms=float(rng.uniform(80.0, 250.0)),
                edge_push_prob=float(rng.uniform(0.25, 0.55)),
                theta1_sd_deg=float(rng.uniform(0.05, 0.3)),
                think_ms=float(rng.uniform(80.0, 300.0)),
            )
        )
    return profiles


@dataclass(frozen=True)
class PlannedTrial:
    """What the volunteer means to do: launch at ``speed``, strike ``delay_ms`` later."""

    speed: float
    delay_ms: float
    theta1_deg: float
    theta2_deg: float


class SimulatedVolunteer:
    """The decision model of one volunteer: `plan()` the next trial, `observe()` its result.

    Pure and seeded (numpy only): the same profile gives the same plans for the same outcomes.
    """

    def __init__(self, profile: VolunteerProfile) -> None:
        self.profile = profile
        self._rng = np.random.default_rng(profile.seed)
        self.speed_mean = profile.speed_mean
        self.delay_mean_ms = profile.delay_mean_ms
        self.n_played = 0
        self.n_hits = 0

    def _spread(self) -> float:
        # Practice halves the spread every `practice_trials` (motor skill), down to 45 %.
        return max(0.45, 0.5 ** (self.n_played / self.profile.practice_trials))

    def plan(self) -> PlannedTrial:
        p, rng = self.profile, self._rng
        k = self._spread()
        speed = float(np.clip(rng.normal(self.speed_mean, p.speed_sd * k), 0.05, 1.0))
        delay = float(rng.normal(self.delay_mean_ms, p.delay_sd_ms * k))
        while delay < 20.0:
            delay = float(rng.normal(self.delay_mean_ms, p.delay_sd_ms * k))
        theta1 = float(HITTING_THETA1_DEG + abs(rng.normal(0.0, p.theta1_sd_deg)))
        if rng.random() < p.edge_push_prob + 0.5 * (1.0 - p.edge_push_prob) * (1.0 - k):
            theta2 = HITTING_THETA2_DEG
        else:
            theta2 = float(HITTING_THETA2_DEG - abs(rng.normal(0.0, 18.0)))
        return PlannedTrial(speed, delay, theta1, theta2)

    def observe(
        self,
        planned: PlannedTrial,
        outcome: str,
        *,
        fell_short: bool | None,
        delay_ms: float,
        is_late: bool = False,
    ) -> None:
        """Learn from a trial: ``outcome`` hit / miss / aborted; ``is_late`` when the strike came
        after the ball had passed (a miss with a long ΔT, or aborted if never struck in time):
        the volunteer then strikes earlier. ``delay_ms`` is the ΔT the robot measured."""
        p, rng = self.profile, self._rng
        self.n_played += 1
        if outcome == "hit":
            self.n_hits += 1
            a = p.learn_rate
            self.speed_mean += a * (planned.speed - self.speed_mean)
            measured = delay_ms if math.isfinite(delay_ms) and delay_ms > 0 else planned.delay_ms
            self.delay_mean_ms += a * (measured - self.delay_mean_ms)
        elif fell_short:
            self.speed_mean = min(1.0, self.speed_mean + p.speed_step * (0.5 + rng.random()))
        elif outcome == "aborted" or is_late:
            self.delay_mean_ms = max(60.0, self.delay_mean_ms - p.late_step_ms)
        else:
            # A miss with no visible cause: a small random change of habit.
            self.delay_mean_ms = max(60.0, self.delay_mean_ms + rng.normal(0.0, 60.0))
            self.speed_mean = float(np.clip(self.speed_mean + rng.normal(0.0, 0.02), 0.05, 1.0))


@dataclass(frozen=True)
class PlayedTrial:
    """A trial of the physics-only runner (calibration): planned values and what happened."""

    trial: int
    speed: float
    delay_ms: float
    theta1_deg: float
    theta2_deg: float
    outcome: str  # hit / miss / aborted (struck after the ball passed)


def play_on_physics(
    volunteer: SimulatedVolunteer, physics: RobotaPhysics, n_valid: int
) -> list[PlayedTrial]:
    """Play until `n_valid` decided trials on a bare `RobotaPhysics` (no link, no teleop).

    For calibrating the volunteer model fast; mirrors the teleop rule that a strike after the
    ball has passed makes the trial aborted (not a miss)."""
    played: list[PlayedTrial] = []
    n_decided = 0
    while n_decided < n_valid and len(played) < 4 * n_valid + 20:
        plan = volunteer.plan()
        flight = physics.launch(plan.speed)
        pass_ms = (
            flight.arrival_ms + flight.window_ms
            if flight.reaches_racket and math.isfinite(flight.arrival_ms)
            else 900.0
        )
        is_late = plan.delay_ms >= pass_ms
        if is_late:
            physics.is_hit(flight, plan.delay_ms, plan.theta1_deg, plan.theta2_deg)  # draws
            outcome = "aborted" if plan.delay_ms >= 2000.0 else "miss"
            n_decided += outcome == "miss"
        else:
            hit = physics.is_hit(flight, plan.delay_ms, plan.theta1_deg, plan.theta2_deg)
            outcome = "hit" if hit else "miss"
            n_decided += 1
        volunteer.observe(
            plan,
            outcome,
            fell_short=not flight.reaches_racket,
            delay_ms=plan.delay_ms,
            is_late=is_late,
        )
        played.append(
            PlayedTrial(
                len(played) + 1,
                plan.speed,
                plan.delay_ms,
                plan.theta1_deg,
                plan.theta2_deg,
                outcome,
            )
        )
    return played


# ---------------------------------------------------------------------- the virtual clock
@dataclass(frozen=True)
class VirtualTrial:
    """A trial of a volunteer on the virtual-clock robot, as a teleop session records it:
    what the robot reported (ΔT and angles of a strike the robot timed; for a strike after
    the ball had passed, the planned ones, which a late strike would have run), the outcome,
    and what the volunteer saw (the ball's last position)."""

    planned: PlannedTrial
    speed: float
    delay_ms: float
    theta1_deg: float
    theta2_deg: float
    outcome: str
    is_late: bool
    ball_x_m: float | None
    t_launch_ms: float | None
    robot_trial_id: int


def play_on_virtual_robot(
    volunteer: SimulatedVolunteer, robot, n_trials: int
) -> Iterator[VirtualTrial]:
    """The volunteer plays until `n_trials` decided trials on `robot` (a connected
    `VirtualRobot`: the simulator's firmware on a virtual clock). Each plan becomes the
    scripted trial the volunteer means (launch at the speed, strike ΔT later at the angles);
    the robot times it, so nothing depends on the host's scheduling. The volunteer learns
    from each outcome as on the teleop path (`VolunteerInputPolicy`)."""
    n_decided = 0
    n_played = 0
    while n_decided < n_trials and n_played < 4 * n_trials + 20:
        plan = volunteer.plan()
        played = robot.play(plan.speed, plan.delay_ms, plan.theta1_deg, plan.theta2_deg)
        r = played.result
        n_played += 1
        if not r.is_started:  # refused: nothing happened, the volunteer tries again
            continue
        # No strike on the robot's record: its ball had passed (or fell short) before the
        # planned ΔT, so the volunteer struck late, which decides nothing but the miss.
        is_late = r.outcome == "miss" and not math.isfinite(r.delay_ms)
        fell_short = None if played.ball_x_m is None else played.ball_x_m < SHORT_BALL_X_M
        delay = r.commanded_delay_ms if is_late else r.delay_ms
        volunteer.observe(plan, r.outcome, fell_short=fell_short, delay_ms=delay, is_late=is_late)
        n_decided += r.outcome in ("hit", "miss")
        yield VirtualTrial(
            plan,
            r.speed,
            delay,
            r.commanded_theta1_deg if is_late else r.theta1_deg,
            r.commanded_theta2_deg if is_late else r.theta2_deg,
            r.outcome,
            is_late,
            played.ball_x_m,
            r.t_launch_ms,
            r.trial_id,
        )


def record_virtual_sessions(
    store,
    profiles: list[VolunteerProfile],
    n_trials: int,
    *,
    seed: int = 0,
    operator: str = "experiment",
    stop: Callable[[], bool] | None = None,
) -> Iterator[VolunteerProgress]:
    """One human session per profile (marked synthetic), `n_trials` decided trials each,
    played on a simulated robot of its own on a virtual clock (`VirtualRobot`): the same
    volunteers and robot seeds as `record_volunteer_sessions`, but the outcomes depend on
    the seed alone, at any load. For the experiments; the teleop path stays for demo data."""
    from robota_gui import __version__
    from robota_gui.experiments.virtual_robot import VirtualRobot
    from robota_gui.storage import SessionMeta, new_session_id, utc_now_iso

    for i, profile in enumerate(profiles):
        if stop is not None and stop():
            return
        sim_seed = int(seed) * 1000 + i
        robot = VirtualRobot(sim_seed, wear_per_launch=0.0)
        identity = robot.connect()
        meta = SessionMeta(
            session_id=new_session_id("human", profile.subject_id),
            kind="human",
            operator=operator,
            subject_id=profile.subject_id,
            notes="synthetic: simulated volunteer on a virtual clock",
            app_version=__version__,
            robot=_identity_dict(identity),
            rng_seed=int(seed),
            synthetic=True,
            extra={
                "volunteer": profile.to_json(),
                "clock": "virtual",
                "sim_seed": sim_seed,
                "sim_wear_per_launch": 0.0,
            },
        )
        writer = store.create(meta)
        volunteer = SimulatedVolunteer(profile)
        n_done = 0
        try:
            for t in play_on_virtual_robot(volunteer, robot, n_trials):
                now = utc_now_iso()
                writer.append_trial(
                    started_at=now,
                    ended_at=now,
                    speed=t.speed,
                    delay_ms=t.delay_ms,
                    theta1_deg=t.theta1_deg,
                    theta2_deg=t.theta2_deg,
                    outcome=t.outcome,
                    outcome_source="sensor" if t.outcome in ("hit", "miss") else "none",
                    reason="" if t.outcome in ("hit", "miss") else "the robot aborted the trial",
                    extra={
                        "input": f"simulated volunteer {profile.subject_id} (virtual clock)",
                        "t_launch_ms": t.t_launch_ms,
                        "is_ball_passed": t.is_late,
                        "is_late_strike": t.is_late,
                        "ball_x_m": t.ball_x_m,
                        "commanded_speed": t.planned.speed,
                        "aim_theta1_deg": t.planned.theta1_deg,
                        "aim_theta2_deg": t.planned.theta2_deg,
                        "robot_trial_id": t.robot_trial_id,
                    },
                )
                n_done += t.outcome != "aborted"
                yield VolunteerProgress(
                    i, len(profiles), profile.subject_id, n_done, n_trials,
                    volunteer.n_hits, writer.session_id,
                )  # fmt: skip
        finally:
            writer.close()


# ---------------------------------------------------------------------- the teleop path
class VolunteerInputPolicy:
    """A `ScriptedInput` policy: the volunteer watching the screen (the teleop snapshot) and
    working the stick and the launch switch.

    Times: the robot clock may run `time_scale` times faster than the host (an accelerated
    simulator), so the volunteer waits ``delay_ms / time_scale`` host seconds before striking;
    the ΔT recorded is the robot's own measurement, jitter included, as with a real volunteer.
    """

    def __init__(
        self,
        volunteer: SimulatedVolunteer,
        snapshot: Callable[[], object],
        limits: JointLimits,
        *,
        time_scale: float = 1.0,
    ) -> None:
        from robota_gui.teleop.stick_mapping import angles_to_stick

        self._angles_to_stick = angles_to_stick
        self.volunteer = volunteer
        self._snapshot = snapshot
        self._limits = limits
        self.time_scale = time_scale
        self._lock = threading.Lock()
        self._phase = "wait_armed"
        self._plan: PlannedTrial | None = None
        self._t_armed_s: float | None = None
        self._t_press_s = 0.0
        self._n_seen = 0
        self._max_ball_x = -1.0
        self._speed = volunteer.profile.speed_mean
        self.error = ""

    def __call__(self, t_s: float):
        from robota_gui.inputs.scripted_input import ScriptedFrame

        with self._lock:
            snap = self._snapshot()
            state = getattr(snap, "state", "idle")
            trials = getattr(snap, "trials", ())
            if len(trials) > self._n_seen:
                self._learn(trials[self._n_seen :])
            rs = getattr(snap, "robot_state", None)
            if rs is not None and rs.ball_x_m is not None:
                self._max_ball_x = max(self._max_ball_x, rs.ball_x_m)
            if self._phase == "wait_armed":
                if state != "armed" or (
                    rs is not None and (rs.trial_active or rs.launch_arm != "idle")
                ):
                    self._t_armed_s = None
                    return ScriptedFrame(t_s, 0.0, 0.0, self._speed)
                if self._t_armed_s is None:
                    self._t_armed_s = t_s
                    self._plan = self.volunteer.plan()
                    self._speed = self._plan.speed
                think_s = self.volunteer.profile.think_ms / 1000.0 / self.time_scale
                if t_s - self._t_armed_s < think_s:
                    return ScriptedFrame(t_s, 0.0, 0.0, self._speed)
                self._phase = "launched"
                self._t_press_s = t_s
                self._max_ball_x = -1.0
                return ScriptedFrame(t_s, 0.0, 0.0, self._speed, events=("launch",))
            if self._phase == "launched" and self._plan is not None:
                if state in ("armed", "idle") and t_s - self._t_press_s > 0.5:
                    self._phase = "wait_armed"  # the launch was refused; try again
                    self._t_armed_s = None
                    return ScriptedFrame(t_s, 0.0, 0.0, self._speed)
                if t_s - self._t_press_s >= self._plan.delay_ms / 1000.0 / self.time_scale:
                    self._phase = "struck"
                    x, y = self._angles_to_stick(
                        self._plan.theta1_deg, self._plan.theta2_deg, self._limits
                    )
                    self._aim = (x, y)
                    return ScriptedFrame(t_s, x, y, self._speed)
                return ScriptedFrame(t_s, 0.0, 0.0, self._speed)
            # struck: hold the aim until the trial is over, then centre the stick
            if self._phase != "struck" or state in ("reset", "armed", "idle"):
                return ScriptedFrame(t_s, 0.0, 0.0, self._speed)
            x, y = self._aim
            return ScriptedFrame(t_s, x, y, self._speed)

    def _learn(self, new_records) -> None:
        for record in new_records:
            self._n_seen += 1
            plan = self._plan
            if plan is None:
                continue
            fell_short = None if self._max_ball_x < 0 else self._max_ball_x < SHORT_BALL_X_M
            extra = record.extra or {}
            self.volunteer.observe(
                plan,
                record.outcome,
                fell_short=fell_short,
                delay_ms=float(record.delay_ms),
                is_late=bool(extra.get("is_ball_passed")),
            )
            self._plan = None
        # Whatever the stick was doing, this trial is over: wait for the robot to be armed again.
        self._phase = "wait_armed"
        self._t_armed_s = None


@dataclass(frozen=True)
class VolunteerProgress:
    """Progress of `record_volunteer_sessions` (immutable: crosses to the GUI thread)."""

    subject_index: int
    n_subjects: int
    subject_id: str
    n_trials_done: int
    n_trials: int
    n_hits: int
    session_id: str | None
    message: str = ""


#: Options of the accelerated simulator used to record volunteers.
DEFAULT_TIME_SCALE = 4.0


def record_volunteer_sessions(
    store,
    profiles: list[VolunteerProfile],
    n_trials: int,
    *,
    seed: int = 0,
    time_scale: float = DEFAULT_TIME_SCALE,
    operator: str = "demo-data",
    stop: Callable[[], bool] | None = None,
    trial_timeout_s: float = 30.0,
    port: str | None = None,
) -> Iterator[VolunteerProgress]:
    """Record one human session per profile, `n_trials` decided trials each, through the real
    teleop path: on a simulated robot of its own per volunteer whose clock runs `time_scale`
    times faster than the host, or, with ``port``, on the robot there (any port or URL
    `robota-gui --port` takes), in real time, one connection for all of them.

    Sessions are marked ``synthetic`` with the profile, the seed and the time scale in their
    metadata. Yields progress after each trial; ``stop()`` True ends after the current trial
    (the session in progress is closed with what it has). A robot that cannot be reached
    raises RuntimeError in words.
    """
    if time_scale < 1.0:
        raise ValueError("time_scale must be at least 1 (1 = real time)")
    if port is not None:
        yield from _record_on_port(
            store, profiles, n_trials, port, seed=seed, operator=operator, stop=stop,
            trial_timeout_s=trial_timeout_s,
        )  # fmt: skip
        return
    from robota_gui.robot.serial_robot import SerialRobot
    from robota_gui.robot.sim_link import start_embedded_simulator

    scale = float(time_scale)
    for i, profile in enumerate(profiles):
        if stop is not None and stop():
            return
        # Real time for the link, robot time k times faster: the watchdog counts robot time,
        # so it is widened by k to keep its 250 ms of host silence.
        sim = start_embedded_simulator(
            seed=int(seed) * 1000 + i,
            realtime=True,
            wear_per_launch=0.0,
            clock_ms=lambda: time.monotonic() * 1000.0 * scale,
            watchdog_ms=int(250 * scale),
        )
        robot = SerialRobot(sim.url, timeout_s=1.0)
        try:
            robot.connect()
            extra: dict[str, object] = {
                "sim_seed": int(seed) * 1000 + i,
                "sim_wear_per_launch": 0.0,
            }
            yield from _record_one(
                store, robot, profile, i, len(profiles), n_trials, seed=seed, scale=scale,
                operator=operator, stop=stop, trial_timeout_s=trial_timeout_s, extra=extra,
            )  # fmt: skip
        finally:
            robot.disconnect()
            sim.close()


def _record_on_port(
    store,
    profiles: list[VolunteerProfile],
    n_trials: int,
    port: str,
    *,
    seed: int,
    operator: str,
    stop: Callable[[], bool] | None,
    trial_timeout_s: float,
) -> Iterator[VolunteerProgress]:
    """The volunteers one after the other on the robot at ``port``: its clock is the wall
    clock, so they play in real time (time scale 1)."""
    from robota_gui.robot.connect import open_robot
    from robota_gui.robot.interface import RobotError

    log.info("demo-data on %s: the volunteers play in real time (time scale 1)", port)
    try:
        robot, sim = open_robot(port, timeout_s=1.0, sim_seed=int(seed), sim_wear_per_launch=0.0)
    except RobotError as exc:
        raise RuntimeError(f"cannot reach the robot on {port}: {exc.message}") from None
    try:
        try:
            identity = robot.connect()
        except RobotError as exc:
            raise RuntimeError(f"cannot reach the robot on {port}: {exc.message}") from None
        log.info(
            "demo-data: robot %s (serial %s, firmware %s) on %s",
            identity.model, identity.serial_number, identity.firmware_version, port,
        )  # fmt: skip
        for i, profile in enumerate(profiles):
            if stop is not None and stop():
                return
            yield from _record_one(
                store, robot, profile, i, len(profiles), n_trials, seed=seed, scale=1.0,
                operator=operator, stop=stop, trial_timeout_s=trial_timeout_s,
                extra={"port": port},
            )  # fmt: skip
    finally:
        robot.disconnect()
        if sim is not None:
            sim.close()


def _record_one(
    store,
    robot,
    profile: VolunteerProfile,
    index: int,
    n_subjects: int,
    n_trials: int,
    *,
    seed: int,
    scale: float,
    operator: str,
    stop: Callable[[], bool] | None,
    trial_timeout_s: float,
    extra: dict[str, object],
) -> Iterator[VolunteerProgress]:
    """One volunteer's session on a connected ``robot``, through a teleop loop of its own."""
    from robota_gui import __version__
    from robota_gui.inputs.scripted_input import ScriptedInput
    from robota_gui.storage import SessionMeta, new_session_id
    from robota_gui.teleop import FixedRobot, TeleopLoop, TeleopSettings

    loop = None
    writer = None
    try:
        identity = robot.identity
        limits = identity.limits if identity is not None else JointLimits()
        volunteer = SimulatedVolunteer(profile)
        # The policy watches the loop's snapshot; the loop needs the policy's input first.
        holder: dict[str, TeleopLoop] = {}
        policy = VolunteerInputPolicy(
            volunteer, lambda h=holder: h["loop"].snapshot(), limits, time_scale=scale
        )
        source = ScriptedInput(policy, name=f"simulated volunteer {profile.subject_id}")
        settings = TeleopSettings(
            control_hz=500.0, review_ms=0.0, strike_trigger="deflection", settle_ms=2.0
        )
        loop = TeleopLoop(FixedRobot(robot), [source], settings=settings)
        holder["loop"] = loop
        source.start()
        meta = SessionMeta(
            session_id=new_session_id("human", profile.subject_id),
            kind="human",
            operator=operator,
            subject_id=profile.subject_id,
            notes="synthetic: simulated volunteer (robota-gui demo-data)",
            app_version=__version__,
            robot=_identity_dict(identity),
            rng_seed=int(seed),
            synthetic=True,
            extra={"volunteer": profile.to_json(), "time_scale": scale, **extra},
        )
        writer = store.create(meta)
        loop.start()
        loop.start_session(writer, quota=n_trials)
        # The request is queued for the loop thread; run_trials returns at once while the
        # snapshot still shows no session, so wait for the loop to take it first.
        deadline = time.monotonic() + 5.0
        while not loop.snapshot().is_session_active and time.monotonic() < deadline:
            time.sleep(0.002)
        n_done = 0
        last_commit_s = time.monotonic()
        while n_done < n_trials:
            got = loop.run_trials(1, timeout_s=trial_timeout_s)
            if (
                not got
                and loop.snapshot().is_session_active
                and time.monotonic() - last_commit_s < trial_timeout_s
            ):
                continue  # woke without a commit (a stale snapshot): keep waiting
            if not got:
                raise RuntimeError(
                    f"volunteer {profile.subject_id}: no trial finished in "
                    f"{trial_timeout_s:.0f} s ({loop.snapshot().message})"
                )
            last_commit_s = time.monotonic()
            n_done += sum(1 for r in got if r.outcome != "aborted")
            yield VolunteerProgress(
                index,
                n_subjects,
                profile.subject_id,
                n_done,
                n_trials,
                volunteer.n_hits,
                writer.session_id,
            )
            if stop is not None and stop():
                break
        loop.end_session()
    finally:
        if loop is not None:
            loop.stop()
        if writer is not None and not writer.is_closed:
            writer.close()


def _identity_dict(identity) -> dict[str, object]:
    if identity is None:
        return {}
    try:
        data = asdict(identity)
    except TypeError:
        return {"name": str(identity)}
    return {k: (v if isinstance(v, str | int | float | bool) else str(v)) for k, v in data.items()}


def physics_subjects(n_subjects: int, n_trials: int, seed: int = 0) -> list:
    """Volunteers played on bare physics (no teleop, nothing recorded) as `HumanSubject`s:
    for calibration, benchmarks and fast tests of the experiments. Deterministic for `seed`."""
    from robota_gui.experiments.experiment_runs import HumanSubject
    from robota_gui.storage import TrialRecord

    out = []
    for p in make_profiles(n_subjects, seed):
        played = play_on_physics(
            SimulatedVolunteer(p), RobotaPhysics(seed=p.seed, wear_per_launch=0.0), n_trials
        )
        decided = [t for t in played if t.outcome != "aborted"]
        records = tuple(
            TrialRecord(
                i + 1,
                "",
                "",
                "",
                t.speed,
                t.delay_ms,
                t.theta1_deg,
                t.theta2_deg,
                t.outcome,
                "sensor",
            )
            for i, t in enumerate(decided)
        )
        out.append(HumanSubject(p.subject_id, (), records, True))
    return out
