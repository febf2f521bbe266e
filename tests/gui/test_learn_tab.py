"""The "Robot learns" tab with real widgets and the simulated robot on a pty: a 100-trial fast
run whose heatmap, holes and metrics match the learner, pause/step/continue, faults, baseline."""

from __future__ import annotations

import logging
import os
import time

import numpy as np
import pytest

from robota_gui.config import Config, RobotConfig, SessionsConfig
from robota_gui.experiments.learning_session import LearnSettings
from robota_gui.gui.density_worker import density_rank, relative_density
from robota_gui.gui.learn_tab import GRID_CELLS_1D, GRID_CELLS_2D, REDRAW_HZ, LearnTab
from robota_gui.learning import DensityGrid
from robota_gui.learning.run_loop import Phase, RunStatus

pytestmark = pytest.mark.gui


@pytest.fixture
def services(tmp_path):
    from robota_gui.app import build_services

    config = Config(
        robot=RobotConfig(sim_realtime=False, sim_wear_per_launch=0.01),
        sessions=SessionsConfig(root=str(tmp_path / "sessions")),
    )
    built = build_services(config, use_joystick=False)
    yield built
    built.close()


@pytest.fixture
def tab(qtbot, services):
    widget = LearnTab(services)
    qtbot.addWidget(widget)
    widget.resize(1200, 800)
    widget.show()
    yield widget
    widget.shutdown()


def _finished(tab: LearnTab) -> bool:
    worker = tab.worker
    return (
        worker is not None
        and not worker.isRunning()
        and tab.snapshot is not None
        and tab.snapshot.is_done
        and len(tab.events) == len(worker.events_since(0))
        and _drawn(tab)
    )


def _drawn(tab: LearnTab, scrub: int | None = None) -> bool:
    """The frame on screen holds every told trial (and is the asked-for replay)."""
    frame = tab.frame
    return frame is not None and frame.n_live_trials == tab.n_told and frame.scrub == scrub


def test_fast_run_of_100_trials_shows_the_learners_state(qtbot, tab, services):
    settings = LearnSettings(dims="delay,speed", oracle="robot", n_trials=100, seed=3)
    t0 = time.monotonic()
    assert tab.start(settings, fast=True)
    qtbot.waitUntil(lambda: _finished(tab), timeout=60000)
    elapsed_s = time.monotonic() - t0
    md = tab.worker.session.md  # the worker's own learner (its thread has ended)
    snap = tab.worker.snapshot()
    assert snap.status is RunStatus.FINISHED and snap.n_phase_trials == 100
    # The tab's replica (on its density thread) holds exactly what the learner was told.
    assert tab.density.wait_idle()
    frame = tab.frame
    assert tab.density.md.n_trials == md.n_trials == frame.n_trials == 105
    np.testing.assert_array_equal(frame.points, md.told_points)
    # Heatmap: the grid and the image drawn from it match a fresh grid of the learner.
    reference = DensityGrid(md, *md.bounds.tolist(), shape=GRID_CELLS_2D)
    finite = np.isfinite(reference.values)
    np.testing.assert_allclose(frame.values[finite], reference.values[finite], atol=1e-9)
    # By default the 2-D map is coloured by rank (issue 25), on the fixed levels 0 to 1.
    assert tab.view.map_scale == "rank"
    shown = density_rank(frame.values)  # the values match the reference: checked above
    np.testing.assert_allclose(tab.view.shown_values, shown, atol=1e-9)
    # The image is that rank through the colour map.
    lut = tab.view.lut
    expected = lut[np.minimum((shown * 255).astype(int), 255)]
    np.testing.assert_array_equal(tab.view.image.image, expected)
    # The density over its peak, as before, with the rank unticked.
    tab.rank_scale.setChecked(False)
    shown = relative_density(reference.values, log_scale=False)
    qtbot.waitUntil(lambda: np.allclose(tab.view.shown_values, shown, atol=1e-9), timeout=5000)
    tab.rank_scale.setChecked(True)
    # Holes: one ellipse centre per hole, at the learner's centres.
    xs, ys = tab.view.hole_centres.getData()
    centres = np.array([h.centre for h in md.holes])
    assert len(xs) == md.n_holes == len(centres)
    np.testing.assert_allclose(np.column_stack([xs, ys]), centres)
    # Trials marked: successes and failures.
    n_hits = int(md.told_successes.sum())
    assert len(tab.view.successes.getData()[0]) == n_hits
    assert len(tab.view.failures.getData()[0]) == md.n_trials - n_hits
    # Metrics panel.
    labels = {k: v.text() for k, v in tab.metric_labels.items()}
    assert labels["stage"] == md.stage.value.replace("_", " ")
    assert labels["holes"] == str(md.n_holes)
    assert labels["stage"] == frame.stage.value.replace("_", " ")
    assert labels["measure2"] == f"{snap.measure2:.0%}"
    assert labels["rolling"] == f"{snap.rolling_success_rate:.0%}"
    assert labels["trials"].startswith("100 this phase (105 learned from")
    assert labels["session"] == tab.session_id
    assert labels["wear"] == "off"  # the paper's learner tracks no wear
    # Trial strips and the session on disk.
    robot_outcomes = tuple(
        e.success for e in tab.events if e.phase is Phase.ROBOT and not e.is_init
    )
    assert tab.robot_strip.outcomes == robot_outcomes and len(robot_outcomes) == 100
    loaded = services.store.load(tab.session_id)
    assert len(loaded.trials) == 105 and not loaded.is_open
    # Redraws are throttled by the timer, not driven by the trial rate.
    assert tab.view.n_redraws <= elapsed_s * REDRAW_HZ * 1.5 + 3

    # Scrubber: the distribution as it was after 30 trials.
    tab.show_trial(30)
    qtbot.waitUntil(lambda: _drawn(tab, scrub=30), timeout=10000)
    past = md.at_trial(30)
    shown = tab.frame
    assert shown.n_trials == 30
    assert [tuple(h.centre) for h in shown.holes] == [tuple(h.centre) for h in past.holes]
    assert len(tab.view.hole_centres.getData()[0]) == past.n_holes
    past_grid = DensityGrid(past, *md.bounds.tolist(), shape=GRID_CELLS_2D)
    np.testing.assert_allclose(shown.values[finite], past_grid.values[finite], atol=1e-9)
    assert tab.scrub_label.text() == "30 / 105"
    tab.show_trial(None)
    qtbot.waitUntil(lambda: _drawn(tab, scrub=None), timeout=10000)
    assert tab.scrub_label.text() == "live" and tab.frame.n_trials == 105

    # Fig 10: the baseline repeats the first robot trial's point on a fresh fast robot.
    assert tab.baseline_button.isEnabled()
    tab.baseline_button.click()
    qtbot.waitUntil(
        lambda: (
            tab.baseline_worker is not None
            and not tab.baseline_worker.isRunning()
            and len(tab.baseline_strip.outcomes) == 100
        ),
        timeout=30000,
    )
    events = tab.baseline_worker.events_since(0)
    first_robot = next(e for e in tab.events if e.phase is Phase.ROBOT and not e.is_init)
    assert {e.x for e in events} == {first_robot.x}
    assert sum(1 for e in events if e.success) == sum(1 for o in tab.baseline_strip.outcomes if o)


def test_pause_step_and_continue_in_1d(qtbot, tab, caplog):
    caplog.set_level(logging.INFO, logger="robota_gui.experiments.learning_session")
    settings = LearnSettings(dims="delay", oracle="fitness", n_trials=30, seed=1)
    assert tab.start(settings, fast=True, pause_at_trial=5)
    qtbot.waitUntil(
        lambda: tab.snapshot is not None and tab.snapshot.status is RunStatus.PAUSED, timeout=20000
    )
    assert tab.snapshot.n_phase_trials == 5
    assert tab.run_button.text() == "Continue" and not tab.pause_button.isEnabled()
    assert not tab.dims.isEnabled()  # settings are locked while a run exists
    # 1-D view: the curve is the grid's density; the next sample is marked.
    qtbot.waitUntil(lambda: _drawn(tab), timeout=10000)
    # The run's own learner, safe to read: its thread waits for the operator.
    md_run = tab.worker.session.md
    assert md_run.n_trials == tab.frame.n_trials == 10
    reference = DensityGrid(md_run, *md_run.bounds.tolist(), shape=GRID_CELLS_1D)
    _, curve_y = tab.view.curve.getData()
    np.testing.assert_allclose(curve_y, relative_density(reference.values, False), atol=1e-9)
    assert tab.view.next_line.isVisible()
    assert tab.view.next_line.value() == pytest.approx(tab.snapshot.next_point[0])
    pending = tab.snapshot.next_point
    tab.step_button.click()
    qtbot.waitUntil(
        lambda: tab.snapshot.n_phase_trials == 6 and tab.snapshot.status is RunStatus.PAUSED,
        timeout=20000,
    )
    assert tab.events[-1].x == pending  # the highlighted sample is the one that ran
    tab.run_button.click()
    qtbot.waitUntil(lambda: _finished(tab), timeout=20000)
    assert tab.snapshot.n_phase_trials == 30
    # The window's run reaches the log as `learn`'s does (issue 25, item 1).
    lines = [r.getMessage() for r in caplog.records if r.name.endswith("learning_session")]
    sid = tab.worker.session.session_id
    assert (
        f"learning session {sid} started: oracle fitness, dims delay, seed 1, robot none" in lines
    )
    assert sum(line.startswith(f"learning session {sid}: trial ") for line in lines) >= 30
    assert any(line.startswith(f"learning session {sid} ended: ") for line in lines)
    assert tab.reset_button.isEnabled()
    tab.reset_button.click()
    assert tab.density is None and tab.metric_labels["stage"].text() == "–"


def test_robot_fault_pauses_with_a_message_and_the_run_continues(qtbot, tab, services):
    services.connection.connect()
    sim = services.connection.simulator
    sim.set_faults(reboot_mid_trial_rate=1.0)
    settings = LearnSettings(dims="delay", oracle="robot", n_trials=5, seed=2)
    assert tab.start(settings, fast=False)
    qtbot.waitUntil(lambda: "Robot fault" in tab.message.text(), timeout=20000)
    assert "then press Continue" in tab.message.text()  # what to do, not only what happened
    assert services.arbiter.owner == "Robot learns"
    assert tab.snapshot.status is RunStatus.FAULT
    # The point that failed to run is still shown as the commanded one.
    assert tab.metric_labels["commanded"].text().startswith("ΔT ")
    assert "aborted" in tab.metric_labels["last"].text()
    sim.set_faults(reboot_mid_trial_rate=0.0)
    tab.run_button.click()
    qtbot.waitUntil(lambda: _finished(tab), timeout=30000)
    assert tab.snapshot.n_phase_trials == 5
    assert services.arbiter.owner is None
    aborted = [e for e in tab.events if e.success is None]
    assert len(aborted) >= 1


def test_a_second_controller_is_refused_in_words(qtbot, tab, services):
    services.arbiter.acquire("Human session")
    try:
        assert tab.start(LearnSettings(oracle="robot", n_trials=3), fast=False)
        qtbot.waitUntil(lambda: "Human session" in tab.message.text(), timeout=10000)
        assert tab.worker.error.startswith("Robot:")
    finally:
        services.arbiter.release("Human session")


def test_bad_settings_give_a_message(qtbot, tab):
    tab.init.setCurrentIndex(tab.init.findData("human"))
    tab.init_sessions.setText("")
    assert not tab.start()
    assert "session" in tab.message.text()


def _run_into_an_emergency_stop(qtbot, tab, services, n_trials: int, n_events: int):
    """Start a robot run and latch the e-stop once `n_events` trials are in; the robot."""
    services.connection.connect()
    robot = services.connection.robot
    settings = LearnSettings(dims="delay", oracle="robot", n_trials=n_trials, seed=4)
    assert tab.start(settings, fast=False)
    qtbot.waitUntil(lambda: len(tab.events) >= n_events, timeout=20000)
    robot.emergency_stop()
    return robot


def test_emergency_stop_pauses_the_run_with_a_message(qtbot, tab, services):
    robot = _run_into_an_emergency_stop(qtbot, tab, services, n_trials=120, n_events=8)
    # Wait for the robot's estop event itself (an aborted trial may pause the run first).
    qtbot.waitUntil(
        lambda: tab.worker.control.is_paused and "Emergency stop" in tab.worker.message,
        timeout=20000,
    )
    qtbot.waitUntil(lambda: "Emergency stop" in tab.message.text(), timeout=5000)
    qtbot.waitUntil(
        lambda: tab.snapshot.status in (RunStatus.PAUSED, RunStatus.FAULT), timeout=20000
    )
    n_paused = tab.snapshot.n_phase_trials
    assert n_paused < 120 and tab.is_running
    robot.reset_stop()
    tab.run_button.click()
    qtbot.waitUntil(lambda: _finished(tab), timeout=60000)
    assert tab.snapshot.n_phase_trials == 120


def _n_launches(services) -> int:
    return services.connection.simulator.call(lambda fw: fw.n_launches)


def test_continue_into_a_latched_stop_runs_and_records_nothing(qtbot, tab, services):
    """Issue 24, item 5: no command into a latched e-stop, no row for a trial never run, and
    only the operator's Continue after the reset sets the robot moving again."""
    robot = _run_into_an_emergency_stop(qtbot, tab, services, n_trials=12, n_events=6)
    qtbot.waitUntil(
        lambda: (
            tab.worker.control.is_paused
            and tab.snapshot.status in (RunStatus.PAUSED, RunStatus.FAULT)
        ),
        timeout=20000,
    )
    n_launches, n_events = _n_launches(services), len(tab.worker.events_since(0))
    tab.run_button.click()  # Continue, the stop still latched
    qtbot.waitUntil(
        lambda: tab.snapshot.status is RunStatus.FAULT and tab.snapshot.refusal == "ESTOP",
        timeout=20000,
    )
    qtbot.waitUntil(lambda: "Emergency stop latched" in tab.message.text(), timeout=5000)
    assert tab.worker.control.is_paused and tab.is_running
    assert _n_launches(services) == n_launches  # no ball
    assert len(tab.worker.events_since(0)) == n_events  # no row
    robot.reset_stop()
    qtbot.waitUntil(lambda: "Emergency stop reset" in tab.message.text(), timeout=10000)
    assert tab.worker.control.is_paused  # the reset alone never restarts the robot
    assert _n_launches(services) == n_launches
    tab.run_button.click()
    qtbot.waitUntil(lambda: not tab.worker.isRunning() and tab.snapshot.is_done, timeout=60000)
    assert tab.snapshot.status is RunStatus.FINISHED and tab.snapshot.n_phase_trials == 12
    session_id = tab.worker.session_info()[2]
    rows = services.store.load(session_id).trials
    assert not any("not started" in r.reason for r in rows)
    # One row per ball the robot launched, and one ball per row.
    assert len(rows) == _n_launches(services) == len(tab.worker.events_since(0))


def test_run_into_a_latched_stop_is_refused_before_any_session(qtbot, tab, services):
    services.connection.connect()
    services.connection.robot.emergency_stop()
    assert tab.start(LearnSettings(dims="delay", oracle="robot", n_trials=3), fast=False)
    qtbot.waitUntil(lambda: "Emergency stop latched" in tab.message.text(), timeout=10000)
    qtbot.waitUntil(lambda: not tab.worker.isRunning(), timeout=10000)
    assert _n_launches(services) == 0 and services.store.list() == []
    assert services.arbiter.owner is None


def test_a_run_left_open_is_offered_and_resumed_exactly(qtbot, tab, services):
    from robota_gui.experiments.learning_session import LearningSession

    settings = LearnSettings(dims="delay,speed", oracle="fitness", n_trials=40, seed=6)
    crashed = LearningSession.start(settings, services.store)
    steps = crashed.steps()
    for _ in range(15):
        next(steps)
    n_before = len(crashed.run.events)
    crashed.close()  # let go without closing: as after a crash
    whole = LearningSession.start(settings, None)
    list(whole.steps())
    tab.refresh_open_runs()
    assert tab.open_runs.findData(crashed.session_id) >= 0 and tab.resume_button.isEnabled()
    tab.open_runs.setCurrentIndex(tab.open_runs.findData(crashed.session_id))
    tab.resume_button.click()
    qtbot.waitUntil(lambda: _finished(tab), timeout=30000)
    assert tab.dims.currentData() == "delay,speed" and tab.seed.value() == 6
    assert tab.snapshot.n_phase_trials == 40
    assert [e.x for e in tab.events] == [e.x for e in whole.run.events]
    assert len(tab.events) > n_before
    loaded = services.store.load(crashed.session_id)
    assert not loaded.is_open and len(loaded.trials) == len(whole.run.events)
    assert tab.open_runs.findData(crashed.session_id) < 0


def test_2d_next_and_last_markers_sit_at_the_snapshots_points(qtbot, tab):
    settings = LearnSettings(dims="delay,speed", oracle="fitness", n_trials=40, seed=5)
    assert tab.start(settings, fast=True, pause_at_trial=8)
    qtbot.waitUntil(
        lambda: tab.snapshot is not None and tab.snapshot.status is RunStatus.PAUSED, timeout=20000
    )
    qtbot.waitUntil(lambda: _drawn(tab), timeout=10000)
    snap = tab.snapshot
    view = tab.view
    qtbot.waitUntil(lambda: view.next_marker.isVisible(), timeout=5000)
    assert (view.next_marker.pos().x(), view.next_marker.pos().y()) == pytest.approx(
        snap.next_point[:2]
    )
    assert view.last_marker.isVisible()
    assert (view.last_marker.pos().x(), view.last_marker.pos().y()) == pytest.approx(
        snap.last_point[:2]
    )
    # The image is blitted as it comes: rows in (y, x) order, no copy per frame.
    assert view.image.image.swapaxes(0, 1).flags.c_contiguous
    # While paused nothing is drawn, so the run's threads are never held back.
    qtbot.waitUntil(lambda: tab.gate.is_open, timeout=2000)


def test_frame_gate_holds_waiters_until_opened_and_never_for_good():
    import threading

    from robota_gui.gui.worker_threads import FrameGate

    gate = FrameGate()
    t0 = time.monotonic()
    gate.wait(5.0)  # open: no wait
    assert time.monotonic() - t0 < 0.5
    gate.close()
    t0 = time.monotonic()
    gate.wait(0.05)  # closed and never opened: the timeout ends the wait
    assert 0.04 <= time.monotonic() - t0 < 2.0
    done = threading.Event()
    waiter = threading.Thread(target=lambda: (gate.wait(10.0), done.set()))
    waiter.start()
    assert not done.wait(0.1)  # held while the frame is drawn
    gate.open()
    assert done.wait(5.0)
    waiter.join(5.0)


def test_trial_strip_draws_each_outcome_in_its_colour(qtbot):
    from robota_gui.gui.trial_strip import TrialStrip

    strip = TrialStrip("")
    qtbot.addWidget(strip)
    strip.resize(300, 64)
    strip.set_outcomes([True, False, None])
    strip.set_outcomes([True, False, None, True])  # grows: only the tail is coded
    image = strip.grab().toImage()
    size = strip._layout()[0]

    def colour_of_box(i: int) -> tuple[int, int, int]:
        c = image.pixelColor(int(4 + i * size + size / 2), int(2 + size / 2))
        return c.red(), c.green(), c.blue()

    assert colour_of_box(0) == (60, 190, 90)
    assert colour_of_box(1) == (215, 65, 55)
    assert colour_of_box(2) == (140, 140, 140)
    assert colour_of_box(3) == (60, 190, 90)
    base = strip.palette().base().color()
    gap = image.pixelColor(int(4 + size - 1), int(2 + size / 2))
    assert (gap.red(), gap.green(), gap.blue()) == (base.red(), base.green(), base.blue())
    strip.set_outcomes([False])  # a new run: coded afresh
    strip.grab()
    assert strip.outcomes == (False,)
    assert strip._codes.tolist() == [2]


def test_block_names_fit_under_their_brackets(qtbot):
    from PySide6.QtGui import QFontMetrics

    from robota_gui.gui.trial_strip import TrialStrip, _block_label

    strip = TrialStrip("")
    qtbot.addWidget(strip)
    metrics = QFontMetrics(strip.font())
    long_w = metrics.horizontalAdvance("learning (no success yet)")
    short_w = metrics.horizontalAdvance("learning")
    assert _block_label(metrics, 0, long_w + 10) == "learning (no success yet)"
    assert _block_label(metrics, 0, long_w - 1) == "learning"  # cut off before: now short
    assert _block_label(metrics, 0, short_w - 1) == ""
    assert _block_label(metrics, 2, 2000) == "to 20 successes"


def _openblas_threads() -> list[int]:
    from robota_gui.learning.blas import blas_thread_counts

    return blas_thread_counts()


def test_openblas_is_limited_when_the_tab_is_built_and_stays_so_after_a_run(qtbot, tab):
    # Changing the count while another thread is inside BLAS can deadlock the library, so
    # it is set once, before any thread starts, and a run's end must not restore it.
    counts = _openblas_threads()
    if not counts:
        pytest.skip("numpy is not using OpenBLAS here")
    assert counts and all(c == 1 for c in counts)
    settings = LearnSettings(dims="delay", oracle="fitness", n_trials=20, seed=2)
    assert tab.start(settings, fast=True)
    qtbot.waitUntil(lambda: _finished(tab), timeout=30000)
    assert all(c == 1 for c in _openblas_threads())


def _child_simulators() -> list[int]:
    """Pids of `robota-gui sim` processes this test process started."""
    me = os.getpid()
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                ppid = int(f.read().split(")")[-1].split()[1])
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                args = f.read().split(b"\0")
        except (OSError, ValueError, IndexError):
            continue
        if ppid == me and b"robota_gui" in args and b"sim" in args:
            found.append(int(entry))
    return found


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_a_fast_robot_run_plays_on_a_simulator_in_its_own_process(qtbot, tab):
    settings = LearnSettings(dims="delay", oracle="robot", n_trials=40, seed=4)
    assert tab.start(settings, fast=True, pause_at_trial=5)
    qtbot.waitUntil(
        lambda: tab.snapshot is not None and tab.snapshot.status is RunStatus.PAUSED, timeout=20000
    )
    assert len(_child_simulators()) == 1  # the firmware's work is off the window's GIL
    tab.stop_button.click()
    qtbot.waitUntil(lambda: not tab.worker.isRunning(), timeout=10000)
    qtbot.waitUntil(lambda: not _child_simulators(), timeout=10000)  # and it is stopped


def test_adapt_to_wear_run_shows_the_tracked_density(qtbot, tab):
    """With "adapt to wear" the learner's density moves with its wear tracker; the tab's
    replica must be told the same robot outcomes as such, or it would draw a stale density."""
    from robota_gui.experiments.learning_session import ADAPT_TO_WEAR_OPTIONS

    settings = LearnSettings(
        dims="delay",
        oracle="fitness-then-robot",
        n_trials=12,
        seed=4,
        options=dict(ADAPT_TO_WEAR_OPTIONS),
    )
    tab.adapt.setChecked(True)
    assert tab.start(settings, fast=True)
    qtbot.waitUntil(lambda: _finished(tab), timeout=60000)
    md = tab.worker.session.md
    assert tab.density.wait_idle()
    n_robot = sum(1 for e in tab.events if e.shows_wear and e.success is not None)
    assert n_robot == 12
    assert md._tracker is not None and md._tracker.n_told == n_robot
    assert tab.density.md._tracker.n_told == n_robot
    reference = DensityGrid(md, *md.bounds.tolist(), shape=GRID_CELLS_1D)
    finite = np.isfinite(reference.values)
    np.testing.assert_allclose(tab.frame.values[finite], reference.values[finite], atol=1e-9)
    # The peak is where the worn robot's window went, later than the fresh success region.
    peak = reference.x_centres[np.argmax(reference.values)]
    assert peak > md.fitness.mean[0] + 200.0
    xs, _ = tab.view.hole_centres.getData()
    np.testing.assert_allclose(np.sort(xs), np.sort([h.centre[0] for h in md.holes]))
    # The metrics say how far the tracker thinks the window moved.
    moved = md.wear_moved
    assert moved is not None and moved > 200.0
    assert tab.metric_labels["wear"].text() == f"{moved:+.0f} ms"
    # The robot trials after the first were the wear planner's, and the panel says so.
    assert md.planner is not None and md.planner.n_told == n_robot
    assert "wear planner" in tab.metric_labels["acceptance"].text()


def test_the_hole_map_switch_shows_the_learners_holes_alone(qtbot, tab):
    settings = LearnSettings(dims="delay,speed", oracle="fitness", n_trials=30, seed=2)
    assert tab.start(settings, fast=True)
    qtbot.waitUntil(lambda: _finished(tab), timeout=60000)
    md = tab.worker.session.md
    reference = DensityGrid(md, *md.bounds.tolist(), shape=GRID_CELLS_2D)
    factor = np.exp(reference.hole_log_factor)
    tab.hole_map.setChecked(True)
    qtbot.waitUntil(
        lambda: tab.view.shown_values is not None and tab.view.shown_values.shape == factor.shape
        and np.allclose(tab.view.shown_values, factor, atol=1e-9), timeout=5000
    )  # fmt: skip
    assert factor.min() < 0.5  # the failures carved something out
    assert "holes alone" in tab.view.colour_bar.axis.labelText
    tab.hole_map.setChecked(False)
    qtbot.waitUntil(lambda: not np.allclose(tab.view.shown_values, factor), timeout=5000)


def test_the_wear_model_chosen_in_the_tab_runs_the_fast_simulator(qtbot, tab):
    """The "Simulator wears" choice names the fast mode's robot; it is locked during a run,
    and every wear model is offered by its name."""
    from robota_gui.robot.wear_models import WearModel

    offered = {tab.wear_model.itemData(i) for i in range(tab.wear_model.count())}
    assert offered == {m.value for m in WearModel}
    assert tab.wear_model.currentData() == "slower-launches"  # the simulator's default
    tab.wear_model.setCurrentIndex(tab.wear_model.findData("sudden-break"))
    settings = LearnSettings(dims="delay", oracle="robot", n_trials=8, seed=4)
    assert tab.start(settings, fast=True)
    assert tab.worker.request.sim_wear_model == "sudden-break"
    assert not tab.wear_model.isEnabled()
    qtbot.waitUntil(lambda: _finished(tab), timeout=60000)
    assert tab.wear_model.isEnabled()


def test_a_watchdog_pause_says_what_happened_and_what_to_do():
    from robota_gui.gui.learn_worker import fault_advice

    words = fault_advice("trial aborted: watchdog")
    assert "sent it nothing" in words and "too busy" in words
    assert "Close other heavy programs" in words and "press Continue" in words
    assert "Reset STOP" in fault_advice("trial aborted: estop")
    assert "cable" in fault_advice("trial aborted: link lost")


def test_a_session_saved_with_an_older_adapt_preset_reloads_as_adaptive():
    from robota_gui.experiments.learning_session import ADAPT_TO_WEAR_OPTIONS
    from robota_gui.gui.learn_tab import is_adapt_preset

    # The preset as saved before each later key was added to it.
    no_plan = {k: v for k, v in ADAPT_TO_WEAR_OPTIONS.items() if k != "track_plan"}
    before = {k: v for k, v in no_plan.items() if k != "track_every_axis"}
    older = {k: v for k, v in before.items() if k != "fitness_prior_cov_scale"}
    assert is_adapt_preset(ADAPT_TO_WEAR_OPTIONS) and is_adapt_preset(no_plan)
    assert is_adapt_preset(before) and is_adapt_preset(older)
    assert not is_adapt_preset({}) and not is_adapt_preset({**older, "track_wear": 0.5})


def test_before_a_run_the_plot_shows_the_chosen_space(qtbot, tab):
    def ranges():
        (x_lo, x_hi), (y_lo, y_hi) = tab.view.plot.vb.viewRange()
        return x_lo, x_hi, y_lo, y_hi, tab.view.plot.getAxis("bottom").labelText

    x_lo, x_hi, _, _, label = ranges()
    assert x_lo <= 0.0 and x_hi >= 2000.0 and "ΔT" in label  # 1-D: the delay in ms
    assert not tab.view.next_line.isVisible()  # no sample yet: no line at ΔT = 0
    tab.dims.setCurrentIndex(tab.dims.findData("delay,speed"))
    x_lo, x_hi, y_lo, y_hi, _ = ranges()
    assert x_hi >= 2000.0 and y_lo <= 0.0 and 1.0 <= y_hi < 1.5  # the launch speed, 0..1
    assert "launch speed" in tab.view.plot.getAxis("left").labelText


def test_pressing_run_lays_the_plot_out_once(qtbot, tab):
    # Each layout costs the GUI thread about 30 ms; the press of "run" made three (a preview
    # for the new fields, one for the reset, then the run's), the longest stall of a run.
    assert tab.dims.currentData() == "delay"  # the tab opens on 1-D: the run changes it
    laid_out = tab.view._generation
    settings = LearnSettings(dims="delay,speed", oracle="fitness", n_trials=5, seed=1)
    assert tab.start(settings, fast=True)
    qtbot.waitUntil(lambda: _finished(tab) and tab.space is not None, timeout=30000)
    assert tab.view._generation == laid_out + 1
    assert tab.view.plot.getAxis("left").labelText == "launch speed v"  # laid out for 2-D
    tab.reset()  # with no run: the preview of the fields' space, as before
    assert tab.view._generation == laid_out + 2


def test_a_run_closed_with_the_window_is_offered_for_resume(qtbot, tab, services):
    # The window's close stopped the run, which ended its session as stopped: the next start
    # said "no learning run left open", though `learn --resume ID` resumed it (issue 25).
    settings = LearnSettings(dims="delay", oracle="fitness", n_trials=100_000, seed=4)
    assert tab.start(settings, fast=True)
    qtbot.waitUntil(lambda: len(tab.events) >= 10, timeout=30000)
    session_id = tab.session_id
    assert session_id
    (words,) = tab.running_work()  # what the close confirmation says
    assert session_id in words and "offered for resume" in words
    tab.shutdown()  # what the window does on close
    assert not tab.worker.isRunning()
    assert session_id in [s.session_id for s in services.store.unclosed()]
    again = LearnTab(services)  # the window opened again
    qtbot.addWidget(again)
    again.refresh_open_runs()
    assert again.open_runs.findData(session_id) >= 0
    assert again.start(resume_id=session_id, fast=True)
    qtbot.waitUntil(lambda: len(again.events) > len(tab.events), timeout=30000)
    again.worker.control.stop()
    qtbot.waitUntil(lambda: not again.worker.isRunning(), timeout=30000)
    again.shutdown()


def test_a_fast_run_records_its_simulator_and_runs_as_learn_does(qtbot, tab, services, tmp_path):
    # The session recorded the window's robot settings (no wear model, a wear of 0), not
    # the private simulator it ran on (issue 25 item 4).
    import subprocess
    import sys

    from robota_gui.storage import SessionStore

    tab.fast.setChecked(False)  # the window's own robot: the private one's model is not used
    assert not tab.wear_model.isEnabled()
    tab.fast.setChecked(True)
    assert tab.wear_model.isEnabled()
    settings = LearnSettings(dims="delay", oracle="fitness-then-robot", n_trials=6, seed=0)
    assert tab.start(settings, fast=True)
    qtbot.waitUntil(lambda: _finished(tab), timeout=60000)
    window = services.store.load(tab.session_id)
    robot = window.meta.config["robot"]
    assert robot["port"] == "sim" and robot["sim_seed"] == 0 and robot["sim_realtime"] is False
    assert robot["sim_wear_model"] == tab.wear_model.currentData() == "slower-launches"
    assert "sim_wear_per_launch" in robot
    # `learn` with the same settings records the same simulator and gets the same outcomes.
    root = tmp_path / "learn"
    subprocess.run(
        [sys.executable, "-m", "robota_gui", "--sessions", str(root), "learn", "--dims",
         "delay", "--oracle", "fitness-then-robot", "--trials", "6", "--seed", "0", "--fast",
         "--quiet"],
        check=True, capture_output=True, timeout=120,
    )  # fmt: skip
    store = SessionStore(root)
    (summary,) = store.list()
    cli = store.load(summary.session_id)
    keys = ("port", "sim_seed", "sim_wear_per_launch", "sim_realtime")
    assert {k: cli.meta.config["robot"][k] for k in keys} == {k: robot[k] for k in keys}
    # `learn` records no model for its default one, the window names it.
    assert (cli.meta.config["robot"]["sim_wear_model"] or "slower-launches") == robot[
        "sim_wear_model"
    ]

    def outcomes(loaded) -> list[tuple[float, str]]:
        return [(round(t.delay_ms, 6), t.outcome) for t in loaded.trials]

    assert outcomes(window) == outcomes(cli)
