"""A MultiDonut learning run on a robot, written trial by trial to a learning session.

Glue between `robota_gui.learning.run_loop` (pure), a `Robot` (each sample a scripted trial via
`run_trial`) and `robota_gui.storage`. The session's metadata holds the seed, the settings and the
initial points, so a run interrupted by a crash resumes exactly (`LearningSession.resume`).

Over 800 lines on purpose: the settings, the recorder, the robot executor and the session
that ties them are one job, a learning run kept on disk, and change together (a new
setting is planned, recorded and resumed here).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np

from robota_gui import __version__
from robota_gui.learning import FitnessGaussian, MultiDonut, MultiDonutOptions, Stage
from robota_gui.learning.oracles import (
    TABLE1_DELAY_MEAN_MS,
    TABLE1_DELAY_SD_MS,
    TABLE1_SPEED_MEAN,
    TABLE1_SPEED_SD,
    table1_fitness,
)
from robota_gui.learning.run_loop import (
    Execution,
    InitialPoint,
    LearningRun,
    OutcomeSource,
    Phase,
    RunControl,
    RunSettings,
    RunSnapshot,
    RunStatus,
    TrialEvent,
)
from robota_gui.robot.interface import JointLimits, Robot, RobotError, RobotState, TrialResult
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
from robota_gui.storage import (
    SessionMeta,
    SessionStore,
    SessionWriter,
    StorageError,
    TrialRecord,
    new_session_id,
    utc_now_iso,
)

#: How long a trial waits for a cut link to come back before it runs (and is aborted).
RECONNECT_WAIT_S = 10.0
NO_SENSOR_WORDS = "the robot cannot tell hit from miss (no hit sensor): not recorded as a miss"

#: Dimension choices: the paper's 1-D (ΔT, v fixed) and 2-D (ΔT, v), and 4-D beyond the paper.
DIMS_CHOICES = ("delay", "delay,speed", "all")
#: Initialisation choices: random points, N demonstrations from sessions, all their trials.
INIT_CHOICES = ("random", "human", "sessions")
#: The search box of the paper's experiments (section II): ΔT in [0, 2000] ms, v in [0, 1].
DELAY_RANGE_MS = (0.0, 2000.0)
SPEED_RANGE = (0.0, 1.0)
#: 4-D option: spread of the Fitness Gaussian on the joint angles. Table I's success SDs are
#: ~0 (the hitting pose is a point at the workspace edge); 1° is the racket's half-width.
THETA_SD_DEG = 1.0

META_KEY = "learning"  # key of the learner settings inside SessionMeta.extra

#: Learner options for a robot that wears (section IV) in a way nobody told us: `--adapt` in
#: `robota-gui learn`, "adapt to wear" in the tab (docs/learning.md, "The robust adaptive
#: mode"). Beyond the paper: a `WearMixture` follows where the region of good strike delays
#: (ΔT, axis 0) has moved, weighing "later", "earlier" and "not at all" by how well each
#: predicted the robot's hits and misses, and the MultiDonut searches in a frame that moves
#: with it; one more mixture per other parameter steers where it samples. No direction, rate
#: or wear model from the operator; chosen on the tuned wear models only
#: (benchmarks/bench_learning_quality.py has every figure).
ADAPT_TO_WEAR_OPTIONS: dict[str, float] = {
    "track_wear": 0.25,  # the largest move per trial it considers: 500 ms of ΔT, either way
    "drift_axis": 0,
    "track_unknown_direction": 0.15,  # prior probability that the robot does not wear
    "track_sharpness": 50.0,  # sample where the mixture predicts hits, nearly greedily
    # The collapsed sampler's grid lies in the moving frame and reaches 1.5 ranges beyond the
    # box on each side of ΔT (4 ranges in all), so the defaults' cell width would cost 4x
    # per success: cells of 2 ms of ΔT in 1-D and 128 per range in 2-D keep the grid at the
    # defaults' size.
    "fallback_cells_1d": 1024,
    "fallback_cells_2d": 128,
    # Until the first success, sample the Fitness Gaussian itself (as the peers are seeded
    # from it): on the 2-D Table I task, Measure 1 falls from a median of 23 to 17.
    "fitness_prior_cov_scale": 1.0,
    # Every other parameter (launch speed; in 4-D the joints) gets a mixture of its own, whose
    # predicted hits join the density's tilt: a worn robot may need a harder launch too.
    "track_every_axis": 1.0,
    # From the second robot trial on, each trial at the best point of a posterior over whole
    # stories of the wear (learning/wear_hypotheses.py): over the five tuned wear models it
    # scored about 0.9 of 10 more than sampling the tilted density (docs/learning.md).
    "track_plan": 1.0,
}


_log = logging.getLogger(__name__)


class LearningSetupError(ValueError):
    """Settings or initial data that cannot start a run, explained in words."""


@dataclass(frozen=True)
class ParameterSpace:
    """How a learner's point maps to a scripted trial (speed, ΔT, θ1, θ2)."""

    dims: str
    fixed_speed: float
    theta1_deg: float = HITTING_THETA1_DEG
    theta2_deg: float = HITTING_THETA2_DEG
    limits: JointLimits = field(default_factory=JointLimits)

    def __post_init__(self) -> None:
        if self.dims not in DIMS_CHOICES:
            raise LearningSetupError(
                f"dims must be one of {', '.join(DIMS_CHOICES)}, not {self.dims!r}"
            )

    @property
    def names(self) -> tuple[str, ...]:
        return {
            "delay": ("delay_ms",),
            "delay,speed": ("delay_ms", "speed"),
            "all": ("delay_ms", "speed", "theta1_deg", "theta2_deg"),
        }[self.dims]

    @property
    def dim(self) -> int:
        return len(self.names)

    @property
    def bounds(self) -> tuple[tuple[float, float], ...]:
        lim = self.limits
        box = {
            "delay_ms": DELAY_RANGE_MS,
            "speed": SPEED_RANGE,
            "theta1_deg": (lim.theta1_min_deg, lim.theta1_max_deg),
            "theta2_deg": (lim.theta2_min_deg, lim.theta2_max_deg),
        }
        return tuple(box[n] for n in self.names)

    def to_trial(self, x: Sequence[float]) -> tuple[float, float, float, float]:
        """(speed, delay_ms, theta1_deg, theta2_deg) for a point of the learner."""
        values = dict(zip(self.names, (float(v) for v in x), strict=True))
        return (
            values.get("speed", self.fixed_speed),
            values["delay_ms"],
            values.get("theta1_deg", self.theta1_deg),
            values.get("theta2_deg", self.theta2_deg),
        )

    def from_trial(
        self, speed: float, delay_ms: float, theta1_deg: float, theta2_deg: float
    ) -> tuple[float, ...]:
        values = {
            "speed": speed,
            "delay_ms": delay_ms,
            "theta1_deg": theta1_deg,
            "theta2_deg": theta2_deg,
        }
        return tuple(float(values[n]) for n in self.names)

    def fitness(self) -> FitnessGaussian:
        """The Table I Fitness Gaussian over this space (section II.F)."""
        if self.dim <= 2:
            return table1_fitness(self.dim)
        return FitnessGaussian.from_mean_sd(
            [TABLE1_DELAY_MEAN_MS, TABLE1_SPEED_MEAN, HITTING_THETA1_DEG, HITTING_THETA2_DEG],
            [TABLE1_DELAY_SD_MS, TABLE1_SPEED_SD, THETA_SD_DEG, THETA_SD_DEG],
        )


@dataclass(frozen=True)
class LearnSettings:
    """Everything that defines a run; stored in the session so it can be resumed/replayed.

    ``init_sessions`` names the recorded sessions for ``init`` "human" (the first ``n_init``
    usable trials) or "sessions" (all their trials). ``fixed_speed`` None in 1-D means the
    mean speed of the successful demonstrations (Table I's 0.91 without any). ``options``
    overrides `MultiDonutOptions` fields by name.
    """

    dims: str = "delay"
    init: str = "random"
    init_sessions: tuple[str, ...] = ()
    n_init: int = 5
    oracle: str = OutcomeSource.FITNESS_THEN_ROBOT.value
    n_trials: int | None = 10
    n_successes: int | None = None
    seed: int = 0
    fixed_speed: float | None = None
    max_training_trials: int = 2000
    trial_timeout_s: float = 5.0
    options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.dims not in DIMS_CHOICES:
            raise LearningSetupError(
                f"dims must be one of {', '.join(DIMS_CHOICES)}, not {self.dims!r}"
            )
        if self.init not in INIT_CHOICES:
            raise LearningSetupError(
                f"init must be one of {', '.join(INIT_CHOICES)}, not {self.init!r}"
            )
        if self.init != "random" and not self.init_sessions:
            raise LearningSetupError(f"init {self.init!r} needs at least one session id")
        try:
            OutcomeSource(self.oracle)
        except ValueError:
            choices = ", ".join(s.value for s in OutcomeSource)
            raise LearningSetupError(
                f"oracle must be one of {choices}, not {self.oracle!r}"
            ) from None
        if self.n_init < 1:
            raise LearningSetupError("n_init must be at least 1")
        if self.n_trials is None and self.n_successes is None:
            raise LearningSetupError("give a stop condition: a number of trials or successes")
        for name in ("n_trials", "n_successes"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise LearningSetupError(f"{name} must be at least 1, not {value}")
        if self.fixed_speed is not None and not 0.0 <= self.fixed_speed <= 1.0:
            raise LearningSetupError(f"fixed speed must be in [0, 1], not {self.fixed_speed}")
        known = {f.name for f in fields(MultiDonutOptions)}
        unknown = set(self.options) - known
        if unknown:
            raise LearningSetupError(f"unknown learner option(s): {', '.join(sorted(unknown))}")
        object.__setattr__(self, "init_sessions", tuple(self.init_sessions))
        object.__setattr__(self, "options", dict(self.options))

    @property
    def source(self) -> OutcomeSource:
        return OutcomeSource(self.oracle)

    def learner_options(self) -> MultiDonutOptions:
        try:
            options = MultiDonutOptions(**self.options)
        except (TypeError, ValueError) as exc:
            raise LearningSetupError(f"learner options: {exc}") from None
        n_dims = self.dims.count(",") + 1 if self.dims != "all" else 4
        if options.drift_axis >= n_dims:
            raise LearningSetupError(
                f"learner options: drift_axis {options.drift_axis} names no parameter of "
                f"--dims {self.dims} (use 0 to {n_dims - 1})"
            )
        return options

    def run_settings(self) -> RunSettings:
        return RunSettings(
            source=self.source,
            n_trials=self.n_trials,
            n_successes=self.n_successes,
            max_training_trials=self.max_training_trials,
        )

    def to_json(self) -> dict[str, Any]:
        data = asdict(self)
        data["init_sessions"] = list(self.init_sessions)
        data["options"] = dict(self.options)
        return data

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> LearnSettings:
        known = {f.name for f in fields(cls)}
        try:
            values = {k: v for k, v in data.items() if k in known}
            values["init_sessions"] = tuple(values.get("init_sessions", ()))
            return cls(**values)
        except TypeError as exc:
            raise LearningSetupError(f"stored learner settings unusable: {exc}") from None


# ---------------------------------------------------------------------- set-up
def demonstrations(
    store: SessionStore, session_ids: Sequence[str]
) -> list[tuple[TrialRecord, str]]:
    """Usable trials (decided, not discarded, every value known: `trial_values`) of the
    named sessions, in order, with labels."""
    found = []
    for session_id in session_ids:
        if not store.exists(session_id):
            raise LearningSetupError(f"there is no session {session_id!r} in {store.root}")
        session = store.load(session_id)
        for t in session.trials:
            if not t.discarded and t.outcome in ("hit", "miss") and trial_values(t) is not None:
                found.append((t, f"{session_id} trial {t.trial_index}"))
    if not found:
        raise LearningSetupError(
            f"session(s) {', '.join(session_ids)} hold no decided trials to start from"
        )
    return found


#: Where a row keeps what was commanded or aimed at, by the field that may be empty.
_COMMANDED_KEYS = {
    "speed": "commanded_speed",
    "delay_ms": "commanded_delay_ms",
    "theta1_deg": "aim_theta1_deg",
    "theta2_deg": "aim_theta2_deg",
}


def trial_values(record: TrialRecord) -> tuple[float, float, float, float] | None:
    """(speed, ΔT, θ1, θ2) of a recorded trial as a demonstration: what the robot did, and
    where it did not strike, what was commanded or aimed at (``extra``); None when a value
    is not known at all (e.g. a volunteer who never struck)."""
    out = []
    for name, key in _COMMANDED_KEYS.items():
        value = _finite(getattr(record, name))
        if value is None:
            value = _finite(record.extra.get(key))
        if value is None:
            return None
        out.append(value)
    return out[0], out[1], out[2], out[3]


def _finite(value: Any) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def plan(
    settings: LearnSettings, store: SessionStore | None = None
) -> tuple[ParameterSpace, list[InitialPoint]]:
    """The parameter space and the initial points a run of these settings starts from."""
    demos: list[tuple[TrialRecord, str]] = []
    if settings.init != "random":
        if store is None:
            raise LearningSetupError("starting from sessions needs the sessions folder")
        demos = demonstrations(store, settings.init_sessions)
        if settings.init == "human":
            demos = demos[: settings.n_init]
    speed = settings.fixed_speed
    if speed is None:
        hits = [v[0] for t, _ in demos if t.outcome == "hit" and (v := trial_values(t))]
        speed = float(np.mean(hits)) if hits else TABLE1_SPEED_MEAN
    space = ParameterSpace(settings.dims, fixed_speed=speed)
    # Recorded outcomes are robot outcomes: with the Fitness Gaussian deciding, it judges the
    # demonstrations too (as Algorithm 1 does); on the robot they count as recorded.
    keep_outcome = settings.source is OutcomeSource.ROBOT
    if demos:
        lo = np.array([b[0] for b in space.bounds])
        hi = np.array([b[1] for b in space.bounds])
        init = []
        for t, label in demos:
            values = trial_values(t)
            assert values is not None  # `demonstrations` keeps only trials with all four
            x = np.clip(space.from_trial(*values), lo, hi)
            init.append(
                InitialPoint(
                    x=tuple(float(v) for v in x),
                    success=(t.outcome == "hit") if keep_outcome else None,
                    label=label,
                )
            )
        return space, init
    # A generator of its own, so the learner's stream stays that of MultiDonut(seed).
    rng = np.random.default_rng([settings.seed, 5])
    lo = np.array([b[0] for b in space.bounds])
    width = np.array([b[1] - b[0] for b in space.bounds])
    init = [
        InitialPoint(x=tuple(float(v) for v in lo + rng.random(space.dim) * width), label="random")
        for _ in range(settings.n_init)
    ]
    return space, init


def build_learner(settings: LearnSettings, space: ParameterSpace) -> MultiDonut:
    return MultiDonut(
        space.bounds,
        fitness=space.fitness(),
        seed=settings.seed,
        options=settings.learner_options(),
    )


# ---------------------------------------------------------------------- robot and storage
class RobotExecutor:
    """Runs a learner's point as a scripted trial on a robot (`Robot.run_trial`)."""

    def __init__(
        self,
        robot: Robot,
        space: ParameterSpace,
        timeout_s: float = 5.0,
        reconnect_wait_s: float = RECONNECT_WAIT_S,
    ) -> None:
        self.robot = robot
        self.space = space
        self.timeout_s = timeout_s
        self.reconnect_wait_s = reconnect_wait_s

    def _wait_for_link(self) -> None:
        """After a cut the driver reconnects by itself: give it the time to, rather than
        spending the run's retries on a link that is coming back."""
        end = time.monotonic() + self.reconnect_wait_s
        while not self.robot.is_connected and time.monotonic() < end:
            time.sleep(0.05)

    def __call__(self, x: np.ndarray) -> Execution:
        speed, delay_ms, theta1, theta2 = self.space.to_trial(list(x))
        self._wait_for_link()
        started = utc_now_iso()
        try:
            result = self.robot.run_trial(speed, delay_ms, theta1, theta2, self.timeout_s)
        except RobotError as exc:
            if exc.refusal:
                # A refusal did nothing on the robot (docs/protocol.md): no row, run it again.
                return Execution(None, exc.message, is_started=False, refusal=exc.refusal)
            # run_trial reports faults as aborted; be safe anyway, and claim nothing about
            # what the robot did (the ball may have gone).
            nan = math.nan
            result = TrialResult(
                0, nan, nan, nan, nan, "aborted", "none", exc.message,
                commanded_speed=speed, commanded_delay_ms=delay_ms,
                commanded_theta1_deg=theta1, commanded_theta2_deg=theta2,
            )  # fmt: skip
        if not result.is_started:
            return Execution(
                None,
                result.reason or "the robot refused the trial",
                is_started=False,
                refusal=result.refusal or "REFUSED",
            )
        info = {
            "started_at": started,
            "ended_at": utc_now_iso(),
            # What the robot reported it did: nan where it did not (no launch, no strike).
            "speed": result.speed,
            "delay_ms": result.delay_ms,
            "theta1_deg": result.theta1_deg,
            "theta2_deg": result.theta2_deg,
            # What was sent (the driver's clamped and rounded values), the point if unknown.
            "commanded_speed": _known_or(result.commanded_speed, speed),
            "commanded_delay_ms": _known_or(result.commanded_delay_ms, delay_ms),
            "aim_theta1_deg": _known_or(result.commanded_theta1_deg, theta1),
            "aim_theta2_deg": _known_or(result.commanded_theta2_deg, theta2),
            "outcome_source": result.outcome_source,
            "robot_trial_id": result.trial_id,
            "t_launch_ms": result.t_launch_ms,
            "t_strike_ms": result.t_strike_ms,
        }
        if result.outcome == "aborted":
            return Execution(None, result.reason or "the robot aborted the trial", info)
        if result.outcome == "unknown":
            # No hit sensor: the robot cannot judge the trial, and it is not a miss.
            return Execution(None, NO_SENSOR_WORDS, info)
        return Execution(result.outcome == "hit", result.reason, info)


def _known_or(value: float | None, default: float) -> float:
    return float(value) if value is not None and math.isfinite(value) else float(default)


#: Keys of a robot trial's `Execution.info` copied into the row's `extra` when known.
ROBOT_EXTRA_KEYS = (
    "commanded_speed",
    "commanded_delay_ms",
    "aim_theta1_deg",
    "aim_theta2_deg",
    "t_launch_ms",
    "t_strike_ms",
    "robot_trial_id",
)


class SessionRecorder:
    """Writes every trial of a run to a session (the commit point of each trial).

    A robot trial's row holds what the robot reported it did: its speed (nan, stored as
    null, when nothing was launched), and its ΔT and strike angles (nan when there was no
    strike). What was commanded goes beside them in ``extra`` (`ROBOT_EXTRA_KEYS`); the
    learner's own point is ``extra["x"]``. A Fitness Gaussian trial ran nowhere: its row
    holds the point (docs/data-format.md).
    """

    def __init__(self, writer: SessionWriter, space: ParameterSpace) -> None:
        self.writer = writer
        self.space = space

    def __call__(self, event: TrialEvent) -> None:
        info = dict(event.info)
        speed, delay_ms, theta1, theta2 = self.space.to_trial(event.x)
        now = utc_now_iso()
        if event.phase is Phase.FITNESS or "outcome_source" not in info:
            source = "fitness" if event.phase is Phase.FITNESS else "sensor"
        else:
            source = str(info["outcome_source"])
        outcome = "aborted" if event.success is None else ("hit" if event.success else "miss")
        if outcome == "aborted":
            source = "none"
        elif source == "none":
            source = "sensor"
        extra: dict[str, Any] = {
            "x": list(event.x),
            "phase": event.phase.value,
            "is_init": event.is_init,
            "stage": event.stage.value,
            "run_index": event.index,
        }
        if event.label:
            extra["label"] = event.label
        if "robot_trial_id" in info:  # ran on the robot: its report is the row
            speed, delay_ms, theta1, theta2 = (
                float(info[k]) for k in ("speed", "delay_ms", "theta1_deg", "theta2_deg")
            )
            for key in ROBOT_EXTRA_KEYS:
                if info.get(key) is not None:
                    extra[key] = info[key]
        record = self.writer.append_trial(
            started_at=info.get("started_at", now),
            ended_at=info.get("ended_at", now),
            speed=speed,
            delay_ms=delay_ms,
            theta1_deg=theta1,
            theta2_deg=theta2,
            outcome=outcome,
            outcome_source=source,
            fitness=event.fitness,
            reason=event.reason if outcome == "aborted" else "",
            extra=extra,
        )
        # The window's runs and `learn` both come through here: one line per committed trial.
        _log.info(
            "learning session %s: trial %d (%s%s) %s%s",
            self.writer.session_id,
            record.trial_index,
            event.phase.value,
            ", initial point" if event.is_init else "",
            outcome,
            f": {event.reason}" if outcome == "aborted" and event.reason else "",
        )


def event_from_record(record: TrialRecord) -> TrialEvent:
    """The run-loop event a session row stands for (inverse of `SessionRecorder`)."""
    extra = record.extra
    if "x" not in extra or "phase" not in extra:
        raise LearningSetupError(
            f"trial {record.trial_index} was not written by a learning run (no learner point)"
        )
    return TrialEvent(
        index=int(extra.get("run_index", record.trial_index)),
        x=tuple(float(v) for v in extra["x"]),
        phase=Phase(extra["phase"]),
        is_init=bool(extra.get("is_init", False)),
        success=None if record.outcome == "aborted" else record.outcome == "hit",
        fitness=record.fitness,
        stage=Stage(extra.get("stage", Stage.EMPTY.value)),
        reason=record.reason,
        label=str(extra.get("label", "")),
    )


# ---------------------------------------------------------------------- the session
class LearningSession:
    """A `LearningRun` whose robot trials run on ``robot`` and whose trials go to a session.

    ``start()`` creates the session; ``resume(store, id)`` reopens one left open (a crash, a
    stop) and replays it exactly before continuing. Iterate ``steps()`` for snapshots; the
    session is closed when the run finishes or is stopped, and left open (resumable) if the
    run is abandoned part-way (a fault, an exception, a kill).
    """

    def __init__(
        self,
        settings: LearnSettings,
        space: ParameterSpace,
        init: Sequence[InitialPoint],
        writer: SessionWriter | None,
        robot: Robot | None,
        *,
        history: Sequence[TrialEvent] = (),
        control: RunControl | None = None,
    ) -> None:
        self.settings = settings
        self.space = space
        self.writer = writer
        self.robot = robot
        self.executor = (
            RobotExecutor(robot, space, settings.trial_timeout_s) if robot is not None else None
        )
        check_robot(settings, robot, check_estop=False)
        self.md = build_learner(settings, space)
        self.run = LearningRun(
            self.md,
            settings.run_settings(),
            execute=self.executor,
            record=SessionRecorder(writer, space) if writer is not None else None,
            init=init,
            history=history,
            control=control,
        )
        self.last: RunSnapshot | None = None
        if writer is not None:
            _log.info(
                "learning session %s %s: oracle %s, dims %s, seed %d, robot %s",
                writer.session_id,
                "resumed" if history else "started",
                settings.oracle,
                settings.dims,
                settings.seed,
                "none" if robot is None or robot.identity is None else robot.identity.serial_number,
            )

    @property
    def session_id(self) -> str | None:
        return None if self.writer is None else self.writer.session_id

    @property
    def control(self) -> RunControl:
        return self.run.control

    @classmethod
    def start(
        cls,
        settings: LearnSettings,
        store: SessionStore | None,
        robot: Robot | None = None,
        *,
        session_id: str | None = None,
        operator: str = "",
        notes: str = "",
        config: Mapping[str, Any] | None = None,
        control: RunControl | None = None,
        synthetic: bool | None = None,
    ) -> LearningSession:
        """Plan the run and create its session (None ``store``: run without recording).

        ``synthetic`` marks data that no real robot produced; by default a run is synthetic
        when no robot judged it or the robot says it is a simulator (`is_simulated_robot`)."""
        # Every refusal comes before the session exists: a refused run leaves nothing behind
        # (not an empty session that `sessions list` would report as a crash).
        check_robot(settings, robot)
        space, init = plan(settings, store)
        if robot is not None and robot.identity is not None:
            space = replace(space, limits=robot.identity.limits)
        build_learner(settings, space)  # refuses unusable learner options in words
        writer = None
        if store is not None:
            identity = robot.identity if robot is not None else None
            if session_id is None:
                base = new_session_id("learning", f"{settings.oracle}-seed{settings.seed}")
                session_id, n = base, 1
                while store.exists(session_id):  # two runs started within the same second
                    n += 1
                    session_id = f"{base}-{n}"
            meta = SessionMeta(
                session_id=session_id,
                kind="learning",
                operator=operator,
                notes=notes,
                app_version=__version__,
                robot=_identity_dict(identity),
                config=dict(config or {}),
                rng_seed=settings.seed,
                synthetic=(
                    synthetic
                    if synthetic is not None
                    else settings.source is OutcomeSource.FITNESS
                    or identity is None
                    or is_simulated_robot(identity)
                ),
                extra={
                    META_KEY: {
                        "settings": settings.to_json(),
                        "space": {"dims": space.dims, "fixed_speed": space.fixed_speed},
                        "init": [[list(p.x), p.success, p.label] for p in init],
                        "options": asdict(settings.learner_options()),
                        "bounds": [list(b) for b in space.bounds],
                    }
                },
            )
            writer = store.create(meta)
        try:
            return cls(settings, space, init, writer, robot, control=control)
        except BaseException:
            if writer is not None:
                writer.release()
            raise

    @classmethod
    def resume(
        cls,
        store: SessionStore,
        session_id: str,
        robot: Robot | None = None,
        *,
        n_trials: int | None = None,
        n_successes: int | None = None,
        control: RunControl | None = None,
    ) -> LearningSession:
        """Reopen a learning session and continue it where its last committed trial ended."""
        loaded = store.load(session_id)
        if loaded.meta is None:
            raise LearningSetupError(
                f"session {session_id} cannot be resumed: " + "; ".join(loaded.problems)
            )
        stored = loaded.meta.extra.get(META_KEY)
        if loaded.meta.kind != "learning" or not isinstance(stored, Mapping):
            raise LearningSetupError(f"session {session_id} is not a learning run")
        settings = LearnSettings.from_json(stored["settings"])
        if n_trials is not None or n_successes is not None:
            settings = replace(settings, n_trials=n_trials, n_successes=n_successes)
        space_data = stored.get("space", {})
        space = ParameterSpace(settings.dims, fixed_speed=float(space_data["fixed_speed"]))
        init = [
            InitialPoint(x=tuple(float(v) for v in x), success=s, label=str(label))
            for x, s, label in stored.get("init", [])
        ]
        history = [event_from_record(t) for t in loaded.trials]
        check_robot(settings, robot)
        writer = store.resume(session_id)
        try:
            return cls(settings, space, init, writer, robot, history=history, control=control)
        except BaseException:
            writer.release()
            raise

    def steps(self) -> Iterator[RunSnapshot]:
        """The run's snapshots; closes the session at a finish or stop, else leaves it open."""
        finished = False
        try:
            for snapshot in self.run.steps():
                self.last = snapshot
                if snapshot.is_done:
                    finished = True
                yield snapshot
        finally:
            if self.writer is not None and not self.writer.is_closed:
                try:
                    if finished:
                        self.writer.close()
                    else:
                        self.writer.release()
                except StorageError:
                    self.writer.release()
                last = self.last
                _log.info(
                    "learning session %s %s: %s, %d trials recorded",
                    self.writer.session_id,
                    "ended" if finished else "left open (resumable)",
                    "not started" if last is None else f"{last.status.value} ({last.message})",
                    0 if last is None else last.n_events,
                )

    def close(self) -> None:
        """Let go of the session without finishing it (stays open, resumable)."""
        if self.writer is not None and not self.writer.is_closed:
            self.writer.release()


class EstopLatchedError(LearningSetupError):
    """The robot's emergency stop is latched: nothing may move until the operator resets it."""


ESTOP_WORDS = "the emergency stop is latched; reset it and run again"


def check_robot(settings: LearnSettings, robot: Robot | None, *, check_estop: bool = True) -> None:
    """Refuse, in words, a robot these settings cannot run on: none, one without a hit
    sensor, or (``check_estop``) one whose emergency stop is latched (`EstopLatchedError`).
    A robot without the `trial` capability is fine: its driver runs a trial as LAUNCH plus
    a STRIKE it times itself (docs/protocol.md), which `trial_mode_words` names."""
    if settings.source is OutcomeSource.FITNESS:
        return
    if robot is None:
        raise LearningSetupError(f"oracle {settings.oracle} needs a robot")
    identity = robot.identity
    if identity is not None and not identity.has_hit_sensor:
        raise LearningSetupError(
            f"oracle {settings.oracle} needs the robot to judge its trials, but this robot "
            "has no hit sensor (its caps lack hit_sensor). Use --oracle fitness, or fit "
            "the sensor."
        )
    if check_estop and is_estop_latched(robot):
        raise EstopLatchedError(ESTOP_WORDS)


def is_estop_latched(robot: Robot) -> bool:
    """Whether the robot says its e-stop is latched (a state query, else the newest telemetry);
    False when it cannot tell (the driver then refuses motion itself).

    Asked, not read from telemetry: a STOP pressed just before Run is not in the last
    telemetry frame yet, and a run started then would make a session only to pause it."""
    state: RobotState | None
    try:
        state = robot.query_state()
    except RobotError:
        state = robot.latest_state()
    return state is not None and bool(state.is_estopped)


def trial_mode_words(identity: Any) -> str:
    """How this robot's trials run, for the log: TRIAL timed by the robot, or the driver's
    fallback of LAUNCH plus a STRIKE sent by the host when `trial` is not in its caps."""
    caps = getattr(identity, "capabilities", None)
    if caps is None:
        return "trials run as the robot driver chooses (TRIAL, or LAUNCH + STRIKE without trial)"
    if "trial" in caps:
        return "trials run as TRIAL commands, timed by the robot"
    return (
        "the robot lacks the trial capability: each trial runs as LAUNCH + STRIKE, the "
        "strike sent by this computer ΔT later (the robot measures the ΔT it executed)"
    )


def is_simulated_robot(identity: Any) -> bool:
    """The built-in simulator and the reference firmware's host build say so in their
    identity (serial `SIM-...`, firmware `sim-...`/`posix-...`)."""
    serial = str(getattr(identity, "serial_number", ""))
    firmware = str(getattr(identity, "firmware_version", ""))
    return serial.upper().startswith("SIM-") or firmware.startswith(("sim-", "posix-"))


def _identity_dict(identity: Any) -> dict[str, Any]:
    if identity is None:
        return {}
    data = asdict(identity)
    return data


__all__ = [
    "ADAPT_TO_WEAR_OPTIONS",
    "DIMS_CHOICES",
    "ESTOP_WORDS",
    "INIT_CHOICES",
    "EstopLatchedError",
    "LearnSettings",
    "LearningSession",
    "LearningSetupError",
    "ParameterSpace",
    "RobotExecutor",
    "RunStatus",
    "SessionRecorder",
    "build_learner",
    "check_robot",
    "demonstrations",
    "event_from_record",
    "is_estop_latched",
    "plan",
    "trial_mode_words",
    "trial_values",
]
