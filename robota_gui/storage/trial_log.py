"""The trial log's format: one JSON value per line, each line ending in its own CRC32 check.

Pure bytes <-> records code (no file I/O): encoding a line, splitting a log into records, and
checking trial rows by named column. Schema 1 logs (written before lines carried a check) are
still read. docs/data-format.md describes the lines; `SessionWriter` is the one writer.
"""

from __future__ import annotations

import json
import re
import zlib
from datetime import datetime
from enum import IntEnum
from typing import Any

from robota_gui.storage.records import (
    _CONTROL,
    ANGLE_RANGE_DEG,
    DELAY_RANGE_MS,
    FITNESS_RANGE,
    LOG_TRIAL_COLUMNS,
    MAX_REASON_CHARS,
    MAX_UID_CHARS,
    NO_VALUE,
    OUTCOME_SOURCES,
    OUTCOMES,
    REQUIRED_TRIAL_FIELDS,
    SCHEMA_VERSION,
    SPEED_RANGE,
    brief,
    check_trial_fields,
    clean_reason,
    has_control_chars,
)

LOG_FILE = "trials.jsonl"
#: The longest line a log may hold. A row is a few hundred bytes, its `extra` a few kB at most;
#: a longer line was not written by this program and is skipped unparsed (a 100 MB reason once
#: took the Data tab 48 s to load).
MAX_LINE_BYTES = 1 << 20
#: The first log schema whose lines each end in a CRC32 check.
FIRST_CHECKED_SCHEMA = 2
#: The first log schema that writes null for a value that does not exist (`NO_VALUE`). Rows of
#: older logs hold 0.0 there; `scan_records` reads those as no value (docs/data-format.md).
FIRST_NULL_SCHEMA = 3


class TrialColumn(IntEnum):
    """Positions of the values in a trial row (`TrialRecord._fields` order): rows are lists on
    the hot path of a 100 000-trial load, so they are read by these names, not bare numbers."""

    TRIAL_INDEX = 0
    TRIAL_UID = 1
    STARTED_AT = 2
    ENDED_AT = 3
    SPEED = 4
    DELAY_MS = 5
    THETA1_DEG = 6
    THETA2_DEG = 7
    OUTCOME = 8
    OUTCOME_SOURCE = 9
    FITNESS = 10
    REASON = 11
    SAMPLES_FILE = 12
    EXTRA = 13
    DISCARDED = 14
    DISCARD_REASON = 15


# A checked line is the JSON text of the record with its check added as the last element:
# `[...,"1a2b3c4d"]` for a row, `{...,"crc":"1a2b3c4d"}` for any other record. The CRC32 covers
# the line's bytes before that element, so the check is tested without parsing the JSON.
_ROW_CHECK_LEN = len(b',"12345678"]')
_OBJECT_CHECK_LEN = len(b',"crc":"12345678"}')


def encode_log_line(record: dict[str, Any] | list[Any], *, checked: bool = True) -> bytes:
    """One log line for `record` (a non-empty row or object), with its check unless told not
    to (a schema 1 log). Raises ValueError for NaN, infinities or values JSON cannot hold."""
    text = json.dumps(record, separators=(",", ":"), allow_nan=False).encode()
    if not checked:
        return text + b"\n"
    if not record:
        raise ValueError("an empty record cannot carry a check")
    body = text[:-1]
    crc = b"%08x" % zlib.crc32(body)
    if isinstance(record, list):
        return body + b',"' + crc + b'"]\n'
    return body + b',"crc":"' + crc + b'"}\n'


def _without_check(line: bytes) -> bytes | None:
    """The line's JSON without its check element if the check matches, else None."""
    if line.endswith(b'"]') and line[-_ROW_CHECK_LEN:-10] == b',"':
        body, close = line[:-_ROW_CHECK_LEN], b"]"
    elif line.endswith(b'"}') and line[-_OBJECT_CHECK_LEN:-10] == b',"crc":"':
        body, close = line[:-_OBJECT_CHECK_LEN], b"}"
    else:
        return None
    if b"%08x" % zlib.crc32(body) != line[-10:-2]:
        return None
    return body + close


def log_header_bytes(*, checked: bool = True) -> bytes:
    """The first line of a new log: the schema and the trial columns in row order."""
    header: dict[str, Any] = {
        "type": "header",
        "schema_version": SCHEMA_VERSION if checked else 1,
        "trial_columns": list(LOG_TRIAL_COLUMNS),
    }
    if checked:
        header["line_check"] = "crc32"
    return encode_log_line(header, checked=checked)


def is_checked_log(data: bytes) -> bool:
    """True when the log's header (its first line) declares lines with checks (schema >= 2)."""
    end = data.find(b"\n")
    first = data if end < 0 else data[:end]
    if len(first) > MAX_LINE_BYTES:
        return False
    try:
        header = json.loads(_without_check(first) or first)
    except (ValueError, RecursionError):
        return False
    version = header.get("schema_version") if type(header) is dict else None
    return type(version) is int and version >= FIRST_CHECKED_SCHEMA


def is_log_header(line: bytes) -> bool:
    """True for a whole first line (with its newline) that is a sound header record: its check
    holds (schema >= 2) and it names the trial columns. Recovery needs one before it moves
    anything, since without it nothing in the log can be trusted."""
    if not line.endswith(b"\n"):
        return False
    records, problems, _, _ = parse_log(line)
    if problems or len(records) != 1 or type(records[0]) is not dict:
        return False
    header = records[0]
    return header.get("type") == "header" and type(header.get("trial_columns")) is list


#: A row's `samples_file`: "" or a plain file name in the session's samples/ folder (no "..",
#: no absolute path, no other folder), so a row can never make a reader open a file elsewhere.
_SAMPLES_PATH = re.compile(r"samples/[A-Za-z0-9][A-Za-z0-9._-]{0,99}")


def is_samples_path(name: str) -> bool:
    """True for a plain samples file name relative to the session ("samples/x.npz")."""
    return _SAMPLES_PATH.fullmatch(name) is not None


_RECORD_TYPES = frozenset((dict, list))  # a list is a trial row, an object any other record


class _NonFiniteError(ValueError):
    pass


def _refuse_constant(name: str) -> Any:
    # The writer never logs NaN or infinities (JSON has no such values, and an export would
    # carry them into files other tools cannot read): a line holding one was not written by it.
    raise _NonFiniteError(name)


_decoder = json.JSONDecoder(parse_constant=_refuse_constant)


def _fast_parse(joined: bytes, n_lines: int) -> list[Any] | None:
    """All lines at once as one JSON array, or None if a line is broken or holds two values."""
    try:
        records = _decoder.decode(joined.decode("utf-8"))
    except (ValueError, RecursionError):
        return None
    if len(records) == n_lines and set(map(type, records)) <= _RECORD_TYPES:
        return records
    return None


def parse_log(data: bytes) -> tuple[list[Any], list[str], bytes, int]:
    """Split raw log bytes into records, problems, the unfinished tail and the good length.

    Only a last line without its newline counts as torn: every append ends in a newline, so
    anything after the last one was never committed. In a checked log a line whose check fails
    (edited, damaged, or two lines run together) is a problem and is not loaded.
    """
    good_len = data.rfind(b"\n") + 1
    tail = data[good_len:]
    body = data[:good_len]
    if not body:
        return [], [], tail, good_len
    lines = body.split(b"\n")
    lines.pop()  # the empty string after the final newline
    problems: list[str] = []
    numbered: list[tuple[int, bytes]]
    records: list[Any] | None
    kept: list[tuple[int, bytes]] | None = None  # the lines not too long, when some are
    if max(map(len, lines)) > MAX_LINE_BYTES:
        kept = []
        for number, line in enumerate(lines, 1):
            if len(line) > MAX_LINE_BYTES:
                problems.append(
                    f"{LOG_FILE} line {number} holds {len(line) / 1e6:.1f} MB, more than any "
                    f"record ({MAX_LINE_BYTES // 1024} kB at most); skipped unread"
                )
            else:
                kept.append((number, line))
    if is_checked_log(body):
        numbered = []
        for number, line in kept if kept is not None else enumerate(lines, 1):
            plain = _without_check(line)
            if plain is None:
                problems.append(
                    f"{LOG_FILE} line {number} fails its check (changed by hand, damaged, or "
                    f"two lines run together) and was skipped: {line[:60]!r}"
                )
            else:
                numbered.append((number, plain))
        records = _fast_parse(b"[" + b",".join(p for _, p in numbered) + b"]", len(numbered))
    elif kept is not None:
        numbered = kept
        records = _fast_parse(b"[" + b",".join(p for _, p in kept) + b"]", len(kept))
    else:
        numbered = list(enumerate(lines, 1))
        # One parse of the whole log, its newlines turned into the commas of one JSON array,
        # is several times faster than a parse per line. A line that is empty, broken or holds
        # two values fails or changes the count; the parse line by line below says which.
        records = _fast_parse(b"[" + body[:-1].replace(b"\n", b",") + b"]", len(lines))
    if records is not None:
        return records, problems, tail, good_len
    parsed: list[Any] = []
    for number, line in numbered:
        try:
            record = _decoder.decode(line.decode("utf-8"))
        except _NonFiniteError as exc:
            problems.append(
                f"{LOG_FILE} line {number} holds {exc}, which no saved value can be; skipped"
            )
            continue
        except (ValueError, RecursionError):  # RecursionError: absurdly nested brackets
            record = None
        if type(record) not in _RECORD_TYPES:
            problems.append(
                f"{LOG_FILE} line {number} is not a valid record and was skipped: {line[:60]!r}"
            )
            continue
        parsed.append(record)
    return parsed, problems, tail, good_len


def _row_text_problems(uid: Any, started: Any, ended: Any, samples: Any) -> list[str]:
    """What is wrong with a row's ids, times and samples path, in words."""
    bad = []
    if type(uid) is not str or not 0 < len(uid) <= MAX_UID_CHARS or not uid.isprintable():
        bad.append(f"trial_uid must be printable text of 1 to {MAX_UID_CHARS} characters")
    for name, value in (("started_at", started), ("ended_at", ended)):
        try:
            is_time = (
                type(value) is str
                and len(value) <= 40
                and datetime.fromisoformat(value).tzinfo is not None
            )
        except ValueError:
            is_time = False
        if not is_time:
            bad.append(f"{name} {brief(value)} is not an ISO 8601 time with its zone")
    if type(samples) is not str or (samples and not is_samples_path(samples)):
        bad.append(
            f"samples_file {brief(samples)} is not a plain file name in samples/ (a path "
            "outside the session is never opened)"
        )
    return bad


#: Controls a reason never holds (tab, CR and LF are shown as spaces; ESC starts an ANSI escape).
_REASON_CONTROLS = _CONTROL.search

_OUTCOME_SET = frozenset(OUTCOMES)
_SOURCE_SET = frozenset(OUTCOME_SOURCES)
_NUMBER_TYPES = frozenset((int, float))  # exact types: a JSON true is not a speed


_NOT_DISCARDED = (False, "")
_NULLABLE_COLUMNS = (
    TrialColumn.SPEED,
    TrialColumn.DELAY_MS,
    TrialColumn.THETA1_DEG,
    TrialColumn.THETA2_DEG,
)
_TRIAL_DEFAULTS: dict[str, Any] = {"fitness": None, "reason": "", "samples_file": "", "extra": {}}
_N_LOG_COLUMNS = len(LOG_TRIAL_COLUMNS)


def _row_from_mapping(rec: dict[str, Any], number: int, problems: list[str]) -> list[Any] | None:
    """A trial given as an object (hand-made files, other column orders) as a standard row."""
    missing = [k for k in REQUIRED_TRIAL_FIELDS if k not in rec]
    if missing:
        problems.append(f"trial record #{number} lacks required field(s) {', '.join(missing)}")
        return None
    return [rec[c] if c in rec else _TRIAL_DEFAULTS[c] for c in LOG_TRIAL_COLUMNS]


def _nulls_to_no_value(row: list[Any]) -> None:
    for column in _NULLABLE_COLUMNS:
        if row[column] is None:
            row[column] = NO_VALUE


def _legacy_no_values(row: list[Any]) -> None:
    """An aborted row of a schema 1 or 2 log, read by the rules it was written under: a ΔT of
    0.0 meant that no strike happened (the CSV and the window showed it empty), and the
    angles of a human trial without a strike (`extra.is_struck` false) were the robot's pose
    at the launch or the held aim, never a strike's."""
    if row[TrialColumn.DELAY_MS] == 0.0:
        row[TrialColumn.DELAY_MS] = NO_VALUE
    if row[TrialColumn.EXTRA].get("is_struck") is False:
        row[TrialColumn.THETA1_DEG] = row[TrialColumn.THETA2_DEG] = NO_VALUE


def scan_records(
    records: list[Any],
) -> tuple[list[list[Any]], list[str], bool, str | None]:
    """Check log records; return the trial rows, problems, is_open and closed_at.

    Each returned row holds the values of `TrialRecord._fields` in order (the 14 logged
    columns, then `discarded` and `discard_reason` from the discard annotations). Hot path for
    100 000-trial logs: a cheap combined test per row, the wordy check only when that fails.
    """
    trials: list[list[Any]] = []
    problems: list[str] = []
    discards: dict[Any, str] = {}
    is_open, closed_at = True, None
    columns: tuple[str, ...] = LOG_TRIAL_COLUMNS
    expected = 1
    seen_uids: set[Any] = set()
    numbers = _NUMBER_TYPES
    speed_low, speed_high = SPEED_RANGE
    delay_low, delay_high = DELAY_RANGE_MS
    angle_low, angle_high = ANGLE_RANGE_DEG
    fitness_low, fitness_high = FITNESS_RANGE
    max_reason, max_uid = MAX_REASON_CHARS, MAX_UID_CHARS
    parse_time = datetime.fromisoformat
    controls = _REASON_CONTROLS
    # Rows written before schema 3 (and before a schema 3 writer's resume line) hold 0.0 for
    # a value that does not exist; they are read by the old rules (`_legacy_no_values`).
    is_legacy = False
    if not records:
        problems.append(f"{LOG_FILE} is empty: its header line is missing (emptied by hand?)")
    elif type(records[0]) is not dict or records[0].get("type") != "header":
        problems.append(f"{LOG_FILE} does not start with its header line (cut at the front?)")
    row: list[Any] | None
    for number, rec in enumerate(records, 1):
        if type(rec) is list:
            if columns is LOG_TRIAL_COLUMNS:
                if len(rec) != _N_LOG_COLUMNS:
                    problems.append(
                        f"trial row #{number} has {len(rec)} values, expected {_N_LOG_COLUMNS}"
                    )
                    continue
                row = rec
            else:
                if len(rec) != len(columns):
                    problems.append(
                        f"trial row #{number} has {len(rec)} values, expected {len(columns)}"
                    )
                    continue
                row = _row_from_mapping(dict(zip(columns, rec, strict=True)), number, problems)
                if row is None:
                    continue
        elif type(rec) is dict:
            kind = rec.get("type")
            if kind == "trial":
                row = _row_from_mapping(rec, number, problems)
                if row is None:
                    continue
            elif kind == "discard":
                target = rec.get("trial_index")
                if type(target) is not int:
                    problems.append(
                        f"discard record #{number} names no trial index: {brief(target)}"
                    )
                    continue
                why = rec.get("reason", "")
                if (
                    type(why) is not str
                    or len(why) > MAX_REASON_CHARS
                    or has_control_chars(why, is_multiline=True)
                ):
                    # The discard still holds (the operator meant it); its words are cut.
                    problems.append(
                        f"discard record #{number}: its reason is not text of at most "
                        f"{MAX_REASON_CHARS} characters without control characters"
                    )
                    why = clean_reason(why if type(why) is str else "?")
                discards[target] = why
                continue
            elif kind == "close":
                at = rec.get("at")
                is_open, closed_at = False, at if type(at) is str and len(at) <= 40 else None
                continue
            elif kind == "resume":
                is_open, closed_at = True, None
                resumed_by = rec.get("schema_version")
                if type(resumed_by) is int and resumed_by >= FIRST_NULL_SCHEMA:
                    is_legacy = False
                continue
            elif kind == "header":
                declared = rec.get("trial_columns")
                version = rec.get("schema_version")
                is_legacy = type(version) is not int or version < FIRST_NULL_SCHEMA
                if isinstance(version, int) and version > SCHEMA_VERSION:
                    problems.append(
                        f"{LOG_FILE} has schema version {version}; this program reads up to "
                        f"{SCHEMA_VERSION} (update robota-gui)"
                    )
                if (
                    type(declared) is not list
                    or not all(type(c) is str for c in declared)
                    or not set(REQUIRED_TRIAL_FIELDS) <= set(declared)
                ):
                    problems.append(f"log header #{number} does not name the trial columns")
                elif tuple(declared) != LOG_TRIAL_COLUMNS:
                    columns = tuple(declared)
                continue
            else:
                problems.append(f"log record #{number} has unknown type {brief(kind)}")
                continue
        else:
            problems.append(f"log record #{number} is neither a row nor an object")
            continue
        (
            index,
            uid,
            started,
            ended,
            speed,
            delay_ms,
            theta1_deg,
            theta2_deg,
            outcome,
            source,
            fitness,
            reason,
            samples,
            extra,
        ) = row
        try:
            # Each value in its range (a NaN or an infinity fails the comparison); null (no
            # value) costs the `or` only in rows that hold it. Times must parse as ISO 8601
            # with a zone; text is bounded, and samples_file a plain name in samples/.
            is_valid = (
                (
                    (type(speed) in numbers and speed_low <= speed <= speed_high)
                    or (speed is None and outcome == "aborted")
                )
                and (
                    (type(delay_ms) in numbers and delay_low <= delay_ms <= delay_high)
                    or delay_ms is None
                )
                and (
                    (type(theta1_deg) in numbers and angle_low <= theta1_deg <= angle_high)
                    or theta1_deg is None
                )
                and (
                    (type(theta2_deg) in numbers and angle_low <= theta2_deg <= angle_high)
                    or theta2_deg is None
                )
                and (
                    fitness is None
                    or (type(fitness) in numbers and fitness_low <= fitness <= fitness_high)
                )
                and outcome in _OUTCOME_SET
                and source in _SOURCE_SET
                and (source != "none" or outcome == "aborted")
                and type(reason) is str
                and (outcome != "aborted" or bool(reason))
                and (not reason or (len(reason) <= max_reason and not controls(reason)))
                and type(started) is str
                and len(started) <= 40
                and parse_time(started).tzinfo is not None
                and type(ended) is str
                and len(ended) <= 40
                and parse_time(ended).tzinfo is not None
                and type(uid) is str
                and 0 < len(uid) <= max_uid
                and uid.isprintable()
                and type(samples) is str
                and (not samples or is_samples_path(samples))
                and type(extra) is dict
            )
        except (TypeError, ValueError):
            is_valid = False
        if not is_valid:
            bad = check_trial_fields(
                speed=speed,
                delay_ms=delay_ms,
                theta1_deg=theta1_deg,
                theta2_deg=theta2_deg,
                outcome=outcome,
                outcome_source=source,
                fitness=fitness,
                reason=reason,
            )
            bad += _row_text_problems(uid, started, ended, samples)
            if type(extra) is not dict:
                bad.append("extra must be a JSON object")
            problems.append(
                f"trial {brief(index)}: {'; '.join(bad) or 'invalid values'}; not counted"
            )
            continue
        if type(index) is not int or index != expected:
            # A row that repeats an index (a duplicated line) or goes back is never counted;
            # after a gap (a damaged line skipped) the rows go on being counted.
            is_repeat = type(index) is not int or index < expected
            problems.append(
                f"trial index {brief(index)} where {expected} was expected (indices must be "
                "contiguous from 1)" + ("; that row is not counted" if is_repeat else "")
            )
            if is_repeat:
                continue
        if uid in seen_uids:
            problems.append(f"trial {index}: duplicate trial_uid {uid}; that row is not counted")
            continue
        expected = index + 1
        seen_uids.add(uid)
        if speed is None or delay_ms is None or theta1_deg is None or theta2_deg is None:
            _nulls_to_no_value(row)
        if is_legacy and outcome == "aborted":
            _legacy_no_values(row)
        row += _NOT_DISCARDED  # discarded, discard_reason (set below from the discards)
        trials.append(row)
    if discards:
        by_index = {t[0]: t for t in trials}
        for index, reason in discards.items():
            if index not in by_index:
                problems.append(f"a discard names trial {brief(index)}, which does not exist")
                continue
            by_index[index][TrialColumn.DISCARDED] = True
            by_index[index][TrialColumn.DISCARD_REASON] = reason
    return trials, problems, is_open, closed_at
