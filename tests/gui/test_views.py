"""The small drawing widgets render every state (a paint error in Qt is a crash, not a test
failure, so each state is painted for real)."""

from PySide6.QtGui import QColor

from robota_gui.gui.robot_view import RobotView
from robota_gui.gui.speed_bar import SpeedBar, speed_colour
from robota_gui.robot import RobotState


def test_speed_colour_runs_blue_to_red():
    assert speed_colour(0.0).blue() > 200 and speed_colour(0.0).red() < 60
    assert speed_colour(1.0).red() > 200 and speed_colour(1.0).blue() < 60


def test_speed_bar_marker_follows_speed(qtbot):
    bar = SpeedBar()
    qtbot.addWidget(bar)
    bar.resize(60, 244)
    bar.set_speed(1.7)
    assert bar.speed == 1.0
    bar.set_speed(0.5)
    image = bar.grab().toImage()
    # The bar spans y = 22..222; the marker is a black line at its middle.
    assert QColor(image.pixel(20, 122)).lightness() < 40
    assert QColor(image.pixel(20, 60)).lightness() > 60


def test_robot_view_draws_states(qtbot):
    view = RobotView()
    qtbot.addWidget(view)
    view.resize(480, 300)
    blank = view.grab().toImage()
    flying = RobotState(10.0, 0.0, 0.0, 21.27, "launching", "striking", False, True, 0.5, 0.1)
    view.set_state(flying)
    assert view.state is flying
    image = view.grab().toImage()
    assert image != blank
    # The striking arm is drawn blue while striking.
    blues = sum(
        1
        for x in range(0, 480, 2)
        for y in range(0, 300, 2)
        if QColor(image.pixel(x, y)).name() == "#1565c0"
    )
    assert blues > 20
    view.set_state(RobotState(20.0, 0.0, -105.0, 0.0, "idle", "idle", True))
    assert view.grab().toImage() != image


def test_a_narrow_robot_view_wraps_its_caption_and_keeps_the_e_stop_in_sight(qtbot):
    view = RobotView()
    qtbot.addWidget(view)
    stopped = RobotState(20.0, 0.0, -105.0, 0.0, "idle", "stopped", True)
    view.set_state(stopped)
    view.resize(900, 300)
    view.grab()
    assert len(view.caption_lines) == 1 and view.caption_lines[0].endswith("E-STOP")
    view.resize(330, 300)
    view.grab()
    metrics = view.fontMetrics()
    assert len(view.caption_lines) > 1
    assert all(metrics.horizontalAdvance(line) <= 330 - 12 for line in view.caption_lines)
    assert "E-STOP" in view.caption_lines[-1] and "strike arm: stopped" in "".join(
        view.caption_lines
    )


def test_robota_is_drawn_below_the_caption_however_the_view_is_shaped(qtbot):
    view = RobotView()
    qtbot.addWidget(view)
    for size in ((620, 255), (330, 400), (1200, 200)):
        view.resize(*size)
        head_top = view._to_px(0.5, 0.74).y()  # the top of Robota's head
        ground = view._to_px(0.0, -0.05).y()
        assert head_top >= 20 and ground <= size[1] + 0.5, size


def test_robot_view_draws_the_aim_as_a_ghost_arm(qtbot):
    view = RobotView()
    qtbot.addWidget(view)
    view.resize(480, 300)
    view.set_state(RobotState(20.0, 0.0, -105.0, 0.0, "idle", "idle", False))
    plain = view.grab().toImage()
    view.set_aim((0.0, 21.27))
    assert view.aim == (0.0, 21.3)
    image = view.grab().toImage()
    purple = sum(
        1
        for x in range(0, 480, 2)
        for y in range(0, 300, 2)
        if QColor(image.pixel(x, y)).name() == "#7e57c2"
    )
    assert purple > 10
    view.set_aim(None)
    assert view.grab().toImage() == plain


def test_trial_table_colours_outcomes_and_marks_late_strikes(qtbot):
    from robota_gui.gui.trial_table import TrialTable
    from robota_gui.storage import TrialRecord

    def record(index, outcome, extra, reason=""):
        return TrialRecord(
            index, f"uid{index}", "2026-12-13T05:00:00.000Z", "2026-12-13T05:00:01.000Z",
            0.9, 300.0 + index, 0.0, 21.27, outcome, "sensor", None, reason, "", extra,
            False, "",
        )  # fmt: skip

    table = TrialTable()
    qtbot.addWidget(table)
    table.set_trials(
        [
            record(1, "hit", {}),
            record(2, "miss", {"is_late_strike": True}),
            record(3, "aborted", {}, reason="link lost"),
        ]
    )
    notes = [table.cell_text(row, 7) for row in range(3)]
    assert notes == ["", "late strike: after the ball passed", "link lost"]
    assert table.cell_background(0, 5) != table.cell_background(1, 5)


def test_thin_keeps_small_sets_and_spreads_big_ones_evenly():
    import numpy as np

    from robota_gui.gui.figures import thin

    mask = np.zeros(1000, dtype=bool)
    mask[::3] = True
    assert np.array_equal(thin(mask, limit=500), np.flatnonzero(mask))  # 334 fit: all kept
    kept = thin(mask, limit=100)
    assert kept.size == 100 and mask[kept].all()
    assert kept[0] == 0 and kept[-1] == 999  # from the first to the last
    gaps = np.diff(kept)
    assert gaps.min() >= 9 and gaps.max() <= 12  # even: no clump, no hole


def test_trial_table_appends_and_updates_rows_without_resetting(qtbot):
    from robota_gui.gui.trial_table import TrialTable
    from robota_gui.storage import TrialRecord

    def record(index, outcome="miss", discarded=False):
        return TrialRecord(
            index, f"uid{index}", "2026-12-13T05:00:00.000Z", "2026-12-13T05:00:01.000Z",
            0.9, 300.0 + index, 0.0, 21.27, outcome, "sensor", None, "", "", {},
            discarded, "sneezed" if discarded else "",
        )  # fmt: skip

    table = TrialTable()
    qtbot.addWidget(table)
    model = table.model()
    seen: list[str] = []
    model.modelReset.connect(lambda: seen.append("reset"))
    model.rowsInserted.connect(lambda _p, first, last: seen.append(f"insert {first}-{last}"))
    model.dataChanged.connect(lambda a, b, *_: seen.append(f"changed {a.row()}-{b.row()}"))
    trials = [record(i) for i in range(1, 4)]
    table.set_trials(trials)
    table.set_trials([*trials, record(4, "hit")])  # a session's next trial
    assert table.rowCount() == 4 and table.cell_text(3, 5) == "hit"
    table.set_trials([trials[0], record(2, discarded=True), trials[2], record(4, "hit")])
    # Bracketed outcome (a column sized for "(aborted)"), the reason in the note.
    assert table.cell_text(1, 5) == "(miss)" and table.cell_text(1, 7) == "discarded: sneezed"
    table.set_trials([record(9)])  # another session
    assert table.rowCount() == 1 and table.cell_text(0, 0) == "9"
    assert seen == ["insert 0-2", "insert 3-3", "changed 1-1", "reset"]
