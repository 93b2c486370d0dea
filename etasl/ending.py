"""Ending a process without the interpreter's finalization, for commands whose libraries run threads
of their own that can hold or abort it (Zenoh's and Rerun's, through PyO3, on Python before 3.14)."""

from __future__ import annotations

import contextlib
import os
import sys
import threading


def end_without_finalization(code: int) -> None:
    """Ends the process now with exit status ``code``, after flushing standard output and error (a
    closed one is skipped). Only for a process whose work is stored and closed."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    os._exit(code)


def end_after(seconds: float, code: int) -> None:
    """Ends the process with ``code`` in ``seconds`` unless it has ended by then."""
    timer = threading.Timer(seconds, end_without_finalization, (code,))
    timer.daemon = True  # it runs on through the interpreter's exit, where the hold happens
    timer.start()
