"""Writing files that cannot tear, and plain-JSON conversion: one home for both.

``atomic_write`` writes bytes to a temporary file in the target's folder, flushes and
fsyncs it, then renames it over the target (``os.replace``), so a reader sees either the
old file or the complete new one, never a half-written file; an interrupt (Ctrl-C,
SIGTERM) removes the temporary file. ``jsonable`` turns nested NumPy / dataclass data
into plain JSON types (non-finite floats become ``null``). ``check_output_folder`` says,
before any heavy work, whether a folder can receive files, and ``check_replaceable``
whether an output file may be replaced (only an earlier output of the same command).
Used by ``result``, ``sweep``, ``solve``, ``frontier``, the studies and the benchmarks.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

#: permission bits of written files (mkstemp makes 0600; results are meant to be shared)
FILE_MODE = 0o644


def atomic_write(path: str | os.PathLike[str], data: bytes | str) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file + fsync + ``os.replace``).

    Parameters
    ----------
    path : target file; its folder must exist.
    data : bytes, or str (written as UTF-8).

    Returns
    -------
    Path of the written file.
    """
    path = Path(path)
    raw = data.encode() if isinstance(data, str) else bytes(data)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, FILE_MODE)
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def atomic_write_json(path: str | os.PathLike[str], data: Any, *, indent: int | None = 1,
                      compact: bool = False, lenient: bool = False) -> Path:
    """``atomic_write`` of ``jsonable(data)`` as strict JSON (no NaN / infinity).

    ``compact`` drops the whitespace (``separators=(",", ":")``); ``lenient`` as in
    ``jsonable``.
    """
    doc = jsonable(data, lenient=lenient)
    if compact:
        text = json.dumps(doc, separators=(",", ":"), allow_nan=False)
    else:
        text = json.dumps(doc, indent=indent, allow_nan=False)
    return atomic_write(path, text)


def jsonable(obj: Any, *, lenient: bool = False) -> Any:
    """Convert nested data to plain JSON types.

    NumPy scalars and arrays become Python numbers and lists, tuples become lists,
    dataclass instances dicts, and non-finite floats ``None`` (strict JSON has no NaN
    or infinity). Other objects raise ValueError, or become their ``repr`` when
    ``lenient`` (used for free metadata dicts: history, solver, settings).
    """
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v, lenient=lenient) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v, lenient=lenient) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist(), lenient=lenient)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return jsonable({f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)},
                        lenient=lenient)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if obj is None or isinstance(obj, str):
        return str(obj) if isinstance(obj, np.str_) else obj
    if lenient:
        return repr(obj)
    raise ValueError(f"cannot store {type(obj).__name__} value {obj!r} in JSON")


def check_output_folder(folder: str | os.PathLike[str], flag: str, written: str) -> None:
    """Check that ``folder`` can receive files, before any heavy work; creates nothing.

    Parameters
    ----------
    folder : the folder (it may not exist yet).
    flag : the command-line flag that named it (the errors start with it).
    written : what the folder receives, for the message, e.g. "result.json".

    Raises
    ------
    ValueError ``"<flag>: ..."`` when ``folder`` is a file, looks like a ``.json`` file
    name, or lies under a file or in a folder this process cannot write.
    """
    path = Path(folder)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{flag}: {path} is a file; give a folder (it receives {written})")
    if path.suffix == ".json":
        raise ValueError(f"{flag}: {path} looks like a file name; give the folder (it "
                         f"receives {written})")
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise ValueError(f"{flag}: {probe} is not a folder")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".write-probe-", dir=probe)
    except OSError as exc:
        raise ValueError(f"{flag}: cannot write in {probe} ({exc.strerror})") from None
    os.close(fd)
    os.unlink(tmp)


def check_replaceable(path: str | os.PathLike[str], flag: str,
                      is_own: Callable[[Path], bool], what: str) -> None:
    """Check that the output file ``path`` may be written: it does not exist, or it is an
    earlier output of the same command (``is_own(path)``), which is replaced; any other
    file is left alone. Reads at most that file; writes nothing.

    Raises
    ------
    ValueError ``"<flag>: ..."`` when ``path`` is a folder, or an existing file that
    ``is_own`` does not recognise (``what`` names what it should be, e.g. "a report of
    this command"); ``is_own`` raising OSError, UnicodeDecodeError or ValueError counts
    as not recognised.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{flag}: {path} is a folder; give a file name")
    if not path.exists():
        return
    try:
        ours = bool(is_own(path))
    except (OSError, UnicodeDecodeError, ValueError):
        ours = False
    if not ours:
        raise ValueError(f"{flag}: {path} exists and is not {what}; remove it or give "
                         f"another name")
