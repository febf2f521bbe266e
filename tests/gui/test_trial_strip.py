"""The trial strip's blocks (paper Fig 7) stay under their own boxes when the strip wraps into
rows: each block is underlined in every row it covers, just under that row (issue 25, item 7:
the labels drifted under the last row's boxes)."""

from __future__ import annotations

from PySide6.QtGui import QColor

from robota_gui.gui.trial_strip import _BLOCK_COLOURS, TrialStrip


def _outcomes() -> list[bool | None]:
    # 9 failures (learning), 10 successes mixed with failures (to 10), then more.
    run: list[bool | None] = [False] * 9
    run += [True, False] * 10 + [True] * 30
    run[3] = None  # an aborted trial is not told: it is in no block
    return run


def test_a_wrapped_strip_marks_each_block_under_its_own_boxes(qtbot):
    strip = TrialStrip("All trials")
    qtbot.addWidget(strip)
    strip.resize(420, 120)
    strip.set_outcomes(_outcomes())
    strip.show()
    size, per_row, _, pitch = strip._layout()
    segments = strip.block_segments()
    rows = {r for _, r, *_ in segments}
    assert len(rows) >= 2  # it wraps
    top = 16.0
    outcomes = strip.outcomes
    told = [i for i, o in enumerate(outcomes) if o is not None]
    for k, r, x0, x1, y in segments:
        # Just under row r, above row r + 1.
        assert top + r * pitch + size <= y < top + (r + 1) * pitch, (k, r, y)
        c0, c1 = round((x0 - 4) / size), round((x1 + 1 - 4) / size) - 1
        indices = range(r * per_row + c0, r * per_row + c1 + 1)
        assert indices[0] in told and indices[-1] in told
    # The "to 10" block begins in the first row: it is underlined there, in its colour.
    first_orange = next(seg for seg in segments if seg[0] == 1)
    assert first_orange[1] == 0
    image = strip.grab().toImage()
    _, _, x0, x1, y = first_orange
    colour = QColor(image.pixel(int((x0 + x1) / 2), int(y + 1)))
    want = _BLOCK_COLOURS[1]
    assert abs(colour.red() - want.red()) < 30 and abs(colour.green() - want.green()) < 30


def test_one_row_keeps_its_brackets_with_names(qtbot):
    strip = TrialStrip("All trials")
    qtbot.addWidget(strip)
    strip.resize(700, 72)
    strip.set_outcomes([False] * 5 + [True] * 12)
    strip.show()
    segments = strip.block_segments()
    assert {r for _, r, *_ in segments} == {0}
    assert [k for k, *_ in segments] == [0, 1, 2]
