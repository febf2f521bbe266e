"""The "Human session" tab: start, resume or end a volunteer's session; the live robot drawing,
the colour bar, the trial state with its countdown, Hit/Miss labels and overrides, the trial
table, discard / re-record, and the session's v against ΔT scatter (Fig 4 style).

The teleop loop does the work on its own thread; this tab only sends requests and pulls
`TeleopSnapshot`s on the window's timer.

Over 800 lines on purpose: the tab's layout and the slots that answer it read together; its
parts that stand alone (drawing, strip, table, dialogs, the modal heartbeat) are modules
of their own, and the trial logic is in robota_gui.teleop.
"""

from __future__ import annotations

import logging
import math
import threading
from dataclasses import asdict, replace

from PySide6.QtCore import Qt
from PySide6.QtGui import QFont, QFontMetrics
from PySide6.QtWidgets import (
    QDialog,
    QFrame,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QMessageBox,
    QPushButton,
    QSizePolicy,
    QSplitter,
    QVBoxLayout,
    QWidget,
)

import robota_gui
from robota_gui.gui.modal_heartbeat import ModalHeartbeat
from robota_gui.gui.robot_view import RobotView
from robota_gui.gui.session_dialogs import NewSessionDialog, NewSessionRequest, ReasonDialog
from robota_gui.gui.settings_store import SettingsStore
from robota_gui.gui.speed_bar import SpeedBar, speed_colour
from robota_gui.gui.trial_table import SessionScatter, TrialTable, note_text
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
from robota_gui.services import AppServices
from robota_gui.storage import SessionMeta, SessionWriter, StorageError, new_session_id
from robota_gui.storage.records import format_value, has_value
from robota_gui.teleop import TELEOP_OWNER, SessionEndCause, TeleopSnapshot

log = logging.getLogger(__name__)

_STATE_WORDS = {
    "idle": ("No session", "#607d8b"),
    "armed": ("READY – launch!", "#2e7d32"),
    "launched": ("BALL IN FLIGHT", "#ef6c00"),
    "striking": ("STRIKING", "#1565c0"),
    "outcome": ("OUTCOME", "#6a1b9a"),
    "reset": ("RESETTING", "#546e7a"),
}


#: The banner's largest and smallest font (pixels): a long banner is set smaller, never cut.
_BANNER_PX, _BANNER_MIN_PX = 22, 11
#: Once the ball passed, a strike can only be a (late) miss: the banner no longer invites one.
BALL_PASSED_WORDS = "BALL PASSED"
BALL_PASSED_MESSAGE = "Too late to hit: the ball has passed. A strike now is saved as a late miss."
#: What the panel says after the operator disconnected the robot on purpose.
DISCONNECTED_MESSAGE = "The robot is disconnected: press Connect in the device bar to play."
#: A volunteer's first trials on the simulated robot: where its hits are (docs/simulator.md).
SIMULATOR_HINT = (
    "Hint: the simulated robot hits a fast ball (v 0.85 or more) with the racket at "
    f"θ1 ≈ {HITTING_THETA1_DEG:.1f}°, θ2 ≈ {HITTING_THETA2_DEG:.1f}° (the top of its reach), "
    "struck about 0.2–0.4 s after the launch; as it wears, later."
)
#: The same for a robot whose hitting pose the app does not know.
ROBOT_HINT = (
    "Hint: only fast launches reach the racket; aim, launch, and strike as the ball arrives. "
    "The pose of the first hit is shown here."
)


def banner_font_px(text: str, width: int, font: QFont) -> int:
    """The largest banner size, `_BANNER_MIN_PX` to `_BANNER_PX`, at which `text` fits in
    `width` pixels (a centred label cuts a wider text at both ends)."""
    probe = QFont(font)
    probe.setBold(True)
    for px in range(_BANNER_PX, _BANNER_MIN_PX, -1):
        probe.setPixelSize(px)
        if QFontMetrics(probe).horizontalAdvance(text) <= width:
            return px
    return _BANNER_MIN_PX


def _label_button_style(colour: str) -> str:
    return (
        f"QPushButton {{ background: {colour}; color: white; font-weight: bold;"
        " border-radius: 5px; padding: 6px; }"
        " QPushButton:disabled { background: #cfd8dc; color: #90a4ae; }"
    )


class HumanSessionTab(QWidget):
    """Built from `AppServices`; `refresh(snapshot)` is called by the window's timer."""

    def __init__(
        self,
        services: AppServices,
        settings: SettingsStore | None = None,
        parent: QWidget | None = None,
    ) -> None:
        super().__init__(parent)
        if services.teleop is None:
            raise ValueError("the Human session tab needs services.teleop")
        self.services = services
        self.teleop = services.teleop
        self.settings = settings or SettingsStore(None)
        self.writer: SessionWriter | None = None
        self._is_writer_seen = False  # the loop has reported our writer's session as running
        self._closing: list[threading.Thread] = []
        self._thread_problem = ""
        self.last_problem = ""
        #: Shown once the loop ended the session itself (its quota met), until the next one.
        self.ended_notice = ""
        #: Set when another window records into the sessions folder (see `set_read_only`).
        self.read_only_reason = ""
        #: Keeps the keyboard fresh while this tab's dialogs are up (the window shares its own).
        self.modal_heartbeat = ModalHeartbeat(services.keyboard)
        #: The robot link's phase, set by the window ("disconnected" after a Disconnect).
        self.link_phase = ""
        #: The speed the trial in flight was launched at (the input's level may move on).
        self.launch_speed: float | None = None
        self._build()
        self._last_state = ""
        self._banner_key: tuple = ()

    # ----- layout

    def _build(self) -> None:
        # Session box
        self.session_label = QLabel("No session. Start one for a volunteer, or practise.")
        self.session_label.setWordWrap(True)
        self.progress_label = QLabel("")
        self.progress_label.setStyleSheet("font-size: 15px; font-weight: bold;")
        self.new_button = QPushButton("New session…")
        self.new_button.clicked.connect(self._on_new)
        self.resume_button = QPushButton("Resume…")
        self.resume_button.clicked.connect(self._on_resume)
        self.practice_button = QPushButton("Practice (not saved)")
        self.practice_button.clicked.connect(self.start_practice)
        self.end_button = QPushButton("End session")
        self.end_button.clicked.connect(lambda: self.end_session(confirm=True))
        for b in (self.new_button, self.resume_button, self.practice_button, self.end_button):
            b.setFocusPolicy(Qt.FocusPolicy.NoFocus)  # Space is the launch key, not a click
        session_box = QGroupBox("Session")
        sl = QHBoxLayout(session_box)
        sl.addWidget(self.session_label, 1)
        sl.addWidget(self.progress_label)
        sl.addWidget(self.new_button)
        sl.addWidget(self.resume_button)
        sl.addWidget(self.practice_button)
        sl.addWidget(self.end_button)

        # Robot drawing and colour bar
        self.robot_view = RobotView()
        self.speed_bar = SpeedBar()
        self.speed_bar.setMinimumWidth(64)

        # Trial state panel
        self.state_label = QLabel("No session")
        self.state_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.state_label.setMinimumHeight(48)
        self.state_label.setStyleSheet(self._state_style("#607d8b"))
        self.message_label = QLabel("")
        self.message_label.setWordWrap(True)
        self.message_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        words_font = self.message_label.font()
        words_font.setPixelSize(14)
        self.message_label.setFont(words_font)
        # Room for three lines: a grid gives a wrapped label the height of one, so in a short
        # window why a trial stopped or was not recorded was cut off at the top and bottom.
        self.message_label.setMinimumHeight(3 * self.message_label.fontMetrics().lineSpacing())
        self.countdown_label = QLabel("")
        self.countdown_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.countdown_label.setStyleSheet("font-size: 26px; font-weight: bold; color: #37474f;")
        self.countdown_label.setMinimumHeight(40)
        self.speed_label = QLabel("")
        self.speed_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.aim_label = QLabel("")
        self.aim_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.aim_label.setWordWrap(True)  # the strike words are longer than the panel is wide
        self.hint_label = QLabel("")
        self.hint_label.setWordWrap(True)
        self.hint_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.hint_label.setStyleSheet(
            "color: #33691e; background: #f1f8e9; border-radius: 4px; padding: 3px;"
        )
        self.hint_label.setVisible(False)
        self.hit_button = QPushButton("Hit (H)")
        self.hit_button.setStyleSheet(_label_button_style("#1e63c6"))
        self.hit_button.clicked.connect(lambda: self._on_label("hit"))
        self.miss_button = QPushButton("Miss (M)")
        self.miss_button.setStyleSheet(_label_button_style("#d32f2f"))
        self.miss_button.clicked.connect(lambda: self._on_label("miss"))
        self.accept_button = QPushButton("Save now")
        self.accept_button.clicked.connect(self.teleop.accept_outcome)
        for b in (self.hit_button, self.miss_button, self.accept_button):
            b.setFocusPolicy(Qt.FocusPolicy.NoFocus)
            b.setMinimumHeight(36)
        state_box = QGroupBox("Trial")
        grid = QGridLayout(state_box)
        grid.addWidget(self.state_label, 0, 0, 1, 3)
        grid.addWidget(self.countdown_label, 1, 0, 1, 3)
        grid.addWidget(self.message_label, 2, 0, 1, 3)
        grid.addWidget(self.speed_label, 3, 0, 1, 3)
        grid.addWidget(self.aim_label, 4, 0, 1, 3)
        grid.addWidget(self.hit_button, 5, 0)
        grid.addWidget(self.miss_button, 5, 1)
        grid.addWidget(self.accept_button, 5, 2)
        grid.setRowStretch(6, 1)
        state_box.setMinimumWidth(300)
        state_box.setSizePolicy(QSizePolicy.Policy.Preferred, QSizePolicy.Policy.Expanding)

        # The hint goes under the drawing, which has height to spare; the trial panel has not.
        drawing = QVBoxLayout()
        drawing.setContentsMargins(0, 0, 0, 0)
        drawing.addWidget(self.robot_view, 1)
        drawing.addWidget(self.hint_label)
        live = QHBoxLayout()
        live.addLayout(drawing, 3)
        live.addWidget(self.speed_bar)
        live.addWidget(state_box, 1)
        live_frame = QFrame()
        live_frame.setLayout(live)

        # Table and scatter
        self.table = TrialTable()
        self.discard_button = QPushButton("Discard selected…")
        self.discard_button.clicked.connect(self._on_discard)
        self.rerecord_button = QPushButton("Re-record last…")
        self.rerecord_button.setToolTip(
            "Discard the last trial (with a reason) and play it again; the row is kept"
        )
        self.rerecord_button.clicked.connect(self._on_rerecord)
        for b in (self.discard_button, self.rerecord_button):
            b.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        table_box = QWidget()
        tl = QVBoxLayout(table_box)
        tl.setContentsMargins(0, 0, 0, 0)
        tl.addWidget(self.table, 1)
        # The note of the selected (else the last) trial in full: a narrow table cuts it.
        self.note_label = QLabel("")
        self.note_label.setWordWrap(True)
        self.note_label.setTextFormat(Qt.TextFormat.PlainText)
        self.note_label.setStyleSheet("color: #37474f;")
        tl.addWidget(self.note_label)
        self.table.selectionModel().selectionChanged.connect(lambda *_: self._show_note())
        buttons = QHBoxLayout()
        buttons.addWidget(self.discard_button)
        buttons.addWidget(self.rerecord_button)
        buttons.addStretch(1)
        tl.addLayout(buttons)
        self.scatter = SessionScatter()
        bottom = QSplitter(Qt.Orientation.Horizontal)
        bottom.addWidget(table_box)
        bottom.addWidget(self.scatter)
        bottom.setStretchFactor(0, 3)
        bottom.setStretchFactor(1, 2)
        self.splitter = QSplitter(Qt.Orientation.Vertical)
        self.splitter.addWidget(live_frame)
        self.splitter.addWidget(bottom)
        self.splitter.setStretchFactor(0, 3)
        self.splitter.setStretchFactor(1, 2)
        self.splitter.setObjectName("humanSplitter")

        self.problem_label = QLabel("")
        self.problem_label.setStyleSheet("color: #b71c1c; font-weight: bold;")
        self.problem_label.setWordWrap(True)
        self.problem_label.setVisible(False)
        layout = QVBoxLayout(self)
        layout.addWidget(session_box)
        layout.addWidget(self.problem_label)
        layout.addWidget(self.splitter, 1)

    @staticmethod
    def _state_style(colour: str, px: int = _BANNER_PX) -> str:
        return (
            f"background: {colour}; color: white; font-size: {px}px; font-weight: bold;"
            " border-radius: 8px; padding: 6px;"
        )

    def _message_words(self, snap: TeleopSnapshot) -> str:
        """The loop's message, except where the window knows better."""
        # (The loop's LINK_LOST_MESSAGE; matched on its words, the loop module is being split.)
        is_lost_words = "link is lost" in snap.message
        if is_lost_words and self.link_phase in ("disconnected", "failed"):
            # The operator disconnected on purpose (or a connect failed): nothing was lost.
            return DISCONNECTED_MESSAGE
        if snap.state == "launched" and snap.is_ball_passed and not snap.is_stop_latched:
            return BALL_PASSED_MESSAGE
        return snap.message

    def hint_words(self, snap: TeleopSnapshot) -> str:
        """A volunteer's hint while the session has no hit: where the simulated robot hits
        (or, on another robot, what to try); after a hit, the pose of the last one."""
        if not snap.is_session_active:
            return ""
        last_hit = next(
            (t for t in reversed(snap.trials) if t.outcome == "hit" and not t.discarded), None
        )
        if last_hit is not None:
            return (
                f"Last hit: v {format_value(last_hit.speed, '.2f')}, "
                f"θ1 {format_value(last_hit.theta1_deg, '.1f')}°, "
                f"θ2 {format_value(last_hit.theta2_deg, '.1f')}°, struck "
                f"{format_value(last_hit.delay_ms, '.0f')} ms after the launch."
            )
        return SIMULATOR_HINT if self.services.connection.simulator is not None else ROBOT_HINT

    def hint_pose(self, snap: TeleopSnapshot) -> tuple[float, float] | None:
        """The pose the hint points at: the last hit's, else the simulated robot's hitting
        pose (None on another robot before its first hit)."""
        for t in reversed(snap.trials):
            if t.outcome == "hit" and not t.discarded and has_value(t.theta1_deg):
                return (t.theta1_deg, t.theta2_deg)
        if self.services.connection.simulator is not None:
            return (HITTING_THETA1_DEG, HITTING_THETA2_DEG)
        return None

    def _show_note(self) -> None:
        trial = self.table.selected_trial() or (
            self.table.trials[-1] if self.table.trials else None
        )
        text = ""
        if trial is not None:
            note = note_text(trial)
            text = f"Trial {trial.trial_index}: {note}" if note else ""
        if self.note_label.text() != text:
            self.note_label.setText(text)

    def _modal(self, run):
        """`run()` (a modal dialog's exec) with the keyboard's heartbeat kept meanwhile."""
        with self.modal_heartbeat.active():
            return run()

    def _show_problem(self, text: str) -> None:
        self.last_problem = text
        self.problem_label.setText(text)
        self.problem_label.setVisible(bool(text))

    # ----- sessions

    def _unique_session_id(self, subject: str) -> str:
        # The store's one style ("20261225T153000Z-human-S07"), as every command names them.
        base = new_session_id("human", subject)
        store = self.services.store
        candidate, n = base, 1
        while store.exists(candidate):
            n += 1
            candidate = f"{base}-{n}"
        return candidate

    def _robot_identity(self) -> dict:
        robot = self.services.connection.robot
        identity = robot.identity if robot is not None else None
        return asdict(identity) if identity is not None else {}

    def set_read_only(self, reason: str) -> None:
        """Another window records into this sessions folder and drives the robot: no session
        can be started, resumed or practised here."""
        self.read_only_reason = reason
        self._show_problem(reason)
        for button in (self.new_button, self.resume_button, self.practice_button):
            button.setEnabled(False)
            button.setToolTip(reason)

    def _check_can_start(self) -> bool:
        if self.read_only_reason:
            self._show_problem(self.read_only_reason)
            return False
        owner = self.services.arbiter.owner
        if owner is not None and owner != TELEOP_OWNER:
            self._show_problem(f"The robot is being driven by {owner}; stop it there first.")
            return False
        if self.writer is not None or self.teleop.snapshot().is_session_active:
            self._show_problem("A session is running; end it first.")
            return False
        return True

    def _apply_play_options(self, speed_mode: str, trigger: str, review_s: float) -> None:
        self.teleop.set_settings(
            replace(
                self.teleop.settings,
                speed_mode=speed_mode,
                strike_trigger=trigger,
                review_ms=review_s * 1000.0,
            )
        )

    def start_new_session(self, request: NewSessionRequest) -> SessionWriter | None:
        """Create the session on disk and arm its first trial; None (and a problem shown) when
        it cannot start."""
        if not self._check_can_start():
            return None
        try:
            meta = SessionMeta(
                session_id=self._unique_session_id(request.subject_id),
                kind="human",
                operator=request.operator,
                subject_id=request.subject_id,
                pilot=request.is_pilot,
                notes=request.notes,
                app_version=robota_gui.__version__,
                robot=self._robot_identity(),
                config=self.services.config.as_dict(),
                extra={
                    "quota": request.quota,
                    "speed_mode": request.speed_mode,
                    "strike_trigger": request.strike_trigger,
                    "review_s": request.review_s,
                    "control_hz": self.teleop.settings.control_hz,
                },
            )
            writer = self.services.session_writers.create(meta)
        except StorageError as exc:
            self._show_problem(f"The session could not be created: {exc}")
            return None
        self._apply_play_options(request.speed_mode, request.strike_trigger, request.review_s)
        try:
            self.teleop.start_session(writer, request.quota)
        except Exception as exc:  # the arbiter refused (a race with the learner)
            writer.release()
            self._show_problem(str(exc))
            return None
        self.writer = writer
        self.ended_notice = ""
        self.settings.operator = request.operator
        self._show_problem("")
        log.info(
            "session %s started: subject %s, operator %s, quota %d%s",
            writer.session_id,
            request.subject_id,
            request.operator or "-",
            request.quota,
            " (pilot)" if request.is_pilot else "",
        )
        return writer

    def resume_session(self, session_id: str) -> SessionWriter | None:
        """Reopen an unclosed session (recovering it first) and continue its trials."""
        if not self._check_can_start():
            return None
        store = self.services.store
        try:
            writer = self.services.session_writers.resume(session_id)
            loaded = store.load(session_id)
        except StorageError as exc:
            self._show_problem(f"The session could not be resumed: {exc}")
            return None
        extra = dict(writer.meta.extra)
        quota = int(extra.get("quota", self.services.config.teleop.trial_quota) or 20)
        self._apply_play_options(
            str(extra.get("speed_mode", "direct")),
            str(extra.get("strike_trigger", "auto")),
            float(extra.get("review_s", 1.5)),
        )
        try:
            self.teleop.start_session(writer, quota, previous=loaded.trials)
        except Exception as exc:
            writer.release()
            self._show_problem(str(exc))
            return None
        self.writer = writer
        self.ended_notice = ""
        self._show_problem("")
        log.info("session %s resumed after trial %d", session_id, len(loaded.trials))
        return writer

    def start_practice(self) -> None:
        if not self._check_can_start():
            return
        try:
            self.teleop.start_session(None, self.services.config.teleop.trial_quota)
        except Exception as exc:
            self._show_problem(str(exc))
            return
        self.ended_notice = ""
        self._show_problem("")

    def end_session(self, *, confirm: bool = True) -> bool:
        snap = self.teleop.snapshot()
        if not snap.is_session_active and self.writer is None:
            return False
        if confirm:
            left = max(snap.quota - snap.n_valid, 0)
            text = "End this session now?"
            if snap.is_mid_trial:
                text += " The trial in progress will be saved as aborted."
            if left and not snap.is_practice:
                text += f" {left} trial(s) of the quota are still to play."
            answer = self._modal(
                lambda: QMessageBox.question(
                    self,
                    "End session",
                    text,
                    QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No,
                    QMessageBox.StandardButton.No,
                )
            )
            if answer != QMessageBox.StandardButton.Yes:
                return False
        self._close_writer(end_loop_session=True, wait=False)
        return True

    def _close_writer(
        self,
        *,
        keep_open: bool = False,
        end_loop_session: bool = False,
        wait: bool = True,
        cause: SessionEndCause = SessionEndCause.OPERATOR,
        why: str = "",
    ) -> None:
        """Let go of the session's writer. With `wait=False` the saving (waiting for the last
        trial, appending the close record, fsync) runs on a thread: the GUI never blocks on it.
        `why` says, for the log, why the loop ended a session by itself."""
        writer, self.writer = self.writer, None
        why = cause.value if end_loop_session else why
        self._is_writer_seen = False
        # Queued now, on this thread, so a session started next is not the one ended.
        ended = self.teleop.end_session(wait=False, cause=cause) if end_loop_session else None

        def finish() -> None:
            if ended is not None:
                ended.wait(5.0)
            if writer is None:
                return
            try:
                if keep_open:
                    writer.release()
                else:
                    writer.close()
            except StorageError as exc:
                self._thread_problem = f"Closing the session failed: {exc}"
                log.error("session %s: closing it failed: %s", writer.session_id, exc)
                return
            how = "left open, to be resumed" if keep_open else "closed"
            log.info("session %s ended (%s): %s", writer.session_id, why or "-", how)

        if wait:
            finish()
            if self._thread_problem:
                self._show_problem(self._thread_problem)
                self._thread_problem = ""
            return
        thread = threading.Thread(target=finish, name="session-close")
        self._closing.append(thread)
        thread.start()

    def running_work(self) -> list[str]:
        """What closing the window would end, in words for its confirmation ([] for nothing)."""
        snap = self.teleop.snapshot()
        if self.writer is None or not snap.is_session_active:
            return []
        meta = self.writer.meta
        text = (
            f"The session {meta.session_id} (volunteer {meta.subject_id or '?'}) is running: "
            f"{snap.n_valid} of {snap.quota} trials played"
        )
        left = max(snap.quota - snap.n_valid, 0)
        if left:
            text += f", {left} trial(s) of the quota are still to play"
        work = [text + "."]
        if snap.is_mid_trial:
            work.append("A trial is in progress: it will be saved as aborted (window closed).")
        return work

    def shutdown(self, *, keep_session_open: bool = False) -> None:
        """The window is closing: the trial in progress is saved as aborted because the window
        closed, and the session is closed cleanly, unless `keep_session_open` (the operator
        chose to resume it later), which leaves it open for the resume offer."""
        # First, before anything else can hold the GUI thread: a late end would let the
        # keyboard's heartbeat lapse and record the trial as an input fault instead.
        snap = self.teleop.snapshot()
        if snap.is_session_active or self.writer is not None:
            self._close_writer(
                keep_open=keep_session_open,
                end_loop_session=snap.is_session_active,
                cause=SessionEndCause.WINDOW_CLOSED,
            )
        for thread in self._closing:
            thread.join(10.0)
        self.modal_heartbeat.close()

    # ----- labels, discards

    def _on_label(self, outcome: str) -> None:
        snap = self.teleop.snapshot()
        if snap.pending_outcome is not None and outcome != snap.pending_outcome:
            self.teleop.hold_review()
            dialog = ReasonDialog(
                "Override the sensor",
                f"The hit sensor says {snap.pending_outcome}. Why is it {outcome}?",
                self,
            )
            if self._modal(dialog.exec) == QDialog.DialogCode.Accepted:
                self.teleop.label(outcome, dialog.reason)
            else:
                self.teleop.accept_outcome()
            return
        self.teleop.label(outcome)

    def override(self, outcome: str, reason: str) -> None:
        """Label the trial under review (an override of the sensor needs `reason`)."""
        self.teleop.label(outcome, reason)

    def discard_trial(self, trial_index: int, reason: str) -> str:
        """Flag a trial discarded; returns '' or the problem in words."""
        try:
            if self.writer is not None:
                self.teleop.discard(trial_index, reason).result(timeout=5.0)
            else:
                raise StorageError("there is no live session to discard from")
        except (StorageError, TimeoutError) as exc:
            self._show_problem(f"Not discarded: {exc}")
            return str(exc)
        self._show_problem("")
        return ""

    def _on_discard(self) -> None:
        trial = self.table.selected_trial()
        if trial is None:
            self._show_problem("Select a trial in the table first.")
            return
        if trial.discarded:
            self._show_problem(f"Trial {trial.trial_index} is already discarded.")
            return
        dialog = ReasonDialog(
            "Discard trial",
            f"Discard trial {trial.trial_index}? It stays in the file, flagged with your reason.",
            self,
        )
        if self._modal(dialog.exec) == QDialog.DialogCode.Accepted:
            self.discard_trial(trial.trial_index, dialog.reason)

    def _on_rerecord(self) -> None:
        trials = [t for t in self.teleop.snapshot().trials if not t.discarded]
        if not trials:
            self._show_problem("There is no trial to re-record.")
            return
        last = trials[-1]
        dialog = ReasonDialog(
            "Re-record trial",
            f"Discard trial {last.trial_index} and play it again? Why?",
            self,
        )
        if self._modal(dialog.exec) == QDialog.DialogCode.Accepted:
            self.discard_trial(last.trial_index, f"re-record: {dialog.reason}")

    # ----- resume dialog

    def _on_new(self) -> None:
        if not self._check_can_start():
            return
        dialog = NewSessionDialog(
            self,
            operator=self.settings.operator,
            quota=self.services.config.teleop.trial_quota,
        )
        if self._modal(dialog.exec) == QDialog.DialogCode.Accepted:
            self.start_new_session(dialog.request())

    def resumable(self) -> list:
        if self.read_only_reason:
            return []
        try:
            return [
                s for s in self.services.store.unclosed() if s.kind == "human" and not s.is_active
            ]
        except StorageError as exc:
            self._show_problem(f"The sessions folder cannot be read: {exc}")
            return []

    def _on_resume(self) -> None:
        from PySide6.QtWidgets import QInputDialog

        options = self.resumable()
        if not options:
            self._modal(
                lambda: QMessageBox.information(
                    self, "Resume", "There is no unclosed human session."
                )
            )
            return
        labels = [f"{s.session_id} – {s.subject_id or '?'} – {s.n_trials} trials" for s in options]
        choice, ok = self._modal(
            lambda: QInputDialog.getItem(self, "Resume", "Session to resume:", labels, 0, False)
        )
        if ok:
            self.resume_session(options[labels.index(choice)].session_id)

    # ----- the timer

    def how_to_strike(self, snap: TeleopSnapshot) -> str:
        """The strike in the words of the device in hand (the README says the same)."""
        if snap.strike_trigger == "deflection":
            return "push the stick to strike"
        keyboard = self.services.keyboard
        if self.teleop.active_input is keyboard:
            launch = " or ".join(keyboard.bindings.launch) or "launch"
            return f"press {launch} again to strike (the arrows only aim)"
        return "press the launch button again to strike"

    def refresh(self, snap: TeleopSnapshot) -> None:
        if self.writer is not None and getattr(self.writer, "is_orphaned", False):
            # The control core died and was started again: its trials up to the crash are on
            # disk and the session is open there; the new core never held this writer.
            meta, self.writer = self.writer.meta, None
            self._is_writer_seen = False
            self._show_problem(
                f"The control core stopped and was started again. Session {meta.session_id} "
                f"(volunteer {meta.subject_id or '?'}) is saved up to its last trial and stays "
                "open: press Resume… to go on with it."
            )
        # The loop ended the session itself (quota met, saving failed): let go of the writer.
        # Only once the loop had taken it up: a snapshot from before the start says idle too.
        if self.writer is not None and snap.session_id == self.writer.session_id:
            self._is_writer_seen = True
        if self.writer is not None and self._is_writer_seen and snap.session_id is None:
            meta = self.writer.meta
            is_done = bool(snap.quota and snap.n_valid >= snap.quota)
            why = snap.last_error or ("the quota is reached" if is_done else "the loop ended it")
            self._close_writer(keep_open=bool(snap.last_error), wait=False, why=why)
            if snap.last_error:
                self._show_problem(snap.last_error)
            elif snap.quota and snap.n_valid >= snap.quota:
                n_hits = sum(1 for t in snap.trials if t.outcome == "hit" and not t.discarded)
                self.ended_notice = (
                    f"<b>Session {meta.session_id} complete</b>: the quota of {snap.quota} "
                    f"trials is reached ({n_hits} hit{'' if n_hits == 1 else 's'}). It is closed "
                    "and saved; start a new session for the next volunteer."
                )
        if self._thread_problem:
            self._show_problem(self._thread_problem)
            self._thread_problem = ""
        self.robot_view.set_state(snap.robot_state)
        show_aim = snap.is_session_active and snap.state in ("armed", "launched")
        self.robot_view.set_aim((snap.aim_theta1_deg, snap.aim_theta2_deg) if show_aim else None)
        self.speed_bar.set_speed(snap.speed)
        words, colour = _STATE_WORDS.get(snap.state, (snap.state, "#607d8b"))
        if snap.is_stop_latched:
            words, colour = "STOPPED", "#b71c1c"
        elif snap.state == "launched" and snap.is_ball_passed:
            # Only a (late) miss is possible now: say so, invite nothing.
            words, colour = BALL_PASSED_WORDS, "#ad1457"
        elif snap.state == "outcome" and snap.is_label_needed:
            words = "LABEL: HIT or MISS?"
        elif snap.state == "outcome" and snap.pending_outcome:
            words = f"SENSOR: {snap.pending_outcome.upper()}"
        elif snap.state == "reset" and snap.trials:
            last = snap.trials[-1]
            words = last.outcome.upper()
            colour = {"hit": "#1e63c6", "miss": "#d32f2f"}.get(last.outcome, "#616161")
        # Sized to fit: a centred banner wider than the panel was cut at both ends.
        width = max(self.state_label.contentsRect().width() - 16, 40)
        key = (words, colour, width)
        if key != self._banner_key or snap.state != self._last_state:
            px = banner_font_px(words, width, self.state_label.font())
            self.state_label.setText(words)
            self.state_label.setStyleSheet(self._state_style(colour, px))
            self._last_state, self._banner_key = snap.state, key
        self.message_label.setText(self._message_words(snap))
        if snap.state in ("launched", "striking") and snap.since_launch_s is not None:
            # The clock the volunteer plays against: ΔT is the time from launch to the strike.
            self.countdown_label.setText(f"+{snap.since_launch_s * 1000:.0f} ms")
        elif snap.countdown_s is not None and math.isfinite(snap.countdown_s):
            self.countdown_label.setText(f"saving in {snap.countdown_s:0.1f} s")
        else:
            self.countdown_label.setText("")
        # In flight the panel shows the speed launched at; the level set meanwhile is the next.
        if snap.is_mid_trial and snap.state != "armed":
            if self.launch_speed is None:
                self.launch_speed = snap.speed
        else:
            self.launch_speed = None
        c = speed_colour(snap.speed)
        if self.launch_speed is not None:
            lc = speed_colour(self.launch_speed)
            text = f"launched at v = <b style='color:{lc.name()}'>{self.launch_speed:.2f}</b>"
            if abs(snap.speed - self.launch_speed) >= 0.005:
                text += f" · next v = <b style='color:{c.name()}'>{snap.speed:.2f}</b>"
        else:
            text = f"launch speed v = <b style='color:{c.name()}'>{snap.speed:.2f}</b>"
        self.speed_label.setText(text)
        hint = self.hint_words(snap)
        self.robot_view.set_target(self.hint_pose(snap) if hint else None)
        if self.hint_label.text() != hint:
            self.hint_label.setText(hint)
            self.hint_label.setVisible(bool(hint))
        # Once the ball passed no strike is invited: it could only be a late miss.
        is_passed = snap.state == "launched" and snap.is_ball_passed
        how = "" if is_passed else self.how_to_strike(snap)
        self.aim_label.setText(
            f"aim θ1 {snap.aim_theta1_deg:.1f}°, θ2 {snap.aim_theta2_deg:.1f}°<br>"
            f"<span style='color:#607d8b'>{how}</span>"
        )
        reviewing = snap.state == "outcome" and (
            snap.is_label_needed or snap.pending_outcome is not None
        )
        self.hit_button.setEnabled(reviewing)
        self.miss_button.setEnabled(reviewing)
        self.accept_button.setEnabled(snap.pending_outcome is not None and reviewing)
        active = snap.is_session_active
        self.new_button.setEnabled(not active and not self.read_only_reason)
        self.resume_button.setEnabled(not active and not self.read_only_reason)
        self.practice_button.setEnabled(not active and not self.read_only_reason)
        self.end_button.setEnabled(active or self.writer is not None)
        # Only with a trial to act on: a session's first moments have none.
        has_kept = any(not t.discarded for t in snap.trials)
        self.discard_button.setEnabled(self.writer is not None and has_kept)
        self.rerecord_button.setEnabled(
            self.writer is not None and has_kept and not snap.is_mid_trial
        )
        if snap.session_id is not None and self.writer is not None:
            meta = self.writer.meta
            self.session_label.setText(
                f"<b>{meta.session_id}</b> · volunteer {meta.subject_id or '?'} · operator "
                f"{meta.operator or '?'}{' · PILOT' if meta.pilot else ''}"
            )
        elif snap.is_practice:
            self.session_label.setText("<b>Practice</b>: trials are not saved.")
        elif self.ended_notice:
            self.session_label.setText(self.ended_notice)
        elif snap.trials:
            self.session_label.setText("Session ended. Start a new one, or resume.")
        else:
            self.session_label.setText("No session. Start one for a volunteer, or practise.")
        n_hits = sum(1 for t in snap.trials if t.outcome == "hit" and not t.discarded)
        self.progress_label.setText(
            f"{snap.n_valid} / {snap.quota} trials · {n_hits} hits" if active else ""
        )
        self.table.set_trials(snap.trials)
        self.scatter.set_trials(snap.trials)
        self._show_note()
