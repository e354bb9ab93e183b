"""Checks of settings fields: one-line ``ValueError("<field>: ...")`` naming the value.

The settings dataclasses of the optimizer (``SchedulingSettings``,
``TrajectorySettings``, ``TimeSharingSettings``, ``RestorationSettings``,
``DirectSettings``, ``AlternatingSettings``) validate their numeric and boolean fields
in ``__post_init__`` with these helpers; each returns the value as a plain Python
``int`` / ``float`` / ``bool``. ``int_arg`` is the same check for a command-line flag
(an argparse ``type``).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any

import numpy as np

_NUMBER = (int, float, np.integer, np.floating)


def is_number(value: Any) -> bool:
    """True for a real number (Python or NumPy), False for bools and everything else."""
    return isinstance(value, _NUMBER) and not isinstance(value, (bool, np.bool_))


def integer(name: str, value: Any, least: int = 1) -> int:
    """An integer >= ``least`` (``ValueError("<name>: must be an integer >= least")``)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) \
            or value < least:
        raise ValueError(f"{name}: must be an integer >= {least}, got {value!r}")
    return int(value)


def int_arg(least: int) -> Callable[[str], int]:
    """An argparse ``type``: a command-line integer >= ``least`` (a count of workers, runs,
    cases or slots); anything else is argparse's one-line usage error naming the flag."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = least - 1
        if value < least:
            raise argparse.ArgumentTypeError(f"expected an integer >= {least}, got {text!r}")
        return value

    return parse


def positive(name: str, value: Any) -> float:
    """A finite number > 0 (``ValueError("<name>: must be a finite number > 0")``)."""
    if not is_number(value) or not math.isfinite(float(value)) or not float(value) > 0:
        raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
    return float(value)


def flag(name: str, value: Any) -> bool:
    """True or False (``ValueError("<name>: expected True or False")``)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}: expected True or False, got {value!r}")
    return bool(value)
