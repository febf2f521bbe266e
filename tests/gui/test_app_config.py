"""`robota-gui` with a settings file holding an unknown key opens the window anyway and says
so (status bar and log); a bad value still stops it with a one-line reason, in the log too."""

from __future__ import annotations

import os
import selectors
import signal
import subprocess
import sys
import time


def _start(tmp_path, config_text: str) -> subprocess.Popen:
    config = tmp_path / "lab.toml"
    config.write_text(config_text, encoding="utf-8")
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", SDL_VIDEODRIVER="dummy",
               XDG_CONFIG_HOME=str(tmp_path / "config"),
               ROBOTA_GUI_LOG_FILE=str(tmp_path / "log" / "robota-gui.log"))  # fmt: skip
    cmd = [sys.executable, "-m", "robota_gui", "--config", str(config),
           "--sessions", str(tmp_path / "sessions")]  # fmt: skip
    return subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL)


def _read_until(app: subprocess.Popen, marker: bytes, timeout_s: float) -> bytes:
    assert app.stderr is not None
    sel = selectors.DefaultSelector()
    sel.register(app.stderr, selectors.EVENT_READ)
    err = b""
    deadline = time.monotonic() + timeout_s
    while marker not in err and time.monotonic() < deadline:
        if sel.select(timeout=1.0):
            chunk = os.read(app.stderr.fileno(), 4096)
            if not chunk:
                break
            err += chunk
    return err


def test_an_unknown_setting_does_not_keep_the_window_shut(tmp_path):
    app = _start(tmp_path, "[robot]\nsim_realtme = false\n")
    try:
        err = _read_until(app, b"window open", 60)
        assert b"window open" in err, err.decode(errors="replace")
        app.send_signal(signal.SIGTERM)
        _, rest = app.communicate(timeout=30)
    finally:
        if app.poll() is None:
            app.kill()
            app.wait(10)
    text = (err + rest).decode(errors="replace")
    assert "robota-gui: warning: " in text and "unknown setting 'sim_realtme'" in text
    log_text = (tmp_path / "log" / "robota-gui.log").read_text(encoding="utf-8")
    assert "unknown setting 'sim_realtme'" in log_text


def test_a_bad_value_stops_with_one_line_and_is_logged(tmp_path):
    app = _start(tmp_path, "[teleop]\ncontrol_hz = 0\n")
    _, err = app.communicate(timeout=60)
    text = err.decode(errors="replace")
    assert app.returncode == 2, text
    lines = text.strip().splitlines()
    assert len(lines) == 1 and "control_hz = 0 is out of range: allowed 20 to 2000 Hz" in lines[0]
    log_text = (tmp_path / "log" / "robota-gui.log").read_text(encoding="utf-8")
    assert "control_hz = 0 is out of range" in log_text
