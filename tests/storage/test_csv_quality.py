"""CSV an analyst can trust: no value where none exists, numbers at the robot's resolution,
formula-like text neutralised (or written raw on request), a warning for a session still
open, and `read_csv` reading anything `export_csv` writes (fields over 128 KB too)."""

from __future__ import annotations

import csv
import math

import pytest

from robota_gui.storage import export_csv, read_csv
from robota_gui.storage.csv_export import guard_formula, unguard_formula

#: Text a spreadsheet would run: every first character that starts a formula, and a few that
#: look guarded already.
FORMULA_LIKE = ("=1+1", "+SUM(A1:A9)", "-2+3", "@cmd", "=HYPERLINK(\"x\")", "\t=1", "\r=1",
                "'=1", "''+1", "-", "=", "@", "+", "=cmd|' /C calc'!A0")  # fmt: skip


def _plain_rows(path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_an_aborted_trial_that_never_struck_has_an_empty_delay(store, make_meta, add_trial,
                                                               tmp_path):  # fmt: skip
    writer = store.create(make_meta("a"))
    add_trial(writer, 0, delay_ms=452.37399999999616)
    add_trial(writer, 1, outcome="aborted", outcome_source="none", delay_ms=math.nan,
              reason="input lost", fitness=None)  # fmt: skip
    add_trial(writer, 2, outcome="aborted", outcome_source="none", delay_ms=310.5,
              reason="link lost mid-swing", fitness=None)  # fmt: skip
    writer.close()
    out = tmp_path / "x.csv"
    assert export_csv(store, None, out).ok
    plain = _plain_rows(out)
    assert [r["delay_ms"] for r in plain] == ["452.374", "", "310.500"]
    assert [r["delay_ms"] for r in read_csv(out)] == [452.374, None, 310.5]


def test_numbers_are_written_at_the_robots_resolution(store, make_meta, add_trial, tmp_path):
    writer = store.create(make_meta("a"))
    add_trial(writer, 0, speed=0.1 + 0.2, theta1_deg=-10.004999, theta2_deg=-1e-9,
              fitness=1 / 3)  # fmt: skip
    writer.close()
    out = tmp_path / "x.csv"
    assert export_csv(store, None, out).ok
    (row,) = _plain_rows(out)
    assert (row["speed"], row["theta1_deg"], row["theta2_deg"]) == ("0.300", "-10.00", "0.00")
    assert row["fitness"] == "0.333333"


@pytest.mark.parametrize("text", FORMULA_LIKE)
def test_formula_like_text_is_neutralised_and_read_back_as_written(
    store, make_meta, add_trial, tmp_path, text
):
    # A name holds no control character (a tab or CR is refused there); a reason may.
    operator = text if text.isprintable() else "@" + text.strip()
    writer = store.create(make_meta("a", operator=operator, notes=text))
    add_trial(writer, 0, outcome="aborted", outcome_source="none", reason=text, fitness=None)
    writer.discard(1, text)
    writer.close()
    out = tmp_path / "x.csv"
    assert export_csv(store, None, out).ok
    (plain,) = _plain_rows(out)
    assert plain["operator"] == "'" + operator  # a spreadsheet shows it as text
    for column in ("reason", "discard_reason"):
        assert plain[column] == "'" + text
    (row,) = read_csv(out)
    assert (row["operator"], row["reason"], row["discard_reason"]) == (operator, text, text)
    raw = tmp_path / "raw.csv"
    assert export_csv(store, None, raw, is_text_raw=True).ok
    (plain_raw,) = _plain_rows(raw)
    assert plain_raw["reason"] == text  # asked for: written as it is


@pytest.mark.parametrize("text", ["S07", "it's fine", "'quoted'", "a=b", "", "'", "''"])
def test_ordinary_text_is_left_alone(text):
    assert guard_formula(text) == text
    assert unguard_formula(guard_formula(text)) == text


def test_an_unclosed_session_is_exported_with_a_warning(store, make_meta, add_trial, tmp_path):
    writer = store.create(make_meta("open-one"))
    add_trial(writer, 0)
    writer.release()  # left open, as after a crash or a quit to resume later
    closed = store.create(make_meta("closed-one"))
    add_trial(closed, 0)
    closed.close()
    report = export_csv(store, None, tmp_path / "x.csv")
    assert report.ok
    (warning,) = report.warnings
    assert warning.startswith("open-one:") and "not closed" in warning


def test_a_field_over_128_kb_reads_back(store, make_meta, add_trial, tmp_path):
    long_reason = "jammed, " * 250  # the longest a reason may be, commas and all
    writer = store.create(make_meta("a"))
    add_trial(writer, 0, outcome="aborted", outcome_source="none", reason=long_reason,
              fitness=None, extra={"log": "x" * 200_000})  # fmt: skip
    writer.close()
    out = tmp_path / "x.csv"
    assert export_csv(store, None, out).ok
    limit = csv.field_size_limit()
    (row,) = read_csv(out)
    assert row["reason"] == long_reason and row["extra"] == {"log": "x" * 200_000}
    assert csv.field_size_limit() == limit  # the process-wide limit is put back
