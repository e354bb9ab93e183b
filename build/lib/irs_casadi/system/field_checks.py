"""Checks of the scenario's fields: one-line ``ValueError("<field>: ...")`` naming the
value as plain Python (never ``np.float64(...)``).

``Scenario`` and ``UavParams`` validate every field with these helpers; each returns
the value as a plain Python ``float`` (or a tuple of them).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields
from typing import Any

import numpy as np

Vec3 = tuple[float, float, float]


def show(value: Any) -> str:
    """A value for a message: plain Python numbers and lists, never ``np.float64(...)``."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(show(v) for v in value) + "]"
    return repr(value)


def has_bool(value: Any) -> bool:
    """True when ``value`` is or contains a boolean (TOML ``true`` is not a number)."""
    if isinstance(value, (bool, np.bool_)):
        return True
    if isinstance(value, (list, tuple)):
        return any(has_bool(v) for v in value)
    if isinstance(value, np.ndarray):
        return value.dtype == bool
    return False


def vec3(name: str, value: Any) -> Vec3:
    """Three finite numbers (a position in metres) as a tuple of floats."""
    if has_bool(value):
        raise ValueError(f"{name}: expected 3 numbers, got {show(value)}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected 3 numbers, got {show(value)}") from exc
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected 3 finite numbers, got {show(value)}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def number(name: str, value: Any) -> float:
    """float(value); ValueError for booleans (TOML ``true`` is not 1) and non-numbers."""
    if isinstance(value, (bool, np.bool_, str)):
        raise ValueError(f"{name}: expected a number, got {show(value)}")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name}: expected a number, got {show(value)}") from exc


def positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    """A finite number > 0 (>= 0 with ``allow_zero``)."""
    v = number(name, value)
    if not math.isfinite(v) or (v < 0 if allow_zero else v <= 0):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name}: must be finite and {bound}, got {show(value)}")
    return v


def finite(name: str, value: Any) -> float:
    """A finite number."""
    v = number(name, value)
    if not math.isfinite(v):
        raise ValueError(f"{name}: must be finite, got {show(value)}")
    return v


def in_range(name: str, value: Any, lo: float, hi: float) -> float:
    """A finite number in [lo, hi]."""
    v = finite(name, value)
    if not lo <= v <= hi:
        raise ValueError(f"{name}: must lie in [{lo:g}, {hi:g}], got {show(value)}")
    return v


def probability(name: str, value: Any) -> float:
    """A number in the open interval (0, 1) (an outage level)."""
    v = finite(name, value)
    if not 0.0 < v < 1.0:
        raise ValueError(f"{name}: must lie in (0, 1), got {show(v)}")
    return v


def reject_unknown(cls: type, kwargs: Mapping[str, Any], prefix: str = "") -> None:
    """Raise ``ValueError("<name>: unknown parameter")`` for keywords that are not fields."""
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(kwargs) - names)
    if unknown:
        raise ValueError(f"{prefix}{unknown[0]}: unknown parameter")
