"""The Data tab lists the sessions on a worker thread: a slow listing never blocks the GUI
thread, which shows that a listing is under way and only receives the finished result."""

from __future__ import annotations

import threading
import time

import pytest
from PySide6.QtCore import QTimer

from robota_gui.app import build_services
from robota_gui.config import Config, SessionsConfig
from robota_gui.gui.data_tab import DataTab
from robota_gui.storage import SessionMeta, SessionStore


class _HeldStore(SessionStore):
    """Real files; its listing waits until the test lets it go (a stand-in for timing only)."""

    def __init__(self, root) -> None:
        super().__init__(root)
        self.go = threading.Event()
        self.threads: list[int] = []

    def list(self):
        self.threads.append(threading.get_ident())
        assert self.go.wait(30), "the test never let the listing go"
        return super().list()


def _record(root, subject: str) -> None:
    store = SessionStore(root)
    meta = SessionMeta(session_id=f"human-{subject}", kind="human", subject_id=subject)
    with store.create(meta) as w:
        w.append_trial(started_at="2026-12-13T06:00:00Z", ended_at="2026-12-13T06:00:01Z",
                       speed=0.9, delay_ms=250.0, theta1_deg=0.0, theta2_deg=21.27,
                       outcome="hit", outcome_source="sensor")  # fmt: skip


@pytest.fixture
def held_tab(qtbot, tmp_path):
    """A Data tab on a real sessions folder with S01 in it, listing through a held store."""
    root = tmp_path / "sessions"
    _record(root, "S01")
    held = _HeldStore(root)
    config = Config(sessions=SessionsConfig(root=str(root)))
    services = build_services(config, profile_dir=tmp_path / "p", use_joystick=False,
                              start_teleop=False)  # fmt: skip
    tab = DataTab(services, store=held)
    qtbot.addWidget(tab)
    tab.show()
    tab.held = held
    yield tab
    held.go.set()
    tab.shutdown()
    services.close()


def test_a_slow_listing_never_blocks_the_gui_thread(held_tab, qtbot):
    tab, held = held_tab, held_tab.held
    _record(held.root, "S02")
    qtbot.waitUntil(lambda: len(held.threads) == 1, timeout=10000)
    assert tab.is_listing and tab.listing_progress.isVisible()
    assert tab.listing_progress.format() == "listing…"
    # Meanwhile the GUI thread runs its event loop: timers fire, typing filters the rows.
    ticks: list[int] = []
    timer = QTimer(tab)
    timer.timeout.connect(lambda: ticks.append(1))
    timer.start(5)
    qtbot.waitUntil(lambda: len(ticks) >= 5, timeout=5000)
    tab.filter_edit.setText("S02")
    assert tab.browser.rowCount() == 0  # nothing listed yet, and nothing waited for
    assert tab.refresh() is None and len(held.threads) == 1  # queued, not a second thread
    held.go.set()
    qtbot.waitUntil(lambda: not tab.is_listing, timeout=10000)
    assert len(held.threads) == 2  # the queued listing ran after the first
    assert threading.get_ident() not in held.threads  # never on the GUI thread
    assert [tab.browser.item(0, 0).text()] == ["human-S02"] and tab.browser.rowCount() == 1
    assert not tab.listing_progress.isVisible() and tab.n_listings == 2


def test_a_session_recorded_meanwhile_shows_up_after_the_listing(held_tab, qtbot):
    tab, held = held_tab, held_tab.held
    qtbot.waitUntil(lambda: len(held.threads) == 1, timeout=10000)
    _record(held.root, "S02")  # while the first listing is held
    assert tab.follow_folder() is False  # a listing is under way: looked at after it
    held.go.set()
    qtbot.waitUntil(lambda: tab.browser.rowCount() == 2 and not tab.is_listing, timeout=10000)


def test_a_costly_look_at_the_folder_makes_the_tab_look_less_often(held_tab, qtbot, monkeypatch):
    import robota_gui.gui.data_tab as data_tab

    tab, held = held_tab, held_tab.held
    held.go.set()
    qtbot.waitUntil(lambda: tab.n_listings == 1 and not tab.is_listing, timeout=10000)
    assert tab._folder_timer.interval() == data_tab.FOLDER_POLL_MS
    real = data_tab.folder_signature

    def costly(root):  # a big archive: the look costs 0.2 s of the worker thread's CPU
        start = time.thread_time()
        while time.thread_time() - start < 0.2:
            pass
        return real(root)

    monkeypatch.setattr(data_tab, "folder_signature", costly)
    assert tab.follow_folder()
    qtbot.waitUntil(lambda: not tab.is_listing, timeout=10000)
    assert tab._folder_timer.interval() >= 2000  # at most a tenth of a CPU spent looking
