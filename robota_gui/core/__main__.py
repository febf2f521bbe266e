"""`python -m robota_gui.core`: the control core process (started by the window, not by hand).

It reads its `CoreOptions` (pickled) from stdin and its link key from the environment, builds the
core, says `READY <address>` on stdout, serves one window and exits when that window is gone.
"""

from __future__ import annotations

import contextlib
import logging
import os
import pickle
import signal
import sys
import tempfile
import threading
from multiprocessing.connection import Listener
from pathlib import Path

log = logging.getLogger("robota_gui.core")

#: A window that does not connect within this time is not coming: the core exits.
ACCEPT_TIMEOUT_S = 60.0


def main() -> int:
    from robota_gui.core.control_core import ControlCore
    from robota_gui.core.core_client import KEY_ENV
    from robota_gui.core.core_server import CoreServer
    from robota_gui.logging_setup import configure_logging

    # Ctrl-C in the terminal reaches the whole process group: the window closes itself and
    # then asks us to stop; a KeyboardInterrupt here would cut a trial short unrecorded.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    key_hex = os.environ.pop(KEY_ENV, "")
    if not key_hex:
        print("robota_gui.core is started by the app, not by hand", file=sys.stderr)
        return 2
    options = pickle.load(sys.stdin.buffer)
    configure_logging(os.environ.get("ROBOTA_LOG_LEVEL", "warning"))
    folder = Path(tempfile.mkdtemp(prefix="robota-core-"))
    address = str(folder / "core.sock")
    listener = Listener(address, family="AF_UNIX", authkey=bytes.fromhex(key_hex))
    core = ControlCore(options)
    accepted = threading.Event()

    def give_up_waiting() -> None:
        if not accepted.wait(ACCEPT_TIMEOUT_S):
            log.error("no window connected within %.0f s; the control core exits", ACCEPT_TIMEOUT_S)
            core.close()
            os._exit(3)

    threading.Thread(target=give_up_waiting, daemon=True).start()
    print(f"READY {address}", flush=True)
    sys.stdout = sys.stderr  # nothing else may reach the window's READY pipe
    try:
        conn = listener.accept()
    finally:
        accepted.set()
        listener.close()
        with contextlib.suppress(OSError):
            folder.rmdir()
    server = CoreServer(core, conn)

    def on_term(_signum: int, _frame: object) -> None:
        # Raised inside the reader's blocking recv: it then ends the session as a lost
        # window's, stops the robot and exits.
        raise EOFError("SIGTERM")

    signal.signal(signal.SIGTERM, on_term)
    server.serve()
    return 0


if __name__ == "__main__":
    sys.exit(main())
