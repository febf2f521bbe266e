"""The Data tab counts only trials whose values are in their documented ranges (issue 29).

A session with a duplicated row, an impossible value and a 100 MB reason: the browser marks it,
the status line names its problems, and the counts are those of the 20 real trials (4 hits,
20 %, where a duplicated hit used to show 21 trials and 23.8 %). The 100 MB line once took the
tab 48 s to load; it is skipped unread now.
"""

from __future__ import annotations

import zlib

import pytest

from robota_gui.app import build_services
from robota_gui.config import Config, SessionsConfig
from robota_gui.gui.data_tab import BROWSER_COLUMNS, DataTab
from robota_gui.storage import SessionMeta, SessionStore
from robota_gui.storage.session_store import LOG_FILE
from robota_gui.storage.trial_log import encode_log_line, parse_log


def _checked(row_text: bytes) -> bytes:
    covered = row_text[:-1]
    return covered + b',"' + b"%08x" % zlib.crc32(covered) + b'"]\n'


def _hostile_session(root) -> None:
    store = SessionStore(root)
    with store.create(SessionMeta(session_id="s1", kind="human", subject_id="S01")) as w:
        for i in range(20):
            outcome = "hit" if i % 5 == 0 else "miss"
            w.append_trial(started_at="2026-12-13T06:00:00Z", ended_at="2026-12-13T06:00:01Z",
                           speed=0.8, delay_ms=300.0 + i, theta1_deg=0.0, theta2_deg=21.27,
                           outcome=outcome, outcome_source="sensor")  # fmt: skip
    log = root / "s1" / LOG_FILE
    lines = log.read_bytes().splitlines(keepends=True)
    records = parse_log(log.read_bytes())[0]
    impossible = [21, "u21", *records[1][2:4], 10.0, -500.0, *records[1][6:]]  # speed, ΔT
    head = encode_log_line([22, "u22", *records[1][2:11]])[:-12]  # up to the reason
    huge = _checked(head + b',"' + b"\x1b[2J" * 25_000_000 + b'","",{}]')  # 100 MB
    log.write_bytes(
        b"".join([*lines[:2], lines[1], *lines[2:-1], encode_log_line(impossible), huge, lines[-1]])
    )


@pytest.fixture
def tab(qtbot, tmp_path):
    root = tmp_path / "sessions"
    _hostile_session(root)
    config = Config(sessions=SessionsConfig(root=str(root)))
    services = build_services(config, profile_dir=tmp_path / "p", use_joystick=False,
                              start_teleop=False)  # fmt: skip
    tab = DataTab(services)
    qtbot.addWidget(tab)
    qtbot.waitUntil(lambda: tab.n_listings == 1 and not tab.is_listing, timeout=20_000)
    tab.show()
    yield tab
    tab.shutdown()
    services.close()


def test_only_real_trials_are_counted_and_the_problems_are_shown(tab, qtbot):
    state = tab.browser.item(0, BROWSER_COLUMNS.index("state")).text()
    assert state == "closed, 3 problem(s)"
    assert tab.browser.item(0, BROWSER_COLUMNS.index("trials")).text() == "20"
    assert tab.browser.item(0, BROWSER_COLUMNS.index("hit rate")).text() == "20%"
    tab.select_sessions(["s1"])
    qtbot.waitUntil(lambda: len(tab.trials) == 20, timeout=20_000)
    assert [t.trial_index for t in tab.trials] == list(range(1, 21))
    assert (tab.arrays.n, tab.arrays.n_hits) == (20, 4)
    assert "20 trials, 20 decided, 4 hits (20.0%)" in tab.summary_label.text()
    assert tab.status.text().startswith("s1: trials.jsonl line 24 holds 100.0 MB")
    tip = tab.status.toolTip()
    assert "speed 10.0 is outside its range" in tip and "trial index 1 where 2" in tip
    assert "\x1b" not in tip + tab.status.text()
    # It took 48 s before: the 100 MB line is skipped unread, never held as a reason.
    assert all(len(t.reason) <= 2000 for t in tab.trials)
