"""`python -m robota_gui.core --channel ...`: the control core process (started by the window,
not by hand).

Its end of the private channel is inherited from the window (`core_channel.handover`). The
first message on it is `["start", CoreOptions]`; the core builds itself, answers
`["ready", pid]`, serves that one window and exits when the window is gone.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys

log = logging.getLogger("robota_gui.core")

#: A window that sends no start within this time is not coming: the core exits.
START_TIMEOUT_S = 60.0


def main(argv: list[str] | None = None) -> int:
    from robota_gui.core import core_channel
    from robota_gui.core.control_core import ControlCore, CoreOptions
    from robota_gui.core.core_codec import converter
    from robota_gui.core.core_server import CoreServer
    from robota_gui.core.core_wire import Kind, MessageError, dumps, loads
    from robota_gui.core.launch_journal import JOURNAL_ARG, LaunchJournal
    from robota_gui.logging_setup import LOG_LEVEL_ENV, configure_logging

    # Ctrl-C in the terminal reaches the whole process group: the window closes itself and
    # then asks us to stop; a KeyboardInterrupt here would cut a trial short unrecorded.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parser = argparse.ArgumentParser(prog="python -m robota_gui.core", description=__doc__)
    parser.add_argument(core_channel.CHANNEL_ARG, required=True, help="given by the window")
    parser.add_argument(JOURNAL_ARG, type=int, default=None, help="given by the window")
    try:
        args = parser.parse_args(argv)
        channel = core_channel.from_handover(args.channel)
    except (SystemExit, ValueError, OSError) as exc:
        print(f"robota_gui.core is started by the app, not by hand ({exc})", file=sys.stderr)
        return 2
    configure_logging(os.environ.get(LOG_LEVEL_ENV, "warning"))
    try:
        if not channel.poll(START_TIMEOUT_S):
            log.error("no window spoke within %.0f s; the control core exits", START_TIMEOUT_S)
            return 3
        message = loads(channel.recv())
        if message[0] != Kind.START or len(message) != 2:
            raise MessageError(f"expected start, got {str(message)[:80]}")
        options = converter(CoreOptions).decode(message[1])
    except (EOFError, OSError):
        log.error("the window went away before it started the control core")
        return 3
    except (MessageError, TypeError) as exc:
        log.error("the window's start message was refused: %s", exc)
        return 2
    core = ControlCore(options)
    channel.send(dumps([Kind.READY, os.getpid()]))
    journal = LaunchJournal(args.journal) if args.journal is not None else None
    server = CoreServer(core, channel, journal)

    def on_term(_signum: int, _frame: object) -> None:
        # Raised inside the reader's blocking recv: it then ends the session as a lost
        # window's, stops the robot and exits.
        raise EOFError("SIGTERM")

    signal.signal(signal.SIGTERM, on_term)
    server.serve()
    return 0


if __name__ == "__main__":
    sys.exit(main())
