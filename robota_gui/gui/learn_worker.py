"""`LearnWorker`: the QThread that runs a learning session (or the repeat baseline) off the GUI
thread. It publishes snapshots and trial events under a lock; the tab pulls them on its timer,
so the trial rate never drives the redraw rate.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from PySide6.QtCore import QThread, Signal

from robota_gui.experiments.baselines import run_repeat_baseline
from robota_gui.experiments.learning_session import (
    EstopLatchedError,
    LearningSession,
    LearnSettings,
    ParameterSpace,
)
from robota_gui.gui.worker_threads import FrameGate, lower_thread_priority
from robota_gui.learning.blas import one_blas_thread
from robota_gui.learning.run_loop import (
    ESTOP_REFUSAL,
    RunControl,
    RunSnapshot,
    RunStatus,
    TrialEvent,
)
from robota_gui.robot.interface import RobotError, RobotEvent

#: Who the arbiter sees driving the robot.
CONTROLLER_NAME = "Robot learns"
#: GIL switch interval during a fast run (seconds).
FAST_SWITCH_INTERVAL_S = 0.0002
#: Telemetry rate of the fast mode's private simulator (the heartbeat keeps the link alive).
FAST_TELEMETRY_HZ = 10


@dataclass(frozen=True)
class LearnRequest:
    """What to run. ``resume_id`` continues a session; ``baseline_point`` (with its space)
    makes this a "repeat the first success" run of ``n_baseline`` trials instead."""

    settings: LearnSettings | None = None
    resume_id: str | None = None
    fast: bool = False
    sim_seed: int = 0
    sim_wear_per_launch: float | None = None
    sim_wear_model: str = "slower-launches"
    pause_at_trial: int | None = None  # pause once this many phase trials are done
    baseline_point: tuple[float, ...] | None = None
    baseline_space: ParameterSpace | None = None
    n_baseline: int = 10
    baseline_of: str = ""


def fast_simulator_setup(request: LearnRequest) -> dict:
    """The robot section of a fast run's session: its private simulator, in the keys `learn`
    records for its built-in one (`learn --resume` reads them back)."""
    return {
        "port": "sim",
        "sim_seed": request.sim_seed,
        "sim_wear_per_launch": request.sim_wear_per_launch,
        "sim_realtime": False,
        "sim_wear_model": request.sim_wear_model,
    }


#: Shown while the run waits for the operator to reset a latched emergency stop.
ESTOP_PAUSE_WORDS = (
    "Emergency stop latched: run paused, nothing is sent to the robot and no trial is "
    "recorded. Reset STOP, then press Continue; the same point runs then."
)
ESTOP_RESET_WORDS = (
    "Emergency stop reset: press Continue to run on (the same point runs again). Resetting "
    "the stop never restarts the robot by itself."
)


def fault_advice(message: str, refusal: str = "") -> str:
    """What paused a run, and what to do, in words (`message` is the run loop's, e.g.
    "trial aborted: watchdog"; `refusal` the robot's code when it refused the trials)."""
    if refusal == ESTOP_REFUSAL:
        return ESTOP_PAUSE_WORDS
    if refusal:
        return (
            f"Robot refused, run paused: {message}. Nothing ran and nothing was recorded. "
            "Check the robot (the log has its words), then press Continue to try the same "
            "point again."
        )
    reason = message.removeprefix("trial aborted: ")
    head = f"Robot fault, run paused: {message}."
    if "watchdog" in reason:
        return (
            f"{head} The robot stopped its arms because this computer sent it nothing for "
            "longer than its watchdog allows, several trials in a row: the computer is too "
            "busy. Close other heavy programs (or lower their priority), then press Continue; "
            "the same point is run again."
        )
    if "estop" in reason or "emergency" in reason:
        return f"{head} Release the emergency stop (Reset STOP), then press Continue."
    if "link" in reason or "no result" in reason or "not started" in reason:
        return (
            f"{head} The robot link dropped several times in a row: check the cable and the "
            "robot's power (the status bar shows the link), then press Continue."
        )
    return f"{head} Check the robot, then press Continue; the same point is run again."


class LearnWorker(QThread):
    """Runs one `LearnRequest`. Thread-safe accessors: `snapshot()`, `events_since(n)`,
    `session_info()`, `message`, `error`. Control it through `control` (a `RunControl`)."""

    run_failed = Signal(str)

    def __init__(
        self, services, request: LearnRequest, parent=None, gate: FrameGate | None = None
    ) -> None:
        super().__init__(parent)
        self.services = services
        self.request = request
        #: Fast runs wait at this gate between trials while the window draws.
        self.gate = gate if (gate is not None and request.fast) else None
        self.control = RunControl()
        self._lock = threading.Lock()
        self._events: list[TrialEvent] = []
        self._snapshot: RunSnapshot | None = None
        self._info: tuple[LearnSettings, ParameterSpace, str | None] | None = None
        self._message = ""
        self._n_faults = 0  # FAULT snapshots so far (see `message_key`)
        self._alert = ""  # a robot event that paused the run, shown until it continues
        self._error = ""
        self.session: LearningSession | None = None  # read only after the thread finished
        self._leaving_open = threading.Event()

    # ------------------------------------------------------------------ thread-safe reads
    def snapshot(self) -> RunSnapshot | None:
        with self._lock:
            return self._snapshot

    def events_since(self, n: int) -> list[TrialEvent]:
        with self._lock:
            return self._events[n:]

    def session_info(self) -> tuple[LearnSettings, ParameterSpace, str | None] | None:
        with self._lock:
            return self._info

    @property
    def message(self) -> str:
        with self._lock:
            return self._message

    @property
    def message_key(self) -> tuple[int, str]:
        """(faults so far, message): a new fault is new words to show, even the same words
        again (Continue pressed into a latched e-stop)."""
        with self._lock:
            return self._n_faults, self._message

    @property
    def error(self) -> str:
        with self._lock:
            return self._error

    def _set_message(self, text: str) -> None:
        with self._lock:
            self._message = text

    def leave_open(self) -> None:
        """Any thread: end the run after the trial in flight without finishing its session,
        so it stays open and is offered for resume (the window is closing). A stop, instead,
        ends the session as stopped: closed with the window, a run was then not offered for
        resume, though `learn --resume` resumed it (issue 25)."""
        self._leaving_open.set()

    # ------------------------------------------------------------------ the thread
    def run(self) -> None:  # QThread override: runs on the worker thread
        sim = None
        own_robot = None
        unsubscribe: Callable[[], None] | None = None
        lease_taken = False
        arbiter = self.services.arbiter
        old_switch_s = sys.getswitchinterval()
        # Python hands the GIL over every 5 ms by default; a fast run would then make each
        # Qt-to-Python call of a redraw wait that long. Shorter slices keep the window fluid.
        if self.request.fast and old_switch_s > FAST_SWITCH_INTERVAL_S:
            sys.setswitchinterval(FAST_SWITCH_INTERVAL_S)
        if self.request.fast:
            one_blas_thread()  # done already at start-up and when the tab was built: a no-op
            # Before the private simulator and the serial reader start: they inherit it.
            lower_thread_priority()
        try:
            req = self.request
            needs_robot = req.baseline_point is not None or self._needs_robot()
            robot = None
            if needs_robot:
                if req.fast:
                    # Fast mode: a private simulator in instant mode, same serial path.
                    from robota_gui.robot import SerialRobot, start_embedded_simulator
                    from robota_gui.robot.sim_link import SimulatorProcess

                    try:
                        # Its own process: the firmware's Python work then does not share
                        # the window's GIL (GUI benchmark under load: longest stall 62-89 ms
                        # against 108-125 ms with the simulator in this process).
                        sim = SimulatorProcess(
                            seed=req.sim_seed,
                            realtime=False,
                            wear_per_launch=req.sim_wear_per_launch,
                            wear_model=req.sim_wear_model,
                        )
                    except OSError:
                        sim = start_embedded_simulator(
                            seed=req.sim_seed,
                            realtime=False,
                            wear_per_launch=req.sim_wear_per_launch,
                            wear_model=req.sim_wear_model,
                        )
                    # Nothing here shows telemetry: a low rate leaves the GIL to the window.
                    own_robot = SerialRobot(sim.url, telemetry_hz=FAST_TELEMETRY_HZ)
                    own_robot.connect()
                    robot = own_robot
                    unsubscribe = robot.subscribe(self._on_robot_event)
                else:
                    arbiter.acquire(CONTROLLER_NAME)
                    lease_taken = True
                    connection = self.services.connection
                    if connection.robot is None or not connection.is_connected:
                        connection.connect()
                    robot = connection.robot
                    unsubscribe = connection.subscribe(self._on_robot_event)
            if req.baseline_point is not None:
                self._run_baseline(robot)
            else:
                self._run_learning(robot)
        except RobotError as exc:
            self._fail(f"Robot: {exc.message}")
        except EstopLatchedError:
            # Refused before any session was made: nothing to resume, Run again after reset.
            self._fail("Emergency stop latched: reset STOP, then press Run. Nothing was started.")
        except Exception as exc:  # shown to the operator in words; the session stays open
            self._fail(f"{type(exc).__name__}: {exc}")
        finally:
            if unsubscribe is not None:
                unsubscribe()
            if self.session is not None:
                self.session.close()
            if own_robot is not None:
                own_robot.disconnect()
            if sim is not None:
                sim.close()
            if lease_taken:
                arbiter.release(CONTROLLER_NAME)
            if sys.getswitchinterval() == FAST_SWITCH_INTERVAL_S < old_switch_s:
                sys.setswitchinterval(old_switch_s)  # unless someone else changed it since

    def _needs_robot(self) -> bool:
        req = self.request
        if req.settings is not None:
            return req.settings.oracle != "fitness"
        if req.resume_id is not None:
            loaded = self.services.store.load(req.resume_id)
            stored = (loaded.meta.extra.get("learning") or {}) if loaded.meta else {}
            return (stored.get("settings") or {}).get("oracle") != "fitness"
        return False

    def _fail(self, text: str) -> None:
        with self._lock:
            self._error = text
            self._message = text
        self.run_failed.emit(text)

    def _on_robot_event(self, event: RobotEvent) -> None:
        # Reader thread: only flags and words here.
        if event.kind == "estop":
            self.control.pause()
            with self._lock:
                self._alert = "Emergency stop: run paused; reset STOP, then press Continue."
                self._message = self._alert
        elif event.kind == "estop_reset":
            # The operator reset the stop: say what comes next, but wait for Continue (a
            # reset alone must not set the robot moving again).
            with self._lock:
                if self._alert.startswith("Emergency") or self._message.startswith("Emergency"):
                    self._alert = self._message = ESTOP_RESET_WORDS
        elif event.kind in ("link_lost", "watchdog"):
            # Transient: the driver reconnects by itself and the run loop records the trial in
            # flight as aborted and runs its point again; it pauses only if aborts keep coming.
            words = {
                "link_lost": "Robot link lost; reconnecting",
                "watchdog": "The robot stopped because this computer sent nothing for too long "
                "(busy?)",
            }[event.kind]
            with self._lock:
                self._alert = f"{words}: the trial in flight is recorded as aborted and run again."
                self._message = self._alert

    def _run_learning(self, robot) -> None:
        req = self.request
        store = self.services.store
        if req.resume_id is not None:
            session = LearningSession.resume(store, req.resume_id, robot, control=self.control)
        else:
            assert req.settings is not None
            config = self.services.config.as_dict()
            config["robot"]["port"] = self.services.connection.port  # the robot it runs on
            if req.fast and self._needs_robot():
                # The private simulator it runs on, as `learn` records its built-in one: the
                # session recorded the window's robot settings instead (no wear model, a wear
                # of 0), so neither the record nor `learn --resume` could run it again.
                config["robot"].update(fast_simulator_setup(req))
            session = LearningSession.start(
                req.settings, store, robot, config=config, control=self.control
            )
        self.session = session
        with self._lock:
            self._info = (session.settings, session.space, session.session_id)
        steps = session.steps()
        try:
            self._follow(session, steps)
        finally:
            # Closing the generator before it is done leaves the session open (resumable).
            steps.close()

    def _follow(self, session: LearningSession, steps) -> None:
        req = self.request
        n_seen = 0
        pause_at = req.pause_at_trial
        for snap in steps:
            new = session.run.events_since(n_seen)
            n_seen += len(new)
            with self._lock:
                self._events.extend(new)
                self._snapshot = snap
                if snap.status is RunStatus.FAULT:
                    self._n_faults += 1
                    self._message = fault_advice(snap.message, snap.refusal)
                    if snap.refusal == ESTOP_REFUSAL:
                        self._alert = self._message  # stays up while paused
                elif snap.status is RunStatus.PAUSED:
                    # A robot alert (emergency stop, link lost) stays up while paused.
                    self._message = self._alert or self._message or "Paused"
                elif snap.status is RunStatus.RUNNING and not self.control.is_paused:
                    self._message = self._alert = ""
                elif snap.is_done:
                    self._message = snap.message
            if (
                pause_at is not None
                and snap.n_phase_trials >= pause_at
                and snap.status is RunStatus.RUNNING
            ):
                self.control.pause()
                pause_at = None  # once: Run continues from there
            if self._leaving_open.is_set():
                return
            if snap.status in (RunStatus.PAUSED, RunStatus.FAULT):
                while not self.control.wait_runnable(0.25):
                    if self._leaving_open.is_set():
                        return
            elif self.gate is not None:
                self.gate.wait()  # the window is drawing: let it have the GIL
            else:
                time.sleep(0)  # hand the GIL to the GUI thread between trials

    def _run_baseline(self, robot) -> None:
        req = self.request
        space = req.baseline_space
        assert space is not None and req.baseline_point is not None
        with self._lock:
            self._info = (req.settings or LearnSettings(dims=space.dims), space, None)

        def on_event(event: TrialEvent) -> None:
            with self._lock:
                self._events.append(event)
            if self.gate is not None:
                self.gate.wait()

        result, _ = run_repeat_baseline(
            self.services.store,
            robot,
            space,
            req.baseline_point,
            req.n_baseline,
            of_session=req.baseline_of,
            stop=lambda: self.control.is_stop_requested,
            on_event=on_event,
        )
        self._set_message(
            f"Repeat of the first success: {result.n_successes} of {len(result.outcomes)} hits"
        )
