"""A human session through the C firmware: a scripted volunteer plays teleoperated trials
(joystick-like input -> TeleopLoop -> SerialRobot -> pty -> firmware), as tests/teleop/ does
against the simulator; what is saved is what the firmware executed."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from robota_gui.robot.control_arbiter import ControlArbiter
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
from robota_gui.storage import SessionMeta, SessionStore
from robota_gui.teleop import (
    FixedRobot,
    PlannedTrial,
    ScriptedVolunteer,
    TeleopLoop,
    TeleopSettings,
)


@pytest.fixture
def writer(sessions_dir):
    store = SessionStore(sessions_dir)
    w = store.create(SessionMeta(session_id="fw-human", kind="human", subject_id="S01"))
    yield w
    if not w.is_closed:
        w.close()


def test_teleoperated_trials_are_saved_as_the_firmware_executed_them(
    fw_robot, writer, sessions_dir
):
    plan = [
        PlannedTrial(0.97, 250.0, HITTING_THETA1_DEG, HITTING_THETA2_DEG),
        PlannedTrial(0.80, 120.0, -20.0, 0.0),
        PlannedTrial(0.50, 60.0, -100.0, -90.0),  # a slow lob that falls short
    ]
    done: list = []
    lock = threading.Lock()

    def on(ev):
        if ev.kind == "trial_done":
            with lock:
                done.append(ev)

    fw_robot.subscribe(on)
    volunteer = ScriptedVolunteer(plan, fw_robot.identity.limits)
    loop = TeleopLoop(
        FixedRobot(fw_robot),
        [volunteer.input],
        arbiter=ControlArbiter(),
        settings=TeleopSettings(review_ms=0.0),
    )
    volunteer.bind(loop).input.start()
    loop.start()
    try:
        loop.start_session(writer, quota=3)
        records = loop.run_trials(3, timeout_s=20)
        snap = loop.snapshot()
    finally:
        loop.stop()
    assert [r.trial_index for r in records] == [1, 2, 3], snap
    assert len(done) == 3
    for record, event, planned in zip(records, done, plan, strict=True):
        assert record.outcome in ("hit", "miss")
        assert record.outcome == event.data.get("outcome", event.data.get("out"))
        assert record.outcome_source == "sensor"
        assert record.speed == event.data["speed"] == planned.speed
        # ΔT is the firmware's onset - launch on its clock, never earlier than the volunteer's
        # wait (how much later depends on the host's load, not on the firmware).
        assert record.delay_ms == event.data["delay_ms"]
        assert record.delay_ms > planned.strike_after_ms - 5
        assert record.theta1_deg == pytest.approx(planned.theta1_deg, abs=0.01)
        assert record.theta2_deg == pytest.approx(planned.theta2_deg, abs=0.01)
    assert records[2].outcome == "miss"  # the lob never reaches the racket
    store = SessionStore(sessions_dir)
    assert [t.trial_uid for t in store.load(writer.session_id).trials] == [
        r.trial_uid for r in records
    ]
    samples = store.load_samples(writer.session_id, 1)
    # The firmware's telemetry was kept, and it shows the arm leaving its rest pose (how far
    # into the swing the last kept sample is depends on the host's load).
    assert samples["tel_theta2_deg"].size > 10
    assert np.nanmax(samples["tel_theta2_deg"]) > 1.0
