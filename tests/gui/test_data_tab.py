from pathlib import Path

import numpy as np
import pytest

from robota_gui.app import build_services
from robota_gui.config import Config, SessionsConfig
from robota_gui.experiments.demo_data import DemoDataRequest
from robota_gui.gui.data_tab import BROWSER_COLUMNS, DataTab
from robota_gui.storage import SessionMeta, SessionStore, read_csv
from robota_gui.user_dirs import default_output_dir


def _fill_store(root, rng):
    store = SessionStore(root)
    written = {}
    for k, subject in enumerate(("S01", "S02", "S03")):
        meta = SessionMeta(session_id=f"human-{subject}", kind="human", subject_id=subject,
                           synthetic=(k == 2), pilot=(k == 1))  # fmt: skip
        with store.create(meta) as w:
            rows = []
            for i in range(15):
                hit = bool(rng.random() < 0.35)
                values = dict(
                    # the launch speed is a fraction of full speed: 0 to 1
                    speed=float(np.clip(rng.normal(0.92 if hit else 0.7, 0.05), 0.0, 1.0)),
                    delay_ms=float(rng.normal(300 if hit else 700, 90)),
                    theta1_deg=float(rng.normal(0, 0.1)),
                    theta2_deg=21.27 if hit else float(rng.uniform(-10, 21.27)),
                )
                if i == 0:
                    w.write_samples(1, tel_t_robot_ms=np.arange(20) * 10.0,
                                    tel_t_host_s=np.arange(20) * 0.01,
                                    tel_theta1_deg=np.linspace(0, 0, 20),
                                    tel_theta2_deg=np.linspace(-60, 21.27, 20),
                                    input_t_s=np.arange(20) * 0.01,
                                    aim_theta1_deg=np.zeros(20),
                                    aim_theta2_deg=np.full(20, 21.27))  # fmt: skip
                w.append_trial(started_at="2026-12-13T06:00:00Z", ended_at="2026-12-13T06:00:01Z",
                               outcome="hit" if hit else "miss", outcome_source="sensor",
                               **values)  # fmt: skip
                rows.append((values, hit))
            w.close()
        written[meta.session_id] = rows
    return written


def _wait_listed(tab, qtbot, n_before: int) -> None:
    """Until the tab's worker has listed the sessions after `n_before` listings."""
    qtbot.waitUntil(lambda: tab.n_listings > n_before and not tab.is_listing, timeout=10000)


def _refresh(tab, qtbot) -> None:
    n_before = tab.n_listings
    tab.refresh()
    _wait_listed(tab, qtbot, n_before)


@pytest.fixture
def tab(qtbot, tmp_path, rng):
    root = tmp_path / "sessions"
    written = _fill_store(root, rng)
    config = Config(sessions=SessionsConfig(root=str(root)))
    services = build_services(config, profile_dir=tmp_path / "p", use_joystick=False,
                              start_teleop=False)  # fmt: skip
    tab = DataTab(services)
    qtbot.addWidget(tab)
    tab.resize(1300, 800)
    tab.show()
    tab.written = written
    _wait_listed(tab, qtbot, 0)
    yield tab
    tab.shutdown()
    services.close()


def test_browser_lists_filters_and_multiselects(tab):
    assert tab.browser.rowCount() == 3
    tab.filter_edit.setText("S02")
    assert [s.subject_id for s in tab.visible_summaries()] == ["S02"]
    tab.filter_edit.setText("")
    tab.synthetic_check.setChecked(False)
    assert tab.browser.rowCount() == 2
    tab.synthetic_check.setChecked(True)
    tab.select_sessions(["human-S01", "human-S03"])
    assert tab.selected_ids == ["human-S01", "human-S03"]
    assert len(tab.trials) == 30 and tab.trial_table.rowCount() == 30
    texts = [tab.browser.item(r, 8).text() for r in range(3)]
    assert texts.count("synthetic") == 1


def test_statistics_equal_an_independent_computation(tab):
    tab.select_sessions(["human-S01", "human-S02"])
    rows = tab.written["human-S01"] + tab.written["human-S02"]
    for row, name in enumerate(("speed", "delay_ms", "theta1_deg", "theta2_deg")):
        allv = np.array([v[name] for v, _ in rows])
        hits = np.array([v[name] for v, h in rows if h])
        digits = 1 if name == "delay_ms" else 3
        assert tab.table1.cell_text(row, 3) == f"{hits.mean():.{digits}f}"
        assert tab.table1.cell_text(row, 4) == f"{allv.mean():.{digits}f}"
        assert tab.table1.cell_text(row, 5) == f"{hits.std(ddof=1):.{digits}f}"
        assert tab.table1.cell_text(row, 6) == f"{allv.std(ddof=1):.{digits}f}"
    n_hits = sum(h for _, h in rows)
    assert tab.scatter.hits.data.size == n_hits
    assert tab.scatter.misses.data.size == len(rows) - n_hits
    sep = tab.fitness.separations[2]
    assert sep is not None
    assert sep.n_true_hit + sep.n_false_miss == n_hits
    assert "AUC" in tab.fitness.label_2d.text()


def test_export_selection_and_plots(tab, tmp_path):
    tab.select_sessions(["human-S02"])
    out = tmp_path / "export" / "sel.csv"
    out.parent.mkdir()
    message = tab.export_selection(out)
    assert "Exported 1 session" in message
    rows = read_csv(out)
    assert len(rows) == 15 and {r["session_id"] for r in rows} == {"human-S02"}
    for suffix in ("png", "svg"):
        path = tmp_path / f"scatter.{suffix}"
        assert "Saved" in tab.save_plot(path, tab.scatter)
        assert path.stat().st_size > 500
    tab.pages.setCurrentIndex(3)
    assert "Saved" in tab.save_plot(tmp_path / "fg.png")
    assert "png or .svg" in tab.save_plot(tmp_path / "fg.jpg")


def test_replay_scrubs_recorded_samples(tab):
    tab.select_sessions(["human-S01"])
    tab.replay_trial(0)
    assert tab.replay.n_frames == 20
    tab.replay.slider.setValue(19)
    assert tab.replay.view.state.theta2_deg == pytest.approx(21.27)
    tab.replay.slider.setValue(0)
    assert tab.replay.view.state.theta2_deg == pytest.approx(-60.0)
    tab.replay_trial(1)
    assert tab.replay.n_frames == 0 and "no samples" in tab.replay.label.text()


def test_demo_data_runs_off_the_gui_thread(tab, qtbot):
    tab.start_demo_data(DemoDataRequest(1, 2, seed=3, time_scale=8.0))
    assert tab.is_busy and tab.demo_progress.isVisible()
    qtbot.waitUntil(lambda: not tab.is_busy and "recorded" in tab.status.text(), timeout=30000)
    qtbot.waitUntil(lambda: tab.browser.rowCount() == 4, timeout=10000)


def test_export_runs_off_the_gui_thread_and_reports(tab, qtbot, tmp_path):
    tab.select_sessions(["human-S01", "human-S03"])
    out = tmp_path / "export" / "bg.csv"
    out.parent.mkdir()
    tab.start_export(out)
    # Until the worker's end is polled the button stays disabled and the bar shows.
    assert tab.is_exporting or tab.export_worker.isFinished()
    assert not tab.export_button.isEnabled() and tab.export_progress.isVisible()
    assert tab.status.text().startswith("Exporting… 0 of 2 sessions")
    qtbot.waitUntil(lambda: tab.export_button.isEnabled(), timeout=30000)
    assert tab.status.text() == f"Exported 2 session(s), 30 trials, to {out}."
    assert not tab.export_progress.isVisible()
    rows = read_csv(out)
    assert [r["session_id"] for r in rows] == ["human-S01"] * 15 + ["human-S03"] * 15

    # a problem in the data: nothing written, the problem in words
    log = tab.store.folder("human-S03") / "trials.jsonl"
    lines = log.read_text().splitlines(keepends=True)
    log.write_text("".join(lines[:3] + lines[4:]))  # a trial row vanished (hand edit)
    again = tmp_path / "export" / "again.csv"
    tab.start_export(again)
    qtbot.waitUntil(lambda: tab.export_button.isEnabled(), timeout=30000)
    assert tab.status.text().startswith("Export failed: human-S03: trial index")
    assert not again.exists() and sorted(p.name for p in out.parent.iterdir()) == ["bg.csv"]


def test_a_big_selection_loads_off_the_gui_thread_and_a_newer_one_wins(qtbot, tab):
    tab.load_in_thread_above_trials = 20  # these sessions hold 15 trials each
    tab.select_sessions(["human-S01", "human-S02"])
    # Not loaded on the GUI thread: the tab says so, and the old (empty) selection stays.
    assert tab.is_loading or tab.load_worker is not None
    assert tab.summary_label.text().startswith("Loading")
    assert len(tab.trials) == 0
    qtbot.waitUntil(lambda: len(tab.trials) == 30, timeout=10000)
    assert tab.trial_table.rowCount() == 30 and tab.load_worker is None
    assert tab.summary_label.text().startswith("2 session(s), 30 trials")
    assert set(tab.trial_sessions) == {"human-S01", "human-S02"}
    # A big load, superseded at once by a small selection: the small one is what stays.
    tab.select_sessions(["human-S01", "human-S02", "human-S03"])
    old = tab.load_worker
    assert old is not None
    tab.select_sessions(["human-S03"])  # 15 trials: loads at once
    assert len(tab.trials) == 15 and set(tab.trial_sessions) == {"human-S03"}
    # The tab polls the old worker to its end and drops its result.
    qtbot.waitUntil(lambda: old.isFinished() and tab.load_worker is None, timeout=10000)
    assert set(tab.trial_sessions) == {"human-S03"} and len(tab.trials) == 15


def test_a_damaged_session_is_listed_and_its_problems_are_on_the_status_line(tab, qtbot):
    from robota_gui.storage.session_store import LOG_FILE

    log = tab.store.folder("human-S01") / LOG_FILE
    lines = log.read_bytes().splitlines(keepends=True)
    log.write_bytes(b"".join([*lines[:3], lines[2], *lines[3:]]))  # a row copied by hand
    broken = tab.store.root / "human-S09"
    broken.mkdir()
    (broken / "session.json").write_bytes(b"[" * 200_000)  # absurd nesting, no log
    _refresh(tab, qtbot)
    assert tab.browser.rowCount() == 4
    tab.select_sessions(["human-S01"])
    qtbot.waitUntil(lambda: "that row is not counted" in tab.status.toolTip(), timeout=5000)
    assert tab.status.text().startswith("human-S01: trial index 2 where 3 was expected")
    # the copy is never counted: 15 trials and the hit rate of the rows written
    rows = tab.written["human-S01"]
    assert len(tab.trials) == 15 and [t.trial_index for t in tab.trials] == list(range(1, 16))
    assert tab.arrays.n_hits == sum(hit for _, hit in rows)
    assert f"{len(rows)} trials" in tab.summary_label.text()
    tab.select_sessions(["human-S09"])
    qtbot.waitUntil(
        lambda: "human-S09: trials.jsonl is missing" in tab.status.toolTip(), timeout=5000
    )
    tab.grab().save(str(tab.store.root.parent / "data_tab_problems.png"))
    tab.select_sessions(["human-S02"])  # a healthy session: the problems are no longer shown
    qtbot.waitUntil(lambda: tab.status.text() == "", timeout=5000)


def test_the_browser_follows_the_sessions_folder_by_itself(tab, qtbot, rng):
    """A session recorded elsewhere (another tab, `robota-gui demo-data`) shows up without
    Refresh, and a selected session that grows is loaded again with its new trials."""
    assert tab.browser.rowCount() == 3
    store = SessionStore(tab.store.root)
    writer = store.create(SessionMeta(session_id="human-S09", kind="human", subject_id="S09"))
    qtbot.waitUntil(lambda: tab.browser.rowCount() == 4, timeout=5000)
    tab.select_sessions(["human-S09"])
    assert len(tab.trials) == 0
    writer.append_trial(started_at="2026-12-13T06:00:00Z", ended_at="2026-12-13T06:00:01Z",
                        speed=0.9, delay_ms=250.0, theta1_deg=0.0, theta2_deg=21.27,
                        outcome="hit", outcome_source="sensor")  # fmt: skip
    qtbot.waitUntil(lambda: len(tab.trials) == 1, timeout=5000)
    assert tab.selected_ids == ["human-S09"]
    writer.close()
    state_col = BROWSER_COLUMNS.index("state")

    def state_of_s09() -> str:
        rows = range(tab.browser.rowCount())
        (row,) = [r for r in rows if tab.browser.item(r, 0).text() == "human-S09"]
        return tab.browser.item(row, state_col).text()

    assert state_of_s09() == "active"
    qtbot.waitUntil(lambda: state_of_s09() == "closed", timeout=5000)
    qtbot.waitUntil(lambda: not tab.is_listing, timeout=5000)
    n_listed = tab.n_listings
    assert tab.follow_folder() is True  # a look on the worker thread
    qtbot.waitUntil(lambda: not tab.is_listing, timeout=5000)
    assert tab.n_listings == n_listed  # nothing changed since: nothing listed again


def test_save_dialogs_open_in_the_users_exports_folder_and_the_export_works(tab, tmp_path):
    path = Path(tab.dialog_path("trials.csv"))
    # The user's data folder, never beside the sessions folder (./sessions in a checkout).
    assert path == default_output_dir("exports") / "trials.csv" and path.parent.is_dir()
    assert not path.is_relative_to(tab.store.root.parent)
    tab.select_sessions(["human-S01"])
    assert tab.export_selection(path).startswith("Exported 1 session(s)")


def test_exporting_an_unclosed_session_warns_on_screen(tab, qtbot, tmp_path):
    store = SessionStore(tab.store.root)
    writer = store.create(SessionMeta(session_id="human-S10", kind="human", subject_id="S10",
                                      operator="=1+1"))  # fmt: skip
    writer.append_trial(started_at="2026-12-13T06:00:00Z", ended_at="2026-12-13T06:00:01Z",
                        speed=0.9, delay_ms=250.0, theta1_deg=0.0, theta2_deg=21.27,
                        outcome="hit", outcome_source="sensor")  # fmt: skip
    writer.release()  # left open
    _refresh(tab, qtbot)
    tab.select_sessions(["human-S10"])
    out = tmp_path / "open.csv"
    tab.start_export(out)
    qtbot.waitUntil(lambda: tab.export_button.isEnabled(), timeout=30000)
    assert "⚠ Warnings: human-S10: the session is not closed" in tab.status.text()
    assert "e65100" in tab.status.styleSheet()
    assert read_csv(out)[0]["operator"] == "=1+1"
    assert "'=1+1" in out.read_text()  # neutralised in the file
    tab.raw_text_check.setChecked(True)
    raw = tmp_path / "raw.csv"
    tab.start_export(raw)
    qtbot.waitUntil(lambda: tab.export_button.isEnabled(), timeout=30000)
    assert ",=1+1," in raw.read_text()


def test_trials_without_a_strike_are_shown_as_dashes_and_left_out_of_the_numbers(
    tab, qtbot, tmp_path
):
    """Misses whose ball passed before any strike and aborted trials have no ΔT or angles:
    "–" in the table, no point in the plots, and Table I leaves them out."""
    nan = float("nan")
    with tab.store.create(SessionMeta(session_id="human-S04", kind="human",
                                      subject_id="S04")) as w:  # fmt: skip
        for i in range(6):
            w.append_trial(started_at="2026-12-13T06:00:00Z", ended_at="2026-12-13T06:00:01Z",
                           speed=0.6, delay_ms=nan, theta1_deg=nan, theta2_deg=nan,
                           outcome="miss" if i % 2 else "aborted",
                           outcome_source="sensor" if i % 2 else "none",
                           reason="" if i % 2 else "STOP pressed")  # fmt: skip
        w.close()
    _refresh(tab, qtbot)
    tab.select_sessions(["human-S01"])
    before = [[tab.table1.cell_text(r, c) for c in range(2, 7)] for r in range(4)]
    fitness_before = tab.fitness.separations[1]
    tab.select_sessions(["human-S01", "human-S04"])
    assert len(tab.trials) == 21
    texts = [tab.trial_table.cell_text(r, c) for r in range(15, 21) for c in (2, 3, 4)]
    assert set(texts) == {"–"}
    after = [[tab.table1.cell_text(r, c) for c in range(2, 7)] for r in range(4)]
    assert after[1:] == before[1:]  # ΔT, θ1, θ2: the same trials count
    assert after[0] != before[0]  # speed: the three misses count (every launch has a speed)
    assert not any("nan" in t.lower() for row in after for t in row)
    rows = tab.written["human-S01"]
    assert tab.scatter.hits.data.size + tab.scatter.misses.data.size == len(rows)
    assert "3 without a strike not drawn" in tab.scatter.getPlotItem().titleLabel.text
    sep = tab.fitness.separations[1]
    assert sep is not None and fitness_before is not None
    assert sep.n_true_miss + sep.n_false_hit == fitness_before.n_true_miss + (
        fitness_before.n_false_hit)  # fmt: skip
    tab.grab().save(str(tmp_path / "data_tab_no_strike.png"))
