"""The request table: every kind another thread may queue has its handler, and the requests
are carried out on the loop's tick, in order (a loop stepped by hand, no robot connected)."""

from __future__ import annotations

from robota_gui.inputs import ScriptedFrame, ScriptedInput
from robota_gui.teleop import TeleopLoop, TeleopSettings
from robota_gui.teleop.request_table import REQUEST_TABLE
from robota_gui.teleop.teleop_types import RequestKind, SessionEndCause


class _NoRobot:
    """A robot slot with nothing connected."""

    robot = None

    def subscribe(self, callback):
        return lambda: None


def test_every_request_kind_has_a_handler():
    assert set(REQUEST_TABLE) == set(RequestKind)


def test_requests_wait_for_the_tick_and_run_in_order():
    source = ScriptedInput(lambda _t: ScriptedFrame(0, 0.0, 0.0, 0.5), name="still")
    source.start()
    loop = TeleopLoop(_NoRobot(), [source])
    try:
        loop.start_session(None, quota=3)  # practice
        loop.set_settings(TeleopSettings(review_ms=0.0))
        assert loop.snapshot().state == "idle"  # queued: nothing happens off the loop thread
        snap = loop.step()
        assert (snap.state, snap.is_practice, snap.quota) == ("armed", True, 3)
        assert loop.settings.review_ms == 0.0
        loop.emergency_stop("test STOP")
        snap = loop.step()
        assert snap.is_stop_latched and snap.stop_reason == "test STOP"
        reset = loop.reset_stop()
        loop.step()  # the reset is sent on its own thread, which queues RESET_DONE
        reset.result(timeout=30)
        assert not loop.step().is_stop_latched
        done = loop.end_session(wait=False, cause=SessionEndCause.OPERATOR)
        assert done.wait(30) and loop.snapshot().state == "idle"
    finally:
        loop.stop()
        source.stop()
