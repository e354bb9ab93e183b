"""A reader that closes a command's standard output early (``... | head``).

Python ignores SIGPIPE, so the next print into a closed pipe raises ``BrokenPipeError``
(and so does the interpreter's last flush at exit): a traceback where a Unix tool just
stops. :func:`tolerates_closed_stdout` wraps a command line's ``main``: on that error it
points descriptor 1 at the null device (nothing more is printed, no error at exit) and
returns ``ExitStatus.OUTPUT_CLOSED`` (141, as a tool stopped by SIGPIPE). Whatever the
command had written to files stays; a solve writes ``result.json`` before it prints its
summary.
"""

from __future__ import annotations

import contextlib
import functools
import os
from collections.abc import Callable
from typing import Any, TypeVar

from .errors import ExitStatus

F = TypeVar("F", bound=Callable[..., Any])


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
            _silence_stdout()
            return ExitStatus.OUTPUT_CLOSED
    return wrapper  # type: ignore[return-value]
