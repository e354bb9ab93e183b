"""Workflows: the schemes of Sec. V as configurations of one pipeline, the
``optimize`` API, multistart and the resource check.
"""

from __future__ import annotations

from irs_casadi.common import lazy_surface

_NAMES = {
    "OptimizationError": "api",
    "optimize": "api",
    "round_robin_oma": "schemes",
}
_MODULES = ("resources", "schemes", )

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES, _MODULES)
