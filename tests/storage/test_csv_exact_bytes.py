"""The CSV export's exact bytes for tricky values, pinned: the CSV is a contract.

The expected text was produced by the export before it was sped up, and again for CSV schema
2 (numbers at the robot's resolution) and 3 (an empty cell for every value that does not
exist); any change to quoting, number text or column order fails here.
"""

from __future__ import annotations

import json

from robota_gui.storage import SessionMeta, SessionStore, export_csv, read_csv
from robota_gui.storage.session_store import LOG_FILE
from robota_gui.storage.trial_log import encode_log_line, parse_log

# Rows in the log's column order (docs/data-format.md): ints where floats belong, -0.0,
# angles that round to the ends of their range, the smallest float, text with commas, quotes
# and a newline, nested extras.
_ROWS = [
    [
        1,
        "u01",
        "2026-12-13T05:00:00.000Z",
        "2026-12-13T05:00:01.250Z",
        0.8,
        312.0,
        -10.5,
        21.27,
        "hit",
        "sensor",
        0.25,
        "",
        "",
        {},
    ],
    [
        2,
        "u02",
        "2026-12-13T05:00:02.000Z",
        "2026-12-13T05:00:03.000Z",
        1,
        250,
        -0.0,
        179.999,
        "miss",
        "operator",
        None,
        'sensor said "hit", operator saw a miss',
        "",
        {"t_launch_ms": 10231.5, "a": [1, None, True]},
    ],
    [
        3,
        "u03",
        "2026-12-13T05:00:04.000Z",
        "2026-12-13T05:00:05.000Z",
        5e-324,
        0.1,
        -179.996,
        -1e-05,
        "aborted",
        "none",
        None,
        "robot\ntimeout",
        "",
        {"note": 'ü,"x"'},
    ],
    [
        4,
        "u04",
        "2026-12-13T05:00:06.000Z",
        "2026-12-13T05:00:07.000Z",
        0.30000000000000004,
        299.99999999999994,
        1.5,
        2,
        "hit",
        "fitness",
        7,
        "",
        "",
        {},
    ],
    # Schema 3: null where the event did not happen. Never launched, then a miss without a
    # strike, then an aborted trial whose 0.0 ΔT is a measurement (no longer emptied).
    [
        5,
        "u05",
        "2026-12-13T05:00:08.000Z",
        "2026-12-13T05:00:09.000Z",
        None,
        None,
        None,
        None,
        "aborted",
        "none",
        None,
        "link lost",
        "",
        {},
    ],
    [
        6,
        "u06",
        "2026-12-13T05:00:10.000Z",
        "2026-12-13T05:00:11.000Z",
        0.9,
        None,
        None,
        None,
        "miss",
        "sensor",
        None,
        "",
        "",
        {},
    ],
    [
        7,
        "u07",
        "2026-12-13T05:00:12.000Z",
        "2026-12-13T05:00:13.000Z",
        0.5,
        0.0,
        -20.0,
        None,
        "aborted",
        "none",
        None,
        "watchdog",
        "",
        {},
    ],
]

_EXPECTED = (
    "session_id,subject_id,operator,kind,pilot,synthetic,trial_index,trial_ui"
    "d,started_at,ended_at,speed,delay_ms,theta1_deg,theta2_deg,outcome,outco"
    "me_source,fitness,discarded,reason,discard_reason,session_created_at,ext"
    'ra,schema_version\ng1,"S,07","Dr. ""Q"", lab 2",human,false,true,1,u01,20'
    "26-12-13T05:00:00.000Z,2026-12-13T05:00:01.250Z,0.800,312.000,-10.50,21."
    '27,hit,sensor,0.25,false,,,2026-12-13T04:59:00.000Z,,3\ng1,"S,07","Dr. ""'
    'Q"", lab 2",human,false,true,2,u02,2026-12-13T05:00:02.000Z,2026-12-13T0'
    "5:00:03.000Z,1.000,250.000,0.00,180.00,miss,operator,,true"
    ',"sensor said ""hit"", operator saw a miss","wrong ball, re-do",2026-12-'
    '13T04:59:00.000Z,"{""a"":[1,null,true],""t_launch_ms"":10231.5}",3\ng1,"S'
    ',07","Dr. ""Q"", lab 2",human,false,true,3,u03,2026-12-13T05:00:04.000Z,'
    "2026-12-13T05:00:05.000Z,0.000,0.100,-180.00,0.00,aborted,none,,fal"
    'se,"robot\ntimeout",,2026-12-13T04:59:00.000Z,"{""note"":""\\u00fc,\\""x\\""'
    '""}",3\ng1,"S,07","Dr. ""Q"", lab 2",human,false,true,4,u04,2026-12-13T05'
    ":00:06.000Z,2026-12-13T05:00:07.000Z,0.300,300.000,1.50,2.00,hit,fitness"
    ",7.0,false,,,2026-12-13T04:59:00.000Z,,3\n"
    'g1,"S,07","Dr. ""Q"", lab 2",human,false,true,5,u05,2026-12-13T05:00:08.000Z,'
    "2026-12-13T05:00:09.000Z,,,,,aborted,none,,false,link lost,,"
    "2026-12-13T04:59:00.000Z,,3\n"
    'g1,"S,07","Dr. ""Q"", lab 2",human,false,true,6,u06,2026-12-13T05:00:10.000Z,'
    "2026-12-13T05:00:11.000Z,0.900,,,,miss,sensor,,false,,,"
    "2026-12-13T04:59:00.000Z,,3\n"
    'g1,"S,07","Dr. ""Q"", lab 2",human,false,true,7,u07,2026-12-13T05:00:12.000Z,'
    "2026-12-13T05:00:13.000Z,0.500,0.000,-20.00,,aborted,none,,false,watchdog,,"
    "2026-12-13T04:59:00.000Z,,3\n"
)


def _store_with_rows(root) -> SessionStore:
    store = SessionStore(root)
    meta = SessionMeta(
        session_id="g1",
        kind="human",
        operator='Dr. "Q", lab 2',
        subject_id="S,07",
        created_at="2026-12-13T04:59:00.000Z",
        synthetic=True,
    )
    store.create(meta).release()
    lines = [encode_log_line(row) for row in _ROWS]
    discard = {"type": "discard", "trial_index": 2, "reason": "wrong ball, re-do", "at": "x"}
    lines.append(encode_log_line(discard))
    with open(root / "g1" / LOG_FILE, "ab") as fh:
        fh.write(b"".join(lines))
    return store


def test_export_bytes_are_exactly_the_contract(tmp_path):
    store = _store_with_rows(tmp_path / "sessions")
    out = tmp_path / "out.csv"
    report = export_csv(store, None, out)
    assert report.ok, report.problems
    assert out.read_bytes() == _EXPECTED.encode("utf-8")
    rows = read_csv(out)
    assert [r["theta2_deg"] for r in rows] == [21.27, 180.0, 0.0, 2.0, None, None, None]
    no_values = [(r["speed"], r["delay_ms"]) for r in rows[4:]]
    assert no_values == [(None, None), (0.9, None), (0.5, 0.0)]
    assert rows[1]["discarded"] and rows[1]["discard_reason"] == "wrong ball, re-do"


def test_log_parse_falls_back_line_by_line_and_names_the_bad_lines():
    good = json.dumps(_ROWS[0], separators=(",", ":")).encode()
    # An empty line and a line with two values both parse as part of one big JSON array
    # (an empty element is an error, two values add one); each must be reported by number.
    data = b'{"type":"header"}\n' + good + b"\n\n" + good + b"," + good + b"\n" + good + b"\n"
    records, problems, tail, good_len = parse_log(data)
    assert len(records) == 3 and tail == b"" and good_len == len(data)
    assert [p.split(" is ")[0] for p in problems] == [
        f"{LOG_FILE} line 3",
        f"{LOG_FILE} line 4",
    ]
