"""A reader that closes a command's standard output early (``... | head``).

Python ignores SIGPIPE, so the next print into a closed pipe raises ``BrokenPipeError``
(and so does the interpreter's last flush at exit): a traceback where a Unix tool just
stops. :func:`tolerates_closed_stdout` wraps a command line's ``main``: on that error,
when descriptor 1 is indeed a pipe without a reader (``poll`` reports an error on it), it
points descriptor 1 at the null device (nothing more is printed, no error at exit) and
returns ``ExitStatus.OUTPUT_CLOSED`` (141, as a tool stopped by SIGPIPE). A broken pipe
of anything else (e.g. to a worker process) is re-raised: a failure, not a reader that
left. Whatever the command had written to files stays; a solve writes ``result.json``
before it prints its summary.
"""

from __future__ import annotations

import contextlib
import functools
import os
import select
from collections.abc import Callable
from typing import Any, TypeVar

from .errors import ExitStatus

F = TypeVar("F", bound=Callable[..., Any])


def _stdout_closed() -> bool:
    """Descriptor 1 is a pipe whose reader has gone (poll: error or hang-up)."""
    try:
        poller = select.poll()
        poller.register(1, select.POLLOUT)
        events = poller.poll(0)
    except (AttributeError, OSError, ValueError):
        return False
    return any(ev & (select.POLLERR | select.POLLHUP) for _, ev in events)


def _silence_stdout() -> None:
    with contextlib.suppress(OSError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.close(devnull)


def tolerates_closed_stdout(main: F) -> F:
    """``main`` (returning an exit status) with a closed standard output turned into
    ``ExitStatus.OUTPUT_CLOSED`` instead of a traceback."""
    @functools.wraps(main)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return main(*args, **kwargs)
        except BrokenPipeError:
            if not _stdout_closed():
                raise
            _silence_stdout()
            return ExitStatus.OUTPUT_CLOSED
    return wrapper  # type: ignore[return-value]
