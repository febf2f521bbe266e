"""Value types of the session store: metadata, trial rows, summaries, and the storage error.

Pure data and validation only; no file I/O lives here.
"""

from __future__ import annotations

import enum
import json
import math
import re
import reprlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal, NamedTuple

#: Version of the on-disk session layout (session.json, trials.jsonl, samples/); 2 added a
#: CRC32 check to every log line; 3 writes null for a value that does not exist (no strike:
#: ΔT and angles; not launched: speed) where 2 wrote 0.0 or a commanded value.
SCHEMA_VERSION = 3

#: In memory, a value that does not exist (a ΔT or an angle of a trial without a strike, the
#: speed of a ball never launched) is NaN; on disk it is null, in the CSV an empty cell, on
#: screen "–". Always this one object, so records read twice still compare equal.
NO_VALUE = math.nan

#: The range of each trial value, on writing and on reading (docs/data-format.md, "Ranges"). From
#: the robot's limits (docs/protocol.md, section 3) with room to spare for another robot: a row
#: outside them was not written by this program and is a problem, never a trial.
SPEED_RANGE = (0.0, 1.0)  # the launch speed is a fraction of full speed
DELAY_RANGE_MS = (0.0, 60_000.0)  # ΔT: Robota 1's dtmax is 2000 ms; 30 times that
ANGLE_RANGE_DEG = (-180.0, 180.0)  # a joint angle; Robota 1 reaches -105..21.27
FITNESS_RANGE = (-1e6, 1e6)  # the Fitness Gaussian gives 0..1; other fitness functions fit
#: Text bounds: a reason is a sentence or two, names and codes a line.
MAX_REASON_CHARS = 2000
MAX_UID_CHARS = 64
MAX_NAME_CHARS = 200  # operator, subject_id, app_version
MAX_NOTES_CHARS = 20_000
#: Characters never kept in a one-line text: C0 and C1 controls (ANSI escapes begin with ESC)
#: and DEL. Tab, CR and LF are kept in notes and old reasons, and shown as spaces.
_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f]")
_ANY_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")
# What `printable` shows differently: controls, and the marks that turn text right to left.
_NOT_SHOWN = re.compile(r"[\x00-\x1f\x7f-\x9f\u200e\u200f\u202a-\u202e\u2066-\u2069]")
_brief_repr = reprlib.Repr()
# Repr takes its limits as arguments only from Python 3.12 on; set them in one step.
vars(_brief_repr).update(maxstring=60, maxother=60, maxlist=4, maxdict=4, maxtuple=4, maxlevel=2)

SessionKind = Literal["human", "learning", "experiment"]
TrialOutcome = Literal["hit", "miss", "aborted"]
OutcomeSource = Literal["sensor", "operator", "fitness", "none"]

SESSION_KINDS: tuple[str, ...] = ("human", "learning", "experiment")
OUTCOMES: tuple[str, ...] = ("hit", "miss", "aborted")
#: "none" is only for aborted trials, where nobody decided an outcome (the robot reports it so).
OUTCOME_SOURCES: tuple[str, ...] = ("sensor", "operator", "fitness", "none")


class AbortedBy(enum.StrEnum):
    """Who decided that a trial was aborted (`extra["aborted_by"]`, docs/data-format.md)."""

    SYSTEM = "system"  # a rule of this program: input lost past its limit, no strike in time
    ROBOT = "robot"  # the robot's word: its watchdog, its own abort, its emergency stop
    OPERATOR = "operator"  # a person: the STOP, ending the session, closing the window
    UNKNOWN = "unknown"  # recorded before these keys existed


class AbortCause(enum.StrEnum):
    """Why a trial was aborted, as a closed set (`extra["abort_cause"]`; `reason` has words)."""

    INPUT_LOST = "input_lost"  # input gap past the limit, or the ball passed during it
    INPUT_LOST_IN_SWING = "input_lost_in_swing"  # the swing was stopped: input lost in it
    INPUT_UNPLUGGED = "input_unplugged"  # the active pad was unplugged during the swing
    INPUT_CHANGED = "input_changed"  # the operator switched the input during the trial
    NO_STRIKE = "no_strike"  # the ball passed and no strike came before ΔT reached the limit
    NO_RESULT = "no_result"  # the robot reported no result in time
    STRIKE_REFUSED = "strike_refused"  # the robot refused the strike command
    STOP_PRESSED = "stop_pressed"  # the operator's STOP (window, Esc, the pad's button)
    ROBOT_ESTOP = "robot_estop"  # the robot latched its emergency stop (its button)
    ROBOT_WATCHDOG = "robot_watchdog"  # the robot's watchdog stopped the arms
    ROBOT_ABORTED = "robot_aborted"  # the robot ended the trial as aborted
    ROBOT_REBOOTED = "robot_rebooted"  # the robot restarted during the trial
    LINK_LOST = "link_lost"  # the serial link to the robot was lost
    SESSION_ENDED = "session_ended"  # the operator ended the session (or started a new one)
    WINDOW_CLOSED = "window_closed"  # the window was closed during the trial
    WINDOW_LOST = "window_lost"  # the window process died (crashed, killed) during the trial
    WINDOW_STALLED = "window_stalled"  # the window fed no input for longer than a stall may last
    APP_CLOSED = "app_closed"  # the program shut its control loop down
    CORE_LOST = "core_lost"  # the control core died during the trial; a new one recorded it
    UNKNOWN = "unknown"  # recorded before these keys existed


_EMPTY: Mapping[str, Any] = MappingProxyType({})
_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,119}$")
_ID_BAD_CHARS = re.compile(r"[^A-Za-z0-9._-]+")


class StorageError(Exception):
    """A session cannot be read or written; the message says why in words."""


# Names Windows reserves for devices, with or without an extension ("CON", "nul.txt"): such a
# folder cannot be created or copied there, so a session made on Linux would be lost on a
# lab laptop.
_WINDOWS_RESERVED = frozenset(
    ["CON", "PRN", "AUX", "NUL"]
    + [f"{p}{n}" for p in ("COM", "LPT") for n in (*"123456789", "¹", "²", "³")]
)


def _is_windows_reserved(name: str) -> bool:
    return name.split(".", 1)[0].upper() in _WINDOWS_RESERVED


def sanitize_session_id(text: str) -> str:
    """Turn user text (a subject name, a label) into a safe session id.

    Runs of characters other than letters, digits, '.', '_' and '-' become '-'; leading dots and
    dashes are dropped so the result is never hidden, never '..' and never an option-like name.
    Raises StorageError if nothing usable is left.
    """
    cleaned = _ID_BAD_CHARS.sub("-", text.strip())
    cleaned = re.sub(r"\.{2,}", ".", cleaned).lstrip(".-_")[:120].rstrip(".-")
    if _is_windows_reserved(cleaned):
        cleaned = f"{cleaned[:118]}_"  # 'CON' -> 'CON_', a name Windows can store
        if "." in cleaned:
            cleaned = cleaned.replace(".", "_", 1)
    if not cleaned or not _ID_RE.match(cleaned):
        raise StorageError(f"cannot build a session id from {brief(text)}: use letters and digits")
    return cleaned


def new_session_id(kind: str, subject_id: str = "", when: datetime | None = None) -> str:
    """A readable, sortable id such as '20261213T052432Z-human-S07' (sanitised)."""
    stamp = (when or datetime.now(UTC)).astimezone(UTC).strftime("%Y%m%dT%H%M%SZ")
    return sanitize_session_id("-".join(p for p in (stamp, kind, subject_id) if p))


def check_session_id(session_id: str) -> str:
    """Return `session_id` if it is a valid folder name inside the sessions root, else raise."""
    if not isinstance(session_id, str) or not _ID_RE.match(session_id) or ".." in session_id:
        raise StorageError(
            f"invalid session id {brief(session_id)}: use 1-120 letters, digits, '.', '_' or '-', "
            "starting with a letter or digit (sanitize_session_id() makes one from any text)"
        )
    if session_id.endswith("."):
        raise StorageError(
            f"invalid session id {brief(session_id)}: Windows cannot store a name ending in '.'"
        )
    if _is_windows_reserved(session_id):
        raise StorageError(
            f"invalid session id {brief(session_id)}: Windows reserves that name for a device "
            "(CON, PRN, AUX, NUL, COM1-9, LPT1-9)"
        )
    return session_id


def utc_now_iso() -> str:
    """The current time as the ISO 8601 UTC text used everywhere in the store."""
    return format_utc(datetime.now(UTC))


def format_utc(when: datetime | str) -> str:
    """Normalise an aware datetime (or ISO text) to 'YYYY-MM-DDTHH:MM:SS.mmmZ'."""
    if isinstance(when, str):
        when = parse_utc(when)
    if not isinstance(when, datetime):
        raise StorageError(f"expected a datetime or ISO 8601 text, got {type(when).__name__}")
    if when.tzinfo is None:
        raise StorageError(f"time {when.isoformat()} has no time zone; pass an aware UTC time")
    when = when.astimezone(UTC)
    return when.strftime("%Y-%m-%dT%H:%M:%S.") + f"{when.microsecond // 1000:03d}Z"


def parse_utc(text: str) -> datetime:
    """Parse ISO 8601 text with a time zone ('Z' or an offset) into an aware datetime."""
    try:
        when = datetime.fromisoformat(text)
    except (TypeError, ValueError):
        raise StorageError(f"{brief(text)} is not an ISO 8601 time") from None
    if when.tzinfo is None:
        raise StorageError(
            f"time {brief(text)} has no time zone; ISO 8601 UTC ('...Z') is required"
        )
    return when.astimezone(UTC)


def _plain_json(value: Any, what: str) -> Any:
    """Return a JSON round-trip copy of `value`, or raise StorageError naming `what`."""
    try:
        return json.loads(json.dumps(value, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise StorageError(
            f"{what} must be plain JSON data (dict/list/str/number): {exc}"
        ) from None


@dataclass(frozen=True)
class SessionMeta:
    """What is known about a session when it starts; stored once in session.json.

    `subject_id` is pseudonymous (never a name). `robot` is the handshake identity as a plain
    dict, `config` the effective configuration (`Config.as_dict()`), `synthetic` marks sessions
    played by simulated volunteers, and `extra` holds anything area-specific (learner settings).
    """

    session_id: str
    kind: SessionKind
    operator: str = ""
    subject_id: str = ""
    pilot: bool = False
    notes: str = ""
    created_at: str = field(default_factory=utc_now_iso)
    app_version: str = ""
    robot: Mapping[str, Any] = field(default_factory=dict)
    config: Mapping[str, Any] = field(default_factory=dict)
    rng_seed: int | None = None
    synthetic: bool = False
    extra: Mapping[str, Any] = field(default_factory=dict)
    schema_version: int = SCHEMA_VERSION

    def validated(self) -> SessionMeta:
        """Return a normalised copy (UTC time, plain JSON dicts) or raise StorageError."""
        check_session_id(self.session_id)
        if self.kind not in SESSION_KINDS:
            raise StorageError(
                f"session kind must be one of {SESSION_KINDS}, not {brief(self.kind)}"
            )
        for name in ("operator", "subject_id", "notes", "app_version"):
            value = getattr(self, name)
            if not is_clean_text(value):
                raise StorageError(f"session {name} must be text (valid Unicode)")
            is_notes = name == "notes"
            bound = MAX_NOTES_CHARS if is_notes else MAX_NAME_CHARS
            if len(value) > bound:
                raise StorageError(f"session {name} has {len(value)} characters, more than {bound}")
            if has_control_chars(value, is_multiline=is_notes):
                raise StorageError(f"session {name} holds control characters (terminal escapes?)")
        for name in ("pilot", "synthetic"):
            if not isinstance(getattr(self, name), bool):
                raise StorageError(f"session {name} must be true or false")
        if self.rng_seed is not None and (
            not isinstance(self.rng_seed, int) or isinstance(self.rng_seed, bool)
        ):
            raise StorageError("rng_seed must be an integer or None")
        return SessionMeta(
            session_id=self.session_id,
            kind=self.kind,
            operator=self.operator,
            subject_id=self.subject_id,
            pilot=self.pilot,
            notes=self.notes,
            created_at=format_utc(self.created_at),
            app_version=self.app_version,
            robot=_plain_json(dict(self.robot), "robot identity"),
            config=_plain_json(dict(self.config), "config"),
            rng_seed=self.rng_seed,
            synthetic=self.synthetic,
            extra=_plain_json(dict(self.extra), "extra"),
            schema_version=SCHEMA_VERSION,
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "schema_version": self.schema_version,
            "session_id": self.session_id,
            "created_at": self.created_at,
            "kind": self.kind,
            "operator": self.operator,
            "subject_id": self.subject_id,
            "pilot": self.pilot,
            "synthetic": self.synthetic,
            "notes": self.notes,
            "app_version": self.app_version,
            "rng_seed": self.rng_seed,
            "robot": dict(self.robot),
            "config": dict(self.config),
            "extra": dict(self.extra),
        }

    @classmethod
    def from_json(cls, data: Any) -> SessionMeta:
        """Build from parsed session.json; raises StorageError naming what is wrong."""
        if not isinstance(data, dict):
            raise StorageError("session.json does not hold a JSON object")
        version = data.get("schema_version")
        if not isinstance(version, int) or isinstance(version, bool):
            raise StorageError("session.json has no schema_version")
        if version > SCHEMA_VERSION:
            raise StorageError(
                f"session.json has schema version {version}; this program reads up to "
                f"{SCHEMA_VERSION} (update robota-gui)"
            )
        missing = [k for k in ("session_id", "kind", "created_at") if k not in data]
        if missing:
            raise StorageError(f"session.json lacks required field(s): {', '.join(missing)}")
        try:
            meta = cls(
                session_id=data["session_id"],
                kind=data["kind"],
                operator=data.get("operator", ""),
                subject_id=data.get("subject_id", ""),
                pilot=data.get("pilot", False),
                notes=data.get("notes", ""),
                created_at=data["created_at"],
                app_version=data.get("app_version", ""),
                robot=data.get("robot") or {},
                config=data.get("config") or {},
                rng_seed=data.get("rng_seed"),
                synthetic=data.get("synthetic", False),
                extra=data.get("extra") or {},
            )
            return meta.validated()
        except StorageError as exc:
            raise StorageError(f"session.json: {exc}") from None
        except (TypeError, ValueError) as exc:
            raise StorageError(f"session.json: {exc}") from None


class TrialRecord(NamedTuple):
    """One committed trial row. Times are ISO 8601 UTC text; `trial_index` counts from 1.

    `reason` explains an aborted trial or an operator override; `discarded`/`discard_reason`
    come from later append-only annotations (the row itself is never changed on disk).
    `samples_file` is the samples file name relative to the session folder, or "".
    `speed`, `delay_ms`, `theta1_deg` and `theta2_deg` are NO_VALUE (NaN) when the event did
    not happen: no strike (ΔT, angles), no launch (speed; aborted trials only); `has_value`.
    Immutable like our frozen dataclasses, but a NamedTuple: it builds six times faster, which
    keeps a 100 000-trial load well under a second. Copy with changes via `_replace`.
    """

    trial_index: int
    trial_uid: str
    started_at: str
    ended_at: str
    speed: float
    delay_ms: float
    theta1_deg: float
    theta2_deg: float
    outcome: TrialOutcome
    outcome_source: OutcomeSource
    fitness: float | None = None
    reason: str = ""
    samples_file: str = ""
    extra: Mapping[str, Any] = _EMPTY
    discarded: bool = False
    discard_reason: str = ""

    @property
    def abort_cause(self) -> AbortCause | None:
        """Why an aborted trial was aborted (None for a hit or miss); UNKNOWN for rows written
        before `extra["abort_cause"]` existed or with a value this version does not know."""
        if self.outcome != "aborted":
            return None
        return _enum_or_unknown(AbortCause, self.extra.get("abort_cause"))

    @property
    def aborted_by(self) -> AbortedBy | None:
        """Who decided an aborted trial (None for a hit or miss), UNKNOWN as for abort_cause."""
        if self.outcome != "aborted":
            return None
        return _enum_or_unknown(AbortedBy, self.extra.get("aborted_by"))


def _enum_or_unknown(kind: type[AbortCause] | type[AbortedBy], value: Any) -> Any:
    try:
        return kind(value)
    except ValueError:
        return kind.UNKNOWN


#: The values of a trial row in trials.jsonl, in order (the first 14 TrialRecord fields).
LOG_TRIAL_COLUMNS: tuple[str, ...] = TrialRecord._fields[:14]


#: Fields every trial line must carry (the rest have defaults).
REQUIRED_TRIAL_FIELDS: tuple[str, ...] = (
    "trial_index",
    "trial_uid",
    "started_at",
    "ended_at",
    "speed",
    "delay_ms",
    "theta1_deg",
    "theta2_deg",
    "outcome",
    "outcome_source",
)


def has_value(value: Any) -> bool:
    """True for a number that exists: not None, not NaN (NO_VALUE)."""
    return value is not None and value == value  # NaN is the one value unequal to itself


#: How a value that does not exist is shown: in the window and in `sessions show`.
NO_VALUE_TEXT = "–"


def format_value(value: Any, spec: str) -> str:
    """`value` formatted with `spec` (e.g. ".2f"), or NO_VALUE_TEXT when it does not exist."""
    return format(value, spec) if has_value(value) else NO_VALUE_TEXT


def is_no_value(value: Any) -> bool:
    """None or NaN: how a value that does not exist comes in (null on disk, NaN in memory)."""
    return value is None or (isinstance(value, float) and value != value)


def check_trial_fields(
    *,
    speed: Any,
    delay_ms: Any,
    theta1_deg: Any,
    theta2_deg: Any,
    outcome: Any,
    outcome_source: Any,
    fitness: Any,
    reason: Any,
) -> list[str]:
    """Return the problems with one trial's values, in words (empty list when valid).

    ΔT and the angles may be "no value" (None or NaN: no strike happened), and so may the
    speed of an aborted trial (never launched); infinities, text and booleans never are.
    """
    problems = []
    for name, value, (low, high) in (
        ("speed", speed, SPEED_RANGE),
        ("delay_ms", delay_ms, DELAY_RANGE_MS),
        ("theta1_deg", theta1_deg, ANGLE_RANGE_DEG),
        ("theta2_deg", theta2_deg, ANGLE_RANGE_DEG),
    ):
        if is_no_value(value):
            if name == "speed" and outcome in ("hit", "miss"):
                problems.append(f"a {outcome} needs its speed (the ball was launched)")
        elif not _is_finite_number(value):
            problems.append(f"{name} must be a finite number or no value, not {brief(value)}")
        elif not low <= value <= high:
            problems.append(f"{name} {value!r:.30} is outside its range {low:g} to {high:g}")
    if fitness is not None and not _is_finite_number(fitness):
        problems.append(f"fitness must be a finite number or None, not {brief(fitness)}")
    elif fitness is not None and not FITNESS_RANGE[0] <= fitness <= FITNESS_RANGE[1]:
        problems.append(f"fitness {fitness!r:.30} is outside its range")
    if outcome not in OUTCOMES:
        problems.append(f"outcome must be one of {', '.join(OUTCOMES)}, not {brief(outcome)}")
    if outcome_source not in OUTCOME_SOURCES:
        problems.append(
            f"outcome_source must be one of {', '.join(OUTCOME_SOURCES)}, "
            f"not {brief(outcome_source)}"
        )
    if outcome_source == "none" and outcome != "aborted":
        problems.append("outcome_source 'none' is only for aborted trials; say who decided")
    if not is_clean_text(reason):
        problems.append("reason must be text (valid Unicode)")
    elif len(reason) > MAX_REASON_CHARS:
        problems.append(f"reason has {len(reason)} characters, more than {MAX_REASON_CHARS}")
    elif has_control_chars(reason, is_multiline=True):
        problems.append("reason holds control characters (terminal escapes?)")
    elif outcome == "aborted" and not reason.strip():
        problems.append("an aborted trial needs a reason")
    return problems


def brief(value: Any) -> str:
    """A short repr of any value for a message (a 100 MB string gives 60 characters)."""
    return _brief_repr.repr(value)


def has_control_chars(text: str, *, is_multiline: bool = False) -> bool:
    """True when `text` holds a control character (with `is_multiline`, tab, CR and LF do not
    count)."""
    return (_CONTROL if is_multiline else _ANY_CONTROL).search(text) is not None


def printable(text: Any, max_chars: int | None = None) -> str:
    """Text as it is shown (terminal, window): tab, CR and LF as spaces, other controls and
    direction marks as U+FFFD, cut to `max_chars` with "…"."""
    text = str(text) if not isinstance(text, str) else text
    if max_chars is not None and len(text) > max_chars:
        text = text[: max_chars - 1] + "…"
    if _NOT_SHOWN.search(text) is None:
        return text
    return _NOT_SHOWN.sub(lambda m: " " if m.group() in "\t\r\n" else "\ufffd", text)


def clean_reason(reason: str) -> str:
    """A reason as the writer saves it: controls other than tab, CR and LF become spaces, and
    it is cut to MAX_REASON_CHARS. A reason is words for people; a trial is never lost for
    them, so the writer cleans them rather than refusing the row."""
    cleaned = _CONTROL.sub(" ", reason)
    if len(cleaned) > MAX_REASON_CHARS:
        cleaned = cleaned[: MAX_REASON_CHARS - 1] + "…"
    return cleaned


def is_clean_text(value: Any) -> bool:
    """True for a str that can be written as UTF-8 (no lone surrogates from a bad paste)."""
    if not isinstance(value, str):
        return False
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _is_finite_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class SessionSummary:
    """One line of `SessionStore.list()`: enough to show a table without loading samples.

    `hit_rate` is hits / (hits + misses) over trials not discarded, or None without such trials.
    `is_open`: never closed; `is_active`: a live writer holds it right now (so `is_open and not
    is_active` means it needs recovery). `problems` block export; `warnings` do not.
    """

    session_id: str
    kind: str
    subject_id: str
    operator: str
    created_at: str
    n_trials: int
    n_hits: int
    n_misses: int
    n_aborted: int
    n_discarded: int
    hit_rate: float | None
    pilot: bool
    synthetic: bool
    is_open: bool
    is_active: bool
    problems: tuple[str, ...]
    warnings: tuple[str, ...]


@dataclass(frozen=True)
class LoadedSession:
    """A session read from disk. `meta` is None when session.json cannot be used.

    `torn_tail` holds the bytes of an unfinished last log line (a crash mid-append); they are not
    loaded as data. `torn_files` lists side files where earlier torn tails were set aside, and
    `orphan_samples` the sample files with no committed trial row.
    """

    session_id: str
    path: Path
    meta: SessionMeta | None
    trials: tuple[TrialRecord, ...]
    is_open: bool
    is_active: bool
    problems: tuple[str, ...]
    warnings: tuple[str, ...]
    torn_tail: bytes = b""
    torn_files: tuple[str, ...] = ()
    orphan_samples: tuple[str, ...] = ()
    closed_at: str | None = None

    @property
    def next_trial_index(self) -> int:
        return (self.trials[-1].trial_index + 1) if self.trials else 1

    def summary(self) -> SessionSummary:
        n_hits = n_misses = n_aborted = n_discarded = 0
        for t in self.trials:
            if t.discarded:
                n_discarded += 1
                continue
            if t.outcome == "hit":
                n_hits += 1
            elif t.outcome == "miss":
                n_misses += 1
            else:
                n_aborted += 1
        decided = n_hits + n_misses
        meta = self.meta
        return SessionSummary(
            session_id=self.session_id,
            kind=meta.kind if meta else "?",
            subject_id=meta.subject_id if meta else "",
            operator=meta.operator if meta else "",
            created_at=meta.created_at if meta else "",
            n_trials=len(self.trials),
            n_hits=n_hits,
            n_misses=n_misses,
            n_aborted=n_aborted,
            n_discarded=n_discarded,
            hit_rate=(n_hits / decided) if decided else None,
            pilot=meta.pilot if meta else False,
            synthetic=meta.synthetic if meta else False,
            is_open=self.is_open,
            is_active=self.is_active,
            problems=self.problems,
            warnings=self.warnings,
        )
