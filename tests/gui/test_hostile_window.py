"""The main window opens over a sessions folder holding hostile session folders: each is one
session's problem (listed on the Data tab), never a failed start."""

from __future__ import annotations

import zlib

from robota_gui.app import build_services
from robota_gui.config import Config, SessionsConfig
from robota_gui.gui.main_window import MainWindow
from robota_gui.storage import SessionMeta, SessionStore
from robota_gui.storage.session_store import LOG_FILE
from robota_gui.storage.trial_log import encode_log_line


def test_the_window_opens_over_hostile_sessions(qtbot, tmp_path):
    root = tmp_path / "sessions"
    store = SessionStore(root)
    for sid in ("good", "nested", "badlist", "empty"):
        meta = SessionMeta(session_id=sid, kind="human", subject_id="S01")
        writer = store.create(meta)
        writer.append_trial(started_at="2026-12-13T06:00:00Z", ended_at="2026-12-13T06:00:01Z",
                            speed=0.5, delay_ms=300.0, theta1_deg=0.0, theta2_deg=21.27,
                            outcome="hit", outcome_source="sensor")  # fmt: skip
        writer.release()  # left open, as after a crash: the window offers to resume
    covered = b"[" * 200_000 + b"]" * 199_999
    with open(root / "nested" / LOG_FILE, "ab") as fh:
        fh.write(covered + b',"' + b"%08x" % zlib.crc32(covered) + b'"]\n')
    with open(root / "badlist" / LOG_FILE, "ab") as fh:
        fh.write(encode_log_line({"type": "discard", "trial_index": [1], "reason": "x"}))
    (root / "empty" / LOG_FILE).write_bytes(b"")
    (root / "junk").mkdir()  # a folder with nothing a session has

    config = Config(sessions=SessionsConfig(root=str(root)))
    services = build_services(config, profile_dir=tmp_path / "p", use_joystick=False)
    window = MainWindow(services, connect_on_start=False)
    qtbot.addWidget(window)
    window.show()
    try:
        qtbot.waitUntil(lambda: window.resume_box is not None, timeout=5000)
        data_tab = window.tabs.widget(2)
        qtbot.waitUntil(lambda: data_tab.n_listings and not data_tab.is_listing, timeout=10000)
        listed = {s.session_id: s for s in data_tab.summaries}
        assert set(listed) == {"good", "nested", "badlist", "empty", "junk"}
        assert listed["good"].problems == ()
        for sid in ("nested", "badlist", "empty", "junk"):
            assert listed[sid].problems, sid
        assert window.isVisible()
    finally:
        window.shutdown()
        services.close()
