"""Ctrl-C that survives IPOPT.

CasADi turns a SIGINT that arrives inside IPOPT into a solver error
("KeyboardInterruptException"), so the KeyboardInterrupt never reaches Python and a
caller would take the run for a solver failure. ``catching_sigint`` installs a handler
that also sets a flag; ``check`` (called after every solve) re-raises the interrupt.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

_FLAG = threading.Event()


def _handler(signum: int, frame: Any) -> None:
    _FLAG.set()
    raise KeyboardInterrupt


@contextmanager
def catching_sigint() -> Iterator[None]:
    """Within the block, SIGINT sets the interrupt flag (main thread only; else a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, _handler)
    _FLAG.clear()
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        _FLAG.clear()


def interrupted() -> bool:
    """True once SIGINT arrived inside ``catching_sigint``."""
    return _FLAG.is_set()


def check() -> None:
    """Raise KeyboardInterrupt if SIGINT arrived (even if a solver swallowed it)."""
    if _FLAG.is_set():
        raise KeyboardInterrupt
