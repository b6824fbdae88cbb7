"""Stopping a long command: SIGTERM is taken like Ctrl-C, so that ``bench run`` and ``bench
verify`` keep what they have done, say so in one line, and exit 130 (Ctrl-C) or 143 (SIGTERM)."""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

EXIT_INTERRUPTED, EXIT_TERMINATED = 130, 143
"""Exit statuses of a command stopped by Ctrl-C and by SIGTERM (128 + the signal's number)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived: the command stops as on Ctrl-C, keeping what it has done."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()  # signal handlers live there only


@contextmanager
def stops_raise() -> Iterator[None]:
    """Within the block SIGTERM raises :class:`Terminated` (Ctrl-C raises
    :class:`KeyboardInterrupt` as always); the previous handler is restored after. Outside the
    main thread, where no handler can be set, the block runs as it is."""
    if not _in_main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def ignore_further_stops() -> None:
    """Ignore Ctrl-C and SIGTERM from now on (main thread only), so that a second one does not cut
    short the message about what was kept."""
    if _in_main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)


def stopped_how(stop: KeyboardInterrupt) -> str:
    """``terminated (SIGTERM)`` or ``interrupted``, for the command's last line."""
    return "terminated (SIGTERM)" if isinstance(stop, Terminated) else "interrupted"


def exit_status(stop: KeyboardInterrupt) -> int:
    """:data:`EXIT_TERMINATED` for SIGTERM, :data:`EXIT_INTERRUPTED` for Ctrl-C."""
    return EXIT_TERMINATED if isinstance(stop, Terminated) else EXIT_INTERRUPTED
