"""Ctrl-C (and SIGTERM) that survives IPOPT.

CasADi turns a SIGINT that arrives inside IPOPT into a solver error
("KeyboardInterruptException"), so the KeyboardInterrupt never reaches Python and a
caller would take the run for a solver failure. ``catching_sigint`` installs a handler
for SIGINT and SIGTERM that sets a flag and raises ``KeyboardInterrupt``; ``check``
(called after every solve) re-raises the interrupt if a solver swallowed it. A SIGTERM
(e.g. ``kill``, a batch scheduler's time limit) is handled exactly like Ctrl-C, so the
same clean-up runs (no staging folder, no half-written result). Python runs the handler
only between bytecodes, so a signal that arrives inside a long IPOPT solve takes effect
when that solve returns; a second signal stops the process at once (the default action:
the clean-up is then skipped). A signal that arrives inside a finalizer (``__del__``,
where Python would print the KeyboardInterrupt as "Exception ignored" and drop it) only
sets the flag: ``check`` raises it, as for a signal a solver swallowed.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

_FLAG = threading.Event()
#: the signals handled like Ctrl-C
SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _in_finalizer(frame: Any) -> bool:
    """The interrupted code runs inside some object's ``__del__``."""
    while frame is not None:
        if frame.f_code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


def _handler(signum: int, frame: Any) -> None:
    if _FLAG.is_set():   # a second signal: the user insists, stop at once (default action)
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return
    _FLAG.set()
    if _in_finalizer(frame):
        # Python would print a KeyboardInterrupt raised inside __del__ (e.g. of a Popen
        # the garbage collector collects at that moment) as "Exception ignored" and drop
        # it: leave it to ``check``, as for a signal a solver swallowed
        return
    raise KeyboardInterrupt


@contextmanager
def catching_sigint() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM set the interrupt flag and raise
    KeyboardInterrupt (main thread only; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _handler) for s in SIGNALS}
    _FLAG.clear()
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        _FLAG.clear()


#: a pool worker is running a call (``run_in_worker``); module state of that process only
_worker_busy = False


def _worker_handler(signum: int, frame: Any) -> None:
    if _worker_busy:      # a call runs: stop it like Ctrl-C, so its clean-up runs
        _handler(signum, frame)
    elif signum == signal.SIGTERM:
        # idle, waiting for the next call (the pool is being stopped): end at once and
        # silently, not with a KeyboardInterrupt traceback of the pool's queue
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
    # an idle worker ignores SIGINT (Ctrl-C reaches the whole process group): the parent
    # stops the pool, with SIGTERM


def init_pool_worker() -> None:
    """Initializer of a local process pool's workers (``executor``): SIGINT and SIGTERM
    interrupt a running call like Ctrl-C (KeyboardInterrupt, its clean-up runs); an idle
    worker ignores SIGINT and ends silently on SIGTERM."""
    _FLAG.clear()
    for s in SIGNALS:
        signal.signal(s, _worker_handler)


def run_in_worker(fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)`` in a pool worker, marked busy for ``init_pool_worker``'s handler."""
    global _worker_busy
    _worker_busy = True
    try:
        return fn(*args)
    finally:
        _worker_busy = False


def interrupted() -> bool:
    """True once SIGINT or SIGTERM arrived inside ``catching_sigint``."""
    return _FLAG.is_set()


def request() -> None:
    """Set the interrupt flag as a swallowed signal would (``check`` then raises).

    Lets a test interrupt a run deterministically from inside, e.g. from a progress
    callback after the k-th iteration, without timing a real signal.
    """
    _FLAG.set()


def check() -> None:
    """Raise KeyboardInterrupt if SIGINT/SIGTERM arrived (even if a solver swallowed it)."""
    if _FLAG.is_set():
        raise KeyboardInterrupt


def run_interruptible(run: Callable[[], int]) -> int:
    """A command line's body under ``catching_sigint``: its exit status, or
    ``ExitStatus.INTERRUPTED`` after a one-line "interrupted: nothing written"."""
    from .errors import ExitStatus

    try:
        with catching_sigint():
            return run()
    except KeyboardInterrupt:
        print("interrupted: nothing written", file=sys.stderr)
        return ExitStatus.INTERRUPTED
