"""The trial table sizes its columns for any value they can hold, from the first row on (Qt's
resize-to-contents measured only when the model reset, so the first trials showed "…")."""

from __future__ import annotations

from PySide6.QtWidgets import QApplication

from robota_gui.gui.trial_table import COLUMNS, TrialTable
from robota_gui.storage import TrialRecord


def _trial(index: int, outcome: str = "hit", **changes) -> TrialRecord:
    values = dict(trial_index=index, trial_uid=f"u{index}", started_at="a", ended_at="b",
                  speed=0.912345, delay_ms=1312.44, theta1_deg=-112.345, theta2_deg=-21.27,
                  outcome=outcome, outcome_source="operator")  # fmt: skip
    values.update(changes)
    return TrialRecord(**values)


def _assert_nothing_cut(table: TrialTable) -> None:
    metrics = table.fontMetrics()
    for row in range(table.rowCount()):
        for col in range(len(COLUMNS) - 1):  # the last one stretches (its note wraps)
            text = table.cell_text(row, col)
            assert metrics.horizontalAdvance(text) + 6 <= table.columnWidth(col), (row, text)
    header = table.horizontalHeader()
    for col, name in enumerate(COLUMNS[:-1]):
        assert header.fontMetrics().horizontalAdvance(name) + 6 <= table.columnWidth(col)


def test_no_cell_is_cut_short_from_the_first_row_on(qtbot):
    table = TrialTable()
    qtbot.addWidget(table)
    table.resize(700, 300)
    table.show()
    qtbot.waitExposed(table)
    _assert_nothing_cut(table)
    trials = []
    for i in range(1, 31):  # rows arrive one by one, as in a session
        outcome = ("hit", "miss", "aborted")[i % 3]
        trials.append(_trial(i, outcome, delay_ms=0.0 if outcome == "aborted" else 1312.44))
        table.set_trials(trials)
        QApplication.processEvents()  # the window's timer returns to the event loop each time
        _assert_nothing_cut(table)
    trials[0] = trials[0]._replace(discarded=True, discard_reason="volunteer distracted")
    table.set_trials(trials)
    QApplication.processEvents()
    _assert_nothing_cut(table)
    assert table.cell_text(0, COLUMNS.index("note")) == "discarded: volunteer distracted"


def test_a_value_that_does_not_exist_shows_a_dash_and_no_point(qtbot, tmp_path):
    from robota_gui.gui.trial_table import SessionScatter

    nan = float("nan")
    trials = (
        _trial(1, "hit", delay_ms=301.25, theta1_deg=0.01, theta2_deg=21.27),
        # The ball passed before any strike: a miss with no ΔT and no angles.
        _trial(2, "miss", delay_ms=nan, theta1_deg=nan, theta2_deg=nan),
        # STOP before the strike, and a launch never reported: no strike, no speed either.
        _trial(3, "aborted", delay_ms=nan, theta1_deg=nan, theta2_deg=nan, reason="STOP"),
        _trial(
            4,
            "aborted",
            speed=nan,
            delay_ms=nan,
            theta1_deg=nan,
            theta2_deg=nan,
            reason="link lost",
        ),
        # A swing the watchdog stopped: its strike happened, its values stand.
        _trial(5, "aborted", delay_ms=0.0, theta1_deg=-3.5, theta2_deg=4.0, reason="watchdog"),
    )
    table = TrialTable()
    qtbot.addWidget(table)
    table.resize(700, 260)
    table.set_trials(trials)
    table.show()
    qtbot.waitExposed(table)
    cells = [[table.cell_text(r, c) for c in range(1, 5)] for r in range(len(trials))]
    assert cells == [
        ["0.912", "301.2", "0.01", "21.27"],
        ["0.912", "–", "–", "–"],
        ["0.912", "–", "–", "–"],
        ["–", "–", "–", "–"],
        ["0.912", "0.0", "-3.50", "4.00"],
    ]
    assert not any("nan" in text.lower() for row in cells for text in row)
    _assert_nothing_cut(table)
    table.grab().save(str(tmp_path / "trial_table_no_value.png"))
    scatter = SessionScatter()
    qtbot.addWidget(scatter)
    scatter.set_trials(trials)
    assert (scatter.n_hits, scatter.n_misses) == (1, 0)  # the miss without a ΔT: no point
    assert scatter.getPlotItem().viewRange()[1][1] < 1100.0  # NaN did not blow the range up
