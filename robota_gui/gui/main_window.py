"""The main window: the device bar and the latched STOP on top, the Human session / Robot learns
/ Data / Experiments tabs, and a status bar with the control-loop rate and latency.

Tabs are built from `AppServices`; a tab whose module is not there yet is a placeholder. A tab
may define `shutdown()`, called when the window closes, and `running_work()` (or `is_busy`),
named by the close confirmation. The window claims its sessions folder; a second window on a
held folder opens read-only.
"""

from __future__ import annotations

import enum
import importlib
import logging

from PySide6.QtCore import QPoint, QRect, QSize, Qt, QTimer
from PySide6.QtGui import QCloseEvent, QGuiApplication, QKeySequence, QShortcut
from PySide6.QtWidgets import (
    QApplication,
    QHBoxLayout,
    QLabel,
    QMainWindow,
    QMessageBox,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from robota_gui.gui.device_bar import DeviceBar
from robota_gui.gui.human_session_tab import HumanSessionTab
from robota_gui.gui.key_bindings_editor import SETTINGS_KEY as KEY_BINDINGS_SETTING
from robota_gui.gui.key_bindings_editor import bindings_from_text
from robota_gui.gui.keyboard_filter import KeyboardFilter
from robota_gui.gui.log_view import LogView, QtLogHandler
from robota_gui.gui.modal_heartbeat import ModalHeartbeat
from robota_gui.gui.remembered_fields import field_values, from_text, set_field_values, to_text
from robota_gui.gui.robot_watcher import RobotWatcher
from robota_gui.gui.settings_store import SettingsStore
from robota_gui.gui.stop_control import StopControl
from robota_gui.logging_setup import installed_log_path
from robota_gui.services import AppServices
from robota_gui.storage.folder_claim import SessionsFolderClaim
from robota_gui.teleop import TeleopLoop

log = logging.getLogger(__name__)

#: Tabs written by other areas: (title, module, class). Each is built as cls(services).
OTHER_TABS = (
    ("Robot learns", "robota_gui.gui.learn_tab", "LearnTab"),
    ("Data", "robota_gui.gui.data_tab", "DataTab"),
    ("Experiments", "robota_gui.gui.experiments_tab", "ExperimentsTab"),
)
REFRESH_HZ = 30
#: The first-start size (less on a smaller screen).
DEFAULT_SIZE = QSize(1320, 860)
#: Room left around a window fitted to its screen: the frame and a taskbar.
_SCREEN_MARGIN = QSize(20, 40)


class CloseChoice(enum.StrEnum):
    """The operator's answer to the close confirmation."""

    END_AND_QUIT = "End session and quit"
    QUIT_RESUME_LATER = "Quit, resume later"
    QUIT = "Quit"
    CANCEL = "Cancel"


def build_tab(services: AppServices, title: str, module_name: str, class_name: str) -> QWidget:
    """The tab, or a placeholder label while its module does not exist yet."""
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name != module_name:
            raise
        label = QLabel(f"{title}: not available in this build yet.")
        label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        label.setObjectName(f"placeholder:{module_name}")
        return label
    return getattr(module, class_name)(services)


def fitted_size(room: QSize) -> QSize:
    """`DEFAULT_SIZE`, or less where the screen's free room is smaller."""
    return DEFAULT_SIZE.boundedTo(room - _SCREEN_MARGIN)


def placed_geometry(saved: QRect | None, saved_room: QSize | None, room: QRect) -> QRect:
    """Where the window opens in the screen's free `room`: the `saved` geometry (None: a
    first start) kept inside it. A window that filled a smaller screen when it was saved
    (`saved_room`, e.g. 1024 x 768) grows back to the default size on a larger one, instead of
    reopening small; on a smaller screen it shrinks to fit, and it is never placed off it."""
    fit = fitted_size(room.size())
    if saved is None or not saved.isValid():
        size = fit
    else:
        size = QSize(saved.size())
        if saved_room is not None and saved_room.isValid():
            # "Filled": within the margin of the room it was fitted to.
            if room.width() > saved_room.width() and size.width() >= (
                saved_room.width() - 2 * _SCREEN_MARGIN.width()
            ):
                size.setWidth(max(size.width(), fit.width()))
            if room.height() > saved_room.height() and size.height() >= (
                saved_room.height() - 2 * _SCREEN_MARGIN.height()
            ):
                size.setHeight(max(size.height(), fit.height()))
    size = size.boundedTo(room.size() - QSize(0, _SCREEN_MARGIN.height() // 2))
    if saved is None or not saved.isValid() or not room.intersects(QRect(saved.topLeft(), size)):
        top_left = room.center() - QPoint(size.width() // 2, size.height() // 2)
    else:
        top_left = saved.topLeft()
    # Wholly inside the room: the title bar and the STOP button always reachable.
    x = min(max(top_left.x(), room.left()), room.right() + 1 - size.width())
    y = min(max(top_left.y(), room.top()), room.bottom() + 1 - size.height())
    return QRect(QPoint(x, y), size)


class MainWindow(QMainWindow):
    def __init__(self, services: AppServices, *, connect_on_start: bool = True) -> None:
        super().__init__()
        self._is_closed = False
        self.services = services
        if services.teleop is None:
            services.teleop = TeleopLoop(
                services.connection,
                [services.keyboard] + ([services.joystick] if services.joystick else []),
                arbiter=services.arbiter,
            )
            services.teleop.start()
        self.teleop = services.teleop
        # One window records into a sessions folder at a time; a second one is for viewing.
        self.folder_claim = SessionsFolderClaim.try_claim(services.store.root)
        #: Why this window only views the sessions ("" when it records).
        self.read_only_reason = ""
        if self.folder_claim is None:
            holder = SessionsFolderClaim.holder(services.store.root)
            self.read_only_reason = (
                f"Another Robota Workbench ({holder.words()}) is using the sessions folder "
                f"{services.store.root}."
            )
        self.settings = SettingsStore(services.settings_path)
        self.watcher = RobotWatcher(services.connection)
        self.setWindowTitle("Robota Workbench")
        #: Keeps the keyboard fresh while a modal dialog holds the GUI thread.
        self.modal_heartbeat = ModalHeartbeat(services.keyboard)
        self._fit_default_size()

        self.device_bar = DeviceBar(services, self.watcher, self.settings)
        self.stop_control = StopControl(self.teleop)
        self.device_bar.modal_heartbeat = self.modal_heartbeat
        self.stop_control.modal_heartbeat = self.modal_heartbeat
        top = QHBoxLayout()
        top.setContentsMargins(6, 6, 6, 0)
        top.addWidget(self.device_bar, 1)
        top.addWidget(self.stop_control)

        self.tabs = QTabWidget()
        self.human_tab = HumanSessionTab(services, self.settings)
        self.human_tab.modal_heartbeat = self.modal_heartbeat
        self.tabs.addTab(self.human_tab, "Human session")
        for title, module_name, class_name in OTHER_TABS:
            tab = build_tab(services, title, module_name, class_name)
            if hasattr(tab, "remembered_fields"):
                values = from_text(self.settings.text_value(f"tabs/{class_name}"))
                set_field_values(tab.remembered_fields(), values)
            self.tabs.addTab(tab, title)
        central = QWidget()
        layout = QVBoxLayout(central)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addLayout(top)
        layout.addWidget(self.tabs, 1)
        self.setCentralWidget(central)

        # Records from every thread reach the window; errors are raised to the status bar.
        self.log_handler = QtLogHandler()
        self.log_handler.relay.record_logged.connect(self._on_record_logged)
        self.log_handler.install()
        self.log_view: LogView | None = None
        self._build_menu()
        self.loop_label = QLabel("loop – Hz")
        self.latency_label = QLabel("latency –")
        self.owner_label = QLabel("")
        # Fixed widths: a label that changes size at 30 Hz would re-lay out the whole window.
        self.loop_label.setFixedWidth(150)
        self.latency_label.setFixedWidth(170)
        self.owner_label.setFixedWidth(200)
        status = self.statusBar()
        status.addPermanentWidget(self.owner_label)
        status.addPermanentWidget(self.loop_label)
        status.addPermanentWidget(self.latency_label)
        if services.problems:
            status.showMessage(" ".join(services.problems))

        # The keyboard feeds the teleop loop from every widget of the app; Esc is the STOP.
        self.keyboard_filter = KeyboardFilter(services.keyboard, self)
        app = QApplication.instance()
        self.keyboard_filter.install(app if app is not None else self)
        self.device_bar.keyboard_filter = self.keyboard_filter
        services.keyboard.bindings = bindings_from_text(
            self.settings.text_value(KEY_BINDINGS_SETTING), services.keyboard.bindings
        )
        # While a text field has focus the filter lets Esc through; the STOP must still work.
        self.stop_shortcut = QShortcut(QKeySequence(Qt.Key.Key_Escape), self)
        self.stop_shortcut.setContext(Qt.ShortcutContext.ApplicationShortcut)
        self.stop_shortcut.activated.connect(lambda: self.stop_control.press("Esc key"))

        self._restore_geometry()
        state = self.settings.window_state()
        if state is not None:
            self.restoreState(state)
        # The splitter is restored once the window is laid out (before, Qt re-divides it).
        self._splitter_state = self.settings.get("window/human_splitter")
        self.tabs.setCurrentIndex(self.settings.int_value("window/tab", 0))

        self.timer = QTimer(self)
        self.timer.setInterval(int(1000 / REFRESH_HZ))
        self.timer.timeout.connect(self.refresh)
        self.timer.start()
        self.read_only_box: QMessageBox | None = None
        if self.read_only_reason:
            self._go_read_only()
        self.resume_box: QMessageBox | None = None
        self._is_closed = False
        #: False: close without the confirmation (a signal; a test harness closing its windows).
        self.is_close_asked = True
        self.n_refreshes = 0  # timer ticks served (shows the GUI thread is alive)
        # A read-only window never opens the robot: the recording window drives it.
        if connect_on_start and not self.read_only_reason:
            self.device_bar.connect_robot(services.connection.port)
        QTimer.singleShot(0, self.offer_resume)

    def _build_menu(self) -> None:
        menu = self.menuBar().addMenu("&File")
        folder = menu.addAction("Sessions folder…")
        folder.triggered.connect(self._on_sessions_folder)
        menu.addSeparator()
        quit_action = menu.addAction("Quit")
        quit_action.setShortcut(QKeySequence.StandardKey.Quit)
        quit_action.triggered.connect(self.close)
        help_menu = self.menuBar().addMenu("&Help")
        help_menu.addAction("Show log").triggered.connect(self.show_log)
        help_menu.addAction("About Robota Workbench").triggered.connect(self.show_about)

    def about_text(self) -> str:
        from robota_gui import __version__

        path = installed_log_path()
        where = str(path) if path else "none (the log file could not be opened)"
        return (
            f"<b>Robota Workbench</b> {__version__}<br>Teleoperation, MultiDonut learning and "
            "analysis for the Robota set-up (<i>Learning from Failed Demonstrations in "
            f"Unreliable Systems</i>).<br><br>Log file: {where}<br>"
            f"Sessions folder: {self.services.store.root}"
        )

    def show_about(self) -> QMessageBox:
        box = QMessageBox(QMessageBox.Icon.Information, "About Robota Workbench", "", parent=self)
        box.setTextFormat(Qt.TextFormat.RichText)
        box.setText(self.about_text())
        box.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        box.open()
        return box

    def show_log(self) -> LogView:
        if self.log_view is None:
            self.log_view = LogView(self.log_handler, installed_log_path(), self)
        self.log_view.show()
        self.log_view.raise_()
        return self.log_view

    def _on_record_logged(self, level: int, _line: str, message: str) -> None:
        if level >= logging.ERROR and not self._is_closed:
            first = message.splitlines()[0] if message else ""
            self.statusBar().showMessage(f"Error: {first} (Help > Show log)", 30000)

    def _on_sessions_folder(self) -> None:
        from PySide6.QtWidgets import QFileDialog

        current = str(self.services.store.root)
        with self.modal_heartbeat.active():
            chosen = QFileDialog.getExistingDirectory(self, "Sessions folder", current)
        if chosen:
            self.set_sessions_folder(chosen)

    def set_sessions_folder(self, folder: str) -> None:
        """Remember `folder` for the sessions; used from the next start (the open store and a
        running session keep theirs)."""
        self.settings.sessions_folder = folder
        self.settings.sync()
        self.statusBar().showMessage(
            f"Sessions will be kept in {folder} from the next start.", 10000
        )

    # ----- start-up

    def _go_read_only(self) -> None:
        """Another window records into this folder: this one views and exports, and says so
        (non-modal, with a way out)."""
        words = self.read_only_reason + (
            " This window only views and exports sessions: recording, resuming, demo data, "
            "learning runs and experiments are off here, so the two windows never write the "
            "same sessions."
        )
        self.human_tab.set_read_only(words)
        self.device_bar.set_read_only(
            "This window is read-only: the window that records into the sessions folder "
            "drives the robot."
        )
        for i in range(self.tabs.count()):
            tab = self.tabs.widget(i)
            set_read_only = getattr(tab, "set_read_only", None)
            if tab is self.human_tab:
                continue
            if callable(set_read_only):
                set_read_only(words)
            elif self.tabs.tabText(i) in ("Robot learns", "Experiments"):
                # Their runs write sessions: shown, but nothing can be started.
                tab.setEnabled(False)
                self.tabs.setTabToolTip(i, words)
        self.setWindowTitle("Robota Workbench – read-only (another window records)")
        self.statusBar().showMessage("Read-only: another window records into this sessions folder.")
        box = QMessageBox(self)
        box.setIcon(QMessageBox.Icon.Information)
        box.setWindowTitle("Sessions folder in use")
        box.setText(self.read_only_reason)
        box.setInformativeText(
            "Open it read-only here to view and export sessions, or quit and use the other "
            "window (or choose another sessions folder in File › Sessions folder…)."
        )
        box.addButton("View read-only", QMessageBox.ButtonRole.AcceptRole)
        quit_button = box.addButton("Quit", QMessageBox.ButtonRole.RejectRole)

        def on_click(button) -> None:
            if button is quit_button:
                QTimer.singleShot(0, self.close)
            self.read_only_box = None

        box.buttonClicked.connect(on_click)
        self.read_only_box = box
        QTimer.singleShot(0, box, box.open)  # once the window is up (never for a deleted box)

    def offer_resume(self) -> QMessageBox | None:
        """Offer the newest unclosed human session for resume (a crash or a kill left it
        open). Non-modal: the operator may ignore it."""
        if self.read_only_reason:
            return None  # the sessions belong to the other window
        options = self.human_tab.resumable()
        if not options or self._is_closed:
            return None
        newest = max(options, key=lambda s: s.created_at)
        box = QMessageBox(self)
        box.setIcon(QMessageBox.Icon.Question)
        box.setWindowTitle("Resume session?")
        box.setText(
            f"Session {newest.session_id} (volunteer {newest.subject_id or '?'}) was not "
            f"closed. It holds {newest.n_trials} saved trial(s). Resume it?"
        )
        if len(options) > 1:
            box.setInformativeText(
                f"{len(options) - 1} other unclosed session(s) are listed under Resume…."
            )
        resume = box.addButton("Resume", QMessageBox.ButtonRole.AcceptRole)
        later = box.addButton("Not now", QMessageBox.ButtonRole.RejectRole)
        box.setDefaultButton(resume)
        box.setProperty("session_id", newest.session_id)

        def on_click(button) -> None:
            if button is resume:
                self.human_tab.resume_session(newest.session_id)
            self.resume_box = None

        box.buttonClicked.connect(on_click)
        del later
        self.resume_box = box
        box.open()
        return box

    # ----- the timer

    def refresh(self) -> None:
        self.n_refreshes += 1
        self.modal_heartbeat.renew(QApplication.activeModalWidget() is not None)
        snap = self.teleop.snapshot()
        link = self.watcher.snapshot()
        self.device_bar.refresh(link, snap)
        self.stop_control.refresh(snap)
        self.human_tab.link_phase = link.phase
        if self.tabs.currentWidget() is self.human_tab or self.human_tab.writer is not None:
            self.human_tab.refresh(snap)
        self.loop_label.setText(f"control loop {snap.loop_hz:.0f} Hz")
        p99 = snap.command_latency_p99_ms
        self.latency_label.setText(
            f"input→robot p99 {p99:.1f} ms" if p99 is not None else "input→robot –"
        )
        owner = snap.owner
        self.owner_label.setText(f"driving: {owner}" if owner else "driving: nobody")
        if self.stop_control.last_reset_error:
            self.statusBar().showMessage(
                f"STOP not reset: {self.stop_control.last_reset_error}", 8000
            )
            self.stop_control.last_reset_error = ""

    def showEvent(self, event) -> None:  # Qt override
        super().showEvent(event)
        if self._splitter_state is not None:
            state, self._splitter_state = self._splitter_state, None
            QTimer.singleShot(0, lambda: self.human_tab.splitter.restoreState(state))

    # ----- closing

    def running_work(self) -> list[str]:
        """What is running that closing the window would end, one sentence each: a tab's own
        `running_work()`, else a tab that says it `is_busy`."""
        work: list[str] = []
        for i in range(self.tabs.count()):
            tab = self.tabs.widget(i)
            describe = getattr(tab, "running_work", None)
            if callable(describe):
                work.extend(describe())
            elif getattr(tab, "is_busy", False):
                work.append(f"{self.tabs.tabText(i)}: a run is in progress; it will be stopped.")
        return work

    def ask_close(self, work: list[str]) -> CloseChoice:
        """The close confirmation, naming what is running (modal: the window is going away).

        The keyboard keeps its heartbeat from before the box is built until it is answered,
        so the box never aborts a trial in flight as an input fault; and its words follow
        the session while it is up, so the cause it states is the one recorded: a trial that
        ends by itself meanwhile is saved as it ended, and the box then says so."""
        with self.modal_heartbeat.active():
            box, buttons = self.close_box(work)
            follow = QTimer(box)
            follow.setInterval(150)
            follow.timeout.connect(lambda: self._follow_close_box(box, work))
            follow.start()
            box.exec()
            follow.stop()
        return buttons.get(box.clickedButton(), CloseChoice.CANCEL)

    def _follow_close_box(self, box: QMessageBox, asked: list[str]) -> None:
        """The close box's words as of now (the session may have moved on while it is up)."""
        work = self.running_work()
        text = "\n".join(work) or "The session is no longer running: quitting loses nothing."
        was_mid_trial = any("trial is in progress" in line for line in asked)
        if was_mid_trial and not any("trial is in progress" in line for line in work):
            text += "\nThe trial that was in progress has ended and is saved as it ended."
        if box.informativeText() != text:
            box.setInformativeText(text)

    def close_box(self, work: list[str]) -> tuple[QMessageBox, dict]:
        """The confirmation's box (not shown) and its buttons' choices."""
        box = QMessageBox(self)
        box.setIcon(QMessageBox.Icon.Warning)
        box.setWindowTitle("Quit Robota Workbench?")
        box.setText("Quit while work is running?")
        box.setInformativeText("\n".join(work))
        is_session = self.human_tab.writer is not None
        choices = (
            (CloseChoice.END_AND_QUIT, CloseChoice.QUIT_RESUME_LATER, CloseChoice.CANCEL)
            if is_session
            else (CloseChoice.QUIT, CloseChoice.CANCEL)
        )
        tips = {
            CloseChoice.END_AND_QUIT: "The session is closed cleanly; a trial in flight is "
            "saved as aborted because the window closed.",
            CloseChoice.QUIT_RESUME_LATER: "The session stays open and is offered for resume "
            "at the next start.",
        }
        buttons = {}
        for choice in choices:
            role = (
                QMessageBox.ButtonRole.RejectRole
                if choice == CloseChoice.CANCEL
                else QMessageBox.ButtonRole.AcceptRole
            )
            button = box.addButton(str(choice), role)
            button.setToolTip(tips.get(choice, ""))
            buttons[button] = choice
        cancel = next(b for b, c in buttons.items() if c == CloseChoice.CANCEL)
        box.setDefaultButton(cancel)
        box.setEscapeButton(cancel)
        return box, buttons

    def close_without_asking(self) -> None:
        """Close as the close button does, but without the confirmation (Ctrl-C, SIGTERM):
        a running session is closed cleanly."""
        self.is_close_asked = False
        self.close()

    def _screen_room(self) -> QRect | None:
        screen = self.screen() or QGuiApplication.primaryScreen()
        return screen.availableGeometry() if screen is not None else None

    def _fit_default_size(self) -> None:
        """1320 x 860, or less on a smaller screen: a first start must not put the STOP button
        or the status bar off the screen (a saved geometry replaces this later)."""
        room = self._screen_room()
        if room is None:
            self.resize(DEFAULT_SIZE)
            return
        self.setGeometry(placed_geometry(None, None, room))

    def _restore_geometry(self) -> None:
        """The saved geometry, placed on today's screen (`placed_geometry`)."""
        geometry = self.settings.geometry()
        room = self._screen_room()
        if geometry is None:
            return
        self.restoreGeometry(geometry)
        if room is None or self.isMaximized() or self.isFullScreen():
            return
        saved_room = self.settings.get("window/screen_room")
        size = saved_room if isinstance(saved_room, QSize) else None
        # The rect as it was saved: restoreGeometry may already have cut it to a screen.
        saved_rect = self.settings.get("window/rect")
        rect = saved_rect if isinstance(saved_rect, QRect) else self.geometry()
        self.setGeometry(placed_geometry(rect, size, room))

    def _save_geometry(self) -> None:
        self.settings.save_layout(self.saveGeometry(), self.saveState())
        room = self._screen_room()
        if room is not None:
            self.settings.set("window/screen_room", room.size())
        if not (self.isMaximized() or self.isFullScreen()):
            self.settings.set("window/rect", self.geometry())

    def closeEvent(self, event: QCloseEvent) -> None:  # Qt override
        if self._is_closed:
            super().closeEvent(event)
            return
        choice = CloseChoice.END_AND_QUIT
        work = self.running_work() if self.is_close_asked else []
        if work:
            choice = self.ask_close(work)
        if choice == CloseChoice.CANCEL:
            event.ignore()
            return
        self.shutdown(keep_session_open=choice == CloseChoice.QUIT_RESUME_LATER)
        super().closeEvent(event)

    def shutdown(self, *, keep_session_open: bool = False) -> None:
        """End the human session (cleanly, unless `keep_session_open`), save the layout, let
        every tab finish, stop watching (idempotent)."""
        if self._is_closed:
            return
        self._is_closed = True
        # The session first: its trial in flight is saved as ended by the closing window.
        try:
            self.human_tab.shutdown(keep_session_open=keep_session_open)
        except Exception:  # the other tabs' data must still be saved
            log.exception("the Human session tab failed to shut down")
        self.timer.stop()
        self._save_geometry()
        self.settings.set("window/human_splitter", self.human_tab.splitter.saveState())
        self.settings.set("window/tab", self.tabs.currentIndex())
        for i in range(self.tabs.count()):
            fields = getattr(self.tabs.widget(i), "remembered_fields", None)
            if fields is not None:
                key = f"tabs/{type(self.tabs.widget(i)).__name__}"
                self.settings.set(key, to_text(field_values(fields())))
        self.settings.sync()
        for i in range(self.tabs.count()):
            tab = self.tabs.widget(i)
            stop = getattr(tab, "shutdown", None)
            if tab is not self.human_tab and callable(stop):
                try:
                    stop()
                except Exception:  # one tab's failure must not keep data of others
                    log.exception("%s tab: shutdown failed", self.tabs.tabText(i))
        self.keyboard_filter.uninstall()
        self.modal_heartbeat.close()
        self.log_handler.remove()
        self.watcher.close()
        if self.folder_claim is not None:
            self.folder_claim.release()
