"""Unit conversions: the only place where dB, dBm and linear values meet.

Everything inside the package is SI and linear; these helpers convert at the edges.
Every function takes an array_like of any shape and returns a float array of the same
shape (a 0-d array for a scalar input).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def db_to_lin(x_db: ArrayLike) -> np.ndarray | float:
    """Power ratio in dB -> linear ratio, ``10**(x/10)``."""
    return np.power(10.0, np.asarray(x_db, dtype=float) / 10.0)


def lin_to_db(x: ArrayLike) -> np.ndarray | float:
    """Linear power ratio -> dB, ``10 log10(x)``."""
    return 10.0 * np.log10(np.asarray(x, dtype=float))


def dbm_to_w(x_dbm: ArrayLike) -> np.ndarray | float:
    """Power in dBm -> watts."""
    return np.power(10.0, (np.asarray(x_dbm, dtype=float) - 30.0) / 10.0)


def w_to_dbm(x_w: ArrayLike) -> np.ndarray | float:
    """Power in watts -> dBm."""
    return 10.0 * np.log10(np.asarray(x_w, dtype=float)) + 30.0


def dbw_to_w(x_dbw: ArrayLike) -> np.ndarray | float:
    """Power (or gain) in dBW / dB -> linear."""
    return db_to_lin(x_dbw)
