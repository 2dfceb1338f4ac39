"""SIGTERM and SIGINT as an exception, so that an interrupted command cleans up.

Inside ``stop_on_signals()`` (main thread only; elsewhere it does nothing) both signals raise
``Interrupted``, a ``KeyboardInterrupt``: every ``OutputSet`` and atomic write being made
discards its temporaries, the pipeline marks its manifest ``interrupted`` and releases its
folder's lock, and the command line exits with 128 + the signal number. The previous
handlers are put back when the block ends.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator


class Interrupted(KeyboardInterrupt):
    """The command was stopped by a signal (SIGTERM, SIGINT): its ``signum``."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


def _stop(signum: int, _frame: object) -> None:
    raise Interrupted(signum)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """Within the block, SIGTERM and SIGINT raise ``Interrupted`` (see the module)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {}
    for signum in (signal.SIGTERM, signal.SIGINT):
        try:
            previous[signum] = signal.signal(signum, _stop)
        except (ValueError, OSError):  # pragma: no cover - not the main interpreter
            pass
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def signal_name(exc: KeyboardInterrupt) -> str:
    """``SIGTERM`` for an ``Interrupted`` by it, ``SIGINT`` for Ctrl-C."""
    return signal.Signals(exc.signum).name if isinstance(exc, Interrupted) else "SIGINT"
