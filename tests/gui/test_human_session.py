"""A whole human session played through a virtual SDL pad in the real window, against the
real-time simulator on a pty: what is on disk is what the simulator executed."""

from __future__ import annotations

import math

import numpy as np
import session_play
from session_play import PadPlayer, TrialRecorder

from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
from robota_gui.storage import SessionStore

# Shared fixtures (pytest finds fixtures by module attribute).
app_services = session_play.app_services
window = session_play.window


request = session_play.session_request


def test_twenty_trial_session_through_the_virtual_pad(qtbot, window, app_services):
    services = app_services
    player = PadPlayer(qtbot, services)
    player.plug()
    recorder = TrialRecorder(services.connection)
    tab = window.human_tab
    writer = tab.start_new_session(request())
    assert writer is not None
    session_id = writer.session_id
    rng = np.random.default_rng(20)
    played = []
    # 20 trials. On a CPU-starved machine the host's keep-alive can come late and the robot's
    # watchdog abort a trial: it is kept with its reason, and the quota of 20 decided trials
    # has the volunteer play one more. Any other abort fails the test.
    while services.teleop.snapshot().n_valid < 20 and len(played) < 28:
        i = len(played)
        # Mostly near the paper's success region (fast ball, hitting pose), some wild tries.
        if i % 4 == 3:
            v, t1, t2 = float(rng.uniform(0.6, 0.9)), -80.0, float(rng.uniform(-100, 0))
        else:
            v, t1, t2 = float(rng.uniform(0.9, 1.0)), HITTING_THETA1_DEG, HITTING_THETA2_DEG
        played.append(player.play(round(v, 2), int(rng.integers(150, 320)), t1, t2))
    aborted = [(t.trial_index, t.abort_cause, t.reason) for t in played if t.outcome == "aborted"]
    assert len(aborted) <= 6, aborted
    # Only what a starved host causes: the robot's watchdog, or an input gap past the limit.
    assert all(cause in ("robot_watchdog", "input_lost") for _i, cause, _r in aborted), aborted
    qtbot.waitUntil(lambda: tab.writer is None, timeout=5000)  # the quota closed it
    recorder.close()

    loaded = SessionStore(services.config.sessions.root_path).load(session_id)
    assert not loaded.is_open
    n_rows = 20 + len(aborted)
    assert len(loaded.trials) == n_rows
    assert len(recorder.done) == n_rows
    assert services.connection.simulator.call(lambda fw: fw.n_launches) == n_rows
    for row, done in zip(loaded.trials, recorder.done, strict=True):
        executed = done.data
        if row.outcome == "aborted":
            continue
        assert row.outcome == executed["outcome"]
        assert row.speed == executed["speed"]
        if row.extra.get("is_late_strike"):
            # A starved player struck after the ball passed: the robot's trial ended with no
            # strike (dt=-), and the row keeps the late swing's ΔT from the robot's own
            # STRIKE_STARTED and LAUNCHED stamps, a miss (docs/data-format.md).
            assert math.isnan(executed["delay_ms"]) and row.outcome == "miss"
            passed, launched = row.extra.get("t_ball_passed_ms"), row.extra.get("t_launch_ms")
            assert passed is None or launched is None or row.delay_ms > passed - launched
            continue
        assert row.delay_ms == executed["delay_ms"]
        assert row.theta1_deg == executed["theta1_deg"]
        assert row.theta2_deg == executed["theta2_deg"]
        assert row.outcome_source == "sensor"
    assert [t.trial_uid for t in loaded.trials] == [t.trial_uid for t in played]
    outcomes = {t.outcome for t in loaded.trials} - {"aborted"}
    assert outcomes == {"hit", "miss"}  # the seeded play gives both
    assert loaded.meta.subject_id == "S07" and loaded.meta.extra["quota"] == 20
    # The window shows the same: 20 rows, the scatter's hits and misses, the ended session.
    window.refresh()
    assert tab.table.rowCount() == n_rows
    assert tab.scatter.n_hits + tab.scatter.n_misses == 20
    assert tab.scatter.n_hits == sum(t.outcome == "hit" for t in loaded.trials)
    assert "complete" in tab.message_label.text()
    assert services.arbiter.owner is None
