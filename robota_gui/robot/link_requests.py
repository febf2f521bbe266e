"""Commands and their replies: `LinkRequests` sends a frame and waits for its ACK or ERR
(matched by sequence number), retries with the same bytes so the robot never acts twice,
sends a BUSY refusal again as a new command (section 9), refuses motion while the e-stop is
latched (section 8), and decides a timeout only once the link thread has read everything the
OS held (section 4). Whether a trial's launching command may go out again is decided here."""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Mapping

from robota_gui.robot.interface import RobotError
from robota_gui.robot.link_state import LinkState, Pending, host_now
from robota_gui.robot.protocol import ERROR_CODES
from robota_gui.robot.trial_results import TrialWait
from robota_gui.robot.wire import Frame, encode

_log = logging.getLogger(__name__)
#: Section 9: a command refused with BUSY did nothing; send it again after `retry` ms (bounded),
#: as a new command, for at most this long.
BUSY_GIVE_UP_S = 5.0
_BUSY_WAIT_S = (0.02, 0.5)
_BUSY_WAIT_DEFAULT_S = 0.05
#: Commands worth waiting for when the robot is busy. Not STRIKE or SET: a teleoperated swing
#: that cannot start now must not start late.
_BUSY_RETRIED = ("LAUNCH", "TRIAL", "HOME", "MAINT")
#: A timeout is decided only once the link thread has read and dispatched everything the OS
#: held when it ran out (section 4: a late host is not a silent robot). This bounds that wait
#: for a host that cannot keep up at all; towards a 1.1 robot a TRIAL is then still not resent.
SETTLE_MAX_S = 30.0
#: Commands the robot accepts without a session (so they need not wait for a re-HELLO).
_SESSIONLESS = ("HELLO", "PING", "STATE", "ESTOP")
#: ERR codes that map to their own RobotError code; the rest are "rejected".
_ERR_TO_CODE = {"ESTOP": "estop", "VERSION": "version", "NO_SESSION": "link_lost"}
#: Section 8: refused while the e-stop is latched. The host does not send them at all then.
_MOTION_VERBS = ("HOME", "SET", "LAUNCH", "STRIKE", "TRIAL")
ESTOP_WORDS = "The emergency stop is latched: nothing moves until the operator resets it (RESET)."


class StopResend(Exception):
    """The launching command of a trial is not sent again: it launched, the robot rebooted
    under it, or the e-stop latched since. Its events (or its reconciliation) tell the rest."""


class LinkRequests(LinkState):
    """Requests over the link (see the module docstring); the link thread (link_thread.py)
    matches the replies."""

    def _send_nowait(self, verb: str, fields: Mapping[str, object]) -> int:
        """Send without waiting; the reply is matched (round-trip time, ERR as an event)."""
        self._refuse_motion_if_latched(verb)
        seq = self._next_seq()
        with self._lock:
            self._pending[seq] = Pending(verb, host_now(), is_waited=False)
        try:
            self._write(encode(seq, verb, fields))
        except RobotError:
            with self._lock:
                self._pending.pop(seq, None)
            raise
        return seq

    def _request(
        self,
        verb: str,
        fields: Mapping[str, object],
        n_retries: int | None = None,
        *,
        trial: TrialWait | None = None,
    ) -> Frame:
        """Send and wait for ACK; retries reuse the sequence number, so the robot never acts
        twice. A BUSY refusal did nothing, so it is sent again as a new command after the
        robot's `retry` hint (section 9). Raises RobotError for ERR, no reply, or a lost link.

        `trial`: the command launches this trial. Its copies are not resent once it is known
        to have launched or the robot rebooted under it (`StopResend`), nor towards a 1.1
        robot while what it sent is not all read (then "no reply": the caller reconciles)."""
        give_up_s = host_now() + BUSY_GIVE_UP_S
        while True:
            frame = self._request_once(verb, fields, n_retries, trial)
            if (
                frame.verb == "ERR"
                and frame.get("code") == "BUSY"
                and verb in _BUSY_RETRIED
                and host_now() < give_up_s
            ):
                self._sleep_while_running(_busy_wait_s(frame))
                continue
            break
        if frame.verb == "ERR":
            code = frame.get("code") or "?"
            if code == "NO_SESSION":
                self._session_lost()
            raise RobotError(
                _ERR_TO_CODE.get(code, "rejected"),
                f"{verb}: {err_words(frame)}",
                refusal=code,
            )
        return frame

    def _refuse_motion_if_latched(self, verb: str) -> None:
        if verb in _MOTION_VERBS and self._is_estop_latched:
            raise RobotError("estop", f"{verb} not sent: {ESTOP_WORDS}", refusal="ESTOP")

    def _request_once(
        self,
        verb: str,
        fields: Mapping[str, object],
        n_retries: int | None,
        trial: TrialWait | None = None,
    ) -> Frame:
        if not self._is_connected:
            raise RobotError("link_lost", self._not_connected_words())
        self._refuse_motion_if_latched(verb)
        if verb not in _SESSIONLESS and not self._session_ready.wait(
            self.timeout_s * (1 + self.n_retries)
        ):
            raise RobotError(
                "link_lost",
                f"{verb} not sent: the robot rebooted and has not answered HELLO",
            )
        self._refuse_motion_if_latched(verb)  # it may have latched while we waited
        if verb in ("LAUNCH", "TRIAL"):
            fields = {**fields, "sid": self._session_id}
        seq = self._next_seq()
        data = encode(seq, verb, fields)
        p = Pending(verb, host_now())
        with self._lock:
            self._pending[seq] = p
        try:
            tries = 1 + (self.n_retries if n_retries is None else n_retries)
            for n in range(tries):
                if n and trial is not None:
                    self._check_trial_resend(trial, p)
                elif n:
                    self._refuse_motion_if_latched(verb)  # latched since the first copy
                p.t_sent_s = host_now()
                if trial is not None:
                    trial.t_sent_s = p.t_sent_s  # before the write: a BOOT may follow it
                self._write(data)
                if self._wait_reply(p):
                    break
                with self._lock:
                    self._n_timeouts += 1
            else:
                self._last_error = f"no reply to {verb}"
                raise RobotError(
                    "no_reply",
                    f"The robot did not answer {verb} within {self.timeout_s:.1f} s "
                    f"({tries} tries).",
                )
        finally:
            with self._lock:
                self._pending.pop(seq, None)
        if p.frame is None:
            raise RobotError("link_lost", f"{verb} not confirmed: {p.failure}")
        return p.frame

    def _check_trial_resend(self, trial: TrialWait, p: Pending) -> None:
        """May the launching command of `trial` go out again? Raises when it may not."""
        if trial.is_launched or trial.saw_boot or self._is_estop_latched:
            # Latched since the first copy: no motion command goes out; RESULT tells whether
            # that copy ran.
            raise StopResend()
        if not self._speaks(1, 2) and self._settled_s < p.t_sent_s + self.timeout_s:
            # A 1.1 robot remembers only its last 64 replies: a copy sent while its answer may
            # still wait unread could launch a second ball (issue 24, item 1).
            raise RobotError(
                "no_reply",
                f"no reply to {p.verb} read within {SETTLE_MAX_S:.0f} s, and this robot "
                "(protocol 1.1) may not be sent it again",
            )

    def _speaks(self, major: int, minor: int) -> bool:
        """The robot's HELLO said protocol `major.minor` or newer (same major)."""
        ident = self._identity
        if ident is None:
            return False
        got_major, _, got_minor = ident.protocol_version.partition(".")
        try:
            return (int(got_major), int(got_minor or 0)) >= (major, minor)
        except ValueError:
            return False

    def _wait_reply(self, p: Pending) -> bool:
        """Wait one timeout for the reply; then, before calling it unanswered, until the link
        thread has read and dispatched everything the OS held when the timeout ran out."""
        if p.event.wait(self.timeout_s):
            return True
        return self._wait_settled(p.event, p.t_sent_s + self.timeout_s)

    def _wait_settled(self, event: threading.Event, after_s: float) -> bool:
        """Wait until the link thread has settled past `after_s` (or `event` is set, the link
        is gone, or `SETTLE_MAX_S` passed); returns whether `event` is set."""
        if threading.current_thread() is self._thread:
            return event.is_set()  # a subscriber waiting on the link thread: nothing to wait for
        end_s = host_now() + SETTLE_MAX_S
        while self._settled_s < after_s and self._is_connected and self._running:
            if event.wait(0.005):
                return True
            if host_now() >= end_s:
                _log.warning(
                    "%s: still reading a backlog %.0f s after a timeout",
                    self.url,
                    SETTLE_MAX_S,
                )
                break
        return event.is_set()


def _busy_wait_s(frame: Frame) -> float:
    """How long to wait before resending a command refused with BUSY."""
    try:
        retry_s = float(frame.get("retry") or "nan") / 1000.0
    except ValueError:
        retry_s = math.nan
    if not math.isfinite(retry_s) or retry_s <= 0:
        return _BUSY_WAIT_DEFAULT_S
    low, high = _BUSY_WAIT_S
    return min(max(retry_s, low), high)


def err_words(frame: Frame) -> str:
    code = frame.get("code") or "?"
    return f"{ERROR_CODES.get(code, 'refused')} ({code})"
