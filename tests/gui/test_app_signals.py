"""The app started from a terminal ends cleanly on Ctrl-C (SIGINT) or SIGTERM."""

from __future__ import annotations

import os
import selectors
import signal
import subprocess
import sys
import time

import pytest


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_or_sigterm_closes_the_window_like_its_close_button(tmp_path, signum):
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", SDL_VIDEODRIVER="dummy",
               XDG_CONFIG_HOME=str(tmp_path / "config"))  # fmt: skip
    cmd = [sys.executable, "-m", "robota_gui", "--sessions", str(tmp_path / "sessions")]
    app = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL)
    err = b""
    try:
        assert app.stderr is not None
        sel = selectors.DefaultSelector()
        sel.register(app.stderr, selectors.EVENT_READ)
        deadline = time.monotonic() + 60
        while b"window open" not in err and time.monotonic() < deadline:
            if sel.select(timeout=1.0):
                chunk = os.read(app.stderr.fileno(), 4096)
                if not chunk:
                    break
                err += chunk
        assert b"window open" in err, err.decode(errors="replace")
        app.send_signal(signum)
        _, rest = app.communicate(timeout=30)
        err += rest
    finally:
        if app.poll() is None:
            app.kill()
            app.wait(10)
    text = err.decode(errors="replace")
    assert app.returncode == 0, text
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text
    # It closed as the close button does: the window's layout was saved.
    assert (tmp_path / "config" / "robota-gui" / "robota-workbench.ini").is_file()
