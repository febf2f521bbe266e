"""`CoreProcess`: the window's end of the control core. It starts the core as its own process
(`python -m robota_gui.core`) joined to it by a private channel made before the start
(`core_channel`), calls it, keeps the latest state it pushes, and starts it again if it dies.
The device facades the window uses are in `remote_devices.py`; the calls they may make are
declared once in `core_surface.py`.

Niceness: the core is started from this module's link thread, which keeps the priority the
app started with, so the core keeps normal priority after the window's GUI thread lowers its own
(`lower_gui_thread_priority`).
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import replace
from datetime import UTC, datetime, timedelta
from typing import Any

from robota_gui.core import core_channel
from robota_gui.core.control_core import CoreOptions, LostTrial
from robota_gui.core.core_codec import converter
from robota_gui.core.core_surface import CallSpec, spec_for
from robota_gui.core.core_wire import (
    CoreGone,
    CoreStatus,
    Kind,
    MessageError,
    PushKind,
    Target,
    decode_error,
    decode_push,
    dumps,
    loads,
)
from robota_gui.core.launch_journal import JOURNAL_ARG, LaunchJournal
from robota_gui.robot.interface import RobotEvent

log = logging.getLogger(__name__)

_OPTIONS = converter(CoreOptions)


class CoreProcess:
    """Thread-safe. `call` blocks until the core answers; `request` returns a Future;
    `cast` sends and forgets. Arguments are checked against the call's declaration before they
    are sent (TypeError, PermissionError for a call the core does not offer). Raises `CoreGone`
    (a RobotError) when the core is not there."""

    def __init__(
        self,
        options: CoreOptions,
        *,
        start_timeout_s: float = 60.0,
        max_restarts: int = 5,
        transport: str | None = None,
    ) -> None:
        """`transport`: `socketpair` or `stdio` (`core_channel`); None: the platform's own."""
        self._transport = transport or core_channel.default_transport()
        if self._transport not in core_channel.TRANSPORTS:
            raise ValueError(f"no core transport {self._transport!r}")
        self._options = options
        self._options_plain = _OPTIONS.encode(options)  # a bad option fails here, not in the core
        self._start_timeout_s = start_timeout_s
        self._max_restarts = max_restarts
        self._lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._pending: dict[int, tuple[Future[Any], CallSpec | None]] = {}
        self._ids = itertools.count(1)
        self._event_subscribers: list[Callable[[RobotEvent], None]] = []
        self._problem_subscribers: list[Callable[[str], None]] = []
        self._channel: core_channel.ChannelEnd | None = None
        self._proc: subprocess.Popen[bytes] | None = None
        self._is_closing = False
        self.status: CoreStatus | None = None
        self.teleop_snapshot: Any = None
        self.trials: tuple = ()
        self.n_restarts = 0
        self.problems: list[str] = []
        # What a restarted core is given back: the robot port the dead one had (None: it had
        # no robot) and who held the robot (the arbiter's owner), as its pushes last said.
        self._robot_port: str | None = None
        self._owner: str | None = None
        #: The generation (n_restarts) whose core is being given those back, or None.
        self._restoring: int | None = None
        self.restore_error = ""
        self._t_spawned = time.monotonic()
        self._n_quick_deaths = 0
        self._robot_ms_at_death: tuple[int, float | None] = (-1, None)
        # The robot's reports of the latest launch and its strike (teleoperated launches have
        # no id: these and the teleop snapshot are all that tells of a human trial in flight).
        self._launch_event: RobotEvent | None = None
        self._strike_event: RobotEvent | None = None
        #: The human trial in flight when the core died: (session id, trial), for the next core.
        self._lost_trial: tuple[str, LostTrial] | None = None
        self._journal: LaunchJournal | None = None  # the running core's (launch_journal.py)
        #: The scripted trial the core announced last (PushKind.IN_FLIGHT), with the
        #: generation of the core that announced it; None once its caller cleared it.
        self._in_flight: tuple[int, tuple[int, float, float, float, float]] | None = None
        started: Future[None] = Future()
        self._thread = threading.Thread(
            target=self._run, args=(started,), name="core-link", daemon=True
        )
        self._thread.start()
        started.result(timeout=start_timeout_s + 5.0)  # raises what the first start raised
        pid = self.pid
        if not self.wait_status(lambda s: s.pid == pid, start_timeout_s):
            self.close()
            raise CoreGone("The control core started but sent no state.")
        with contextlib.suppress(CoreGone):
            self.problems = list(self.call(Target.CORE, "problems", timeout_s=10.0))

    # ----- calls -------------------------------------------------------------------------------
    def call(
        self, target: Target, method: str, *args: Any, timeout_s: float | None = None, **kw: Any
    ) -> Any:
        """`target.method(*args, **kw)` in the core; waits `timeout_s` (None: the declared
        wait) for the answer."""
        spec = spec_for(target, method)
        wait_s = spec.wait_s(args, kw) if timeout_s is None else timeout_s
        return self.wait(self.request(spec, args, kw), spec, wait_s)

    def cast(self, target: Target, method: str, *args: Any, **kwargs: Any) -> None:
        self.cast_spec(spec_for(target, method), args, kwargs)

    def request(self, spec: CallSpec, args: tuple, kwargs: dict[str, Any]) -> Future[Any]:
        """Send `spec`'s call (its arguments checked first: TypeError); its answer, rebuilt as
        the declared return type, or the core's error, comes in the Future."""
        plain_args, plain_kwargs = spec.encode_args(args, kwargs)
        target = str(spec.target)
        return self._send_call(Kind.CALL, target, spec.name, plain_args, plain_kwargs, spec)

    def cast_spec(self, spec: CallSpec, args: tuple, kwargs: dict[str, Any]) -> None:
        plain_args, plain_kwargs = spec.encode_args(args, kwargs)
        with self._lock:
            channel = self._channel
        if channel is None:
            return
        data = dumps([Kind.CAST, 0, str(spec.target), spec.name, plain_args, plain_kwargs])
        try:
            with self._send_lock:
                channel.send(data)
        except (OSError, ValueError):
            pass  # the link thread sees the core go and starts it again

    def wait(self, future: Future[Any], spec: CallSpec, timeout_s: float) -> Any:
        try:
            return future.result(timeout=timeout_s)
        except TimeoutError:
            raise CoreGone(f"The control core did not answer {spec} in time.") from None

    def call_raw(self, target: str, method: str, args: Any, kwargs: Any) -> Future[Any]:
        """Send a call exactly as given, without this side's checks (tests and tools that
        probe the core's own checks); a success comes back as plain values."""
        return self._send_call(Kind.CALL, target, method, args, kwargs, None)

    def send_bytes_raw(self, data: bytes) -> None:
        """Put `data` on the channel as one message (tests: what a hostile message does)."""
        with self._lock:
            channel = self._channel
        if channel is None:
            raise CoreGone()
        with self._send_lock:
            channel.send(data)

    def _send_call(
        self, kind: Kind, target: str, method: str, args: Any, kwargs: Any, spec: CallSpec | None
    ) -> Future[Any]:
        future: Future[Any] = Future()
        call_id = next(self._ids)
        data = dumps([kind, call_id, target, method, args, kwargs])
        with self._lock:
            channel = self._channel
            if channel is None:
                future.set_exception(CoreGone())
                return future
            self._pending[call_id] = (future, spec)
        try:
            with self._send_lock:
                channel.send(data)
        except (OSError, ValueError):
            with self._lock:
                self._pending.pop(call_id, None)
            future.set_exception(CoreGone())
        return future

    def subscribe_events(self, callback: Callable[[RobotEvent], None]) -> Callable[[], None]:
        """Robot events as the core saw them (called on the link thread; must not block)."""
        with self._lock:
            self._event_subscribers.append(callback)

        def unsubscribe() -> None:
            with self._lock:
                if callback in self._event_subscribers:
                    self._event_subscribers.remove(callback)

        return unsubscribe

    def subscribe_problems(self, callback: Callable[[str], None]) -> None:
        with self._lock:
            self._problem_subscribers.append(callback)

    def wait_status(self, predicate: Callable[[CoreStatus], bool], timeout_s: float = 5.0) -> bool:
        """Wait for a pushed status that satisfies `predicate` (a fresh one after a call)."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while True:
                status = self.status
                if status is not None and predicate(status):
                    return True
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._changed.wait(left)

    def note_owner(self, who: str, *, is_held: bool) -> None:
        """The window made `who` the arbiter's owner (`RemoteArbiter`), or released it: an
        owner to make so again in a restarted core. An owner the core took itself (the teleop
        loop's "Human session") ends with its core: that session ended with it."""
        with self._lock:
            if is_held:
                self._owner = who
            elif self._owner == who:
                self._owner = None

    @property
    def pending_calls(self) -> int:
        """Calls sent and not answered yet."""
        with self._lock:
            return len(self._pending)

    @property
    def is_closing(self) -> bool:
        """`close` was called: a call that lost its core will not see another."""
        return self._is_closing

    @property
    def is_reconnecting(self) -> bool:
        """The core died and a new one is being started and connected back to the robot the
        dead one had (False once that is done, or when no core will come)."""
        if self._restoring is not None:
            return True
        return self._channel is None and not self._is_closing and self._thread.is_alive()

    def clear_in_flight(self) -> None:
        """Forget the last announced trial (a caller does, just before it sends a trial)."""
        with self._lock:
            self._in_flight = None

    def in_flight(self, generation: int) -> tuple[int, float, float, float, float] | None:
        """The trial the core of `generation` announced since `clear_in_flight`, or None."""
        with self._lock:
            announced = self._in_flight
        if announced is None or announced[0] != generation:
            return None
        return announced[1]

    def robot_ms_at_death(self, generation: int) -> float | None:
        """The robot clock the core of `generation` showed last before it died (or None)."""
        seen = self._robot_ms_at_death
        return seen[1] if seen[0] == generation else None

    def wait_restarted(self, generation: int, timeout_s: float) -> bool:
        """Wait until the core after `generation` runs and has been given back the robot the
        dead one had (True), or `timeout_s` passed, or no core will come (False)."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while True:
                status = self.status
                if (
                    self.n_restarts > generation
                    and self._restoring is None
                    and self._channel is not None
                    and status is not None
                    and status.pid == self.pid
                ):
                    return True
                left = deadline - time.monotonic()
                if left <= 0 or self._is_closing or not self._thread.is_alive():
                    return False
                self._changed.wait(min(left, 0.25))

    @property
    def pid(self) -> int | None:
        proc = self._proc
        return proc.pid if proc is not None else None

    @property
    def is_alive(self) -> bool:
        proc = self._proc
        return proc is not None and proc.poll() is None and self._channel is not None

    def close(self, timeout_s: float = 15.0) -> None:
        """Ask the core to end its work and exit (a trial in flight is saved), then reap it."""
        with self._lock:
            self._is_closing = True
        try:
            self.call(Target.CORE, "shutdown", timeout_s=5.0)
        except Exception as exc:  # gone already
            log.info("the control core did not take the shutdown request: %s", exc)
        proc = self._proc
        if proc is not None:
            try:
                proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                log.error("the control core did not exit within %.0f s; killing it", timeout_s)
                proc.kill()
                proc.wait(timeout=5.0)
        self._thread.join(timeout=5.0)
        if self._journal is not None:
            self._journal.close()

    # ----- the link thread -----------------------------------------------------------------------
    def _run(self, started: Future[None]) -> None:
        try:
            self._spawn()
        except Exception as exc:
            started.set_exception(exc)
            return
        started.set_result(None)
        self._read_until_gone()
        with self._lock:
            closing = self._is_closing
        if closing:
            return
        while True:
            code = self._proc.wait() if self._proc is not None else None
            if self.n_restarts >= self._max_restarts:
                with self._changed:
                    self._changed.notify_all()  # wait_restarted: no core will come
                self._problem(
                    f"The control core stopped (exit code {code}) {self.n_restarts + 1} times; "
                    "it is not started again. Save your work and restart the app."
                )
                return
            with self._changed:
                self.n_restarts += 1
                generation = self.n_restarts
                self._restoring = generation
                port, owner = self._robot_port, self._owner
            where = f"; it reconnects to the robot on {port}" if port else ""
            self._problem(
                f"The control core stopped (exit code {code}) and was started again{where}. "
                "A human session that was running stays open on disk, to be resumed; a "
                "learning run goes on with the new core."
            )
            # A core that dies right after its start must not spin; one that served a while
            # is started again at once (the trial in flight is waiting for it).
            lived_s = time.monotonic() - self._t_spawned
            self._n_quick_deaths = self._n_quick_deaths + 1 if lived_s < 2.0 else 0
            time.sleep(min(0.2 * self._n_quick_deaths, 2.0))
            try:
                self._spawn()
            except Exception as exc:
                with self._changed:
                    self._restoring = None
                    self._changed.notify_all()
                self._problem(f"The control core could not be started again: {exc}")
                return
            threading.Thread(
                target=self._restore,
                args=(generation, port, owner),
                name="core-restore",
                daemon=True,
            ).start()
            self._read_until_gone()
            with self._lock:
                closing = self._is_closing
            if closing:
                return

    def _trial_in_flight(self) -> tuple[str, LostTrial] | None:
        """The human trial the dying core had in flight, from what it pushed (None: none)."""
        snap = self.teleop_snapshot
        if snap is None or snap.session_id is None or snap.is_practice:
            return None
        launch, strike = self._launch_event, self._strike_event
        noted = self._journal.last_launch() if self._journal is not None else None
        state = str(snap.state)
        t_sent = [t for t in (noted and noted[0], launch and launch.t_host_s) if t]
        if state == "armed" and t_sent and max(t_sent) > snap.t_s:
            # A launch went out after the last snapshot (the core noted it in the journal just
            # before, and pushes the robot's LAUNCHED at once; the snapshot waits for the next
            # tick): the ball was, or may have been, launched from the armed state.
            state, since_launch_s = "launched", max(time.monotonic() - min(t_sent), 0.0)
            snap = replace(snap, state=state, since_launch_s=since_launch_s)
            if noted is not None and launch is not None and launch.t_host_s < noted[0]:
                launch, strike = None, None  # the LAUNCHED seen is an older trial's
        if state not in ("launched", "striking", "outcome"):
            return None
        # Both processes read the same monotonic clock: a launch seen well before this trial's
        # start (as the snapshot dates it) is an older trial's.
        t_trial_s = snap.t_s - (snap.since_launch_s or 0.0)
        if launch is not None and launch.t_host_s < t_trial_s - 1.0:
            launch, strike = None, None
        data = launch.data if launch is not None else {}
        struck = strike.data if strike is not None else {}
        nan = math.nan
        now = datetime.now(UTC)
        started = now - timedelta(seconds=snap.since_launch_s or 0.0)
        outcome = snap.pending_outcome if snap.state == "outcome" else None
        return snap.session_id, LostTrial(
            started_at=started.isoformat(timespec="milliseconds"),
            ended_at=now.isoformat(timespec="milliseconds"),
            speed=_number(data.get("speed"), nan),
            commanded_speed=float(noted[1] if noted is not None else snap.speed),
            delay_ms=_number(struck.get("delay_ms"), nan),
            theta1_deg=_number(struck.get("theta1_deg"), nan),
            theta2_deg=_number(struck.get("theta2_deg"), nan),
            aim_theta1_deg=float(snap.aim_theta1_deg),
            aim_theta2_deg=float(snap.aim_theta2_deg),
            t_launch_ms=launch.t_robot_ms if launch is not None else None,
            t_strike_ms=strike.t_robot_ms if strike is not None else None,
            state=state,
            robot_outcome=outcome,
            input_name=str(snap.input_name),
            strike_trigger=str(snap.strike_trigger),
            n_trials_seen=len(self.trials),
        )

    def _restore(self, generation: int, port: str | None, owner: str | None) -> None:
        """Give the restarted core of `generation` what the dead one had: the human trial it
        had in flight, recorded in its session; the robot (the same port, without the
        operator clicking Connect); its owner. Runs off the link thread, which must read the
        answers."""
        error = ""
        lost, self._lost_trial = self._lost_trial, None
        if lost is not None:
            try:
                self.call(Target.WRITERS, "record_lost_trial", *lost)
            except Exception as exc:  # the session stays as it was: say so
                self._problem(
                    f"The trial in flight when the control core died could not be recorded in "
                    f"session {lost[0]}: {getattr(exc, 'message', None) or exc}"
                )
        try:
            if port is not None:
                self.call(Target.CONNECTION, "connect", port)
            if owner is not None:
                self.call(Target.ARBITER, "acquire", owner)
        except Exception as exc:  # words for the window; the operator can connect by hand
            error = getattr(exc, "message", None) or str(exc)
            if self.n_restarts == generation:
                self._problem(
                    f"The restarted control core could not reconnect to the robot on {port}: "
                    f"{error}. Connect again."
                )
        pid = self.pid
        # Its pushes show the robot before anyone is told it is back.
        self.wait_status(lambda s: s.pid == pid and (port is None or s.has_robot), 5.0)
        with self._changed:
            if self._restoring == generation:
                self._restoring = None
                self.restore_error = error
            self._changed.notify_all()

    def _spawn(self) -> None:
        mine: core_channel.ChannelEnd | None = None
        theirs: core_channel.Channel | None = None
        # The launch journal is a descriptor the core inherits (POSIX); where descriptors
        # cannot be handed over, a human trial in flight is known from the pushed state alone.
        journal = LaunchJournal.create() if sys.platform != "win32" else None
        try:
            if self._transport == core_channel.STDIO:
                args = [core_channel.CHANNEL_ARG, core_channel.STDIO]
                popen_options: dict[str, Any] = {
                    **core_channel.stdio_popen_options(),
                    "pass_fds": (),
                }
            else:
                mine, theirs = core_channel.open_pair()
                args, popen_options = core_channel.handover(theirs)
                popen_options["stdin"] = popen_options["stdout"] = subprocess.DEVNULL
            if journal is not None:
                args += [JOURNAL_ARG, str(journal.fd)]
                popen_options["pass_fds"] = (*popen_options["pass_fds"], journal.fd)
            if sys.platform == "win32":
                popen_options.pop("pass_fds", None)
            proc = subprocess.Popen(
                [sys.executable, "-m", "robota_gui.core", *args],
                # Its own session: Linux's scheduler then shares the CPU between it and the
                # window's session as two groups (autogroup), so however many threads the
                # window or programs started from the same terminal run, the core keeps a
                # share. The terminal's Ctrl-C does not reach it either; the window stops it.
                start_new_session=sys.platform != "win32",
                **popen_options,
            )
            if mine is None:
                mine = core_channel.window_end_of(proc)
        except BaseException:
            if mine is not None:
                mine.close()
            if journal is not None:
                journal.close()
            raise
        finally:
            if theirs is not None:
                theirs.close()  # the child has its own copy; ours would hide its exit from us
        try:
            mine.send(dumps([Kind.START, self._options_plain]))
            self._wait_ready(proc, mine)
        except BaseException:
            mine.close()
            if journal is not None:
                journal.close()
            proc.kill()
            proc.wait()
            raise
        with self._lock:
            old, self._journal = self._journal, journal
            self._proc, self._channel = proc, mine
            self._t_spawned = time.monotonic()
        if old is not None:
            old.close()  # read when its core died (_trial_in_flight)

    def _wait_ready(self, proc: subprocess.Popen[bytes], channel: core_channel.ChannelEnd) -> None:
        deadline = time.monotonic() + self._start_timeout_s
        while not channel.poll(0.25):
            if proc.poll() is not None or time.monotonic() > deadline:
                raise CoreGone(
                    f"The control core did not start (exit code {proc.poll()}); see the log."
                )
        try:
            message = loads(channel.recv())
        except (EOFError, OSError):
            raise CoreGone(
                f"The control core did not start (exit code {proc.wait(5.0)}); see the log."
            ) from None
        except MessageError as exc:
            raise CoreGone(f"The control core said something else than ready: {exc}") from None
        if message[0] != Kind.READY or len(message) != 2 or message[1] != proc.pid:
            raise CoreGone(f"The control core said {str(message)[:200]} instead of ready.")

    def _read_until_gone(self) -> None:
        channel = self._channel
        assert channel is not None
        while True:
            try:
                data = channel.recv()
            except (EOFError, OSError):
                break
            try:
                self._on_message(loads(data))
            except Exception:  # a message that does not read: say so, keep reading
                log.exception("a message from the control core could not be handled")
        with self._changed:
            self._channel = None
            pending, self._pending = self._pending, {}
            # What the dead core pushed is no longer so: no robot, no owner, until the next
            # core says otherwise (the window must not show "connected" meanwhile). The robot
            # clock it showed last tells a reconciliation whether the robot rebooted since.
            state = self.status.latest_state if self.status is not None else None
            self._robot_ms_at_death = (self.n_restarts, state.t_robot_ms if state else None)
            if not self._is_closing:
                self._lost_trial = self._trial_in_flight()
            self.status = None
            self._changed.notify_all()
        for future, _spec in pending.values():
            if not future.done():
                future.set_exception(CoreGone())
        channel.close()

    def _on_message(self, message: list[Any]) -> None:
        if message[0] == Kind.REPLY:
            _, call_id, ok, value = message
            with self._lock:
                future, spec = self._pending.pop(call_id, (None, None))
            if future is None or future.done():
                return
            if not ok:
                future.set_exception(decode_error(value))
                return
            try:
                result = value if spec is None else spec.returns.decode(value)
            except TypeError as exc:  # the core broke its declaration: say so to the caller
                future.set_exception(TypeError(f"the control core's answer to {spec}: {exc}"))
                return
            future.set_result(result)
            return
        if message[0] != Kind.PUSH:
            raise MessageError(f"the control core sent {str(message)[:80]}")
        kind, payload = decode_push(message[1], message[2])
        if kind == PushKind.EVENTS:
            with self._lock:
                subscribers = list(self._event_subscribers)
                for event in payload:
                    if event.kind == "launched":
                        self._launch_event, self._strike_event = event, None
                    elif event.kind == "strike_started" and self._launch_event is not None:
                        self._strike_event = self._strike_event or event
            for event in payload:
                for callback in subscribers:
                    try:
                        callback(event)
                    except Exception:
                        log.exception("a robot event subscriber failed")
            return
        if kind == PushKind.PROBLEM:
            self._problem(payload)
            return
        with self._changed:
            if kind == PushKind.STATUS:
                self.status = payload
                if self._restoring is None:  # the robot to give a restarted core
                    self._robot_port = payload.port if payload.has_robot else None
            elif kind == PushKind.IN_FLIGHT:
                self._in_flight = (self.n_restarts, payload)
            elif kind == PushKind.TELEOP:
                self.teleop_snapshot = payload
            elif kind == PushKind.TRIALS:
                self.trials = payload
            self._changed.notify_all()

    def _problem(self, text: str) -> None:
        log.error("%s", text)
        with self._lock:
            subscribers = list(self._problem_subscribers)
        for callback in subscribers:
            try:
                callback(text)
            except Exception:
                log.exception("a problem subscriber failed")


#: Threads this process has lowered, with their niceness before: a thread is lowered once,
#: however often it asks (an in-process caller such as a test may run `learn` many times).
_LOWERED: dict[int, int] = {}


def lower_gui_thread_priority(increment: int = 5) -> int | None:
    """Lower the calling thread's CPU priority (Linux: niceness is per thread), so the control
    core and its robot link win the CPU over the window's painting on a busy machine. Threads
    and processes started afterwards from this thread inherit it; the core's link thread does
    not. Returns the niceness before (for `restore_thread_priority`), or None if unchanged."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        tid = threading.get_native_id()
        if tid in _LOWERED:
            return None
        before = os.getpriority(os.PRIO_PROCESS, tid)
        os.setpriority(os.PRIO_PROCESS, tid, before + increment)
        _LOWERED[tid] = before
        return before
    except (OSError, AttributeError) as exc:
        log.info("could not lower the window's priority: %s", exc)
        return None


def restore_thread_priority(before: int | None) -> None:
    """Give the calling thread back the niceness `lower_gui_thread_priority` returned. Raising
    a priority again needs the right to (root, or a raised RLIMIT_NICE); without it the thread
    stays lowered, which only matters to a caller that goes on in the same process."""
    if before is None or not sys.platform.startswith("linux"):
        return
    tid = threading.get_native_id()
    try:
        os.setpriority(os.PRIO_PROCESS, tid, before)
    except OSError as exc:
        log.info("could not restore this thread's priority: %s", exc)
        return
    _LOWERED.pop(tid, None)


def _number(value: Any, default: float) -> float:
    return float(value) if isinstance(value, int | float) and math.isfinite(value) else default
