"""The headless learning run loop: a generator around `MultiDonut` ask/tell that yields a
`RunSnapshot` after every trial, with stop conditions, outcome sources sequenced as in section IV
of the paper, pause/step/stop flags and exact replay of a recorded run (numpy only, no I/O).

The caller hands in two callables: ``execute(x)`` runs a point (e.g. a scripted trial on a
robot) and ``record(event)`` stores a trial (e.g. in a session). Neither is imported here.
"""

from __future__ import annotations

import enum
import math
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robota_gui.learning.blas import one_blas_thread
from robota_gui.learning.metrics import measure1, measure2
from robota_gui.learning.multi_donut import MultiDonut, Stage


class OutcomeSource(enum.StrEnum):
    """Who decides whether a trial succeeded."""

    FITNESS = "fitness"  # the Fitness Gaussian: noise-free search (section II.F)
    ROBOT = "robot"  # each sample executed on the robot
    # Section IV: train on the Fitness Gaussian until the learner proposes a success, run that
    # point on the robot, then continue on the robot, updating from every outcome.
    FITNESS_THEN_ROBOT = "fitness-then-robot"


class Phase(enum.StrEnum):
    """Which outcome source the current trials use."""

    FITNESS = "fitness"
    ROBOT = "robot"


class RunStatus(enum.StrEnum):
    RUNNING = "running"  # a trial just finished and the next one follows
    PAUSED = "paused"  # waiting for resume / step (after "pause after this trial")
    FAULT = "fault"  # the robot aborted a trial: paused, the same point is retried on resume
    STOPPED = "stopped"  # stopped by the user before the stop condition
    FINISHED = "finished"  # the stop condition was reached (or training gave up)


#: The refusal of a robot whose emergency stop is latched (its ERR code, or the driver's own
#: when it sent nothing): the run waits for the operator instead of retrying.
ESTOP_REFUSAL = "ESTOP"


@dataclass(frozen=True)
class Execution:
    """What running a point gave: ``success`` True/False, or None when the trial was aborted
    (a robot fault; ``reason`` says why). ``info`` is handed to the recorder untouched.

    ``is_started`` False means the robot provably never ran the trial (it refused the
    command, ``refusal`` its code, or the driver sent nothing during an e-stop): nothing
    happened, so nothing is recorded and the point is run again.
    """

    success: bool | None
    reason: str = ""
    info: Mapping[str, Any] = field(default_factory=dict)
    is_started: bool = True
    refusal: str = ""


@dataclass(frozen=True)
class InitialPoint:
    """A point told before the first ask: a random start or a human demonstration.

    ``success`` None means "judge it with the first phase's outcome source" (the Fitness
    Gaussian, or a run on the robot); a recorded demonstration passes its recorded outcome.
    """

    x: tuple[float, ...]
    success: bool | None = None
    label: str = ""  # where it came from, e.g. "session S07 trial 3"


@dataclass(frozen=True)
class TrialEvent:
    """One finished trial, as handed to ``record`` and kept for replay.

    ``index`` counts every trial of the run from 1, initial points and aborted trials included;
    a trial the robot refused (`Execution.is_started` False) never happened and is no event.
    ``success`` is None for an aborted trial (not told to the learner). ``stage`` is the
    learner's stage when the point was chosen.
    """

    index: int
    x: tuple[float, ...]
    phase: Phase
    is_init: bool
    success: bool | None
    fitness: float | None
    stage: Stage
    reason: str = ""
    label: str = ""
    info: Mapping[str, Any] = field(default_factory=dict)

    @property
    def shows_wear(self) -> bool:
        """An outcome the robot gave during the run, so it shows the robot's wear (what
        `MultiDonut.tell` takes as ``wearing``); judgements and initial points do not."""
        return self.phase is Phase.ROBOT and not self.is_init


@dataclass(frozen=True)
class RunSettings:
    """Stop conditions and outcome source of a run.

    ``n_trials`` and ``n_successes`` count the trials of the final phase after initialisation
    (for fitness-then-robot: the robot trials); the run stops at whichever comes first. Aborted
    and refused trials count in neither. Training on the Fitness Gaussian gives up after
    ``max_training_trials`` without a success.
    """

    source: OutcomeSource = OutcomeSource.FITNESS
    n_trials: int | None = 100
    n_successes: int | None = None
    max_training_trials: int = 2000
    rolling_window: int = 10
    #: Aborted trials in a row that are recorded and run again before the run pauses with a
    #: fault (0: pause at the first). Transient faults (a link cut, a watchdog trip on a busy
    #: machine) then cost a recorded abort, not the run.
    n_abort_retries: int = 3
    #: Trials in a row the robot refused (never started, nothing recorded) before the run
    #: pauses with a fault: a BUSY or a rebooted robot's NO_SESSION passes, a robot that keeps
    #: refusing (RANGE, UNSUPPORTED) needs the operator. A latched e-stop pauses at once.
    n_refusals_to_fault: int = 3

    def __post_init__(self) -> None:
        if not isinstance(self.source, OutcomeSource):
            object.__setattr__(self, "source", OutcomeSource(self.source))
        if self.n_trials is None and self.n_successes is None:
            raise ValueError("give a stop condition: n_trials, n_successes or both")
        for name in ("n_trials", "n_successes"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ValueError(f"{name} must be at least 1, not {value}")
        if self.max_training_trials < 1 or self.rolling_window < 1:
            raise ValueError("max_training_trials and rolling_window must be at least 1")
        if self.n_abort_retries < 0:
            raise ValueError(f"n_abort_retries must be at least 0, not {self.n_abort_retries}")
        if self.n_refusals_to_fault < 1:
            raise ValueError(
                f"n_refusals_to_fault must be at least 1, not {self.n_refusals_to_fault}"
            )


@dataclass(frozen=True)
class RunSnapshot:
    """Progress after a trial; immutable, safe to hand to another thread.

    Counts: ``n_told``/``n_told_successes`` are everything the learner was told (initial
    points included: the paper's Measure 1 counts them); ``n_phase_trials`` and
    ``n_phase_successes`` count the current phase's trials after initialisation, the numbers
    the stop conditions use. ``next_point`` is the point that runs next (None when done).
    """

    status: RunStatus
    phase: Phase
    stage: Stage
    n_events: int  # trials recorded so far (aborted ones included)
    n_told: int
    n_told_successes: int
    n_phase_trials: int
    n_phase_successes: int
    n_aborted: int
    last_point: tuple[float, ...] | None
    last_success: bool | None
    next_point: tuple[float, ...] | None
    measure1: int | None
    measure2: float
    rolling_success_rate: float
    acceptance_rate: float
    last_sampler: str
    n_holes: int
    message: str = ""
    #: The robot's refusal code when the last trial was never started ("ESTOP": its
    #: emergency stop is latched); empty otherwise.
    refusal: str = ""
    n_refused: int = 0  # trials the robot refused (not recorded, their points run again)

    @property
    def is_done(self) -> bool:
        return self.status in (RunStatus.STOPPED, RunStatus.FINISHED)


class RunControl:
    """Thread-safe flags a GUI or a signal handler sets while a run goes on.

    ``pause()`` pauses after the trial in progress; ``step()`` lets one more trial run, then
    pauses; ``resume()`` runs on; ``stop()`` ends the run before the next trial (a trial in
    progress on the robot always finishes and is recorded: its launch cannot be undone).
    """

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._is_paused = False
        self._is_stopped = False
        self._steps = 0

    @property
    def is_paused(self) -> bool:
        with self._cond:
            return self._is_paused and self._steps == 0

    @property
    def is_stop_requested(self) -> bool:
        with self._cond:
            return self._is_stopped

    def pause(self) -> None:
        with self._cond:
            self._is_paused = True
            self._steps = 0
            self._cond.notify_all()

    def resume(self) -> None:
        with self._cond:
            self._is_paused = False
            self._steps = 0
            self._cond.notify_all()

    def step(self) -> None:
        with self._cond:
            self._is_paused = True
            self._steps = 1
            self._cond.notify_all()

    def stop(self) -> None:
        with self._cond:
            self._is_stopped = True
            self._cond.notify_all()

    def may_start_trial(self) -> bool:
        """True if a trial may start now (consumes a single step's permission)."""
        with self._cond:
            if self._is_stopped:
                return False
            if self._steps > 0:
                self._steps -= 1
                return True
            return not self._is_paused

    def wait_runnable(self, timeout_s: float | None = None) -> bool:
        """Block until a trial may start or stop was asked; False on timeout."""
        with self._cond:
            return self._cond.wait_for(
                lambda: self._is_stopped or not self._is_paused or self._steps > 0, timeout_s
            )


class ReplayMismatch(ValueError):
    """A recorded run cannot be replayed exactly (other seed, options or learner version)."""


class LearningRun:
    """One run of a `MultiDonut`: initialisation, then ask / execute / tell until a stop.

    ``execute(x)`` is called only in the robot phase and returns an `Execution`; in the
    fitness phase the learner's Fitness Gaussian decides. ``record(event)`` is called once per
    trial, before the learner is told (so a crash never loses a told trial). ``history``
    (events of an earlier, interrupted run of the same settings and seed) is replayed first:
    the learner re-asks each recorded point, which restores its random generator exactly, and
    is told the recorded outcome; a point that differs raises `ReplayMismatch`.
    """

    def __init__(
        self,
        md: MultiDonut,
        settings: RunSettings,
        *,
        execute: Callable[[NDArray[np.float64]], Execution] | None = None,
        record: Callable[[TrialEvent], None] | None = None,
        init: Sequence[InitialPoint] = (),
        history: Iterable[TrialEvent] = (),
        control: RunControl | None = None,
    ) -> None:
        if settings.source is not OutcomeSource.ROBOT and md.fitness is None:
            raise ValueError(f"outcome source {settings.source} needs a learner with a fitness")
        if settings.source is not OutcomeSource.FITNESS and execute is None:
            raise ValueError(f"outcome source {settings.source} needs an execute callable")
        # The learner's products are small: BLAS's own threads only took CPU from the window
        # (and, in `learn`, from the simulator). Set once per process, a no-op after that.
        one_blas_thread()
        self.md = md
        self.settings = settings
        self.control = control if control is not None else RunControl()
        self._execute = execute
        self._record = record
        self._init = list(init)
        self._history = list(history)
        self._phase = Phase.ROBOT if settings.source is OutcomeSource.ROBOT else Phase.FITNESS
        self._events: list[TrialEvent] = []
        self._outcomes: list[bool] = []
        self._n_aborts_in_row = 0
        self._n_refusals_in_row = 0
        self._n_refused = 0
        self._refused = Execution(None, is_started=False)  # the last refused execution
        self._n_phase_trials = 0
        self._n_phase_successes = 0
        self._n_training_trials = 0
        self._n_aborted = 0
        self._pending: NDArray[np.float64] | None = None
        self._pending_stage = Stage.EMPTY
        self._init_point: NDArray[np.float64] | None = None  # an initial point being run
        self._last: TrialEvent | None = None
        self._done = False

    # ------------------------------------------------------------------ state
    @property
    def phase(self) -> Phase:
        return self._phase

    @property
    def events(self) -> tuple[TrialEvent, ...]:
        return tuple(self._events)

    def events_since(self, n: int) -> list[TrialEvent]:
        """Events after the first ``n`` (cheap; for a display that follows the run)."""
        return self._events[n:]

    @property
    def pending_point(self) -> NDArray[np.float64] | None:
        return None if self._pending is None else self._pending.copy()

    def snapshot(self, status: RunStatus, message: str = "", refusal: str = "") -> RunSnapshot:
        md = self.md
        outcomes = self._outcomes
        window = outcomes[-self.settings.rolling_window :]
        last = self._last
        next_point = self._pending if self._pending is not None else self._init_point
        return RunSnapshot(
            status=status,
            phase=self._phase,
            stage=md.stage,
            n_events=len(self._events),
            n_told=len(outcomes),
            n_told_successes=sum(outcomes),
            n_phase_trials=self._n_phase_trials,
            n_phase_successes=self._n_phase_successes,
            n_aborted=self._n_aborted,
            last_point=None if last is None else last.x,
            last_success=None if last is None else last.success,
            next_point=_tup(next_point) if next_point is not None else None,
            measure1=measure1(outcomes) if outcomes else None,
            measure2=measure2(outcomes) if outcomes else math.nan,
            rolling_success_rate=float(np.mean(window)) if window else math.nan,
            acceptance_rate=float(md.acceptance_rate),
            last_sampler=md.last_sampler,
            n_holes=md.n_holes,
            message=message,
            refusal=refusal,
            n_refused=self._n_refused,
        )

    # ------------------------------------------------------------------ the loop
    def steps(self) -> Iterator[RunSnapshot]:
        """Run; yields a snapshot after each trial and whenever the run pauses or ends.

        After a PAUSED or FAULT snapshot the caller waits (``control.wait_runnable()``) and
        then asks for the next snapshot; closing the generator ends the run between trials.
        """
        if self._done:
            return
        yield from self._replay()
        yield from self._initialise()
        if self._done:
            return
        if self._finished_message() is not None:
            self._done = True
            yield self.snapshot(RunStatus.FINISHED, self._finished_message() or "")
            return
        while True:
            if self._pending is None:
                self._ask()
            yield from self._until_runnable()
            if self._done:
                return
            assert self._pending is not None
            event = self._run_point(self._pending, self._pending_stage, is_init=False)
            if event is None:
                # The robot never ran it: nothing is on record, the same point runs again.
                yield from self._after_refusal()
                continue
            self._n_refusals_in_row = 0
            if event.success is None:
                # The robot gave no outcome: the same point runs again (after a pause, once
                # aborts keep coming).
                yield from self._after_abort(event)
                continue
            self._n_aborts_in_row = 0
            self._pending = None
            self._after_outcome(event)
            message = self._finished_message()
            if message is not None:
                self._done = True
                yield self.snapshot(RunStatus.FINISHED, message)
                return
            if self._pending is None:
                self._ask()
            yield self.snapshot(RunStatus.RUNNING)

    def run(self) -> RunSnapshot:
        """Run to the end without pausing (a fault ends it); returns the last snapshot."""
        last = None
        for last in self.steps():
            if last.status is RunStatus.FAULT:
                break
        assert last is not None
        return last

    # ------------------------------------------------------------------ internals
    def _after_abort(self, event: TrialEvent) -> Iterator[RunSnapshot]:
        """An aborted trial is on record; run its point again, or pause once too many aborts
        came in a row."""
        self._n_aborts_in_row += 1
        if self._n_aborts_in_row > self.settings.n_abort_retries:
            self._n_aborts_in_row = 0
            self.control.pause()
            yield self.snapshot(RunStatus.FAULT, f"trial aborted: {event.reason}")
        else:
            yield self.snapshot(
                RunStatus.RUNNING, f"trial aborted ({event.reason}); running it again"
            )

    def _after_refusal(self) -> Iterator[RunSnapshot]:
        """The robot refused the trial (nothing happened, nothing recorded): run its point
        again, or pause at a latched e-stop or once refusals keep coming."""
        refused = self._refused
        code = refused.refusal or "refused"
        reason = refused.reason or f"the robot refused the trial ({code})"
        self._n_refused += 1
        self._n_refusals_in_row += 1
        if code == ESTOP_REFUSAL:
            # Never retried into a latched stop: the operator resets it, then continues.
            self._n_refusals_in_row = 0
            self.control.pause()
            yield self.snapshot(
                RunStatus.FAULT, f"the emergency stop is latched: {reason}", refusal=code
            )
        elif self._n_refusals_in_row >= self.settings.n_refusals_to_fault:
            n, self._n_refusals_in_row = self._n_refusals_in_row, 0
            self.control.pause()
            yield self.snapshot(
                RunStatus.FAULT,
                f"the robot refused {n} trials in a row, none started: {reason}",
                refusal=code,
            )
        else:
            yield self.snapshot(
                RunStatus.RUNNING, f"trial not started ({reason}); running it again", code
            )

    def _ask(self) -> None:
        self._pending_stage = self.md.stage
        self._pending = self.md.ask()

    def _until_runnable(self) -> Iterator[RunSnapshot]:
        """Yield PAUSED until a trial may start; on a stop, yield STOPPED and mark the run done."""
        while not self.control.may_start_trial():
            if self.control.is_stop_requested:
                self._done = True
                yield self.snapshot(RunStatus.STOPPED, "stopped by the operator")
                return
            yield self.snapshot(RunStatus.PAUSED, "paused")

    def _initialise(self) -> Iterator[RunSnapshot]:
        n_done = sum(1 for e in self._events if e.is_init and e.success is not None)
        for point in self._init[n_done:]:
            x = np.asarray(point.x, dtype=float)
            if point.success is not None:
                stage = self.md.stage
                event = self._make_event(
                    x, self._phase, True, point.success, "", point.label, {}, stage
                )
                self._commit(event)
            elif self._phase is Phase.FITNESS:
                judged = self._run_point(x, self.md.stage, is_init=True, label=point.label)
                assert judged is not None  # the Fitness Gaussian never refuses
                event = judged
            else:
                self._init_point = x
                while True:
                    yield from self._until_runnable()
                    if self._done:
                        return
                    attempt = self._run_point(x, self.md.stage, is_init=True, label=point.label)
                    if attempt is None:
                        yield from self._after_refusal()
                        continue
                    event = attempt
                    self._n_refusals_in_row = 0
                    if event.success is not None:
                        self._n_aborts_in_row = 0
                        break
                    yield from self._after_abort(event)
                self._init_point = None
            self._tell(event)
        if self._init[n_done:]:
            yield self.snapshot(RunStatus.RUNNING, "initialised")

    def _run_point(
        self, x: NDArray[np.float64], stage: Stage, *, is_init: bool, label: str = ""
    ) -> TrialEvent | None:
        """The trial of ``x``, committed; None when the robot never started it (nothing is
        recorded, ``self._refused`` says why)."""
        if self._phase is Phase.FITNESS:
            fg = self.md.fitness
            assert fg is not None
            success: bool | None = bool(fg.is_success(x)[0])
            reason, info = "", {}
        else:
            assert self._execute is not None
            result = self._execute(x.copy())
            if not result.is_started:
                self._refused = result
                return None
            success, reason, info = result.success, result.reason, dict(result.info)
            if success is None and not reason:
                reason = "aborted"
        event = self._make_event(x, self._phase, is_init, success, reason, label, info, stage)
        self._commit(event)
        return event

    def _make_event(
        self,
        x: NDArray[np.float64],
        phase: Phase,
        is_init: bool,
        success: bool | None,
        reason: str,
        label: str,
        info: Mapping[str, Any],
        stage: Stage,
    ) -> TrialEvent:
        fg = self.md.fitness
        return TrialEvent(
            index=len(self._events) + 1,
            x=_tup(x),
            phase=phase,
            is_init=is_init,
            success=None if success is None else bool(success),
            fitness=None if fg is None else float(fg.fitness(x)[0]),
            stage=stage,
            reason=reason,
            label=label,
            info=info,
        )

    def _commit(self, event: TrialEvent) -> None:
        if self._record is not None:
            self._record(event)
        self._events.append(event)
        self._last = event
        if event.success is None:
            self._n_aborted += 1

    def _tell(self, event: TrialEvent) -> None:
        assert event.success is not None
        self.md.tell(np.asarray(event.x), event.success, wearing=event.shows_wear)
        self._outcomes.append(event.success)

    def _after_outcome(self, event: TrialEvent) -> None:
        """Tell the learner and move through the phases (section IV)."""
        self._tell(event)
        if event.phase is Phase.FITNESS:
            self._n_training_trials += 1
        if self.settings.source is OutcomeSource.FITNESS_THEN_ROBOT and (
            event.phase is Phase.FITNESS
        ):
            if event.success:
                # Run the point that just succeeded on the Fitness Gaussian on the robot next.
                self._phase = Phase.ROBOT
                self._pending = np.asarray(event.x, dtype=float)
                self._pending_stage = self.md.stage
                self._n_phase_trials = self._n_phase_successes = 0
            return
        self._n_phase_trials += 1
        self._n_phase_successes += int(event.success)

    def _finished_message(self) -> str | None:
        s = self.settings
        if (
            s.source is OutcomeSource.FITNESS_THEN_ROBOT
            and self._phase is Phase.FITNESS
            and self._n_training_trials >= s.max_training_trials
        ):
            return f"no success on the Fitness Gaussian in {s.max_training_trials} trials"
        if self._phase is Phase.FITNESS and s.source is OutcomeSource.FITNESS_THEN_ROBOT:
            return None
        if s.n_trials is not None and self._n_phase_trials >= s.n_trials:
            return f"{self._n_phase_trials} trials done"
        if s.n_successes is not None and self._n_phase_successes >= s.n_successes:
            return f"{self._n_phase_successes} successes reached"
        return None

    def _replay(self) -> Iterator[RunSnapshot]:
        if not self._history:
            return
        width = self.md.bounds_width
        for event in self._history:
            x = np.asarray(event.x, dtype=float)
            if event.is_init:
                self._events.append(event)
                self._last = event
                if event.success is None:
                    self._n_aborted += 1
                    continue
                self._tell(event)
                continue
            if self._pending is None:
                self._ask()
            assert self._pending is not None
            if not np.all(np.abs(self._pending - x) <= 1e-9 * width):
                raise ReplayMismatch(
                    f"trial {event.index}: the learner proposes {_tup(self._pending)} but the "
                    f"record has {event.x}; the run used other settings, seed or version"
                )
            self._phase = event.phase
            self._events.append(event)
            self._last = event
            if event.success is None:
                self._n_aborted += 1
                continue  # the same point was retried
            self._pending = None
            self._after_outcome(event)
        self._history = []
        yield self.snapshot(RunStatus.RUNNING, f"resumed after {len(self._events)} trials")


def _tup(x: ArrayLike) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(x, dtype=float).reshape(-1))
