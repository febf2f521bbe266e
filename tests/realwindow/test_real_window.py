"""The real window, driven like a person (issue 25): an X server (Xvfb), the app started as the
README starts it, and every click and key sent through X with xdotool.

One operator's day in order: start a human session and play 5 keyboard trials; close the
window with a ball in flight ("Quit, resume later"); start again and resume from the offer;
play one more trial and end the session; run a short learning run with adapt to wear; export
everything to CSV; quit. It asserts on what is on disk (the trial rows, the close cause, the
CSV) and in the log, and keeps a screenshot of each step in `$ROBOTA_ARTIFACTS` (default: the
test's temporary folder).

It runs only when asked (`ROBOTA_REAL_WINDOW_TEST=1`, as `.ci/run` does) and skips with a
message when Xvfb, xdotool or ImageMagick's `import` is missing. The window says where its
controls are through `robota_gui.gui.widget_map` (what a person would see); the clicks and keys
themselves go through the X server, Qt's xcb platform and the widgets, as an operator's do.
"""

from __future__ import annotations

import contextlib
import csv
import json
import logging
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

log = logging.getLogger(__name__)

TOOLS = ("Xvfb", "xdotool", "import")
SCREEN = "1280x800x24"

pytestmark = [
    pytest.mark.skipif(
        os.environ.get("ROBOTA_REAL_WINDOW_TEST") != "1",
        reason="the real-window test runs when ROBOTA_REAL_WINDOW_TEST=1 (.ci/run sets it)",
    ),
    pytest.mark.skipif(
        any(shutil.which(t) is None for t in TOOLS),
        reason="needs Xvfb, xdotool and ImageMagick (apt-get install xvfb xdotool imagemagick)",
    ),
    pytest.mark.timeout(900),
]


def wait_for(what: str, predicate: Callable[[], Any], timeout_s: float = 60.0) -> Any:
    """Poll `predicate` until it gives something true; fail with `what` after `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        time.sleep(0.05)


@contextlib.contextmanager
def xvfb() -> Iterator[str]:
    """A private X server on a free display number."""
    for number in range(140, 200):
        if (
            not Path(f"/tmp/.X11-unix/X{number}").exists()
            and not Path(f"/tmp/.X{number}-lock").exists()
        ):
            break
    else:
        pytest.skip("no free X display number")
    display = f":{number}"
    proc = subprocess.Popen(
        ["Xvfb", display, "-screen", "0", SCREEN, "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        wait_for("the X server", lambda: Path(f"/tmp/.X11-unix/X{number}").exists(), 30)
        yield display
    finally:
        proc.terminate()
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(10)
        if proc.poll() is None:
            proc.kill()


class Operator:
    """A person at the window: eyes (the widget map), a mouse and a keyboard (xdotool)."""

    def __init__(self, display: str, map_file: Path, shots: Path) -> None:
        self.env = {**os.environ, "DISPLAY": display}
        self.map_file = map_file
        self.shots = shots
        self.n_shots = 0

    # -- eyes
    def widgets(self) -> list[dict[str, Any]]:
        try:
            return json.loads(self.map_file.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return []

    def find(self, kind: str, text: str, *, window: str | None = None, exact: bool = False):
        """The first visible, enabled control of `kind` whose text (or label) has `text`."""
        for entry in self.widgets():
            words = f"{entry['text']} {entry['label']}"
            matches = entry["text"] == text if exact else text.lower() in words.lower()
            if (
                entry["kind"] == kind
                and matches
                and entry["enabled"]
                and (window is None or window.lower() in entry["window"].lower())
                and entry["w"] > 0
            ):
                return entry
        return None

    def see(self, kind: str, text: str, timeout_s: float = 60.0, **kw: Any) -> dict[str, Any]:
        return wait_for(f"{kind} {text!r}", lambda: self.find(kind, text, **kw), timeout_s)

    def labels(self) -> str:
        return "\n".join(e["text"] for e in self.widgets() if e["kind"] == "label")

    # -- hands
    def xdotool(self, *args: str) -> None:
        subprocess.run(["xdotool", *args], env=self.env, check=True, timeout=30)

    def click(self, entry: dict[str, Any]) -> None:
        x, y = entry["x"] + entry["w"] // 2, entry["y"] + entry["h"] // 2
        self.xdotool("mousemove", "--sync", str(x), str(y), "click", "1")

    def click_on(self, kind: str, text: str, **kw: Any) -> None:
        self.click(self.see(kind, text, **kw))

    def focus(self, title: str) -> None:
        """Give the window titled `title` the keyboard, as a window manager does when it comes
        up or is clicked (Xvfb runs none: without this no window is active and Qt's window
        shortcuts, such as Ctrl+Q, do nothing)."""
        self.xdotool("search", "--sync", "--onlyvisible", "--name", title, "windowfocus", "--sync")

    def key(self, *names: str) -> None:
        self.xdotool("key", "--delay", "40", *names)

    def type(self, text: str) -> None:
        self.xdotool("type", "--delay", "30", text)

    def shot(self, name: str) -> Path:
        self.n_shots += 1
        path = self.shots / f"{self.n_shots:02d}-{name}.png"
        subprocess.run(["import", "-window", "root", str(path)], env=self.env, timeout=60)
        log.info("screenshot %s", path)
        return path


class App:
    """`robota-gui` as the README starts it, on the built-in simulator, in its own home."""

    def __init__(self, operator: Operator, home: Path, sessions: Path, log_file: Path) -> None:
        self.operator = operator
        env = {
            **operator.env,
            "HOME": str(home),
            "XDG_CONFIG_HOME": str(home / ".config"),
            "XDG_DATA_HOME": str(home / ".local" / "share"),
            "XDG_STATE_HOME": str(home / ".local" / "state"),
            "XDG_CACHE_HOME": str(home / ".cache"),
            "QT_QPA_PLATFORM": "xcb",
            "ROBOTA_GUI_WIDGET_MAP": str(operator.map_file),
        }
        env.pop("SDL_JOYSTICK_DEVICE", None)
        operator.map_file.unlink(missing_ok=True)
        argv = [sys.executable, "-m", "robota_gui", "--sessions", str(sessions)]
        argv += ["--log-file", str(log_file)]
        self.stderr = open(home / f"app-{time.time_ns()}.err", "w+b")  # noqa: SIM115
        self.proc = subprocess.Popen(argv, env=env, cwd=home, stderr=self.stderr)

    def __enter__(self) -> App:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is not None and self.proc.poll() is None:  # what the operator saw then
            self.operator.shot("failure")
            log.error("labels on screen at the failure:\n%s", self.operator.labels())
        self.kill()

    def wait_closed(self, timeout_s: float = 60.0) -> int:
        try:
            return self.proc.wait(timeout_s)
        finally:
            self.stderr.seek(0)
            text = self.stderr.read().decode(errors="replace")
            self.stderr.close()
            assert "Traceback" not in text, text

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)


def human_rows(sessions: Path) -> list[dict[str, Any]]:
    from robota_gui.storage import SessionStore

    store = SessionStore(sessions)
    out = []
    for summary in store.list():
        if summary.kind == "human":
            out.extend(store.load(summary.session_id).trials)
    return out


READY = "READY – launch!"  # the trial panel's banners (robota_gui/gui/human_session_tab.py)
IN_FLIGHT = "BALL IN FLIGHT"


def launch(op: Operator) -> None:
    """Wait for the armed banner, launch with Space, and wait until the ball flies."""
    wait_for("the armed banner", lambda: READY in op.labels(), 30)
    op.key("space")
    wait_for("a ball in flight", lambda: IN_FLIGHT in op.labels(), 20)


def play_trial(op: Operator, sessions: Path, n_before: int) -> None:
    """Launch, strike with Space while the ball flies, and wait for the row on disk."""
    launch(op)
    op.key("space")
    wait_for(f"trial {n_before + 1} on disk", lambda: len(human_rows(sessions)) > n_before, 30)


def test_an_operators_day_in_the_real_window(tmp_path):
    artifacts = Path(os.environ.get("ROBOTA_ARTIFACTS") or tmp_path / "screens")
    artifacts.mkdir(parents=True, exist_ok=True)
    home, sessions, log_file = tmp_path / "home", tmp_path / "sessions", tmp_path / "robota.log"
    home.mkdir()
    with xvfb() as display:
        op = Operator(display, tmp_path / "widgets.json", artifacts)

        # 1. A session and five keyboard trials.
        with App(op, home, sessions, log_file) as app:
            op.see("tab", "Human session")
            op.focus("Robota Workbench")
            wait_for("the simulator connected", lambda: "SIM-" in op.labels(), 60)
            op.shot("window-open")
            op.click_on("button", "New session")
            op.click(op.see("field", "pseudonymous", window="New human session"))
            op.type("RW01")
            op.click_on("field", "initials", window="New human session")
            op.type("ci")
            op.shot("new-session")
            op.click_on("button", "Start session", window="New human session")
            op.see("button", "End session")
            op.focus("Robota Workbench")  # the dialog has gone: the main window has the keys
            for n in range(5):
                play_trial(op, sessions, n)
            op.shot("five-trials")
            assert len(human_rows(sessions)) == 5

            # 2. Close with a ball in flight: the dialog's words are the recorded cause.
            launch(op)
            op.focus("Robota Workbench")
            op.key("ctrl+q")
            op.see("button", "Quit, resume later")
            op.shot("quit-dialog-ball-in-flight")
            op.click_on("button", "Quit, resume later")
            assert app.wait_closed() == 0
        rows = human_rows(sessions)
        assert len(rows) == 6
        last = rows[-1]
        assert last.outcome == "aborted", last
        assert "window" in last.reason and "closed" in last.reason, last.reason
        assert "input lost" not in last.reason, last.reason

        # 3. Start again, resume from the offer, one more trial, end the session.
        with App(op, home, sessions, log_file) as app:
            op.see("button", "Resume", window="Resume session?", exact=True)
            op.focus("Robota Workbench")
            op.shot("resume-offer")
            op.click_on("button", "Resume", window="Resume session?", exact=True)
            op.see("button", "End session")
            play_trial(op, sessions, 6)
            op.click_on("button", "End session")
            op.click_on("button", "Yes", exact=True)  # "End this session now? ... still to play"
            op.see("button", "New session")
            op.shot("session-ended")

            # 4. A short learning run with adapt to wear.
            op.click_on("tab", "Robot learns")
            adapt = op.see("check", "adapt to wear")
            if not adapt["checked"]:
                op.click(adapt)
            fast = op.see("check", "fast mode")
            if not fast["checked"]:
                op.click(fast)
            n_sessions = len(list(sessions.iterdir()))
            op.click_on("button", "Run", exact=True)
            wait_for(
                "the learning session on disk", lambda: len(list(sessions.iterdir())) > n_sessions
            )
            op.shot("learning-running")
            wait_for("the run's end", lambda: op.find("button", "Run", exact=True), 300)
            op.shot("learning-done")

            # 5. Export everything to CSV.
            op.click_on("tab", "Data")
            op.click_on("button", "Select all shown")
            op.click_on("button", "Export selection to CSV")
            op.see("button", "Save", window="Export trials")
            op.shot("export-dialog")
            op.key("Return")
            # The dialog opens in exports/ of the user's data folder (the app's XDG_DATA_HOME
            # here), never beside the sessions folder.
            exported = home / ".local" / "share" / "robota-gui" / "exports" / "trials.csv"
            wait_for("the CSV", lambda: exported.exists() and "exported" in op.labels().lower())
            assert not (tmp_path / "exports").exists()
            op.shot("exported")
            op.focus("Robota Workbench")
            op.key("ctrl+q")
            assert app.wait_closed() == 0

    human = human_rows(sessions)
    assert len(human) == 7
    # Only the trial the window's close cut short is aborted: none lost to the window itself.
    assert [r.trial_index for r in human if r.outcome == "aborted"] == [6], [
        (r.trial_index, r.reason) for r in human if r.outcome == "aborted"
    ]
    with exported.open(newline="", encoding="utf-8") as fh:
        table = list(csv.DictReader(fh))
    from robota_gui.storage import SessionStore

    listed = {s.session_id: s.kind for s in SessionStore(sessions).list()}
    assert sorted(listed.values()) == ["human", "learning"]
    assert {row["session_id"] for row in table} == set(listed)
    assert sum(row["session_id"] in listed for row in table) == len(table) > 7
    text = log_file.read_text(encoding="utf-8")
    (human_id,) = [sid for sid, kind in listed.items() if kind == "human"]
    (learning_id,) = [sid for sid, kind in listed.items() if kind == "learning"]
    for needed in (
        f"session {human_id} started",
        f"session {human_id} resumed",
        f"session {human_id} ended",
        f"learning session {learning_id} started",
        f"learning session {learning_id} ended",
        "connected to ",
        "trial 6 saved, aborted",
        "exported",
    ):
        assert needed in text, f"{needed!r} not in the log:\n{text[-4000:]}"
