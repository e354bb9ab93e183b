"""Elementary functions that serve NumPy arrays and CasADi symbols alike.

A formula written with these helpers (and plain arithmetic) evaluates to a NumPy
array for array input and to a CasADi expression for ``MX``/``SX``/``DM`` input, so
the Monte-Carlo evaluator, the label generator and the optimizer share one source.
No global CasADi option is touched.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

_CASADI_TYPES = (ca.MX, ca.SX, ca.DM)
LN2 = float(np.log(2.0))


def is_symbolic(x: Any) -> bool:
    """True when ``x`` is a CasADi matrix (MX, SX or DM)."""
    return isinstance(x, _CASADI_TYPES)


def sqrt(x: Any) -> Any:
    """Square root, dispatched on type."""
    return ca.sqrt(x) if is_symbolic(x) else np.sqrt(x)


def log2(x: Any) -> Any:
    """Base-2 logarithm, dispatched on type."""
    return ca.log(x) / LN2 if is_symbolic(x) else np.log2(x)


def log2_1p(x: Any) -> Any:
    """log2(1 + x), accurate for small x (``log1p``), dispatched on type.

    ``log2(1.0 + x)`` loses about u / x of relative precision in the rounding of
    1 + x; a rate written this way and inverted with ``expm1`` (the decoding
    thresholds) would not return its own gain for small rates.
    """
    return ca.log1p(x) / LN2 if is_symbolic(x) else np.log1p(x) / LN2


def exp(x: Any) -> Any:
    """Exponential, dispatched on type."""
    return ca.exp(x) if is_symbolic(x) else np.exp(x)


def fmax(x: Any, y: Any) -> Any:
    """Element-wise maximum, dispatched on type."""
    return ca.fmax(x, y) if (is_symbolic(x) or is_symbolic(y)) else np.maximum(x, y)
