"""A value that does not exist (no strike: ΔT and angles; no launch: speed) is null on disk, NaN
in memory, an empty CSV cell and "–" in `sessions show`; never 0.0, never a commanded value.
Schema 2 logs, which wrote 0.0 there, still load and are read by their own rules."""

from __future__ import annotations

import json
import math

import pytest

from robota_gui.cli import main
from robota_gui.storage import SCHEMA_VERSION, SessionMeta, StorageError, export_csv, read_csv
from robota_gui.storage.records import LOG_TRIAL_COLUMNS, NO_VALUE, format_value, has_value
from robota_gui.storage.session_store import LOG_FILE
from robota_gui.storage.trial_log import encode_log_line, parse_log

WHEN = "2026-12-13T05:00:00.000Z"


def _log_rows(store, session_id: str) -> list[list]:
    """The trial rows as the JSON on disk says them (nulls stay None), checks stripped."""
    lines = (store.folder(session_id) / LOG_FILE).read_bytes().splitlines()
    return [json.loads(line)[:-1] for line in lines if line.startswith(b"[")]


def _no_strike(add_trial, writer, outcome: str = "aborted", **over):
    values = dict(
        outcome=outcome,
        outcome_source="none" if outcome == "aborted" else "sensor",
        delay_ms=math.nan,
        theta1_deg=math.nan,
        theta2_deg=None,  # None is "no value" too
        reason="no strike in time" if outcome == "aborted" else "",
        fitness=None,
    )
    values.update(over)
    return add_trial(writer, **values)


def test_no_value_is_null_on_disk_nan_in_memory_and_equal_on_reload(store, make_meta, add_trial):
    writer = store.create(make_meta("s1"))
    add_trial(writer, 0)
    written = _no_strike(add_trial, writer)
    _no_strike(add_trial, writer, speed=None, reason="link lost before the launch report")
    miss = _no_strike(add_trial, writer, outcome="miss", speed=0.9)
    writer.close()
    rows = _log_rows(store, "s1")
    speed, delay, t1, t2 = (LOG_TRIAL_COLUMNS.index(c) for c in
                            ("speed", "delay_ms", "theta1_deg", "theta2_deg"))  # fmt: skip
    assert [r[delay] for r in rows] == [250.0, None, None, None]
    assert [(r[t1], r[t2]) for r in rows[1:]] == [(None, None)] * 3
    assert [r[speed] for r in rows] == [0.5, 0.5, None, 0.9]
    assert b"NaN" not in (store.folder("s1") / LOG_FILE).read_bytes()
    loaded = store.load("s1")
    assert loaded.problems == ()
    first, aborted, unlaunched, loaded_miss = loaded.trials
    assert has_value(first.delay_ms) and first.delay_ms == 250.0
    assert math.isnan(aborted.delay_ms) and math.isnan(aborted.theta2_deg)
    assert math.isnan(unlaunched.speed)
    assert loaded_miss.speed == 0.9 and math.isnan(loaded_miss.delay_ms)
    # The writer's records and every load hold the same NO_VALUE object, so they compare equal
    # (the window's table relies on that to add rows instead of rebuilding).
    assert written.delay_ms is NO_VALUE and aborted.theta1_deg is NO_VALUE
    assert loaded.trials == store.load("s1").trials
    assert miss == loaded_miss._replace(trial_uid=miss.trial_uid)


@pytest.mark.parametrize(
    ("over", "message"),
    [
        (dict(speed=math.nan, outcome="miss", outcome_source="sensor"), "a miss needs its speed"),
        (dict(speed=None, outcome="hit", outcome_source="sensor"), "a hit needs its speed"),
        (dict(delay_ms=math.inf), "delay_ms must be a finite number or no value"),
        (dict(theta1_deg="-"), "theta1_deg must be a finite number or no value"),
        (dict(theta2_deg=False), "theta2_deg must be a finite number or no value"),
        (dict(speed=-math.inf), "speed must be a finite number or no value"),
    ],
)
def test_refused_values_write_nothing(store, make_meta, add_trial, over, message):
    writer = store.create(make_meta("s1"))
    size = (store.folder("s1") / LOG_FILE).stat().st_size
    values = dict(outcome="aborted", outcome_source="none", reason="x", fitness=None)
    values.update(over)
    with pytest.raises(StorageError, match=message):
        add_trial(writer, **values)
    assert (store.folder("s1") / LOG_FILE).stat().st_size == size
    writer.close()


def test_a_hand_written_null_where_a_hit_needs_its_speed_is_a_problem(store, make_meta):
    store.create(make_meta("s1")).close()
    row = [1, "u1", WHEN, WHEN, None, 300.0, 1.0, 2.0, "hit", "sensor", None, "", "", {}]
    with open(store.folder("s1") / LOG_FILE, "ab") as fh:
        fh.write(encode_log_line(row))
    session = store.load("s1")
    assert session.trials == ()
    assert any("a hit needs its speed" in p for p in session.problems)
    with pytest.raises(ValueError):  # the log never holds NaN: JSON has none
        encode_log_line([1, math.nan])
    _, problems, _, _ = parse_log(b'{"type":"header","schema_version":1}\n[1,NaN]\n')
    assert any("NaN" in p for p in problems)


def test_csv_cells_are_empty_and_sessions_show_says_dash(
    store, make_meta, add_trial, tmp_path, capsys
):
    writer = store.create(make_meta("s1"))
    add_trial(writer, 0)
    _no_strike(add_trial, writer, speed=None, reason="lost")
    _no_strike(add_trial, writer, outcome="miss", speed=0.9, theta1_deg=-20.0)
    writer.close()
    out = tmp_path / "x.csv"
    assert export_csv(store, None, out).ok
    text = out.read_text(encoding="utf-8")
    assert ",,,,aborted," in text and ",0.900,,-20.00,,miss," in text
    assert "nan" not in text.lower()
    rows = read_csv(out)
    assert [(r["speed"], r["delay_ms"], r["theta1_deg"], r["theta2_deg"]) for r in rows] == [
        (0.5, 250.0, -10.0, 21.27),
        (None, None, None, None),
        (0.9, None, -20.0, None),
    ]
    assert {r["schema_version"] for r in rows} == {3}
    assert main(["--sessions", str(store.root), "sessions", "show", "s1", "--trials"]) == 0
    lines = capsys.readouterr().out.splitlines()
    table = lines[lines.index(next(x for x in lines if "DELAY_MS" in x)) + 1 :]
    assert "nan" not in "\n".join(table).lower()
    assert table[1].split()[2:6] == ["–", "–", "–", "–"]
    assert table[2].split()[2:6] == ["0.90", "–", "-20.0", "–"]
    assert (format_value(NO_VALUE, ".1f"), format_value(0.0, ".1f")) == ("–", "0.0")


def _legacy_log(store, session_id: str, rows: list[list], *, version: int = 2) -> None:
    """A session as a schema `version` program wrote it: 0.0 where a value did not exist."""
    folder = store.folder(session_id)
    meta = json.loads((folder / "session.json").read_text())
    meta["schema_version"] = version
    (folder / "session.json").write_text(json.dumps(meta))
    header = {"type": "header", "schema_version": version,
              "trial_columns": list(LOG_TRIAL_COLUMNS)}  # fmt: skip
    checked = version >= 2
    if checked:
        header["line_check"] = "crc32"
    lines = [encode_log_line(header, checked=checked)]
    lines += [encode_log_line(row, checked=checked) for row in rows]
    (folder / LOG_FILE).write_bytes(b"".join(lines))


_HUMAN_NO_STRIKE = {"is_struck": False, "t_strike_ms": None, "abort_cause": "stop_pressed"}
_HUMAN_STRUCK = {"is_struck": True, "t_strike_ms": 1312.0, "abort_cause": "robot_watchdog"}


@pytest.mark.parametrize("version", [1, 2])
def test_old_logs_load_and_their_zeros_read_as_no_value(
    store, make_meta, add_trial, tmp_path, version
):
    store.create(make_meta("old")).release()
    _legacy_log(
        store,
        "old",
        [
            [1, "u1", WHEN, WHEN, 0.9, 300.0, -1.0, 21.0, "hit", "sensor", None, "", "", {}],
            # A human trial without a strike: 0.0 ΔT and the robot's pose at the launch.
            [2, "u2", WHEN, WHEN, 0.8, 0.0, 0.0, 0.0, "aborted", "operator", None, "STOP", "",
             _HUMAN_NO_STRIKE],
            # A human trial stopped mid-swing: its ΔT and angles are the robot's report.
            [3, "u3", WHEN, WHEN, 0.8, 310.0, -5.0, 20.0, "aborted", "none", None, "watchdog",
             "", _HUMAN_STRUCK],
            # A learning trial whose ΔT was commanded (no t_strike_ms): kept as written.
            [4, "u4", WHEN, WHEN, 0.7, 420.0, 0.0, 21.27, "aborted", "none", None, "estop",
             "", {"commanded_delay_ms": 420.0}],
            # A miss at 0.0 angles is a real pose: not an aborted row, kept.
            [5, "u5", WHEN, WHEN, 0.7, 0.0, 0.0, 0.0, "miss", "sensor", None, "", "", {}],
        ],
        version=version,
    )  # fmt: skip
    session = store.load("old")
    assert session.problems == ()
    hit, no_strike, struck, learning, miss = session.trials
    assert (hit.delay_ms, hit.theta1_deg) == (300.0, -1.0)
    assert all(math.isnan(v) for v in no_strike[5:8]) and no_strike.speed == 0.8
    assert (struck.delay_ms, struck.theta1_deg, struck.theta2_deg) == (310.0, -5.0, 20.0)
    assert (learning.delay_ms, learning.theta1_deg) == (420.0, 0.0)
    assert (miss.delay_ms, miss.theta1_deg) == (0.0, 0.0)
    out = tmp_path / "old.csv"
    assert export_csv(store, None, out).ok
    rows = read_csv(out)
    assert [r["delay_ms"] for r in rows] == [300.0, None, 310.0, 420.0, 0.0]
    assert (rows[1]["theta1_deg"], rows[1]["theta2_deg"]) == (None, None)

    # Resumed by this version: the resume line names schema 3, and the rows after it are read
    # by schema 3 rules (a 0.0 ΔT written now is a measurement).
    writer = store.resume("old")
    _no_strike(add_trial, writer, reason="input lost")
    add_trial(writer, 1, outcome="aborted", outcome_source="none", delay_ms=0.0,
              reason="watchdog", fitness=None, extra=_HUMAN_STRUCK)  # fmt: skip
    writer.close()
    lines = (store.folder("old") / LOG_FILE).read_bytes().splitlines()
    resume = next(json.loads(x) for x in lines if b'"resume"' in x)
    assert resume["schema_version"] == SCHEMA_VERSION == 3
    trials = store.load("old").trials
    assert store.load("old").problems == ()
    assert [t.trial_index for t in trials] == [1, 2, 3, 4, 5, 6, 7]
    assert math.isnan(trials[5].delay_ms) and trials[6].delay_ms == 0.0
    assert math.isnan(trials[1].delay_ms)  # the old rows keep their old reading


def test_a_new_session_says_schema_3(store, make_meta):
    store.create(make_meta("s1")).close()
    folder = store.folder("s1")
    assert json.loads((folder / "session.json").read_text())["schema_version"] == 3
    header = json.loads((folder / LOG_FILE).read_bytes().splitlines()[0])
    assert header["schema_version"] == 3
    assert SessionMeta.from_json({**json.loads((folder / "session.json").read_text()),
                                  "schema_version": 2}).kind == "human"  # fmt: skip
