"""`robota-gui check-robot`: checks a robot against docs/protocol.md over a raw pyserial port.

Pure checking logic: it writes raw (and deliberately broken) bytes and reads frames itself,
never through `SerialRobot`, whose retries and reconnects would hide a robot's faults.
This module holds the `Checker`, which runs the rules in turn; the rules are in
`conformance_rules`, the raw link, the limits and the report's shapes in `conformance_link`.
The names other code uses (`Checker`, `ConformanceReport`, `CheckResult`, `Verdict`,
`rule_keys`) are importable from here.
"""

from __future__ import annotations

import logging
import random
import time
from collections.abc import Callable, Collection

from robota_gui.robot.conformance_link import (
    _RECONNECT_ERRORS,
    CHECKER_PROTO,
    HOST_NAME,
    LINK_ERRORS,
    RECONNECT_BUDGET_S,
    CheckFailed,
    CheckResult,
    ConformanceReport,
    LatencyFigures,
    NotApplicable,
    Received,
    SerialPort,
    TelemetryFigures,
    Verdict,
    _frame_len,
    _Link,
    _with_check,
)
from robota_gui.robot.conformance_rules import (
    _CHECKS,
    HANDSHAKE_KEY,
    _Check,
    _expect_ack,
    _join,
    _key,
    _launched,
    _Robot,
    rule_keys,
)
from robota_gui.robot.wire import Frame

log = logging.getLogger(__name__)


class Checker:
    """Runs every rule in turn against one robot; a failing rule never stops the run."""

    def __init__(
        self,
        port: SerialPort,
        *,
        reply_timeout_s: float = 0.5,
        seed: int | None = None,
        telemetry_hz: int = 50,
        n_latency_pings: int = 60,
        line_baud: int | None = None,
    ) -> None:
        """`line_baud`: the speed of a real UART (None for a pty, a socket or USB CDC), which
        bounds the telemetry asked for and is the reply's own time on the line."""
        self.rng = random.Random(seed)
        self.line_baud = line_baud
        self.link = _Link(port, reply_timeout_s, self.rng)
        self.robot = _Robot(next_trial_id=self.rng.randrange(1, 10**8))
        self.telemetry_hz = telemetry_hz
        self.n_latency_pings = n_latency_pings
        self.latency: LatencyFigures | None = None
        self.telemetry: TelemetryFigures | None = None
        self.has_identity = False
        self._dropped: str | None = None  # why the link dropped, until it is reopened
        self.link_drops: list[str] = []
        self._reconnect_budget_s = RECONNECT_BUDGET_S
        # What a passing rule saw that the document leaves to the robot: said, not failed.
        self._remarks: list[str] = []

    def run(
        self,
        progress: Callable[[CheckResult], None] | None = None,
        only: Collection[str] | None = None,
    ) -> ConformanceReport:
        """Every rule in turn (or the handshake and the rules whose keys are in `only`)."""
        if only is not None:
            unknown = set(only) - set(rule_keys())
            if unknown:
                raise ValueError(
                    f"unknown rule {', '.join(sorted(unknown))}; known: {', '.join(rule_keys())}"
                )
        t0 = time.monotonic()
        results = []
        for section, rule, fn in _CHECKS:
            key = _key(fn)
            if only is not None and key not in only and key != HANDSHAKE_KEY:
                continue
            result = self._run_rule(section, rule, fn, key)
            results.append(result)
            if progress is not None:
                progress(result)
        return ConformanceReport(
            tuple(results), self.latency, self.telemetry, time.monotonic() - t0
        )

    def _run_rule(self, section: str, rule: str, fn: _Check, key: str) -> CheckResult:
        """One rule, after reconnecting if the link dropped before it; then settle."""
        note = ""
        if self._dropped is not None:
            try:
                self._reconnect()
            except _RECONNECT_ERRORS as exc:
                why = f"the link dropped ({self._dropped}) and could not be reopened: {exc}"
                return CheckResult(Verdict.FAIL, section, rule, why, key=key)
            note = f"the link dropped ({self._dropped}); reopened it and said HELLO again"
            self._dropped = None
        n_frames_before = len(self.link.log)
        self._remarks = []
        try:
            fn(self)
            detail = _join(note, *self._remarks)
            result = CheckResult(Verdict.PASS, section, rule, detail, key=key)
        except CheckFailed as exc:
            result = CheckResult(Verdict.FAIL, section, rule, _join(note, str(exc)), key=key)
        except NotApplicable as exc:
            result = CheckResult(Verdict.SKIP, section, rule, _join(note, str(exc)), key=key)
        except LINK_ERRORS as exc:
            self._link_dropped(rule, exc)
            why = f"the link dropped: {exc}; the rule could not be checked"
            result = CheckResult(Verdict.FAIL, section, rule, _join(note, why), key=key)
        if self._dropped is None and len(self.link.log) > n_frames_before:
            self._settle()  # a robot that said nothing needs no settling
        return result

    def _link_dropped(self, where: str, exc: BaseException) -> None:
        log.warning("the link dropped during %r: %r", where, exc)
        self._dropped = str(exc) or type(exc).__name__
        self.link_drops.append(self._dropped)

    def _reconnect(self) -> None:
        """Open the port again (backing off as section 10 has a host do) and open a session:
        the rules after a dropped link are checked, not failed with a broken pipe."""
        budget_s, self._reconnect_budget_s = self._reconnect_budget_s, 0.0
        self.link.reopen(budget_s)
        self.hello()
        self._reconnect_budget_s = RECONNECT_BUDGET_S  # it came back: allow it again

    # ----- helpers shared by the rules

    def _settle(self) -> None:
        """Between rules: telemetry off, e-stop released. A ball may still be in flight: the
        rules that need a free robot wait for it themselves (`wait_until_free`)."""
        try:
            if self.has("telemetry"):
                self.link.request("TELEM", {"hz": 0})
            self.link.request("RESET")
        except CheckFailed:
            pass
        except LINK_ERRORS as exc:
            self._link_dropped("settling", exc)

    def hello(self, proto: str = CHECKER_PROTO, nonce: str | None = None) -> Frame:
        nonce = nonce or f"{self.rng.getrandbits(32):08X}"
        ack = _expect_ack(
            self.link.request("HELLO", {"proto": proto, "host": HOST_NAME, "nonce": nonce}),
            "HELLO",
        )
        self.robot.sid = ack.get("sid") or "0"
        return ack

    def wait_until_free(self, timeout_s: float = 5.0) -> None:
        """Poll STATE until no ball is in flight and both arms are still."""
        end = time.monotonic() + timeout_s
        while True:
            state = self.link.request("STATE")
            if (
                state.get("tr") == "0"
                and state.get("la") == "idle"
                and (state.get("sa") != "striking")
            ):
                return
            if time.monotonic() >= end:
                raise CheckFailed(f"the robot stayed busy for {timeout_s:.0f} s")
            self.link.listen(0.02)

    def keep_alive_for(self, duration_s: float) -> list[Frame]:
        """Wait while sending PING as a host does (section 8)."""
        return self.link.listen(duration_s)

    def launch_fields(self, v: float | None = None, **extra: object) -> dict[str, object]:
        lo, hi = self.robot.v_range
        speed = v if v is not None else round(lo + 0.9 * (hi - lo), 3)
        return {"v": speed, "sid": self.robot.sid, **extra}

    def trial_fields(self, dt_ms: float = 300.0) -> dict[str, object]:
        (a1, b1), (a2, b2) = self.robot.t1_range, self.robot.t2_range
        return {
            "id": self.robot.trial_id(),
            **self.launch_fields(),
            "dt": min(dt_ms, self.robot.dtmax_ms),
            "t1": round((a1 + b1) / 2, 3),
            "t2": round(b2 - 0.1 * (b2 - a2), 3),
        }

    def telemetry_rate(self, wanted_hz: int) -> int:
        """What to ask for: at most `telmax`, and on a UART at most half the line (section 6:
        `baud / 10 / 160` samples a second)."""
        hz = min(wanted_hz, self.robot.telmax_hz)
        return min(hz, max(self.line_baud // 1600, 1)) if self.line_baud else hz

    def line_time_s(self, frame: Frame) -> float:
        """How long `frame` takes on the line itself (10 bits a byte on a UART, else 0)."""
        return _frame_len(frame) * 10.0 / self.line_baud if self.line_baud else 0.0

    def remark(self, text: str) -> None:
        """Note something on the rule's line without failing it (a verdict blames the robot
        only for what the document says it must do)."""
        self._remarks.append(text)

    def wait_for_launched(self, trial_id: int | object, start: int) -> Received | None:
        """EVT LAUNCHED of `trial_id` from log index `start` on, waiting a reply's time."""
        return self.link.wait_for(
            lambda f: bool(_launched([f], trial_id)),
            self.link.reply_timeout_s + self.link.round_trip_s,
            start,
        )

    def has(self, cap: str) -> bool:
        return cap in self.robot.caps

    def require(self, cap: str) -> None:
        """Skip a rule about an optional capability the robot says it does not have."""
        if not self.has_identity:
            raise CheckFailed("the robot never completed a handshake")
        if not self.has(cap):
            raise NotApplicable(f"no '{cap}' in caps")


__all__ = [
    "_CHECKS",
    "CheckFailed",
    "CheckResult",
    "Checker",
    "ConformanceReport",
    "LatencyFigures",
    "NotApplicable",
    "SerialPort",
    "TelemetryFigures",
    "Verdict",
    "_Link",
    "_with_check",
    "rule_keys",
]
