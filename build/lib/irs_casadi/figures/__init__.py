"""Figures: Matplotlib functions that draw Results (read duck-typed, never solved
here) in the project's IEEE style.
"""

from __future__ import annotations

from irs_casadi.common import lazy_surface

_NAMES = {
}
_MODULES = ("plotting", )

__getattr__, __dir__, __all__ = lazy_surface(__name__, _NAMES, _MODULES)
