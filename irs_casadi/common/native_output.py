"""Stray output of native libraries, filtered from the process's standard output.

The HiGHS inside scipy 1.17 (the MILP of subproblem 1's rounding) prints a leftover
debug line, ``HighsMipSolverData::transformNewIntegerFeasibleSolution tmpSolver.run();``,
from C++ straight to file descriptor 1 on some MIPs, whatever its output options
(ERGO-Code/HiGHS issue 2783): in a CLI run it lands between the toolkit's own lines and
reads like an error. :func:`filtered_stdout` runs a block with descriptor 1 sent to a
temporary file and writes everything back except the listed lines when the block ends
(also on an exception, e.g. Ctrl-C), so nothing else the block prints is lost; only its
order relative to standard error within the block may change.

CasADi prints a warning, ``WARNING("KeyboardInterruptException")``, through Python's
``sys.stderr`` when SIGINT or SIGTERM arrives inside IPOPT. The interrupt itself is
raised after the solve (``interrupt.check``) and reported by the command line, so the
line only repeats it, in C++ terms, e.g. once per stopped pool worker.
:func:`stderr_without` runs a block (an IPOPT solve) with ``sys.stderr`` passing
whole lines on and dropping those that contain such a marker.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import threading
from collections.abc import Iterable, Iterator
from typing import Any

#: the lines HiGHS prints on its own (compared without surrounding white space)
HIGHS_STRAY_LINES: tuple[str, ...] = (
    "HighsMipSolverData::transformNewIntegerFeasibleSolution tmpSolver.run();",
)


#: parts of the lines CasADi prints on its own through ``sys.stderr`` (substrings)
CASADI_STRAY_STDERR: tuple[str, ...] = ('WARNING("KeyboardInterruptException")',)


class _LineFilter:
    """A text stream that forwards whole lines to ``stream`` except those containing
    any of ``markers``; a partial line is held until its newline or ``release``."""

    def __init__(self, stream: Any, markers: tuple[str, ...]) -> None:
        self._stream, self._markers, self._held = stream, markers, ""

    def write(self, text: str) -> int:
        lines = (self._held + text).split("\n")
        self._held = lines.pop()
        for line in lines:
            if not any(m in line for m in self._markers):
                self._stream.write(line + "\n")
        return len(text)

    def release(self) -> None:
        """Forward a held partial line (unless it is a marked one)."""
        if self._held and not any(m in self._held for m in self._markers):
            self._stream.write(self._held)
        self._held = ""

    def flush(self) -> None:
        self._stream.flush()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


@contextlib.contextmanager
def stderr_without(markers: Iterable[str] = CASADI_STRAY_STDERR) -> Iterator[None]:
    """Run the block with ``sys.stderr`` dropping the lines that contain a marker
    (Python-level writes only, as CasADi's are); everything else is passed on, a line
    at a time, and ``sys.stderr`` is restored on exit (also on an exception). In the
    main thread only (where signals arrive; ``sys.stderr`` is shared by every thread):
    elsewhere the block runs unfiltered."""
    saved = sys.stderr
    if saved is None or threading.current_thread() is not threading.main_thread():
        yield
        return
    flt = _LineFilter(saved, tuple(markers))
    sys.stderr = flt
    try:
        yield
    finally:
        if sys.stderr is flt:
            sys.stderr = saved
        flt.release()


def _flush_stdout() -> None:
    with contextlib.suppress(AttributeError, OSError, ValueError):
        sys.stdout.flush()


def _kept(data: bytes, drop: frozenset[str]) -> bytes:
    """``data`` without the lines (their text stripped) in ``drop``."""
    return b"".join(line for line in data.splitlines(keepends=True)
                    if line.decode(errors="replace").strip() not in drop)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _capture() -> tuple[int, Any] | None:
    """(a duplicate of descriptor 1, a temporary file), or None where either fails."""
    try:
        saved = os.dup(1)
    except OSError:
        return None
    try:
        return saved, tempfile.TemporaryFile()
    except OSError:
        os.close(saved)
        return None


@contextlib.contextmanager
def filtered_stdout(drop: Iterable[str] = HIGHS_STRAY_LINES) -> Iterator[None]:
    """Run the block with native writes to descriptor 1 captured; on exit write them
    back without the lines in ``drop``. Where descriptor 1 cannot be duplicated (closed)
    or no temporary file can be made, the block runs unfiltered; a standard output that
    is gone by the end (a closed pipe) loses what the block printed, as it would have."""
    drop = frozenset(s.strip() for s in drop)
    _flush_stdout()            # what Python printed before the block goes out first
    got = _capture()
    if got is None:
        yield
        return
    saved, tmp = got
    with tmp:
        try:
            os.dup2(tmp.fileno(), 1)
            yield
        finally:
            _flush_stdout()
            os.dup2(saved, 1)
            os.close(saved)
            tmp.seek(0)
            with contextlib.suppress(OSError):
                _write_all(1, _kept(tmp.read(), drop))
