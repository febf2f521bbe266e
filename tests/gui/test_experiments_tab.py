import pytest

from robota_gui.app import build_services
from robota_gui.config import Config, SessionsConfig
from robota_gui.experiments.experiment_runs import ExperimentConfig
from robota_gui.gui.experiments_tab import ExperimentsTab, NotSaved, _experiment_job
from robota_gui.gui.generator_worker import GeneratorWorker


@pytest.fixture
def tab(qtbot, tmp_path):
    config = Config(sessions=SessionsConfig(root=str(tmp_path / "sessions")))
    services = build_services(config, profile_dir=tmp_path / "p", use_joystick=False,
                              start_teleop=False)  # fmt: skip
    tab = ExperimentsTab(services)
    qtbot.addWidget(tab)
    tab.show()
    yield tab
    tab.shutdown()
    services.close()


def test_runs_an_experiment_and_shows_its_results(tab, qtbot, tmp_path):
    out = tmp_path / "out"
    tab.start("unreliability", ExperimentConfig(runs=1), out)
    assert not tab.run_button.isEnabled()
    qtbot.waitUntil(lambda: tab.result is not None, timeout=60000)
    assert tab.progress.value() == 100 and tab.run_button.isEnabled()
    assert tab.summary.rowCount() == len(tab.result.summary)
    assert tab.figures.count() == len(tab.result.figures) == 2
    assert "does NOT hold" in tab.checks.toPlainText() or "holds" in tab.checks.toPlainText()
    names = {p.name for p in out.iterdir()}
    assert {"unreliability_runs.csv", "unreliability_summary.md",
            "unreliability_outcomes.png"} <= names  # fmt: skip


def test_stop_ends_a_run_early_without_writing(tab, qtbot, tmp_path):
    out = tmp_path / "out2"
    tab.start("unreliability", ExperimentConfig(runs=50), out)
    qtbot.waitUntil(lambda: tab.worker.latest() is not None, timeout=20000)
    tab._on_stop()
    qtbot.waitUntil(lambda: tab.run_button.isEnabled(), timeout=30000)
    assert tab.result is None and "Stopped" in tab.status.text()
    assert not (out / "unreliability_runs.csv").exists()
    assert not out.exists()  # the empty folder made for it is gone too


def test_the_description_and_status_are_never_cut_to_one_line(tab, qtbot):
    tab.resize(1280, 640)  # the tab's share of a 1280 x 800 window

    def whole(label) -> bool:
        return label.height() >= label.heightForWidth(label.width())

    for name in ("unreliability", "adaptation", "humans"):
        tab.name_combo.setCurrentText(name)
        qtbot.waitUntil(lambda: whole(tab.description), timeout=2000)
    tab._say("The output folder cannot be written: " + "a long reason " * 12)
    qtbot.waitUntil(lambda: whole(tab.status) and whole(tab.description), timeout=2000)
    assert tab.status.heightForWidth(tab.status.width()) > 2 * tab.fontMetrics().height()


def test_an_unusable_output_folder_is_refused_before_any_work(tab, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    tab.start("unreliability", ExperimentConfig(runs=1), blocker / "out")
    assert tab.worker is None and tab.run_button.isEnabled()
    assert "cannot be written to" in tab.status.text() and "another" in tab.status.text()


def test_results_that_cannot_be_saved_are_still_shown(tab, qtbot, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    out = blocker / "out"  # passes no check: as if the disk filled during the run
    job = _experiment_job("unreliability", ExperimentConfig(runs=1), tab.store, out)
    tab.out_dir = out
    tab.worker = GeneratorWorker(job, tab)
    tab.worker.start()
    tab._timer.start()
    qtbot.waitUntil(lambda: tab.run_button.isEnabled() and tab.result is not None, timeout=60000)
    assert isinstance(tab.worker.latest(), NotSaved)
    assert tab.summary.rowCount() == len(tab.result.summary) > 0
    assert tab.figures.count() == 2 and tab.figure_paths == []
    words = tab.status.text()
    assert "could not be written" in words and "shown here" in words


def test_results_go_to_the_users_data_folder_not_beside_the_sessions(qtbot, tmp_path, monkeypatch):
    """Issue 25 item 10: with ./sessions in a checkout, results/ landed in the checkout."""
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    config = Config(sessions=SessionsConfig(root=str(tmp_path / "checkout" / "sessions")))
    services = build_services(config, profile_dir=tmp_path / "p", use_joystick=False,
                              start_teleop=False)  # fmt: skip
    tab = ExperimentsTab(services)
    qtbot.addWidget(tab)
    try:
        out = tab.out_edit.text()
        assert out.startswith(str(tmp_path / "data")) and out.endswith("experiments")
        assert not out.startswith(str(tmp_path / "checkout"))
    finally:
        tab.shutdown()
        services.close()


def test_the_tab_says_which_volunteers_it_used_and_which_it_left_out(tab, qtbot, tmp_path):
    """Issue 25 item 12 in the window too: real and synthetic volunteers are never mixed
    unasked, and the tab says what it left out for as long as the run goes."""
    from robota_gui.experiments.volunteers import make_profiles, record_virtual_sessions
    from robota_gui.storage import SessionMeta

    store = tab.store
    list(record_virtual_sessions(store, make_profiles(2, seed=0), 6))
    meta = SessionMeta(
        session_id="real-S07", kind="human", operator="lab", subject_id="S07", synthetic=False
    )
    writer = store.create(meta)
    for i in range(6):
        writer.append_trial(
            started_at="2026-12-01T10:00:00Z", ended_at="2026-12-01T10:00:02Z",
            speed=0.9, delay_ms=300.0 + 40.0 * i, theta1_deg=0.0, theta2_deg=21.27,
            outcome="hit" if i % 2 else "miss", outcome_source="sensor",
        )  # fmt: skip
    writer.close()
    assert tab.volunteers_combo.currentText() == "auto"
    tab.start("init", ExperimentConfig(runs=1, max_trials=40), tmp_path / "out")
    qtbot.waitUntil(lambda: tab.run_button.isEnabled(), timeout=120_000)
    words = tab.volunteer_label.text()
    assert "1 real (S07)" in words and "left out 2 synthetic (SIM01, SIM02)" in words
    assert tab.result is not None
