"""TOML files and values: reading with one-line errors, writing NumPy values as plain
numbers, and the VALUE of a CLI-style ``KEY=VALUE`` override.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from .field_checks import show

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """Parse a TOML file; ValueError naming the file when it cannot be read, is not UTF-8
    text (e.g. random bytes) or is not valid TOML."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"{path}: cannot read {what} ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a text file (invalid UTF-8 at byte {exc.start}); "
                         f"expected a TOML {what}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(" ".join(f"{path}: invalid TOML ({exc})".split())) from None


def parse_value(raw: str) -> Any:
    """Parse the VALUE of a ``KEY=VALUE`` override as TOML; bare words stay strings."""
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def _toml_scalar(v: Any) -> str:
    """One value as TOML text (e.g. the VALUE of a ``KEY=VALUE`` override)."""
    v = _plain(v)
    if isinstance(v, list):   # one line (tomli_w writes arrays over several lines)
        return "[" + ", ".join(_toml_scalar(x) for x in v) + "]"
    try:
        return tomli_w.dumps({"v": v}).split("=", 1)[1].strip()
    except TypeError:
        raise ValueError(f"cannot write {show(v)} as TOML") from None


def _plain(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def dumps_toml(data: Mapping[str, Any]) -> str:
    """TOML text of a table (``tomli_w``; NumPy values become plain numbers)."""
    try:
        return tomli_w.dumps(_plain(data))
    except TypeError as exc:
        raise ValueError(f"cannot write as TOML: {exc}") from None
